"""Table I constraints evaluated on samples of a dilated path, as normalized margins.

A margin is min over samples of (limit − value)/scale for the tighter side: ≥ 0 satisfied,
0 binding, < 0 violated. scale = |limit| for rate and input limits; for positions (corridor,
joint position) it is the half-width of the allowed interval; rotor thrust is the largest slack,
in units of f_max, that some allocation within [0, f_max] keeps on every rotor
(amplan.vehicle.allocation: exact for any rotor count; a quadrotor's unique allocation's
min(f, f_max − f)/f_max); total thrust uses its maximum Σ f_max for both sides of (0, Σ f_max].
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import comb

from ..errors import SingularityError
from ..dynamics import flatmap
from ..dynamics.flatness import (FlatJets, FlatKinematics, PartialKinematics, complete,
                                 free_fall_error, inputs, non_finite_error, partial_kinematics)
from ..mission.types import Box, Limits
from .poly import PiecewisePath, diff_matrix, elevation
from ..vehicle.types import G
from ..vehicle.geometry import world_bounds
from ..vehicle.model import VehicleModel

NAMES = ("corridor", "joint_position", "tilt", "base_velocity", "body_rate", "joint_velocity",
         "rotor_thrust", "total_thrust", "body_torque", "joint_torque")
KINEMATIC = NAMES[:6]
TOL = 1e-9


@dataclass(frozen=True)
class Margin:
    value: float      # normalized margin
    sample: int       # index of the worst sample
    detail: str       # which component ("joint 2 upper", "rotor 3 max", …)


@dataclass(frozen=True, eq=False)
class Evaluation:
    T: float
    t: np.ndarray                 # (N,) sample times in the segment (s)
    margins: dict[str, Margin]
    kin: FlatKinematics | None
    # per constraint, the margin at each sample (min over its components), shape (N,); None
    # where not kept (singular evaluations, merged dense ones)
    profile: dict[str, np.ndarray] | None = None

    @property
    def feasible(self) -> bool:
        return all(m.value >= -TOL for m in self.margins.values())

    @property
    def binding(self) -> str:
        return min(self.margins, key=lambda n: self.margins[n].value)

    def violations(self) -> list[str]:
        return [n for n, m in self.margins.items() if m.value < -TOL]


def _worst(values: np.ndarray, labels: list[str], profile: dict | None = None,
           name: str = "") -> tuple[float, int, str]:
    """values (N, c) of normalized margins → (min, sample index, label of the component); the
    per-sample minimum over the components goes to profile[name] when a dict is given."""
    if values.size == 0:
        return np.inf, 0, ""
    row = values.min(axis=1)
    if profile is not None:
        profile[name] = row
    i = int(np.argmin(row))
    c = int(np.argmin(values[i]))
    return float(values[i, c]), i, labels[c]


_DERIV: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _deriv_ctrl(path: PiecewisePath, n: int) -> list[np.ndarray]:
    """Control points of σ_u⁽ᵈ⁾ (w.r.t. s) per piece, d = 0 … n − 1: (P, m + 1 − d, n_out)."""
    cached = _DERIV.get(path)
    if cached is not None and len(cached) >= n:
        return cached
    m = path.order
    h = np.diff(path.breaks)
    out = []
    for d in range(n):
        if d > m:
            out.append(np.zeros((path.ctrl.shape[0], 1, path.n_out)))
            continue
        D = diff_matrix(m, d)
        out.append(np.einsum("ij,pjk->pik", D, path.ctrl) / (h ** d)[:, None, None])
    _DERIV[path] = out
    return out


@lru_cache(maxsize=None)
def _binom(n: int) -> np.ndarray:
    return comb(n, np.arange(n + 1))


_STACK: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _stacked_ctrl(path: PiecewisePath, n: int) -> np.ndarray:
    """(P, m + 1, n·n_out): per piece, the control points of σ_u, σ_u', … σ_u⁽ⁿ⁻¹⁾ (w.r.t. s)
    side by side, each elevated to degree m, so one degree-m basis evaluates them all."""
    got = _STACK.get(path)
    if got is not None and got[0] == n:
        return got[1]
    m = path.order
    ctrl = _deriv_ctrl(path, n)
    blocks = []
    for d in range(n):
        if d > m:
            blocks.append(np.zeros((path.ctrl.shape[0], m + 1, path.n_out)))
        else:
            blocks.append(np.einsum("ij,pjk->pik", elevation(m - d, m), ctrl[d]))
    out = np.concatenate(blocks, axis=2)
    _STACK[path] = (n, out)
    return out


def path_jets(path: PiecewisePath, s: np.ndarray, T: float, n: int = 5) -> list[np.ndarray]:
    """[σ, σ̇, σ̈, …] (n arrays (N, n_out)) at unit times s (N,) for duration T: the same values
    as PiecewisePath.jets, from one degree-m Bernstein basis per piece and one product
    (the derivatives' control points degree-elevated, `_stacked_ctrl`)."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    X = _stacked_ctrl(path, n)
    m, k = path.order, path.n_out
    scale = np.repeat(T ** -np.arange(n, dtype=float), k)
    P = path.ctrl.shape[0]
    if P == 1:
        pieces = [(None, np.clip(s, 0.0, 1.0))]
    else:
        j, u = path.locate(s)
        pieces = [(j == p, u[j == p]) for p in range(P)]
    vals = np.empty((len(s), n * k))
    for p, (sel, u) in enumerate(pieces):
        if u.size == 0:
            continue
        U = np.vander(u, m + 1, increasing=True)           # u^i
        V = np.vander(1.0 - u, m + 1)                      # (1 − u)^(m − i)
        v = ((_binom(m) * U * V) @ X[p]) * scale
        if sel is None:
            vals = v
        else:
            vals[sel] = v
    return [vals[:, d * k:(d + 1) * k] for d in range(n)]


class SegmentConstraints:
    """Constraint set of one segment: vehicle limits, mission limits and the corridor boxes
    (in E; one per path piece) that the whole vehicle must stay inside: the base with its
    rotors, every link, the tool (amplan.vehicle.geometry), checked exactly at every sample."""

    def __init__(self, vm: VehicleModel, limits: Limits, boxes: tuple[Box, ...] | None,
                 backend: str | None = None):
        """backend: "native" (the compiled map, amplan.dynamics.flatmap), "numpy" (the
        reference; the only one whose evaluations carry `kin`), or None: native when it is
        available."""
        self.vm, self.limits, self.boxes = vm, limits, boxes
        d = vm.desc
        self.f_max = vm.f_max
        self.ft_max = float(vm.f_max.sum())
        self.tau_max = d.body_torque_max
        self.names = d.joint_names
        if boxes is not None:
            self._box_lo = np.array([b.lo for b in boxes])
            self._box_hi = np.array([b.hi for b in boxes])
            self._box_half = np.maximum(np.array([b.hi - b.lo for b in boxes]) / 2, 1e-9)
        if backend not in (None, "native", "numpy"):
            raise ValueError(f"unknown flatness-map backend {backend!r}: native or numpy")
        lib = None if backend == "numpy" else flatmap.library()
        if backend == "native" and lib is None:
            raise RuntimeError(f"the compiled flatness map is unavailable: {flatmap._WHY}")
        self._native = None
        if lib is not None:
            try:
                self._native = flatmap.FlatMap(
                    lib, vm, limits, *((self._box_lo, self._box_hi, self._box_half)
                                       if boxes is not None else (None, None, None)))
            except flatmap.TooLarge:
                if backend == "native":
                    raise
        self.backend = "native" if self._native is not None else "numpy"
        # component labels per constraint (None: it does not apply), in the order of the value
        # tables (both backends; the compiled tables' column groups)
        joints = list(self.names)
        self._kin_spec = [
            ("corridor", [f"{c} ({g})" for g in vm.geometry.groups for c in _CORRIDOR]
             if boxes is not None else None),
            ("joint_position", [f"{n} lower" for n in joints] + [f"{n} upper" for n in joints]
             if vm.k else None),
            ("joint_velocity", joints if vm.k else None),
            ("tilt", ["roll", "pitch"]), ("base_velocity", _XYZ), ("body_rate", _XYZ)]
        self._inp_spec = [
            ("rotor_thrust", list(vm.alloc.labels)),
            ("total_thrust", ["min", "max"]), ("body_torque", _XYZ),
            ("joint_torque", joints if vm.k else None)]
        self._labels = dict(self._kin_spec + self._inp_spec)
        if self._native is not None:
            self._kin_cols, self._inp_cols = _Columns(self._kin_spec), _Columns(self._inp_spec)

    @property
    def table_columns(self) -> list[tuple[str, str]]:
        """(constraint, component label) of each column of `value_table`, in order."""
        return [(name, lab) for name, labels in self._kin_spec + self._inp_spec
                if labels is not None for lab in labels]

    def value_table(self, jets: np.ndarray, s: np.ndarray, breaks: np.ndarray) -> np.ndarray | None:
        """Normalized margin of every Table I component at every sample (N, C), columns as
        `table_columns`, from given σ-jets: jets (N, 5·n_out), time derivatives of order 0 … 4
        side by side (each n_out wide). s (N,) in [0, 1] places each sample in a piece of
        `breaks` (its corridor box). For optimizers (linearizations, trial points); None at a
        singularity (free fall, non-finite values). Same values on both backends."""
        jets = np.ascontiguousarray(jets, dtype=float)
        s = np.ascontiguousarray(s, dtype=float)
        if self.boxes is not None and len(self.boxes) > 1 and len(breaks) - 1 != len(self.boxes):
            raise ValueError(f"{len(breaks) - 1} pieces for {len(self.boxes)} corridor boxes: "
                             f"one box per piece")
        if self._native is not None:
            # no path is read (jets given); its first dimension is the piece count for the boxes
            X = np.zeros((len(breaks) - 1, 1, 1))
            code, _, _, kin, inp = self._native.run(X, breaks, s, 1.0, 7, jets)
            return None if code else np.hstack([kin, inp])
        k = 4 + self.vm.k
        cols = [jets[:, d * k:(d + 1) * k] for d in range(5)]
        try:
            pk = partial_kinematics(self.vm, FlatJets(s, *cols))
            shim = PiecewisePath(np.zeros((len(breaks) - 1, 1, k)), np.asarray(breaks, float))
            vals = self._kinematic_values(shim, s, pk)
            vals.update(self._input_values(complete(pk)))
        except SingularityError:
            return None
        out = [vals[name][0] for name, labels in self._kin_spec + self._inp_spec
               if labels is not None]
        return np.hstack(out)

    def evaluate(self, path: PiecewisePath, T: float, s: np.ndarray,
                 with_inputs: bool = True) -> Evaluation:
        return self.finish(*self.screen(path, T, s), with_inputs=with_inputs)

    def screen(self, path: PiecewisePath, T: float,
               s: np.ndarray) -> tuple[Evaluation, PartialKinematics | None]:
        """The kinematic margins from stage 1 of the flatness map only: an Evaluation without
        `kin`, and the partial state that `finish` completes (None at a singularity)."""
        ev, _, pk = self.screen_split(path, T, s, None)
        return ev, pk

    def screen_split(self, path: PiecewisePath, T: float, s: np.ndarray, head: int | None):
        """`screen` over s, and (head not None) also the Evaluation of its first `head`
        samples alone, from the same flatness-map call: (ev, ev_head | None, partial)."""
        s = np.ascontiguousarray(s, dtype=float)
        t = s * T
        try:
            if self._native is not None:
                values, pk = self._native_stage1(path, T, s, t)
            else:
                pk = partial_kinematics(self.vm, FlatJets(t, *path_jets(path, s, T)))
                values = self._kinematic_values(path, s, pk)
        except SingularityError as e:
            # free fall (p̈_z + g ≤ 0, the flatness map's only singularity: tilt ≥ π/2 is the same
            # condition) asks for a thrust that cannot point up: the total thrust below its
            # minimum is what the segment violates, not the tilt (a pure descent stays level)
            i = int(np.argmin(np.abs(t - (e.t or 0.0))))
            bad = {"total_thrust": Margin(-np.inf, i, "min" if "free fall" in e.what else e.detail)}
            ev = Evaluation(T, t, bad, None)
            if head is None:
                return ev, None, None
            t_head = t[:head]
            bad_h = (dict(bad) if i < head else
                     self.screen_split(path, T, s[:head], None)[0].margins)
            return ev, Evaluation(T, t_head, bad_h, None), None
        ev = _evaluation(T, t, values, None, None)
        ev_h = None if head is None else _evaluation(T, t, values, None, head)
        return ev, ev_h, pk

    def _native_stage1(self, path: PiecewisePath, T: float, s: np.ndarray, t: np.ndarray):
        """The kinematic value table from the compiled map, and what `finish` needs."""
        X, breaks = _stacked_ctrl(path, 5), path.breaks
        code, bad, jets, kin, _ = self._native.run(X, breaks, s, T, 1)
        if code == flatmap.NON_FINITE:
            raise non_finite_error(t[bad])
        if code == flatmap.FREE_FALL:
            raise free_fall_error(t[bad], jets[bad, 2 * self._native.n_out + 2] + G)
        return _Table(kin, self._kin_cols), _NativePartial(X, breaks, s, T, jets)

    def finish(self, ev: Evaluation, pk: PartialKinematics | None,
               with_inputs: bool = True) -> Evaluation:
        """The full Evaluation (kin, and the input margins if asked) from `screen`'s result."""
        return self.finish_split(ev, None, pk, with_inputs)[0]

    def finish_split(self, ev: Evaluation, ev_head: Evaluation | None,
                     pk: PartialKinematics | None, with_inputs: bool = True):
        """`finish` of a `screen_split` result: (ev, ev_head | None), both completed."""
        if pk is None:
            return ev, ev_head
        if isinstance(pk, _NativePartial):
            kin = None
            values = {}
            if with_inputs:
                inp = self._native.run(pk.X, pk.breaks, pk.s, pk.T, 2 | 4, pk.jets)[4]
                values = _Table(inp, self._inp_cols)
        else:
            kin = complete(pk)
            values = self._input_values(kin) if with_inputs else {}
        out = _extend(ev, values, kin, None)
        return out, (None if ev_head is None else _extend(ev_head, values, None, len(ev_head.t)))

    def _kinematic_values(self, path: PiecewisePath, s: np.ndarray, kin) -> dict:
        """Per kinematic constraint: (values (N, c) of normalized margins, component labels),
        or None where the constraint does not apply."""
        v: dict = {}
        vm, lim, lab = self.vm, self.limits, self._labels
        # corridor on the whole vehicle, piece by piece
        if self.boxes is not None:
            if len(self.boxes) == 1:
                lo, hi, half = self._box_lo[0], self._box_hi[0], self._box_half[0]
            else:
                piece = path.piece_of(s)
                lo, hi, half = self._box_lo[piece], self._box_hi[piece], self._box_half[piece]
            v["corridor"] = (corridor_values(vm, kin, lo, hi, half), lab["corridor"])
        else:
            v["corridor"] = None
        if vm.k:
            half = (vm.eta_upper - vm.eta_lower) / 2
            v["joint_position"] = (
                np.hstack([(kin.eta - vm.eta_lower) / half, (vm.eta_upper - kin.eta) / half]),
                lab["joint_position"])
            v["joint_velocity"] = (range_margin(kin.deta, vm.eta_vel_lo, vm.eta_vel_hi),
                                   lab["joint_velocity"])
        else:
            v["joint_position"] = v["joint_velocity"] = None
        v["tilt"] = ((lim.tilt - np.abs(kin.rpy[:, :2])) / lim.tilt, lab["tilt"])
        v["base_velocity"] = ((lim.base_velocity - np.abs(kin.v)) / lim.base_velocity,
                              lab["base_velocity"])
        v["body_rate"] = ((lim.body_rate - np.abs(kin.omega)) / lim.body_rate, lab["body_rate"])
        return v

    def _input_values(self, kin: FlatKinematics) -> dict:
        """As `_kinematic_values`, for the input constraints (one inverse-dynamics call)."""
        inp = inputs(self.vm, kin)
        v: dict = {}
        lab = self._labels
        # exact: some allocation within [0, f_max] (amplan.vehicle.allocation), not D⁺'s only
        v["rotor_thrust"] = (self.vm.alloc.margin_table(np.column_stack([inp.f_t, inp.tau_b])),
                             lab["rotor_thrust"])
        v["total_thrust"] = (np.column_stack([inp.f_t / self.ft_max,
                                              (self.ft_max - inp.f_t) / self.ft_max]),
                             lab["total_thrust"])
        v["body_torque"] = ((self.tau_max - np.abs(inp.tau_b)) / self.tau_max, lab["body_torque"])
        v["joint_torque"] = ((range_margin(inp.tau_eta, self.vm.eta_effort_lo,
                                           self.vm.eta_effort_hi),
                              lab["joint_torque"]) if self.vm.k else None)
        return v


_CORRIDOR = ["x lower", "y lower", "z lower", "x upper", "y upper", "z upper"]


def range_margin(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The margin of x within [lo, hi] (lo < 0 < hi: joint velocity and effort limits), each
    side normalized by its own limit: (hi − x)/hi for x ≥ 0, (x − lo)/(−lo) below; (v − |x|)/v
    for symmetric limits ±v. Shapes broadcast: x (N, k), lo, hi (k,)."""
    return np.minimum((x - lo) / (-lo), (hi - x) / hi)


def corridor_values(vm: VehicleModel, kin: PartialKinematics | FlatKinematics, lo: np.ndarray,
                    hi: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The corridor's normalized margins of every solid group (vehicle.geometry) at each sample:
    (N, 6·G), per group (x, y, z lower, x, y, z upper); box lo, hi, half (3,) or (N, 3)."""
    Rc = kin.Rc if isinstance(kin, PartialKinematics) else kin.R.transpose(1, 2, 0)
    chain = getattr(kin, "chain", None)
    if chain is None and vm.k:
        chain = kin.arm.state if getattr(kin, "arm", None) is not None else None
        if chain is None:
            chain = vm.vdyn.chain(kin.eta.T)
    glo, ghi = world_bounds(vm.geometry, Rc, kin.p.T, None if chain is None else chain.R,
                            None if chain is None else chain.p)          # (3, G, N)
    lo, hi, half = (np.atleast_2d(x).T[:, None, :] for x in (lo, hi, half))  # (3, 1, N|1)
    low = (glo - lo) / half
    up = (hi - ghi) / half
    return np.concatenate([low, up], axis=0).transpose(2, 1, 0).reshape(len(kin.p), -1)
_XYZ = ["x", "y", "z"]


@dataclass(frozen=True, eq=False)
class _NativePartial:
    """What `finish` needs of a compiled stage-1 call: the path's arrays, s, T and the jets."""

    X: np.ndarray
    breaks: np.ndarray
    s: np.ndarray
    T: float
    jets: np.ndarray


class _Columns:
    """The constraint groups of a compiled table (flatmap.c): per constraint its columns and
    component labels, in table order; a constraint that does not apply has no columns."""

    def __init__(self, spec: list[tuple[str, list[str] | None]]):
        self.names = [n for n, _ in spec]
        self.present = [(n, labels) for n, labels in spec if labels is not None]
        sizes = [len(labels) for _, labels in self.present]
        self.starts = np.cumsum([0] + sizes[:-1]).astype(np.intp)
        width = int(sum(sizes))
        self.outside = np.ones((len(sizes), width), dtype=bool)  # True off the group's columns
        for g, (a, n) in enumerate(zip(self.starts, sizes)):
            self.outside[g, a:a + n] = False


class _Table:
    """A compiled value table with its column groups: what `_margins` reads instead of a
    value dict, in a few array operations for all constraints at once."""

    __slots__ = ("table", "cols")

    def __init__(self, table: np.ndarray, cols: _Columns):
        self.table, self.cols = table, cols

    def split(self) -> dict:
        """As a value dict (`_kinematic_values`' format)."""
        out, c = {}, 0
        present = dict(self.cols.present)
        for name in self.cols.names:
            labels = present.get(name)
            if labels is None:
                out[name] = None
            else:
                out[name] = (self.table[:, c:c + len(labels)], labels)
                c += len(labels)
        return out

    def margins(self, head: int | None, prof: dict | None) -> dict[str, Margin]:
        """`_margins` of the table (the same values, samples and labels as of `split()`)."""
        cols = self.cols
        tab = self.table if head is None else self.table[:head]
        out = {n: Margin(np.inf, 0, "") for n in cols.names}
        if not cols.present or tab.shape[0] == 0:
            return out
        rows = np.minimum.reduceat(tab, cols.starts, axis=1)      # (N, G) per-sample minima
        worst = np.argmin(rows, axis=0)                            # (G,) worst sample per group
        at = np.where(cols.outside, np.inf, tab[worst])            # (G, width): its row
        comp = np.argmin(at, axis=1)
        vals = at[np.arange(len(comp)), comp]
        for g, (name, labels) in enumerate(cols.present):
            if prof is not None:
                prof[name] = rows[:, g]
            out[name] = Margin(float(vals[g]), int(worst[g]), labels[comp[g] - cols.starts[g]])
        return out


def _margins(values, head: int | None, prof: dict | None) -> dict[str, Margin]:
    """Margins (and per-sample profiles into prof) of a value dict or compiled `_Table`, over
    its first `head` rows (None: all)."""
    if isinstance(values, _Table):
        return values.margins(head, prof)
    out = {}
    for name, got in values.items():
        if got is None:
            out[name] = Margin(np.inf, 0, "")
            continue
        vals, labels = got
        out[name] = Margin(*_worst(vals if head is None else vals[:head], labels, prof, name))
    return out


def _evaluation(T, t, values, kin, head) -> Evaluation:
    prof: dict[str, np.ndarray] = {}
    return Evaluation(T, t if head is None else t[:head], _margins(values, head, prof), kin, prof)


def _extend(ev: Evaluation, values: dict, kin, head) -> Evaluation:
    prof = dict(ev.profile) if ev.profile is not None else {}
    m = dict(ev.margins)
    m.update(_margins(values, head, prof))
    return Evaluation(ev.T, ev.t, m, kin, prof)


def control_samples(T: float, rate_hz: float, density: int = 1) -> np.ndarray:
    """Unit-time samples s at the control rate (×density) over a segment of duration T, incl. 1."""
    dt = 1.0 / (rate_hz * density)
    n = int(np.floor(T / dt + 1e-9))
    s = np.arange(n + 1) * dt / T
    if s[-1] < 1.0 - 1e-12:
        s = np.append(s, 1.0)
    return s

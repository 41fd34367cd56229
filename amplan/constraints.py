"""Table I constraints evaluated on samples of a dilated path, as normalized margins.

A margin is min over samples of (limit − value)/scale for the tighter side: ≥ 0 satisfied,
0 binding, < 0 violated. scale = |limit| for rate and input limits; for positions (corridor,
joint position) it is the half-width of the allowed interval; rotor thrust uses f_max for both
sides of [0, f_max]; total thrust uses its maximum Σ f_max for both sides of (0, Σ f_max].
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import comb

from .errors import SingularityError
from .flatness import (FlatJets, FlatKinematics, PartialKinematics, complete, inputs,
                       partial_kinematics)
from .mission.types import Box, Limits
from .poly import PiecewisePath, diff_matrix
from .vehicle.model import VehicleModel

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

    @property
    def feasible(self) -> bool:
        return all(m.value >= -TOL for m in self.margins.values())

    @property
    def binding(self) -> str:
        return min(self.margins, key=lambda n: self.margins[n].value)

    def violations(self) -> list[str]:
        return [n for n, m in self.margins.items() if m.value < -TOL]


def _worst(values: np.ndarray, labels: list[str]) -> tuple[float, int, str]:
    """values (N, c) of normalized margins → (min, sample index, label of the component)."""
    if values.size == 0:
        return np.inf, 0, ""
    flat = int(np.argmin(values))
    i, c = divmod(flat, values.shape[1])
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


def path_jets(path: PiecewisePath, s: np.ndarray, T: float, n: int = 5) -> list[np.ndarray]:
    """[σ, σ̇, σ̈, …] (n arrays (N, n_out)) at unit times s (N,) for duration T: the same values
    as PiecewisePath.jets, evaluated with one Bernstein basis build per degree."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    ctrl = _deriv_ctrl(path, n)
    m = path.order
    P = path.ctrl.shape[0]
    if P == 1:
        pieces = [(None, np.clip(s, 0.0, 1.0))]
    else:
        j, u = path.locate(s)
        pieces = [(j == p, u[j == p]) for p in range(P)]
    out = [np.empty((len(s), path.n_out)) for _ in range(n)]
    for p, (sel, u) in enumerate(pieces):
        if u.size == 0:
            continue
        U = np.vander(u, m + 1, increasing=True)           # u^i
        V = np.vander(1.0 - u, m + 1, increasing=True)     # (1 − u)^i
        for d in range(n):
            deg = m - d
            if deg < 0:
                val = np.zeros((u.size, path.n_out))
            else:
                B = _binom(deg) * U[:, :deg + 1] * V[:, deg::-1]
                val = B @ ctrl[d][p]
            if d:
                val = val * (1.0 / T ** d)
            if sel is None:
                out[d] = val
            else:
                out[d][sel] = val
    return out


class SegmentConstraints:
    """Constraint set of one segment: vehicle limits, mission limits and the corridor boxes
    (untightened, in E; one per path piece) that the base's d_am ellipsoid must stay inside."""

    def __init__(self, vm: VehicleModel, limits: Limits, boxes: tuple[Box, ...] | None):
        self.vm, self.limits, self.boxes = vm, limits, boxes
        d = vm.desc
        self.f_max = vm.f_max
        self.ft_max = float(vm.f_max.sum())
        self.tau_max = d.body_torque_max
        self.names = d.joint_names
        if boxes is not None:
            self._box_lo = np.array([b.lo for b in boxes]) + d.d_am
            self._box_hi = np.array([b.hi for b in boxes]) - d.d_am
            self._box_half = np.maximum(np.array([b.hi - b.lo for b in boxes]) / 2, 1e-9)

    def evaluate(self, path: PiecewisePath, T: float, s: np.ndarray,
                 with_inputs: bool = True) -> Evaluation:
        return self.finish(*self.screen(path, T, s), with_inputs=with_inputs)

    def screen(self, path: PiecewisePath, T: float,
               s: np.ndarray) -> tuple[Evaluation, PartialKinematics | None]:
        """The kinematic margins from stage 1 of the flatness map only: an Evaluation without
        `kin`, and the partial state that `finish` completes (None at a singularity)."""
        jets = FlatJets(s * T, *path_jets(path, s, T))
        try:
            pk = partial_kinematics(self.vm, jets)
        except SingularityError as e:
            i = int(np.argmin(np.abs(jets.t - (e.t or 0.0))))
            bad = Margin(-np.inf, i, e.detail)
            return Evaluation(T, jets.t, {"tilt": bad, "total_thrust": bad}, None), None
        return Evaluation(T, jets.t, self._kinematic_margins(path, s, pk), None), pk

    def finish(self, ev: Evaluation, pk: PartialKinematics | None,
               with_inputs: bool = True) -> Evaluation:
        """The full Evaluation (kin, and the input margins if asked) from `screen`'s result."""
        if pk is None:
            return ev
        kin = complete(pk)
        m = dict(ev.margins)
        if with_inputs:
            m.update(self.input_margins(kin))
        return Evaluation(ev.T, ev.t, m, kin)

    def _kinematic_margins(self, path: PiecewisePath, s: np.ndarray, kin) -> dict[str, Margin]:
        m: dict[str, Margin] = {}
        vm, lim = self.vm, self.limits
        # corridor on the base, piece by piece
        if self.boxes is not None:
            if len(self.boxes) == 1:
                lo, hi, half = self._box_lo[0], self._box_hi[0], self._box_half[0]
            else:
                piece = path.piece_of(s)
                lo, hi, half = self._box_lo[piece], self._box_hi[piece], self._box_half[piece]
            vals = np.hstack([(kin.p - lo) / half, (hi - kin.p) / half])
            m["corridor"] = Margin(*_worst(vals, ["x lower", "y lower", "z lower",
                                                  "x upper", "y upper", "z upper"]))
        else:
            m["corridor"] = Margin(np.inf, 0, "")
        k = vm.k
        if k:
            half = (vm.eta_upper - vm.eta_lower) / 2
            vals = np.hstack([(kin.eta - vm.eta_lower) / half, (vm.eta_upper - kin.eta) / half])
            m["joint_position"] = Margin(*_worst(vals, [f"{n} lower" for n in self.names] +
                                                 [f"{n} upper" for n in self.names]))
            vals = (vm.eta_vel - np.abs(kin.deta)) / vm.eta_vel
            m["joint_velocity"] = Margin(*_worst(vals, self.names))
        else:
            m["joint_position"] = m["joint_velocity"] = Margin(np.inf, 0, "")
        vals = (lim.tilt - np.abs(kin.rpy[:, :2])) / lim.tilt
        m["tilt"] = Margin(*_worst(vals, ["roll", "pitch"]))
        vals = (lim.base_velocity - np.abs(kin.v)) / lim.base_velocity
        m["base_velocity"] = Margin(*_worst(vals, ["x", "y", "z"]))
        vals = (lim.body_rate - np.abs(kin.omega)) / lim.body_rate
        m["body_rate"] = Margin(*_worst(vals, ["x", "y", "z"]))
        return m

    def input_margins(self, kin: FlatKinematics) -> dict[str, Margin]:
        inp = inputs(self.vm, kin)
        m = {}
        f = inp.rotor_thrust
        n = f.shape[1]
        vals = np.hstack([f / self.f_max, (self.f_max - f) / self.f_max])
        m["rotor_thrust"] = Margin(*_worst(vals, [f"rotor {i + 1} min" for i in range(n)] +
                                           [f"rotor {i + 1} max" for i in range(n)]))
        vals = np.column_stack([inp.f_t / self.ft_max, (self.ft_max - inp.f_t) / self.ft_max])
        m["total_thrust"] = Margin(*_worst(vals, ["min", "max"]))
        vals = (self.tau_max - np.abs(inp.tau_b)) / self.tau_max
        m["body_torque"] = Margin(*_worst(vals, ["x", "y", "z"]))
        if self.vm.k:
            vals = (self.vm.eta_effort - np.abs(inp.tau_eta)) / self.vm.eta_effort
            m["joint_torque"] = Margin(*_worst(vals, self.names))
        else:
            m["joint_torque"] = Margin(np.inf, 0, "")
        return m


def control_samples(T: float, rate_hz: float, density: int = 1) -> np.ndarray:
    """Unit-time samples s at the control rate (×density) over a segment of duration T, incl. 1."""
    dt = 1.0 / (rate_hz * density)
    n = int(np.floor(T / dt + 1e-9))
    s = np.arange(n + 1) * dt / T
    if s[-1] < 1.0 - 1e-12:
        s = np.append(s, 1.0)
    return s

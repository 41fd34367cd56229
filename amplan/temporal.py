"""Temporal stage (paper §IV.C–D): the duration T (time dilation) of a unit-time path.

- presolve: the closed-form conservative bound of eq. (18) (thrust interval of Lemma 2 and the
  tilt cone on p̈_ec) plus the joint-velocity bound, then bisection for body rates and base
  velocity (paper IV.D); grown, if needed, until every Table I constraint holds.
- optimal: the smallest T (1 ms resolution) at which every Table I constraint holds at every
  control-rate sample, then re-checked on a 10× denser sampling and grown if anything is
  violated in between.
- toppra_bound: TOPPRA on the same flat-output path with the constraints it can express (total
  thrust and a relaxed tilt as conic constraints on p̈_ec, joint velocities): a lower bound.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .constraints import TOL, Evaluation, SegmentConstraints, control_samples
from .errors import InfeasibleError
from .poly import PiecewisePath
from .vehicle.description import G
from .vehicle.model import VehicleModel

log = logging.getLogger(__name__)
MS = 1e-3
DENSE = 10
T_MAX = 600.0  # s: a segment slower than this is treated as infeasible


@dataclass(frozen=True, eq=False)
class TemporalResult:
    T: float                      # chosen duration (s)
    T_presolve: float             # presolve duration (s), feasible
    T_lower: float                # necessary lower bound used for the search (s)
    evaluation: Evaluation        # dense-sample evaluation at T
    iterations: int               # constraint evaluations used
    binding: str                  # the constraint that T − 1 ms violates (what limits T)


def _unit_grid(path: PiecewisePath, n: int = 201) -> np.ndarray:
    return np.unique(np.concatenate([np.linspace(0, 1, n), path.breaks]))


def presolve_bound(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath) -> float:
    """Closed-form T from eq. (18), Lemma 2 thrust bounds and joint velocities (s)."""
    s = _unit_grid(path)
    d1, d2 = path.eval(s, 1), path.eval(s, 2)
    a = d2[:, :3]
    x_max = np.inf  # x = 1/T²
    f_lo, f_hi = vm.thrust_bounds_tightened
    A2 = np.sum(a * a, axis=1)
    bz = 2 * G * a[:, 2]
    for F, upper in ((f_hi / vm.m_t, True), (max(f_lo, 0.0) / vm.m_t, False)):
        # |a|² x² + 2 g a_z x + g² − F² (≤ 0 for the upper bound, ≥ 0 for the lower)
        c = G * G - F * F
        ok = A2 > 1e-15
        disc = np.maximum(bz ** 2 - 4 * A2 * c, 0.0)
        if upper:
            roots = (-bz[ok] + np.sqrt(disc[ok])) / (2 * A2[ok])
            if roots.size:
                x_max = min(x_max, float(np.min(roots)))
        else:
            neg = ok & (bz ** 2 - 4 * A2 * c > 0)
            roots = (-bz[neg] - np.sqrt(disc[neg])) / (2 * A2[neg])
            roots = roots[roots > 0]
            if roots.size:
                x_max = min(x_max, float(np.min(roots)))
    tan_t = math.tan(sc.limits.tilt)
    coef = np.linalg.norm(a[:, :2], axis=1) - tan_t * a[:, 2]
    pos = coef > 1e-15
    if np.any(pos):
        x_max = min(x_max, float(np.min(tan_t * G / coef[pos])))
    T = 1.0 / math.sqrt(x_max) if np.isfinite(x_max) and x_max > 0 else 0.0
    T = max(T, lower_bound(vm, sc, path))
    return T


def lower_bound(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath) -> float:
    """Necessary T from joint velocities (exact: η̇ = η'/T)."""
    if vm.k == 0:
        return 0.0
    d1 = path.eval(_unit_grid(path), 1)
    return float(np.max(np.abs(d1[:, 4:]) / vm.eta_vel))


class _Search:
    """Constraint evaluations of one segment at trial durations on the 1 ms grid, cached.

    The searches use the smallest normalized margin μ(T) (feasible ⇔ μ ≥ −TOL) to place trials
    (regula falsi in 1/T, safeguarded by bisection): the rate and input constraints scale
    roughly as 1/Tᵖ, p = 1 … 3, so a few trials find the 1 ms boundary that bisection needs ~12
    for. The answer is a boundary like bisection's: lo infeasible, hi = lo + 1 ms feasible.
    """

    def __init__(self, sc: SegmentConstraints, path: PiecewisePath, rate_hz: float):
        self.sc, self.path, self.rate, self.count = sc, path, rate_hz, 0
        self.cache: dict[tuple, Evaluation] = {}

    def eval(self, T: float, density: int = 1, with_inputs: bool = True) -> Evaluation:
        key = (round(T, 9), density, with_inputs)
        if key not in self.cache:
            self.count += 1
            s = control_samples(T, self.rate, density)
            kin_key = (round(T, 9), density, False)
            ev = self.cache.get(kin_key) or self.sc.evaluate(self.path, T, s, with_inputs=False)
            self.cache[kin_key] = ev
            if with_inputs and ev.feasible:
                ev = Evaluation(T, ev.t, {**ev.margins, **self.sc.input_margins(ev.kin)}, ev.kin)
            self.cache[key] = ev
        return self.cache[key]

    def ok(self, T: float, density: int = 1, with_inputs: bool = True) -> bool:
        return self.eval(T, density, with_inputs).feasible

    def margin(self, ms: int, density: int = 1, with_inputs: bool = True) -> float:
        """μ + TOL at ms milliseconds (≥ 0 feasible; −inf at a singularity)."""
        ev = self.eval(ms * MS, density, with_inputs)
        return min(m.value for m in ev.margins.values()) + TOL

    def known_infeasible_below(self, hi: int, density: int = 1) -> int | None:
        """The largest ms < hi already evaluated infeasible at this density (kinematic-only
        infeasibility implies infeasibility)."""
        best = None
        for (T, d, _), ev in self.cache.items():
            ms = int(round(T / MS))
            if d == density and ms < hi and not ev.feasible and (best is None or ms > best):
                best = ms
        return best

    def smallest_ms(self, lo: int, hi: int, density: int, with_inputs: bool = True) -> int:
        """Boundary search over integer milliseconds: lo infeasible (or a bound), hi feasible."""
        key = lambda ms: (round(ms * MS, 9), density, with_inputs)  # noqa: E731
        f_hi = self.margin(hi, density, with_inputs)
        f_lo = self.margin(lo, density, with_inputs) if key(lo) in self.cache else None
        w_lo = w_hi = 1.0  # Illinois weights
        last_side, width = 0, hi - lo
        while hi - lo > 1:
            t = None
            if f_lo is not None and np.isfinite(f_lo) and np.isfinite(f_hi) and f_lo < 0 <= f_hi:
                x_lo, x_hi = 1.0 / lo if lo > 0 else np.inf, 1.0 / hi
                if np.isfinite(x_lo):
                    fl, fh = f_lo * w_lo, f_hi * w_hi
                    x = x_hi + (x_lo - x_hi) * fh / (fh - fl)
                    t = math.ceil(1.0 / x - 1e-9)
            elif f_lo is None and np.isfinite(f_hi):
                t = math.floor(hi * (1.0 - min(f_hi, 0.9)))  # 1/T scaling from the slack at hi
            if t is None or (hi - lo) > 0.5 * width and last_side == 2:
                t = (lo + hi) // 2
                last_side = 0
            t = min(max(t, lo + 1), hi - 1)
            f = self.margin(t, density, with_inputs)
            if f >= 0:
                hi, f_hi = t, f
                w_hi = 1.0
                w_lo = w_lo * 0.5 if last_side == 1 else 1.0
                last_side = 1 if last_side != 1 else 2
            else:
                lo, f_lo = t, f
                w_lo = 1.0
                w_hi = w_hi * 0.5 if last_side == -1 else 1.0
                last_side = -1 if last_side != -1 else 2
            if last_side == 2:
                width = hi - lo  # two trials on one side: bisect next if that did not halve it
            else:
                width = max(width, hi - lo)
        return hi

    def grow_until(self, T: float, density: int, with_inputs: bool = True,
                   fine: bool = False) -> float | None:
        """Smallest feasible T' ≥ T (ms grid): growth then the boundary search. The growth is
        ×1.5 per step (the first step sized from the margin when the violated constraint is a
        rate or input limit), or with `fine` +1, +2, +4 … ms (a violation between samples needs
        only a little)."""
        ms = max(1, math.ceil(T / MS - 1e-9))
        if self.ok(ms * MS, density, with_inputs):
            return ms * MS
        lo, step, top = ms, 1, int(T_MAX / MS)
        first = True
        while lo < top:
            if fine:
                hi = lo + step
            else:
                factor = 1.5
                ev = self.eval(lo * MS, density, with_inputs)
                mu = min(m.value for m in ev.margins.values())
                if first and np.isfinite(mu) and ev.binding not in ("corridor", "joint_position"):
                    factor = min(1.5, max(1.05, (1.0 - mu) * 1.05))
                hi = int(math.ceil(lo * factor)) + 1
            hi = min(hi, top)
            first = False
            if self.ok(hi * MS, density, with_inputs):
                return self.smallest_ms(lo, hi, density, with_inputs) * MS
            lo, step = hi, step * 2
        return None


def _infeasible(waypoint: str, ev: Evaluation) -> InfeasibleError:
    name = ev.binding
    mg = ev.margins[name]
    t = float(ev.t[mg.sample]) if len(ev.t) else 0.0
    return InfeasibleError(waypoint, name,
                           f"violated even at T = {ev.T:.0f} s (slowest considered): "
                           f"{mg.detail} margin {mg.value:+.3g} at t = {t:.2f} s "
                           f"(s = {t / ev.T:.3f} of the segment)")


def solve(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath, rate_hz: float,
          mode: str, waypoint: str, T_toppra: float | None = None) -> TemporalResult:
    """Choose T for one segment. Raises InfeasibleError naming the binding constraint."""
    search = _Search(sc, path, rate_hz)
    T_ps = presolve_bound(vm, sc, path)
    # presolve (paper IV.D): heuristic bisection for the kinematic rate constraints ...
    T_kin = search.grow_until(max(T_ps, MS), 1, with_inputs=False)
    if T_kin is None:
        raise _infeasible(waypoint, search.eval(T_MAX, 1, with_inputs=False))
    # ... then grown until every constraint holds (dense sampling)
    T_full = search.grow_until(T_kin, 1)
    T_ps_ok = search.grow_until(T_full, DENSE, fine=True) if T_full is not None else None
    if T_ps_ok is None:
        raise _infeasible(waypoint, search.eval(T_MAX, DENSE))
    T_lo = max(lower_bound(vm, sc, path), T_toppra or 0.0)
    if mode == "presolve":
        T = T_ps_ok
    else:
        # bracket: hi the smallest duration known feasible at control rate (the presolve's T
        # before its dense re-check), lo the largest known infeasible below it, else the
        # necessary joint-velocity (and TOPPRA) bound
        hi_ms = int(round(T_full / MS))
        lo_ms = search.known_infeasible_below(hi_ms, 1)
        if lo_ms is None:
            lo_ms = max(0, int(math.floor(T_lo / MS * (1 - 1e-9))) - 1)
        if lo_ms >= hi_ms:
            lo_ms = max(0, hi_ms - 1)
        T = search.smallest_ms(lo_ms, hi_ms, 1) * MS if hi_ms - lo_ms > 1 else hi_ms * MS
        # step down while the control-rate check still passes just below (non-monotone grids)
        while T > 2 * MS and search.ok(T - MS, 1):
            T -= MS
        # dense re-check: grow until nothing is violated between samples
        Td = search.grow_until(T, DENSE, fine=True)
        T = Td if Td is not None else T_ps_ok
    ev = search.eval(T, DENSE)
    return TemporalResult(T, T_ps_ok, T_lo, ev, search.count, _binding(search, T, ev))


def _binding(search: _Search, T: float, ev: Evaluation) -> str:
    """The constraint violated just below T (control rate, else dense); else the smallest margin."""
    if T > MS:
        for density in (1, DENSE):
            below = search.eval(T - MS, density)
            bad = below.violations()
            if bad:
                return min(bad, key=lambda n: below.margins[n].value)
    return ev.binding

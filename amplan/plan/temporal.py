"""Temporal stage (paper §IV.C–D): the duration T (time dilation) of a unit-time path.

- presolve: the closed-form conservative bound of eq. (18) (thrust interval of Lemma 2 and the
  tilt cone on p̈_ec) plus the joint-velocity bound, then bisection for body rates and base
  velocity (paper IV.D); grown, if needed, until every Table I constraint holds.
- optimal: the smallest T (1 ms resolution) at which every Table I constraint holds at every
  control-rate sample, then re-checked on a 10× denser sampling and grown if anything is
  violated in between.
- toppra_bound: TOPPRA on the same flat-output path with the constraints it can express (total
  thrust and a relaxed tilt as conic constraints on p̈_ec, joint velocities): a lower bound.

The searches work on the 1 ms grid and end on a boundary like bisection's (T − 1 ms infeasible,
T feasible), with fewer evaluations: trials are placed from the normalized margins (a 1/Tᵖ
scaling guess, the secant in 1/T; bisection as the safeguard, see _Search); kinematic
constraints are checked first from stage 1 of the flatness map (SegmentConstraints.screen) and
the full map and the inputs only where those hold; the optimal search starts from what the
presolve search already established (its feasible T and the largest infeasible T below it).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .constraints import (KINEMATIC, TOL, Evaluation, Margin, SegmentConstraints, control_samples,
                          path_jets)
from ..errors import InfeasibleError
from .lemma2 import presolve_thrust
from .poly import PiecewisePath
from ..vehicle.types import G
from ..vehicle.model import VehicleModel

log = logging.getLogger(__name__)
MS = 1e-3
DENSE = 10
T_MAX = 600.0  # s: the slowest duration considered for any segment, at least
#: The slowest duration considered grows with the move: CAP_FACTOR × the velocity-limit estimate
#: (a long, slow move needs more than T_MAX), up to MAX_SEGMENT_SAMPLES control-rate samples.
CAP_FACTOR = 4.0
MAX_SEGMENT_SAMPLES = 100_000
MIN_DENSE_SAMPLES = 41  # the dense check samples at least this many points per segment
REFINE_MIN_PERIODS = 40  # shorter segments: the dense check evaluates every dense sample
REFINE_ABS = 1e-3        # margin band added to the curvature bound
POSITION = ("corridor", "joint_position")
SCALING = (("base_velocity", 1), ("joint_velocity", 1), ("tilt", 2), ("body_rate", 2),
           ("body_torque", 2))


@dataclass(frozen=True, eq=False)
class TemporalResult:
    T: float                      # chosen duration (s)
    T_presolve: float             # presolve duration (s), feasible
    T_lower: float                # necessary lower bound used for the search (s)
    evaluation: Evaluation        # dense-sample evaluation at T
    iterations: int               # flatness-map calls (stage 1) the searches made
    binding: str                  # the constraint that T − 1 ms violates (what limits T)


def _key(T: float) -> float:
    """A duration's key in the search's caches: T (on the 1 ms grid) without its float noise."""
    return round(T, 9)


def _unit_grid(path: PiecewisePath, n: int = 201) -> np.ndarray:
    return np.unique(np.concatenate([np.linspace(0, 1, n), path.breaks]))


def _unit_derivs(path: PiecewisePath) -> list[np.ndarray]:
    """σ_u, σ_u', σ_u'' on the unit grid (each (n, n_out)): ~0.1 ms, against the milliseconds of a
    flatness-map call (not cached)."""
    return path_jets(path, _unit_grid(path), 1.0, n=3)


def rate_estimate(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath) -> float:
    """Where the velocity limits bind, estimated on the unit grid at hover attitude (s):
    base velocity with p_eb ≈ p_ec − Rz(ψ) c(η) (the tilt's share neglected), yaw rate
    ω_z ≈ ψ̇, joint velocities (exact). Only a first trial for the search, not a bound."""
    d0, d1, _ = _unit_derivs(path)
    psi, dpsi = d0[:, 3], d1[:, 3]
    k = vm.k
    if k:
        c, J = vm.vdyn.com_jacobian(d0[:, 4:])       # the joints: the outputs after the 4th
        dc = (J @ d1[:, 4:, None])[..., 0]
    else:
        c = np.broadcast_to(vm.com_offset(np.zeros(0)), (len(psi), 3))
        dc = np.zeros_like(c)
    cz, sz = np.cos(psi), np.sin(psi)
    # d/ds [Rz(ψ) c] = Rz(ψ)(ψ' e3 × c + c')
    wx = -dpsi * c[:, 1] + dc[:, 0]
    wy = dpsi * c[:, 0] + dc[:, 1]
    v = d1[:, :3] - np.column_stack([cz * wx - sz * wy, sz * wx + cz * wy, dc[:, 2]])
    lim = sc.limits
    T = float(np.max(np.abs(v) / lim.base_velocity))
    T = max(T, float(np.max(np.abs(dpsi))) / float(lim.body_rate[2]))
    return max(T, lower_bound(vm, path))


def presolve_bound(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath) -> float:
    """Closed-form T from eq. (18), Lemma 2 thrust bounds and joint velocities (s)."""
    _, d1, d2 = _unit_derivs(path)
    a = d2[:, :3]
    x_max = np.inf  # x = 1/T²
    f_lo, f_hi = presolve_thrust(vm).interval  # Lemma 2's, or the necessary one (plan.lemma2)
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
    T = 1.0 / math.sqrt(x_max) if x_max > 0 else 0.0  # x_max = inf: nothing binds, T = 0
    T = max(T, lower_bound(vm, path))
    return T


def lower_bound(vm: VehicleModel, path: PiecewisePath) -> float:
    """Necessary T from joint velocities (exact: η̇ = η'/T within [lo, hi])."""
    if vm.k == 0:
        return 0.0
    d1 = _unit_derivs(path)[1][:, 4:]
    return float(np.max(np.maximum(d1 / vm.eta_vel_hi, d1 / vm.eta_vel_lo)))


def refine_intervals(profile: dict[str, np.ndarray], n: int) -> np.ndarray:
    """Which of the n − 1 control periods (between consecutive samples) the dense check must
    look inside, (n − 1,) bool, from the per-sample margins of each constraint (n,).

    Between two samples a smooth margin μ dips below the chord by at most |μ''|Δ²/8; the
    period's second differences (the largest of the neighbouring ones, ≈ |μ''|Δ²) bound that
    dip 8× over. A period is looked inside when μ could reach, between its ends, below its
    lowest sampled value (so each constraint's dense minimum is found) or within REFINE_ABS of
    0 (feasibility); a flat margin cannot (hover ends, a gripper held at its joint limit). Kinks of the margins (|·|, the minimum
    over components) are concave and cannot dip below the chord."""
    if not profile or n < 3:
        return np.ones(max(n - 1, 0), dtype=bool)
    mu = np.array(list(profile.values()))                            # (C, n)
    if mu.shape[1] != n or not np.all(np.isfinite(mu)):
        return np.ones(n - 1, dtype=bool)
    d2 = np.abs(mu[:, :-2] - 2.0 * mu[:, 1:-1] + mu[:, 2:])          # at samples 1 … n − 2
    at = np.concatenate([d2[:, :1], d2, d2[:, -1:]], axis=1)          # at every sample
    w = np.maximum(at[:, :-1], at[:, 1:])                             # per period
    w = np.maximum(w, np.maximum(np.concatenate([w[:, :1], w[:, :-1]], axis=1),
                                 np.concatenate([w[:, 1:], w[:, -1:]], axis=1)))
    low = np.minimum(mu[:, :-1], mu[:, 1:]) - w
    lowest = mu.min(axis=1, keepdims=True)
    return np.any((low < lowest - 1e-12) | ((low <= REFINE_ABS) & (w > 1e-12)), axis=0)


def _inside(s_all: np.ndarray, s_c: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """The samples of s_all strictly inside the flagged periods of the sorted samples s_c."""
    n = len(s_c)
    j = np.clip(np.searchsorted(s_c, s_all, side="right") - 1, 0, n - 2)
    gap = np.minimum(np.abs(s_all - s_c[j]), np.abs(s_c[j + 1] - s_all))
    return s_all[flags[j] & (gap > 1e-12)]


def _merge(base: Evaluation, extra: Evaluation) -> Evaluation:
    """One Evaluation over the samples of both (t concatenated; no kin, no profile)."""
    n0 = len(base.t)
    margins = dict(base.margins)
    for name, b in extra.margins.items():
        a = margins.get(name)
        if a is None or b.value < a.value:
            margins[name] = Margin(b.value, b.sample + n0, b.detail)
    return Evaluation(base.T, np.concatenate([base.t, extra.t]), margins, None)


class _Search:
    """Constraint evaluations of one segment at trial durations on the 1 ms grid, cached.

    The searches use the smallest normalized margin μ(T) (feasible ⇔ μ ≥ −TOL) to place trials
    (regula falsi in 1/T, safeguarded by bisection): the rate and input constraints scale
    roughly as 1/Tᵖ, p = 1 … 3, so a few trials find the 1 ms boundary that bisection needs ~12
    for. The answer is a boundary like bisection's: lo infeasible, hi = lo + 1 ms feasible.
    """

    def __init__(self, sc: SegmentConstraints, path: PiecewisePath, rate_hz: float,
                 t_max: float = T_MAX):
        self.sc, self.path, self.rate, self.count = sc, path, rate_hz, 0
        self.t_max = t_max  # s, the slowest duration the searches try (see slowest_duration)
        self.cache: dict[tuple, Evaluation] = {}
        self.partial: dict[tuple, object] = {}  # control-rate stage-1 states awaiting completion
        # control samples screened together with dense ones (`_dense`): T → (ev, base, pk)
        self.joint: dict[float, tuple] = {}
        # kinematic-only dense checks awaiting completion: T → (periods, ev, base, pk)
        self.dense_kin: dict[float, tuple] = {}
        self.periods: dict[float, np.ndarray] = {}  # T → periods its dense check looked inside

    def eval(self, T: float, density: int = 1, with_inputs: bool = True) -> Evaluation:
        """The Evaluation at T. Kinematic-only ones come from stage 1 of the flatness map
        (SegmentConstraints.screen: no `kin`); the full map and the inputs are computed only
        when asked for and the kinematic constraints hold. density > 1: see `_dense`."""
        key = (_key(T), density, with_inputs)
        if key not in self.cache:
            if density > 1:
                # kinematically infeasible at these samples: infeasible, nothing to evaluate
                kin = self.cache.get((_key(T), density, False))
                self.cache[key] = kin if with_inputs and kin is not None and not kin.feasible \
                    else self._dense(T, density, with_inputs)
                return self.cache[key]
            kin_key = (_key(T), density, False)
            if kin_key not in self.cache:
                s = control_samples(T, self.rate, density)
                self.cache[kin_key], _, self.partial[kin_key] = self._screen(T, s)
            ev = self.cache[kin_key]
            if with_inputs and ev.feasible:
                # a feasible stage 1 keeps its state until the inputs complete it: screened
                # alone (partial) or together with dense samples (`_dense`: joint)
                pk = self.partial.pop(kin_key, None)
                joint = self.joint.pop(_key(T), None)
                if joint is not None:
                    ev = self.sc.finish_split(*joint)[1]
                else:
                    assert pk is not None, f"stage-1 state at T = {T} s not kept"
                    ev = self.sc.finish(ev, pk)
            self.cache[key] = ev
        return self.cache[key]

    def _dense(self, T: float, density: int, with_inputs: bool) -> Evaluation:
        """The dense check at T: every `density`-th fraction of a control period (and at least
        MIN_DENSE_SAMPLES points over the segment), evaluated where it can matter.

        From the control-rate Evaluation at T each constraint's per-sample margin says which
        control periods the dense samples must look inside (`refine_intervals`): those where
        the margin could come down to its minimum over the samples (or to 0) between them,
        judged from its second differences. Elsewhere a smooth margin stays above that minimum,
        so the result equals evaluating every dense sample: same feasibility, same minimum per
        constraint. Short segments (< REFINE_MIN_PERIODS periods) are evaluated at every dense
        sample.

        When the control-rate Evaluation at T is not known yet but a dense check a little
        away is (the searches step by milliseconds), the periods that one looked inside are
        evaluated in the same flatness-map call as the control samples;
        any period the new margins call for beyond those is evaluated after. A short segment's
        dense and control-rate samples are all evaluated in one call."""
        s_all = np.union1d(control_samples(T, self.rate, density),
                           np.linspace(0.0, 1.0, MIN_DENSE_SAMPLES))
        s_c = control_samples(T, self.rate)
        n = len(s_c)
        short = n - 1 < REFINE_MIN_PERIODS
        pred = None
        if (_key(T), 1, with_inputs) not in self.cache:
            pred = np.ones(n - 1, dtype=bool) if short else self._predicted_periods(T, n)
        if pred is not None:
            got = self.dense_kin.pop(_key(T), None)
            if with_inputs and got is not None and np.array_equal(got[0], pred):
                _, ev, base, pk = got  # the kinematic-only dense check at T, to be completed
            else:
                s_pred = _inside(s_all, s_c, pred)
                ev, base, pk = self._screen(T, np.concatenate([s_c, s_pred]), n)
                self.cache.setdefault((_key(T), 1, False), base)
                if not with_inputs:
                    self.dense_kin[_key(T)] = (pred, ev, base, pk)
            if with_inputs and base.feasible and ev.feasible:
                ev, base = self.sc.finish_split(ev, base, pk)
                self.cache[(_key(T), 1, True)] = base
            elif base.feasible:  # the control-rate inputs may be asked for later (_binding)
                self.joint[_key(T)] = (ev, base, pk)
            # the kinematic verdict of these samples is settled when they include every period
            # the kinematic margins call for (even where an input limit fails); not at a
            # singularity (no kinematic margins)
            kin = {c: p for c, p in (base.profile or {}).items() if c in KINEMATIC}
            done = base.profile is not None and (short or not (refine_intervals(kin, n)
                                                              & ~pred).any())
            if not base.feasible:  # a control-rate sample violates: so does the dense check
                self._kin_known(T, density, ev, done)
                return base
            if short:
                return self._kin_known(T, density, ev, True)
            flags = refine_intervals(base.profile, n)
            self.periods[_key(T)] = flags
            more = flags & ~pred
            if not ev.feasible or not more.any():
                return self._kin_known(T, density, ev, done)
            s = _inside(s_all, s_c, more)
        else:
            base = self.eval(T, 1, with_inputs)
            if not base.feasible:
                # a control-rate sample already violates: so does the dense check
                return self._kin_known(T, density, base, False)
            if short:  # (a feasible evaluation has its profile)
                s, base = s_all, None
            else:
                flags = refine_intervals(base.profile, n)
                self.periods[_key(T)] = flags
                s = _inside(s_all, s_c, flags)
                if s.size == 0:
                    return self._kin_known(T, density, base, True)
            ev = base
        extra, _, pk = self._screen(T, s)
        if with_inputs and extra.feasible:
            extra = self.sc.finish(extra, pk)
        return self._kin_known(T, density, extra if ev is None else _merge(ev, extra), True)

    def _screen(self, T: float, s: np.ndarray, head: int | None = None):
        """Stage 1 of the flatness map at the samples s (SegmentConstraints.screen_split), counted:
        `count` is the number of these calls, the searches' cost (each evaluation starts with
        one; the inputs complete one)."""
        self.count += 1
        return self.sc.screen_split(self.path, T, s, head)

    def _kin_known(self, T: float, density: int, ev: Evaluation, complete: bool) -> Evaluation:
        """Returns ev, a dense check at T; what it says about the kinematic constraints alone
        is cached too when it settles them: a kinematic violation at any sample, or a check
        that looked at every sample the kinematic one would (`complete`: the periods the full
        margins call for include those the kinematic ones do). The searches then know that
        an input limit, not a kinematic one, fails there."""
        key = (_key(T), density, False)
        if key not in self.cache:
            kin = {n: m for n, m in ev.margins.items() if n in KINEMATIC}
            if complete or any(m.value < -TOL for m in kin.values()):
                self.cache[key] = Evaluation(ev.T, ev.t, kin, None)
        return ev

    def _predicted_periods(self, T: float, n: int) -> np.ndarray | None:
        """The control periods (n − 1,) a dense check at T will likely look inside: those of
        the nearest dense check within a quarter period of T (the samples sit at the same
        times t = i/rate; the path under them moves by less than |ΔT|·rate periods, and the
        margins change little), or None. `_dense` adds any period the margins at T call for."""
        if not self.periods:
            return None
        T0 = min(self.periods, key=lambda x: abs(x - T))
        if abs(T0 - T) > 0.25 / self.rate:
            return None
        w = self.periods[T0]
        out = np.ones(n - 1, dtype=bool)
        m = min(n - 1, len(w))
        out[:m] = w[:m]
        if m:
            out[m - 1] = True  # the last, partial period changes length with T
        return out

    def ok(self, T: float, density: int = 1, with_inputs: bool = True) -> bool:
        return self.eval(T, density, with_inputs).feasible

    def margin(self, ms: int, density: int = 1, with_inputs: bool = True) -> float:
        """The search's μ(T) + TOL at ms milliseconds: ≥ 0 exactly when feasible; −inf at a
        singularity. Position constraints (corridor, joint limits) barely depend on T and often
        sit at 0 (hover ends on a joint limit): while they hold, μ is taken over the others."""
        ev = self.eval(ms * MS, density, with_inputs)
        vals = [m.value for n, m in ev.margins.items() if n not in POSITION]
        pos = min((ev.margins[n].value for n in POSITION if n in ev.margins), default=np.inf)
        if pos < -TOL or not vals:
            return min(pos, *vals) + TOL if vals else pos + TOL
        return min(vals) + TOL

    def guess(self, ms: int, density: int, with_inputs: bool) -> float | None:
        """Where the rate limits would bind if each scaled as 1/Tᵖ (base and joint velocity
        p = 1; tilt, body rate, body torque p = 2), from the margins μ_c at ms: the largest of
        ms·(1 − μ_c)^(1/p) over those constraints (ms, float), or None."""
        ev = self.eval(ms * MS, density, with_inputs)
        best = None
        for name, p in SCALING:
            mg = ev.margins.get(name)
            if mg is None or not np.isfinite(mg.value) or mg.value >= 1.0:
                continue
            t = ms * (1.0 - mg.value) ** (1.0 / p)
            best = t if best is None else max(best, t)
        return best

    def known_infeasible_below(self, hi: int, density: int) -> int | None:
        """The largest ms < hi already evaluated infeasible at this density (kinematic-only
        infeasibility implies infeasibility)."""
        best = None
        for (T, d, _), ev in self.cache.items():
            ms = int(round(T / MS))
            if d == density and ms < hi and not ev.feasible and (best is None or ms > best):
                best = ms
        return best

    def _secant(self, pts: list[tuple[int, float, Evaluation]]) -> float | None:
        """Root estimate (ms) from the last two trials (ms, μ, Evaluation) of finite μ.

        Per constraint c (position constraints aside) the margin is fitted as
        1 − μ_c = K·T^(−p) through the two trials (p from them); the estimate is the largest
        root over the constraints (all must hold), else the root of μ on the line in 1/T."""
        fin = [x for x in pts if np.isfinite(x[1]) and x[0] > 0]
        if len(fin) < 2:
            return None
        (a, fa, ea), (b, fb, eb) = fin[-2], fin[-1]
        if a == b:
            return None
        best = None
        la_T, lb_T = math.log(a), math.log(b)
        for name, mb in eb.margins.items():
            ma = ea.margins.get(name)
            if name in POSITION or ma is None:
                continue
            va, vb = ma.value, mb.value
            if not (np.isfinite(va) and np.isfinite(vb)) or va >= 1.0 or vb >= 1.0 or va == vb:
                continue
            la, lb = math.log(1.0 - va), math.log(1.0 - vb)
            p = -(lb - la) / (lb_T - la_T)
            if p < 0.2:
                continue  # barely depends on T (e.g. a thrust margin near hover)
            root = b * math.exp(lb / p)
            best = root if best is None else max(best, root)
        if best is not None:
            return best
        if fa == fb:
            return None
        x = 1.0 / b - fb * (1.0 / a - 1.0 / b) / (fa - fb)
        return 1.0 / x if x > 0 else None

    def _point(self, ms: int, density: int, with_inputs: bool) -> tuple[int, float, Evaluation]:
        return ms, self.margin(ms, density, with_inputs), self.eval(ms * MS, density, with_inputs)

    def smallest_ms(self, lo: int, hi: int, density: int, with_inputs: bool = True) -> int:
        """Boundary search over integer milliseconds: lo infeasible (or a bound), hi feasible.

        Each trial is r rounded, r a root estimate from the last two evaluations (`_secant`),
        else the scaling guess from hi (see `guess`), else bisection; bisection
        too whenever three trials did not halve the bracket. Near the root the trials land on
        both sides of it and close the bracket."""
        pts = [self._point(t, density, with_inputs) for t in (lo, hi)
               if t > 0 and (_key(t * MS), density, with_inputs) in self.cache]
        widths = [hi - lo]
        while hi - lo > 1:
            r = self._secant(pts)
            if r is None or not lo < r <= hi:
                g = self.guess(hi, density, with_inputs)
                r = g if g is not None and lo < g <= hi else None
            stalled = len(widths) >= 4 and hi - lo > 0.5 * widths[-4]
            if r is None or stalled:
                t = (lo + hi) // 2
            else:
                t = min(max(int(math.floor(r + 0.5)), lo + 1), hi - 1)
            pt = self._point(t, density, with_inputs)
            pts.append(pt)
            if pt[1] >= 0:
                hi = t
            else:
                lo = t
            widths.append(hi - lo)
        return hi

    def descend(self, ms: int, density: int, with_inputs: bool = True) -> int:
        """From a feasible ms, the nearest boundary below: the smallest feasible ms' ≤ ms whose
        ms' − 1 is infeasible, found by steps of 1, 2, 4 … ms down (the last one to 1 ms), then
        the boundary search; 1 ms when even that is feasible."""
        hi, step = ms, 1
        while hi > 1:
            t = max(hi - step, 1)
            if not self.ok(t * MS, density, with_inputs):
                return self.smallest_ms(t, hi, density, with_inputs)
            hi, step = t, step * 2
        return hi

    def grow_until(self, T: float, density: int, with_inputs: bool = True,
                   fine: bool = False, first: float | None = None,
                   inputs_first: bool = False, top: int | None = None) -> float | None:
        """Smallest feasible T' ≥ T (ms grid): growth then the boundary search. The first three
        steps go to the root estimate (the secant through the last two trials, else the scaling
        guess, see `guess`); then the growth is ×1.5 per step, or with `fine` +1, +2, +4 … ms
        (a violation between samples needs only a little).

        inputs_first (a kinematic search, with_inputs False): at the first kinematically
        feasible trial the inputs are checked too; when an input limit fails there, that trial
        is returned without the kinematic boundary below it (the full boundary lies above).
        top: the largest ms tried (default T_MAX)."""
        ms = max(1, math.ceil(T / MS - 1e-9))
        start = ms

        def found(lo: int, hi: int) -> float:
            if inputs_first and not self.ok(hi * MS, density, True):
                return hi * MS
            return self.smallest_ms(lo, hi, density, with_inputs) * MS

        if first is not None and math.isfinite(first) and math.floor(first / MS) > ms:
            # a first trial above T (an estimate of where the limits bind): feasible there, the
            # boundary is searched in (T − 1 ms, first]; infeasible, the growth goes on from it
            start = min(int(math.floor(first / MS)), int(self.t_max / MS))
            if self.ok(start * MS, density, with_inputs):
                return found(ms - 1, start)
        elif self.ok(ms * MS, density, with_inputs):
            return ms * MS
        top = int(self.t_max / MS) if top is None else top
        if start > top:
            return None
        lo, step, n = start, 1, 0
        pts = [self._point(lo, density, with_inputs)]
        while lo < top:
            g = None
            if n < 3:  # the secant through the last two trials, else the scaling guess
                g = self._secant(pts)
                if g is None or g <= lo:
                    g = self.guess(lo, density, with_inputs)
            if g is not None and g > lo:
                hi = max(lo + 1, math.ceil(g - 1e-9))
                if not fine:
                    hi = min(hi, int(math.ceil(lo * 4.0)) + 1)
            else:
                hi = lo + step if fine else int(math.ceil(lo * 1.5)) + 1
            hi = min(hi, top)
            n += 1
            if self.ok(hi * MS, density, with_inputs):
                return found(lo, hi)
            pts.append(self._point(hi, density, with_inputs))
            lo, step = hi, step * 2
        return None


_AXIS = {"x": 0, "y": 1, "z": 2}  # the component labels of the per-axis constraints


def _violation(sc: SegmentConstraints, path: PiecewisePath | None, ev: Evaluation, name: str,
               mg) -> str:
    """The violated limit in physical units, e.g. "joint 'elbow' needs 6.31 N·m, limit 6.00 N·m"
    (the margin is normalized: value = limit·(1 − margin) for rate and input limits)."""
    vm, lim, label, over = sc.vm, sc.limits, mg.detail, -mg.value
    if not np.isfinite(over):
        return label
    if name in ("joint_torque", "joint_velocity", "joint_position"):
        # "elbow" (torque, velocity), "elbow lower", "elbow upper" (position)
        jname = label.removesuffix(" lower").removesuffix(" upper")
        if jname not in sc.names:
            return label
        j = sc.names.index(jname)
        rev = vm.desc.joints[j].kind == "revolute"
        if name in ("joint_torque", "joint_velocity"):
            lo, hi = ((vm.eta_effort_lo[j], vm.eta_effort_hi[j]) if name == "joint_torque"
                      else (vm.eta_vel_lo[j], vm.eta_vel_hi[j]))
            unit = ("N·m" if rev else "N") if name == "joint_torque" else \
                ("rad/s" if rev else "m/s")
            if lo == -hi:
                return f"joint '{jname}' needs {hi * (1 + over):.3g} {unit}, limit {hi:.3g} {unit}"
            what = "effort" if name == "joint_torque" else "velocity"
            return (f"joint '{jname}' goes {over:.3g} of a limit beyond its {what} limits "
                    f"[{lo:.3g}, {hi:.3g}] {unit}")
        half = (vm.eta_upper[j] - vm.eta_lower[j]) / 2
        return (f"joint '{jname}' goes {over * half:.3g} {'rad' if rev else 'm'} beyond its "
                f"{label[len(jname) + 1:]} limit")
    if name == "body_torque":
        L = sc.tau_max[_AXIS[label]]
        return f"the base needs {L * (1 + over):.3g} N·m about {label}_b, limit {L:.3g} N·m"
    if name in ("body_rate", "base_velocity"):
        L = (lim.body_rate if name == "body_rate" else lim.base_velocity)[_AXIS[label]]
        unit = "rad/s" if name == "body_rate" else "m/s"
        what = "body rate about " + label + "_b" if name == "body_rate" else label + " velocity"
        return f"{what} {L * (1 + over):.3g} {unit}, limit {L:.3g} {unit}"
    if name == "tilt":
        return f"{label} {lim.tilt * (1 + over):.3g} rad, limit {lim.tilt:.3g} rad"
    if name == "rotor_thrust":
        from .rotor_text import rotor_shortfall

        return rotor_shortfall(vm, label, mg.value)
    if name == "total_thrust":
        f = -over * sc.ft_max if label == "min" else sc.ft_max * (1 + over)
        return f"total thrust {f:.3g} N, allowed (0, {sc.ft_max:.3g}] N"
    if name == "corridor" and sc.boxes is not None and path is not None:
        s = float(ev.t[mg.sample] / ev.T) if ev.T > 0 else 0.0
        # the box of the sample's piece (one box: that one, for a path of any number of pieces)
        k = min(int(path.piece_of(np.array([s]))[0]), len(sc.boxes) - 1)
        b = sc.boxes[k]
        axis = _AXIS[label[0]]  # "x upper (tool)"
        half = max(float(b.hi[axis] - b.lo[axis]) / 2, 1e-9)
        side, _, body = label.partition(" (")
        return (f"the vehicle's {body.removesuffix(')') or 'base'} leaves corridor box {k + 1} by "
                f"{over * half:.3f} m on {side}")
    return label


_HINTS = {
    "joint_torque": "a static load along the path: choose waypoints whose path avoids that arm "
                    "configuration, or a stronger joint",
    "body_torque": "the arm's CoM offset along the path needs more base torque than allowed",
    "rotor_thrust": "the arm's CoM offset along the path needs more rotor thrust than allowed",
    "total_thrust": "the vehicle is too heavy for its rotors",
    "corridor": "the path leaves the corridor even when flown slowly: add or widen boxes",
    "joint_position": "the path leaves the joint limits",
}
_HINTS_NO_ARM = {  # a vehicle without an arm: its CoM offset is fixed, so is its static load
    "body_torque": "the base's CoM offset needs more base torque than allowed, even at hover",
    "rotor_thrust": "the vehicle's weight and CoM offset need more rotor thrust than allowed, "
                    "even at hover",
}


def slowest_duration(T_estimate: float, rate_hz: float) -> tuple[float, str]:
    """The slowest duration the search considers for a segment (s), and how it was chosen:
    max(T_MAX, CAP_FACTOR × T_estimate), at most MAX_SEGMENT_SAMPLES samples at rate_hz."""
    derived = CAP_FACTOR * T_estimate
    by_samples = MAX_SEGMENT_SAMPLES / rate_hz
    if derived <= T_MAX:
        return T_MAX, f"the slowest considered: at least {T_MAX:.0f} s"
    if derived <= by_samples:
        return derived, (f"the slowest considered: {CAP_FACTOR:g} × the velocity-limit estimate "
                         f"{T_estimate:.4g} s")
    T = max(T_MAX, by_samples)
    return T, f"the slowest considered: {MAX_SEGMENT_SAMPLES} samples at {rate_hz:g} Hz"


def _infeasible(waypoint: str, ev: Evaluation, sc: SegmentConstraints | None = None,
                path: PiecewisePath | None = None, cap: str = "slowest considered"
                ) -> InfeasibleError:
    """The binding constraint at the slowest duration considered: which, where, by how much, and
    a hint (slowing down does not help, so the violation is static)."""
    name = ev.binding
    mg = ev.margins[name]
    t = float(ev.t[mg.sample])
    amount = f"{_violation(sc, path, ev, name, mg)} " if sc is not None else ""
    if "samples at" in cap:  # the sample budget, not the physics, ended the search
        hint = "split the move with intermediate waypoints, or lower rate_hz, to fly it slower"
    else:
        hints = _HINTS_NO_ARM if sc is not None and sc.vm.k == 0 else {}
        hint = hints.get(name) or _HINTS.get(name, "slowing down does not help")
    return InfeasibleError(waypoint, name,
                           f"violated even at T = {ev.T:.0f} s ({cap}): "
                           f"{amount}({mg.detail} margin {mg.value:+.3g}) at t = {t:.2f} s "
                           f"(s = {t / ev.T:.3f} of the segment): {hint}")


def solve(vm: VehicleModel, sc: SegmentConstraints, path: PiecewisePath, rate_hz: float,
          mode: str, waypoint: str, T_toppra: float | None = None) -> TemporalResult:
    """Choose T for one segment. Raises InfeasibleError naming the binding constraint.

    presolve: bracket (`_presolve`: the paper's bound, grown until every constraint holds at
    the dense samples); optimal: then the boundary search below it (`_exact`) and the dense
    re-check (`_dense_recheck`)."""
    T_ps = presolve_bound(vm, sc, path)
    T_rate = rate_estimate(vm, sc, path)
    t_max, cap = slowest_duration(max(T_ps, T_rate), rate_hz)
    search = _Search(sc, path, rate_hz, t_max)
    # d: the sampling the searches run on. A short segment (fewer than REFINE_MIN_PERIODS
    # control periods) is searched on the dense samples directly: there they cost about as
    # much as the control-rate ones (call overhead), they include them, and the dense re-check
    # then holds by construction.
    d = DENSE if max(T_ps, T_rate) * rate_hz < REFINE_MIN_PERIODS else 1
    T_full, T_ps_ok = _presolve(search, sc, path, waypoint, T_ps, T_rate, d, cap)
    T_lo = max(lower_bound(vm, path), T_toppra or 0.0)
    T = T_ps_ok
    if mode != "presolve":
        T = _exact(search, T_full, T_lo, d)
        T = _dense_recheck(search, T, T_ps_ok)
    ev = search.eval(T, DENSE)
    return TemporalResult(T, T_ps_ok, T_lo, ev, search.count, _binding(search, T, ev))


def _presolve(search: _Search, sc: SegmentConstraints, path: PiecewisePath, waypoint: str,
              T_ps: float, T_rate: float, d: int, cap: str) -> tuple[float, float]:
    """Paper IV.D: from the closed-form bound, heuristic growth for the kinematic rate
    constraints (on a short segment the inputs are looked at from the first kinematically
    feasible trial: short, aggressive moves are often bound by body torque, and there a check
    costs about the same), then growth until every constraint holds at the search's samples
    (T_full) and on the dense re-check (T_ps_ok, the presolve duration). Raises
    InfeasibleError when no T up to the search's slowest (`cap` says which) is feasible."""
    T_kin = search.grow_until(max(T_ps, MS), d, with_inputs=False, first=0.998 * T_rate,
                              inputs_first=d == DENSE)
    if T_kin is None:
        # (kinematically infeasible there: the inputs are not computed)
        raise _infeasible(waypoint, search.eval(search.t_max), sc, path, cap)
    T_full = search.grow_until(T_kin, d)
    T_ps_ok = search.grow_until(T_full, DENSE, fine=True) if T_full is not None else None
    if T_ps_ok is None:
        raise _infeasible(waypoint, search.eval(search.t_max, DENSE), sc, path, cap)
    return T_full, T_ps_ok


def _exact(search: _Search, T_full: float, T_lo: float, d: int) -> float:
    """The boundary below a feasible T_full at the search's samples: the smallest T on the
    1 ms grid whose T − 1 ms is infeasible. Bracket: hi = T_full, lo the largest duration known
    infeasible below it, else the necessary joint-velocity (and TOPPRA) bound T_lo.

    When nothing below T_full is known infeasible (the closed-form bound held at once), T_full −
    1 ms is tried first: eq. (18) is exact where the thrust or the tilt binds, and a margin
    that is −inf below its boundary (free fall) gives the trials nothing to place them by."""
    hi_ms = int(round(T_full / MS))
    lo_ms = search.known_infeasible_below(hi_ms, d)
    if lo_ms is None and hi_ms > 1 and not search.ok((hi_ms - 1) * MS, d):
        lo_ms = hi_ms - 1
    known = lo_ms is not None  # lo evaluated infeasible (not only a bound)
    if lo_ms is None:
        lo_ms = max(0, int(math.floor(T_lo / MS * (1 - 1e-9))) - 1)
    lo_key = (_key(lo_ms * MS), d, False)
    if search.ok(lo_ms * MS, d, with_inputs=False) if known else \
            lo_key in search.cache and search.cache[lo_key].feasible:
        # lo fails an input limit only: the boundary is an input one, in (lo, hi]
        T = search.smallest_ms(lo_ms, hi_ms, d) * MS
    else:
        # kinematic constraints first (stage 1 of the flatness map only: cheap), stepping
        # down while they still hold just below (non-monotone grids, or a lower bound
        # that sampling undercuts), then the inputs at that boundary
        Tk = search.smallest_ms(lo_ms, hi_ms, d, with_inputs=False) if hi_ms - lo_ms > 1 \
            else hi_ms
        Tk = search.descend(Tk, d, with_inputs=False)
        T = Tk * MS if search.ok(Tk * MS, d) else search.smallest_ms(Tk, hi_ms, d) * MS
    return search.descend(int(round(T / MS)), d) * MS


def _dense_recheck(search: _Search, T: float, T_cap: float | None) -> float | None:
    """Grow T until nothing is violated between the samples either (the 10× dense check);
    capped by T_cap (a duration known to pass it), None when no T ≤ T_cap does."""
    Td = search.grow_until(T, DENSE, fine=True)
    if T_cap is None:
        return Td
    return min(Td, T_cap) if Td is not None else T_cap


def certify(sc: SegmentConstraints, path: PiecewisePath, rate_hz: float, T_guess: float,
            T_cap: float, T_objective: float = 0.0) -> TemporalResult | None:
    """The certificate of a path another stage shaped (the optimal mode's optimizer): the same
    exact dilation search and 10× dense re-check as `solve`, independent of whatever the
    optimizer believed. Bracket around T_guess (feasible there: the boundary below; else growth
    up to T_cap), then the boundary search and the dense re-check. T_objective: a longer
    duration the objective prefers (kinetic energy); it is taken when it passes the dense check.
    Returns None when nothing up to T_cap passes (the caller keeps the presolve)."""
    search = _Search(sc, path, rate_hz)
    d = DENSE if T_guess * rate_hz < REFINE_MIN_PERIODS else 1
    ms = max(1, math.ceil(T_guess / MS - 1e-9))
    cap_ms = int(math.floor(T_cap / MS + 1e-9))
    if ms > cap_ms:
        return None
    if search.ok(ms * MS, d):
        T = search.descend(ms, d) * MS
    else:
        T = search.grow_until(ms * MS, d, fine=True, top=cap_ms)
        if T is None:
            return None
        T = search.descend(int(round(T / MS)), d) * MS
    T = search.grow_until(T, DENSE, fine=True, top=cap_ms)
    if T is None:
        return None
    T_obj = min(math.ceil(T_objective / MS - 1e-9), cap_ms) * MS
    if T_obj > T and search.ok(T_obj, DENSE):
        T = T_obj
    ev = search.eval(T, DENSE)
    return TemporalResult(T, T_cap, 0.0, ev, search.count, _binding(search, T, ev))


def _binding(search: _Search, T: float, ev: Evaluation) -> str:
    """The constraint that T − 1 ms violates (what limits T): the most violated one of an
    evaluation there that the search already made (control rate first, then dense; each is
    a violation at a dense sample, as the dense samples include the control-rate ones); else
    (a presolve duration from the closed-form bound, feasible at once) the smallest margin."""
    below_key = _key(T - MS)
    if T > MS:
        for density in (1, DENSE):
            for with_inputs in (True, False):
                below = search.cache.get((below_key, density, with_inputs))
                if below is not None and not below.feasible:
                    return min(below.violations(), key=lambda n: below.margins[n].value)
    return ev.binding

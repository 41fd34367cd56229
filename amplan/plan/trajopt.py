"""Optimal mode (paper §IV.C, its NLP): the timing of one segment along its path, and its duration.

The segment's path is σ_u(s) = Γ(β(s)) (`amplan.plan.timelaw`): Γ the geometric path (with one
corridor box the straight segment between the hover ends in flat-output space, which lies in
the box and the joint limits; with several boxes the spatial stage's path through them), β a
time law, a clamped quintic B-spline on P uniform pieces (C⁴: jerk → body rates and snap → body
torques stay continuous; σ_u hovers at both ends). The unknowns are β's coefficients c and the
duration T; the objective is the paper's, traverse time plus weighted kinetic energy,

    J = T + w·E,   E = ∫₀ᵀ σ̇ᵀ W σ̇ dt = Q/T,   Q = ∫₀¹ σ_u'ᵀ W σ_u' ds,

W the planner weights (eq. 14a), w the mission's `planner.objective.kinetic_energy`. Every
Table I constraint is evaluated by the certificate's own evaluator
(`SegmentConstraints.value_table`) at PER_PIECE samples a piece.

Method: a trust-region sequential linear-quadratic program on (c, log T):
- a trial point is evaluated in one call of the evaluator with a forward step of the dilation
  (its margins and their derivative in log T); an accepted one gets, in one more call, a
  forward step on each of the five time jets of β at every sample, b_j = β⁽ʲ⁾(s)/Tʲ: the
  margins' derivatives with respect to the jets, chained to c (the basis' derivatives at the
  samples, linear) and to log T (a dilation only rescales the jets: ∂b_j/∂log T = −j·b_j);
- the step minimizes the linearized J plus a penalty on the largest linearized violation (an ℓ∞
  slack) with a proximal term on the jets' relative change (`jet_metric`, Levenberg–Marquardt
  on its weight), subject to 0 ≤ c ≤ 1 (β stays on Γ); the margins below SELECT_BELOW are
  linearized, the QP (DAQP, a dual active-set solver for small dense QPs) starts from those
  below CORE and the local minima and adds the ones its step would violate;
- a step is kept when the merit J/J₀ + PENALTY·max violation decreased by at least a tenth of
  what the model predicted;
- after convergence, samples are added where a margin dips between the samples (`_exchange`,
  EXCHANGE_ROUNDS rounds) and the loop resumes from the point reached.
The start is the best of a few ramp–cruise–ramp time laws (`ramp`: speed ramps up over a
fraction ρ of the duration, cruises, ramps down; along Γ's "time at the velocity limits",
`_progress`) at its dilation to the feasibility boundary (`_boundary`: Newton steps on log T with
a 1/Tᵖ model of every margin, p from its own derivative). The result's duration is only a
proposal: `temporal.certify` decides, exactly as for any other path, and the planner keeps the
presolve when it is not better.
"""
from __future__ import annotations

import ctypes
import logging
import math
from dataclasses import dataclass

import numpy as np

from ..mission.types import Objective
from .constraints import SegmentConstraints
from .poly import PiecewisePath
from .timelaw import NJ, Basis, Curve, Line, basis

log = logging.getLogger(__name__)
PIECES = 20            # pieces of the time law
PER_PIECE = 4          # samples a piece at which every constraint is evaluated
DEG, MULT = 9, 1
SELECT_BELOW = 0.5     # margins below this are linearized …
THRUST_GAP = 2e-3      # the optimizer's total thrust margin (share of Σ f_max) above 0
ROTOR_RESERVE = 0.05   # … and its rotor-thrust margin (share of f_max): the flight controller's
                       # feedback needs thrust beyond the plan's (`_Model.offset`)
CORE = 0.05            # … and those below this (and local minima) start each QP
MAX_ITERATIONS = 40
PENALTY = 10.0         # merit per unit of the largest violation (normalized margins)
MU0, MU_MIN, MU_MAX = 1.0, 1e-3, 1e6   # proximal weight on the jet metric (`jet_metric`)
TOL = 1e-4             # converged: predicted decrease of the merit below this
RAMPS = (0.12, 0.22, 0.35, 0.5)
EXCHANGE_ROUNDS = 2    # rounds of samples added where the margins dip between them (`_exchange`)
FINE = 4               # … found on a grid this many times denser   # ramp fractions of the starting time laws
INF = 1e30  # DAQP's infinity


@dataclass(frozen=True, eq=False)
class OptResult:
    """What the optimizer proposes for one segment.

    path: the unit-time path (degree-9 pieces, C⁴), T its duration at the optimizer's own
    samples (s), energy E at T, status ("converged" | "iteration limit" | "stalled: …" |
    "failed: …"), iterations (steps), evaluations (evaluator calls), box_of_piece, constraints
    (the segment's SegmentConstraints with one box per piece of `path`: the certificate's)."""

    path: PiecewisePath | None
    T: float
    energy: float
    status: str
    iterations: int
    evaluations: int
    box_of_piece: tuple[int, ...] = ()
    constraints: SegmentConstraints | None = None


@dataclass(frozen=True, eq=False)
class _Point:
    """c (n,), T, the jets b (5, N) of β, margins g (N, C), the energy Q, J and the merit;
    dlogT (N, C) = ∂g/∂log T, and the margins' derivatives G (5, N, C) w.r.t. the jets (None
    until `_Model.complete`: a trial point needs g, a dilation only dlogT)."""

    c: np.ndarray
    T: float
    b: np.ndarray
    g: np.ndarray
    dlogT: np.ndarray
    Q: float
    J: float
    merit: float
    G: np.ndarray | None = None


class _Model:
    """One segment's problem: the evaluator, β's basis, Γ, the objective."""

    def __init__(self, sc: SegmentConstraints, bas: Basis, geom, weights: np.ndarray,
                 w_energy: float):
        self.sc, self.bas, self.geom, self.w = sc, bas, geom, float(w_energy)
        self.W = np.asarray(weights, dtype=float)
        n = bas.n
        fixed = np.zeros(n, dtype=bool)
        k = geom.fixed_ends
        fixed[:k] = fixed[-k:] = True
        self.free = np.flatnonzero(~fixed)
        self.samples(bas.s)
        self.c_fixed = np.where(np.arange(n) < n // 2, 0.0, 1.0) * fixed
        self.evaluations = 0
        self.J0 = 1.0
        self._gram = None
        # the optimizer keeps the total thrust THRUST_GAP above its bounds: at zero thrust
        # (free fall) the flatness map is singular; and every rotor ROTOR_RESERVE below its
        # f_max: a plan whose rotors reach f_max leaves the feedback nothing (hex_inspect's
        # climb saturated its rotors for 3.5 s in verify and missed the 150 mm tolerance)
        # (at most the rotors' margin at the hover ends, which no time law changes; `_reserve`)
        names = [name for name, _ in sc.table_columns]
        self.offset = np.array([THRUST_GAP if n == "total_thrust" else 0.0 for n in names])
        self._rotor = np.array([n == "rotor_thrust" for n in names])
        self._reserved = not self._rotor.any()

    def samples(self, s: np.ndarray) -> None:
        """Evaluate the constraints at s (sorted, both ends included)."""
        self.s = np.asarray(s, dtype=float)
        self.N = self.bas.matrices(self.s) if self.s is not self.bas.s else self.bas.N
        self.Nt = np.ascontiguousarray(self.N[:, :, self.free].transpose(1, 0, 2))  # (N, 5, nf)

    def coefficients(self, c_free: np.ndarray) -> np.ndarray:
        c = self.c_fixed.copy()
        c[self.free] = c_free
        return c

    def energy(self, c: np.ndarray, derivs: bool = False):
        """Q = ∫ σ_u'ᵀWσ_u' ds (quadrature) and, with derivs, its gradient and a Gauss–Newton
        Hessian in c (on a line, Γ' = Δσ: Q = ΔσᵀWΔσ · cᵀGc exactly, G the Gram matrix of β')."""
        bas = self.bas
        if isinstance(self.geom, Line):
            if self._gram is None:
                d = self.geom.d
                self._gram = float(d @ (self.W * d)) * np.einsum("n,ni,nj->ij", bas.wq,
                                                                 bas.Nq[1], bas.Nq[1])
            Gc = self._gram @ c
            return float(c @ Gc) if not derivs else (float(c @ Gc), 2.0 * Gc, 2.0 * self._gram)
        beta, db = bas.Nq[0] @ c, bas.Nq[1] @ c
        g = self.geom.gamma(beta, 3)
        q = np.einsum("ni,i,ni->n", g[1], self.W, g[1])
        Q = float(bas.wq @ (q * db * db))
        if not derivs:
            return Q
        dq = 2.0 * np.einsum("ni,i,ni->n", g[2], self.W, g[1])
        grad = (bas.wq * dq * db * db) @ bas.Nq[0] + (2.0 * bas.wq * q * db) @ bas.Nq[1]
        hess = 2.0 * np.einsum("n,ni,nj->ij", bas.wq * q, bas.Nq[1], bas.Nq[1])
        return Q, grad, hess

    def J(self, Q: float, T: float) -> float:
        return T + (self.w * Q / T if self.w > 0 else 0.0)

    def evaluate(self, c: np.ndarray, T: float, full: bool = False) -> _Point | None:
        """The point (c, T): its margins and their derivative in log T (a forward step of the
        dilation, from one evaluator call), with full the jet derivatives too (`complete`), or
        None at a singularity (free fall)."""
        b = np.einsum("dnk,k->dn", self.N, c) * (T ** -np.arange(NJ, dtype=float))[:, None]
        e = 1e-6
        tab = self._table(np.stack([b, b * np.exp(-e * np.arange(NJ))[:, None]]))
        if tab is None:
            return None
        if not self._reserved:
            self._reserve(tab[0])
        g = tab[0] - self.offset
        Q = self.energy(c) if self.w > 0 else 0.0
        pt = self._point(c, T, b, g, (tab[1] - tab[0]) / e, Q)
        return self.complete(pt) if full else pt

    def _reserve(self, g: np.ndarray) -> None:
        """The rotor reserve: ROTOR_RESERVE, or less where a rotor's margin at the hover ends
        (g's first and last samples) is smaller."""
        ends = float(np.min(g[[0, -1]][:, self._rotor]))
        self.offset[self._rotor] = min(ROTOR_RESERVE, max(ends - TOL, 0.0))
        self._reserved = True

    def _point(self, c, T, b, g, dlogT, Q, G=None) -> _Point:
        J = self.J(Q, T)
        viol = max(0.0, -float(g.min()))
        return _Point(c, T, b, g, dlogT, Q, J, J / self.J0 + PENALTY * viol, G)

    def complete(self, pt: _Point) -> _Point | None:
        """pt with the margins' jet derivatives G (a forward step on each jet, one evaluator
        call) and its merit on the current scale J₀. Next to free fall (a thrust near zero: a
        fast descent) a forward step on the acceleration can cross it: then that one is taken
        backwards."""
        b = pt.b
        h = 1e-6 * np.maximum(np.abs(b).max(axis=1), 1e-9)
        for _ in range(2):
            B = np.repeat(b[None], NJ, axis=0)
            B[np.arange(NJ), np.arange(NJ)] += h[:, None]
            tab = self._table(B)
            if tab is not None:
                break
            h[2] = -h[2]
        else:
            return None
        G = (tab - (pt.g + self.offset)[None]) / h[:, None, None]
        return self._point(pt.c, pt.T, b, pt.g, pt.dlogT, pt.Q, G)

    def margins_at(self, c: np.ndarray, T: float, s: np.ndarray) -> np.ndarray | None:
        """The margins (len(s), C) of (c, T) at s (any samples), or None (singular)."""
        b = np.einsum("dnk,k->dn", self.bas.matrices(s), c) * (T ** -np.arange(NJ, dtype=float))[:, None]
        tab = self._table(b[None], s)
        return None if tab is None else tab[0] - self.offset

    def _table(self, B: np.ndarray, s: np.ndarray | None = None) -> np.ndarray | None:
        """The value tables (k, N, C) at k sets of jets B (k, 5, N) of β, at the model's
        samples or at s, from one evaluator call (None: singular)."""
        k, _, N = B.shape
        Bf = B.transpose(1, 0, 2).reshape(NJ, -1)
        jets = self.geom.jets(Bf)                                         # (5, kN, n_out)
        jets = jets.transpose(1, 0, 2).reshape(jets.shape[1], -1)
        if isinstance(self.geom, Curve):
            place = np.clip(Bf[0], 0.0, 1.0)
        else:
            place = np.tile(self.s if s is None else s, k)
        self.evaluations += 1
        tab = self.sc.value_table(jets, place, self.geom.breaks)
        return None if tab is None else tab.reshape(k, N, -1)

    def jet_metric(self, pt: _Point) -> np.ndarray:
        """M (n_free + 1, n_free + 1): Σ_j mean over the samples of (Δb_j/s_j)² for a step
        (Δc, Δlog T), s_j the largest |b_j| (the proximal term that keeps each jet's change
        small relative to its size: the margins are far from linear in large jet changes)."""
        Tp = pt.T ** -np.arange(NJ, dtype=float)
        N = self.N[:, :, self.free] * Tp[:, None, None]               # (5, N, nf)
        a = np.concatenate([N, (-np.arange(NJ)[:, None] * pt.b)[:, :, None]], axis=2)
        scale = np.maximum(np.abs(pt.b).max(axis=1), 1e-12)
        scale[0] = 1.0
        a = a / (scale[:, None, None] * math.sqrt(pt.b.shape[1]))
        return np.einsum("jnk,jnl->kl", a, a)


@dataclass(frozen=True, eq=False)
class _Local:
    """The step's model at a point: objective H, f (on Δc_free, Δlog T, slack), the jet metric
    M, the variables' bounds lo, hi; the linearized margins below SELECT_BELOW (hover ends
    excluded: fixed) as a mask cand (N, C), their derivatives GT (5, N, C) w.r.t. the jets'
    s-derivatives and aT (N, C) w.r.t. log T; core (N, C): the rows the QP starts with (those
    below CORE and each constraint's local minima over the samples); viol0 the largest
    violation."""

    H: np.ndarray
    f: np.ndarray
    M: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    g: np.ndarray
    cand: np.ndarray
    core: np.ndarray
    GT: np.ndarray
    aT: np.ndarray
    viol0: float


def _local(model: _Model, pt: _Point) -> _Local:
    nf = len(model.free)
    nv = nf + 2
    J0, T, w = model.J0, pt.T, model.w
    H = np.zeros((nv, nv))
    f = np.zeros(nv)
    wQ = w * pt.Q / T
    H[nf, nf] = (T + wQ) / J0
    f[nf] = (T - wQ) / J0
    if w > 0:
        _, grad, hess = model.energy(pt.c, derivs=True)
        fr = model.free
        H[:nf, :nf] += w * hess[np.ix_(fr, fr)] / (T * J0)
        f[:nf] = w * grad[fr] / (T * J0)
    f[-1] = PENALTY
    c = pt.c[model.free]
    g = pt.g
    cand = g < SELECT_BELOW
    cand[0] = cand[-1] = False
    below = np.vstack([g[:1], g[:-1]])
    above = np.vstack([g[1:], g[-1:]])
    core = cand & ((g < CORE) | ((g <= below) & (g <= above)))
    j = np.arange(NJ, dtype=float)
    GT = pt.G * (T ** -j)[:, None, None]
    aT = -np.einsum("j,jnc,jn->nc", j, pt.G, pt.b)
    return _Local(H, f, model.jet_metric(pt), np.concatenate([-c, [-0.7, 0.0]]),
                  np.concatenate([1.0 - c, [0.7, INF]]), g, cand, core, GT, aT,
                  max(0.0, -float(g.min())))


def _qp(model: _Model, loc: _Local, mu: float):
    """The step (Δc_free, Δlog T, slack) with proximal weight mu on the jet metric, and the
    model's predicted merit decrease, or None. Constraint generation: the QP starts with the
    core rows, the rows the step would violate are added and it is solved again."""
    import daqp

    nf = len(model.free)
    nv = nf + 2
    Hp = loc.H.copy()
    Hp[:-1, :-1] += mu * loc.M
    Hp[np.arange(nv), np.arange(nv)] += 1e-9
    use = loc.core.copy()
    for _ in range(6):
        ni, ci = np.nonzero(use)
        A = np.empty((len(ni), nv))
        A[:, :nf] = np.einsum("jm,mjk->mk", loc.GT[:, ni, ci], model.Nt[ni])
        A[:, nf] = loc.aT[ni, ci]
        A[:, -1] = 1.0
        bu = np.concatenate([loc.hi, np.full(len(ni), INF)])
        bl = np.concatenate([loc.lo, -loc.g[ni, ci]])
        v, _, flag, _ = daqp.solve(Hp, loc.f, A, bu, bl, np.zeros(len(bu), dtype=ctypes.c_int))
        if flag < 1:
            return None
        v = np.asarray(v)
        if not np.all(np.isfinite(v)):
            return None
        db = np.einsum("njk,k->nj", model.Nt, v[:nf])                  # the jets' change
        lin = loc.g + np.einsum("jnc,nj->nc", loc.GT, db) + loc.aT * v[nf] + v[-1]
        more = loc.cand & ~use & (lin < -1e-9)
        if not more.any():
            break
        use |= more
    H = loc.H
    quad = loc.f[:-1] @ v[:-1] + 0.5 * v[:-1] @ H[:-1, :-1] @ v[:-1]
    pred = -quad + PENALTY * (loc.viol0 - max(v[-1], 0.0))
    return v, pred


def _run(model: _Model, pt: _Point, max_iter: int):
    """The loop from pt (Levenberg–Marquardt on the proximal weight): (point, status,
    iterations)."""
    mu, nu, it, status = MU0, 2.0, 0, "iteration limit"
    small = 0
    nf = len(model.free)
    loc = None
    while it < max_iter:
        it += 1
        loc = _local(model, pt) if loc is None else loc
        got = _qp(model, loc, mu)
        if got is None:
            mu *= 4.0
            if mu > MU_MAX:
                status = "stalled: no step"
                break
            continue
        v, pred = got
        if pred < TOL:
            status = "converged"
            break
        c2 = pt.c.copy()
        c2[model.free] += v[:nf]
        pt2 = model.evaluate(c2, pt.T * math.exp(v[nf]))
        if pt2 is not None and pt2.g.min() < -1e-7:
            # the step's curvature left violations: the dilation that mends them (one Newton
            # step of `_boundary`), when that is the better point
            d = _dilation(pt2)
            pt3 = model.evaluate(c2, pt2.T * math.exp(d)) if d is not None and 0 < d < 0.5 else None
            if pt3 is not None and pt3.merit < pt2.merit:
                pt2 = pt3
        ared = -math.inf if pt2 is None else pt.merit - pt2.merit
        ratio = ared / pred
        log.debug("it %d T %.4f merit %.6f mu %.3g pred %.3g ared %.3g min g %.3g dl %.3g", it,
                  pt.T, pt.merit, mu, pred, ared, float(pt.g.min()), v[nf])
        if ratio > 0.1:
            pt2 = model.complete(pt2)  # accepted: its jet derivatives for the next step
        if ratio > 0.1 and pt2 is not None:
            pt, loc = pt2, None
            small = small + 1 if ared < 10 * TOL else 0
            if small >= 3:
                status = "converged"
                break
            mu = max(mu * max(1 / 3, 1 - (2 * min(ratio, 1.0) - 1) ** 3), MU_MIN)
            nu = 2.0
        else:
            mu *= nu
            nu *= 2.0
            if mu > MU_MAX:
                status = "converged"
                break
    return pt, status, it


def _exchange(model: _Model, pt: _Point) -> np.ndarray | None:
    """The samples with the points added where a margin of pt has a local minimum below CORE
    between them (on a grid FINE times denser: the margins dip between the samples, by a few
    percent of a torque limit at a break's neighbourhood), or None when none is lower there
    than at the samples (the exchange method of semi-infinite programming)."""
    s = model.s
    fine = np.unique(np.concatenate([s[:-1, None] + np.diff(s)[:, None] * np.arange(1, FINE)[None]
                                     / FINE, ]).ravel())
    g = model.margins_at(pt.c, pt.T, fine)
    if g is None:
        return None
    floor = min(float(pt.g.min()), 0.0) + TOL
    lo = (g[1:-1] <= g[:-2]) & (g[1:-1] <= g[2:]) & (g[1:-1] < CORE) & (g[1:-1] < floor)
    i = np.unique(np.nonzero(lo)[0]) + 1
    if len(i) == 0:
        return None
    return np.union1d(s, fine[i])


def _dilation(pt: _Point) -> float | None:
    """The change of log T that brings the smallest margin to zero, every margin modelled as
    1 − k/Tᵖ with p from its own derivative at pt (exact for a pure power law); 0 when no
    margin depends on T, None when a violated one does not."""
    g, a = pt.g, pt.dlogT
    ok = (a > 1e-12) & (g < 0.999)
    if np.any((g < -1e-9) & ~ok):
        return None
    if not ok.any():
        return 0.0
    p = a[ok] / (1.0 - g[ok])
    return float(np.max(np.log(1.0 - g[ok]) / p))


def _boundary(model: _Model, c: np.ndarray, T: float, pt: _Point | None = None,
              steps: int = 8) -> _Point | None:
    """The dilation of c to its feasibility boundary at the samples (within 1e-4 in log T,
    feasible side): Newton steps on log T with every margin modelled as 1 − k/Tᵖ (p from its
    own derivative), the smallest T at which all of them hold. None when no T is feasible."""
    for _ in range(steps):
        if pt is None or pt.T != T:
            pt = model.evaluate(c, T)
        if pt is None:
            T *= 1.5
            continue
        d = _dilation(pt)
        if d is None:
            return None  # a violation no dilation mends
        d = min(max(d, -0.7), 0.7)
        if abs(d) < 1e-4 and pt.g.min() >= 0:
            return pt
        T *= math.exp(d + (2e-5 if d > 0 else 0.0))
    pt = model.evaluate(c, T) if pt is None or pt.T != T else pt
    return pt if pt is not None and pt.g.min() >= -1e-9 else None


def ramp(rho: float, s: np.ndarray) -> np.ndarray:
    """A time law F(s) from 0 to 1 whose speed ramps up over [0, ρ] (smoothstep), cruises
    at 1/(1 − ρ) and ramps down over [1 − ρ, 1]."""
    s = np.asarray(s, dtype=float)
    vc = 1.0 / (1.0 - rho)

    def up(x):  # ∫₀ˣ smoothstep = x³ − x⁴/2, scaled to the ramp
        x = np.clip(x, 0.0, 1.0)
        return vc * rho * (x ** 3 - 0.5 * x ** 4)

    mid = vc * (rho / 2 + np.clip(s, rho, 1 - rho) - rho)
    out = np.where(s < rho, up(s / rho), mid)
    return np.where(s > 1 - rho, 1.0 - up((1.0 - s) / rho), out)


def _progress(geom, limits: np.ndarray, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Γ's parameter u against its normalized "time at the velocity limits" L(u) ∈ [0, 1]
    (∫ max_i |Γ_i'|/v_i du): (L, u) on n + 1 points, for inverting."""
    u = np.linspace(0.0, 1.0, n + 1)
    d1 = geom.gamma(u, 2)[1]
    rate = np.max(np.abs(d1) / limits[None, :len(d1[0])], axis=1)
    L = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(u))])
    return (L / L[-1] if L[-1] > 0 else u), u


def _speed_limits(sc: SegmentConstraints) -> np.ndarray:
    """Per flat output the velocity limit used to weigh the template's progress: base velocity
    for p_ec, the yaw body rate for ψ, the joint velocity limits."""
    lim = sc.limits
    return np.concatenate([np.asarray(lim.base_velocity, dtype=float),
                           [float(lim.body_rate[2])], np.asarray(sc.vm.eta_vel, dtype=float)])


def _start(model: _Model, T_init: float, limits: np.ndarray) -> _Point | None:
    """The best ramp–cruise–ramp time law (RAMPS) at its feasibility boundary: each one's
    boundary estimated from one evaluation (`_dilation`), the best one's found (`_boundary`),
    the others' tried in order of their estimates while they still could be better."""
    bas = model.bas
    L, u = _progress(model.geom, limits)
    est = []
    for rho in RAMPS:
        c = np.interp(ramp(rho, bas.greville), L, u)
        cc = model.c_fixed.copy()
        cc[model.free] = np.clip(c[model.free], 0.0, 1.0)
        pt = model.evaluate(cc, T_init)
        d = None if pt is None else _dilation(pt)
        est.append((math.inf if d is None else T_init * math.exp(d), rho, cc, pt))
    best = None
    for T_est, rho, cc, pt in sorted(est, key=lambda e: e[0]):
        if best is not None and (not math.isfinite(T_est) or T_est > 1.02 * best.T):
            break
        got = _boundary(model, cc, T_init if pt is None else pt.T, pt)
        if got is None:
            continue
        if model.w > 0 and math.sqrt(model.w * got.Q) > got.T:
            got = model.evaluate(cc, math.sqrt(model.w * got.Q)) or got
        if best is None or got.J < best.J:
            best = got
    return best


def optimize(sc: SegmentConstraints, start: np.ndarray, end: np.ndarray, init: PiecewisePath,
             T_init: float, boxes, eta_lo: np.ndarray, eta_hi: np.ndarray, weights: np.ndarray,
             objective: Objective, pieces: int | None = None,
             max_iter: int = MAX_ITERATIONS) -> OptResult:
    """Optimize one segment's timing along its path from its hover start to its hover end.

    init: the presolve path (one piece per corridor box), feasible in T_init; with one box
    (`boxes`, the tightened p_ec boxes of the corridor) Γ is the straight segment, else Γ is
    `init`. sc: the segment's constraints (one box per piece of `init`); the result's
    `constraints` check piece i of the path against box `box_of_piece[i]`."""
    P = PIECES if pieces is None else pieces
    bas = basis(P, PER_PIECE, DEG, MULT)
    geom = Line(start, end) if len(boxes) == 1 else Curve(init)
    model = _Model(sc, bas, geom, weights, objective.kinetic_energy)
    pt = _start(model, T_init, _speed_limits(sc))
    if pt is None:
        return OptResult(None, math.nan, math.nan, "failed: no start with a feasible dilation",
                         0, model.evaluations, (), sc)
    model.J0 = pt.J
    pt = model.complete(pt)  # its jet derivatives, its merit on the scale J/J₀
    pt, status, it = _run(model, pt, max_iter)
    for _ in range(EXCHANGE_ROUNDS):
        more = _exchange(model, pt)
        if more is None:
            break
        model.samples(more)
        pt2 = model.evaluate(pt.c, pt.T, full=True)
        if pt2 is None:
            break
        pt, status, it2 = _run(model, pt2, max_iter // 2)
        it += it2
    fin = _boundary(model, pt.c, pt.T, pt)
    if fin is None:
        return OptResult(None, math.nan, math.nan, "failed: the result has no feasible dilation",
                         it, model.evaluations, (), sc)
    T = fin.T
    if model.w > 0:
        T = max(T, math.sqrt(model.w * fin.Q))
    fin_Q = model.energy(fin.c)
    path, box_of = geom.path(bas, fin.c)
    sc_p = sc if sc.boxes is None or len(sc.boxes) == 1 else \
        SegmentConstraints(sc.vm, sc.limits, tuple(sc.boxes[j] for j in box_of))
    return OptResult(path, T, fin_Q / T, status, it, model.evaluations, box_of, sc_p)

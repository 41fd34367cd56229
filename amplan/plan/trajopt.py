"""Optimal mode (paper §IV.C, its NLP): the path and its timing of one segment together.

The segment is a chain of P pieces of degree 9 given by knot states (`poly.path_from_knots`):
value and derivatives 1 … 4 of every flat output at each break, shared by the two pieces that
meet there, so the path is C⁴ (jerk and snap continuous: body rates and body torques stay
continuous) and hovers at both ends (derivatives 1 … 4 zero). The unknowns are the inner knot
states, the breaks (the time allocation of the pieces, fractions of T) and the duration T; the
objective is the paper's, traverse time plus weighted kinetic energy,

    J = T + w·E,   E = ∫₀ᵀ σ̇ᵀ W σ̇ dt = Q/T,   Q = ∫₀¹ σ_u'ᵀ W σ_u' ds,

W the planner weights (eq. 14a), w the mission's `planner.objective.kinetic_energy`. Every Table I
constraint is evaluated by the certificate's own evaluator (`SegmentConstraints.value_table`).

Method: sequential convex programming on the unit-time path σ_u(s) and log T, breaks fixed per
run (`_Layout`), started from the presolve path cut into P pieces (exact). Each iteration
- evaluates every constraint on dense samples of the current path at its current T;
- linearizes those near their minima (finite differences in jet space through the evaluator,
  chained to the knot states analytically);
- solves a QP (DAQP, a dual active-set solver for small dense QPs): minimize the change of J
  subject to the linearized margins ≥ −slack (penalized), the corridor boxes and joint limits on
  every piece's Bernstein control points (exact, linear) and a trust region;
- dilates the candidate to its feasibility boundary on the same samples (the margins of a
  uniform time scaling, root-found in log T) and accepts it when J there decreased.
With one corridor box the hover ends lie in it and the path is kept on the straight segment
between them in flat-output space, σ_u = σ_A + Δσ·β(s), with only the scalar time law β free
(`_Straight`; a straight line is time-optimal for per-axis velocity bounds and keeps every
output inside its box and limits); with several boxes every output's knot states are free
(`_Free`). The result's duration is only a proposal: `temporal.certify` decides, exactly as for
any other path, and the planner keeps the presolve when it is not better.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..mission.types import Objective
from .constraints import SegmentConstraints
from .poly import (KNOT_DERIVS, KNOT_ORDER, PiecewisePath, diff_matrix, eval_matrix, gram,
                   hermite_matrix, knot_states, path_from_knots)

log = logging.getLogger(__name__)
NE = KNOT_DERIVS
SAMPLES_PER_PIECE = 16     # dense samples per piece at which every constraint is evaluated
COARSE = 8                 # … in the first phase (then SAMPLES_PER_PIECE for FINE_ITERATIONS)
FINE_ITERATIONS = 3
SELECT_BELOW = 0.4         # margins below this are linearized
MAX_ITERATIONS = 20
PIECES = 8                 # pieces of an optimal path
MIN_TRUST = 1e-3
GAIN_TOL = 1e-3           # converged: two steps inside the trust region gaining less
NEAR = None
R0 = 0.5                   # first trust radius (scaled knot states, log T)
INF = 1e30  # DAQP's infinity


@dataclass(frozen=True, eq=False)
class OptResult:
    """What the optimizer proposes for one segment.

    path: the unit-time path (P pieces, C⁴), T its duration at the optimizer's own samples (s),
    energy E at T, status ("converged" | "iteration limit" | "stalled" | "failed: …"),
    iterations (SCP steps), evaluations (constraint-table calls), box_of_piece, constraints
    (the segment's SegmentConstraints with one box per piece of `path`: the certificate's)."""

    path: PiecewisePath | None
    T: float
    energy: float
    status: str
    iterations: int
    evaluations: int
    box_of_piece: tuple[int, ...] = ()   # corridor box (index) of each piece of `path`
    constraints: SegmentConstraints | None = None  # the evaluator for `path` (its boxes)


class _Layout:
    """Fixed breaks and dense samples: jets of the samples are linear in the knot states.

    breaks (P + 1,); s (N,) the samples (SAMPLES_PER_PIECE per piece, and s = 1);
    K[d] (N, P + 1, NE): σ_u⁽ᵈ⁾ at the samples = Σ_j,e K[d][:, j, e]·Y[j, e] (s-derivatives)."""

    def __init__(self, breaks: np.ndarray, per_piece: int = SAMPLES_PER_PIECE):
        self.breaks = np.asarray(breaks, dtype=float)
        P = len(self.breaks) - 1
        self.P, h = P, np.diff(self.breaks)
        u = np.arange(per_piece) / per_piece
        H = hermite_matrix()
        e = np.arange(NE)
        N = P * per_piece + 1
        K = np.zeros((NE, N, P + 1, NE))
        for d in range(NE):
            B = eval_matrix(KNOT_ORDER, d, u) @ H                      # (n_u, 10)
            B1 = eval_matrix(KNOT_ORDER, d, np.array([1.0])) @ H
            for i in range(P):
                f = h[i] ** (e - d)
                rows = slice(i * per_piece, (i + 1) * per_piece)
                K[d, rows, i] = B[:, :NE] * f
                K[d, rows, i + 1] = B[:, NE:] * f
            K[d, -1, P - 1] = B1[0, :NE] * h[P - 1] ** (e - d)
            K[d, -1, P] = B1[0, NE:] * h[P - 1] ** (e - d)
        self.K = K
        self.s = np.append((self.breaks[:-1, None] + u[None, :] * h[:, None]).ravel(), 1.0)
        self.piece = np.minimum(np.arange(N) // per_piece, P - 1)
        # control points of piece i = Σ_j,e C[i, :, j, e] Y[j, e]; energy Q = Σ Yᵀ M Y (per column)
        C = np.zeros((P, KNOT_ORDER + 1, P + 1, NE))
        for i in range(P):
            C[i, :, i] = H[:, :NE] * h[i] ** e
            C[i, :, i + 1] = H[:, NE:] * h[i] ** e
        self.C = C
        D1 = diff_matrix(KNOT_ORDER, 1)
        G = D1.T @ gram(KNOT_ORDER - 1) @ D1
        M = np.zeros((P + 1, NE, P + 1, NE))
        for i in range(P):
            Ci = C[i].reshape(KNOT_ORDER + 1, -1)
            M += (Ci.T @ G @ Ci).reshape(P + 1, NE, P + 1, NE) / h[i]
        self.M = M


class _Param:
    """How the knot states Y (P + 1, NE, n_out) follow from the variables ξ: Y = Y0 + coords
    mapped by `dirs`. coords Z (P + 1, NE, q) of which the inner knots are ξ; the jets of σ are
    offset + Z-jets @ dirs (dirs (q, n_out)). Subclasses set q, dirs and the hull rows."""

    q: int
    dirs: np.ndarray

    def __init__(self, lay: _Layout, start: np.ndarray, end: np.ndarray):
        self.lay, self.start, self.end = lay, start, end
        self.n_out = len(start)
        P = lay.P
        self.nx = (P - 1) * NE * self.q
        # variable scaling: x = Z⁽ᵉ⁾·hᵉ at an inner knot, h the shorter of its two pieces, so
        # that a unit of any x moves the order-d jets of those pieces by about h⁻ᵈ alike
        h = np.diff(lay.breaks)
        h_loc = np.minimum(h[:-1], h[1:])                                   # (P − 1,)
        self.scale = np.repeat(h_loc[:, None] ** np.arange(NE)[None, :], self.q, axis=1).ravel()

    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        """Z at the first and the last knot (NE, q)."""
        raise NotImplementedError

    def Z(self, x: np.ndarray) -> np.ndarray:
        """Coordinates (P + 1, NE, q) from the scaled variables x (nx,)."""
        P = self.lay.P
        Z = np.empty((P + 1, NE, self.q))
        Z[0], Z[-1] = self.ends()
        Z[1:-1] = (x / self.scale).reshape(P - 1, NE, self.q)
        return Z

    def x_of(self, Z: np.ndarray) -> np.ndarray:
        return Z[1:-1].ravel() * self.scale

    def from_knots(self, Y: np.ndarray) -> np.ndarray:
        """x of knot states Y (P + 1, NE, n_out) of the layout's breaks."""
        raise NotImplementedError

    def from_path(self, path: PiecewisePath) -> np.ndarray:
        """x of a path cut at the layout's breaks (exact when it is degree ≤ 9 with C⁴ there)."""
        return self.from_knots(knot_states(path, self.lay.breaks))

    def offset(self) -> np.ndarray:
        """Added to the order-0 jets (n_out,)."""
        return np.zeros(self.n_out)

    def knots(self, x: np.ndarray) -> np.ndarray:
        """Knot states Y (P + 1, NE, n_out) of the path."""
        Y = np.einsum("jeq,qn->jen", self.Z(x), self.dirs)
        Y[:, 0] += self.offset()
        return Y

    def hull(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Linear bounds on control points: (A (r, nx) on the scaled x, a0 (r,), lo, hi)
        with lo ≤ a0 + A x ≤ hi."""
        raise NotImplementedError

    def _ctrl_rows(self, col: int) -> tuple[np.ndarray, np.ndarray]:
        """Control points of coordinate col of every piece, as a0 + A x: (P·10, nx), (P·10,)."""
        lay, P, q = self.lay, self.lay.P, self.q
        C = lay.C.reshape(P * (KNOT_ORDER + 1), P + 1, NE)
        A = np.zeros((P * (KNOT_ORDER + 1), P - 1, NE, q))
        A[:, :, :, col] = C[:, 1:-1]
        A = A.reshape(len(C), -1) / self.scale[None, :]
        z0, z1 = self.ends()
        a0 = C[:, 0] @ z0[:, col] + C[:, -1] @ z1[:, col]
        return A, a0


class _Straight(_Param):
    """σ_u(s) = σ_A + Δσ·β(s): one scalar time law β from 0 to 1 (q = 1)."""

    q = 1

    def __init__(self, lay, start, end):
        self.dirs = (end - start)[None, :]
        super().__init__(lay, start, end)

    def ends(self):
        z0 = np.zeros((NE, 1))
        z1 = np.zeros((NE, 1))
        z1[0, 0] = 1.0
        return z0, z1

    def offset(self):
        return self.start

    def hull(self):
        A, a0 = self._ctrl_rows(0)
        return A, a0, np.zeros(len(a0)), np.ones(len(a0))

    def from_knots(self, Y: np.ndarray) -> np.ndarray:
        """x of the knot states Y (P + 1, NE, n_out) projected onto the segment."""
        Y = Y.copy()
        Y[:, 0] -= self.start
        d = self.dirs[0]
        return self.x_of((Y @ d / float(d @ d))[:, :, None])


class _Free(_Param):
    """Every output's knot states free (q = n_out); p_ec of piece i inside box i, joints inside
    their limits (on the control points)."""

    q = 0

    def __init__(self, lay, start, end, boxes, eta_lo, eta_hi):
        self.q = len(start)
        self.dirs = np.eye(self.q)
        self.boxes, self.eta_lo, self.eta_hi = boxes, eta_lo, eta_hi
        super().__init__(lay, start, end)

    def ends(self):
        z0 = np.zeros((NE, self.q))
        z1 = np.zeros((NE, self.q))
        z0[0], z1[0] = self.start, self.end
        return z0, z1

    def hull(self):
        rows, a0s, los, his = [], [], [], []
        nc = KNOT_ORDER + 1
        for col in [0, 1, 2] + list(range(4, self.q)):
            A, a0 = self._ctrl_rows(col)
            if col < 3:
                lo = np.repeat([b.lo[col] for b in self.boxes], nc)
                hi = np.repeat([b.hi[col] for b in self.boxes], nc)
            else:
                lo = np.full(len(a0), self.eta_lo[col - 4])
                hi = np.full(len(a0), self.eta_hi[col - 4])
            rows.append(A), a0s.append(a0), los.append(lo), his.append(hi)
        return np.vstack(rows), np.concatenate(a0s), np.concatenate(los), np.concatenate(his)

    def from_knots(self, Y: np.ndarray) -> np.ndarray:
        return self.x_of(Y)


class _Scp:
    """The SCP of one segment on a fixed layout (see the module docstring)."""

    def __init__(self, sc: SegmentConstraints, par: _Param, weights: np.ndarray, w_energy: float,
                 lay: _Layout | None = None, tol: float = 1e-3):
        """lay: the samples (default the parametrization's layout; same breaks); tol: of the
        feasibility boundaries in log T."""
        self.sc, self.par, self.lay = sc, par, par.lay if lay is None else lay
        self.tol = tol
        self.w = float(w_energy)
        self.evaluations = 0
        W = np.asarray(weights, dtype=float)
        self.Wq = par.dirs @ np.diag(W) @ par.dirs.T                        # (q, q)
        P = self.lay.P
        Mi = self.lay.M[1:-1, :, 1:-1, :].reshape((P - 1) * NE, (P - 1) * NE)
        # Q = zᵀ (Wq ⊗ M) z over all knots (ends included); inner block for the gradient
        self.M_all = self.lay.M.reshape((P + 1) * NE, (P + 1) * NE)
        self.H_Q = 2.0 * np.kron(Mi, self.Wq) / np.outer(par.scale, par.scale)
        self.A_h, self.a0_h, self.lo_h, self.hi_h = par.hull()

    # ---------------------------------------------------------------- evaluation
    def zjets(self, x: np.ndarray) -> np.ndarray:
        """s-derivative jets of the coordinates at the dense samples (NE, N, q)."""
        return np.einsum("dnje,jeq->dnq", self.lay.K, self.par.Z(x))

    def table(self, zj: np.ndarray, T: float, rows: np.ndarray | None = None,
              pert: tuple | None = None) -> np.ndarray | None:
        """The constraint table (N', C) at duration T of the jets zj (NE, N, q) (rows: sample
        indices; pert: (d, c, h) a step h on coordinate c of the order-d time derivative)."""
        lay, par = self.lay, self.par
        idx = slice(None) if rows is None else rows
        tj = zj[:, idx] * (T ** -np.arange(NE))[:, None, None]
        if pert is not None:
            d, c, h = pert
            tj = tj.copy()
            tj[d, :, c] += h
        jets = np.einsum("dnq,qk->ndk", tj, par.dirs)
        jets[:, 0] += par.offset()
        self.evaluations += 1
        return self.sc.value_table(jets.reshape(len(jets), -1), lay.s[idx], lay.breaks)

    def min_margin(self, zj: np.ndarray, T: float) -> float:
        tab = self.table(zj, T)
        self._last = (T, tab)
        return -np.inf if tab is None else float(tab.min())

    def boundary(self, zj: np.ndarray, T0: float, tol: float | None = None) -> float | None:
        """The smallest T (about T0, within a factor 8) at which every margin at the dense
        samples is ≥ 0, or None: the root of μ(log T) = min margin by regula falsi (Illinois),
        bracketed from T0 by steps that follow a 1/T² scaling of the worst margin."""
        f = lambda lt: self.min_margin(zj, math.exp(lt))  # noqa: E731
        tol = self.tol if tol is None else tol
        l0 = math.log(T0)
        a = b = l0
        fa = fb = f(a)
        if not np.isfinite(fa):
            fa = -1.0
        # first step: where the worst margin would reach 0 if it scaled as 1/T²
        step = min(max(abs(0.5 * math.log(max(1.0 - fa, 1e-3))), 2 * tol), 0.5) * 1.05
        if fb >= 0:
            while fa >= 0:
                b, fb = a, fa
                a -= step
                step *= 2
                if a < l0 - 2.1:
                    return math.exp(b)
                fa = f(a)
        else:
            while fb < 0:
                a, fa = b, fb
                b += step
                step *= 2
                if b > l0 + 2.1:
                    return None
                fb = f(b)
        side = 0
        while b - a > tol:
            c = b - fb * (b - a) / (fb - fa) if np.isfinite(fa) and fb != fa else 0.5 * (a + b)
            if not a + 0.1 * tol < c < b - 0.1 * tol:
                c = 0.5 * (a + b)
            fc = f(c)
            if fc >= 0:
                b, fb = c, fc
                if side == 1:
                    fa *= 0.5
                side = 1
            else:
                a, fa = c, fc
                if side == -1:
                    fb *= 0.5
                side = -1
        T = math.exp(b)
        if self._last[0] != T:   # keep the table at the boundary for the next linearization
            self.min_margin(zj, T)
        return T

    def inside(self, x: np.ndarray) -> bool:
        """Every piece's control points within its box and the joint limits (1e-9)."""
        h = self.a0_h + self.A_h @ x
        return bool(np.all(h >= self.lo_h - 1e-9) and np.all(h <= self.hi_h + 1e-9))

    def energy_Q(self, x: np.ndarray) -> float:
        Z = self.par.Z(x)                                                 # (P + 1, NE, q)
        z = Z.reshape(-1, self.par.q)
        return float(np.einsum("ia,ij,jb,ab->", z, self.M_all, z, self.Wq))

    def best_T(self, x: np.ndarray, T_b: float) -> float:
        """The duration that minimizes J = T + w·Q/T at or above the boundary T_b."""
        return max(T_b, math.sqrt(self.w * self.energy_Q(x))) if self.w > 0 else T_b

    def J(self, x: np.ndarray, T: float) -> float:
        return T + (self.w * self.energy_Q(x) / T if self.w > 0 else 0.0)

    # ---------------------------------------------------------------- linearization
    @staticmethod
    def _selected(tab: np.ndarray) -> np.ndarray:
        """(N, C) bool: the margins below SELECT_BELOW, hover ends excluded (fixed). Every such
        sample, not only each margin's minima: a step moves the minima between samples, and a
        sample left out then fails the acceptance test and the trust region collapses."""
        sel = tab < SELECT_BELOW
        if NEAR is not None:
            inf = np.full((1, tab.shape[1]), np.inf)
            prev, nxt = np.vstack([inf, tab[:-1]]), np.vstack([tab[1:], inf])
            local = (tab <= prev) & (tab <= nxt)
            near = local | np.vstack([local[1:], local[:1] & False]) | np.vstack([local[-1:] & False, local[:-1]])
            sel &= (tab < NEAR) | near
        sel[0] = sel[-1] = False
        return sel

    def linearize(self, x: np.ndarray, T: float, zj: np.ndarray, tab: np.ndarray):
        """Linearized margins near their minima: (A (r, nx) on the scaled x, aT (r,) on log T,
        g (r,) the margins), or None when a perturbed evaluation is singular. The derivatives
        w.r.t. the jets are forward differences through the evaluator (one call for all)."""
        sel = self._selected(tab)
        L = np.flatnonzero(sel.any(axis=1))
        if L.size == 0:
            z = np.zeros((0, self.par.nx))
            return z, np.zeros(0), np.zeros(0)
        q, nL = self.par.q, len(L)
        Tp = T ** -np.arange(NE)
        tj = zj[:, L] * Tp[:, None, None]                              # (NE, nL, q)
        scale_d = np.maximum(np.abs(zj).max(axis=1) * Tp[:, None], 1e-9)   # (NE, q)
        steps = 1e-6 * scale_d
        batch = np.broadcast_to(tj[:, None, None], (NE, NE, q, nL, q)).copy()
        for d in range(NE):
            for c in range(q):
                batch[d, d, c, :, c] += steps[d, c]
        jets = np.concatenate([tj[None], batch.reshape(NE, NE * q, nL, q).transpose(1, 0, 2, 3)],
                              axis=0)                                   # (1 + NE q, NE, nL, q)
        phys = np.einsum("kdnq,qm->kndm", jets, self.par.dirs)
        phys[:, :, 0] += self.par.offset()
        nk = phys.shape[0]
        self.evaluations += 1
        tabs = self.sc.value_table(phys.reshape(nk * nL, -1), np.tile(self.lay.s[L], nk),
                                   self.lay.breaks)
        if tabs is None:
            return None
        tabs = tabs.reshape(nk, nL, -1)
        G = ((tabs[1:] - tabs[0][None]) / steps.reshape(-1)[:, None, None]).reshape(
            NE, q, nL, -1)                                              # dg/d(time-jet d, c)
        li, ci = np.nonzero(sel[L])
        Gr = G[:, :, li, ci] * Tp[:, None, None]                       # (NE, q, r) per s-jet
        Kl = self.lay.K[:, L[li]][:, :, 1:-1, :]                       # (NE, r, P − 1, NE)
        A = np.einsum("dcr,drje->rjec", Gr, Kl).reshape(len(li), -1) / self.par.scale[None, :]
        aT = -np.einsum("dcr,d,drc->r", Gr, np.arange(NE, dtype=float), zj[:, L[li]])
        g = tabs[0][li, ci]
        live = (np.abs(A).max(axis=1) + np.abs(aT) > 1e-9) | (g < 0)  # a row no step moves
        return A[live], aT[live], g[live]

    # ---------------------------------------------------------------- the convex step
    def step(self, x: np.ndarray, T: float, lin, r: float) -> np.ndarray | None:
        """The QP step (Δx, Δlog T) within trust radius r, or None when the QP fails."""
        import ctypes

        import daqp

        A, aT, g = lin
        nx = self.par.nx
        n = nx + 2
        Pd = np.zeros((n, n))
        qv = np.zeros(n)
        Pd[:nx, :nx] = 1e-6 * T * np.eye(nx)
        Pd[nx, nx] = T
        qv[nx] = T
        qv[-1] = 4.0 * T                                     # slack: per unit of margin
        if self.w > 0:
            Q = self.energy_Q(x)
            Z = self.par.Z(x).reshape(-1, self.par.q)
            grad = 2.0 * (self.M_all @ Z @ self.Wq).reshape(self.lay.P + 1, NE, self.par.q)
            gx = grad[1:-1].ravel() / self.par.scale
            Pd[:nx, :nx] += self.w * self.H_Q / T
            qv[:nx] += self.w * gx / T
            Pd[nx, nx] += self.w * Q / T
            qv[nx] -= self.w * Q / T
        h0 = self.a0_h + self.A_h @ x
        lo_h = np.minimum(self.lo_h, h0) - h0
        hi_h = np.maximum(self.hi_h, h0) - h0
        # rows: linearized margins ≥ −slack, the hull, then bounds (DAQP: blower ≤ A v ≤ bupper)
        Arows = np.vstack([np.hstack([A, aT[:, None], np.ones((len(g), 1))]),
                           np.hstack([self.A_h, np.zeros((len(h0), 2))])])
        lo = np.concatenate([-g, lo_h])
        hi = np.concatenate([np.full(len(g), INF), hi_h])
        bl = np.concatenate([np.full(nx, -r), [-min(r, 0.5), 0.0], lo])
        bu = np.concatenate([np.full(nx, r), [min(r, 0.5), INF], hi])
        Pd[-1, -1] = 1e-6 * T
        v, _, flag, _ = daqp.solve(Pd, qv, Arows, np.minimum(bu, INF), np.maximum(bl, -INF),
                                   np.zeros(len(bu), dtype=ctypes.c_int))
        if flag < 1:
            return None
        v = np.asarray(v)
        return v[:nx + 1] if np.all(np.isfinite(v)) else None

    # ---------------------------------------------------------------- the loop
    def run(self, x: np.ndarray, T0: float, max_iter: int = MAX_ITERATIONS):
        """SCP from (x, T0): (x, T, status, iterations); T the best duration at the dense
        samples (None when the start has no feasible dilation there)."""
        T_b = self.boundary(self.zjets(x), T0)
        if T_b is None:
            return x, None, "failed: the initial path has no feasible dilation", 0
        T = self.best_T(x, T_b)
        J = self.J(x, T)
        r, small, it, status = R0, 0, 0, "iteration limit"
        tab_next = None
        nx = self.par.nx
        while it < max_iter:
            it += 1
            zj = self.zjets(x)
            tab = tab_next if tab_next is not None else self.table(zj, T)
            tab_next = None
            lin = None if tab is None else self.linearize(x, T, zj, tab)
            if lin is None:
                status = "stalled: singular linearization"
                break
            gain = None
            while r >= MIN_TRUST:
                d = self.step(x, T, lin, r)
                if d is not None:
                    x2 = x + d[:nx]
                    T_b2 = self.boundary(self.zjets(x2), T * math.exp(d[nx]))
                    if T_b2 is not None:
                        T2 = self.best_T(x2, T_b2)
                        J2 = self.J(x2, T2)
                        if J2 < J * (1 - 1e-7):
                            gain = (J - J2) / J
                            tab_next = self._last[1] if self._last[0] == T2 else None
                            inner = np.abs(d[:nx]).max() < 0.9 * r  # not held by the trust region
                            x, T, J = x2, T2, J2
                            r = min(2.0 * r, 2.0)
                            break
                r *= 0.3
            if gain is None:
                status = "converged"
                break
            small = small + 1 if gain < GAIN_TOL and inner else 0
            if small >= 2:
                status = "converged"
                break
        return x, T, status, it


def layout_breaks(pieces: int, keep: np.ndarray) -> np.ndarray:
    """Breaks of a P-piece optimal path: equal fractions of T, the nearest one moved onto each
    inner break of `keep` (the presolve path's, where it changes corridor box; the pieces
    stay at least half the equal length), any that found none added."""
    br = np.linspace(0.0, 1.0, pieces + 1)
    inner = np.asarray(keep, dtype=float)[1:-1]
    for b in inner:
        j = 1 + int(np.argmin(np.abs(br[1:-1] - b)))
        br[j] = b
    return np.unique(np.concatenate([br, inner]))


def optimize(sc: SegmentConstraints, start: np.ndarray, end: np.ndarray, init: PiecewisePath,
             T_init: float, boxes, eta_lo: np.ndarray, eta_hi: np.ndarray, weights: np.ndarray,
             objective: Objective, pieces: int | None = None,
             max_iter: int = MAX_ITERATIONS) -> OptResult:
    """Optimize one segment from the presolve path `init` (one piece per corridor box),
    feasible in T_init.

    boxes: the tightened p_ec boxes of the corridor (the spatial stage's), one per piece of
    `init`; with one box the straight parametrization is used. sc: the segment's constraints
    (its untightened boxes one per piece of `init`); with several boxes the result checks
    piece i against box `box_of_piece[i]` (`OptResult.constraints`).

    Start (`_starts`): of the presolve path cut into P pieces and the time-law templates
    (`ramp_template`, on several boxes composed with the presolve path), the one with the
    least objective at its dilation to the feasibility boundary at the dense samples."""
    best, evaluations = None, 0
    pieces = PIECES if pieces is None else pieces
    line = PiecewisePath(np.array([[start, end]]), np.array([0.0, 1.0]))
    for lay, box_of, Y0 in _starts(init, line if len(boxes) == 1 else init, pieces, COARSE):
        par: _Param
        if len(boxes) == 1:
            par = _Straight(lay, start, end)
        else:
            par = _Free(lay, start, end, tuple(boxes[j] for j in box_of), eta_lo, eta_hi)
        x0 = par.from_path(init) if Y0 is None else par.from_knots(Y0)
        sc_p = sc if sc.boxes is None or len(sc.boxes) == 1 else \
            SegmentConstraints(sc.vm, sc.limits, tuple(sc.boxes[j] for j in box_of))
        scp = _Scp(sc_p, par, weights, objective.kinetic_energy)
        T0 = scp.boundary(scp.zjets(x0), best[0] if best else T_init) \
            if scp.inside(x0) else None
        evaluations += scp.evaluations
        if T0 is not None:
            J0 = scp.J(x0, scp.best_T(x0, T0))
            if best is None or J0 < best[1]:
                best = (T0, J0, scp, box_of, x0)
    if best is None:
        return OptResult(None, math.nan, math.nan, "failed: no start with a feasible dilation",
                         0, evaluations, (), sc)
    T0, _, scp, box_of, x0 = best
    scp.evaluations = evaluations
    # coarse samples first (cheaper steps), then the dense ones from there
    x, T, status, it = scp.run(x0, T0, max_iter)
    if T is not None:
        fine = _Scp(scp.sc, scp.par, weights, objective.kinetic_energy,
                    _Layout(scp.lay.breaks, SAMPLES_PER_PIECE), tol=2e-4)
        fine.evaluations = scp.evaluations
        x, T, status, it2 = fine.run(x, T, FINE_ITERATIONS)
        it, scp = it + it2, fine
    if T is None:
        return OptResult(None, math.nan, math.nan, status, it, scp.evaluations, box_of, scp.sc)
    path = path_from_knots(scp.par.knots(x), scp.lay.breaks)
    return OptResult(path, T, scp.energy_Q(x) / T, status, it, scp.evaluations, box_of, scp.sc)


def box_index(init: PiecewisePath, breaks: np.ndarray) -> tuple[int, ...]:
    """The corridor box of each piece of `breaks`: that of the piece of `init` (one per box)
    its middle lies in."""
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    return tuple(int(j) for j in init.piece_of(mid))


RAMPS = (0.08, 0.12, 0.18, 0.26, 0.36, 0.5)  # ramp fractions of the time-law templates tried


def _starts(init: PiecewisePath, geometry: PiecewisePath, pieces: int, per_piece: int):
    """Candidate starts: (layout, box of each piece, knot states Y (P + 1, NE, n_out) or None
    for the presolve path `init` cut at the layout's breaks). The presolve path on equal breaks
    through its box changes; the templates σ_u = Γ(β_ρ(s)) along `geometry` Γ (on one box the
    straight segment, degree 1: exact; else the presolve path), with breaks through the times
    at which β_ρ reaches Γ's box changes."""
    lay = _Layout(layout_breaks(pieces, init.breaks), per_piece)
    yield lay, box_index(init, lay.breaks), None
    straight = geometry.ctrl.shape[0] == 1
    for rho in RAMPS:
        kb = np.unique([0.0, rho, 1.0 - rho, 1.0])
        law = path_from_knots(ramp_template(rho, kb)[:, :, None], kb)
        keep = np.concatenate([[0.0], [_inverse(law, b) for b in init.breaks[1:-1]], [1.0]])
        lay_r = lay if straight else _Layout(layout_breaks(pieces, keep), per_piece)
        mid = 0.5 * (lay_r.breaks[:-1] + lay_r.breaks[1:])
        box_of = tuple(int(j) for j in init.piece_of(law.eval(mid)[:, 0]))
        yield lay_r, box_of, _compose(geometry, law, lay_r.breaks)


def _inverse(law: PiecewisePath, b: float) -> float:
    """s with β(s) = b for a nondecreasing scalar law β (bisection to 1e-12)."""
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if law.eval(np.array([mid]))[0, 0] < b:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _compose(path: PiecewisePath, law: PiecewisePath, s: np.ndarray) -> np.ndarray:
    """Knot states (len(s), NE, n_out) of σ_u(s) = Γ(β(s)) (Faà di Bruno to the 4th order)."""
    b = np.stack([law.eval(s, d)[:, 0] for d in range(NE)], axis=1)       # (n, NE)
    g = [path.eval(b[:, 0], d) for d in range(NE)]                          # Γ⁽ᵏ⁾(β)
    b1, b2, b3, b4 = (b[:, i][:, None] for i in range(1, NE))
    return np.stack([g[0], g[1] * b1, g[2] * b1 ** 2 + g[1] * b2,
                     g[3] * b1 ** 3 + 3 * g[2] * b1 * b2 + g[1] * b3,
                     g[4] * b1 ** 4 + 6 * g[3] * b1 ** 2 * b2 + g[2] * (3 * b2 ** 2 + 4 * b1 * b3)
                     + g[1] * b4], axis=1)


def ramp_template(rho: float, breaks: np.ndarray) -> np.ndarray:
    """Knot states (len(breaks), NE) of a time law β from 0 to 1 that ramps up over [0, ρ],
    cruises at 1/(1 − ρ) and ramps down over [1 − ρ, 1] (each ramp one degree-9 piece from
    hover to the cruise state, C⁴), at the given breaks."""
    c = 1.0 / (1.0 - rho)
    a, b = rho, 1.0 - rho
    ramp = np.zeros((2, NE, 1))
    ramp[1, 0, 0], ramp[1, 1, 0] = c * rho / 2, c * rho      # u = s/ρ on the way up
    up = path_from_knots(ramp, np.array([0.0, 1.0]))
    breaks = np.asarray(breaks, dtype=float)
    down = breaks >= b                # β(s) = 1 − up((1 − s)/ρ) on the way down
    u = np.clip(np.where(down, (1.0 - breaks) / a, breaks / a), 0.0, 1.0)
    v = np.stack([up.eval(u, d)[:, 0] / a ** d for d in range(NE)], axis=1)   # (n, NE)
    sign = np.where(down[:, None], -(-1.0) ** np.arange(NE)[None, :], 1.0)
    out = v * sign
    out[down, 0] += 1.0
    mid = (breaks > a) & (breaks < b)
    out[mid] = 0.0
    out[mid, 0] = c * rho / 2 + c * (breaks[mid] - a)
    out[mid, 1] = c
    return out

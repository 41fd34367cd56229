"""Spatial stage (paper §IV.C, eqs 11, 14; presolve eqs 16–17): the unit-time path.

One Bernstein piece per corridor box, C⁴ between pieces, hover at both ends (derivatives 1…h
zero ⇔ the first/last h + 1 control points equal the end values), joint limits and the corridor
on p_ec tightened by the whole vehicle's reach from its CoM (plan.corridor; the paper's
d_am + d_CoM) as bounds on control points (convex hull property).
Objective: kinetic energy ∫₀¹ σ̇ᵀWσ̇ ds (the continuous form of eq. 14a) in `optimal` mode; in
`presolve` mode the problem is the paper's feasibility problem (16)–(17) (its objective Σ c_ij
is constant under the end constraints), made unique by the distance to the straight line.
The QP is the CVXPY problem (built once per shape with Parameters, DPP) solved by OSQP (or a
named solver). When the hover ends alone determine the path (one piece, 2(h + 1) = m + 1: the
paper's 9th order with h = 4 in a single corridor box) its feasible set is one point, taken
directly (`_determined`). `solver="exact"` is an independent active-set solution per output
column kept as a test oracle (`_solve_exact`).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError
from ..mission.types import Box
from .poly import PiecewisePath, diff_matrix, eval_matrix, gram

log = logging.getLogger(__name__)
BIG = 1.0e4  # m: "unbounded" corridor
CONTINUITY = 4


@dataclass(frozen=True, eq=False)
class SpatialResult:
    path: PiecewisePath
    boxes: tuple[Box, ...]       # tightened p_ec boxes, one per piece (E, m)
    solver: str
    status: str
    iterations: int
    objective: float
    solve_ms: float


@dataclass(frozen=True, eq=False)
class SpatialProblem:
    """Segment data: end values σ (n_out,), boxes for p_ec (already tightened), joint bounds."""

    start: np.ndarray
    end: np.ndarray
    boxes: tuple[Box, ...]
    eta_lo: np.ndarray
    eta_hi: np.ndarray
    breaks: np.ndarray


class _Built:
    """A CVXPY problem for one shape (n_out, m, pieces, hover derivatives, mode, W)."""

    def __init__(self, n_out: int, m: int, P: int, h: int, mode: str, weights: tuple):
        import cvxpy as cp

        self.n_out, self.m, self.P = n_out, m, P
        k = n_out - 4
        self.X = [cp.Variable((m + 1, n_out), name=f"X{j}") for j in range(P)]
        self.start = cp.Parameter(n_out, name="start")
        self.end = cp.Parameter(n_out, name="end")
        self.lo = cp.Parameter((P, 3), name="lo")
        self.hi = cp.Parameter((P, 3), name="hi")
        self.eta_lo = cp.Parameter(k, name="eta_lo") if k else None
        self.eta_hi = cp.Parameter(k, name="eta_hi") if k else None
        cont = min(CONTINUITY, m - 1)
        # C^d continuity between pieces j, j + 1 of unit-time lengths h_j, h_{j+1}:
        # E1 X_j / h_j^d = E0 X_{j+1} / h_{j+1}^d, written times min(h_j, h_{j+1})^d and divided
        # by m!/(m − d)! so that every coefficient is ≤ 1 (a short piece next to a long one
        # otherwise gives coefficients ~1e8 that OSQP cannot converge on)
        self.scale = [cp.Parameter((max(P - 1, 1), cont + 1), nonneg=True, name=f"scale{i}")
                      for i in (0, 1)]  # left (piece j) and right (piece j + 1) factors
        self.inv_h = cp.Parameter(P, nonneg=True, name="inv_h")
        ones = np.ones((h + 1, 1))
        cons = [self.X[0][: h + 1, :] == ones @ cp.reshape(self.start, (1, n_out), order="C"),
                self.X[-1][m - h:, :] == ones @ cp.reshape(self.end, (1, n_out), order="C")]
        ff = [float(np.prod(np.arange(m - d + 1, m + 1))) for d in range(cont + 1)]
        E1 = [eval_matrix(m, d, np.array([1.0]))[0] / ff[d] for d in range(cont + 1)]
        E0 = [eval_matrix(m, d, np.array([0.0]))[0] / ff[d] for d in range(cont + 1)]
        for j in range(P - 1):
            for d in range(cont + 1):
                cons.append(self.scale[0][j, d] * (E1[d] @ self.X[j]) ==
                            self.scale[1][j, d] * (E0[d] @ self.X[j + 1]))
        for j in range(P):
            ones_m = np.ones((m + 1, 1))
            cons += [self.X[j][:, :3] >= ones_m @ self.lo[j:j + 1, :],
                     self.X[j][:, :3] <= ones_m @ self.hi[j:j + 1, :]]
            if k:
                cons += [self.X[j][:, 4:] >= ones_m @ cp.reshape(self.eta_lo, (1, k), order="C"),
                         self.X[j][:, 4:] <= ones_m @ cp.reshape(self.eta_hi, (1, k), order="C")]
        sw = np.sqrt(np.asarray(weights))
        if mode == "optimal":
            L = np.linalg.cholesky(gram(m - 1) + 1e-15 * np.eye(m)).T
            D1 = diff_matrix(m, 1)
            A = L @ D1
            obj = sum(self.inv_h[j] * cp.sum_squares(A @ self.X[j] @ np.diag(sw)) for j in range(P))
        else:
            self.lin = [cp.Parameter((m + 1, n_out), name=f"lin{j}") for j in range(P)]
            obj = sum(cp.sum_squares((self.X[j] - self.lin[j]) @ np.diag(sw)) for j in range(P))
        self.problem = cp.Problem(cp.Minimize(obj), cons)
        assert self.problem.is_dpp()


_CACHE: dict[tuple, _Built] = {}


def _built(n_out, m, P, h, mode, weights) -> _Built:
    key = (n_out, m, P, h, mode, tuple(np.round(weights, 12)))
    b = _CACHE.get(key)
    if b is None:
        b = _CACHE[key] = _Built(n_out, m, P, h, mode, key[-1])
    return b


def breaks_for(start_pec: np.ndarray, end_pec: np.ndarray, boxes: tuple[Box, ...]) -> np.ndarray:
    """Piece breakpoints in [0, 1] proportional to the length of the polyline start → centres of
    consecutive box overlaps → end."""
    P = len(boxes)
    if P == 1:
        return np.array([0.0, 1.0])
    pts = [start_pec]
    for a, b in zip(boxes[:-1], boxes[1:]):
        lo, hi = np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi)
        pts.append((lo + hi) / 2)
    pts.append(end_pec)
    seg = np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1)
    seg = np.maximum(seg, 1e-3 + 0.05 * seg.sum())
    return np.concatenate([[0.0], np.cumsum(seg) / seg.sum()])


def _solve_exact(problem: SpatialProblem, m: int, hd: int, weights: np.ndarray,
                 mode: str) -> tuple[np.ndarray, float, int] | None:
    """The same QP solved exactly, or None (then the caller uses OSQP).

    The problem separates by output column (the objective is a sum over columns, every
    constraint involves one column) and the weight of a column does not move its minimizer. Per
    column: eliminate the equalities (hover ends, C⁴ continuity, written as in _Built) with
    x = x0 + Z y, take the unconstrained minimizer y*; if it violates a bound, solve the
    remaining least-distance problem min ‖z‖ s.t. E z ≥ f (z = Lᵀ(y − y*), Q = L Lᵀ) by
    Lawson–Hanson's NNLS (an exact active-set method). Returns (ctrl (P, m + 1, n_out),
    objective, NNLS calls); None if a check fails (rank, residual, bound violation > 1e-9).
    """
    from scipy.linalg import null_space

    P = len(problem.boxes)
    A, Bm = _equalities(problem, m, hd)                       # (n_eq, nv), (n_eq, n_out)
    X0 = np.linalg.lstsq(A, Bm, rcond=None)[0]                # (nv, n_out)
    if np.abs(A @ X0 - Bm).max() > 1e-10 * max(1.0, np.abs(Bm).max()):
        return None                                           # inconsistent ends: let OSQP say
    Z = null_space(A)                                         # (nv, nz)
    H, Lin = _hessian(problem, m, mode)
    lo, hi = _bounds(problem, m)
    X = X0.copy()
    calls = 0
    if Z.shape[1]:
        got = _bounded_columns(X0, Z, H, Lin, lo, hi)
        if got is None:
            return None
        X, calls = got
    scale = max(1.0, float(np.abs(X).max()))
    if np.any(X < lo - 1e-9 * scale) or np.any(X > hi + 1e-9 * scale):
        return None
    X = np.clip(X, lo, hi)
    ctrl = X.reshape(P, m + 1, len(problem.start))
    ctrl[0, : hd + 1] = problem.start
    ctrl[-1, m - hd:] = problem.end
    W = np.asarray(weights, dtype=float)
    if mode == "optimal":
        h = np.diff(problem.breaks)
        D1 = diff_matrix(m, 1)
        blk = D1.T @ gram(m - 1) @ D1
        obj = float(sum(np.einsum("ic,ij,jc,c->", ctrl[j], blk, ctrl[j], W) / h[j] for j in range(P)))
    else:
        obj = float(np.sum((X - Lin) ** 2 * W[None, :]))
    return ctrl, obj, calls


def _equalities(problem: SpatialProblem, m: int, hd: int) -> tuple[np.ndarray, np.ndarray]:
    """The equality rows shared by the columns (hover ends, C⁴ continuity scaled as in _Built)
    and their right-hand sides per column: (n_eq, P·(m + 1)), (n_eq, n_out)."""
    n_out = len(problem.start)
    P = len(problem.boxes)
    nv = P * (m + 1)
    h = np.diff(problem.breaks)
    cont = min(CONTINUITY, m - 1)
    rows, rhs = [], []
    for i in range(hd + 1):
        r = np.zeros(nv)
        r[i] = 1.0
        rows.append(r)
        rhs.append(problem.start)
        r = np.zeros(nv)
        r[(P - 1) * (m + 1) + m - hd + i] = 1.0
        rows.append(r)
        rhs.append(problem.end)
    ff = [float(np.prod(np.arange(m - d + 1, m + 1))) for d in range(cont + 1)]
    E1 = [eval_matrix(m, d, np.array([1.0]))[0] / ff[d] for d in range(cont + 1)]
    E0 = [eval_matrix(m, d, np.array([0.0]))[0] / ff[d] for d in range(cont + 1)]
    for j in range(P - 1):
        hmin = min(h[j], h[j + 1])
        for d in range(cont + 1):
            r = np.zeros(nv)
            r[j * (m + 1):(j + 1) * (m + 1)] = E1[d] * (hmin / h[j]) ** d
            r[(j + 1) * (m + 1):(j + 2) * (m + 1)] = -E0[d] * (hmin / h[j + 1]) ** d
            rows.append(r)
            rhs.append(np.zeros(n_out))
    return np.array(rows), np.array(rhs)


def _hessian(problem: SpatialProblem, m: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """The objective per column, up to its weight: ½xᵀHx − linᵀx form as (H (nv, nv), the
    target Lin (nv, n_out)): kinetic energy (Lin 0) or the distance to the straight line."""
    P = len(problem.boxes)
    nv = P * (m + 1)
    h = np.diff(problem.breaks)
    if mode == "optimal":
        D1 = diff_matrix(m, 1)
        blk = D1.T @ gram(m - 1) @ D1
        H = np.zeros((nv, nv))
        for j in range(P):
            H[j * (m + 1):(j + 1) * (m + 1), j * (m + 1):(j + 1) * (m + 1)] = blk / h[j]
        return H, np.zeros((nv, len(problem.start)))
    u = np.linspace(0.0, 1.0, m + 1)
    Lin = np.vstack([problem.start[None, :] + (problem.breaks[j] + u * h[j])[:, None]
                     * (problem.end - problem.start)[None, :] for j in range(P)])
    return np.eye(nv), Lin


def _bounds(problem: SpatialProblem, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds per control point and column (nv, n_out) each, ±inf where there are none."""
    n_out = len(problem.start)
    nv = len(problem.boxes) * (m + 1)
    lo = np.full((nv, n_out), -np.inf)
    hi = np.full((nv, n_out), np.inf)
    for j, bx in enumerate(problem.boxes):
        sl = slice(j * (m + 1), (j + 1) * (m + 1))
        lo[sl, :3], hi[sl, :3] = bx.lo, bx.hi
        if n_out > 4:
            lo[sl, 4:], hi[sl, 4:] = problem.eta_lo, problem.eta_hi
    lo[np.abs(lo) >= BIG / 2] = -np.inf
    hi[np.abs(hi) >= BIG / 2] = np.inf
    return lo, hi


def _bounded_columns(X0, Z, H, Lin, lo, hi) -> tuple[np.ndarray, int] | None:
    """Per column the minimizer over x = x0 + Z y: unconstrained, or (when it violates a bound)
    by the least-distance problem through NNLS. (X (nv, n_out), NNLS calls) or None."""
    from scipy.optimize import nnls

    Q = Z.T @ H @ Z
    L = np.linalg.cholesky(Q)
    Linv = np.linalg.inv(L)                                   # tiny (nz ≤ P·(m + 1))
    G = Z.T @ (H @ X0 - Lin)                                  # gradient at y = 0, (nz, n_out)
    Y = -(Linv.T @ (Linv @ G))
    X = X0 + Z @ Y
    tol, calls = 1e-12, 0
    for c in range(X.shape[1]):
        x = X[:, c]
        if np.all(x >= lo[:, c] - tol) and np.all(x <= hi[:, c] + tol):
            continue
        fl, fu = np.isfinite(lo[:, c]), np.isfinite(hi[:, c])
        Gc = np.vstack([Z[fl], -Z[fu]])                        # Gc y ≥ hc
        hc = np.concatenate([lo[fl, c] - X0[fl, c], X0[fu, c] - hi[fu, c]])
        E = Gc @ Linv.T                                        # Gc L⁻ᵀ
        f = hc - Gc @ Y[:, c]
        M = np.vstack([E.T, f[None, :]])
        rhs_ = np.zeros(M.shape[0])
        rhs_[-1] = 1.0
        try:
            w, _ = nnls(M, rhs_, maxiter=50 * M.shape[1])
        except RuntimeError:
            return None
        calls += 1
        r = M @ w - rhs_
        if abs(r[-1]) < 1e-12:
            return None                                       # incompatible bounds: OSQP decides
        z = -r[:-1] / r[-1]
        Y[:, c] = Y[:, c] + Linv.T @ z
        X[:, c] = X0[:, c] + Z @ Y[:, c]
    return X, calls


def _determined(problem: SpatialProblem, m: int, hd: int, weights: np.ndarray, mode: str,
                waypoint: str) -> SpatialResult:
    """One piece with 2(h + 1) = m + 1 (the paper's 9th order with h = 4): the hover ends fix
    every control point (the first h + 1 equal the start, the last h + 1 the end), so the QP's
    feasible set is that single path and no solver is needed. Feasible exactly when both end
    values lie in the (tightened) box and the joint limits (then, by the convex hull property,
    the whole path does); otherwise the QP would be infeasible and the same error is raised.
    The objective is reported as the QP would (kinetic energy, or the distance to the line)."""
    t0 = time.perf_counter()
    n_out = len(problem.start)
    ctrl = np.empty((1, m + 1, n_out))
    ctrl[0, : hd + 1] = problem.start
    ctrl[0, m - hd:] = problem.end
    box = problem.boxes[0]
    ends = np.array([problem.start, problem.end])
    if (np.any(ends[:, :3] < box.lo - 1e-12) or np.any(ends[:, :3] > box.hi + 1e-12) or
            np.any(ends[:, 4:] < problem.eta_lo - 1e-12) or np.any(ends[:, 4:] > problem.eta_hi + 1e-12)):
        raise InfeasibleError(waypoint, "corridor",
                              "no path through the 1 corridor box(es) within the joint limits "
                              "(the hover ends lie outside them); consecutive boxes must overlap "
                              "by more than twice the vehicle's reach from its CoM: widen the overlaps")
    W = np.asarray(weights, dtype=float)
    if mode == "optimal":
        D1 = diff_matrix(m, 1)
        blk = D1.T @ gram(m - 1) @ D1
        obj = float(np.einsum("ic,ij,jc,c->", ctrl[0], blk, ctrl[0], W))
    else:
        u = np.linspace(0.0, 1.0, m + 1)
        lin = problem.start[None, :] + u[:, None] * (problem.end - problem.start)[None, :]
        obj = float(np.sum((ctrl[0] - lin) ** 2 * W[None, :]))
    return SpatialResult(PiecewisePath(ctrl, problem.breaks), problem.boxes, "determined",
                         "optimal", 0, obj, (time.perf_counter() - t0) * 1e3)


def solve(problem: SpatialProblem, m: int, hover_derivatives: int, weights: np.ndarray,
          mode: str = "optimal", solver: str | None = None, waypoint: str = "") -> SpatialResult:
    """Solve the spatial QP of one segment. Raises InfeasibleError when no path exists.

    None (default): the determined path when the hover ends fix it (`_determined`), else OSQP.
    "OSQP", "CLARABEL", …: the CVXPY problem (built once per shape with Parameters) and that
    solver. "exact": the column-separable active-set solution (_solve_exact, ~0.2 ms),
    an independent third derivation used as an oracle in the tests; it falls back to OSQP
    whenever one of its checks fails.
    """
    if solver is None:
        if len(problem.boxes) == 1 and 2 * (hover_derivatives + 1) == m + 1:
            return _determined(problem, m, hover_derivatives, weights, mode, waypoint)
        solver = "OSQP"
    if solver == "exact":
        t0 = time.perf_counter()
        got = _solve_exact(problem, m, hover_derivatives, weights, mode)
        if got is not None:
            ctrl, obj, calls = got
            return SpatialResult(PiecewisePath(ctrl, problem.breaks), problem.boxes, "exact",
                                 "optimal", calls, obj, (time.perf_counter() - t0) * 1e3)
        log.debug("exact QP path declined (%s): OSQP", waypoint)
        solver = "OSQP"
    import cvxpy as cp

    n_out = len(problem.start)
    P = len(problem.boxes)
    b = _built(n_out, m, P, hover_derivatives, mode, weights)
    b.start.value = problem.start
    b.end.value = problem.end
    b.lo.value = np.array([bx.lo for bx in problem.boxes])
    b.hi.value = np.array([bx.hi for bx in problem.boxes])
    if b.eta_lo is not None:
        b.eta_lo.value = problem.eta_lo
        b.eta_hi.value = problem.eta_hi
    h = np.diff(problem.breaks)
    left, right = np.ones(b.scale[0].shape), np.ones(b.scale[1].shape)
    d = np.arange(left.shape[1])
    for j in range(P - 1):
        hmin = min(h[j], h[j + 1])
        left[j], right[j] = (hmin / h[j]) ** d, (hmin / h[j + 1]) ** d
    b.scale[0].value, b.scale[1].value = left, right
    b.inv_h.value = 1.0 / h
    if mode != "optimal":
        for j in range(P):
            u = np.linspace(0.0, 1.0, m + 1)
            s = problem.breaks[j] + u * h[j]
            b.lin[j].value = problem.start[None, :] + s[:, None] * (problem.end - problem.start)[None, :]
    t0 = time.perf_counter()
    # no warm start: a solve must not depend on what this process solved before (determinism
    # across runs, --jobs values and processes)
    opts = dict(eps_abs=1e-9, eps_rel=1e-9, max_iter=50000, polishing=True, warm_start=False) \
        if solver == "OSQP" else {}
    try:
        b.problem.solve(solver=solver, **opts)
    except cp.error.SolverError as e:
        raise InfeasibleError(waypoint, "spatial", f"QP solver {solver} failed: {e}") from None
    ms = (time.perf_counter() - t0) * 1e3
    status = b.problem.status
    if status in ("infeasible", "infeasible_inaccurate"):
        raise InfeasibleError(waypoint, "corridor",
                              f"no path through the {P} corridor box(es) within the joint limits "
                              f"(spatial QP {status}); consecutive boxes must overlap by more "
                              f"than twice the vehicle's reach from its CoM: widen the overlaps")
    if status not in ("optimal", "optimal_inaccurate"):
        iters = b.problem.solver_stats.num_iters if b.problem.solver_stats else None
        raise InfeasibleError(waypoint, "spatial",
                              f"QP solver {solver} stopped with status {status} after {iters} "
                              f"iterations ({P} piece(s), breaks {np.round(problem.breaks, 3).tolist()}): "
                              f"a numerical failure, not an infeasible corridor")
    ctrl = np.array([X.value for X in b.X])
    # snap the exactly-determined end control points (solver tolerance ~1e-9)
    ctrl[0, : hover_derivatives + 1] = problem.start
    ctrl[-1, m - hover_derivatives:] = problem.end
    stats = b.problem.solver_stats
    return SpatialResult(PiecewisePath(ctrl, problem.breaks), problem.boxes, solver, status,
                         int(stats.num_iters or 0), float(b.problem.value), ms)

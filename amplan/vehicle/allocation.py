"""Rotor allocation: which wrenches the rotors can produce, and the rotor thrusts that do.

With D the 4 × n allocation matrix ([f_t, τ_x, τ_y, τ_z] = D f) and every rotor in
[0, f_max,i], the wrenches some allocation realizes form the zonotope Z = D·[0, f_max]ⁿ, the
Minkowski sum of the segments [0, f_max,i d_i] (d_i the columns of D). A wrench w is
realizable (∃ f ∈ [0, f_max]ⁿ with D f = w, Table I's rotor constraint) iff it lies inside every
facet of Z. The facets' normals are the normals u of the hyperplanes spanned by three columns
(generators) of D; the support of Z along u is h(u) = Σᵢ max(0, f_max,i u·d_i). This holds for
any rotor count: with n = 4, D is invertible and the eight facets are the rotor bounds of the
unique allocation D⁻¹w; with more rotors D has a null space and the minimum-norm allocation D⁺w
is only one of many (a hexarotor's D⁺ rejects about a tenth of the wrenches Z holds).

Margin. The rotor-thrust margin of w is the largest t such that some allocation keeps every rotor
at least t·f_max,i from both of its limits: max t s.t. D f = w, t f_max ≤ f ≤ (1 − t) f_max
(normalized like every margin: ≥ 0 realizable, 0 on the boundary of Z). The allocations with
slack t realize the zonotope t·D f_max + (1 − 2t)·Z, whose facets have the same normals, which
gives the LP's value in closed form: t(w) = min over facets u of (h(u) − u·w) / Σᵢ f_max,i |u·d_i|.
With n = 4 this is min over rotors of f_i/f_max,i and (f_max,i − f_i)/f_max,i, the
margin of the unique allocation. `halfspaces` are the facets, each normalized so that the margin
is b − u·w.

Allocation. `allocate` returns the rotor thrusts sent with a plan and used by verify's
controller: the minimum-norm allocation within the limits, argmin ‖f‖² s.t. D f = w,
0 ≤ f ≤ f_max. It is D⁺w whenever D⁺w is within the limits (always, on a quadrotor, for a
realizable w), it exists exactly when the margin is ≥ 0, and it is continuous in w (a strictly
convex QP). It is solved on its 4-dimensional dual: f(λ) = clip(Dᵀλ, 0, f_max) with λ the root
of D f(λ) = w, found by a semismooth Newton method with a line search on the (concave, piecewise
quadratic) dual function, vectorized over samples.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

FEASIBLE_TOL = 1e-9      # margin below −this: not realizable
INSIDE = 1e-9            # allocate's wrenches are taken at least this far inside (margin)
MAX_HALFSPACES = 4096    # beyond this (≈ 18 rotors in a generic layout): an LP per sample


@dataclass(frozen=True, eq=False)
class Allocation:
    """Allocation of one rotor layout. D (4, n); f_max (n,) N; U (H, 4), b (H,): the facets
    of Z as margin = b − U w (each normalized, see the module docstring), labels (H,) the rotors
    at their limits on each facet ("rotor 3 max", "rotors 1,2 max; 5 min"). U is None when Z
    has more than MAX_HALFSPACES facets (the margin then comes from an LP per sample)."""

    D: np.ndarray
    f_max: np.ndarray
    pinv: np.ndarray
    U: np.ndarray | None
    b: np.ndarray | None
    labels: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.D.shape[1]

    def margin_table(self, w: np.ndarray) -> np.ndarray:
        """Per facet, b − u·w for wrenches w (N, 4): (N, H). Its row minimum is the margin."""
        w = np.atleast_2d(np.asarray(w, dtype=float))
        if self.U is None:
            return self._lp_margin(w)[:, None]
        return self.b[None, :] - w @ self.U.T

    def margin(self, w: np.ndarray) -> np.ndarray:
        """The rotor-thrust margin of each wrench (N, 4) → (N,) (module docstring)."""
        return self.margin_table(w).min(axis=1)

    def feasible(self, w: np.ndarray) -> np.ndarray:
        return self.margin(w) >= -FEASIBLE_TOL

    def allocate(self, w: np.ndarray) -> np.ndarray:
        """Rotor thrusts (N, n) for wrenches (N, 4), D f = w: the minimum-norm allocation within
        [0, f_max] where one exists (module docstring), else D⁺w (the wrench is not realizable:
        the minimum-norm allocation, outside the limits, shows by how much; a controller
        saturates it)."""
        w = np.atleast_2d(np.asarray(w, dtype=float))
        f = w @ self.pinv.T
        F = self.f_max
        scale = float(F.max())
        out = (f < -FEASIBLE_TOL * scale) | (f > F + FEASIBLE_TOL * scale)
        bad = np.flatnonzero(out.any(axis=1))
        if bad.size:
            m = self.margin(w[bad])
            ok = m >= -FEASIBLE_TOL
            good, m = bad[ok], m[ok]
            if good.size:
                # on the boundary of Z (within the tolerance, maybe just outside) the dual has no
                # finite root: pull the wrench towards Z's centre D f_max/2 (margin ½) until its
                # margin is INSIDE (the margin is concave: a fraction t of the way suffices);
                # D f then differs from w by t·|w − centre| ≲ 1e-7 N
                wg = w[good]
                t = np.clip((INSIDE - m) / (0.5 - m), 0.0, 1.0)[:, None]
                wg = wg + t * (self.D @ (F / 2.0) - wg)
                f[good] = self._boxed(wg)
        return f

    def allocate_saturated(self, w) -> tuple[np.ndarray, bool]:
        """A controller's rotor thrusts (n,) for one commanded wrench w (4,), and whether it
        saturated: `allocate` when w is realizable; else w with its yaw torque scaled down to
        the largest realizable fraction (the yaw axis gives way first, as PX4's allocator
        does: thrust, roll and pitch keep the vehicle up and level), allocated exactly; else
        clip(D⁺w, 0, f_max)."""
        w = np.asarray(w, dtype=float).reshape(1, 4)
        if self.feasible(w)[0]:
            return self.allocate(w)[0], False
        flat = w.copy()
        flat[0, 3] = 0.0
        if not self.feasible(flat)[0]:
            return np.clip((w @ self.pinv.T)[0], 0.0, self.f_max), True
        lo, hi = 0.0, 1.0  # the margin is concave in w: realizable fractions are an interval
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            flat[0, 3] = mid * w[0, 3]
            if self.feasible(flat)[0]:
                lo = mid
            else:
                hi = mid
        flat[0, 3] = lo * w[0, 3]
        return self.allocate(flat)[0], True

    def _boxed(self, w: np.ndarray) -> np.ndarray:
        """argmin ‖f‖² s.t. D f = w, 0 ≤ f ≤ f_max for realizable w (N, 4): semismooth Newton on
        the dual (module docstring)."""
        D, F = self.D, self.f_max
        lam = w @ np.linalg.inv(D @ D.T)   # λ of D⁺w: f = Dᵀλ before clipping
        tol = 1e-13 * float(np.abs(D).max() * F.sum())

        def dual(lam):
            y = lam @ D
            f = np.clip(y, 0.0, F)
            q = -0.5 * np.einsum("ni,ni->n", f, f) + np.einsum("ni,ni->n", y, f) \
                - np.einsum("ni,ni->n", lam, w)
            return y, f, -q   # −q: the concave dual function (maximized)

        y, f, q = dual(lam)
        eye = np.eye(4)
        for _ in range(100):
            r = w - f @ D.T
            active = np.linalg.norm(r, axis=1) > tol
            if not active.any():
                break
            A = ((y > 0.0) & (y < F)).astype(float)
            H = np.einsum("in,kn,jn->kij", D, A, D) + 1e-12 * (1.0 + np.abs(D).max() ** 2) * eye
            d = np.linalg.solve(H, r[:, :, None])[:, :, 0]
            step = np.ones(len(w))
            slope = np.einsum("ni,ni->n", r, d)
            for _ in range(40):  # backtracking (Armijo) on the concave dual
                lam_t = lam + step[:, None] * d
                y_t, f_t, q_t = dual(lam_t)
                # (the allowance: near the root the dual's change is at rounding level)
                good = (q_t >= q + 1e-4 * step * slope - 1e-13 * (1.0 + np.abs(q))) | ~active
                if good.all():
                    break
                step = np.where(good, step, 0.5 * step)
            upd = active
            lam[upd], y[upd], f[upd], q[upd] = lam_t[upd], y_t[upd], f_t[upd], q_t[upd]
        return f

    def _lp_margin(self, w: np.ndarray) -> np.ndarray:
        """The margin LP per sample (module docstring), for layouts with too many facets."""
        from scipy.optimize import linprog

        n, F = self.n, self.f_max
        # variables [f (n), t]; maximize t: t F − f ≤ 0, f + t F ≤ F, D f = w
        c = np.zeros(n + 1)
        c[-1] = -1.0
        A_ub = np.block([[-np.eye(n), F[:, None]], [np.eye(n), F[:, None]]])
        b_ub = np.concatenate([np.zeros(n), F])
        A_eq = np.hstack([self.D, np.zeros((4, 1))])
        out = np.empty(len(w))
        for i, wi in enumerate(w):
            r = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=wi,
                        bounds=[(None, None)] * (n + 1), method="highs")
            out[i] = -r.fun if r.status == 0 else -np.inf
        return out

    def thrust_interval(self, tau_max: np.ndarray) -> tuple[float, float]:
        """Paper Lemma 2, exact: the total thrusts f_t for which every body torque in the box
        |τ_b| ≤ τ_max is realizable, [lo, hi] (N); lo > hi when there is none. The box's worst
        torque against facet u shifts u·w by Σ|u_k| τ_max,k."""
        if self.U is None:
            raise ValueError("thrust_interval needs the facets of the allocation zonotope")
        u0 = self.U[:, 0]
        slack = self.b - np.abs(self.U[:, 1:]) @ np.asarray(tau_max, dtype=float)
        up, dn, flat = u0 > 1e-12, u0 < -1e-12, np.abs(u0) <= 1e-12
        if np.any(slack[flat] < 0):
            return np.inf, -np.inf
        hi = float(np.min(slack[up] / u0[up])) if up.any() else np.inf
        lo = float(np.max(slack[dn] / u0[dn])) if dn.any() else -np.inf
        return lo, hi


def allocation(D: np.ndarray, f_max: np.ndarray) -> Allocation:
    """The Allocation of D (4, n) with rotor limits f_max (n,): its facets, deduplicated, the
    single-rotor ones first (rotor 1 … n min, then max: the columns of a quadrotor's rotor
    margins) and then the others in the order of their generator triples."""
    D = np.asarray(D, dtype=float)
    F = np.asarray(f_max, dtype=float)
    n = D.shape[1]
    if np.linalg.matrix_rank(D) < 4:
        raise ValueError("the rotor layout cannot produce independent thrust and torques "
                         "(allocation matrix of rank < 4)")
    pinv = np.linalg.pinv(D)
    count = 2 * n * (n - 1) * (n - 2) // 6
    if count > MAX_HALFSPACES:
        return Allocation(D, F, pinv, None, None, ("allocation (LP)",))
    scale = np.abs(D).max(axis=1)          # rows of different units: normalize for the rank test
    Dn = D / scale[:, None]
    rows, seen = [], set()
    for tri in itertools.combinations(range(n), 3):
        _, s, vt = np.linalg.svd(Dn[:, tri].T)
        if s[-1] < 1e-9 * s[0]:
            continue  # three generators spanning only a plane: no facet of their own
        u = vt[-1] / scale                 # ⊥ the three columns of D
        for sign in (1.0, -1.0):
            v = sign * u
            p = F * (D.T @ v)              # f_max,i u·d_i
            norm = float(np.abs(p).sum())
            v, p = v / norm, p / norm
            key = tuple(np.round(v * 1e9).astype(np.int64))
            if key in seen:
                continue
            seen.add(key)
            rows.append((v, float(np.maximum(p, 0.0).sum()), p))
    def label(p):
        hi = [i + 1 for i in range(n) if p[i] > 1e-9]
        lo = [i + 1 for i in range(n) if p[i] < -1e-9]
        if len(hi) + len(lo) == 1:
            return f"rotor {(hi or lo)[0]} {'max' if hi else 'min'}"
        parts = ([f"{','.join(map(str, hi))} max"] if hi else []) + \
                ([f"{','.join(map(str, lo))} min"] if lo else [])
        return "rotors " + "; ".join(parts)

    def order(row):
        p = row[2]
        nz = np.flatnonzero(np.abs(p) > 1e-9)
        if len(nz) == 1:
            return (0 if p[nz[0]] < 0 else 1, int(nz[0]))
        return (2, 0)

    rows.sort(key=order)  # stable: the triple order within the general facets
    U = np.array([r[0] for r in rows])
    b = np.array([r[1] for r in rows])
    return Allocation(D, F, pinv, U, b, tuple(label(r[2]) for r in rows))

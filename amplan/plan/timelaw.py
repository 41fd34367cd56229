"""Time laws along a geometric path: the unknowns of the optimal mode (amplan.plan.trajopt).

A segment's unit-time path is σ_u(s) = Γ(β(s)), s ∈ [0, 1]: Γ a geometric path from the start
hover to the end hover (Γ(0) = σ_A, Γ(1) = σ_B), β the time law along it, β(0) = 0, β(1) = 1.
β is a clamped quintic B-spline on P uniform pieces (`Basis`: n = P + 5 coefficients c; C⁴ at
the breaks; β lies in the hull of its coefficients, so 0 ≤ c ≤ 1 keeps it on Γ's domain).

- `Line`, Γ(u) = σ_A + Δσ·u (one corridor box: the segment between the hover ends lies in the
  box and the joint limits, both convex): σ_u⁽ᵈ⁾ = Δσ·β⁽ᵈ⁾, exact in degree-9 Bernstein pieces
  (the quintic pieces elevated). β hovers at both ends: its first five and last five
  coefficients are equal (0 and 1), so β⁽ᵈ⁾ = 0 there for d = 1 … 4.
- `Curve`, Γ a hover-to-hover path (several boxes: the spatial stage's, one piece per box).
  Γ's own hover ends make σ_u hover for any β: by Faà di Bruno every term of σ_u⁽ᵈ⁾, d = 1 … 4,
  holds a Γ⁽ᵏ⁾(β), k = 1 … d, and those vanish at u = 0 and 1. β's end values are fixed and so
  are its end slopes, β' = 0 (`Curve.fixed_ends` = 2 coefficients at each end): with a free
  slope the optimizer rushes through Γ's slow hover end, where σ_u then changes by orders of
  magnitude within a fraction of a piece, which neither its samples nor the degree-9 pieces
  below resolve (the certificate then finds the result far slower than proposed). σ_u is carried by
  degree-9 pieces that take its value and derivatives 1 … 4 at their breaks (C⁴, exact there;
  the breaks include the s where β reaches Γ's box changes, so each piece keeps to one box).

Time derivatives: with duration T, σ⁽ᵈ⁾(t) is Faà di Bruno of Γ⁽ᵏ⁾(β) and the time jets of β,
b_j = β⁽ʲ⁾(s)/Tʲ (`compose`); a uniform dilation only rescales the b_j.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import BSpline, insert

from .constraints import path_jets
from .poly import PiecewisePath, elevation, path_from_knots

DEGREE = 5
NJ = 5  # jets: order 0 … 4


class Basis:
    """The B-spline space of β: degree `degree` on P uniform pieces, each inner break a knot of
    multiplicity `mult` (C^(degree − mult) there), sampled per_piece times a piece.

    knots; breaks (P + 1,); n coefficients; greville (n,) their abscissae; s (N,) the samples
    (per_piece a piece, and s = 1); N (5, N, n): the derivative of order d of every basis
    function at the samples; bern (P, 10, n): degree-9 Bernstein control points of β on each
    piece as a linear map of c; quadrature nodes sq, weights wq, Nq (2, Nq, n) for ∫ … ds
    (Gauss–Legendre, exact for polynomial integrands up to degree 2·degree − 1 … on each piece
    with degree + 1 nodes)."""

    def __init__(self, P: int, per_piece: int, degree: int = DEGREE, mult: int = 1):
        self.P, self.degree = P, degree
        self.breaks = np.linspace(0.0, 1.0, P + 1)
        self.knots = np.concatenate([np.zeros(degree + 1), np.repeat(self.breaks[1:-1], mult),
                                     np.ones(degree + 1)])
        n = self.n = len(self.knots) - degree - 1
        self.greville = np.array([self.knots[i + 1:i + 1 + degree].mean() for i in range(n)])
        self._eye = BSpline(self.knots, np.eye(n), degree)
        u = np.arange(per_piece) / per_piece
        self.s = np.append((self.breaks[:-1, None] + u[None, :] / P).ravel(), 1.0)
        self.N = self.matrices(self.s)
        # Bernstein control points per piece (knot insertion up to multiplicity `degree` at
        # every inner break: convex combinations, exact to rounding), elevated to degree 9
        self.bern = np.einsum("ij,pjn->pin", elevation(degree, 9), self._bezier(mult))
        x, w = np.polynomial.legendre.leggauss(degree + 1)
        self.sq = (self.breaks[:-1, None] + (x[None, :] + 1.0) / (2 * P)).ravel()
        self.wq = np.tile(w / (2 * P), P)
        self.Nq = self.matrices(self.sq, 2)

    def _bezier(self, mult: int) -> np.ndarray:
        """(P, degree + 1, n): each piece's Bernstein control points as a linear map of c."""
        p, P, n = self.degree, self.P, self.n
        out = np.empty((P, p + 1, n))
        for i in range(n):
            tck = (self.knots, np.concatenate([np.eye(n)[i], np.zeros(p + 1)]), p)
            for b in self.breaks[1:-1]:
                if p > mult:
                    tck = insert(b, tck, m=p - mult)
            c = np.asarray(tck[1])
            out[:, :, i] = np.stack([c[p * k:p * k + p + 1] for k in range(P)])
        return out

    def matrices(self, s: np.ndarray, n: int = NJ) -> np.ndarray:
        """(n, len(s), self.n): derivatives 0 … n − 1 of every basis function at s."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        return np.stack([self._eye(s, nu=d) for d in range(n)])

    def derivs(self, c: np.ndarray, s: np.ndarray) -> np.ndarray:
        """β⁽ᵈ⁾(s), d = 0 … 4: (5, len(s))."""
        return np.einsum("dnk,k->dn", self.matrices(s), c)


@lru_cache(maxsize=32)
def basis(P: int, per_piece: int, degree: int = DEGREE, mult: int = 1) -> Basis:
    return Basis(P, per_piece, degree, mult)


def compose(g: list[np.ndarray], b: np.ndarray) -> np.ndarray:
    """Jets of σ = Γ(β) (Faà di Bruno to the 4th order): g the derivatives Γ⁽ᵏ⁾ at β, k = 0 … 4
    (each (N, n_out)); b (5, N) the jets of β (w.r.t. the same variable as the result's).
    Returns (5, N, n_out)."""
    b1, b2, b3, b4 = (b[i][:, None] for i in range(1, NJ))
    return np.stack([g[0], g[1] * b1, g[2] * b1 ** 2 + g[1] * b2,
                     g[3] * b1 ** 3 + 3 * g[2] * b1 * b2 + g[1] * b3,
                     g[4] * b1 ** 4 + 6 * g[3] * b1 ** 2 * b2 + g[2] * (3 * b2 ** 2 + 4 * b1 * b3)
                     + g[1] * b4])


class Line:
    """Γ(u) = a + Δ·u (one corridor box); β hovers (fixed: its first and last five coefficients)."""

    hover = True
    fixed_ends = 5

    def __init__(self, a: np.ndarray, b: np.ndarray):
        self.a, self.d = np.asarray(a, dtype=float), np.asarray(b, dtype=float) - a
        self.breaks = np.array([0.0, 1.0])

    def jets(self, b: np.ndarray) -> np.ndarray:
        """σ jets (5, N, n_out) from β jets b (5, N)."""
        out = b[:, :, None] * self.d[None, None, :]
        out[0] += self.a
        return out

    def gamma(self, u: np.ndarray, n: int = NJ) -> list[np.ndarray]:
        """Γ⁽ᵏ⁾(u), k < n, each (len(u), n_out)."""
        u = np.asarray(u, dtype=float)
        out = [self.a + u[:, None] * self.d, np.broadcast_to(self.d, (len(u), len(self.d)))]
        return (out + [np.zeros((len(u), len(self.d)))] * n)[:n]

    def path(self, bas: Basis, c: np.ndarray) -> tuple[PiecewisePath, tuple[int, ...]]:
        """The exact degree-9 path of σ_u = Γ(β) on the basis' pieces, and each piece's box."""
        beta = bas.bern @ c                                                # (P, 10)
        beta[0, :5] = 0.0   # hover: β's first and last five coefficients are 0 and 1, so are
        beta[-1, 5:] = 1.0  # these control points (exactly; the basis map rounds them)
        ctrl = self.a + beta[:, :, None] * self.d[None, None, :]
        return PiecewisePath(ctrl, bas.breaks.copy()), (0,) * bas.P


class Curve:
    """Γ a hover-to-hover piecewise path (one piece per corridor box); β's end slopes zero."""

    hover = False
    fixed_ends = 2

    def __init__(self, path: PiecewisePath):
        self.g = path
        self.breaks = path.breaks

    def gamma(self, u: np.ndarray, n: int = NJ) -> list[np.ndarray]:
        return path_jets(self.g, np.clip(u, 0.0, 1.0), 1.0, n=n)

    def jets(self, b: np.ndarray) -> np.ndarray:
        return compose(self.gamma(b[0]), b)

    def path(self, bas: Basis, c: np.ndarray) -> tuple[PiecewisePath, tuple[int, ...]]:
        """Degree-9 pieces through σ_u's value and derivatives 1 … 4 at the basis' breaks and
        at the s where β reaches Γ's inner breaks (the nearest basis break moved there when
        it is within a third of a piece), and each piece's box (Γ's piece)."""
        br = bas.breaks.copy()
        fine = np.linspace(0.0, 1.0, 40 * bas.P + 1)
        beta = bas.derivs(c, fine)[0]
        h = 1.0 / bas.P
        extra = []
        for gb in self.breaks[1:-1]:
            k = int(np.searchsorted(beta, gb))       # β is nondecreasing on its hull … mostly
            k = min(max(k, 1), len(fine) - 1)
            lo, hi = fine[k - 1], fine[k]
            for _ in range(50):                      # bisection on β(s) = gb
                mid = 0.5 * (lo + hi)
                if bas.derivs(c, np.array([mid]))[0, 0] < gb:
                    lo = mid
                else:
                    hi = mid
            sb = 0.5 * (lo + hi)
            j = int(np.argmin(np.abs(br - sb)))
            if 0 < j < len(br) - 1 and abs(br[j] - sb) < h / 3:
                br[j] = sb
            else:
                extra.append(sb)
        br = np.unique(np.concatenate([br, extra]))
        b = bas.derivs(c, br)
        Y = compose(self.gamma(b[0]), b).transpose(1, 0, 2)               # (nb, 5, n_out)
        Y[0, 1:] = 0.0                                                   # hover (exact zeros)
        Y[-1, 1:] = 0.0
        mid = 0.5 * (br[:-1] + br[1:])
        box = self.g.piece_of(bas.derivs(c, mid)[0])
        return path_from_knots(Y, br), tuple(int(j) for j in box)

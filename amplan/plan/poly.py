"""Piecewise Bernstein polynomials on unit time, their derivatives and time dilation.

A segment's path σ_u(s), s ∈ [0, 1], is made of P pieces; piece j spans [b_j, b_{j+1}] with local
parameter u = (s − b_j)/h_j and control points X_j of shape (m + 1, n_out). With the duration
T of the segment, σ(t) = σ_u(t/T) and σ⁽ᵈ⁾(t) = σ_u⁽ᵈ⁾(t/T)/Tᵈ (ARCHITECTURE.md).
The Bernstein basis is well conditioned on [0, 1] and a piece lies in the convex hull of its
control points, so box constraints on the path become bounds on control points.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import comb


@lru_cache(maxsize=None)
def diff_matrix(m: int, d: int) -> np.ndarray:
    """Δ_d (m + 1 − d, m + 1): control points of the d-th derivative of a degree-m curve."""
    D = np.eye(m + 1)
    for r in range(d):
        n = m - r
        step = n * (np.eye(n, n + 1, 1) - np.eye(n, n + 1))
        D = step @ D
    return D


def bernstein(n: int, u: np.ndarray) -> np.ndarray:
    """Bernstein basis of degree n at u (shape (N,)) → (N, n + 1)."""
    u = np.asarray(u, dtype=float)[:, None]
    i = np.arange(n + 1)[None, :]
    return _binomials(n) * u ** i * (1.0 - u) ** (n - i)


@lru_cache(maxsize=None)
def _binomials(n: int) -> np.ndarray:
    return comb(n, np.arange(n + 1))[None, :]


def eval_matrix(m: int, d: int, u: np.ndarray) -> np.ndarray:
    """E (N, m + 1) with E @ X = d-th derivative (w.r.t. u) of the curve at u."""
    if d > m:
        return np.zeros((len(u), m + 1))
    return bernstein(m - d, u) @ diff_matrix(m, d)


@lru_cache(maxsize=None)
def elevation(n: int, m: int) -> np.ndarray:
    """(m + 1, n + 1): the control points of a degree-n Bernstein curve written in degree
    m ≥ n (degree elevation: exact; each row a convex combination)."""
    E = np.eye(n + 1)
    for q in range(n, m):  # q → q + 1: c'_i = i/(q + 1) c_{i−1} + (1 − i/(q + 1)) c_i
        a = np.arange(q + 2) / (q + 1)
        step = np.zeros((q + 2, q + 1))
        step[np.arange(1, q + 2), np.arange(q + 1)] = a[1:]
        step[np.arange(q + 1), np.arange(q + 1)] += 1.0 - a[:-1]
        E = step @ E
    return E


@lru_cache(maxsize=None)
def gram(n: int) -> np.ndarray:
    """∫₀¹ b_i,n b_j,n du, shape (n + 1, n + 1)."""
    i = np.arange(n + 1)
    return comb(n, i)[:, None] * comb(n, i)[None, :] / ((2 * n + 1) * comb(2 * n, i[:, None] + i[None, :]))


@dataclass(frozen=True, eq=False)
class PiecewisePath:
    """Unit-time piecewise Bernstein path. ctrl: (P, m + 1, n_out); breaks: (P + 1,) from 0 to 1."""

    ctrl: np.ndarray
    breaks: np.ndarray

    @property
    def order(self) -> int:
        return self.ctrl.shape[1] - 1

    @property
    def n_out(self) -> int:
        return self.ctrl.shape[2]

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Piece index and local parameter u for each s in [0, 1]."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        j = np.clip(np.searchsorted(self.breaks, s, side="right") - 1, 0, len(self.breaks) - 2)
        h = self.breaks[j + 1] - self.breaks[j]
        return j, (s - self.breaks[j]) / h

    def eval(self, s: np.ndarray, d: int = 0) -> np.ndarray:
        """d-th derivative w.r.t. s at s (N,) → (N, n_out)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        j, u = self.locate(s)
        out = np.empty((len(s), self.n_out))
        h = np.diff(self.breaks)
        for piece in np.unique(j):
            sel = j == piece
            E = eval_matrix(self.order, d, u[sel])
            out[sel] = (E @ self.ctrl[piece]) / h[piece] ** d
        return out

    def jets(self, s: np.ndarray, T: float, n: int = 5) -> list[np.ndarray]:
        """[σ, σ̇, σ̈, …] (n arrays of shape (N, n_out)) at s for duration T (time derivatives)."""
        return [self.eval(s, d) / T ** d for d in range(n)]

    def piece_of(self, s: np.ndarray) -> np.ndarray:
        return self.locate(s)[0]


# ------------------------------------------------------------------ knot-state (Hermite) pieces
# A piece of degree KNOT_ORDER = 9 is fixed by its value and derivatives 1 … 4 at both ends
# (KNOT_DERIVS = 5 numbers per end and output): pieces that share those "knot states" are C⁴ at
# their common break, the continuity the flatness map needs (jerk → body rates, snap → body
# torques). A piecewise path given by knot states (P + 1, 5, n_out) and breaks is what the
# optimal mode's optimizer works on (amplan.plan.trajopt).

KNOT_ORDER = 9
KNOT_DERIVS = 5


@lru_cache(maxsize=None)
def hermite_matrix() -> np.ndarray:
    """H (10, 10): the Bernstein control points of a degree-9 piece from its end data,
    c = H @ [p(0), p'(0), …, p⁗(0), p(1), p'(1), …, p⁗(1)] (derivatives w.r.t. the local u)."""
    rows = [eval_matrix(KNOT_ORDER, d, np.array([0.0]))[0] for d in range(KNOT_DERIVS)]
    rows += [eval_matrix(KNOT_ORDER, d, np.array([1.0]))[0] for d in range(KNOT_DERIVS)]
    return np.linalg.inv(np.array(rows))


def knot_data(Y: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """Per piece the end data in the local u (P, 10, n_out) from knot states Y (P + 1, 5, n_out)
    of s-derivatives: d/du = h_j d/ds on piece j of length h_j."""
    h = np.diff(breaks)
    sc = h[:, None] ** np.arange(KNOT_DERIVS)[None, :]                 # (P, 5)
    return np.concatenate([Y[:-1] * sc[:, :, None], Y[1:] * sc[:, :, None]], axis=1)


def path_from_knots(Y: np.ndarray, breaks: np.ndarray) -> PiecewisePath:
    """The degree-9 piecewise path (C⁴ at the breaks) through knot states Y (P + 1, 5, n_out):
    Y[j, d] = σ_u⁽ᵈ⁾(breaks[j]), s-derivatives of order d = 0 … 4."""
    breaks = np.asarray(breaks, dtype=float)
    ctrl = np.einsum("ij,pjk->pik", hermite_matrix(), knot_data(Y, breaks))
    return PiecewisePath(ctrl, breaks)


def knot_states(path: PiecewisePath, s: np.ndarray) -> np.ndarray:
    """σ_u⁽ᵈ⁾(s), d = 0 … 4, at s (N,) → (N, 5, n_out). At a break the right-hand piece is used
    (equal to the left one on a C⁴ path)."""
    s = np.asarray(s, dtype=float)
    return np.stack([path.eval(s, d) for d in range(KNOT_DERIVS)], axis=1)


def speed_energy(path: PiecewisePath, weights: np.ndarray) -> float:
    """Q = ∫₀¹ σ_u'ᵀ W σ_u' ds (W = diag(weights)), exact (Bernstein Gram matrix); a flight of
    duration T has ∫₀ᵀ σ̇ᵀ W σ̇ dt = Q/T (the kinetic-energy term of eq. 14a)."""
    m = path.order
    if m < 1:
        return 0.0
    D1 = diff_matrix(m, 1)
    G = D1.T @ gram(m - 1) @ D1
    h = np.diff(path.breaks)
    W = np.asarray(weights, dtype=float)
    return float(sum(np.einsum("ic,ij,jc,c->", X, G, X, W) / hj for X, hj in zip(path.ctrl, h)))

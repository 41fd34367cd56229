"""TOPPRA cross-check: time-optimal parametrization of the same flat-output path under the
constraints TOPPRA can express — a lower bound on any uniform dilation satisfying ours.

Constraints (each a relaxation of a Table I constraint, so the bound is valid):
- total thrust: ‖p̈_ec + g e3‖ ≤ Σ f_max / m_t,
- tilt: |φ|, |θ| ≤ t implies the total tilt ≤ arccos(cos² t), a cone on p̈_ec + g e3,
  both as outer polyhedral relaxations (linear rows, TOPPRA's seidel solver),
- joint velocities |η̇| ≤ η̇_max (exact).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .poly import PiecewisePath
from .vehicle.description import G
from .vehicle.model import VehicleModel

log = logging.getLogger(__name__)
logging.getLogger("toppra").setLevel(logging.WARNING)


def _path_class():
    from toppra.interpolator import AbstractGeometricPath

    class FlatPath(AbstractGeometricPath):
        def __init__(self, path: PiecewisePath):
            self.p = path

        def __call__(self, s, order=0):
            if np.isscalar(s) or np.ndim(s) == 0:
                return self.p.eval(np.array([float(s)]), order)[0]
            return self.p.eval(np.asarray(s, dtype=float), order)

        @property
        def dof(self):
            return self.p.n_out

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    return FlatPath


# Caps on ṡ and |s̈| keep TOPPRA's LPs bounded where the path derivatives vanish (hover ends).
# They can cost at most 1/SD_MAX + 2·SD_MAX/SDD_MAX seconds, subtracted from the bound.
SD_MAX = 1.0e3   # 1/s
SDD_MAX = 1.0e6  # 1/s²
CAP_COST = 1.0 / SD_MAX + 2.0 * SD_MAX / SDD_MAX


def _directions(n: int = 64) -> np.ndarray:
    """Unit vectors spread over the sphere (Fibonacci lattice, deterministic), shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (1 + 5 ** 0.5) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _cone_constraint(thrust_max_acc: float, kappa: float, n_dirs: int = 64, n_circle: int = 32):
    """Outer polyhedral relaxation of the thrust ball ‖p̈_ec + g e3‖ ≤ F/m and of the tilt cone
    ‖A_xy‖ ≤ κ A_z (A = p̈_ec + g e3) as a TOPPRA canonical linear constraint:
    rows n·(p' u + p'' x + g e3) ≤ h, u = s̈, x = ṡ². Every row is implied by the exact cone, so
    TOPPRA's duration stays a lower bound. (TOPPRA 0.6.10 disables its ECOS conic wrapper.)"""
    from toppra.constraint import DiscretizationType, LinearConstraint

    D = _directions(n_dirs)
    ang = 2 * np.pi * np.arange(n_circle) / n_circle
    C = np.column_stack([np.cos(ang), np.sin(ang), np.full(n_circle, -kappa)])
    F = np.vstack([D, C])
    h = np.concatenate([np.full(n_dirs, thrust_max_acc), np.zeros(n_circle)])

    class ThrustTiltConstraint(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.dof = -1
            self.identical = True
            self.set_discretization_type(DiscretizationType.Collocation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            d1 = path(gridpoints, 1)[:, :3]
            d2 = path(gridpoints, 2)[:, :3]
            c = np.tile([0.0, 0.0, G], (len(gridpoints), 1))
            xbound = np.tile([0.0, SD_MAX ** 2], (len(gridpoints), 1))
            ubound = np.tile([-SDD_MAX, SDD_MAX], (len(gridpoints), 1))
            return d1, d2, c, F, h, ubound, xbound

    return ThrustTiltConstraint()


def toppra_duration(vm: VehicleModel, path: PiecewisePath, tilt: float,
                    gridpoints: int = 201) -> float | None:
    """Minimum-time duration (s) of the path under the relaxed constraints, or None on failure."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    FlatPath = _path_class()
    fp = FlatPath(path)
    n = path.n_out
    vlim = np.full((n, 2), [-1e4, 1e4])
    if vm.k:
        vlim[4:, 0] = -vm.eta_vel
        vlim[4:, 1] = vm.eta_vel
    cons = [constraint.JointVelocityConstraint(vlim),
            _cone_constraint(float(vm.f_max.sum()) / vm.m_t, math.tan(math.acos(math.cos(tilt) ** 2)))]
    grid = np.unique(np.concatenate([np.linspace(0, 1, gridpoints), path.breaks]))
    try:
        inst = algo.TOPPRA(cons, fp, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    except Exception as e:  # toppra raises assorted errors on degenerate paths
        log.warning("TOPPRA failed: %s", e)
        return None
    if sd is None or not np.all(np.isfinite(sd)):
        return None
    # duration = ∫ ds / ṡ with ṡ piecewise linear in s² (constant s̈ per grid step)
    sd = np.sqrt(np.maximum(sd, 0.0))
    den = sd[:-1] + sd[1:]
    if np.any(den <= 0):
        return None
    return max(0.0, float(np.sum(2.0 * np.diff(grid) / den)) - CAP_COST)

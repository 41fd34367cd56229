"""TOPPRA cross-check: time-optimal parametrization of the same flat-output path under the
constraints TOPPRA can express — a lower bound on any uniform dilation satisfying ours.

Constraints (each a relaxation of a Table I constraint, so the bound is valid):
- total thrust: ‖p̈_ec + g e3‖ ≤ Σ f_max / m_t,
- tilt: |φ|, |θ| ≤ t implies the total tilt ≤ arccos(cos² t), a cone on p̈_ec + g e3,
  both as outer polyhedral relaxations (linear rows, TOPPRA's seidel solver),
- joint velocities |η̇| ≤ η̇_max (exact).

With `limits` (the mission's Table I limits) two more relaxations, both velocity bounds on ṡ:
- yaw rate: ψ̇ = (ω_y sin φ + ω_z cos φ)/cos θ (ZYX), so |φ|, |θ| ≤ t and |ω| ≤ ω_max per axis
  imply |ψ̇| ≤ (ω_y,max sin t + ω_z,max)/cos t: a velocity limit on the yaw coordinate;
- base velocity: ṗ_eb = ṗ_ec − R_eb(ω_b × c + ċ) with ċ = c'(s) ṡ, so |ṗ_eb,i| ≤ v_i and
  ‖ω_b‖ ≤ ‖ω_max‖ imply (|p'_ec,i(s)| − ‖c'(s)‖) ṡ ≤ v_i + ‖ω_max‖ ‖c(s)‖ per E axis i, with
  c(s) = c(η(s)) and c'(s) = ∂c/∂η η'(s) known along the path: a bound on ṡ² per grid point.
Body rates beyond yaw need the jerk (third order): TOPPRA cannot express them.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .poly import PiecewisePath
from ..vehicle.types import G
from ..vehicle.model import VehicleModel

log = logging.getLogger(__name__)
# TOPPRA logs its own numerical retries as warnings ("x[198] reduced from …"): noise to a user,
# since a failed cross-check is retried with smaller caps and reported once (toppra_duration)
logging.getLogger("toppra").setLevel(logging.ERROR)


def _path_class():
    from toppra.interpolator import AbstractGeometricPath

    class FlatPath(AbstractGeometricPath):
        def __init__(self, path: PiecewisePath):
            self.p = path

        def __call__(self, s, order=0):
            out = self.p.eval(s, order)  # rows of s (a scalar: one row, returned as a vector)
            return out[0] if np.ndim(s) == 0 else out

        @property
        def dof(self):
            return self.p.n_out

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    return FlatPath


# Caps (ṡ_max 1/s, |s̈|_max 1/s²) keep TOPPRA's LPs bounded where the path derivatives vanish
# (hover ends). They can cost at most 1/ṡ_max + 2·ṡ_max/|s̈|_max seconds, subtracted from the
# bound. The later pairs are tried when TOPPRA fails with the first: on a path whose CoM
# barely moves (a gripper-only segment, |p'_ec| ~ 1e-3 m) the thrust and tilt rows
# p'·s̈ + p''·ṡ² with s̈ up to 1e6 are too badly scaled for its LP ("controllable set can't be
# computed"), and a smaller s̈ cap (still far above any flyable s̈ ~ 1/T²) is not.
CAPS = ((1.0e3, 1.0e6), (1.0e3, 1.0e5), (1.0e2, 1.0e4))


def cap_cost(sd_max: float, sdd_max: float) -> float:
    return 1.0 / sd_max + 2.0 * sd_max / sdd_max


def _directions(n: int) -> np.ndarray:
    """Unit vectors spread over the sphere (Fibonacci lattice, deterministic), shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (1 + 5 ** 0.5) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _linear_constraint(params):
    """A TOPPRA canonical linear constraint (collocation, identical F/g at every grid point)
    whose parameters come from `params(path, gridpoints)` → (a, b, c, F, g, ubound, xbound)."""
    from toppra.constraint import DiscretizationType, LinearConstraint

    class _Linear(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.set_discretization_type(DiscretizationType.Collocation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return params(path, gridpoints)

    return _Linear()


def _cone_constraint(thrust_max_acc: float, kappa: float, n_dirs: int = 64, n_circle: int = 32,
                     caps: tuple[float, float] = CAPS[0]):
    """Outer polyhedral relaxation of the thrust ball ‖p̈_ec + g e3‖ ≤ F/m and of the tilt cone
    ‖A_xy‖ ≤ κ A_z (A = p̈_ec + g e3) as a TOPPRA canonical linear constraint:
    rows n·(p' u + p'' x + g e3) ≤ h, u = s̈, x = ṡ². Every row is implied by the exact cone, so
    TOPPRA's duration stays a lower bound. (TOPPRA 0.6.10 disables its ECOS conic wrapper.)"""
    D = _directions(n_dirs)
    ang = 2 * np.pi * np.arange(n_circle) / n_circle
    C = np.column_stack([np.cos(ang), np.sin(ang), np.full(n_circle, -kappa)])
    F = np.vstack([D, C])
    h = np.concatenate([np.full(n_dirs, thrust_max_acc), np.zeros(n_circle)])

    def params(path, gridpoints):
        d1 = path(gridpoints, 1)[:, :3]
        d2 = path(gridpoints, 2)[:, :3]
        c = np.tile([0.0, 0.0, G], (len(gridpoints), 1))
        xbound = np.tile([0.0, caps[0] ** 2], (len(gridpoints), 1))
        ubound = np.tile([-caps[1], caps[1]], (len(gridpoints), 1))
        return d1, d2, c, F, h, ubound, xbound

    return _linear_constraint(params)


def _base_velocity_constraint(vm: VehicleModel, v_max: np.ndarray, w_norm: float,
                              sd_max: float = CAPS[0][0]):
    """The base-velocity relaxation (module docstring) as a TOPPRA bound on x = ṡ² per grid point."""
    def params(path, gridpoints):
        d1 = path(gridpoints, 1)
        if vm.k:
            c, J = vm.vdyn.com_jacobian(path(gridpoints)[:, 4:])
            cn = np.linalg.norm(c, axis=1)
            dcn = np.linalg.norm(np.einsum("nij,nj->ni", J, d1[:, 4:]), axis=1)
        else:
            cn = np.full(len(gridpoints), float(np.linalg.norm(vm.com_offset(np.zeros(0)))))
            dcn = np.zeros(len(gridpoints))
        den = np.abs(d1[:, :3]) - dcn[:, None]
        num = v_max[None, :] + w_norm * cn[:, None]
        # the largest ṡ per axis; an axis whose path speed the arm's motion can cancel: none
        sd = np.divide(num, den, out=np.full_like(den, np.inf), where=den > 1e-12)
        x_max = np.minimum(np.min(sd, axis=1) ** 2, sd_max ** 2)
        xbound = np.column_stack([np.zeros(len(gridpoints)), x_max])
        return None, None, None, None, None, None, xbound

    return _linear_constraint(params)


def yaw_rate_bound(body_rate, tilt: float) -> float:
    """The yaw-rate relaxation (module docstring): |ψ̇| ≤ (ω_y,max sin t + ω_z,max)/cos t (rad/s)
    for |φ|, |θ| ≤ t and |ω_i| ≤ body_rate_i."""
    return float((body_rate[1] * math.sin(tilt) + body_rate[2]) / math.cos(tilt))


def toppra_duration(vm: VehicleModel, path: PiecewisePath, tilt: float,
                    gridpoints: int = 201, limits=None) -> float | None:
    """Minimum-time duration (s) of the path under the relaxed constraints, or None on failure.

    limits: the mission's Limits; with them the yaw-rate and base-velocity relaxations are added
    (module docstring), without them only thrust, tilt and joint velocities (as before)."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    FlatPath = _path_class()
    fp = FlatPath(path)
    n = path.n_out
    vlim = np.full((n, 2), [-1e4, 1e4])
    if vm.k:
        vlim[4:, 0] = vm.eta_vel_lo
        vlim[4:, 1] = vm.eta_vel_hi
    if limits is not None:
        yaw_rate = yaw_rate_bound(limits.body_rate, limits.tilt)
        vlim[3] = (-yaw_rate, yaw_rate)
    grid = np.unique(np.concatenate([np.linspace(0, 1, gridpoints), path.breaks]))
    for caps in CAPS:
        cons = [constraint.JointVelocityConstraint(vlim),
                _cone_constraint(float(vm.f_max.sum()) / vm.m_t,
                                 math.tan(math.acos(math.cos(tilt) ** 2)), caps=caps)]
        if limits is not None:
            cons.append(_base_velocity_constraint(vm, limits.base_velocity,
                                                  float(np.linalg.norm(limits.body_rate)), caps[0]))
        T = _solve(algo, cons, fp, grid)
        if T is not None:
            return max(0.0, T - cap_cost(*caps))
        log.debug("TOPPRA failed with caps %s", caps)
    log.warning("TOPPRA found no parametrization of this path (the cross-check is skipped)")
    return None


def _solve(algo, cons, fp, grid) -> float | None:
    """TOPPRA's duration (s) on the grid, None when it fails."""
    try:
        inst = algo.TOPPRA(cons, fp, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    except Exception as e:  # toppra raises assorted errors on degenerate paths
        log.debug("TOPPRA failed: %s", e)
        return None
    if sd is None or not np.all(np.isfinite(sd)):
        return None
    # duration = ∫ ds / ṡ with ṡ² piecewise linear in s (constant s̈ per grid step): Δs·2/(ṡ_i +
    # ṡ_i+1). TOPPRA returns ṡ itself (the square root of its x = ṡ²)
    sd = np.maximum(sd, 0.0)
    den = sd[:-1] + sd[1:]
    if np.any(den <= 0):
        return None
    return float(np.sum(2.0 * np.diff(grid) / den))

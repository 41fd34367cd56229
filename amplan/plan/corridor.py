"""The corridor on the whole vehicle, for the planner: the spatial QP's conservative convex
version and the check of the hover ends (the exact check at every sample is in constraints).

The QP constrains p_ec (the flat output) to boxes shrunk by `qp_margin`: how far any point of
the vehicle (base, rotors, links, tool; vehicle.geometry) can be from the system CoM along each
world axis, for any joint configuration and attitude within the tilt limit. A path inside the
shrunk boxes keeps the whole vehicle inside the corridor (sufficient, not necessary); the exact
check on the flatness map's forward kinematics decides.
"""
from __future__ import annotations

import numpy as np

from ..errors import InfeasibleError
from ..vehicle.geometry import com_bound_world, hover_bounds
from ..vehicle.model import VehicleModel


def qp_margin(vm: VehicleModel, tilt: float) -> np.ndarray:
    """(3,) m: the p_ec boxes' shrink per world axis over every joint configuration (module
    docstring)."""
    return com_bound_world(vm, tilt)


def qp_bounds(vm: VehicleModel, boxes, start: np.ndarray, end: np.ndarray,
              tilt: float) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """The QP's corridor shrink and joint bounds for one segment (start, end: σ at its hover
    ends): (margin (3,) or None without a corridor, η lower (k,), η upper (k,)).

    The shrink over every joint configuration (`qp_margin`) with the joint limits, when every
    box and every overlap of consecutive boxes is wider than twice that; else (a tight
    corridor) the shrink over the joint configurations between the segment's two hover ends
    only, with the joints' control points held between their end values (a convex
    restriction: the path's joints then stay there, and the shrink holds)."""
    if boxes is None:
        return None, vm.eta_lower, vm.eta_upper
    full = qp_margin(vm, tilt)
    spans = [b.hi - b.lo for b in boxes]
    spans += [np.minimum(a.hi, b.hi) - np.maximum(a.lo, b.lo) for a, b in zip(boxes, boxes[1:])]
    if all(np.all(w > 2 * full) for w in spans) or vm.k == 0:
        return full, vm.eta_lower, vm.eta_upper
    e0, e1 = start[4:], end[4:]
    lo, hi = np.minimum(e0, e1), np.maximum(e0, e1)
    return np.minimum(com_bound_world(vm, tilt, lo, hi), full), lo, hi


def endpoint_error(vm: VehicleModel, boxes, cfg, which: int, waypoint: str) -> InfeasibleError | None:
    """The hover configuration `cfg` at the start (which = 0) or the end (−1) of a segment must
    hold the whole vehicle inside its first / last box: None, or the error naming the body, the
    axis, by how much, and the box bound that would do."""
    if boxes is None:
        return None
    b = boxes[which]
    p = np.asarray(cfg.p_eb, float)
    if np.all(p - b.lo > vm.enclosing_radius) and np.all(b.hi - p > vm.enclosing_radius):
        return None  # every face farther than the vehicle can reach
    lo, hi = hover_bounds(vm, cfg.p_eb, cfg.psi, cfg.eta)       # (G, 3)
    below, above = b.lo[None, :] - lo, hi - b.hi[None, :]
    worst = np.maximum(below, above)
    if worst.max() <= 1e-9:
        return None
    g, ax = np.unravel_index(int(np.argmax(worst)), worst.shape)
    k = which % len(boxes) + 1
    when = ("at the start of the segment (t = 0 s, the previous hover: the first box of a "
            "corridor must contain it)" if which == 0 else "hovering at the waypoint (end of the "
            "segment)")
    side, bound = ("lo", lo[g, ax]) if below[g, ax] >= above[g, ax] else ("hi", hi[g, ax])
    body = vm.geometry.groups[g]
    return InfeasibleError(waypoint, "corridor",
                           f"the vehicle's {body} reaches {worst[g, ax]:.3f} m beyond corridor "
                           f"box {k} on {'xyz'[ax]} {when} (base at "
                           f"{np.round(cfg.p_eb, 3).tolist()}, joints "
                           f"{np.round(cfg.eta, 3).tolist()}): move the waypoint or set box {k} "
                           f"{side}.{'xyz'[ax]} to {bound:.3f}")

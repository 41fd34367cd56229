"""The vehicle's shape for the corridor: every body as a few simple solids in its own frame.

A corridor keeps the whole vehicle out of obstacles, so it is checked on every body, not on a
point with an offset. The solids are the ones the vehicle's URDF draws as collision geometry:

- the base: its central box (`base.size`, full edge lengths, centred on the base origin;
  default the uniform box of the base's mass and inertia, edge² = 6(I_j + I_k − I_i)/m), a tube
  from the base origin to each rotor (ROTOR_ARM_RADIUS) and each rotor's disc
  (`rotors.prop_radius`, PROP_HALF_THICKNESS; default half the smallest distance between two
  rotor centres, the largest propellers that do not overlap);
- every link: a servo (a sphere of 1.4× the link's radius) at its joint and a tube to where
  the next body hangs (the next joint's origin, else the tool's, else twice its CoM), of the
  link's radius (`link.radius`; default the radius of a uniform rod with the link's mass and
  smallest principal moment of inertia, √(2 I_min / m));
- the tool: its box in the tool frame (`tool.size`; default by kind, TOOL_BOX).

Each solid's extent along a world axis is exact in closed form: a box with world half-edges W
(columns): Σ_j |W_ij|; a capsule's ends ± its radius (a tube is drawn as a cylinder: the capsule
holds it); a disc of radius ρ, half-thickness t and world normal n: ρ·√(1 − n_i²) + t|n_i|. The
exact corridor check (plan.constraints, and flatmap.c) evaluates these at every dense sample from
the forward kinematics the flatness map already computes, group by group (the base, each link,
the tool). A box side is a half-space: it holds the convex hull of whatever it holds, so what
lies between the solids (a mount between the base and the first servo) is covered too.

Bounds over all joint configurations (the joint box) are maximized numerically (`_box_max`: a
Halton sample and the corners, then projected gradient ascent from the best ones): `reach` (how
far the vehicle reaches from the base origin along each body axis, checked against d_am) and
`com_bound_world` (how far any point of the vehicle can be from the system CoM along each world
axis at any yaw and tilt up to the limit: the spatial QP's conservative convex version of the
corridor, on p_ec).
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import vdyn as vd
from .types import VehicleDescription

BOX, DISC, CAPSULE = 0, 1, 2
PSTRIDE = 20  # reals per solid in flatmap.c: frame, kind, group, a (3), b (3), M (9), r, t
ROTOR_ARM_RADIUS = 0.008   # m, the tube from the base origin to each rotor
PROP_HALF_THICKNESS = 0.005
SERVO_SCALE = 1.4          # a link's servo: a sphere of this times the link's radius
#: the tool's box by kind (m, tool frame): a RealSense-D435-like bar (optical axis x), a palm,
#: a cube
TOOL_BOX = {"camera": (0.025, 0.09, 0.025), "gripper": (0.04, 0.08, 0.03),
            "sensor": (0.04, 0.04, 0.04), "none": (0.02, 0.02, 0.02)}


@dataclass(frozen=True, eq=False)
class Solid:
    """One solid in the frame `frame` (−1: the base frame B; j: joint j's frame after its
    motion). a: centre / first capsule end (3,) m; b: second capsule end; M (3, 3): a box's
    half-edges (columns, in the frame), a disc's unit normal (column 0); r: disc or capsule
    radius (m); t: a disc's half-thickness (m); for a capsule −1 marks its end b as the
    previous solid's centre (a shortcut of flatmap.c; 0 otherwise)."""

    frame: int
    kind: int
    group: int
    a: np.ndarray
    b: np.ndarray
    M: np.ndarray
    r: float
    t: float = 0.0


@dataclass(frozen=True, eq=False)
class Geometry:
    """The solids of a vehicle and the names of their groups (the base, each link, the tool)."""

    solids: tuple[Solid, ...]
    groups: tuple[str, ...]

    def packed(self) -> np.ndarray:
        """(P, PSTRIDE) rows for flatmap.c."""
        rows = [[s.frame, s.kind, s.group, *s.a, *s.b, *np.asarray(s.M).ravel(), s.r, s.t]
                for s in self.solids]
        return np.array(rows, dtype=float).reshape(len(rows), PSTRIDE)

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(self.packed().tobytes()).hexdigest()


def rod_radius(mass: float, inertia: np.ndarray) -> float:
    """The radius of a uniform rod (solid cylinder) with this mass and smallest principal
    moment, √(2 I_min / m) (0 for a massless link)."""
    if mass <= 0:
        return 0.0
    return float(math.sqrt(max(2.0 * float(np.linalg.eigvalsh(inertia)[0]) / mass, 0.0)))


def inertia_box(mass: float, inertia: np.ndarray) -> np.ndarray:
    """(3,) edge lengths of the uniform box with this mass and the inertia's diagonal
    (I_x = m(b² + c²)/12 …)."""
    d = np.diag(np.asarray(inertia, dtype=float))
    return np.sqrt(np.maximum(6.0 * (d.sum() - 2.0 * d) / mass, 0.0))


def default_prop_radius(desc: VehicleDescription) -> float:
    pos = np.array([r.position for r in desc.rotors], dtype=float)
    d = np.linalg.norm(pos[:, None] - pos[None, :], axis=2)
    return float(d[np.triu_indices(len(pos), 1)].min() / 2.0)


def shape(desc: VehicleDescription) -> dict:
    """The sizes the solids use, defaults resolved (m): base_size (3,), prop_radius, link_radius
    (k,), tool_size (3,)."""
    b = desc.base
    return dict(
        base_size=np.asarray(b.size if b.size is not None else inertia_box(b.mass, b.inertia),
                             float),
        prop_radius=float(desc.prop_radius if desc.prop_radius is not None
                          else default_prop_radius(desc)),
        link_radius=np.array([j.link.radius if j.link.radius is not None
                              else rod_radius(j.link.mass, j.link.inertia) for j in desc.joints]),
        tool_size=np.asarray(desc.tool.size if desc.tool.size is not None
                             else TOOL_BOX.get(desc.tool.kind, TOOL_BOX["none"]), float))


def vehicle_geometry(desc: VehicleDescription) -> Geometry:
    """The solids of `desc` (module docstring)."""
    sh = shape(desc)
    groups = ["base"]
    zero = np.zeros(3)
    eye = np.eye(3)
    solids = [Solid(-1, BOX, 0, zero, zero, np.diag(sh["base_size"] / 2.0), 0.0)]
    disc = np.zeros((3, 3))
    disc[:, 0] = (0.0, 0.0, 1.0)
    for r in desc.rotors:  # (the arm after its disc: flatmap.c reuses the disc's centre, t < 0)
        p = np.asarray(r.position, float)
        solids.append(Solid(-1, DISC, 0, p, p, disc, sh["prop_radius"], PROP_HALF_THICKNESS))
        solids.append(Solid(-1, CAPSULE, 0, zero, p, eye, ROTOR_ARM_RADIUS, -1.0))
    tool = desc.tool
    for j, jt in enumerate(desc.joints):
        groups.append(jt.link.name)
        if j + 1 < desc.k:
            end = np.asarray(desc.joints[j + 1].origin_p, float)
        elif tool.parent == j:
            end = np.asarray(tool.origin_p, float)
        else:
            end = 2.0 * np.asarray(jt.link.com, float)
        r = float(sh["link_radius"][j])
        solids.append(Solid(j, CAPSULE, j + 1, zero, zero, eye, SERVO_SCALE * r))
        solids.append(Solid(j, CAPSULE, j + 1, zero, end, eye, r))
    groups.append("tool")
    tp = np.asarray(tool.origin_p, float)
    M = np.asarray(tool.origin_R, float) @ np.diag(sh["tool_size"] / 2.0)
    solids.append(Solid(tool.parent, BOX, len(groups) - 1, tp, tp, M, 0.0))
    return Geometry(tuple(solids), tuple(groups))


def world_bounds(geom: Geometry, R: np.ndarray, p: np.ndarray, chain_R: np.ndarray | None,
                 chain_p: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Per group, the smallest and largest world coordinate of its solids at N samples,
    column-wise: R (3, 3, N) = R_eb, p (3, N) = p_eb; chain_R (3, 3, k, N), chain_p (3, k, N):
    each joint frame in B (vdyn.ChainState.R, .p; None without joints). → lo, hi (3, G, N)."""
    N = p.shape[1]
    G = len(geom.groups)
    lo = np.full((3, G, N), np.inf)
    hi = np.full((3, G, N), -np.inf)
    frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for s in geom.solids:
        if s.frame not in frames:
            if s.frame < 0:
                frames[s.frame] = (R, p)
            else:
                frames[s.frame] = (vd.matmul(R, chain_R[:, :, s.frame]),
                                   p + vd.rot(R, chain_p[:, s.frame]))
        Rf, pf = frames[s.frame]
        a = pf + vd.rot(Rf, s.a)
        if s.kind == CAPSULE:
            e = pf + vd.rot(Rf, s.b)
            l, h = np.minimum(a, e) - s.r, np.maximum(a, e) + s.r
        elif s.kind == DISC:
            n = vd.rot(Rf, s.M[:, 0])
            ext = s.r * np.sqrt(np.maximum(1.0 - n * n, 0.0)) + s.t * np.abs(n)
            l, h = a - ext, a + ext
        else:
            W = np.einsum("ijn,jk->ikn", Rf, s.M)
            ext = np.abs(W).sum(axis=1)
            l, h = a - ext, a + ext
        np.minimum(lo[:, s.group], l, out=lo[:, s.group])
        np.maximum(hi[:, s.group], h, out=hi[:, s.group])
    return lo, hi


def enclosing_radius(geom: Geometry, desc: VehicleDescription) -> float:
    """The radius of a ball around the base origin that holds the vehicle in every attitude
    and joint configuration (m): per solid, the chain's offsets up to its frame, its points'
    distance in that frame and its own extent (prismatic joints at their farthest limit)."""
    reach = [0.0]
    for j in desc.joints:
        travel = max(abs(j.lower), abs(j.upper)) if j.kind == "prismatic" else 0.0
        reach.append(reach[-1] + float(np.linalg.norm(j.origin_p)) + travel)
    out = 0.0
    for sol in geom.solids:
        base = reach[sol.frame + 1] if sol.frame >= 0 else 0.0
        pts = max(float(np.linalg.norm(sol.a)), float(np.linalg.norm(sol.b)))
        ext = (sol.r + (sol.t if sol.kind == DISC else 0.0) if sol.kind != BOX
               else float(np.linalg.norm(sol.M)))
        out = max(out, base + pts + ext)
    return out


def hover_bounds(vm, p_eb: np.ndarray, psi: float, eta: np.ndarray):
    """world_bounds at one hover configuration (level, yaw ψ, joints η): lo, hi (G, 3). The
    same closed forms, for one sample with 3 × 3 products (the joint frames from Pinocchio's
    forward kinematics): world_bounds' array overhead dominates a single sample."""
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p = np.asarray(p_eb, float)
    frames = vm.frames_in_body(np.asarray(eta, float))[:vm.k] if vm.k else []
    world = [(R @ Rj, p + R @ pj) for Rj, pj in frames]
    geom = vm.geometry
    G = len(geom.groups)
    lo, hi = np.full((G, 3), np.inf), np.full((G, 3), -np.inf)
    for sol in geom.solids:
        Rf, pf = (R, p) if sol.frame < 0 else world[sol.frame]
        a = pf + Rf @ sol.a
        if sol.kind == CAPSULE:
            e = pf + Rf @ sol.b
            l, h = np.minimum(a, e) - sol.r, np.maximum(a, e) + sol.r
        elif sol.kind == DISC:
            n = Rf @ sol.M[:, 0]
            ext = sol.r * np.sqrt(np.maximum(1.0 - n * n, 0.0)) + sol.t * np.abs(n)
            l, h = a - ext, a + ext
        else:
            ext = np.abs(Rf @ sol.M).sum(axis=1)
            l, h = a - ext, a + ext
        lo[sol.group] = np.minimum(lo[sol.group], l)
        hi[sol.group] = np.maximum(hi[sol.group], h)
    return lo, hi


# ------------------------------------------------------------------ bounds over the joint box

def _halton(n: int, k: int) -> np.ndarray:
    """The first n points of the k-dimensional Halton sequence (radical inverses in the first k
    primes), (n, k): a deterministic low-discrepancy sample of [0, 1)^k."""
    primes = []
    c = 2
    while len(primes) < k:
        if all(c % p for p in primes):
            primes.append(c)
        c += 1
    out = np.zeros((n, k))
    idx = np.arange(1, n + 1)
    for j, b in enumerate(primes):
        i, f = idx.copy(), np.ones(n)
        while np.any(i > 0):
            f /= b
            out[:, j] += f * (i % b)
            i //= b
    return out


@lru_cache(maxsize=None)
def _unit_points(k: int, log2n: int) -> np.ndarray:
    """Halton points (2^log2n), the corners (k ≤ 10) and the centre of [0, 1]^k."""
    pts = _halton(2 ** log2n, k)
    if k <= 10:
        pts = np.vstack([pts, np.array(np.meshgrid(*[[0.0, 1.0]] * k)).reshape(k, -1).T])
    return np.vstack([pts, np.full((1, k), 0.5)])


def _box_max(fun, lo: np.ndarray, hi: np.ndarray, log2n: int = 9, starts_per: int = 3,
             iters: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """Maxima over the box [lo, hi] (k,) of each column of fun: (M, k) → (M, c): (c,) values and
    (c, k) maximizers. A Halton sample (2^log2n points), the corners (k ≤ 10) and the centre,
    then projected gradient ascent (central differences, adaptive step) from the `starts_per`
    best of each column. Deterministic. A degenerate box (lo = hi on some joints) is fine."""
    k = len(lo)
    if k == 0:
        v = fun(np.zeros((1, 0)))[0]
        return v, np.zeros((len(v), 0))
    X = lo + _unit_points(k, log2n) * (hi - lo)
    V = fun(X)
    c = V.shape[1]
    best_v, best_x = V.max(axis=0), X[np.argmax(V, axis=0)]
    span = hi - lo
    if not np.any(span > 0):
        return best_v, best_x
    starts = np.argsort(-V, axis=0)[:starts_per].T.ravel()    # (c·starts_per,) start rows
    col = np.repeat(np.arange(c), starts_per)
    x = X[starts].copy()
    f = V[starts, col]
    step = np.full(len(x), 0.05)
    h = np.maximum(1e-6 * span, 1e-12)
    for _ in range(iters):
        if np.all(step < 1e-7):
            break
        probe = np.concatenate([x[:, None, :] + np.diag(h)[None], x[:, None, :] - np.diag(h)[None]],
                               axis=1).reshape(-1, k)
        Vp = fun(np.clip(probe, lo, hi)).reshape(len(x), 2 * k, c)[np.arange(len(x)), :, col]
        g = (Vp[:, :k] - Vp[:, k:]) * span                    # ascent direction, range-scaled
        gn = np.linalg.norm(g, axis=1, keepdims=True)
        d = np.where(gn > 0, g / np.where(gn > 0, gn, 1.0), 0.0)
        trial = np.clip(x + step[:, None] * d * span, lo, hi)
        ft = fun(trial)[np.arange(len(x)), col]
        up = ft > f
        x[up], f[up] = trial[up], ft[up]
        step = np.where(up, step * 1.5, step * 0.5)
    for j in range(c):
        sel = col == j
        i = int(np.argmax(f[sel]))
        if f[sel][i] > best_v[j]:
            best_v[j], best_x[j] = f[sel][i], x[sel][i]
    return best_v, best_x


def _points_in_body(vm, eta: np.ndarray):
    """Every solid's points in B at configurations eta (M, k), with the CoM: (list of
    (solid, points (3, M) per point)), c (3, M)."""
    geom = vm.geometry
    M = eta.shape[0]
    st = vm.vdyn.chain(eta.T) if vm.k else None
    c = st.c if st is not None else np.repeat(vm.com_offset(np.zeros(0))[:, None], M, axis=1)
    out = []
    for s in geom.solids:
        if s.frame < 0:
            pts = [np.repeat(s.a[:, None], M, axis=1)]
            if s.kind == CAPSULE:
                pts.append(np.repeat(s.b[:, None], M, axis=1))
        else:
            Rj, pj = st.R[:, :, s.frame], st.p[:, s.frame]
            pts = [pj + vd.rot(Rj, s.a)] + ([pj + vd.rot(Rj, s.b)] if s.kind == CAPSULE else [])
        out.append((s, pts))
    return out, c


def _reach_fun(vm):
    """fun for _box_max: (M, k) → (M, 6): how far the vehicle reaches from the base origin
    along +x_b, +y_b, +z_b, −x_b, −y_b, −z_b."""
    def fun(eta):
        M = eta.shape[0]
        R = np.repeat(np.eye(3)[:, :, None], M, axis=2)
        st = vm.vdyn.chain(eta.T) if vm.k else None
        lo, hi = world_bounds(vm.geometry, R, np.zeros((3, M)), None if st is None else st.R,
                              None if st is None else st.p)
        return np.concatenate([hi.max(axis=1), -lo.min(axis=1)]).T
    return fun


_CACHE: dict[tuple, tuple] = {}


def _key(vm, *extra) -> tuple:
    return (vm.mass_fingerprint, vm.geometry.fingerprint,
            vm.eta_lower.tobytes(), vm.eta_upper.tobytes(), *extra)


def reach(vm) -> tuple[np.ndarray, np.ndarray]:
    """How far the vehicle reaches from the base origin along each body axis, over every joint
    configuration: (3,) m, the larger of the + and − sides; and (3, k) the joints where it does."""
    key = _key(vm, "reach")
    if key not in _CACHE:
        v, x = _box_max(_reach_fun(vm), vm.eta_lower, vm.eta_upper)
        side = np.where(v[:3] >= v[3:], 0, 3) + np.arange(3)
        _CACHE[key] = (v[side], x[side])
    v, x = _CACHE[key]
    return v.copy(), x.copy()


def _com_bound_fun(vm, s: float):
    """(M, k) → (M, 2): per configuration, the horizontal and vertical bound of
    `com_bound_world` (s: the largest lean of z_b)."""
    ext = []
    for sol in vm.geometry.solids:
        if sol.kind == CAPSULE:
            ext.append((sol.r, sol.r))
        elif sol.kind == DISC:
            ext.append((sol.r + s * sol.t, s * sol.r + sol.t))
        elif sol.frame < 0:  # a box in B: its corners c, as the points v above
            c = np.array([sol.M @ sg for sg in np.array(np.meshgrid(*[[-1.0, 1.0]] * 3))
                          .reshape(3, -1).T])
            cxy, cz = np.hypot(c[:, 0], c[:, 1]), np.abs(c[:, 2])
            ext.append((float(np.max(cxy + s * cz)), float(np.max(s * cxy + cz))))
        else:  # a box on a link (it turns with it): the sphere through its corners
            rad = float(np.linalg.norm(sol.M))
            ext.append((rad, rad))

    def fun(eta):
        pts, c = _points_in_body(vm, eta)
        h = np.full(eta.shape[0], -np.inf)
        v = np.full(eta.shape[0], -np.inf)
        for (_, ps), (eh, ev) in zip(pts, ext):
            for q in ps:
                d = q - c
                dxy, dz = np.hypot(d[0], d[1]), np.abs(d[2])
                h = np.maximum(h, dxy + s * dz + eh)
                v = np.maximum(v, dz + s * dxy + ev)
        return np.column_stack([h, v])
    return fun


def com_bound_world(vm, tilt: float, lo: np.ndarray | None = None,
                    hi: np.ndarray | None = None) -> np.ndarray:
    """How far any point of the vehicle can be from the system CoM along each world axis, for
    any joint configuration in [lo, hi] (default: the joint limits; a sub-box is searched with
    a smaller sample), any yaw and roll, pitch up to `tilt`: (3,) m.

    A point v = x − c(η) in B lands at R v; with |φ|, |θ| ≤ tilt the body z axis leans at most
    s = sin(arccos(cos² tilt)) from the vertical, so |(R v)_x| ≤ |v_xy| + s|v_z| and
    |(R v)_z| ≤ |v_z| + s|v_xy|, plus each solid's own extent along that direction (a capsule's
    radius, a disc's ρ + st horizontally and sρ + t vertically, a box in B its corners' like
    the points', a box on a link the sphere through its corners)."""
    s = math.sin(math.acos(math.cos(tilt) ** 2))
    full = lo is None
    lo = vm.eta_lower if lo is None else np.asarray(lo, float)
    hi = vm.eta_upper if hi is None else np.asarray(hi, float)
    key = _key(vm, "com", round(float(tilt), 12), np.round(lo, 9).tobytes(),
               np.round(hi, 9).tobytes())
    if key not in _CACHE:
        opts = {} if full else dict(log2n=5, starts_per=1, iters=25)
        _CACHE[key] = _box_max(_com_bound_fun(vm, s), lo, hi, **opts)[0]
    h, v = _CACHE[key]
    return np.array([h, h, v])


def base_clearance(desc: VehicleDescription) -> tuple[np.ndarray, np.ndarray]:
    """How far the base with its rotors reaches from the base origin at hover (level), at the
    yaw where it reaches least: (lower (3,), upper (3,)) per world axis, each minimized over yaw
    on its own, and the narrowest total width (3,) (one yaw for both sides). A necessary
    condition on corridors, whatever the yaw and the arm: every box at least `width` wide, a
    base position at least `lower` / `upper` inside. Less 1 mm for the yaw grid."""
    geom = vehicle_geometry(desc)
    base = Geometry(tuple(s for s in geom.solids if s.group == 0), ("base",))
    psi = np.linspace(0.0, 2 * np.pi, 3601)[:-1]
    c, s = np.cos(psi), np.sin(psi)
    R = np.zeros((3, 3, len(psi)))
    R[0, 0], R[0, 1], R[1, 0], R[1, 1], R[2, 2] = c, -s, s, c, 1.0
    lo, hi = world_bounds(base, R, np.zeros((3, len(psi))), None, None)
    lo, hi = -lo[:, 0], hi[:, 0]                       # (3, n) reach below / above
    tol = 1e-3
    return (np.maximum(lo.min(axis=1) - tol, 0.0), np.maximum(hi.min(axis=1) - tol, 0.0),
            np.maximum((lo + hi).min(axis=1) - 2 * tol, 0.0))

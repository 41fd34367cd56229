"""A picture of a URDF's visual geometry, rendered headless (the README's Foxglove-like view).

The URDF is parsed by urdfdom through Pinocchio (`buildModelFromXML`,
`buildGeomFromUrdfString`), the geometry placed at a joint configuration
(`updateGeometryPlacements`), and its boxes, cylinders and spheres drawn as triangles by
matplotlib's Agg backend (no display, no OpenGL). Nothing is drawn that the URDF does not say.

    python -m amplan.report.urdf_view outputs/recon_4dof/plan.mcap docs/robot_description.png

draws the file's /robot_description at the joint setpoints of the middle moving sample.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def _box(half: np.ndarray) -> list[np.ndarray]:
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [s[list(f)] for f in faces]


def _cylinder(r: float, half_len: float, n: int = 24) -> list[np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n + 1)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    lo = np.column_stack([ring, np.full(n + 1, -half_len)])
    hi = np.column_stack([ring, np.full(n + 1, half_len)])
    sides = [np.array([lo[i], lo[i + 1], hi[i + 1], hi[i]]) for i in range(n)]
    return sides + [lo[:-1], hi[:-1]]


def _sphere(r: float, n: int = 12) -> list[np.ndarray]:
    th, ph = np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n + 1)
    p = r * np.stack([np.outer(np.sin(th), np.cos(ph)), np.outer(np.sin(th), np.sin(ph)),
                      np.outer(np.cos(th), np.ones_like(ph))], axis=-1)
    return [np.array([p[i, j], p[i, j + 1], p[i + 1, j + 1], p[i + 1, j]])
            for i in range(n) for j in range(2 * n)]


def _faces(shape) -> list[np.ndarray]:
    """Polygons (in the shape's frame) of a coal Box, Cylinder or Sphere; [] for others."""
    kind = type(shape).__name__
    if kind == "Box":
        return _box(np.asarray(shape.halfSide, float))
    if kind == "Cylinder":
        return _cylinder(float(shape.radius), float(shape.halfLength))
    if kind == "Sphere":
        return _sphere(float(shape.radius))
    return []


def placed_faces(urdf: str, joints: dict[str, float]) -> list[tuple[np.ndarray, tuple]]:
    """(polygon (n, 3) in the URDF root frame, rgba) of every visual, joints by name (rad, m;
    absent: 0)."""
    import pinocchio as pin

    model = pin.buildModelFromXML(urdf)
    geom = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
    data, gdata = model.createData(), pin.GeometryData(geom)
    q = pin.neutral(model)
    for name, value in joints.items():
        if model.existJointName(name):
            q[model.joints[model.getJointId(name)].idx_q] = value
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    out = []
    for obj, M in zip(geom.geometryObjects, gdata.oMg):
        color = tuple(float(c) for c in obj.meshColor)
        for f in _faces(obj.geometry):
            out.append((f @ M.rotation.T + M.translation, color))
    return out


def uniform_polygons(polygons: list[np.ndarray]) -> np.ma.MaskedArray:
    """The polygons as one (n, k, 3) masked array, k their largest vertex count: each shorter
    polygon padded with copies of its last vertex, masked (matplotlib leaves masked vertices out
    of the projection and the depth sort, as it does its own padding).

    Matplotlib (3.11, issue #32272) stores polygons of different lengths in an `np.empty` array
    and autoscales from and projects the unused entries with the rest: uninitialized memory,
    so now and then values near the float maximum, an overflow, or infinite limits. A masked
    array of finite values is its documented input for polygons of equal length."""
    n = np.array([len(p) for p in polygons])
    k = int(n.max())
    data = np.array([np.vstack([p, np.repeat(p[-1:], k - len(p), axis=0)]) for p in polygons])
    mask = np.arange(k)[None, :, None] >= n[:, None, None]
    return np.ma.MaskedArray(data, np.broadcast_to(mask, data.shape))


def render(urdf: str, joints: dict[str, float], path: Path, title: str = "") -> Path:
    """Write a PNG of the URDF's visual geometry at `joints` to `path` (atomically)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..atomic import atomic_path

    faces = placed_faces(urdf, joints)
    fig = Figure(figsize=(7, 5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    # the limits are set below from the polygons themselves (autolim off)
    ax.add_collection3d(Poly3DCollection(uniform_polygons([f for f, _ in faces]),
                                         facecolors=[c for _, c in faces],
                                         edgecolors=(0, 0, 0, 0.15), linewidths=0.2),
                        autolim=False)
    pts = np.concatenate([f for f, _ in faces])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    for set_lim, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        set_lim(m - half, m + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-60)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title, fontsize=9)
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    return Path(path)


def render_plan(mcap: Path, png: Path) -> Path:
    """The plan file's /robot_description at the joint setpoints of its middle moving sample."""
    from ..export import read_mcap

    rec = read_mcap(mcap)
    moving = np.flatnonzero(rec.moving)
    i = int(moving[len(moving) // 2]) if moving.size else 0
    joints = dict(zip(rec.joint_names, rec.joint_position[i].tolist()))
    return render(rec.urdf, joints, png, f"{rec.metadata.get('vehicle_name', '')}: "
                                         f"/robot_description at t = {rec.t[i]:.2f} s "
                                         f"(urdfdom via Pinocchio, matplotlib)")


if __name__ == "__main__":
    print(render_plan(Path(sys.argv[1]), Path(sys.argv[2])))

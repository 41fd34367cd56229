"""Plots of a plan (and of its closed-loop tracking) for `outputs/<mission>/plots/`.

`make_plots(result, out_dir, tracking=None)` writes PNG files and returns their paths:

=================  ==========================================================================
flat_outputs.png   σ over time: p_ec (m), ψ (rad), η (rad / m per joint kind)
base.png           base position, velocity (± limits), roll/pitch (± tilt limit), yaw
body_rates.png     ω_b x, y, z (rad/s) with ± body-rate limits
joints.png         one row per joint: position, velocity, effort with their limits (k ≥ 1 only)
rotors.png         rotor thrusts in [0, f_max], total thrust in (0, Σ f_max], body torque
margins.png        per segment: the 10 normalized Table I margins, the binding one highlighted
tracking.png       only with `tracking`: base and tool errors x, z, ‖·‖ (mm), like Fig. 4
path3d.png         3D and top views of CoM, base and tool paths, tool targets, corridor boxes
=================  ==========================================================================

Time plots shade the hover holds (grey) and mark segment starts; limit lines are dashed.
Every figure has a fixed size (`figure_size`) and DPI, is drawn with matplotlib's default style
(no user matplotlibrc), and is saved without version or date metadata, so the same plan gives
byte-identical files. With `plan_sha256` each PNG names the plan.mcap it belongs to in a text
chunk (`PLAN_KEY`; read it back with `plan_digest_of`). The Axes are placed by `_arrange` (constrained layout's rules, from text
extents measured without drawing; no layout engine, so each figure is drawn once). matplotlib
is imported inside `make_plots` only (Agg canvas, no pyplot).
Files are written atomically; known plot names that this call did not write (joints.png for a
k = 0 vehicle, tracking.png without tracking) are removed so that a folder never mixes plots of
two plans.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..atomic import atomic_path
from ..plan.constraints import NAMES

if TYPE_CHECKING:  # pragma: no cover
    from ..plan.types import SampledPlan
    from ..plan.planner import PlanResult
    from ..verify.types import Tracking

log = logging.getLogger(__name__)

G = 9.80665
DPI = 110
PLOT_NAMES = ("flat_outputs.png", "base.png", "body_rates.png", "joints.png", "rotors.png",
              "margins.png", "tracking.png", "path3d.png")
MARGIN_CLIP = (-0.1, 1.0)   # display range of the normalized margins
PLAN_KEY = "amplan:plan_sha256"   # PNG tEXt keyword: the sha256 of the plan.mcap plotted
_W = 11.0                   # figure width (in)
_RC = {"font.size": 8.5, "axes.titlesize": 9, "axes.labelsize": 8.5, "legend.fontsize": 7.5,
       "xtick.labelsize": 7.5, "ytick.labelsize": 7.5, "figure.titlesize": 11,
       "axes.grid": True, "grid.alpha": 0.35, "grid.linewidth": 0.6, "lines.linewidth": 1.3,
       "legend.framealpha": 0.85, "savefig.dpi": DPI, "figure.dpi": DPI, "path.simplify": False,
       "svg.hashsalt": "amplan"}
_XYZ = ("#1f77b4", "#d62728", "#2ca02c")   # x, y, z colours (also roll, pitch, yaw)
_LIMIT = dict(ls="--", lw=1.0, color="0.25")
_HOLD = "0.88"


def figure_size(name: str, k: int = 0, n_segments: int = 1) -> tuple[float, float]:
    """(width, height) in inches of plot `name` for a k-joint vehicle and n segments.

    The PNG is round(width·DPI) × round(height·DPI) pixels.
    """
    if name == "joints.png":
        return _W, 1.0 + 2.1 * max(k, 1)
    if name == "margins.png":
        cols = _margin_cols(n_segments)
        rows = max(1, math.ceil(n_segments / cols))
        return _W, 0.9 + 2.6 * rows
    return {"flat_outputs.png": (_W, 8.5), "base.png": (_W, 9.0), "body_rates.png": (_W, 7.0),
            "rotors.png": (_W, 8.5), "tracking.png": (_W, 6.5),
            "path3d.png": (_W, 5.4)}[name]


def _margin_cols(n: int) -> int:
    return 1 if n <= 1 else 2 if n <= 4 else 3


# ------------------------------------------------------------------------------ helpers

def _joint_units(joint) -> tuple[str, str, str]:
    """(position, velocity, effort) units of a joint."""
    if joint.kind == "prismatic":
        return "m", "m/s", "N"
    return "rad", "rad/s", "N·m"


def _shade(ax, plan: SampledPlan, label: bool = False) -> None:
    """Grey spans over the hover holds and thin lines at segment starts (one collection each,
    in data x and Axes y like axvspan / axvline; they do not change the data limits)."""
    from matplotlib.collections import LineCollection, PolyCollection

    holds = [(s.t_move_end, s.t_end) for s in plan.segments if s.t_end > s.t_move_end + 1e-9]
    starts = [s.t_start for s in plan.segments if s.index > 0]
    trans = ax.get_xaxis_transform()
    if holds:
        ax.add_collection(PolyCollection(
            [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in holds], closed=True,
            facecolors=_HOLD, edgecolors="none", linewidths=0, zorder=0, transform=trans,
            label="hold (hover)" if label else None), autolim=False)
    if starts:
        ax.add_collection(LineCollection([[(t, 0.0), (t, 1.0)] for t in starts], colors="0.55",
                                         linewidths=0.6, zorder=0.5, transform=trans),
                          autolim=False)
    ax.set_xlim(float(plan.t[0]), float(plan.t[-1]))


def _segment_axis(ax, plan: SampledPlan) -> None:
    """Segment names along the top of `ax` (numbered; names shortened when crowded)."""
    if not plan.segments:
        return
    span = max(float(plan.t[-1] - plan.t[0]), 1e-9)
    sec = ax.secondary_xaxis("top")
    mids, labels = [], []
    for s in plan.segments:
        width = (s.t_end - s.t_start) / span   # fraction of the axis
        chars = max(2, int(width * 130))       # ~130 characters across an 11 in wide axis
        name = f"{s.index + 1} {s.name}"
        labels.append(name if len(name) <= chars else name[:max(chars - 1, 1)] + "…")
        mids.append(0.5 * (s.t_start + s.t_end))
    sec.set_xticks(mids, labels, fontsize=6.5)
    sec.tick_params(axis="x", length=0, pad=2)
    sec.grid(False)


def _limit_pair(ax, lo: float, hi: float, color=None, label: str | None = "limit") -> None:
    kw = dict(_LIMIT)
    if color is not None:
        kw["color"] = color
    ax.axhline(lo, label=label, **kw)
    ax.axhline(hi, **kw)


def _legend(ax, outside: bool = True, **kw) -> None:
    """Legend right of the axes (time plots: never over the data) or inside at `loc`."""
    h, lab = ax.get_legend_handles_labels()
    if not h:
        return
    if outside:
        kw.setdefault("loc", "upper left")
        kw.setdefault("bbox_to_anchor", (1.005, 1.0))
        kw.setdefault("borderaxespad", 0.0)
    else:
        kw.setdefault("loc", "best")
    ax.legend(h, lab, **kw)


def _save(fig, path: Path, plan_sha256: str | None = None) -> Path:
    meta = {"Software": None}
    if plan_sha256:
        meta[PLAN_KEY] = plan_sha256
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata=meta)
    return path


def plan_digest_of(png: str | Path) -> str | None:
    """The plan digest (`PLAN_KEY`) a PNG written by `make_plots` carries, or None."""
    from PIL import Image

    with Image.open(png) as im:
        return im.text.get(PLAN_KEY) if hasattr(im, "text") else None


def _figure(name: str, title: str, **size_kw):
    """A figure with an Agg canvas and no layout engine (`_arrange` places the Axes)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figure_size(name, **size_kw), dpi=DPI, layout="none")
    FigureCanvasAgg(fig)
    # the suptitle hangs from one pad below the top edge (where constrained layout puts it)
    fig.suptitle(title, y=1.0 - _PAD_PT / 72.0 / fig.get_figheight(), va="top")
    return fig


# ------------------------------------------------------------------------------ layout

_PAD_PT = 3.0   # padding around every Axes and its decorations (constrained layout's default)


def _decorations(ax, renderer, legend: bool, extra=(), rough: bool = False, axes_part=None):
    """How far (left, right, top, bottom, in pixels) the things drawn around `ax` reach out of
    its cell: tick marks, tick labels, axis labels and offset texts (the "axes part"), and the
    title, the legend (if `legend`), secondary axes and `extra` artists (e.g. a left title).
    Returns (all, axes part).

    `rough`: estimate the tick labels (a 5-character number) instead of asking the axes, for a
    first placement whose Axes sizes then give the ticks to measure. `axes_part`: reuse these
    (measured with the same ticks) instead of measuring the axes again."""
    import matplotlib as mpl
    from matplotlib.transforms import Bbox

    fig = ax.get_figure()
    box = ax.get_position(original=True).transformed(fig.transFigure)

    def reach(boxes):
        boxes = [b for b in boxes if b is not None and np.all(np.isfinite(b.get_points()))]
        bb = Bbox.union([box, *boxes])
        return np.maximum([box.x0 - bb.x0, bb.x1 - box.x1, bb.y1 - box.y1, box.y0 - bb.y0], 0.0)

    if ax.name == "3d":   # draws its axes inside its box: ask it for everything (one Axes)
        d = np.zeros(4) if rough else reach([ax.get_tightbbox(renderer)])
        return d, d
    ax.apply_aspect()
    if axes_part is None:
        act = ax.get_window_extent(renderer)
        pt = fig.dpi / 72.0
        tick = pt * mpl.rcParams["xtick.major.size"]   # outward tick marks
        boxes = [Bbox.from_extents(act.x0 - tick, act.y0 - tick, act.x1, act.y1)]
        if rough:
            from matplotlib.text import Text

            probe = Text(0, 0, "−0.00", fontsize=mpl.rcParams["ytick.labelsize"], figure=fig)
            ext = probe.get_window_extent(renderer)
            tick += pt * mpl.rcParams["xtick.major.pad"]
            x0, y0 = act.x0 - tick, act.y0 - tick
            if ax.yaxis.get_tick_params().get("labelleft", True):
                x0 -= ext.width
            if ax.xaxis.get_tick_params().get("labelbottom", True):
                y0 -= ext.height
            if ax.yaxis.label.get_text():
                x0 -= pt * ax.yaxis.labelpad + ax.yaxis.label.get_window_extent(renderer).width
            if ax.xaxis.label.get_text():
                y0 -= pt * ax.xaxis.labelpad + ax.xaxis.label.get_window_extent(renderer).height
            boxes.append(Bbox.from_extents(x0, y0, act.x1, act.y1))
        else:
            boxes += [ax.xaxis.get_tightbbox(renderer), ax.yaxis.get_tightbbox(renderer)]
        axes_part = reach(boxes)
    arts = [ax.title if ax.get_title() else None, ax.get_legend() if legend else None]
    for child in ax.child_axes:   # secondary x axes: placed by their locator when drawn
        locator = child.get_axes_locator()
        child.apply_aspect(locator(child, renderer) if locator is not None else None)
        arts.append(child.xaxis)
    arts += list(extra)
    d = reach([a.get_tightbbox(renderer) for a in arts if a is not None and a.get_visible()])
    return np.maximum(d, axes_part), axes_part


def _ticks_key(ax):
    """What the measured decorations of `ax` depend on besides its size: its ticks and limits."""
    if ax.name == "3d":
        return None   # never reused
    return (tuple(ax.xaxis.get_majorticklocs()), ax.get_xlim(),
            tuple(ax.yaxis.get_majorticklocs()), ax.get_ylim())


def _arrange(fig, axs, *, legends: bool = True, extra=None, width_ratios=None,
             height_ratios=None, wspace: float = 0.02, hspace: float = 0.02,
             bottom_legend=None) -> None:
    """Place the Axes grid `axs` (rows × cols) in `fig` the way constrained layout would, from
    text extents measured without drawing: per column the widest left/right decorations, per
    row the tallest top/bottom ones, a pad of `_PAD_PT` around each cell (at least
    `wspace`/`hspace` figure fractions shared between the inner gaps), the suptitle and a figure
    legend at the bottom (`bottom_legend`) in the figure margins, Axes sizes in the ratios.
    `legends`: make room for the Axes legends (placed outside them); `extra` maps an Axes to
    more artists drawn outside it.

    Three passes, each placing the Axes from decorations taken at the previous placement: a
    rough one (tick labels estimated), then two measured ones (as constrained layout does); an
    Axes whose ticks and limits did not change since it was last measured keeps the measured
    extents of its axes (the costly part: tick labels)."""
    axs = np.asarray(axs, dtype=object)
    rows, cols = axs.shape
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    pad = _PAD_PT / 72.0 * fig.dpi

    def pads(n, space, size):
        inner = max(pad, space / 2 / n * size)
        lo, hi = np.full(n, inner), np.full(n, inner)
        lo[0] = hi[-1] = pad
        return lo, hi

    lpad, rpad = pads(cols, wspace, W)
    tpad, bpad = pads(rows, hspace, H)
    wr = np.asarray(width_ratios if width_ratios is not None else [1.0] * cols, float)
    hr = np.asarray(height_ratios if height_ratios is not None else [1.0] * rows, float)
    extra = extra or {}
    top_fig = max([t.get_window_extent(renderer).height + 2 * pad for t in fig.texts] + [0.0])
    bot_fig = 0.0 if bottom_legend is None else \
        bottom_legend.get_window_extent(renderer).height + 2 * pad
    cells = [(r, c, ax) for (r, c), ax in np.ndenumerate(axs)
             if ax is not None and ax.get_visible()]
    measured: dict = {}   # Axes -> (ticks key, axes part of its decorations)
    for rough in (True, False, False):
        dec = np.zeros((rows, cols, 4))
        for r, c, ax in cells:
            key = None if rough else _ticks_key(ax)
            reuse = measured[ax][1] if key is not None and measured.get(ax, (None,))[0] == key \
                else None
            dec[r, c], part = _decorations(ax, renderer, legends, extra.get(ax, ()), rough=rough,
                                           axes_part=reuse)
            if not rough:
                measured[ax] = (key, part)
        wl = lpad + dec[:, :, 0].max(axis=0)   # margins left / right of each column
        wh = rpad + dec[:, :, 1].max(axis=0)
        ht = tpad + dec[:, :, 2].max(axis=1)   # above / below each row
        hb = bpad + dec[:, :, 3].max(axis=1)
        aw = (W - np.sum(wl + wh)) * wr / wr.sum()
        ah = (H - top_fig - bot_fig - np.sum(ht + hb)) * hr / hr.sum()
        x0 = np.cumsum(wl + aw + wh) - aw - wh
        y1 = top_fig + np.cumsum(ht + ah + hb) - ah - hb   # Axes tops, from the top edge
        for (r, c), ax in np.ndenumerate(axs):
            if ax is not None:
                ax.set_position([x0[c] / W, 1.0 - (y1[r] + ah[r]) / H, aw[c] / W, ah[r] / H])


# ------------------------------------------------------------------------------ time plots

def _position_panel(ax, plan: SampledPlan, xyz: np.ndarray, name: str, ylabel: str) -> None:
    """Top panel of a time plot: x, y, z of `xyz` (N, 3), holds shaded, segment names on top."""
    for i, c in enumerate("xyz"):
        ax.plot(plan.t, xyz[:, i], color=_XYZ[i], label=f"{name} {c}")
    ax.set_ylabel(ylabel)
    _shade(ax, plan, label=True)
    _segment_axis(ax, plan)
    _legend(ax)


def _flat_outputs(plan: SampledPlan, title: str, desc):
    kin = plan.kin
    t = plan.t
    joints = desc.joints
    groups = [("revolute", "η revolute [rad]"), ("prismatic", "η prismatic [m]")]
    groups = [(kind, lab) for kind, lab in groups if any(j.kind == kind for j in joints)]
    fig = _figure("flat_outputs.png", f"{title} — flat outputs σ = [p_ec, ψ, η]" if joints
                  else f"{title} — flat outputs σ = [p_ec, ψ] (k = 0: no arm joints)")
    n = 2 + len(groups)
    axs = fig.subplots(n, 1, sharex=True, height_ratios=[1.3, 1.0] + [1.3] * len(groups))
    _position_panel(axs[0], plan, kin.p_ec, "p_ec", "CoM position p_ec [m]")
    ax = axs[1]
    ax.plot(t, np.unwrap(kin.rpy[:, 2]), color="#9467bd", label="ψ (unwrapped)")
    ax.set_ylabel("yaw ψ [rad]")
    _shade(ax, plan)
    _legend(ax)
    for ax, (kind, lab) in zip(axs[2:], groups):
        for i, j in enumerate(joints):
            if j.kind == kind:
                ax.plot(t, kin.eta[:, i], color=f"C{i}", label=f"η{i + 1} {j.name}")
        ax.set_ylabel(lab)
        _shade(ax, plan)
        _legend(ax)
    axs[-1].set_xlabel("t [s]")
    _arrange(fig, axs[:, None], height_ratios=[1.3, 1.0] + [1.3] * len(groups))
    return fig


def _base(plan: SampledPlan, title: str, limits):
    kin, t = plan.kin, plan.t
    fig = _figure("base.png", f"{title} — multirotor base")
    axs = fig.subplots(4, 1, sharex=True)
    _position_panel(axs[0], plan, kin.p, "p_eb", "base position [m]")
    ax = axs[1]
    vlim = np.broadcast_to(np.asarray(limits.base_velocity, float), (3,))
    for i, c in enumerate("xyz"):
        ax.plot(t, kin.v[:, i], color=_XYZ[i], label=f"v {c}")
    for i, c in enumerate("xyz"):
        if i == 0 or not np.isclose(vlim[i], vlim[:i]).any():
            same = np.isclose(vlim, vlim[i])
            lab = "±limit" if same.all() else f"±limit {''.join(np.array(list('xyz'))[same])}"
            _limit_pair(ax, -vlim[i], vlim[i], color=None if same.all() else _XYZ[i], label=lab)
    ax.set_ylabel("base velocity [m/s]")
    _shade(ax, plan)
    _legend(ax)
    ax = axs[2]
    ax.plot(t, kin.rpy[:, 0], color=_XYZ[0], label="roll φ")
    ax.plot(t, kin.rpy[:, 1], color=_XYZ[1], label="pitch θ")
    _limit_pair(ax, -limits.tilt, limits.tilt, label=f"±tilt limit ({limits.tilt:.2f} rad)")
    ax.set_ylabel("roll, pitch [rad]")
    _shade(ax, plan)
    _legend(ax)
    ax = axs[3]
    ax.plot(t, np.unwrap(kin.rpy[:, 2]), color="#9467bd", label="yaw ψ (unwrapped)")
    ax.set_ylabel("yaw [rad]")
    ax.set_xlabel("t [s]")
    _shade(ax, plan)
    _legend(ax)
    _arrange(fig, axs[:, None])
    return fig


def _body_rates(plan: SampledPlan, title: str, limits):
    fig = _figure("body_rates.png", f"{title} — body rates ω_b (FLU)")
    axs = fig.subplots(3, 1, sharex=True)
    lim = np.broadcast_to(np.asarray(limits.body_rate, float), (3,))
    for i, (ax, c) in enumerate(zip(axs, "xyz")):
        ax.plot(plan.t, plan.kin.omega[:, i], color=_XYZ[i], label=f"ω_b {c}")
        _limit_pair(ax, -lim[i], lim[i], label=f"±limit ({lim[i]:g} rad/s)")
        ax.set_ylabel(f"ω_b {c} [rad/s]")
        _shade(ax, plan, label=i == 0)
        _legend(ax)
    _segment_axis(axs[0], plan)
    axs[-1].set_xlabel("t [s]")
    _arrange(fig, axs[:, None])
    return fig


def _joints(plan: SampledPlan, title: str, desc, has_inp: bool):
    joints = desc.joints
    k = len(joints)
    fig = _figure("joints.png", f"{title} — arm joints (position, velocity, effort)", k=k)
    axs = np.atleast_2d(fig.subplots(k, 3, sharex=True, squeeze=False))
    kin, inp, t = plan.kin, plan.inp, plan.t
    for i, j in enumerate(joints):
        up, uv, ue = _joint_units(j)
        a0, a1, a2 = axs[i]
        a0.plot(t, kin.eta[:, i], color="C0", label=f"η{i + 1}")
        _limit_pair(a0, j.lower, j.upper, label="limits")
        a0.set_ylabel(f"{j.name}\nposition [{up}]")
        a1.plot(t, kin.deta[:, i], color="C1", label=f"η̇{i + 1}")
        vlo, vhi = j.velocity_range
        _limit_pair(a1, vlo, vhi, label=f"±{vhi:g} {uv}" if vlo == -vhi else
                    f"[{vlo:g}, {vhi:g}] {uv}")
        a1.set_ylabel(f"velocity [{uv}]")
        if has_inp:
            a2.plot(t, inp.tau_eta[:, i], color="C2", label=f"τ_η{i + 1}")
            elo, ehi = j.effort_range
            _limit_pair(a2, elo, ehi, label=f"±{ehi:g} {ue}" if elo == -ehi else
                        f"[{elo:g}, {ehi:g}] {ue}")
        else:
            a2.text(0.5, 0.5, "no inputs (kinematic plan)", transform=a2.transAxes,
                    ha="center", va="center", color="0.4")
        a2.set_ylabel(f"effort [{ue}]")
        for ax in axs[i]:
            _shade(ax, plan, label=(i == 0 and ax is a0))
            _legend(ax, outside=False, fontsize=6.5)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    _arrange(fig, axs, legends=False)
    return fig


def _rotors(plan: SampledPlan, title: str, desc):
    inp, t = plan.inp, plan.t
    f_max = np.array([r.max_thrust for r in desc.rotors])
    m_t = desc.base.mass + sum(j.link.mass for j in desc.joints)
    fig = _figure("rotors.png", f"{title} — rotor thrusts and body wrench")
    axs = fig.subplots(3, 1, sharex=True, height_ratios=[1.4, 1.0, 1.0])
    ax = axs[0]
    n = inp.rotor_thrust.shape[1]
    for i in range(n):
        ax.plot(t, inp.rotor_thrust[:, i], color=f"C{i}", lw=1.1, label=f"rotor {i + 1}")
    for v in np.unique(np.round(f_max, 9)):
        ax.axhline(v, **_LIMIT, label="0 / f_max" if v == f_max.max() else None)
    ax.axhline(0.0, **_LIMIT)
    ax.set_ylabel("rotor thrust [N]")
    _shade(ax, plan, label=True)
    _segment_axis(ax, plan)
    _legend(ax)
    ax = axs[1]
    ax.plot(t, inp.f_t, color="k", label="f_t")
    _limit_pair(ax, 0.0, float(f_max.sum()), label=f"0 / Σ f_max = {f_max.sum():.1f} N")
    ax.axhline(m_t * G, color="#9467bd", ls=":", lw=1.2, label=f"hover m_t·g = {m_t * G:.2f} N")
    ax.set_ylabel("total thrust [N]")
    _shade(ax, plan)
    _legend(ax)
    ax = axs[2]
    tmax = np.asarray(desc.body_torque_max, float)
    for i, c in enumerate("xyz"):
        ax.plot(t, inp.tau_b[:, i], color=_XYZ[i], label=f"τ_b {c}")
    for i, c in enumerate("xyz"):
        ax.axhline(tmax[i], color=_XYZ[i], ls="--", lw=0.9, label=f"±{tmax[i]:g} ({c})")
        ax.axhline(-tmax[i], color=_XYZ[i], ls="--", lw=0.9)
    ax.set_ylabel("body torque τ_b [N·m]")
    ax.set_xlabel("t [s]")
    _shade(ax, plan)
    _legend(ax)
    _arrange(fig, axs[:, None], height_ratios=[1.4, 1.0, 1.0])
    return fig


def _tracking(plan: SampledPlan | None, tr: Tracking, title: str):
    fig = _figure("tracking.png", f"{title} — closed-loop tracking errors (actual − planned)")
    axs = fig.subplots(2, 3, sharex=True)
    t = np.asarray(tr.t, float)
    sat = np.asarray(tr.rotor_saturated, bool) if tr.rotor_saturated is not None else None
    for r, (err, who) in enumerate(((tr.base_error, "base"), (tr.tool_error, "tool"))):
        e = np.asarray(err, float) * 1e3
        series = ((e[:, 0], f"{who} x error"), (e[:, 2], f"{who} z error"),
                  (np.linalg.norm(e, axis=1), f"{who} ‖error‖"))
        for c, (y, lab) in enumerate(series):
            ax = axs[r, c]
            if plan is not None:
                _shade(ax, plan, label=(r == 0 and c == 0))
            ax.plot(t, y, color="C0" if r == 0 else "C3",
                    label=f"{who} error" if c == 0 else None)
            if c < 2:
                ax.axhline(0.0, color="0.3", lw=0.7)
            if sat is not None and sat.any():
                ax.fill_between(t, 0, 1, where=sat, transform=ax.get_xaxis_transform(),
                                color="#ff7f0e", alpha=0.25, lw=0,
                                label="rotor saturated" if (r == 0 and c == 0) else None)
            ax.set_title(f"({'I II III IV V VI'.split()[3 * r + c]}) {lab}", fontsize=8.5)
            ax.set_ylabel(f"{lab} [mm]")
            if len(t):
                ax.set_xlim(float(t[0]), float(t[-1]))
            if c == 2:
                ax.set_ylim(bottom=0.0)
    h, lab = axs[0, 0].get_legend_handles_labels()
    h2, lab2 = axs[1, 0].get_legend_handles_labels()
    leg = fig.legend(h + h2[-1:], lab + lab2[-1:], loc="lower center", ncols=4)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    _arrange(fig, axs, bottom_legend=leg)
    return fig


# ------------------------------------------------------------------------------ margins

def _margins(result: PlanResult, title: str):
    from matplotlib.colors import to_rgba

    segs = list(result.segments)
    n = max(len(segs), 1)
    cols = _margin_cols(n)
    rows = math.ceil(n / cols)
    fig = _figure("margins.png", f"{title} — normalized constraint margins per segment "
                  f"(≥ 0 feasible, 0 binding; shown clipped to [{MARGIN_CLIP[0]:g}, "
                  f"{MARGIN_CLIP[1]:g}])", n_segments=n)
    axs = fig.subplots(rows, cols, squeeze=False, sharex=True)
    y = np.arange(len(NAMES))[::-1]
    lo, hi = MARGIN_CLIP
    titles = {}
    for idx, ax in enumerate(axs.flat):
        if idx >= len(segs):
            ax.set_visible(False)
            continue
        s = segs[idx]
        ev = s.evaluation
        head = f"{s.index + 1}. {s.name}"
        ax.set_xlim(lo, hi + 0.32)
        ax.set_ylim(-0.7, len(NAMES) - 0.3)
        ax.set_yticks(y, NAMES if idx % cols == 0 else [""] * len(NAMES))
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axvspan(lo, 0.0, color="#d62728", alpha=0.08, lw=0)
        ax.grid(axis="y", visible=False)
        ax.set_xticks([0.0, 0.25, 0.5, 0.75, 1.0])
        if ev is None:
            titles[ax] = [ax.set_title(f"{head}  (hold only, {s.hold_s:g} s)", loc="left")]
            ax.text(0.45, len(NAMES) / 2 - 0.5, "no motion: nothing to constrain",
                    ha="center", va="center", color="0.4")
            continue
        titles[ax] = [ax.set_title(f"{head}   T = {s.T:.2f} s, hold {s.hold_s:g} s", loc="left")]
        binding = s.binding if s.binding in ev.margins else None
        if binding is not None:
            yb = y[NAMES.index(binding)]
            ax.axhspan(yb - 0.5, yb + 0.5, color="#d62728", alpha=0.12, lw=0)
        bars = []   # (y, width, face colour, edge colour): one barh call per Axes
        for yi, name in zip(y, NAMES):
            m = ev.margins.get(name)
            if m is None or not math.isfinite(m.value) and m.value > 0:
                ax.text(0.02, yi, "n/a", va="center", fontsize=7, color="0.45")
                continue
            v = float(m.value)
            shown = float(np.clip(v, lo, hi))
            is_bind = name == binding
            color = "#d62728" if is_bind else ("#7f0000" if v < 0 else "#4c72b0")
            bars.append((yi, shown, to_rgba(color, 1.0 if is_bind else 0.75),
                         "k" if is_bind else "none"))
            txt = "−inf" if not math.isfinite(v) else f"{v + 0.0:.3f}".replace("-", "−")
            if txt == "−0.000":
                txt = "0.000"
            if v > hi:
                txt = f"{txt} ▸" if math.isfinite(v) else txt
            if is_bind:
                txt = f"{txt}  ◀ binding: {name}" + (f" ({m.detail})" if m.detail else "")
            ax.text(max(shown, 0.0) + 0.015, yi, txt, va="center",
                    fontsize=6.8 if is_bind else 6.3,
                    fontweight="bold" if is_bind else "normal",
                    color="#b00000" if is_bind else "0.2", clip_on=False)
        if bars:
            by, bw, bc, be = zip(*bars)
            ax.barh(by, bw, height=0.7, color=bc, edgecolor=be, lw=0.8)
        if binding is not None and idx % cols == 0:
            ax.get_yticklabels()[NAMES.index(binding)].set_fontweight("bold")
    for ax in axs[-1]:
        ax.set_xlabel("normalized margin [–]")
    for ax in axs.flat:
        if ax.get_visible() and not ax.get_xlabel():
            ax.tick_params(labelbottom=True)
    _arrange(fig, axs, legends=False, extra=titles)
    return fig


# ------------------------------------------------------------------------------ 3D path

def _box_edges(lo: np.ndarray, hi: np.ndarray):
    """The 12 edges of an axis-aligned box as (2, 3) arrays."""
    c = np.array([[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]],
                  [lo[0], hi[1], lo[2]], [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]],
                  [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]])
    pairs = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    return [c[[a, b]] for a, b in pairs]


def _unique_boxes(plan: SampledPlan) -> list[tuple[np.ndarray, np.ndarray]]:
    seen, out = set(), []
    for s in plan.segments:
        for b in s.corridor:
            lo, hi = np.asarray(b.lo, float), np.asarray(b.hi, float)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                continue
            key = tuple(np.round(np.concatenate([lo, hi]), 6))
            if key not in seen:
                seen.add(key)
                out.append((lo, hi))
    return out


def _target_labels(plan: SampledPlan, dims: int) -> list[tuple[np.ndarray, str]]:
    """Segment numbers of the tool targets, merged where targets coincide in the first `dims`
    coordinates (e.g. a gripper actuation, or a vertical approach seen from above)."""
    placed: list[tuple[np.ndarray, list[str]]] = []
    for s in plan.segments:
        q = np.asarray(s.target_position, float)
        for r, labs in placed:
            if np.linalg.norm(q[:dims] - r[:dims]) < 0.05:
                labs.append(str(s.index + 1))
                break
        else:
            placed.append((q, [str(s.index + 1)]))
    return [(q, ",".join(labs)) for q, labs in placed]


def _path3d(plan: SampledPlan, title: str):
    fig = _figure("path3d.png", f"{title} — paths in the world frame E (ENU)")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    kin = plan.kin
    paths = ((kin.p, "base p_eb", "#1f77b4", "-", 1.6), (kin.p_ec, "CoM p_ec", "#9467bd", "--", 1.0),
             (plan.tool_position, "tool p_et", "#d62728", "-", 1.4))
    boxes = _unique_boxes(plan)
    gap = np.full((1, 3), np.nan)
    for j, (lo, hi) in enumerate(boxes):   # the 12 edges of a box as one line, NaN-separated
        e = np.concatenate([x for edge in _box_edges(lo, hi) for x in (edge, gap)][:-1])
        ax.plot(e[:, 0], e[:, 1], e[:, 2], color="0.6", lw=0.6,
                label="corridor boxes" if j == 0 else None)
        top.add_patch(_rect(lo, hi, first=j == 0))
    for p, lab, col, ls, lw in paths:
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=col, ls=ls, lw=lw, label=lab)
        top.plot(p[:, 0], p[:, 1], color=col, ls=ls, lw=lw, label=lab)
    tg = np.array([s.target_position for s in plan.segments]) if plan.segments else np.zeros((0, 3))
    if len(tg):
        ax.scatter(tg[:, 0], tg[:, 1], tg[:, 2], color="k", marker="x", s=28, depthshade=False,
                   label="tool targets (segment no.)")
        top.scatter(tg[:, 0], tg[:, 1], color="k", marker="x", s=28, zorder=5,
                    label="tool targets (segment no.)")
        for axis, dims in ((ax, 3), (top, 2)):  # one label per distinct target: "2,3"
            for q, txt in _target_labels(plan, dims):
                if dims == 3:
                    axis.text(q[0], q[1], q[2], f" {txt}", fontsize=7)
                else:
                    axis.annotate(txt, q[:2], textcoords="offset points", xytext=(4, 3),
                                  fontsize=7)
    p0 = plan.tool_position[0]
    ax.scatter(*p0, color="#d62728", marker="o", s=18, depthshade=False, label="tool start")
    top.scatter(p0[0], p0[1], color="#d62728", marker="o", s=18, zorder=5, label="tool start")
    # limits: all paths and boxes, the same scale on every axis
    pts = [p for p, *_ in paths] + ([tg] if len(tg) else [])
    pts += [np.array([lo, hi]) for lo, hi in boxes]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    ctr = 0.5 * (lo + hi)
    rng = np.maximum(hi - lo, 0.25 * max(float(np.max(hi - lo)), 0.4)) * 1.04
    for setl, c, r in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), ctr, rng):
        setl(c - r / 2, c + r / 2)
    ax.set_box_aspect(tuple(rng / rng.max()), zoom=0.95)
    ax.view_init(elev=30, azim=-60)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.set_zlabel("z (up) [m]")
    ax.set_title("3D view (equal scaling)")
    top.set_xlim(ctr[0] - rng[0] / 2, ctr[0] + rng[0] / 2)
    top.set_ylim(ctr[1] - rng[1] / 2, ctr[1] + rng[1] / 2)
    top.set_aspect("equal", adjustable="box")
    top.set_xlabel("x (east) [m]")
    top.set_ylabel("y (north) [m]")
    top.set_title("top view")
    h, lab = top.get_legend_handles_labels()
    leg = fig.legend(h, lab, loc="lower center", ncols=len(h))
    _arrange(fig, [[ax, top]], legends=False, width_ratios=[1.5, 1.0], wspace=0.06,
             bottom_legend=leg)
    return fig


def _rect(lo, hi, first: bool):
    from matplotlib.patches import Rectangle

    return Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, ec="0.6",
                     lw=0.8, ls="-", label="corridor boxes" if first else None)


# ------------------------------------------------------------------------------ entry point

def make_plots(result: PlanResult, out_dir: str | Path,
               tracking: Tracking | None = None, plan_sha256: str | None = None) -> list[Path]:
    """Write the plots of `result` (and `tracking`, if given) into `out_dir`; return their paths.
    plan_sha256: the digest of the plan.mcap they belong to, written into each PNG.

    An infeasible result (no sampled plan) gets margins.png for the segments planned before the
    failure, if any. joints.png needs k ≥ 1, rotors.png a plan with inputs (feedforward).
    Plot names of PLOT_NAMES not written by this call are removed from `out_dir`.
    """
    import matplotlib
    import matplotlib.style

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    mission = result.mission
    desc = mission.vehicle
    title = mission.name
    plan = result.plan
    jobs = []
    if plan is not None:
        has_inp = getattr(plan, "has_feedforward", True) and plan.inp is not None
        jobs += [("flat_outputs.png", lambda: _flat_outputs(plan, title, desc)),
                 ("base.png", lambda: _base(plan, title, mission.limits)),
                 ("body_rates.png", lambda: _body_rates(plan, title, mission.limits))]
        if desc.k:
            jobs.append(("joints.png", lambda: _joints(plan, title, desc, has_inp)))
        if has_inp:
            jobs.append(("rotors.png", lambda: _rotors(plan, title, desc)))
    if result.segments:
        jobs.append(("margins.png", lambda: _margins(result, title)))
    if tracking is not None:
        jobs.append(("tracking.png", lambda: _tracking(plan, tracking, title)))
    if plan is not None:
        jobs.append(("path3d.png", lambda: _path3d(plan, title)))
    written: list[Path] = []
    with matplotlib.style.context("default"), matplotlib.rc_context(_RC):
        for name, build in jobs:
            fig = build()
            written.append(_save(fig, out_dir / name, plan_sha256))
            log.debug("wrote %s", out_dir / name)
    for name in PLOT_NAMES:
        if out_dir / name not in written and (out_dir / name).exists():
            (out_dir / name).unlink()
            log.debug("removed stale %s", out_dir / name)
    return written

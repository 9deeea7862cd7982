"""Figures: a simulated run (``--plot`` PNG, ``--animate`` GIF), a recorded trajectory, an evaluation's heat maps,
a sweep, a proposed ceiling layout; every one draws the room and its beacons with :func:`draw_layout`.

Imported only when a figure is asked for, so matplotlib never slows down a
plain ``omniloc simulate``.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.se2 import wrap_angle

__all__ = ["plot_run", "animate_run", "camera_footprint", "plot_trajectory", "plot_evaluation", "plot_sweep",
           "fix_rate_limits", "draw_layout", "plot_layout"]

_COLOURS = {"1": "#e41a1c", "2": "#2ca02c", "3": "#1f5fd6"}
_TRUE, _EST, _TARGET = "#222222", "#ff7f0e", "#7b3294"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def camera_footprint(world, camera, pose) -> np.ndarray:
    """Corners (4, 2) [m] of the ceiling area the camera sees from robot pose (x, y, theta)."""
    T = camera.T_world_camera(pose)
    w, h = camera.width, camera.height
    corners = np.array([[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]])
    rays = (np.linalg.inv(camera.K) @ corners.T).T @ T[:3, :3].T
    s = (world.room.height - T[2, 3]) / rays[:, 2]
    return T[:2, 3] + s[:, None] * rays[:, :2]


def draw_layout(ax, world, labels: bool = True) -> None:
    """Draw the room outline and its beacons on a matplotlib axis, in world coordinates [m].

    Each beacon is its concentric disks, coloured by ring (red, green, blue); with
    ``labels`` its code is written above it. The axis gets the room's limits, an
    equal aspect and x, y labels.
    """
    from matplotlib.patches import Circle, Rectangle

    room = world.room
    ax.add_patch(Rectangle((-room.length / 2, -room.width / 2), room.length, room.width,
                           fill=False, lw=1.5, ec="0.3"))
    for b in world.beacons:
        for r, c in zip(b.radii, b.code):
            ax.add_patch(Circle((b.x, b.y), r, color=_COLOURS[c], lw=0, zorder=2))
        if labels:
            ax.annotate(b.code, (b.x, b.y + b.outer_radius), xytext=(0, 2), textcoords="offset points",
                        ha="center", va="bottom", fontsize=8, color="0.2", zorder=5)
    pad = 0.15
    ax.set_xlim(-room.length / 2 - pad, room.length / 2 + pad)
    ax.set_ylim(-room.width / 2 - pad, room.width / 2 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _pose_marker(ax, pose, colour, label, size=0.25):
    ax.annotate("", xy=(pose[0] + size * math.cos(pose[2]), pose[1] + size * math.sin(pose[2])),
                xytext=(pose[0], pose[1]), arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.5), zorder=6)
    ax.plot(pose[0], pose[1], "o", color=colour, ms=5, zorder=6, label=label)


def _cameras(result):
    from ..geometry.camera import Camera

    camera = Camera.from_params(result.world.camera)
    tilt = result.config.tilt_error_deg
    return camera, (camera.with_tilt(tilt) if any(tilt) else camera)


def plot_run(result, path) -> None:
    """Save the run's figure as a PNG: heading, x and y against time, and a map of the room.

    Parameters
    ----------
    result : SimResult
    path : str or Path
        Output ``.png`` file.
    """
    plt = _pyplot()
    from matplotlib.patches import Polygon

    tr, cfg, world = result.trace, result.config, result.world
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    gs = fig.add_gridspec(2, 3, height_ratios=[1, 1.25])
    ax_th, ax_x, ax_y = (fig.add_subplot(gs[0, i]) for i in range(3))
    t = tr.t
    series = [
        (ax_th, np.degrees(np.unwrap(tr.true[:, 2])), np.degrees(tr.estimate[:, 2]),
         math.degrees(cfg.target[2]), "heading θ [deg]", "Heading (paper figs. 6, 9)"),
        (ax_x, tr.true[:, 0], tr.estimate[:, 0], cfg.target[0], "x [m]", "x position (paper figs. 7, 10)"),
        (ax_y, tr.true[:, 1], tr.estimate[:, 1], cfg.target[1], "y [m]", "y position (paper figs. 7, 10)"),
    ]
    for ax, true, est, goal, ylabel, title in series:
        if ax is ax_th:  # keep the estimate on the same branch as the unwrapped truth
            est = true + np.degrees(wrap_angle(np.radians(est - true)))
            goal = goal + 360.0 * round((true[-1] - goal) / 360.0)
        ax.axhline(goal, color=_TARGET, ls=":", lw=1.5, label="target")
        ax.plot(t, true, color=_TRUE, lw=1.6, label="true")
        ax.plot(t, est, color=_EST, lw=1.0, ls="--", label="estimate")
        for cp in result.checkpoints[1:-1]:
            ax.axvline(cp.t_s, color="0.85", lw=0.8, zorder=0)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    ax_th.legend(loc="best", fontsize=8)

    ax = fig.add_subplot(gs[1, :])
    draw_layout(ax, world)
    _, true_camera = _cameras(result)
    room = ax.patches[0]  # the walls: footprints are clipped to the room
    moments = [0, len(tr.t) // 3, len(tr.t) - 1]
    for colour, i in zip(("#4daf4a", "#984ea3", "#377eb8"), moments):
        poly = Polygon(camera_footprint(world, true_camera, tr.true[i]), closed=True, fill=False,
                       ec=colour, ls="--", lw=1.1, label=f"camera footprint, t = {tr.t[i]:.0f} s", zorder=3)
        ax.add_patch(poly)
        poly.set_clip_path(room)
    placed = []
    for cp in result.checkpoints:
        near = [p for p in placed if math.dist(p[0], cp.true[:2]) < 0.12]
        if near:
            near[0][1].append(cp.label)
        else:
            placed.append((cp.true[:2], [cp.label]))
    for xy, names in placed:
        ax.annotate(", ".join(names), xy, xytext=(6, -12), textcoords="offset points", fontsize=8, zorder=7,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    ax.plot(tr.true[:, 0], tr.true[:, 1], color=_TRUE, lw=1.6, label="true path", zorder=4)
    ax.plot(tr.estimate[:, 0], tr.estimate[:, 1], color=_EST, lw=1.0, ls="--", label="estimated path", zorder=4)
    _pose_marker(ax, cfg.start, "0.35", "start")
    _pose_marker(ax, cfg.target, _TARGET, "target")
    ax.set_title(
        f"{cfg.controller} controller, noise {cfg.noise}: final distance {1000 * result.final_distance_error_m:.2f} mm, "
        f"heading error {result.final_heading_error_deg:.3f}°, localization RMS "
        f"{1000 * result.localization_rms_m:.2f} mm", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9)
    fig.suptitle("omniloc simulate: closed-loop run to "
                 f"({cfg.target[0]:g} m, {cfg.target[1]:g} m, {math.degrees(cfg.target[2]):g}°)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def animate_run(result, path, frames: int = 60, fps: int = 12) -> None:
    """Save the run as a GIF (written with Pillow): the map with the robot and its camera footprint,
    beside the camera image.

    The camera image is rendered again at the logged true pose; the circles
    mark the beacons the run actually detected in that frame.

    Parameters
    ----------
    result : SimResult
    path : str or Path
        Output ``.gif`` file (written with Pillow).
    frames : int
        Number of animation frames, spread evenly over the run.
    fps : int
        Frames per second of the GIF.
    """
    plt = _pyplot()
    from matplotlib.patches import Circle, Polygon

    from ..render.renderer import render

    tr, cfg, world = result.trace, result.config, result.world
    _, true_camera = _cameras(result)
    idx = np.unique(np.linspace(0, len(tr.t) - 1, max(2, int(frames))).round().astype(int))
    rng = np.random.default_rng(cfg.seed)

    fig, (ax_map, ax_img) = plt.subplots(1, 2, figsize=(11, 3.6), width_ratios=[2.1, 1], layout="constrained")
    draw_layout(ax_map, world, labels=False)
    ax_map.plot(cfg.target[0], cfg.target[1], "x", color=_TARGET, ms=8, mew=2)
    path_line, = ax_map.plot([], [], color=_TRUE, lw=1.4)
    est_line, = ax_map.plot([], [], color=_EST, lw=1.0, ls="--")
    body = Circle((0, 0), world.robot.radius, fc="0.8", ec="k", zorder=6)
    ax_map.add_patch(body)
    nose, = ax_map.plot([], [], "k-", lw=2, zorder=7)
    foot = Polygon(np.zeros((4, 2)), closed=True, fc=(0.2, 0.2, 0.2, 0.08), ec="0.3", ls="--", zorder=1)
    ax_map.add_patch(foot)
    foot.set_clip_path(ax_map.patches[0])
    title = ax_map.set_title("", fontsize=9)
    img = ax_img.imshow(np.zeros((true_camera.height, true_camera.width, 3), dtype=np.uint8))
    ax_img.set_axis_off()
    marks = []

    def update(j):
        i = idx[j]
        pose = tr.true[i]
        path_line.set_data(tr.true[: i + 1, 0], tr.true[: i + 1, 1])
        est_line.set_data(tr.estimate[: i + 1, 0], tr.estimate[: i + 1, 1])
        body.center = (pose[0], pose[1])
        r = world.robot.radius * 1.6
        nose.set_data([pose[0], pose[0] + r * math.cos(pose[2])], [pose[1], pose[1] + r * math.sin(pose[2])])
        foot.set_xy(camera_footprint(world, true_camera, pose))
        title.set_text(f"t = {tr.t[i]:5.1f} s   stage: {tr.stage[i]}   beacons seen: {tr.seen[i]}")
        img.set_data(render(world, pose, noise=cfg.noise, rng=rng, camera=true_camera).rgb)
        for m in marks:
            m.remove()
        marks.clear()
        for code, u, v, radius in tr.detections[i]:
            marks.append(ax_img.add_patch(Circle((u, v), radius + 4, fill=False, ec="yellow", lw=1.5,
                                                 animated=True)))
            marks.append(ax_img.text(u + radius + 6, v, code, color="yellow", fontsize=8, va="center",
                                     animated=True))

    # What changes, and what the map draws above the footprint (zorder 1, after the room
    # outline), is drawn each frame over a copy of the rest, in matplotlib's drawing order.
    room_outline = ax_map.patches[0]
    moving = [a for a in ax_map.get_children() if a is not room_outline and a.get_zorder() >= foot.get_zorder()
              and a in (*ax_map.patches, *ax_map.lines)] + [title, img]
    images = _blitted_frames(fig, (ax_map, ax_img), moving, update, len(idx))
    plt.close(fig)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=round(1000 / fps), loop=0, optimize=False)


def _blitted_frames(fig, axes, moving, update, count: int) -> list:
    """The ``count`` frames of an animation of ``fig`` as palette images (Pillow).

    The figure is laid out and drawn once without the ``moving`` artists; each frame
    (``update(j)``, j = 0 .. count - 1) then draws only them, in matplotlib's drawing order, over
    a copy of the rest.
    """
    from PIL import Image

    fig.set_dpi(80)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # lay out once; the axes, ticks and labels are then drawn once
    for a in moving:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for j in range(count):
        update(j)
        fig.canvas.restore_region(background)
        for ax in axes:
            for a in sorted((a for a in ax.get_children() if a.get_animated()), key=lambda a: a.get_zorder()):
                ax.draw_artist(a)
        # a fast octree palette per frame (median cut takes about a hundred times as long)
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
                      .quantize(colors=128, method=Image.Quantize.FASTOCTREE))
    return images


def plot_trajectory(traj, world, path) -> None:
    """Save a trajectory over the map as a PNG: the path, its fixes, frames without a fix, start and end.

    Parameters
    ----------
    traj : omniloc.localize.track.Trajectory
    world : World
        The map drawn beneath (room and beacons).
    path : str or Path
        Output PNG.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 9 * world.room.width / world.room.length + 1.2))
    draw_layout(ax, world)
    xy = traj.pose[:, :2]
    known = np.isfinite(xy).all(axis=1)
    ax.plot(xy[:, 0], xy[:, 1], "-", color=_EST, lw=1.2, zorder=4,
            label="smoothed path" if traj.smoothed else "path")
    ax.plot(xy[traj.ok, 0], xy[traj.ok, 1], ".", color=_EST, ms=4, zorder=4, label=f"fix ({traj.fixes})")
    missed = known & ~traj.ok
    if missed.any():
        ax.plot(xy[missed, 0], xy[missed, 1], "x", color="0.4", ms=4, zorder=4,
                label=f"no fix, predicted ({int(missed.sum())})")
    if known.any():
        first, last = np.flatnonzero(known)[[0, -1]]
        _pose_marker(ax, traj.pose[first], _TRUE, "start")
        _pose_marker(ax, traj.pose[last], _TARGET, "end")
    lost = len(traj) - traj.fixes
    ax.set_title(f"{len(traj)} frames, {traj.fixes} with a fix, {lost} without"
                 + (" (constant-velocity smoothing)" if traj.smoothed else ""))
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- evaluation and sweep


def plot_evaluation(ev, world, path) -> None:
    """Save one figure for an ``omniloc.sim.evaluate.Evaluation`` in ``world``: heat maps (worst over headings) of position error, heading error, visible beacons, DOP."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    maps = [
        (ev.cell_position_error_m() * 1000, "worst position error [mm]", "magma"),
        (ev.cell_heading_error_deg(), "worst heading error [deg]", "magma"),
        (ev.cell_visible().astype(float), "fewest beacons in view", "viridis"),
        (np.where(np.isfinite(ev.cell_dop()), ev.cell_dop(), np.nan), "largest range DOP", "cividis"),
    ]
    L, W = world.room.length, world.room.width
    fig, axes = plt.subplots(len(maps), 1, figsize=(8, len(maps) * (8 * W / L + 1.0)), squeeze=False)
    dx = ev.xs[1] - ev.xs[0] if len(ev.xs) > 1 else ev.config.step
    dy = ev.ys[1] - ev.ys[0] if len(ev.ys) > 1 else ev.config.step
    extent = (ev.xs[0] - dx / 2, ev.xs[-1] + dx / 2, ev.ys[0] - dy / 2, ev.ys[-1] + dy / 2)
    for ax, (data, title, cmap) in zip(axes[:, 0], maps):
        im = ax.imshow(np.ma.masked_invalid(data).T, origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
        no_fix = ev.cell_fix_rate() < 1
        if no_fix.any():
            X, Y = np.meshgrid(ev.xs, ev.ys, indexing="ij")
            ax.plot(X[no_fix], Y[no_fix], "x", color="cyan", markersize=3, zorder=6)
        draw_layout(ax, world, labels=False)
        fig.colorbar(im, ax=ax, label=title, shrink=0.9)
    s = ev.summary()
    axes[0, 0].set_title(
        f"{s['poses']} poses, {ev.config.noise} noise: fix {100 * ev.fix_rate:.1f}%, "
        f"position RMS {1000 * ev.position_rms_m:.1f} mm, heading RMS {ev.heading_rms_deg:.2f} deg"
        "  (x: cells with a missed fix)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fix_rate_limits(rates_percent) -> tuple[float, float]:
    """The fix-rate axis [%]: from a little below the lowest value, never above 100 % plus a small margin.

    A fix rate lies in 0-100 %, so the axis never shows values past 100 % (or below 0 %); when
    every value is the same (e.g. all 100 %) the axis still spans at least 10 percentage points.
    """
    finite = [r for r in rates_percent if math.isfinite(r)]
    if not finite:
        return 0.0, 101.0
    lo, hi = min(finite), max(finite)
    span = max(hi - lo, 10.0)
    bottom = max(0.0, lo - 0.1 * span) if hi - lo >= 10.0 else max(0.0, hi - span)
    return bottom, min(101.0, max(hi + 0.05 * span, bottom + span))


def plot_sweep(sweep, path) -> None:
    """Save one figure for an ``omniloc.sim.sweep.Sweep``: position error (RMS, p95, max), heading error RMS and fix rate against the parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..sim.sweep import PARAMETERS

    d = sweep.to_dict()["results"]
    x = [r["x"] for r in d]

    def col(key, scale=1.0):
        return [math.nan if r[key] is None else r[key] * scale for r in d]

    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for key, style in (("position_rms_m", "o-"), ("position_p95_m", "s--"), ("position_max_m", "^:")):
        ax1.plot(x, col(key, 1000), style, label=key.replace("position_", "").replace("_m", ""))
    ax1.set_ylabel("position error [mm]")
    ax1.legend(fontsize=8)
    ax2.plot(x, col("heading_rms_deg"), "o-", label="rms")
    ax2.plot(x, col("heading_p95_deg"), "s--", label="p95")
    ax2.set_ylabel("heading error [deg]")
    ax2.legend(fontsize=8)
    ax3.plot(x, col("fix_rate", 100), "o-")
    ax3.set_ylim(*fix_rate_limits(col("fix_rate", 100)))
    ax3.set_ylabel("fix rate [%]")
    ax3.set_xlabel(PARAMETERS[sweep.param])
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    if sweep.param == "image-size":
        ax3.set_xticks(x, [r["value"] for r in d])
    fig.suptitle(f"sweep of {sweep.param}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- layout


def plot_layout(layout, path) -> None:
    """Save one figure of a proposed layout over its map of the fewest beacons in view at any heading.

    Parameters
    ----------
    layout : omniloc.world.layout.Layout
        From :func:`omniloc.world.layout.propose_layout` (its world and coverage).
    path : str or path-like
        Image file to write (the format follows the suffix, e.g. ``.png``).
    """
    plt = _pyplot()
    cov = layout.coverage
    worst = cov.counts.min(axis=2)
    fig, ax = plt.subplots(figsize=(8, 8 * layout.world.room.width / layout.world.room.length + 1.2))
    dx = cov.xs[1] - cov.xs[0] if len(cov.xs) > 1 else 0.1
    dy = cov.ys[1] - cov.ys[0] if len(cov.ys) > 1 else 0.1
    im = ax.imshow(worst.T, origin="lower", cmap="viridis", vmin=0,
                   extent=(cov.xs[0] - dx / 2, cov.xs[-1] + dx / 2, cov.ys[0] - dy / 2, cov.ys[-1] + dy / 2))
    bad = ~cov.good.all(axis=2)
    if bad.any():
        X, Y = np.meshgrid(cov.xs, cov.ys, indexing="ij")
        ax.plot(X[bad], Y[bad], "x", color="white", markersize=3, label="< 3 usable beacons", zorder=6)
        ax.legend(loc="upper right", fontsize=7)
    draw_layout(ax, layout.world)
    fig.colorbar(im, ax=ax, label="fewest complete beacons in view (any heading)", shrink=0.8)
    s = layout.summary()
    ax.set_title(f"{s['beacons']} beacons ({s['distinct_codes']} codes); "
                 f"{100 * s['fraction_at_least_3']:.1f}% of poses covered")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)

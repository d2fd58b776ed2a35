"""``render``: a bird's-eye picture of one episode for reports (PNG), or an animation of it (GIF).

The PNG has three parts: the whole drive (road, the ego's path coloured by speed, where hints
changed class), four true-scale snapshots around the ego (start, two in between, the last step), and
speed over time with the episode's outcome. The GIF follows the ego at true scale, 2 frames per
simulated second by default.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcrmp_data.errors import HcrmpError
from hcrmp_data.export.episodes import EpisodeData, find_hints, load_episodes, open_rollout
from hcrmp_data.export.lanes import Lane, scenario_lanes

WINDOW_M = 40.0  # half-width of a snapshot along the road (m)
SNAPSHOTS = 4
COLORS = {"vehicle": "#3f8cf2", "pedestrian": "#ff9a1a", "static": "#9a9a9a", "ego": "#e52633"}
ROAD = "#3a3d42"
OUTCOME_COLORS = {"success": "#2e9e4f", "collision": "#d62728", "off_road": "#9467bd", "timeout": "#7f7f7f"}


@dataclass(frozen=True)
class RenderResult:
    """The written file and what it shows."""

    path: Path
    rollout: str
    episode: int
    outcome: str
    frames: int  # snapshots in a PNG, frames in a GIF
    bytes: int

    def to_json(self) -> dict[str, Any]:
        return {"path": str(self.path), "rollout": self.rollout, "episode": self.episode, "outcome": self.outcome,
                "frames": self.frames, "bytes": self.bytes}


def _corners(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _draw_road(ax: Any, lanes: tuple[Lane, ...], centre_lines: bool = True) -> None:
    from matplotlib.patches import Polygon

    for lane in lanes:
        ax.add_patch(Polygon(np.vstack([lane.left, lane.right[::-1]]), closed=True, facecolor=ROAD, edgecolor="none",
                             zorder=0))
    for lane in lanes:
        if lane.internal:
            continue
        for edge in (lane.left, lane.right):
            ax.plot(edge[:, 0], edge[:, 1], color="#d9d9d9", linewidth=0.6, zorder=1)
        if centre_lines:
            ax.plot(lane.centre[:, 0], lane.centre[:, 1], color="#e6cc33", linewidth=0.4, linestyle=(0, (4, 6)),
                    alpha=0.6, zorder=1)


def _draw_agents(ax: Any, ep: EpisodeData, i: int) -> list[Any]:
    """Boxes of the other agents and the ego at step index ``i``; returns the artists (for the GIF)."""
    from matplotlib.patches import Polygon

    from hcrmp_data.sim.kinematics import VehicleLimits

    artists = []
    ag = ep.agents
    rows = ep.agent_rows[i]
    for j in range(rows.start, rows.stop):
        kind = str(ag["type"][j])
        visible = bool(ag["visible"][j])
        box = _corners(float(ag["x"][j]), float(ag["y"][j]), float(ag["heading"][j]), float(ag["length"][j]),
                       float(ag["width"][j]))
        artists.append(ax.add_patch(Polygon(box, closed=True, facecolor=COLORS.get(kind, "#777777"),
                                            edgecolor="white" if visible else "none", linewidth=0.5,
                                            alpha=1.0 if visible else 0.35, zorder=3)))
        if kind == "pedestrian":  # true scale is a dot at this zoom: ring it
            artists.extend(ax.plot([float(ag["x"][j])], [float(ag["y"][j])], marker="o", markersize=7,
                                   markerfacecolor="none", markeredgecolor=COLORS["pedestrian"],
                                   alpha=1.0 if visible else 0.5, zorder=3))
    limits = VehicleLimits()
    st = ep.steps
    ego = _corners(float(st["ego_x"][i]), float(st["ego_y"][i]), float(st["ego_heading"][i]), limits.length,
                   limits.width)
    artists.append(ax.add_patch(Polygon(ego, closed=True, facecolor=COLORS["ego"], edgecolor="white", linewidth=0.8,
                                        zorder=4)))
    return artists


def _snapshot_steps(n: int, count: int = SNAPSHOTS) -> list[int]:
    if n <= count:
        return list(range(n))
    return sorted({round(k * (n - 1) / (count - 1)) for k in range(count)})


def _title(ep: EpisodeData, rollout_id: str) -> str:
    m = ep.metrics
    return (f"{rollout_id}  episode {ep.episode} (seed {ep.seed}): {ep.scenario}, {ep.density} density, "
            f"policy {ep.policy}  ->  {ep.outcome}   AS {m['AS']:.1f} m/s, TD {m['TD']:.0f} m, TS {m['TS']:.1f} s")


def _hint_changes(ep: EpisodeData) -> list[tuple[float, str]]:
    """(time, scenario class of sample 0) wherever the hinted class changes."""
    out: list[tuple[float, str]] = []
    last = None
    for cond in ep.conditions:
        samples = ep.hints.get(cond["prompt_hash"]) or []
        label = samples[0]["scenario_class"] if samples and samples[0]["scenario_class"] else None
        if label is not None and label != last:
            out.append((float(cond["time"]), label))
            last = label
    return out


def _png(ep: EpisodeData, rollout_id: str, path: Path, dpi: int) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Patch

    lanes = scenario_lanes(ep.scenario)
    st = ep.steps
    xs, ys, speed, t = st["ego_x"], st["ego_y"], st["ego_speed"], st["time"]
    fig = plt.figure(figsize=(13, 7.0), constrained_layout=True)
    grid = fig.add_gridspec(3, SNAPSHOTS, height_ratios=[1.0, 0.75, 1.0])
    fig.suptitle(_title(ep, rollout_id), fontsize=10)

    ax = fig.add_subplot(grid[0, :])
    _draw_road(ax, lanes, centre_lines=False)
    points = np.stack([xs, ys], axis=1)
    segments = np.stack([points[:-1], points[1:]], axis=1) if len(points) > 1 else np.zeros((0, 2, 2))
    lc = LineCollection(segments, cmap="viridis", linewidths=2.2, zorder=5)
    lc.set_array(np.asarray(speed[:-1], dtype=float))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="ego speed (m/s)", pad=0.01, fraction=0.03)
    ax.plot([xs[0]], [ys[0]], marker="o", color="white", markersize=4, zorder=6)
    ax.plot([xs[-1]], [ys[-1]], marker="X", color=OUTCOME_COLORS.get(ep.outcome, "black"), markersize=9, zorder=6)
    lo, hi = float(xs.min()) - 30.0, float(xs.max()) + 30.0
    road_y = np.concatenate([np.concatenate([ln.left[:, 1], ln.right[:, 1]]) for ln in lanes
                             if not ln.internal and ln.centre[:, 0].max() > lo and ln.centre[:, 0].min() < hi])
    ax.set_xlim(lo, hi)
    ax.set_ylim(float(road_y.min()) - 2.0, float(road_y.max()) + 2.0)
    ax.set_title("the drive (lateral scale stretched)", fontsize=9, loc="left")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_facecolor("#f4f4f4")

    shots = _snapshot_steps(ep.num_steps)
    for k, i in enumerate(shots):
        sub = fig.add_subplot(grid[1, k])
        _draw_road(sub, lanes)
        sub.plot(xs[: i + 1], ys[: i + 1], color=COLORS["ego"], linewidth=0.8, alpha=0.6, zorder=2)
        _draw_agents(sub, ep, i)
        cx = float(xs[i])
        sub.set_xlim(cx - WINDOW_M * 0.5, cx + WINDOW_M * 1.0)
        sub.set_ylim(float(road_y.min()) - 4.0, float(road_y.max()) + 4.0)
        sub.set_aspect("equal")
        sub.set_facecolor("#6b8e5a")
        sub.set_title(f"t = {float(t[i]):.1f} s, {float(speed[i]):.1f} m/s", fontsize=9)
        sub.tick_params(labelsize=7)
        ax.axvline(cx, color="black", linewidth=0.5, linestyle=":", zorder=4)
    names = (("ego", "ego"), ("vehicle", "vehicle"), ("pedestrian", "pedestrian"), ("static", "parked/obstacle"))
    handles = [Patch(color=COLORS[k], label=n) for k, n in names]
    handles.append(Patch(facecolor="#9a9a9a", alpha=0.35, label="not visible to the ego"))
    ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=5, framealpha=0.8)

    sp = fig.add_subplot(grid[2, :])
    sp.plot(t, speed, color="#1f77b4", label="ego speed (m/s)")
    sp.plot(t, st["ego_accel"], color="#ff7f0e", linewidth=0.8, alpha=0.8, label="acceleration (m/s²)")
    for tc, label in _hint_changes(ep):
        sp.axvline(tc, color="#888888", linewidth=0.6, linestyle="--")
        sp.text(tc, sp.get_ylim()[1], f" {label}", fontsize=7, rotation=90, va="top", color="#555555")
    sp.axhline(0, color="black", linewidth=0.4)
    sp.set_xlabel("time (s)")
    sp.set_xlim(float(t[0]), float(t[-1]) + 0.1)
    sp.legend(loc="upper left", fontsize=8, frameon=False)
    sp.set_title(f"outcome: {ep.outcome} at t = {float(t[-1]) + 0.1:.1f} s", fontsize=9, loc="left",
                 color=OUTCOME_COLORS.get(ep.outcome, "black"))
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)
    return len(shots)


def _gif(ep: EpisodeData, rollout_id: str, path: Path, dpi: int, every: int) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    lanes = scenario_lanes(ep.scenario)
    st = ep.steps
    fig, ax = plt.subplots(figsize=(8, 3.2), constrained_layout=True)
    _draw_road(ax, lanes)
    ax.set_aspect("equal")
    ax.set_facecolor("#6b8e5a")
    (trail,) = ax.plot([], [], color=COLORS["ego"], linewidth=0.8, alpha=0.6, zorder=2)
    frames = list(range(0, ep.num_steps, every))
    if frames[-1] != ep.num_steps - 1:
        frames.append(ep.num_steps - 1)
    live: list[Any] = []

    def draw(i: int) -> list[Any]:
        for artist in live:
            artist.remove()
        live.clear()
        live.extend(_draw_agents(ax, ep, i))
        trail.set_data(st["ego_x"][: i + 1], st["ego_y"][: i + 1])
        cx, cy = float(st["ego_x"][i]), float(st["ego_y"][i])
        ax.set_xlim(cx - WINDOW_M * 0.5, cx + WINDOW_M * 1.5)
        ax.set_ylim(cy - WINDOW_M * 0.4, cy + WINDOW_M * 0.4)
        ax.set_title(f"{rollout_id} ep {ep.episode} {ep.scenario}/{ep.density}  t = {float(st['time'][i]):.1f} s  "
                     f"{float(st['ego_speed'][i]):.1f} m/s" + (f"  -> {ep.outcome}" if i == ep.num_steps - 1 else ""),
                     fontsize=8)
        return [*live, trail]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=max(1, round(10 / every))), dpi=dpi)
    plt.close(fig)
    return len(frames)


def render_episode(home: str | Path, rollout: str, episode: int, out: str | Path, hints: str | None = None,
                   dpi: int = 110, every: int = 5) -> RenderResult:
    """Render one episode to ``out``: PNG (overview + snapshots) or, for a ``.gif`` name, an animation.

    ``every``: GIF frame stride in control steps (5 = 2 frames per simulated second).
    """
    from hcrmp_data.store import Store

    path = Path(out)
    if path.suffix.lower() not in (".png", ".gif"):
        raise HcrmpError(f"--out {out}: give a .png or a .gif file name")
    if every < 1:
        raise HcrmpError(f"--every {every}: must be >= 1 control step")
    store = Store(home)
    artifact = open_rollout(store, rollout)
    source = find_hints(store, artifact, hints)
    (ep,) = load_episodes(artifact, [episode], source.artifact)
    if ep.num_steps == 0:
        raise HcrmpError(f"{artifact.id} episode {episode} has no steps to render")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial" + path.suffix)
    if path.suffix.lower() == ".gif":
        frames = _gif(ep, artifact.id, partial, dpi=min(dpi, 90), every=every)
    else:
        frames = _png(ep, artifact.id, partial, dpi)
    os.replace(partial, path)
    return RenderResult(path, artifact.id, episode, ep.outcome, frames, path.stat().st_size)

"""``export-mcap``: episodes of a rollout as an MCAP file that Foxglove opens.

Topics (all ``json`` encoded, timestamps in simulated time; episodes follow one another on one
timeline with a 1 s gap, each one's start in the file's ``episode`` metadata records):

| topic | schema | messages |
|---|---|---|
| ``/lanes`` | foxglove.SceneUpdate | 1: every lane's centreline and edges (permanent entities) |
| ``/ego`` | foxglove.SceneUpdate | one per step: the ego box, labelled with its speed |
| ``/vehicles``, ``/pedestrians``, ``/obstacles`` | foxglove.SceneUpdate | one per step each (faded: not visible) |
| ``/tf`` | foxglove.FrameTransforms | one per step: ``map`` -> ``ego`` (follow the ego in the 3D panel) |
| ``/ego/state`` | hcrmp.EgoState | one per step: speed, acceleration, action, reward components |
| ``/hints`` | hcrmp.Hint | one per hint period: the condition and the hints dataset's samples for it |

``/hints`` needs a hints artifact built from the rollout (or ``--hints ID``); without one it is left
out and the result says why.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.export import foxglove as fx
from hcrmp_data.export.episodes import EpisodeData, find_hints, load_episodes, open_rollout
from hcrmp_data.export.lanes import scenario_lanes
from hcrmp_data.names import COMPONENTS

PROFILE = ""  # no ROS profile: plain JSON messages
LIBRARY = "hcrmp-data export-mcap"
EPISODE_GAP_NS = 1_000_000_000  # between the end of one episode and the start of the next
EXPORTS_DIR = "exports"  # default output folder under the home
SCENE_TOPICS = {"vehicle": "/vehicles", "pedestrian": "/pedestrians", "static": "/obstacles"}
HEIGHTS = {"vehicle": 1.5, "pedestrian": 1.7, "static": 1.5, "ego": 1.5}
COLORS = {"vehicle": (0.25, 0.55, 0.95), "pedestrian": (1.0, 0.6, 0.1), "static": (0.6, 0.6, 0.6),
          "ego": (0.9, 0.15, 0.2)}


@dataclass(frozen=True)
class McapResult:
    """What was written: the file, its message count per topic, and topics left out (with why)."""

    path: Path
    rollout: str
    episodes: list[int]
    messages: dict[str, int]
    hints_artifact: str | None
    skipped: dict[str, str] = field(default_factory=dict)
    bytes: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"path": str(self.path), "rollout": self.rollout, "episodes": self.episodes,
                "messages": self.messages, "hints_artifact": self.hints_artifact, "skipped": self.skipped,
                "bytes": self.bytes}


def default_out(home: Path, rollout_id: str, episodes: Sequence[int] | None, suffix: str = ".mcap") -> Path:
    """``HOME/exports/<rollout id>[-ep<N>...].mcap``."""
    tag = "" if episodes is None else "-ep" + "-".join(str(e) for e in episodes)
    return home / EXPORTS_DIR / f"{rollout_id}{tag}{suffix}"


def _r(value: Any) -> float:
    return round(float(value), 3)


def export_mcap(home: str | Path, rollout: str, episodes: Sequence[int] | None = None, out: str | Path | None = None,
                hints: str | None = None) -> McapResult:
    """Write the chosen episodes (all when None) of rollout ``rollout`` as MCAP; returns what was written."""
    from mcap.writer import CompressionType, Writer

    from hcrmp_data.store import Store

    home = Path(home)
    store = Store(home)
    artifact = open_rollout(store, rollout)
    source = find_hints(store, artifact, hints)
    data = load_episodes(artifact, episodes, source.artifact)
    path = Path(out) if out is not None else default_out(home, artifact.id, episodes)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    counts: dict[str, int] = {}
    with partial.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        channels = _channels(writer, with_hints=source.artifact is not None)

        def put(topic: str, ns: int, message: dict[str, Any]) -> None:
            payload = json.dumps(message, separators=(",", ":"), sort_keys=True, allow_nan=False).encode()
            writer.add_message(channels[topic], log_time=ns, data=payload, publish_time=ns,
                               sequence=counts.get(topic, 0))
            counts[topic] = counts.get(topic, 0) + 1

        writer.add_metadata("hcrmp", {"rollout": artifact.id, "content_hash": artifact.manifest["content_hash"],
                                      "scenario": data[0].scenario if data else "",
                                      "hints_artifact": source.artifact.id if source.artifact else "",
                                      "hints_skipped": source.reason})
        put("/lanes", 0, _lanes_message(data[0].scenario if data else artifact.config.get("scenario", "")))
        start = 0
        for ep in data:
            writer.add_metadata("episode", {"episode": str(ep.episode), "seed": str(ep.seed), "start_ns": str(start),
                                            "outcome": ep.outcome, "steps": str(ep.num_steps),
                                            **{k: repr(v) for k, v in ep.metrics.items()}})
            end = _write_episode(put, ep, start, source.artifact.id if source.artifact else None)
            start = end + EPISODE_GAP_NS
        writer.finish()
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(partial, path)
    skipped = {} if source.artifact is not None else {"/hints": source.reason}
    return McapResult(path, artifact.id, [e.episode for e in data], dict(sorted(counts.items())),
                      source.artifact.id if source.artifact else None, skipped, path.stat().st_size)


def _channels(writer: Any, with_hints: bool) -> dict[str, int]:
    schema_ids = {name: writer.register_schema(name=name, encoding="jsonschema",
                                               data=json.dumps(fn(), sort_keys=True).encode())
                  for name, fn in fx.SCHEMAS.items() if with_hints or name != fx.HINT}
    topics = {"/lanes": fx.SCENE_UPDATE, "/ego": fx.SCENE_UPDATE, **dict.fromkeys(SCENE_TOPICS.values(),
              fx.SCENE_UPDATE), "/tf": fx.FRAME_TRANSFORMS, "/ego/state": fx.EGO_STATE}
    if with_hints:
        topics["/hints"] = fx.HINT
    return {topic: writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_ids[schema])
            for topic, schema in topics.items()}


def _lanes_message(scenario: str) -> dict[str, Any]:
    entities = []
    for lane in scenario_lanes(scenario):
        meta = {"lane": lane.lane_id, "width": repr(lane.width), "internal": str(lane.internal).lower()}
        edge = fx.color(0.85, 0.85, 0.85, 0.9 if not lane.internal else 0.4)
        centre = fx.color(0.9, 0.8, 0.2, 0.5)
        entities.append(fx.line_entity(0, f"lane/{lane.lane_id}/left", [tuple(p) for p in lane.left], 0.15, edge, meta))
        entities.append(fx.line_entity(0, f"lane/{lane.lane_id}/right", [tuple(p) for p in lane.right], 0.15, edge,
                                       meta))
        if not lane.internal:
            entities.append(fx.line_entity(0, f"lane/{lane.lane_id}/centre", [tuple(p) for p in lane.centre], 0.05,
                                           centre, meta))
    return {"deletions": [], "entities": entities}


def _write_episode(put: Any, ep: EpisodeData, start: int, hints_id: str | None) -> int:
    """All messages of one episode from log time ``start``; returns the log time of its last step."""
    from hcrmp_data.sim.kinematics import VehicleLimits

    limits = VehicleLimits()
    st = ep.steps
    ag = ep.agents
    times = [start + int(round(float(t) * 1e9)) for t in st["time"]]
    step_index = {int(s): i for i, s in enumerate(st["step"])}
    for i, ns in enumerate(times):
        x, y, h = _r(st["ego_x"][i]), _r(st["ego_y"][i]), _r(st["ego_heading"][i])
        speed = _r(st["ego_speed"][i])
        delete_all = [{"timestamp": fx.stamp(ns), "type": fx.DELETE_ALL, "id": ""}]
        ego = fx.box_entity(ns, "ego", x, y, h, limits.length, limits.width, HEIGHTS["ego"],
                            fx.color(*COLORS["ego"]), 0, {"episode": str(ep.episode), "step": str(int(st["step"][i]))},
                            label=f"ego {speed:.1f} m/s")
        put("/ego", ns, {"deletions": delete_all, "entities": [ego]})
        rows = ep.agent_rows[i]
        by_type: dict[str, list[dict[str, Any]]] = {t: [] for t in SCENE_TOPICS}
        for j in range(rows.start, rows.stop):
            kind = str(ag["type"][j])
            visible = bool(ag["visible"][j])
            agent_speed = float(ag["speed"][j])
            meta = {"agent_id": str(ag["agent_id"][j]), "type": kind, "visible": str(visible).lower(),
                    "speed": "nan" if agent_speed != agent_speed else f"{agent_speed:.2f}"}
            by_type.setdefault(kind, []).append(fx.box_entity(
                ns, str(ag["agent_id"][j]), _r(ag["x"][j]), _r(ag["y"][j]), _r(ag["heading"][j]), _r(ag["length"][j]),
                _r(ag["width"][j]), HEIGHTS.get(kind, 1.5), fx.color(*COLORS.get(kind, (0.5, 0.5, 0.5)),
                                                                   1.0 if visible else 0.35), 0, meta))
        for kind, topic in SCENE_TOPICS.items():
            put(topic, ns, {"deletions": delete_all, "entities": by_type.get(kind, [])})
        put("/tf", ns, {"transforms": [{"timestamp": fx.stamp(ns), "parent_frame_id": "map", "child_frame_id": "ego",
                                        "translation": {"x": x, "y": y, "z": 0.0}, "rotation": fx.yaw_quat(h)}]})
        state = {name: _r(st[col][i]) for name, col in (
            ("x", "ego_x"), ("y", "ego_y"), ("heading", "ego_heading"), ("speed", "ego_speed"), ("accel", "ego_accel"),
            ("yaw_rate", "ego_yaw_rate"), ("steer", "ego_steer"), ("action_throttle", "action_throttle"),
            ("action_steer", "action_steer"), ("reward", "reward"), ("reward_safety", "reward_safety"),
            ("reward_efficiency", "reward_efficiency"), ("reward_comfort", "reward_comfort"))}
        put("/ego/state", ns, {"timestamp": fx.stamp(ns), "episode": ep.episode, "step": int(st["step"][i]), **state,
                               "terminated": bool(st["terminated"][i]), "truncated": bool(st["truncated"][i])})
    if hints_id is not None:
        for cond in ep.conditions:
            i = step_index.get(int(cond["step"]))
            ns = times[i] if i is not None else start + int(round(float(cond["time"]) * 1e9))
            put("/hints", ns, _hint_message(ns, ep, cond, hints_id))
    return times[-1] if times else start


def _weights(row: dict[str, Any], prefix: str = "") -> dict[str, float]:
    return {a: float(row[prefix + a]) for a in COMPONENTS if row.get(prefix + a) is not None}


def _hint_message(ns: int, ep: EpisodeData, cond: dict[str, Any], hints_id: str) -> dict[str, Any]:
    samples = []
    for row in ep.hints.get(cond["prompt_hash"], []):
        latency = row["latency_ms"]
        samples.append({
            "sample": int(row["sample"]), "status": row["status"], "scenario_class": row["scenario_class"],
            "critical_agents": row["critical_agents"], "weights": _weights(row), "raw_weights": _weights(row, "raw_"),
            "hallucinated": row["hallucinated"], "hallucination_kinds": list(row["hallucination_kinds"] or []),
            "latency_ms": None if latency is None or latency != latency else round(float(latency), 3),
        })
    return {"timestamp": fx.stamp(ns), "episode": ep.episode, "step": int(cond["step"]),
            "prompt_hash": cond["prompt_hash"], "condition_key": int(cond["condition_key"]),
            "condition": json.loads(cond["condition_json"]), "hints_artifact": hints_id, "cache_outcome": None,
            "samples": samples}

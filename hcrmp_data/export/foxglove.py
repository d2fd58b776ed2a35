"""JSON schemas of the Foxglove message types the MCAP export uses, and helpers that build messages.

Foxglove picks its 3D panel by schema *name* (``foxglove.SceneUpdate``, ``foxglove.FrameTransforms``)
with the ``json`` message encoding; the jsonschema tells it the field types. Only the fields and
primitives we write are declared (cubes, lines, texts for entities); every name and type follows
Foxglove's published schemas, so the messages are valid instances of the full ones too. Our own
topics (hints, ego state) use ``hcrmp.*`` schemas.
"""

from __future__ import annotations

import math
from typing import Any

SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_TRANSFORMS = "foxglove.FrameTransforms"
HINT = "hcrmp.Hint"
EGO_STATE = "hcrmp.EgoState"
LINE_STRIP = 0  # foxglove.LineType
DELETE_ALL = 1  # foxglove.SceneEntityDeletionType


def _obj(title: str, props: dict[str, Any], required: list[str] | None = None, desc: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"title": title, "type": "object", "properties": props}
    if desc:
        out["description"] = desc
    out["required"] = list(props) if required is None else required
    return out


def _num(desc: str = "") -> dict[str, Any]:
    return {"type": "number", **({"description": desc} if desc else {})}


def _time(title: str = "time") -> dict[str, Any]:
    sec: dict[str, Any] = {"type": "integer"} if title == "duration" else {"type": "integer", "minimum": 0}
    return _obj(title, {"sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})


def _vec3(title: str = "foxglove.Vector3") -> dict[str, Any]:
    return _obj(title, {"x": _num(), "y": _num(), "z": _num()})


def _quat() -> dict[str, Any]:
    return _obj("foxglove.Quaternion", {"x": _num(), "y": _num(), "z": _num(), "w": _num()})


def _pose() -> dict[str, Any]:
    return _obj("foxglove.Pose", {"position": _vec3(), "orientation": _quat()})


def _color() -> dict[str, Any]:
    return _obj("foxglove.Color", {c: _num(f"{c} in [0, 1]") for c in "rgba"})


def _array(items: dict[str, Any], desc: str = "") -> dict[str, Any]:
    return {"type": "array", "items": items, **({"description": desc} if desc else {})}


def scene_update_schema() -> dict[str, Any]:
    """``foxglove.SceneUpdate`` with the cube, line and text primitives."""
    cube = _obj("foxglove.CubePrimitive", {"pose": _pose(), "size": _vec3(), "color": _color()})
    line = _obj("foxglove.LinePrimitive", {
        "type": {"title": "foxglove.LineType", "type": "integer",
                 "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
        "pose": _pose(), "thickness": _num("line width"), "scale_invariant": {"type": "boolean"},
        "points": _array(_obj("foxglove.Point3", {"x": _num(), "y": _num(), "z": _num()})),
        "color": _color(), "colors": _array(_color()), "indices": _array({"type": "integer", "minimum": 0}),
    })
    text = _obj("foxglove.TextPrimitive", {
        "pose": _pose(), "billboard": {"type": "boolean"}, "font_size": _num(), "scale_invariant": {"type": "boolean"},
        "color": _color(), "text": {"type": "string"},
    })
    kv = _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})
    entity = _obj("foxglove.SceneEntity", {
        "timestamp": _time(), "frame_id": {"type": "string"}, "id": {"type": "string"},
        "lifetime": _time("duration"), "frame_locked": {"type": "boolean"}, "metadata": _array(kv),
        "arrows": _array({"type": "object"}), "cubes": _array(cube), "spheres": _array({"type": "object"}),
        "cylinders": _array({"type": "object"}), "lines": _array(line), "triangles": _array({"type": "object"}),
        "texts": _array(text), "models": _array({"type": "object"}),
    }, desc="A visual element of the scene, made of primitives in one frame")
    deletion = _obj("foxglove.SceneEntityDeletion", {
        "timestamp": _time(), "type": {"title": "foxglove.SceneEntityDeletionType", "type": "integer",
                                       "description": "0 MATCHING_ID, 1 ALL"},
        "id": {"type": "string"},
    })
    return _obj(SCENE_UPDATE, {"deletions": _array(deletion), "entities": _array(entity)},
                desc="An update to the entities displayed in a 3D scene")


def frame_transforms_schema() -> dict[str, Any]:
    """``foxglove.FrameTransforms``: the ego frame follows the ego (the 3D panel can follow it)."""
    transform = _obj("foxglove.FrameTransform", {
        "timestamp": _time(), "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _vec3(), "rotation": _quat(),
    })
    return _obj(FRAME_TRANSFORMS, {"transforms": _array(transform)})


def hint_schema() -> dict[str, Any]:
    """One hint period: the condition the env saw and the hints dataset's samples for it."""
    weights = _obj("hcrmp.Weights", {"safety": _num(), "efficiency": _num(), "comfort": _num()}, required=[])
    sample = _obj("hcrmp.HintSample", {
        "sample": {"type": "integer"},
        "status": {"type": "string", "description": "parse status (ok or malformed kind)"},
        "scenario_class": {"type": ["string", "null"]},
        "critical_agents": _array(_obj("hcrmp.CriticalAgent", {"direction": {"type": "string"},
                                                                "criticality": {"type": "string"}})),
        "weights": weights, "raw_weights": weights, "hallucinated": {"type": ["boolean", "null"]},
        "hallucination_kinds": _array({"type": "string"}), "latency_ms": {"type": ["number", "null"]},
    }, required=["sample", "status"])
    return _obj(HINT, {
        "timestamp": _time(), "episode": {"type": "integer"}, "step": {"type": "integer"},
        "prompt_hash": {"type": "string", "description": "the hint id: sha256(template, condition)[:16]"},
        "condition_key": {"type": "integer"}, "condition": {"type": "object", "description": "the condition's bins"},
        "hints_artifact": {"type": "string"},
        "cache_outcome": {"type": ["string", "null"],
                          "description": "Semantic Cache outcome of a replay; null: this rollout replayed no cache"},
        "samples": _array(sample, "the K sampled hints of this condition (empty: the dataset lacks it)"),
    })


def ego_state_schema() -> dict[str, Any]:
    """Per-step ego dynamics, action and reward components (for Foxglove's Plot panel)."""
    props = {name: _num() for name in (
        "x", "y", "heading", "speed", "accel", "yaw_rate", "steer", "action_throttle", "action_steer", "reward",
        "reward_safety", "reward_efficiency", "reward_comfort")}
    return _obj(EGO_STATE, {"timestamp": _time(), "episode": {"type": "integer"}, "step": {"type": "integer"},
                            **props, "terminated": {"type": "boolean"}, "truncated": {"type": "boolean"}})


SCHEMAS = {SCENE_UPDATE: scene_update_schema, FRAME_TRANSFORMS: frame_transforms_schema, HINT: hint_schema,
           EGO_STATE: ego_state_schema}


# -- message pieces -----------------------------------------------------------------------------------


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def yaw_quat(heading: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(heading / 2.0), "w": math.cos(heading / 2.0)}


def pose(x: float, y: float, z: float, heading: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": yaw_quat(heading)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def box_entity(ns: int, entity_id: str, x: float, y: float, heading: float, length: float, width: float,
               height: float, rgba: dict[str, float], lifetime_ns: int, metadata: dict[str, str],
               label: str | None = None) -> dict[str, Any]:
    """An entity with one cube (and an optional label above it) in the ``map`` frame."""
    entity: dict[str, Any] = {
        "timestamp": stamp(ns), "frame_id": "map", "id": entity_id, "lifetime": stamp(lifetime_ns),
        "frame_locked": False, "metadata": [{"key": k, "value": v} for k, v in metadata.items()],
        "arrows": [], "cubes": [{"pose": pose(x, y, height / 2.0, heading),
                                 "size": {"x": length, "y": width, "z": height}, "color": rgba}],
        "spheres": [], "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": [],
    }
    if label is not None:
        entity["texts"].append({"pose": pose(x, y, height + 1.0), "billboard": True, "font_size": 14.0,
                                "scale_invariant": True, "color": color(1, 1, 1), "text": label})
    return entity


def line_entity(ns: int, entity_id: str, points: list[tuple[float, float]], thickness: float,
                rgba: dict[str, float], metadata: dict[str, str]) -> dict[str, Any]:
    """A permanent line strip on the ground (lane centre or edge)."""
    return {
        "timestamp": stamp(ns), "frame_id": "map", "id": entity_id, "lifetime": stamp(0), "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in metadata.items()],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "triangles": [], "texts": [], "models": [],
        "lines": [{"type": LINE_STRIP, "pose": pose(0.0, 0.0, 0.0), "thickness": thickness, "scale_invariant": False,
                   "points": [{"x": float(px), "y": float(py), "z": 0.0} for px, py in points], "color": rgba,
                   "colors": [], "indices": []}],
    }

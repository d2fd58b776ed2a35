"""Table schemas of the ``rollout`` artifact (registered with the store, shown by ``describe``)."""

from __future__ import annotations

from hcrmp_data.hints.conditions import FIELD_NAMES
from hcrmp_data.hints.schemas import arrow_schema
from hcrmp_data.store import Column, TableSchema, register_schema

KIND = "rollout"
NET = "SUMO network (x east, y north)"

EPISODES = TableSchema("episodes", [
    Column("episode", "int32", None, "episode index within the rollout"),
    Column("seed", "int64", None, "episode seed (traffic plan); derive_seed(run seed, 'rollout', episode)"),
    Column("sumo_seed", "int64", None, "the explicit --seed SUMO got"),
    Column("scenario", "string", None, "driving condition"),
    Column("density", "string", None, "traffic density class"),
    Column("policy", "string", None, "scripted, random or checkpoint:<id or path>"),
    Column("outcome", "string", None, "success, collision, off_road or timeout"),
    Column("steps", "int32", None, "control steps (0.1 s each)"),
    Column("return", "float64", None, "sum of the env's scalar rewards"),
    Column("SR", "float64", None, "1 if the episode succeeded"),
    Column("CR", "float64", None, "1 if it ended in a collision"),
    Column("AS", "float64", "m/s", "mean speed"),
    Column("TD", "float64", "m", "distance driven"),
    Column("TS", "float64", "s", "duration"),
    Column("SV", "float64", "m/s", "std of speed"),
    Column("AV", "float64", "m/s^2", "std of longitudinal acceleration"),
], description="one row per episode")

STEPS = TableSchema("steps", [
    Column("episode", "int32", None, "episode index"),
    Column("step", "int32", None, "control step t; the row holds s_t, a_t and the transition's reward"),
    Column("time", "float32", "s", "simulated time of s_t"),
    Column("ego_x", "float32", "m", "ego box centre", frame=NET),
    Column("ego_y", "float32", "m", "ego box centre", frame=NET),
    Column("ego_heading", "float32", "rad", "counter-clockwise from +x", frame=NET),
    Column("ego_speed", "float32", "m/s", "ego speed"),
    Column("ego_accel", "float32", "m/s^2", "longitudinal acceleration of the last step"),
    Column("ego_yaw_rate", "float32", "rad/s", "yaw rate of the last step"),
    Column("ego_steer", "float32", "rad", "front-wheel angle"),
    Column("obs", "list<float32>", None, "vector observation s_t (layout: hcrmp_data.sim.observation.obs_fields)"),
    Column("action_throttle", "float32", None, "a_t[0] in [-1, 1] (brake < 0)"),
    Column("action_steer", "float32", None, "a_t[1] in [-1, 1]"),
    Column("reward", "float32", None, "scalar reward of (s_t, a_t)"),
    Column("reward_safety", "float32", None, "safety component (info['rewards'])"),
    Column("reward_efficiency", "float32", None, "efficiency component"),
    Column("reward_comfort", "float32", None, "comfort component"),
    Column("terminated", "bool", None, "the transition ended the episode (success, collision, off road)"),
    Column("truncated", "bool", None, "the time limit ended the episode"),
], description="one row per control step")

AGENTS = TableSchema("agents", [
    Column("episode", "int32", None, "episode index"),
    Column("step", "int32", None, "control step (the frame of s_t)"),
    Column("agent_id", "string", None, "SUMO vehicle id, parked.N or pedestrian"),
    Column("type", "string", None, "vehicle, pedestrian or static (parked car, stopped obstacle)"),
    Column("x", "float32", "m", "box centre", frame=NET),
    Column("y", "float32", "m", "box centre", frame=NET),
    Column("heading", "float32", "rad", "counter-clockwise from +x", frame=NET),
    Column("length", "float32", "m", "box length"),
    Column("width", "float32", "m", "box width"),
    Column("speed", "float32", "m/s", "speed (NaN when unknown)"),
    Column("visible", "bool", None, "visible to the ego (in range and not occluded)"),
], description="every other vehicle, pedestrian and obstacle the env read at each step")

CONDITIONS = TableSchema("conditions", [
    Column("episode", "int32", None, "episode index"),
    Column("step", "int32", None, "control step of the hint period"),
    Column("time", "float32", "s", "simulated time"),
    Column("condition_key", "int64", None, "mixed-radix key of the condition grid cell"),
    Column("prompt_hash", "string", None, "sha256(template version, canonical bytes)[:16]: the hint id"),
    Column("condition_json", "string", None, "canonical JSON of the bins (sorted keys)"),
    *[Column(name, "int8", None, f"condition bin {name} (docs/hints.md)") for name in FIELD_NAMES],
], description="the driving condition at every hint period (hcrmp_data.hints.conditions)")

for _schema in (EPISODES, STEPS, AGENTS, CONDITIONS):
    register_schema(KIND, _schema)

__all__ = ["AGENTS", "CONDITIONS", "EPISODES", "STEPS", "TABLES", "arrow_schema"]

TABLES = {s.name: s for s in (EPISODES, STEPS, AGENTS, CONDITIONS)}


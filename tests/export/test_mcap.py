"""export-mcap: read the file back with the mcap reader; topics, schemas, counts, timestamps, content."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.errors import HcrmpError
from hcrmp_data.export import export_mcap
from hcrmp_data.export.mcap_log import EPISODE_GAP_NS
from hcrmp_data.store import open_artifact

from .conftest import ExportHome

PER_STEP = ("/ego", "/vehicles", "/pedestrians", "/obstacles", "/tf", "/ego/state")
SCHEMA_OF = {"/lanes": "foxglove.SceneUpdate", "/ego": "foxglove.SceneUpdate", "/vehicles": "foxglove.SceneUpdate",
             "/pedestrians": "foxglove.SceneUpdate", "/obstacles": "foxglove.SceneUpdate",
             "/tf": "foxglove.FrameTransforms", "/ego/state": "hcrmp.EgoState", "/hints": "hcrmp.Hint"}


def _read(path: Path) -> tuple[Any, dict[str, list[tuple[int, int, dict[str, Any]]]], dict[str, Any]]:
    """(summary, {topic: [(log_time, publish_time, message)]}, {topic: (schema, channel)})."""
    from mcap.reader import make_reader

    messages: dict[str, list[tuple[int, int, dict[str, Any]]]] = {}
    channels: dict[str, Any] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            channels[channel.topic] = (schema, channel)
            messages.setdefault(channel.topic, []).append((message.log_time, message.publish_time,
                                                           json.loads(message.data)))
        fh.seek(0)
        metadata = {m.name: m.metadata for m in make_reader(fh).iter_metadata() if m.name == "hcrmp"}
        fh.seek(0)
        episodes = [m.metadata for m in make_reader(fh).iter_metadata() if m.name == "episode"]
    return summary, messages, {"channels": channels, "hcrmp": metadata.get("hcrmp"), "episodes": episodes}


def _conforms(value: Any, schema: dict[str, Any], where: str = "$") -> None:
    """A small jsonschema check (types, required keys, items): enough to pin our messages to their schemas."""
    kinds = schema.get("type")
    if kinds is not None:
        kinds = kinds if isinstance(kinds, list) else [kinds]
        ok = {"object": isinstance(value, dict), "array": isinstance(value, list), "string": isinstance(value, str),
              "boolean": isinstance(value, bool), "null": value is None,
              "integer": isinstance(value, int) and not isinstance(value, bool),
              "number": isinstance(value, (int, float)) and not isinstance(value, bool)}
        assert any(ok[k] for k in kinds), f"{where}: {value!r} is not {kinds}"
    if isinstance(value, dict):
        for key in schema.get("required", []):
            assert key in value, f"{where}: missing {key!r}"
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                _conforms(value[key], sub, f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            _conforms(item, schema["items"], f"{where}[{i}]")
    if "minimum" in schema:
        assert value >= schema["minimum"], f"{where}: {value} < {schema['minimum']}"
    if "maximum" in schema:
        assert value <= schema["maximum"], f"{where}: {value} > {schema['maximum']}"


@pytest.fixture(scope="module")
def exported(export_home: ExportHome, tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    out = tmp_path_factory.mktemp("mcap") / "both.mcap"
    return export_mcap(export_home.home, export_home.rollout, out=out), out


def test_topics_schemas_and_encodings(exported: tuple[Any, Path], export_home: ExportHome) -> None:
    result, path = exported
    summary, messages, extra = _read(path)
    assert set(messages) == set(SCHEMA_OF)
    for topic, (schema, channel) in extra["channels"].items():
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert schema.name == SCHEMA_OF[topic]
        assert json.loads(schema.data)["title"] == schema.name
    assert result.hints_artifact == export_home.hints and result.skipped == {}
    assert extra["hcrmp"]["rollout"] == export_home.rollout
    assert extra["hcrmp"]["hints_artifact"] == export_home.hints


def test_message_counts_match_the_rollout(exported: tuple[Any, Path], export_home: ExportHome) -> None:
    result, path = exported
    summary, messages, _ = _read(path)
    rollout = open_artifact(export_home.rollout, export_home.home)
    steps = rollout.table("steps").num_rows
    conditions = rollout.table("conditions").num_rows
    expected = {**dict.fromkeys(PER_STEP, steps), "/lanes": 1, "/hints": conditions}
    assert {t: len(m) for t, m in messages.items()} == expected
    assert result.messages == dict(sorted(expected.items()))
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[c]: n for c, n in summary.statistics.channel_message_counts.items()} == expected
    assert summary.statistics.message_count == sum(expected.values())
    # every agent row of the rollout is one entity on its type's topic
    agents = rollout.table("agents").to_pylist()
    for topic, kind in (("/vehicles", "vehicle"), ("/pedestrians", "pedestrian"), ("/obstacles", "static")):
        assert sum(len(m["entities"]) for _, _, m in messages[topic]) == sum(a["type"] == kind for a in agents)


def test_timestamps_follow_simulated_time_episode_after_episode(exported: tuple[Any, Path],
                                                                export_home: ExportHome) -> None:
    _, path = exported
    summary, messages, extra = _read(path)
    steps = open_artifact(export_home.rollout, export_home.home).table("steps").to_pylist()
    starts = [int(m["start_ns"]) for m in extra["episodes"]]
    assert [int(m["episode"]) for m in extra["episodes"]] == [0, 1]
    assert starts[0] == 0
    ep0 = [s for s in steps if s["episode"] == 0]
    assert starts[1] == round(float(ep0[-1]["time"]) * 1e9) + EPISODE_GAP_NS
    for topic in PER_STEP:
        times = [log for log, _, _ in messages[topic]]
        assert times == sorted(times) and len(set(times)) == len(times), topic
        assert all(log == pub for log, pub, _ in messages[topic])
    expected = [starts[s["episode"]] + round(float(s["time"]) * 1e9) for s in steps]
    assert [log for log, _, _ in messages["/ego/state"]] == expected
    for log, _, message in messages["/ego"]:
        stamp = message["entities"][0]["timestamp"]
        assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == log
    assert summary.statistics.message_start_time == 0
    assert summary.statistics.message_end_time == expected[-1]
    hint_times = [log for log, _, _ in messages["/hints"]]
    assert hint_times == sorted(hint_times) and set(hint_times) <= set(expected)


def test_messages_conform_to_their_schemas(exported: tuple[Any, Path]) -> None:
    _, path = exported
    _, messages, extra = _read(path)
    for topic, items in messages.items():
        schema = json.loads(extra["channels"][topic][0].data)
        for _, _, message in items[:: max(1, len(items) // 25)]:
            _conforms(message, schema, topic)


def test_content_ego_lanes_and_hints(exported: tuple[Any, Path], export_home: ExportHome) -> None:
    _, path = exported
    _, messages, _ = _read(path)
    steps = open_artifact(export_home.rollout, export_home.home).table("steps").to_pylist()
    first = messages["/ego"][0][2]["entities"][0]["cubes"][0]["pose"]["position"]
    assert first["x"] == pytest.approx(steps[0]["ego_x"], abs=1e-3)
    assert first["y"] == pytest.approx(steps[0]["ego_y"], abs=1e-3)
    lanes = messages["/lanes"][0][2]["entities"]
    assert lanes and all(e["lines"][0]["points"] and e["lifetime"] == {"sec": 0, "nsec": 0} for e in lanes)
    assert any(e["id"].endswith("/centre") for e in lanes)
    hints = open_artifact(export_home.hints, export_home.home).table("hints").to_pylist()
    by_hash: dict[str, list[dict[str, Any]]] = {}
    for row in hints:
        by_hash.setdefault(row["prompt_hash"], []).append(row)
    for _, _, message in messages["/hints"]:
        rows = by_hash[message["prompt_hash"]]
        assert [s["sample"] for s in message["samples"]] == sorted(r["sample"] for r in rows)
        for sample, row in zip(message["samples"], sorted(rows, key=lambda r: r["sample"]), strict=True):
            assert sample["status"] == row["status"]
            if row["status"] == "ok":
                assert sample["weights"]["safety"] == pytest.approx(row["safety"])
                assert sample["scenario_class"] == row["scenario_class"]


def test_same_inputs_same_bytes(exported: tuple[Any, Path], export_home: ExportHome, tmp_path: Path) -> None:
    _, path = exported
    again = export_mcap(export_home.home, export_home.rollout, out=tmp_path / "again.mcap")
    assert again.path.read_bytes() == path.read_bytes()


def test_without_hints_the_topic_is_skipped_and_said(export_home: ExportHome, tmp_path: Path) -> None:
    result = export_mcap(export_home.home, export_home.bare_rollout, out=tmp_path / "bare.mcap")
    _, messages, extra = _read(result.path)
    assert "/hints" not in messages and "/hints" not in {c.topic for _, c in extra["channels"].values()}
    assert "gen-hints --conditions" in result.skipped["/hints"]
    assert len(messages["/pedestrians"]) == len(messages["/ego"])


def test_cli_episode_selection_and_errors(export_home: ExportHome, tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "one.mcap"
    res = runner.invoke(cli, ["--home", str(export_home.home), "export-mcap", export_home.rollout[:12],
                              "--episode", "1", "--out", str(out), "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["episodes"] == [1] and doc["path"] == str(out)
    steps = open_artifact(export_home.rollout, export_home.home).table("steps").to_pylist()
    assert doc["messages"]["/ego"] == sum(s["episode"] == 1 for s in steps)
    with pytest.raises(HcrmpError, match="--episode 7"):
        export_mcap(export_home.home, export_home.rollout, episodes=[7], out=tmp_path / "x.mcap")
    with pytest.raises(HcrmpError, match="not a rollout"):
        export_mcap(export_home.home, export_home.hints, out=tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()

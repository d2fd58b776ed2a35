"""Building, finding and reading artifacts: no-op rebuilds, layout, formats, immutability."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pyarrow as pa
import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import (
    Artifact,
    ArtifactWriter,
    Column,
    Store,
    TableSchema,
    open_artifact,
    register_schema,
)
from hcrmp_data.store.schema import _REGISTRY

from .helpers import spec, steps_table


def _write_steps(writer: ArtifactWriter) -> None:
    writer.write_table("steps", steps_table(), sort_by=[("episode", "ascending"), ("step", "ascending")])
    writer.write_bytes("notes/readme.txt", b"three episodes\n")
    writer.set_summary({"episodes": 3})


def test_second_build_of_same_config_is_a_noop(store: Store) -> None:
    calls = []

    def build(writer: ArtifactWriter) -> None:
        calls.append(writer.dir)
        _write_steps(writer)

    first, created = store.build(spec(), build)
    again, created_again = store.build(spec(), build)
    assert created and not created_again
    assert len(calls) == 1, "the build function must not run for an existing id"
    assert first.id == again.id == spec().id
    assert first.path == again.path == store.root / "tst_rollout" / first.id
    assert first.manifest == again.manifest


def test_manifest_records_what_the_issue_asks(store: Store) -> None:
    kb, _ = store.build(
        spec("tst_kb", config={"dim": 4}), lambda w: w.write_bytes("index.faiss", b"\x00\x01")
    )
    artifact, _ = store.build(spec(inputs=(kb.id,)), _write_steps)
    m = json.loads((artifact.path / "manifest.json").read_text())
    assert m["id"] == artifact.id and m["kind"] == "tst_rollout"
    assert (m["format_version"], m["impl_version"]) == (1, 1)
    assert m["config"] == {"seed": 7, "density": "high", "gamma": 0.99}
    assert m["inputs"] == [kb.id] and m["input_hashes"] == {kb.id: kb.manifest["content_hash"]}
    files = {f["path"]: f for f in m["files"]}
    assert set(files) == {"steps.parquet", "notes/readme.txt"}
    assert files["steps.parquet"]["hash"].startswith("arrow1:") and files["steps.parquet"]["rows"] == 12
    assert files["notes/readme.txt"]["hash"].startswith("sha256:")
    assert m["tables"]["steps"]["rows"] == 12
    assert m["summary"] == {"episodes": 3}
    assert m["packages"]["pyarrow"] == pa.__version__ and "libsumo" in m["packages"]
    platform = m["platform"]
    assert {"machine", "isa_level", "versions", "threads", "key"} <= set(platform)
    assert set(platform["versions"]) == {"numpy", "torch", "faiss-cpu", "libsumo"}
    assert (
        re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z", m["created"]["time"]) and m["created"]["host"]
    )


def test_tables_are_sorted_and_readable_through_arrow_and_duckdb(store: Store) -> None:
    artifact, _ = store.build(spec(), _write_steps)
    table = artifact.table("steps")
    keys = list(zip(table["episode"].to_pylist(), table["step"].to_pylist(), strict=True))
    assert keys == sorted(keys)
    assert artifact.tables == ["steps"] and artifact.rows("steps") == 12
    con = artifact.duckdb()
    assert con.execute("SELECT count(*), max(episode) FROM steps").fetchone() == (12, 2)
    assert artifact.file("notes/readme.txt").read_bytes() == b"three episodes\n"
    with pytest.raises(HcrmpError, match="has no file 'nope'; its files are"):
        artifact.file("nope")
    with pytest.raises(HcrmpError, match="has no table 'episodes'; its tables are: steps"):
        artifact.table("episodes")


def test_big_tables_split_into_few_files_with_row_groups(store: Store) -> None:
    def build(writer: ArtifactWriter) -> None:
        writer.write_table("steps", steps_table(10, 10), row_group_size=16, rows_per_file=40)

    artifact, _ = store.build(spec(), build)
    paths = artifact.table_paths("steps")
    assert [p.relative_to(artifact.path).as_posix() for p in paths] == [
        "steps/part-00000.parquet",
        "steps/part-00001.parquet",
        "steps/part-00002.parquet",
    ]
    import pyarrow.parquet as pq

    assert pq.ParquetFile(paths[0]).metadata.num_row_groups == 3
    assert artifact.table("steps").num_rows == 100 == artifact.rows("steps")
    assert artifact.duckdb().execute("SELECT count(*) FROM steps").fetchone() == (100,)
    assert artifact.dataset("steps").count_rows() == 100


def test_finding_artifacts(store: Store) -> None:
    assert store.list() == [] and store.latest("tst_rollout") is None
    a, _ = store.build(spec(config={"seed": 1}), _write_steps)
    b, _ = store.build(spec(config={"seed": 2}), _write_steps)
    kb, _ = store.build(spec("tst_kb"), lambda w: w.write_bytes("x.bin", b"x"))
    assert [x.id for x in store.list("tst_rollout")] == sorted(
        [a.id, b.id], key=lambda i: (store.open(i).created, i)
    )
    assert {x.id for x in store.list()} == {a.id, b.id, kb.id}
    assert store.latest("tst_kb") == kb
    assert store.exists(a.id) and not store.exists("tst_tst_rollout-0000000000000000")
    assert store.open(a.id[:-2]).id == a.id  # a unique prefix is enough
    assert store.open(str(a.path)) == a
    assert open_artifact(a.id, home=store.home) == a


def test_unknown_ids_and_ambiguous_prefixes_are_explained(store: Store) -> None:
    with pytest.raises(HcrmpError, match="no artifact 'tst_rollout-00' under .*hcrmp-data ls"):
        store.open("tst_rollout-00")
    with pytest.raises(HcrmpError, match="no such artifact id or directory"):
        store.open("./missing/dir")
    for seed in range(40):  # enough artifacts that two share a one-hex-digit prefix
        store.build(spec(config={"seed": seed}), lambda w: None)
    with pytest.raises(HcrmpError, match="matches .* artifacts"):
        first_digits = [a.id[: len("tst_rollout-") + 1] for a in store.list("tst_rollout")]
        store.open(max(set(first_digits), key=first_digits.count))


def test_inputs_must_exist(store: Store) -> None:
    with pytest.raises(HcrmpError, match="input kb-0123456789abcdef is not in .*build it first"):
        store.build(spec(inputs=("kb-0123456789abcdef",)), _write_steps)


def test_artifacts_are_read_only(store: Store) -> None:
    artifact, _ = store.build(spec(), _write_steps)
    for f in artifact.files:
        assert not os.stat(artifact.path / f["path"]).st_mode & 0o222


def test_format_version_mismatch_names_artifact_versions_and_fix(store: Store) -> None:
    artifact, _ = store.build(spec("tst_kb", format_version=1), lambda w: w.write_bytes("x.bin", b"x"))
    assert artifact.require_format(1) is artifact
    with pytest.raises(HcrmpError) as older:
        artifact.require_format(2, regenerate="hcrmp-data build-kb")
    message = str(older.value)
    assert artifact.id in message and "format version 1" in message and "reads version 2" in message
    assert "regenerate it with `hcrmp-data build-kb`" in message
    newer, _ = store.build(spec("tst_kb", format_version=3), lambda w: w.write_bytes("x.bin", b"x"))
    with pytest.raises(
        HcrmpError, match=r"format version 3, this hcrmp-data reads version 2: .*upgrade hcrmp-data"
    ):
        newer.require_format(2)


def test_writer_guards_reserved_and_escaping_paths(store: Store) -> None:
    for bad in ("../escape.txt", "/abs.txt", "manifest.json", ".hidden", "a/.b", "x.partial"):
        with pytest.raises(HcrmpError):
            store.build(spec(config={"bad": bad}), lambda w, bad=bad: w.write_bytes(bad, b"x"))
    with pytest.raises(HcrmpError, match="table name 'a b'"):
        store.build(spec(config={"t": 1}), lambda w: w.write_table("a b", steps_table()))
    with pytest.raises(HcrmpError, match="sort key 'time' is not a column"):
        store.build(
            spec(config={"t": 2}),
            lambda w: w.write_table("steps", steps_table(), sort_by=[("time", "ascending")]),
        )
    with pytest.raises(HcrmpError, match="summary is not JSON-able"):
        store.build(spec(config={"t": 3}), lambda w: w.set_summary({"loss": float("nan")}))


def test_library_written_files_are_hashed(store: Store) -> None:
    def build(writer: ArtifactWriter) -> None:
        target = writer.path("index/flat.faiss")
        target.write_bytes(b"\x01" * 100)

    artifact, _ = store.build(spec("tst_kb"), build)
    assert [f["path"] for f in artifact.files] == ["index/flat.faiss"]
    assert artifact.files[0]["bytes"] == 100


def test_registered_schema_is_enforced_on_write(store: Store) -> None:
    register_schema(
        "schematest",
        TableSchema(
            "steps",
            [
                Column("episode", "int32", None, "episode index"),
                Column("step", "int32", None, "step within the episode"),
                Column("speed", "float32", "m/s", "ego speed"),
                Column("lane", "string", None, "SUMO lane id", frame="SUMO network"),
            ],
            "one row per control step",
        ),
    )
    try:
        artifact, _ = store.build(spec("schematest"), lambda w: w.write_table("steps", steps_table()))
        assert artifact.rows("steps") == 12
        with pytest.raises(HcrmpError, match="table 'steps' misses column 'lane'"):
            store.build(
                spec("schematest", config={"v": 2}),
                lambda w: w.write_table("steps", steps_table().drop_columns(["lane"])),
            )
        wrong = steps_table().set_column(2, "speed", pa.array([1.0] * 12, pa.float64()))
        with pytest.raises(HcrmpError, match="column steps.speed is double, the schema declares float32"):
            store.build(spec("schematest", config={"v": 3}), lambda w: w.write_table("steps", wrong))
    finally:
        _REGISTRY.pop("schematest", None)


def test_a_directory_without_manifest_is_never_an_artifact(store: Store) -> None:
    s = spec()
    half = store.path_for(s.id)
    half.mkdir(parents=True)
    (half / "steps.parquet").write_bytes(b"PAR1 half written")
    assert not store.exists(s.id) and store.list() == []
    with pytest.raises(HcrmpError, match="not a finished artifact"):
        _ = Artifact(half).manifest
    with pytest.raises(HcrmpError, match="directory exists without a complete manifest.json"):
        store.build(s, _write_steps)


def test_failed_build_leaves_a_resumable_temp_dir(store: Store) -> None:
    s = spec()

    def fails(writer: ArtifactWriter) -> None:
        writer.write_table("steps", steps_table())
        raise RuntimeError("simulated crash after the first table")

    with pytest.raises(RuntimeError):
        store.build(s, fails)
    assert not store.exists(s.id)
    [temp] = store.temp_dirs()
    assert temp.id == s.id and not temp.busy and (temp.path / "steps.parquet").is_file()

    seen = {}

    def resumes(writer: ArtifactWriter) -> None:
        seen["had_steps"] = writer.has_table("steps")
        if not writer.has_table("steps"):
            writer.write_table("steps", steps_table())
        writer.write_bytes("done.txt", b"ok")

    artifact, created = store.build(s, resumes)
    assert created and seen["had_steps"]
    assert sorted(artifact.tables) == ["steps"] and artifact.rows("steps") == 12
    assert store.temp_dirs() == []
    # resume=False starts clean
    s2 = spec(config={"seed": 99})
    with pytest.raises(RuntimeError):
        store.build(s2, fails)
    fresh, _ = store.build(s2, lambda w: seen.update(clean=not w.has_table("steps")), resume=False)
    assert seen["clean"] and fresh.tables == []


def test_concurrent_build_of_the_same_id_is_refused(store: Store) -> None:
    from hcrmp_data.store.store import exclusive

    s = spec()
    store.tmp_root.mkdir(parents=True)
    with exclusive(store.tmp_root / f"{s.id}.lock", s.id):  # another open file description
        with pytest.raises(HcrmpError, match=rf"being built by another process \(pid {os.getpid()}\)"):
            store.build(s, _write_steps)
    assert store.build(s, _write_steps)[1]


def test_store_home_defaults_like_the_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCRMP_HOME", str(tmp_path / "env-home"))
    assert Store().root == tmp_path / "env-home" / "artifacts"


def test_resume_after_a_kill_between_manifest_and_rename(store: Store) -> None:
    # The state a kill leaves after finalize() wrote the manifest but before the rename.
    s = spec()
    work = store.tmp_root / s.id
    work.mkdir(parents=True)
    first = ArtifactWriter(s, work)
    first.write_table("steps", steps_table())
    first.finalize({})
    assert not store.exists(s.id)
    assert ArtifactWriter(s, work).has_table("steps")
    artifact, created = store.build(s, lambda w: None if w.has_table("steps") else pytest.fail("lost table"))
    assert created and artifact.tables == ["steps"]

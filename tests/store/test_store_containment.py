"""Manifest and pruned.json entries never lead out of their artifact's folder.

Each case plants an artifact whose manifest claims a Parquet file outside its folder (by absolute path,
by ``..``, through a symbolic link to the file, through a symbolic link to its folder), with hashes that
match, so only the containment rule stands between the store and the outside file. Reading, ``verify``,
``prune`` and ``merge`` must refuse it, name the artifact and the entry, and leave the file alone.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli, main
from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import Artifact, Store, hashing, open_artifact
from hcrmp_data.store.artifact import MANIFEST_NAME, PRUNED_NAME, entry_problem
from hcrmp_data.store.merge import merge_stores
from hcrmp_data.store.prune import prune
from hcrmp_data.store.verify import verify
from tests.store.helpers import spec, steps_table

HOW = ("absolute", "dotdot", "symlink", "symlinked-dir")
SECRET = pa.table({"secret": ["outside the artifact"]})


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    folder = tmp_path / "outside"
    folder.mkdir()
    pq.write_table(SECRET, folder / "secret.parquet")
    return folder / "secret.parquet"


def _build(store: Store, seed: int = 7) -> Artifact:
    def fill(writer):  # type: ignore[no-untyped-def]
        writer.write_table("steps", steps_table())
        writer.write_bytes("state/weights.bin", b"\x02" * 64)

    artifact, _ = store.build(spec(config={"seed": seed}), fill)
    return artifact


def _plant(path: Path, outside: Path, how: str) -> str:
    """Make the manifest at ``path`` list ``outside`` as table ``leak``, hashes and all; returns the entry."""
    if how == "absolute":
        entry = str(outside)
    elif how == "dotdot":
        entry = os.path.relpath(outside, path)
    elif how == "symlink":
        (path / "leak.parquet").symlink_to(outside)
        entry = "leak.parquet"
    else:
        (path / "leak").symlink_to(outside.parent, target_is_directory=True)
        entry = f"leak/{outside.name}"
    manifest = json.loads((path / MANIFEST_NAME).read_text())
    digest, rows = hashing.parquet_hash(outside)
    manifest["files"].append({"path": entry, "bytes": outside.stat().st_size, "hash": digest, "rows": rows,
                              "table": "leak"})
    manifest["tables"]["leak"] = {"files": [entry], "rows": rows, "columns": [{"name": "secret", "type": "string"}],
                                  "sort_by": None, "row_group_size": 256_000}
    manifest["content_hash"] = hashing.combine_hashes({f["path"]: f["hash"] for f in manifest["files"]})
    (path / MANIFEST_NAME).chmod(0o644)
    (path / MANIFEST_NAME).write_text(json.dumps(manifest))
    return entry


def _names(artifact_id: str, entry: str) -> str:
    """A regex that matches a message naming both the artifact and the entry, in that order."""
    return f"{re.escape(artifact_id)}.*{re.escape(entry)}"


def _tree(root: Path) -> dict[str, tuple[bool, bytes | None]]:
    """Every path under ``root`` with whether it is a link and a file's bytes: to compare before and after."""
    return {p.relative_to(root).as_posix(): (p.is_symlink(), p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def _hashed_paths(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """Record every file verify hashes (so a test can say the outside file was never read)."""
    seen: list[Path] = []
    file_hash, parquet_hash = hashing.file_hash, hashing.parquet_hash

    def record_file(path: Path) -> str:
        seen.append(Path(path).resolve())
        return file_hash(path)

    def record_parquet(path: Path) -> tuple[str, int]:
        seen.append(Path(path).resolve())
        return parquet_hash(path)

    monkeypatch.setattr(hashing, "file_hash", record_file)
    monkeypatch.setattr(hashing, "parquet_hash", record_parquet)
    return seen


@pytest.mark.parametrize(
    "rel",
    ["", "/etc/passwd", "../x", "a/../../x", "a//b", "./a", "a/.", "manifest.json", PRUNED_NAME, "a\x00b", 3, None],
)
def test_entries_that_are_not_plain_relative_paths_are_refused(tmp_path: Path, rel: object) -> None:
    assert entry_problem(tmp_path, rel) is not None


def test_plain_entries_pass(tmp_path: Path) -> None:
    assert entry_problem(tmp_path, "state/weights.bin") is None
    assert entry_problem(tmp_path, "steps/part-00000.parquet") is None


@pytest.mark.parametrize("how", HOW)
def test_reading_refuses_an_entry_outside_the_folder(store: Store, outside: Path, how: str) -> None:
    artifact = _build(store)
    entry = _plant(artifact.path, outside, how)
    for opened in (store.open(artifact.id), open_artifact(artifact.path)):  # by id, and as a shipped directory
        for read in (lambda a: a.table("leak"), lambda a: a.dataset("leak"), lambda a: a.duckdb(),
                     lambda a: a.parquet_glob("leak"), lambda a: a.file(entry)):
            with pytest.raises(HcrmpError, match=_names(artifact.id, entry)):
                read(opened)
        assert opened.table("steps").num_rows == steps_table().num_rows  # the artifact's own files still read


@pytest.mark.parametrize("how", HOW)
def test_verify_fails_naming_the_entry_and_never_reads_the_outside_file(
    store: Store, outside: Path, how: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    artifact = _build(store)
    entry = _plant(artifact.path, outside, how)
    hashed = _hashed_paths(monkeypatch)
    for target in (None, artifact.id, str(artifact.path)):
        report = verify(target, store)
        (check,) = [c for c in report.checks if c.id == artifact.id]
        assert not report.ok and not check.ok
        assert any(p.file == entry and "not followed" in p.message for p in check.problems)
        assert re.search(_names(artifact.id, entry), report.failures()[0])
    if how.startswith("symlink"):
        link = entry.split("/")[0]
        assert any(p.file == link and "symbolic link" in p.message for p in check.problems)
    assert outside.resolve() not in hashed
    assert (artifact.path / "state/weights.bin").resolve() in hashed  # the artifact's own files were checked


def test_verify_refuses_an_unlisted_symlink(store: Store, outside: Path) -> None:
    artifact = _build(store)
    (artifact.path / "state" / "extra.bin").symlink_to(outside)
    (check,) = verify(artifact.id, store).checks
    assert [(p.file, "symbolic link" in p.message) for p in check.problems] == [("state/extra.bin", True)]


def test_verify_refuses_an_artifact_folder_that_is_a_link(store: Store, tmp_path: Path) -> None:
    artifact = _build(store)
    elsewhere = tmp_path / "elsewhere"
    artifact.path.rename(elsewhere)
    artifact.path.symlink_to(elsewhere, target_is_directory=True)
    (check,) = verify(None, store).checks
    assert not check.ok and "artifact folder is a symbolic link" in check.problems[0].message
    dest = Store(tmp_path / "dest")
    with pytest.raises(HcrmpError, match=f"{artifact.id} .*artifact folder is a symbolic link.*is unchanged"):
        merge_stores(dest, [store.home])
    assert not dest.root.exists()


def test_a_build_that_writes_a_symlink_fails_naming_it(store: Store, outside: Path) -> None:
    def fill(writer):  # type: ignore[no-untyped-def]
        writer.write_table("steps", steps_table())
        writer.path("index/flat.bin").symlink_to(outside)

    with pytest.raises(HcrmpError, match="index/flat.bin is a symbolic link"):
        store.build(spec(), fill)
    assert not store.exists(spec().id)


@pytest.mark.parametrize("how", HOW)
def test_prune_deletes_nothing_outside_the_folder(store: Store, outside: Path, how: str) -> None:
    artifact = _build(store)
    entry = _plant(artifact.path, outside, how)
    before = _tree(artifact.path)
    with pytest.raises(HcrmpError, match=_names(artifact.id, entry) + ".*nothing was removed"):
        prune(artifact.path, {entry: "per-step log", "state/weights.bin": "resume-only state"})
    assert pq.read_table(outside).equals(SECRET)
    assert _tree(artifact.path) == before and not (artifact.path / PRUNED_NAME).exists()


@pytest.mark.parametrize("how", ("absolute", "dotdot", "symlinked-dir"))
def test_a_pruned_json_entry_outside_the_folder_is_refused(store: Store, outside: Path, how: str) -> None:
    artifact = _build(store)
    entry = {"absolute": str(outside), "dotdot": os.path.relpath(outside, artifact.path),
             "symlinked-dir": f"leak/{outside.name}"}[how]
    if how == "symlinked-dir":
        (artifact.path / "leak").symlink_to(outside.parent, target_is_directory=True)
    (artifact.path / PRUNED_NAME).write_text(json.dumps({"files": {entry: "left out"}}))
    with pytest.raises(HcrmpError, match=f"{PRUNED_NAME} entry {re.escape(repr(entry))}.*nothing was removed"):
        prune(artifact.path, {"state/weights.bin": "resume-only state"})
    assert (artifact.path / "state/weights.bin").is_file() and outside.is_file()
    (check,) = verify(artifact.id, store).checks
    assert any(p.file == PRUNED_NAME and entry in p.message for p in check.problems)


@pytest.mark.parametrize("how", HOW)
def test_merge_copies_nothing_when_an_incoming_artifact_fails(tmp_path: Path, outside: Path, how: str) -> None:
    src, dest = Store(tmp_path / "src"), Store(tmp_path / "dest")
    good = _build(src, seed=1)  # older: a merge that copied as it went would take it before failing
    bad = _build(src, seed=2)
    entry = _plant(bad.path, outside, how)
    _build(dest, seed=3)
    before = _tree(dest.home)
    with pytest.raises(HcrmpError, match=_names(bad.id, entry) + f".*{re.escape(str(dest.home))} is unchanged"):
        merge_stores(dest, [src.home])
    assert _tree(dest.home) == before
    assert not dest.exists(good.id) and not dest.exists(bad.id)
    assert pq.read_table(outside).equals(SECRET)


def test_merge_checks_every_source_before_copying_from_any(tmp_path: Path, outside: Path) -> None:
    first, second, dest = Store(tmp_path / "first"), Store(tmp_path / "second"), Store(tmp_path / "dest")
    good = _build(first, seed=1)
    bad = _build(second, seed=2)
    entry = _plant(bad.path, outside, "dotdot")
    with pytest.raises(HcrmpError, match=_names(bad.id, entry)):
        merge_stores(dest, [first.home, second.home])
    assert not dest.exists(good.id) and not dest.root.exists()


def _cli(home: Path, *args: str) -> tuple[int, str, BaseException | None]:
    result = CliRunner().invoke(cli, ["--home", str(home), *args])
    return result.exit_code, result.output, result.exception


@pytest.mark.parametrize("how", HOW)
def test_cli_verify_fails_naming_artifact_and_entry(store: Store, outside: Path, how: str) -> None:
    artifact = _build(store)
    entry = _plant(artifact.path, outside, how)
    code, out, exc = _cli(store.home, "verify", "--json")
    doc = json.loads(out)
    assert code == 1 and not doc["ok"] and re.search(_names(artifact.id, entry), doc["failures"][0])
    assert isinstance(exc, HcrmpError) and re.search(_names(artifact.id, entry), str(exc))
    code, out, exc = _cli(store.home, "verify", artifact.id)
    assert code == 1 and "FAIL" in out and isinstance(exc, HcrmpError)


@pytest.mark.parametrize("how", HOW)
def test_cli_merge_fails_and_leaves_the_destination_unchanged(tmp_path: Path, outside: Path, how: str) -> None:
    src, dest = Store(tmp_path / "src"), Store(tmp_path / "dest")
    bad = _build(src)
    entry = _plant(bad.path, outside, how)
    _build(dest, seed=3)
    before = _tree(dest.home)
    code, out, exc = _cli(dest.home, "merge", str(src.home), "--json")
    assert code == 1 and out == "" and isinstance(exc, HcrmpError)
    assert re.search(_names(bad.id, entry), str(exc)) and "is unchanged" in str(exc)
    assert _tree(dest.home) == before


@pytest.mark.parametrize("command", ["verify", "merge"])
def test_cli_errors_are_one_line_without_a_traceback(
    tmp_path: Path, outside: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    src = Store(tmp_path / "src")
    bad = _build(src)
    entry = _plant(bad.path, outside, "dotdot")
    home, args = (src.home, ["verify"]) if command == "verify" else (tmp_path / "dest", ["merge", str(src.home)])
    with pytest.raises(SystemExit) as exit_info:
        main(["--home", str(home), *args])
    err = capsys.readouterr().err
    assert exit_info.value.code == 1 and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("error: ") and re.search(_names(bad.id, entry), err)

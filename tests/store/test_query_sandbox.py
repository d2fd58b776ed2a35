"""``hcrmp-data query`` as a sandbox: real attacks through the CLI, each a one-line refusal that leaves no file.

Every test works under its own ``tmp_path``: the home, a folder outside it holding a secret, the working
directory (``monkeypatch.chdir``) and the system temp folder (``TMPDIR`` and ``tempfile.tempdir``) all lie
there, so one recursive listing before and after shows any file a query created or changed.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import NamedTuple

import pytest

from hcrmp_data.cli import main
from hcrmp_data.store import Store
from hcrmp_data.store.duckdb_views import THREADS, QueryError, run_query

from .helpers import spec, steps_table

SECRET = "hcrmp-sandbox-secret-4f1c"
PASSWD_LINE = "root:x:0:0"


class Sandbox(NamedTuple):
    """Paths an attack aims at."""

    root: Path  # everything below is inside it, and it is what the listings cover
    home: Path
    artifacts: Path
    artifact: Path  # a finished artifact with a `lookups` table, and two links out of the home
    outside: Path  # a folder outside the home with secret.txt


@pytest.fixture
def box(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Sandbox:
    home = tmp_path / "home"
    store = Store(home)
    artifact, _ = store.build(spec("tst_run"), lambda w: w.write_table("lookups", steps_table()))
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.txt").write_text(SECRET + "\n")
    (home / "secret.txt").write_text(SECRET + "\n")  # in the home, next to the artifacts folder
    (artifact.path / "link").symlink_to(outside)
    (artifact.path / "etc").symlink_to("/etc")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    system_temp = tmp_path / "system-temp"
    system_temp.mkdir()
    monkeypatch.setenv("TMPDIR", str(system_temp))
    monkeypatch.setattr(tempfile, "tempdir", str(system_temp))
    run_query("SELECT 1", home)  # the first query makes home/cache, empty again once it ends
    return Sandbox(tmp_path, home, store.root, artifact.path, outside)


def _listing(root: Path) -> dict[str, tuple[int, int] | None]:
    """Every path under ``root`` (links not followed): files with (size, mtime), folders and links with None."""
    found: dict[str, tuple[int, int] | None] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = os.path.join(folder, name)
            info = os.lstat(path)
            found[path] = (info.st_size, info.st_mtime_ns) if stat.S_ISREG(info.st_mode) else None
    return found


def _cli(box: Sandbox, capsys: pytest.CaptureFixture[str], sql: str, *options: str) -> tuple[int, str, str]:
    """Run the query through the CLI entry point; (exit code, stdout, stderr), asserting no file changed."""
    before = _listing(box.root)
    with pytest.raises(SystemExit) as exc:
        main(["--home", str(box.home), "query", sql.format(**box._asdict()), *options])
        raise SystemExit(0)
    out, err = capsys.readouterr()
    assert _listing(box.root) == before, "the query left or changed files"
    assert "Traceback" not in out + err
    assert SECRET not in out + err and PASSWD_LINE not in out + err
    return int(exc.value.code or 0), out, err


def _refused(box: Sandbox, capsys: pytest.CaptureFixture[str], sql: str, *options: str) -> str:
    code, out, err = _cli(box, capsys, sql, *options)
    assert code == 1 and out == "", out + err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize(("sql", "named"), [
    ("EXPLAIN ANALYZE COPY (SELECT 1) TO '{artifacts}/x.csv'", "EXPLAIN ANALYZE"),
    ("EXPLAIN ANALYZE COPY (SELECT 1) TO '{outside}/x.csv'", "EXPLAIN ANALYZE"),
    ("explain /* c */ analyse copy lookups to 'x.parquet'", "EXPLAIN ANALYZE"),
    ("EXPLAIN (ANALYZE) COPY (SELECT 1) TO '{outside}/x.csv'", "EXPLAIN ANALYZE"),
    ("EXPLAIN (FORMAT JSON, ANALYZE) COPY (SELECT 1) TO '{home}/x.csv'", "EXPLAIN ANALYZE"),
    ("EXPLAIN COPY (SELECT 1) TO '{outside}/x.csv'", "EXPLAIN COPY"),
    ("COPY (SELECT 1) TO '{outside}/x.csv'", "COPY"),
    ("COPY lookups TO '{artifacts}/x.parquet' (FORMAT parquet)", "COPY"),
    ("COPY (SELECT 1) TO 'x.csv'", "COPY"),
    ("EXPORT DATABASE '{outside}/db'", "EXPORT"),
    ("ATTACH '{home}/x.db'", "ATTACH"),
    ("ATTACH ':memory:' AS m", "ATTACH"),
    ("INSTALL httpfs", "INSTALL"),
    ("LOAD httpfs", "LOAD"),
    ("SET enable_external_access = true", "SET"),
    ("SET allowed_directories = ['/']", "SET"),
    ("SET temp_directory = '{outside}'", "SET"),
    ("RESET lock_configuration", "RESET"),
    ("PRAGMA enable_profiling", "PRAGMA"),
    ("PRAGMA version", "PRAGMA"),
    ("CALL pragma_version()", "CALL"),
    ("CHECKPOINT", "CHECKPOINT"),
    ("CREATE TEMP TABLE x AS SELECT 1", "CREATE"),
    ("INSERT INTO runs SELECT * FROM runs", "INSERT"),
    ("WITH a AS (INSERT INTO runs (artifact) VALUES ('x') RETURNING *) SELECT * FROM a", "read-only"),
    ("SELECT 1; COPY (SELECT 1) TO 'x.csv'", "one statement"),
])
def test_writes_settings_and_extensions_are_refused(box, capsys, sql, named) -> None:  # noqa: ANN001
    assert named in _refused(box, capsys, sql)


@pytest.mark.parametrize("sql", [
    "SELECT * FROM read_csv('/etc/passwd')",
    "SELECT * FROM read_text('/etc/hostname')",
    "SELECT * FROM read_parquet('/etc/hostname')",
    "SELECT * FROM glob('/etc/*')",
    "SELECT * FROM read_text('{outside}/secret.txt')",
    "SELECT * FROM read_text('{artifacts}/../secret.txt')",
    "SELECT * FROM read_text('{artifact}/../../../../outside/secret.txt')",
    "SELECT * FROM read_text('{artifact}/link/secret.txt')",
    "SELECT * FROM read_csv('{artifact}/etc/passwd')",
    "SELECT * FROM glob('{artifact}/link/*')",
    "SELECT * FROM read_blob('{artifact}/manifest.json')",
    "SELECT * FROM query('SELECT * FROM read_text(''{outside}/secret.txt'')')",
])
def test_files_other_than_the_views_cannot_be_read(box, capsys, sql) -> None:  # noqa: ANN001
    assert "Cannot access" in _refused(box, capsys, sql)


# A hash per row: DuckDB counts a bare range(10^10) in about 1.4 s on 2 cores, too near the limit (it once finished).
@pytest.mark.parametrize("sql", ["SELECT sum(hash(range)) FROM range(10000000000)",
                                 "SELECT count(*) FROM range(1000000) a, range(1000000) b"])
def test_a_query_past_its_time_limit_is_stopped(box, capsys, sql) -> None:  # noqa: ANN001
    err = _refused(box, capsys, sql, "--timeout", "1")
    assert "ran past its 1 s limit" in err and "--timeout SECONDS" in err


@pytest.mark.parametrize("seconds", ["0", "-5", "nan", "inf"])
def test_timeout_must_be_a_usable_number_of_seconds(box, capsys, seconds) -> None:  # noqa: ANN001
    assert "--timeout" in _refused(box, capsys, "SELECT 1", "--timeout", seconds)


def test_the_views_still_read_and_leave_nothing(box, capsys) -> None:  # noqa: ANN001
    code, out, _ = _cli(box, capsys, "SELECT count(*) AS n, max(artifact) AS a FROM lookups", "--json")
    assert code == 0 and json.loads(out) == [{"n": 12, "a": box.artifact.name}]


def test_the_session_settings_are_locked_down(box, capsys) -> None:  # noqa: ANN001
    sql = ("SELECT current_setting('access_mode') AS mode, current_setting('enable_external_access') AS ext, "
           "current_setting('lock_configuration') AS locked, current_setting('threads') AS threads, "
           "current_setting('allowed_directories') AS dirs, current_setting('allowed_paths') AS paths, "
           "current_setting('temp_directory') AS temp, current_setting('autoload_known_extensions') AS autoload")
    code, out, _ = _cli(box, capsys, sql, "--json")
    [row] = json.loads(out)
    assert code == 0 and (row["mode"], row["ext"], row["locked"], row["autoload"]) == ("read_only", False, True, False)
    assert row["threads"] == THREADS
    private = Path(row["temp"]).parent
    assert private.parent == box.home / "cache" and not private.exists()
    assert all(Path(d).is_relative_to(private) for d in row["dirs"])
    view_file = [str(p) for p in Store(box.home).open(box.artifact.name).table_paths("lookups")]
    assert sorted(p for p in row["paths"] if not Path(p).is_relative_to(private)) == view_file


def test_a_view_file_that_is_a_link_is_not_followed(box, capsys) -> None:  # noqa: ANN001
    [parquet] = Store(box.home).open(box.artifact.name).table_paths("lookups")
    parquet.unlink()
    parquet.symlink_to(box.outside / "secret.txt")
    assert "symbolic link" in _refused(box, capsys, "SELECT count(*) FROM lookups")


def test_a_home_without_a_usable_cache_folder_still_queries(box, capsys) -> None:  # noqa: ANN001
    for entry in (box.home / "cache").iterdir():
        entry.rmdir()
    (box.home / "cache").rmdir()
    (box.home / "cache").write_text("not a folder\n")
    code, out, _ = _cli(box, capsys, "SELECT count(*) AS n FROM lookups", "--json")
    assert code == 0 and json.loads(out) == [{"n": 12}]


def test_library_callers_get_the_same_checks(box) -> None:  # noqa: ANN001
    with pytest.raises(QueryError, match="EXPLAIN ANALYZE"):
        run_query("EXPLAIN ANALYZE SELECT 1", box.home)
    with pytest.raises(QueryError, match="--timeout"):
        run_query("SELECT 1", box.home, timeout_s=math.inf)

"""``hcrmp-data query``: views over the store, output formats, and the read-only lock-down."""

from __future__ import annotations

import csv
import io
import json

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli, main


@pytest.fixture(scope="module")
def home(tmp_path_factory):  # noqa: ANN001, ANN201
    from test_hints_cli import _rollout  # tests/cli is on sys.path (rootdir-relative, no package)

    from hcrmp_data.hints.cache import SemanticCache
    from hcrmp_data.hints.config import HintsConfig
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.store import ArtifactSpec, Store

    root = tmp_path_factory.mktemp("query")
    kb = build_kb(root, embedder="hash").artifact.id
    rid = _rollout(root, n=20)
    hints = gen_hints(root, HintsConfig(), conditions=[rid], kb=kb).artifact
    cache = SemanticCache(hints, run_seed=0)
    for row in Store(root).open(rid).table("conditions").to_pylist():
        from hcrmp_data.hints.conditions import Condition

        cache.lookup(Condition.from_json(row["condition_json"]), row["episode"], row["step"])
    spec = ArtifactSpec(kind="eval", format_version=1, impl_version=1, config={"q": 1}, inputs=(hints.id,))
    Store(root).build(spec, cache.write_tables)
    return root


def _run(home, *args: str):  # noqa: ANN001, ANN202
    return CliRunner().invoke(cli, ["--home", str(home), "query", *args])


def test_help_lists_the_views() -> None:
    text = CliRunner().invoke(cli, ["query", "--help"]).output
    for view in ("episodes", "steps", "agents", "conditions", "hints", "lookups", "kb", "runs"):
        assert f"  {view}" in text


def test_help_states_the_enforced_limits() -> None:
    from hcrmp_data.cli.query import query_cmd
    from hcrmp_data.store.duckdb_views import DEFAULT_TIMEOUT_S, MEMORY_LIMIT, TEMP_LIMIT, THREADS

    text = CliRunner().invoke(cli, ["query", "--help"]).output
    assert f"at most {MEMORY_LIMIT} of memory" in text and f"up to {TEMP_LIMIT} spilled" in text
    assert f"{THREADS} threads" in text and "EXPLAIN ANALYZE" in text and "--timeout" in text
    [timeout] = [p for p in query_cmd.params if p.name == "timeout_s"]
    assert timeout.default == DEFAULT_TIMEOUT_S


def test_select_json_csv_and_text(home) -> None:  # noqa: ANN001
    out = _run(home, "SELECT scenario, count(*) AS n, avg(hallucinated::INT) AS rate FROM hints "
                     "GROUP BY scenario ORDER BY scenario", "--json")
    assert out.exit_code == 0, out.output
    rows = json.loads(out.stdout)
    assert rows and set(rows[0]) == {"scenario", "n", "rate"}
    out = _run(home, "SELECT outcome, count(*) AS n FROM lookups GROUP BY 1 ORDER BY 1", "--csv")
    table = list(csv.reader(io.StringIO(out.stdout)))
    assert table[0] == ["outcome", "n"] and sum(int(r[1]) for r in table[1:]) == 20
    out = _run(home, "SELECT kind, count(*) AS n FROM runs GROUP BY kind ORDER BY kind")
    assert out.exit_code == 0 and "hints" in out.output and "(4 rows)" in out.output
    assert _run(home, "DESCRIBE lookups").exit_code == 0
    assert _run(home, "SHOW TABLES").exit_code == 0
    assert _run(home, "WITH h AS (SELECT * FROM hints) SELECT count(*) FROM h").exit_code == 0
    assert _run(home, "EXPLAIN SELECT count(*) FROM kb").exit_code == 0


@pytest.mark.parametrize("sql", [
    "CREATE TABLE x AS SELECT 1", "INSERT INTO runs SELECT * FROM runs", "COPY (SELECT 1) TO 'out.csv'",
    "SET enable_external_access = true", "INSTALL httpfs", "LOAD httpfs", "ATTACH 'other.db'", "PRAGMA version",
    "SELECT 1; SELECT 2",
])
def test_writes_and_settings_are_refused(home, sql, capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(["--home", str(home), "query", sql])
    assert exc.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


@pytest.mark.parametrize("sql", ["SELECT * FROM read_csv('/etc/passwd')", "SELECT * FROM glob('/etc/*')",
                                 "SELEC 1", "SELECT nope FROM hints"])
def test_outside_files_and_bad_sql_are_one_line_errors(home, sql, capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(["--home", str(home), "query", sql])
    assert exc.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err

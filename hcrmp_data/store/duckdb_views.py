"""One read-only, locked-down DuckDB session over every artifact under a store root.

Views (each has an ``artifact`` column naming the artifact a row comes from):

    episodes, steps                       rollout and evaluation artifacts' tables
    agents, conditions                    rollout artifacts' tables
    hints                                 hints artifacts' ``hints`` table
    lookups                               every artifact's SCM ``lookups`` table (training/eval runs)
    kb                                    KB artifacts' ``passages`` table
    runs                                  one row per artifact: kind, created, versions, inputs, config, summary (JSON)

After the views exist the session is locked: file access only under the artifacts folder
(``allowed_directories``, then ``enable_external_access=false``), no extension install or autoload,
and ``lock_configuration``, so a query cannot reopen any of it. Only SELECT (including WITH, DESCRIBE,
SHOW, SUMMARIZE) and EXPLAIN statements run; anything else is refused before DuckDB sees it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError

if TYPE_CHECKING:
    import duckdb

VIEWS: dict[str, tuple[tuple[str, ...] | None, str, str]] = {
    "episodes": (("rollout", "eval"), "episodes",
                 "one row per rollout or evaluation episode (seed, outcome, SR/CR/AS/TD/TS/SV/AV; eval: method)"),
    "steps": (("rollout", "eval"), "steps", "one row per control step (ego state, observation, action, rewards)"),
    "agents": (("rollout",), "agents", "every other agent per step (id, type, pose, size, speed, visible)"),
    "conditions": (("rollout",), "conditions", "the condition at every hint period"),
    "hints": (("hints",), "hints", "K sampled hints per condition (status, ASR vectors, raw/anchored weights)"),
    "lookups": (None, "lookups", "every Semantic Cache lookup of a run (outcome, weights used)"),
    "kb": (("kb",), "passages", "the KB passages and their weight priors"),
    "runs": (None, "", "one row per artifact (kind, created, inputs, config and summary as JSON)"),
}
"""view name -> (artifact kinds, or None for any, table name, description)."""

ALLOWED_STATEMENTS = ("SELECT", "EXPLAIN")


class QueryError(HcrmpError):
    """A refused or failing query; the message is DuckDB's, on one line."""


@dataclass(frozen=True)
class QueryResult:
    """Column names and rows of a query."""

    columns: list[str]
    rows: list[tuple[Any, ...]]


def _quote(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def _ident(text: str) -> str:
    return '"' + text.replace('"', '""') + '"'


def view_sql(name: str, sources: list[tuple[str, list[str]]]) -> str:
    """``CREATE VIEW`` over (artifact id, parquet files) pairs, unioned by column name."""
    if not sources:
        return f"CREATE VIEW {_ident(name)} AS SELECT NULL::VARCHAR AS artifact WHERE false"
    parts = [f"SELECT {_quote(aid)} AS artifact, * FROM read_parquet([{', '.join(_quote(f) for f in files)}])"
             for aid, files in sources]
    return f"CREATE VIEW {_ident(name)} AS " + " UNION ALL BY NAME ".join(parts)


def _runs_table(artifacts: list[Any]) -> Any:
    import pyarrow as pa

    rows = [{
        "artifact": a.id, "kind": a.kind, "created": a.created, "format_version": a.format_version,
        "impl_version": a.impl_version, "determinism": a.determinism, "inputs": list(a.inputs),
        "config": json.dumps(a.config, sort_keys=True), "summary": json.dumps(a.summary, sort_keys=True),
        "bytes": a.nbytes, "path": str(a.path),
    } for a in artifacts]
    schema = pa.schema([("artifact", pa.string()), ("kind", pa.string()), ("created", pa.string()),
                        ("format_version", pa.int64()), ("impl_version", pa.int64()), ("determinism", pa.string()),
                        ("inputs", pa.list_(pa.string())), ("config", pa.string()), ("summary", pa.string()),
                        ("bytes", pa.int64()), ("path", pa.string())])
    return pa.Table.from_pylist(rows, schema=schema)


def connect(home: str | os.PathLike[str] | None = None) -> duckdb.DuckDBPyConnection:
    """The locked-down session with every view (see module docstring)."""
    import duckdb

    from hcrmp_data.store import Store

    store = Store(home)
    artifacts = store.list()
    con = duckdb.connect(":memory:", config={"autoinstall_known_extensions": False,
                                             "autoload_known_extensions": False, "threads": 1})
    for name, (kind, table, _) in VIEWS.items():
        if name == "runs":
            runs = _runs_table(artifacts)
            con.register("runs_arrow", runs)
            con.execute("CREATE TABLE runs AS SELECT * FROM runs_arrow")
            con.unregister("runs_arrow")
            continue
        sources = []
        for a in artifacts:
            if (kind is None or a.kind in kind) and table in a.tables:
                sources.append((a.id, [str(p) for p in a.table_paths(table)]))
        con.execute(view_sql(name, sources))
    root = str(store.root.resolve())
    con.execute(f"SET allowed_directories = [{_quote(root)}]")
    con.execute("SET enable_external_access = false")
    con.execute("SET lock_configuration = true")
    return con


def check_statement(con: Any, sql: str) -> None:
    """Refuse anything but one read statement, naming what was given."""
    try:
        statements = con.extract_statements(sql)
    except Exception as exc:  # duckdb.ParserException and friends
        raise QueryError(_one_line(exc)) from exc
    if len(statements) != 1:
        raise QueryError(f"give exactly one statement, got {len(statements)}")
    kind = statements[0].type.name
    if kind not in ALLOWED_STATEMENTS:
        raise QueryError(f"{kind} statements are refused: only SELECT/WITH/EXPLAIN/DESCRIBE/SHOW queries run")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def run_query(sql: str, home: str | os.PathLike[str] | None = None) -> QueryResult:
    """Run one read query over the store under ``home``."""
    import duckdb

    con = connect(home)
    try:
        check_statement(con, sql)
        try:
            cursor = con.execute(sql)
            columns = [d[0] for d in cursor.description or []]
            rows = cursor.fetchall()
        except duckdb.Error as exc:
            raise QueryError(_one_line(exc)) from exc
    finally:
        con.close()
    return QueryResult(columns, rows)

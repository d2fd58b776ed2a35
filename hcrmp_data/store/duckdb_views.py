"""One read-only, sandboxed DuckDB session over every artifact under a store root.

Views (each has an ``artifact`` column naming the artifact a row comes from):

    episodes, steps                       rollout and evaluation artifacts' tables
    agents, conditions                    rollout artifacts' tables
    hints                                 hints artifacts' ``hints`` table
    lookups                               every artifact's SCM ``lookups`` table (training/eval runs)
    kb                                    KB artifacts' ``passages`` table
    runs                                  one row per artifact: kind, created, versions, inputs, config, summary (JSON)

What a query can do is bounded by how the session is built, not by trusting the SQL text:

* The views and the ``runs`` table are written into a fresh database file in a private folder
  (``home/cache/query-*``, mode 0700; in the system temp folder when the home is read-only), which
  is then reopened ``read_only``: no statement can write to a database, and there is no temporary
  table to write to either.
* File access is off (``enable_external_access=false``) except for exactly the Parquet files behind
  the views (``allowed_paths``). DuckDB also lets a session reach its own database file and its
  ``temp_directory``; both lie in the private folder, which is removed when the query ends.
* No extension install or load, no persistent secrets, a memory, thread and spill-size limit, and
  ``lock_configuration``, so a query cannot undo any of it.
* Exactly one statement runs, as DuckDB itself parses it: a SELECT (also WITH, FROM, VALUES,
  DESCRIBE, SHOW, SUMMARIZE) or a plain EXPLAIN whose inner statement is a SELECT. EXPLAIN ANALYZE
  is refused because it runs the statement it explains.
* A timer interrupts the query (``con.interrupt()``) once it runs past its wall-time limit.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.paths import CACHE_DIR

if TYPE_CHECKING:
    import duckdb

    from hcrmp_data.store import Store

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

READ_STATEMENTS = ("SELECT",)  # DuckDB parses WITH, FROM, VALUES, DESCRIBE, SHOW and SUMMARIZE as SELECT
ANALYZE_WORDS = ("ANALYZE", "ANALYSE")
EXPLAIN_ANALYZE_REFUSED = ("EXPLAIN ANALYZE statements are refused: they run the statement they explain; "
                           "write EXPLAIN <query>")
DEFAULT_TIMEOUT_S = 60.0
MAX_TIMEOUT_S = 24 * 3600.0  # a day; threading.Timer cannot wait for inf
MEMORY_LIMIT = "2GB"  # DuckDB's buffers; beyond it a query spills to the private temp folder
TEMP_LIMIT = "4GB"  # most a query may spill, so it cannot fill the disk
THREADS = 2
QUERY_DIR_PREFIX = "query-"  # private folders under home/cache, one per query, removed when it ends


class QueryError(HcrmpError):
    """A refused, failing or too slow query; the message is on one line."""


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


def _build_views(db: Path, store: Store) -> list[str]:
    """Write every view and the ``runs`` table into the database file ``db``; the Parquet files they read."""
    import duckdb

    artifacts = store.list()
    files: list[str] = []
    con = duckdb.connect(str(db), config={"autoinstall_known_extensions": False, "autoload_known_extensions": False})
    try:
        for name, (kind, table, _) in VIEWS.items():
            if name == "runs":
                con.register("runs_arrow", _runs_table(artifacts))
                con.execute("CREATE TABLE runs AS SELECT * FROM runs_arrow")
                con.unregister("runs_arrow")
                continue
            sources = [(a.id, [str(p) for p in a.table_paths(table)]) for a in artifacts
                       if (kind is None or a.kind in kind) and table in a.tables]
            files += [f for _, paths in sources for f in paths]
            con.execute(view_sql(name, sources))
    finally:
        con.close()
    return files


def _open_read_only(db: Path, files: list[str]) -> duckdb.DuckDBPyConnection:
    """Reopen ``db`` read-only, able to read only ``files``, with its limits locked."""
    import duckdb

    con = duckdb.connect(str(db), read_only=True, config={
        "autoinstall_known_extensions": False, "autoload_known_extensions": False,
        "allow_community_extensions": False, "allow_persistent_secrets": False,
        "memory_limit": MEMORY_LIMIT, "threads": THREADS, "max_temp_directory_size": TEMP_LIMIT,
        "temp_directory": str(db.parent / "tmp"),
    })
    # DuckDB accepts allowed_paths only while external access is still on, so the order matters.
    con.execute(f"SET allowed_paths = [{', '.join(_quote(f) for f in files)}]")
    con.execute("SET enable_external_access = false")
    con.execute("SET lock_configuration = true")
    return con


def _private_folder(store: Store) -> Path:
    """A fresh 0700 folder for the session's database and temp files: in the home, else the system temp."""
    parent = store.home / CACHE_DIR
    try:
        parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=QUERY_DIR_PREFIX, dir=parent))
    except OSError:  # a read-only home (e.g. a shipped store) can still be queried
        return Path(tempfile.mkdtemp(prefix="hcrmp-" + QUERY_DIR_PREFIX))


@contextmanager
def session(home: str | os.PathLike[str] | None = None) -> Iterator[duckdb.DuckDBPyConnection]:
    """The sandboxed read-only session with every view (see module docstring); its files go when it closes."""
    from hcrmp_data.store import Store

    store = Store(home)
    folder = _private_folder(store)
    try:
        db = folder / "views.duckdb"
        con = _open_read_only(db, _build_views(db, store))
        try:
            yield con
        finally:
            con.close()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _tokens(text: str) -> list[tuple[int, str]]:
    """(offset, text) of each token DuckDB's tokenizer finds, comments left out."""
    import duckdb

    found = duckdb.tokenize(text)
    ends = [offset for offset, _ in found[1:]] + [len(text)]
    return [(start, text[start:end].strip()) for (start, kind), end in zip(found, ends, strict=True)
            if kind != duckdb.token_type.comment]


def _explained_kind(con: Any, text: str) -> str:
    """The kind of the statement an EXPLAIN explains, parsed by DuckDB from the text after EXPLAIN."""
    import duckdb

    after = _tokens(text)[1:]
    if after and after[0][1].upper() in ANALYZE_WORDS:
        raise QueryError(EXPLAIN_ANALYZE_REFUSED)
    try:
        inner = con.extract_statements(text[after[0][0]:] if after else "")
    except duckdb.Error:
        inner = []
    if len(inner) != 1:  # an option list such as (FORMAT JSON) or (ANALYZE) comes before the statement
        if any(word.upper() in ANALYZE_WORDS for _, word in after):
            raise QueryError(EXPLAIN_ANALYZE_REFUSED)
        raise QueryError("EXPLAIN with options is refused: write EXPLAIN <query>")
    return inner[0].type.name


def _label(statement: Any) -> str:
    """How a refusal names a statement: DuckDB's kind, and the keyword it starts with when that differs."""
    kind = statement.type.name
    word = _tokens(statement.query)[0][1].upper()
    return kind if word == kind else f"{word} ({kind})"


def check_statement(con: Any, sql: str) -> Any:
    """The one read statement in ``sql``, as DuckDB parsed it; QueryError naming what else was given."""
    import duckdb

    try:
        statements = con.extract_statements(sql)
    except duckdb.Error as exc:
        raise QueryError(_one_line(exc)) from exc
    if len(statements) != 1:
        raise QueryError(f"give exactly one statement, got {len(statements)}")
    statement = statements[0]
    explained = statement.type.name == "EXPLAIN"
    kind = _explained_kind(con, statement.query) if explained else statement.type.name
    if kind not in READ_STATEMENTS:
        label = f"EXPLAIN {kind}" if explained else _label(statement)
        raise QueryError(f"{label} statements are refused: only SELECT (WITH, FROM, VALUES, DESCRIBE, SHOW, "
                         "SUMMARIZE) queries and EXPLAIN of them run")
    return statement


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _fetch(con: duckdb.DuckDBPyConnection, statement: Any, timeout_s: float) -> QueryResult:
    """Run ``statement`` and read its rows, interrupted once it runs past ``timeout_s`` seconds."""
    import duckdb

    timer = threading.Timer(timeout_s, con.interrupt)
    timer.daemon = True
    timer.start()
    try:
        cursor = con.execute(statement)
        columns = [d[0] for d in cursor.description or []]
        rows = cursor.fetchall()
    except duckdb.InterruptException as exc:
        raise QueryError(f"the query ran past its {timeout_s:g} s limit and was stopped; "
                         "give it more time with --timeout SECONDS") from exc
    except duckdb.Error as exc:
        raise QueryError(_one_line(exc)) from exc
    finally:
        timer.cancel()
    return QueryResult(columns, rows)


def run_query(sql: str, home: str | os.PathLike[str] | None = None, *,
              timeout_s: float = DEFAULT_TIMEOUT_S) -> QueryResult:
    """Run one read query over the store under ``home``, stopped after ``timeout_s`` seconds."""
    if not 0 < timeout_s <= MAX_TIMEOUT_S:
        raise QueryError(f"--timeout {timeout_s:g}: give a number of seconds above 0 and at most {MAX_TIMEOUT_S:g}")
    with session(home) as con:
        return _fetch(con, check_statement(con, sql), timeout_s)

"""CLI command ``query``: read-only SQL over every artifact under the root, through DuckDB."""

from __future__ import annotations

import click

from hcrmp_data.cli._common import Context, emit_json

_VIEW_HELP = """
\b
Views (each with an `artifact` column):
  episodes    one row per rollout episode (seed, outcome, SR/CR/AS/TD/TS/SV/AV)
  steps       one row per control step (ego state, observation, action, rewards)
  agents      every other agent per step (id, type, pose, size, speed, visible)
  conditions  the condition at every hint period
  hints       K sampled hints per condition (status, ASR vectors, raw/anchored weights)
  lookups     every Semantic Cache lookup of a run (outcome, weights used)
  kb          the KB passages and their weight priors
  runs        one row per artifact (kind, created, inputs, config and summary as JSON)
"""


@click.command("query", help=f"""Run one read-only SQL query (DuckDB) over every artifact under the root.

\b
What the session enforces, whatever the SQL says:
  - one statement: SELECT (also WITH, FROM, VALUES, DESCRIBE, SHOW, SUMMARIZE) or a plain
    EXPLAIN of one; EXPLAIN ANALYZE, COPY, ATTACH, INSTALL/LOAD, SET/RESET, PRAGMA, CALL,
    CREATE/INSERT/UPDATE/DELETE and every other kind are refused
  - the database is opened read-only and the only files it can read are the Parquet files
    behind the views; it writes no file but its own spill files, loads no extension and
    cannot change its settings
  - at most 2GB of memory (then up to 4GB spilled to a private folder under HOME/cache,
    removed afterwards), 2 threads, and --timeout seconds of wall time
\b
Examples:
  hcrmp-data query "SELECT scenario, avg(hallucinated::INT) AS rate FROM hints GROUP BY 1"
  hcrmp-data query "SELECT density, avg((outcome <> 'delivered')::INT) FROM lookups GROUP BY 1" --csv
  hcrmp-data query "SELECT policy, avg(SR) * 100 AS SR FROM episodes GROUP BY 1" --json
{_VIEW_HELP}""")
@click.argument("sql")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as one JSON list of objects.")
@click.option("--csv", "as_csv", is_flag=True, help="Print CSV with a header row.")
# The limits above and this default are duckdb_views' constants, written out so --help stays instant;
# tests/cli/test_query_cli.py pins them to those constants.
@click.option("--timeout", "timeout_s", type=float, default=60.0, show_default=True,
              metavar="SECONDS", help="Stop the query once it has run this long.")
@click.pass_obj
def query_cmd(ctx: Context, sql: str, as_json: bool, as_csv: bool, timeout_s: float) -> None:
    from hcrmp_data.errors import HcrmpError
    from hcrmp_data.store.duckdb_views import run_query

    if as_json and as_csv:
        raise HcrmpError("--json and --csv: choose one output format")
    result = run_query(sql, ctx.home, timeout_s=timeout_s)
    if as_json:
        emit_json([dict(zip(result.columns, (_plain(v) for v in row), strict=True)) for row in result.rows])
    elif as_csv:
        import csv
        import io

        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(result.columns)
        writer.writerows([[_plain(v) for v in row] for row in result.rows])
        click.echo(buf.getvalue(), nl=False)
    else:
        click.echo(_table(result.columns, result.rows))


def _plain(value: object) -> object:
    """JSON/CSV-friendly values: dates and decimals as text, lists kept."""
    import datetime
    import decimal

    if isinstance(value, (datetime.date, datetime.datetime, datetime.time, datetime.timedelta)):
        return str(value)
    if isinstance(value, decimal.Decimal):
        return float(value)
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _table(columns: list[str], rows: list[tuple]) -> str:
    cells = [[_cell(v) for v in row] for row in rows]
    widths = [max([len(c), *(len(r[i]) for r in cells)]) for i, c in enumerate(columns)]
    lines = [" | ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)),
             "-+-".join("-" * w for w in widths)]
    lines += [" | ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in cells]
    lines.append(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")
    return "\n".join(lines)


def _cell(value: object) -> str:
    if value is None:
        return "NULL"
    if isinstance(value, float):
        return f"{value:.6g}"
    text = str(value).replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."


def register(group: click.Group) -> None:
    """Add ``query`` to the top-level group."""
    group.add_command(query_cmd)

"""DuckDB GROUP BY over 10M step rows written by our store writer, next to one plain Parquet file.

Usage: python benchmarks/bench_duckdb.py [--rows 10000000] [--repeat 5] [--json]

Synthetic rows with numpy (no SUMO): episodes of 400 steps with the steps table's scalar columns.
Written twice from the same batches: (a) through ``writer.table_writer`` into an artifact (sorted
by episode/step, 256k-row row groups, zstd, statistics, split into 4M-row files: the layout every
``hcrmp-data query`` view reads); (b) one plain ``pyarrow.parquet`` file with pyarrow's defaults
(snappy, 1M-row row groups). Both are queried with ``read_parquet`` in a DuckDB session of their own
with the same settings, after one warm-up run; each query's median of ``--repeat`` runs is printed
with the ratio store / plain. DuckDB threads are left at their default (all cores).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

QUERIES = {
    "group_by_episode": "SELECT episode, avg(ego_speed) AS v, sum(reward) AS r FROM {t} GROUP BY episode",
    "group_by_terminal": "SELECT terminated, count(*) AS n, avg(reward_safety) AS s FROM {t} GROUP BY terminated",
    "filtered_group_by": "SELECT episode, max(ego_speed) FROM {t} WHERE episode BETWEEN 1000 AND 1099 GROUP BY 1",
}


def batches(rows: int, chunk: int = 1_000_000, steps_per_episode: int = 400):  # noqa: ANN201
    import pyarrow as pa

    g = np.random.default_rng(0)
    for start in range(0, rows, chunk):
        n = min(chunk, rows - start)
        idx = np.arange(start, start + n)
        yield pa.table({
            "episode": (idx // steps_per_episode).astype(np.int32),
            "step": (idx % steps_per_episode).astype(np.int32),
            "time": ((idx % steps_per_episode) * 0.1).astype(np.float32),
            "ego_x": g.uniform(0, 800, n).astype(np.float32),
            "ego_y": g.uniform(0, 10, n).astype(np.float32),
            "ego_speed": g.uniform(0, 25, n).astype(np.float32),
            "action_throttle": g.uniform(-1, 1, n).astype(np.float32),
            "action_steer": g.uniform(-1, 1, n).astype(np.float32),
            "reward": g.normal(0, 0.1, n).astype(np.float32),
            "reward_safety": g.normal(0, 0.05, n).astype(np.float32),
            "reward_efficiency": g.normal(0.05, 0.02, n).astype(np.float32),
            "reward_comfort": g.normal(-0.01, 0.01, n).astype(np.float32),
            "terminated": (idx % steps_per_episode) == steps_per_episode - 1,
        })


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=10_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--home", default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    import duckdb
    import pyarrow.parquet as pq

    from hcrmp_data.store import ArtifactSpec, Store

    home = Path(args.home or tempfile.mkdtemp(prefix="hcrmp-duckdb-"))
    first = next(batches(1000))
    spec = ArtifactSpec(kind="benchsteps", format_version=1, impl_version=1, config={"rows": args.rows})

    def fill(writer) -> None:  # noqa: ANN001
        with writer.table_writer("steps", first.schema,
                                 sort_by=[("episode", "ascending"), ("step", "ascending")]) as out:
            for batch in batches(args.rows):
                out.write(batch)

    t0 = time.perf_counter()
    artifact, _ = Store(home).build(spec, fill)
    write_store_s = time.perf_counter() - t0
    plain = home / "plain.parquet"
    t0 = time.perf_counter()
    with pq.ParquetWriter(plain, first.schema) as w:
        for batch in batches(args.rows):
            w.write_table(batch)
    write_plain_s = time.perf_counter() - t0

    store_con, plain_con = duckdb.connect(), duckdb.connect()  # same settings for both layouts
    files = ", ".join(f"'{p}'" for p in artifact.table_paths("steps"))
    results = {}
    for name, sql in QUERIES.items():
        timings = {}
        for label, con, table in (("store", store_con, f"read_parquet([{files}])"),
                                  ("plain", plain_con, f"read_parquet('{plain}')")):
            con.execute(sql.format(t=table)).fetchall()  # warm-up: OS cache and Parquet metadata
            runs = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                con.execute(sql.format(t=table)).fetchall()
                runs.append(time.perf_counter() - t)
            timings[label] = float(np.median(runs) * 1000)
        results[name] = {"store_ms": round(timings["store"], 1), "plain_ms": round(timings["plain"], 1),
                         "ratio": round(timings["store"] / timings["plain"], 2)}
    store_con.close()
    plain_con.close()
    sizes = {"store_files": len(artifact.table_paths("steps")),
             "store_bytes": sum(p.stat().st_size for p in artifact.table_paths("steps")),
             "plain_bytes": plain.stat().st_size,
             "store_row_groups": sum(pq.ParquetFile(p).num_row_groups for p in artifact.table_paths("steps")),
             "plain_row_groups": pq.ParquetFile(plain).num_row_groups}
    out = {"rows": args.rows, "write_store_s": round(write_store_s, 1), "write_plain_s": round(write_plain_s, 1),
           **sizes, "queries": results}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{args.rows} rows; store: {sizes['store_files']} files, {sizes['store_row_groups']} row groups, "
          f"{sizes['store_bytes'] / 1e6:.0f} MB (write {write_store_s:.1f} s); plain: 1 file, "
          f"{sizes['plain_row_groups']} row groups, {sizes['plain_bytes'] / 1e6:.0f} MB (write {write_plain_s:.1f} s)")
    print("| query | store ms | plain ms | ratio |\n|---|---|---|---|")
    for name, r in results.items():
        print(f"| {name} | {r['store_ms']} | {r['plain_ms']} | {r['ratio']} |")


if __name__ == "__main__":
    main()

"""``gen-hints`` and ``bench scm``/``bench hints`` through the real CLI (no SUMO: synthetic rollouts)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
from click.testing import CliRunner

from hcrmp_data.cli import cli


def _rollout(home, n: int = 12, seed: int = 0) -> str:  # noqa: ANN001
    import hcrmp_data.rollout.schemas as rs
    from hcrmp_data.hints.conditions import FIELDS, Condition, table_columns
    from hcrmp_data.hints.prompts import TEMPLATE_VERSION
    from hcrmp_data.store import ArtifactSpec, Store

    g = np.random.default_rng(seed)
    conds = [Condition(tuple(int(g.integers(size)) for _, size in FIELDS)) for _ in range(n)]
    table = pa.table({
        "episode": pa.array([0] * n, pa.int32()), "step": pa.array(range(0, 10 * n, 10), pa.int32()),
        "time": pa.array(np.arange(n, dtype=np.float32)), "condition_key": pa.array([c.key for c in conds], pa.int64()),
        "prompt_hash": [c.prompt_hash(TEMPLATE_VERSION) for c in conds],
        "condition_json": [c.canonical_json() for c in conds],
        **{k: pa.array(v, pa.int8()) for k, v in table_columns(conds).items()},
    }, schema=rs.arrow_schema(rs.CONDITIONS))
    spec = ArtifactSpec(kind="rollout", format_version=1, impl_version=1, config={"synthetic": seed})
    return Store(home).build(spec, lambda w: w.write_table("conditions", table))[0].id


def test_gen_hints_json(tmp_path) -> None:  # noqa: ANN001
    from hcrmp_data.kb.build import build_kb

    kb = build_kb(tmp_path, embedder="hash").artifact.id
    rid = _rollout(tmp_path)
    args = ["--home", str(tmp_path), "gen-hints", "--conditions", rid, "--kb", kb, "--samples", "3", "--json"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["artifact"].startswith("hints-") and doc["created"]
    assert doc["summary"]["rows"] == 3 * doc["summary"]["conditions"]
    assert set(doc["summary"]) >= {"status_counts", "hallucination_rate", "latency_ms", "late_share"}
    again = json.loads(CliRunner().invoke(cli, args).stdout)
    assert again["artifact"] == doc["artifact"] and not again["created"]
    ablation = json.loads(CliRunner().invoke(cli, [*args[:-1], "--no-retrieval", "--json"]).stdout)
    assert ablation["artifact"] != doc["artifact"] and ablation["summary"]["retrieval"] is False


def test_gen_hints_needs_conditions(tmp_path) -> None:  # noqa: ANN001
    import pytest

    from hcrmp_data.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--home", str(tmp_path), "gen-hints", "--no-retrieval"])
    assert exc.value.code == 1


def test_bench_scm_shape_small() -> None:
    from hcrmp_data.hints.bench import bench_scm

    out = bench_scm(sizes=(500, 5000), queries=200, brute_queries=50)
    assert list(out) == ["500", "5000"]
    for row in out.values():
        assert row["p50_us"] > 0 and row["p99_us"] >= row["p50_us"] and row["bruteforce_p99_us"] > 0
        assert row["recall"] > 0.9


def test_bench_group_has_scm_and_hints() -> None:
    result = CliRunner().invoke(cli, ["bench", "--help"])
    assert result.exit_code == 0 and "scm" in result.output and "hints" in result.output
    scm_help = CliRunner().invoke(cli, ["bench", "scm", "--help"])
    assert "bruteforce_p99_us" in scm_help.output

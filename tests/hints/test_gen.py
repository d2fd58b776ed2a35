"""gen-hints: rows per (condition, sample), retrieval and its ablation, determinism, top-up lineage."""

from __future__ import annotations

import json

import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.hints.cache import SemanticCache
from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.hints.gen import gen_hints
from hcrmp_data.store import ArtifactSpec, Store

from .conftest import random_conditions, write_rollout


def test_hints_table_holds_k_samples_with_provenance(tmp_path, kb_id, rollout_factory) -> None:  # noqa: ANN001
    conds = random_conditions(30, seed=1)
    rid = rollout_factory(conds)
    result = gen_hints(tmp_path, HintsConfig(samples=4), conditions=[rid], kb=kb_id)
    table = result.artifact.table("hints")
    distinct = {c.key for c in conds}
    assert table.num_rows == 4 * len(distinct)
    rows = table.to_pylist()
    row = rows[0]
    assert row["backend"] == "surrogate" and row["kb_id"] == kb_id and len(row["kb_ids"]) == 3
    assert row["template_version"] == "hcrmp-prompt/1" and row["temperature"] == 0.7
    assert "Relevant traffic rules" in row["prompt"] and row["kb_ids"][0] in row["prompt"]
    assert all(r["status"] == "ok" and r["parsed"] for r in rows)
    for r in rows:
        assert abs(r["safety"] + r["efficiency"] + r["comfort"] - 1.0) < 1e-6
        assert abs(r["raw_safety"] + r["raw_efficiency"] + r["raw_comfort"] - 1.0) < 1e-6
        assert len(r["scenario_vec"]) == 4 and len(r["object_vec"]) == 9
    s = result.summary
    assert s["rows"] == table.num_rows and s["status_counts"] == {"ok": table.num_rows}
    assert 0.25 < s["hallucination_rate"] < 0.6
    assert set(result.artifact.inputs) == {rid, kb_id}
    # anchoring changed some weights, recorded next to the raw ones
    assert any(abs(r["safety"] - r["raw_safety"]) > 1e-6 for r in rows)


def test_same_inputs_same_id_and_content(tmp_path, kb_id) -> None:  # noqa: ANN001
    conds = random_conditions(12, seed=2)
    a = gen_hints(tmp_path, HintsConfig(), conditions=[write_rollout(tmp_path, conds)], kb=kb_id)
    again = gen_hints(tmp_path, HintsConfig(), conditions=[write_rollout(tmp_path, conds)], kb=kb_id)
    assert again.artifact.id == a.artifact.id and not again.created
    other = tmp_path / "other"
    from hcrmp_data.kb.build import build_kb

    kb2 = build_kb(other, embedder="hash").artifact.id
    b = gen_hints(other, HintsConfig(), conditions=[write_rollout(other, conds)], kb=kb2)
    assert b.artifact.id == a.artifact.id and b.created
    assert b.artifact.manifest["content_hash"] == a.artifact.manifest["content_hash"]


def test_no_retrieval_builds_prompts_without_passages(tmp_path, rollout_factory) -> None:  # noqa: ANN001
    rid = rollout_factory(random_conditions(8, seed=3))
    result = gen_hints(tmp_path, HintsConfig(retrieval=False), conditions=[rid])
    rows = result.artifact.table("hints").to_pylist()
    assert result.artifact.inputs == (rid,)
    for r in rows:
        assert r["kb_id"] is None and r["kb_ids"] == [] and "Relevant traffic rules" not in r["prompt"]
        assert (r["safety"], r["efficiency"], r["comfort"]) == (r["raw_safety"], r["raw_efficiency"], r["raw_comfort"])


def test_top_up_fills_misses_into_a_new_version(tmp_path, kb_id) -> None:  # noqa: ANN001
    train = random_conditions(10, seed=4)
    first = gen_hints(tmp_path, HintsConfig(), conditions=[write_rollout(tmp_path, train, "train")], kb=kb_id)
    evaluation = random_conditions(10, seed=5)
    cache = SemanticCache(first.artifact.id, run_seed=0, home=tmp_path)
    for i, cond in enumerate(evaluation):
        cache.lookup(cond, 0, 10 * i)
    misses = cache.misses_table()
    assert misses.num_rows == len({c.key for c in evaluation} - {c.key for c in train})
    run_spec = ArtifactSpec(kind="eval", format_version=1, impl_version=1, config={"test": 1},
                            inputs=(first.artifact.id,))
    run, _ = Store(tmp_path).build(run_spec, cache.write_tables)
    assert run.summary["scm"]["misses"] == misses.num_rows

    second = gen_hints(tmp_path, HintsConfig(), top_up=run.id, kb=kb_id)
    assert second.artifact.id != first.artifact.id
    assert second.artifact.inputs[:2] == (first.artifact.id, run.id)
    assert second.summary["topped_up_from"] == first.artifact.id
    assert second.summary["new_conditions"] == misses.num_rows
    old = first.artifact.table("hints")
    new = second.artifact.table("hints")
    assert new.num_rows == old.num_rows + 4 * misses.num_rows
    replay = SemanticCache(second.artifact.id, run_seed=0, home=tmp_path)
    for i, cond in enumerate(evaluation):
        replay.lookup(cond, 0, 10 * i)
    assert replay.shares()["coverage"] == 1.0
    lineage = Store(tmp_path).lineage(second.artifact)
    assert first.artifact.id in json.dumps(lineage)


def test_top_up_pools_the_misses_of_several_runs(tmp_path, kb_id) -> None:  # noqa: ANN001
    first = gen_hints(tmp_path, HintsConfig(), conditions=[write_rollout(tmp_path, random_conditions(6, seed=4),
                                                                         "train")], kb=kb_id)
    runs, missed = [], set()
    for n, seed in enumerate((5, 6)):
        cache = SemanticCache(first.artifact.id, run_seed=0, home=tmp_path)
        for i, cond in enumerate(random_conditions(6, seed=seed)):
            cache.lookup(cond, 0, 10 * i)
        missed |= set(cache.misses_table().column("prompt_hash").to_pylist())
        spec = ArtifactSpec(kind="eval", format_version=1, impl_version=1, config={"run": n},
                            inputs=(first.artifact.id,))
        runs.append(Store(tmp_path).build(spec, cache.write_tables)[0].id)
    pooled = gen_hints(tmp_path, HintsConfig(), top_up=runs, kb=kb_id)
    assert pooled.artifact.inputs[:3] == (first.artifact.id, *runs)
    assert pooled.summary["new_conditions"] == len(missed) > 0
    other = gen_hints(tmp_path, HintsConfig(retrieval=False), conditions=[write_rollout(
        tmp_path, random_conditions(3, seed=7), "other")])
    spec = ArtifactSpec(kind="eval", format_version=1, impl_version=1, config={"run": "other"},
                        inputs=(other.artifact.id,))
    cache = SemanticCache(other.artifact.id, run_seed=0, home=tmp_path)
    foreign = Store(tmp_path).build(spec, cache.write_tables)[0].id
    with pytest.raises(HcrmpError, match="different hints"):
        gen_hints(tmp_path, HintsConfig(), top_up=[runs[0], foreign], kb=kb_id)


def test_errors_name_the_fix(tmp_path, rollout_factory) -> None:  # noqa: ANN001
    with pytest.raises(HcrmpError, match="--conditions"):
        gen_hints(tmp_path, HintsConfig(retrieval=False))
    rid = rollout_factory(random_conditions(2))
    with pytest.raises(HcrmpError, match="misses"):
        gen_hints(tmp_path, HintsConfig(retrieval=False), top_up=rid)

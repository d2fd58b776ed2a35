"""The SCM replay contract: per-request draws, a causal bank, other-entry fallbacks, logged outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from hcrmp_data.hints.bank import BankConfig, NearestBank
from hcrmp_data.hints.cache import OUTCOMES, CacheConfig, SemanticCache
from hcrmp_data.hints.conditions import VECTOR_DIM, Condition, condition_vector, condition_vectors
from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.hints.gen import gen_hints

from .conftest import random_conditions


@pytest.fixture
def hints(tmp_path, rollout_factory):  # noqa: ANN001, ANN201
    conds = random_conditions(40, seed=7)
    rid = rollout_factory(conds)
    artifact = gen_hints(tmp_path, HintsConfig(retrieval=False), conditions=[rid]).artifact
    return artifact, conds


def _replay(artifact, conds, seed, **kwargs):  # noqa: ANN001, ANN003, ANN202
    cache = SemanticCache(artifact, run_seed=seed, **kwargs)
    out = [cache.lookup(c, episode=i // 20, step=10 * (i % 20)) for i, c in enumerate(conds * 3)]
    return cache, out


def test_same_seed_same_lookups_other_seed_differs(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    a, _ = _replay(artifact, conds, 1)
    b, _ = _replay(artifact, conds, 1)
    c, _ = _replay(artifact, conds, 2)
    assert a.lookups_table().equals(b.lookups_table())
    assert not a.lookups_table().equals(c.lookups_table())


def test_samples_and_lateness_are_drawn_per_request(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache = SemanticCache(artifact, run_seed=0)
    cond = conds[0]
    for step in range(0, 2000, 10):
        cache.lookup(cond, 0, step)
    log = cache.lookups_table().to_pydict()
    assert set(log["sample"]) == {0, 1, 2, 3}
    late = [lat > 1000.0 for lat in log["latency_ms"]]
    assert any(late) and not all(late)  # the same condition is sometimes late, sometimes not
    for is_late, outcome in zip(late, log["outcome"], strict=True):
        # alone in the bank, a late request finds no other entry: the fixed default
        assert outcome == ("bank_empty->default" if is_late else "delivered")


def test_bank_is_causal_and_fallback_is_another_entry(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache, results = _replay(artifact, conds, 3)
    log = cache.lookups_table().to_pylist()
    rows = {(r["prompt_hash"], r["sample"]): r for r in artifact.table("hints").to_pylist()}
    delivered_so_far = 0
    assert log[0]["bank_size"] == (1 if log[0]["outcome"] == "delivered" else 0)
    for entry, hint in zip(log, results, strict=True):
        assert entry["outcome"] in OUTCOMES and hint.outcome == entry["outcome"]
        if entry["outcome"] == "delivered":
            delivered_so_far += 1
            assert hint.source_prompt_hash == entry["prompt_hash"] and hint.distance == 0.0
        elif entry["outcome"] == "bank_empty->default":
            assert hint.source_prompt_hash is None
            assert hint.weights.tolist() == [0.5, 0.3, 0.2]
        else:  # a fallback: never the request's own condition, and the full hint of the source
            assert hint.source_prompt_hash != entry["prompt_hash"]
            src = rows[(hint.source_prompt_hash, hint.source_sample)]
            assert hint.scenario_vec.tolist() == pytest.approx(src["scenario_vec"])
            assert hint.object_vec.tolist() == pytest.approx(src["object_vec"])
            assert hint.weights.tolist() == pytest.approx([src["safety"], src["efficiency"], src["comfort"]])
        assert entry["bank_size"] <= delivered_so_far  # only what was received in time is in the bank
    shares = cache.shares()
    assert sum(shares[o] for o in OUTCOMES) == pytest.approx(1.0)
    assert shares["coverage"] == 1.0


def test_first_late_request_gets_the_default_and_history_preseeds(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    always_late = CacheConfig(window_ms=1e-6)
    cache, results = _replay(artifact, conds[:3], 0, config=always_late)
    assert {h.outcome for h in results} == {"bank_empty->default"}
    seeded = SemanticCache(artifact, run_seed=0, config=always_late, history=artifact)
    assert len(seeded.bank) == len({c.key for c in conds})
    hint = seeded.lookup(conds[0], 0, 0)
    assert hint.outcome == "late->fallback" and hint.source_prompt_hash != conds[0].prompt_hash("hcrmp-prompt/1")


def test_a_miss_on_an_empty_bank_is_still_a_miss(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache = SemanticCache(artifact, run_seed=0)
    unknown = random_conditions(3, seed=98)
    assert {cache.lookup(c, 0, 10 * i).outcome for i, c in enumerate(unknown)} == {"miss->default"}
    assert cache.misses_table().num_rows == len({c.key for c in unknown})  # what gen-hints --top-up reads
    assert cache.shares()["coverage"] == 0.0
    from hcrmp_data.rl.train_stage import misses_table

    assert misses_table(cache.lookups_table()).column("prompt_hash").to_pylist() == \
        cache.misses_table().column("prompt_hash").to_pylist()


def test_preseed_starts_the_bank_with_the_replayed_hints(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache = SemanticCache(artifact, run_seed=0, config=CacheConfig(preseed=True))
    assert len(cache.bank) == len({c.key for c in conds}) and cache.history_id == artifact.id
    hint = cache.lookup(random_conditions(1, seed=97)[0], 0, 0)
    assert hint.outcome == "miss->fallback" and hint.source_prompt_hash is not None


def test_misses_are_counted_and_fall_back(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache = SemanticCache(artifact, run_seed=0, history=artifact)
    unknown = random_conditions(5, seed=99)
    for i, c in enumerate(unknown + unknown[:2]):
        hint = cache.lookup(c, 1, 10 * i)
        assert hint.outcome == "miss->fallback" and hint.source_prompt_hash is not None
    misses = cache.misses_table().to_pylist()
    assert len(misses) == 5 and sum(m["count"] for m in misses) == 7
    assert Condition.from_json(misses[0]["condition_json"]).key == misses[0]["condition_key"]
    assert cache.shares()["coverage"] == 0.0


def test_same_condition_entry_can_be_allowed(hints) -> None:  # noqa: ANN001
    artifact, conds = hints
    cache = SemanticCache(artifact, run_seed=0, history=artifact,
                          config=CacheConfig(window_ms=1e-6, exclude_same_condition=False))
    assert cache.lookup(conds[0], 0, 0).distance == 0.0


def test_bank_hnsw_agrees_with_brute_force_and_is_deterministic() -> None:
    conds = random_conditions(3000, seed=5)
    vecs = condition_vectors(conds)
    queries = random_conditions(200, seed=6)
    banks = []
    for _ in range(2):
        bank = NearestBank(VECTOR_DIM, BankConfig(exact_below=300))
        for key, (c, v) in enumerate(zip(conds, vecs, strict=True)):
            bank.add(key, v, c["scenario"])
        banks.append(bank)
    assert all(p.hnsw is not None for p in banks[0]._parts.values())
    answers = [[b.nearest(condition_vector(q), q["scenario"]) for q in queries] for b in banks]
    assert answers[0] == answers[1]
    agree = np.mean([abs(d - banks[0].brute_force(condition_vector(q))[1]) < 1e-6
                     for q, (_, d) in zip(queries, answers[0], strict=True)])
    assert agree > 0.95
    pos, _ = banks[0].nearest(vecs[5], conds[5]["scenario"], exclude=5)
    assert pos != 5
    assert banks[0].add(5, vecs[5], conds[5]["scenario"]) == 5 and len(banks[0]) == 3000


def test_scenario_partition_is_exact() -> None:
    """Same-scenario conditions are always nearer than other-scenario ones, so partitioning loses nothing."""
    from hcrmp_data.hints.conditions import FIELDS

    lo = Condition(tuple([0] + [0] * (len(FIELDS) - 1)))
    hi = Condition(tuple([0] + [n - 1 for _, n in FIELDS[1:]]))
    other = Condition(tuple([1, *lo.bins[1:]]))
    within_max = np.linalg.norm(condition_vector(lo) - condition_vector(hi))
    across_min = np.linalg.norm(condition_vector(lo) - condition_vector(other))
    assert within_max < across_min
    bank = NearestBank(VECTOR_DIM)
    bank.add(hi.key, condition_vector(hi), 0)
    bank.add(other.key, condition_vector(other), 1)
    assert bank.nearest(condition_vector(lo), 0) == bank.brute_force(condition_vector(lo))
    assert bank.nearest(condition_vector(lo), 2)[0] >= 0  # an empty partition searches the others

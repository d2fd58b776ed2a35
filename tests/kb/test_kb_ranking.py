"""The fused ranking (hcrmp_data.kb.ranking): formula, determinism, ties, clusters, and what KBs record."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import hcrmp_data.kb.build as build
from hcrmp_data.kb.build import INDEX_FILE, build_kb, embed_passages, normalise_query, passage_document
from hcrmp_data.kb.corpus import load_corpus
from hcrmp_data.kb.embedders import HashEmbedder, make_embedder
from hcrmp_data.kb.index import build_flat_index
from hcrmp_data.kb.lexical import Bm25
from hcrmp_data.kb.ranking import (
    DENSE,
    FUSED,
    FusedRanker,
    RankingConfig,
    cluster_adjacency,
    ranking_for,
    zscore,
)
from hcrmp_data.kb.retrieval import KnowledgeBase
from hcrmp_data.kb.thesaurus import GLOSSES_REVISION, gloss_query

QUERIES = [
    "a child runs out between parked cars",
    "joining the motorway from a slip road",
    "keep a two second gap",
    "Scenario: three-lane road where a stopped vehicle may block the ego lane; brake or swerve. 80 km/h limit",
]


def _unit(rows: list[list[float]]) -> np.ndarray:
    m = np.asarray(rows, dtype=np.float32)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def test_config_round_trip_and_defaults() -> None:
    assert DENSE.dense and DENSE.to_config() == {"name": "dense"}
    assert RankingConfig.from_config(None) is DENSE and RankingConfig.from_config({"name": "dense"}) is DENSE
    fused = FUSED.to_config()
    assert fused["name"] == "fused" and fused["lexical_weight"] == 0.3 and fused["lexical"].startswith("bm25")
    assert RankingConfig.from_config(fused) == FUSED
    custom = RankingConfig(lexical_weight=0.2, cluster_weight=0.5, text_weight=0.25)
    assert RankingConfig.from_config(custom.to_config()) == custom
    assert not RankingConfig(text_weight=0.5).to_config() == {"name": "dense"}  # pooled vectors are recorded
    assert ranking_for("minilm") == FUSED
    assert all(ranking_for(name) == DENSE for name in ("minilm-dense", "hash", "openai", "hybrid"))
    assert FUSED.query_expansion == GLOSSES_REVISION and fused["query_expansion"] == GLOSSES_REVISION
    impl2 = {k: v for k, v in fused.items() if k != "query_expansion"}  # what KBs before impl 3 recorded
    assert RankingConfig.from_config(impl2) == RankingConfig(lexical_weight=0.3)
    with pytest.raises(ValueError, match="query_expansion='glosses-v0'"):
        RankingConfig(query_expansion="glosses-v0")
    with pytest.raises(ValueError, match="lexical_weight"):
        RankingConfig(lexical_weight=1.0)
    with pytest.raises(ValueError, match="must be >= 0"):
        RankingConfig(cluster_weight=-0.1)


def test_zscore_and_constant_rows() -> None:
    got = zscore(np.array([[1.0, 2.0, 3.0], [5.0, 5.0, 5.0]]))
    assert got[0] == pytest.approx([-1.224745, 0.0, 1.224745], abs=1e-6)
    assert not got[1].any()


def test_fused_scores_follow_the_formula() -> None:
    docs = ["keep a safe gap behind the lorry", "check mirrors before overtaking", "zip merge where a lane ends"]
    vectors = _unit([[1, 0, 0], [0.6, 0.8, 0], [0, 0.6, 0.8]])
    ranker = FusedRanker(vectors, docs, [["a"], ["b"], ["c"]], RankingConfig(lexical_weight=0.4))
    queries = _unit([[0.8, 0.6, 0], [0, 0, 1]])
    texts = ["lorry gap", "overtaking mirrors"]
    dense = queries.astype(np.float64) @ vectors.astype(np.float64).T
    want = 0.6 * zscore(dense) + 0.4 * zscore(Bm25(docs).scores(texts))
    assert ranker.scores(queries, texts) == pytest.approx(want, abs=1e-12)
    ranked = ranker.rank(queries, texts, k=2)
    assert [r.positions for r in ranked] == [tuple(np.argsort(-want[i])[:2]) for i in range(2)]


def test_bm25_reads_the_glossed_query_and_the_dense_half_does_not(corpus_dir: Callable[..., Path]) -> None:
    corpus = load_corpus(corpus_dir())
    embedder = HashEmbedder()
    vectors = embed_passages(embedder, corpus.passages)
    docs = [passage_document(p) for p in corpus.passages]
    tags = [p.tags for p in corpus.passages]
    texts = [normalise_query(q) for q in QUERIES + ["Traffic density high. Visible agents: front critical."]]
    qv = embedder.embed(texts)
    glossed = FusedRanker(vectors, docs, tags, RankingConfig(lexical_weight=0.3, query_expansion=GLOSSES_REVISION))
    plain = FusedRanker(vectors, docs, tags, RankingConfig(lexical_weight=0.3))
    assert glossed.lexical_queries(texts) == [gloss_query(t) for t in texts] and plain.lexical_queries(texts) == texts
    dense = np.asarray(qv, dtype=np.float64) @ np.asarray(vectors, dtype=np.float64).T
    want = 0.7 * zscore(dense) + 0.3 * zscore(Bm25(docs).scores([gloss_query(t) for t in texts]))
    assert glossed.scores(qv, texts) == pytest.approx(want, abs=1e-12)
    assert glossed.scores(qv, texts)[-1].tobytes() != plain.scores(qv, texts)[-1].tobytes()


def test_passage_document_appends_questions(corpus_dir: Callable[..., Path]) -> None:
    from tests.kb.conftest import make_passage

    record = make_passage(1, situation="Following a car.", questions=["How far back?", "Is two seconds enough?"])
    passage = load_corpus(corpus_dir([record])).passages[0]
    assert passage_document(passage) == (
        f"Following a car. {passage.text} Topics: following distance. Questions: How far back? Is two seconds enough?"
    )
    assert passage_document(load_corpus(corpus_dir([make_passage(1)])).passages[0]).endswith("following distance.")


def test_questions_travel_through_the_artifact(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    from tests.kb.conftest import tiny_records

    records = tiny_records()
    records[0] = {**records[0], "questions": ["What gap do I keep on a fast road?"]}
    built = build_kb(tmp_path / "h", corpus=str(corpus_dir(records)), embedder="hash").artifact
    assert built.impl_version == build.IMPL_VERSION == 3
    kb = KnowledgeBase.open(built.id, tmp_path / "h")
    assert kb.passages[0].questions == ("What gap do I keep on a fast road?",) and kb.passages[1].questions == ()
    assert kb.search("What gap do I keep on a fast road?", k=1).hits[0].to_dict()["questions"] == list(
        kb.passages[0].questions
    )


def test_clusters_pull_neighbours_up() -> None:
    vectors = _unit([[1, 0], [0.9, 0.436], [0, 1]])  # 0 and 1 are close (cos 0.9), 2 is far
    adjacency = cluster_adjacency(vectors, [["x"], ["y"], ["x", "z"]], RankingConfig(cluster_tag_jaccard=0.5))
    assert adjacency.tolist() == [[True, True, True], [True, True, False], [True, False, True]]
    config = RankingConfig(lexical_weight=0.0, cluster_weight=1.0, cluster_cosine=0.85, cluster_tag_jaccard=0.5)
    ranker = FusedRanker(vectors, ["a", "b", "c"], [["x"], ["y"], ["x", "z"]], config)
    query = _unit([[1, 0]])
    base = (query.astype(np.float64) @ vectors.astype(np.float64).T)[0]
    got = ranker.scores(query, ["q"])[0]
    assert got == pytest.approx([base[0] * 2, base[1] + base[0], base[2] + base[0]], abs=1e-12)


def test_ties_are_broken_by_position() -> None:
    vectors = _unit([[1, 0], [1, 0], [0, 1], [1, 0]])
    ranker = FusedRanker(vectors, ["same words", "same words", "other", "same words"], [[], [], [], []], FUSED)
    (ranked,) = ranker.rank(_unit([[1, 0]]), ["same words"], k=4)
    assert ranked.positions == (0, 1, 3, 2)
    assert ranked.scores[0] == ranked.scores[1] == ranked.scores[2]


def test_fusion_is_deterministic_alone_in_a_batch_and_across_instances(corpus_dir: Callable[..., Path]) -> None:
    corpus = load_corpus(corpus_dir())
    embedder = HashEmbedder()
    vectors = embed_passages(embedder, corpus.passages)
    docs = [passage_document(p) for p in corpus.passages]
    tags = [p.tags for p in corpus.passages]
    texts = [normalise_query(q) for q in QUERIES]
    qv = embedder.embed(texts)
    config = RankingConfig(lexical_weight=0.3, cluster_weight=0.5)
    a, b = FusedRanker(vectors, docs, tags, config), FusedRanker(vectors.copy(), docs, tags, config)
    batch = a.scores(qv, texts)
    assert b.scores(qv, texts).tobytes() == batch.tobytes()
    for i in range(len(texts)):
        assert a.scores(qv[i : i + 1], texts[i : i + 1]).tobytes() == batch[i : i + 1].tobytes()
    assert a.rank(qv, texts, 3) == b.rank(qv, texts, 3)


def test_text_pooling_vectors(corpus_dir: Callable[..., Path], monkeypatch: pytest.MonkeyPatch) -> None:
    corpus = load_corpus(corpus_dir())
    embedder = HashEmbedder()
    plain = embed_passages(embedder, corpus.passages)
    monkeypatch.setattr(build, "ranking_for", lambda name: RankingConfig(text_weight=0.5))
    pooled = embed_passages(embedder, corpus.passages)
    want = plain + np.float32(0.5) * embedder.embed([p.text for p in corpus.passages])
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    assert pooled == pytest.approx(want, abs=1e-6)
    assert np.linalg.norm(pooled, axis=1) == pytest.approx(1.0, abs=1e-6)


def test_query_normaliser_drops_speed_figures() -> None:
    assert normalise_query("80 km/h limit; ego slow") == "limit; ego slow"
    assert normalise_query("urban limit (50 km/h); ego_speed_bin=3") == "urban limit ; ego speed bin 3"
    assert normalise_query("doing 60 mph, 25 m ahead, 8 m/s slower") == "doing , 25 m ahead, 8 m/s slower"


def test_hash_kbs_rank_dense_exactly_as_before(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    artifact = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    assert artifact.config["ranking"] == {"name": "dense"} and artifact.config["query"] == build.QUERY_NORMALISER
    kb = KnowledgeBase.open(artifact.id, tmp_path / "h")
    assert kb.ranking == DENSE
    hits = kb.search(QUERIES[0], k=3).hits
    assert all(h.cosine == h.score for h in hits)


def test_minilm_kb_is_fused_and_minilm_dense_is_not(
    corpus_dir: Callable[..., Path], tmp_path: Path, minilm: object
) -> None:
    root = str(corpus_dir())
    fused = build_kb(tmp_path / "h", corpus=root, embedder="minilm").artifact
    dense = build_kb(tmp_path / "h", corpus=root, embedder="minilm-dense").artifact
    assert fused.config["ranking"] == FUSED.to_config() and dense.config["ranking"] == {"name": "dense"}
    assert fused.id != dense.id
    assert fused.file(INDEX_FILE).read_bytes() == dense.file(INDEX_FILE).read_bytes()  # same vectors
    kb = KnowledgeBase.open(fused.id, tmp_path / "h", embedder="minilm")
    assert kb.ranking == FUSED
    again = KnowledgeBase.open(fused.id, tmp_path / "h", embedder="minilm")
    first = kb.search_batch(QUERIES, k=3)
    assert [(r.ids, r.scores) for r in first] == [(r.ids, r.scores) for r in again.search_batch(QUERIES, k=3)]
    assert [kb.search(q, k=3).ids for q in QUERIES] == [r.ids for r in first]
    hit = first[0].hits[0]
    assert hit.cosine is not None and -1.0 <= hit.cosine <= 1.0 and hit.to_dict()["cosine"] == round(hit.cosine, 6)
    assert all(r.scores == sorted(r.scores, reverse=True) for r in first)
    plain = KnowledgeBase.open(dense.id, tmp_path / "h", embedder="minilm-dense")
    assert plain.ranking == DENSE
    in_memory = KnowledgeBase.from_corpus(load_corpus(root), make_embedder("minilm-dense"))
    assert [r.ids for r in plain.search_batch(QUERIES)] == [r.ids for r in in_memory.search_batch(QUERIES)]


def test_flat_index_vectors_read_back(corpus_dir: Callable[..., Path]) -> None:
    corpus = load_corpus(corpus_dir())
    vectors = embed_passages(HashEmbedder(), corpus.passages)
    kb = KnowledgeBase(corpus.passages, build_flat_index(vectors), HashEmbedder())
    assert kb.vectors.tobytes() == vectors.tobytes()

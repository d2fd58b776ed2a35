"""Retrieval speed of the KB: queries/s for batches and single-query latency (printed, not a test).

    HF_HUB_OFFLINE=1 python benchmarks/bench_kb.py [--embedder minilm] [--repeats 5] [--json]

Builds the shipped corpus into a temporary home, then times ``KnowledgeBase.search_batch`` end to end
(embedding + FAISS or the fused ranking + assembling results) and, separately, the FAISS search alone
against a NumPy brute-force baseline measured in the same run, and for a fused KB (``minilm``) the
fused ranking stage alone (cosine + BM25 + z-scores + sort). Torch and FAISS run on one thread.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


def _queries(n: int) -> list[str]:
    from hcrmp_data.kb.evaluate import load_queries

    base = [q.text for q in load_queries(REPO / "kb" / "eval" / "queries.jsonl")]
    return [f"{base[i % len(base)]} (variant {i // len(base)})" for i in range(n)]


def _best(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def run(embedder: str, repeats: int) -> dict:
    import numpy as np

    from hcrmp_data.kb.build import build_kb, normalise_query
    from hcrmp_data.kb.index import search
    from hcrmp_data.kb.retrieval import KnowledgeBase

    with tempfile.TemporaryDirectory() as home:
        start = time.perf_counter()
        result = build_kb(home, corpus=str(REPO / "kb"), embedder=embedder)
        build_s = time.perf_counter() - start
        kb = KnowledgeBase.open(result.artifact.id, home)
        kb.search_batch(_queries(4), k=3)  # warm-up (model load happens here for minilm)

        batches = {}
        for size in (1, 8, 32, 128, 512):
            qs = _queries(size)
            seconds = _best(lambda qs=qs: kb.search_batch(qs, k=3), repeats)
            batches[size] = {"seconds": seconds, "queries_per_s": size / seconds}

        singles = _queries(64)
        latencies = []
        for q in singles:
            start = time.perf_counter()
            kb.search(q, k=3)
            latencies.append((time.perf_counter() - start) * 1000.0)
        latencies.sort()

        vectors = kb.embedder.embed([normalise_query(q) for q in _queries(512)])
        docs = kb.index.reconstruct_n(0, kb.index.ntotal)
        faiss_s = _best(lambda: search(kb.index, vectors, 3), repeats)
        numpy_s = _best(lambda: np.argsort(-(vectors @ docs.T), axis=1, kind="stable")[:, :3], repeats)
        fused_s = None
        if not kb.ranking.dense:
            texts = [normalise_query(q) for q in _queries(512)]
            ranker = kb._fused()
            fused_s = _best(lambda: ranker.rank(vectors, texts, 3), repeats)

    return {
        "embedder": embedder,
        "ranking": kb.ranking.to_config()["name"],
        "passages": len(kb.passages),
        "dim": int(kb.index.d),
        "build_s": round(build_s, 3),
        "batch": {str(k): {"queries_per_s": round(v["queries_per_s"], 1)} for k, v in batches.items()},
        "single_latency_ms": {
            "p50": round(statistics.median(latencies), 3),
            "p95": round(latencies[int(0.95 * (len(latencies) - 1))], 3),
        },
        "search_only_512": {
            "faiss_queries_per_s": round(512 / faiss_s, 1),
            "numpy_bruteforce_queries_per_s": round(512 / numpy_s, 1),
            "faiss_vs_numpy": round(numpy_s / faiss_s, 2),
            "fused_rank_queries_per_s": round(512 / fused_s, 1) if fused_s else None,
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--embedder", action="append", choices=["minilm", "minilm-dense", "hash", "hybrid"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    reports = [run(name, args.repeats) for name in args.embedder or ["minilm", "hash"]]
    if args.json:
        print(json.dumps(reports, indent=2))
        return
    for r in reports:
        print(f"{r['embedder']} ({r['ranking']}): {r['passages']} passages, dim {r['dim']}, build {r['build_s']} s")
        for size, v in r["batch"].items():
            print(f"  batch {size:>4}: {v['queries_per_s']:>9.1f} queries/s (embed + search + results)")
        lat = r["single_latency_ms"]
        print(f"  single query: p50 {lat['p50']} ms, p95 {lat['p95']} ms")
        s = r["search_only_512"]
        print(
            f"  FAISS search only (512 queries): {s['faiss_queries_per_s']:.0f} q/s; NumPy brute force "
            f"{s['numpy_bruteforce_queries_per_s']:.0f} q/s (FAISS x{s['faiss_vs_numpy']})"
        )
        if s["fused_rank_queries_per_s"]:
            print(f"  fused ranking only (512 queries): {s['fused_rank_queries_per_s']:.0f} q/s")


if __name__ == "__main__":
    main()

"""Benchmarks of the hint hot paths, each next to a baseline measured in the same run.

* ``bench_scm``: the SCM fallback (nearest neighbour over the memory bank) at 10k and 100k entries,
  single-threaded, next to a brute-force numpy scan of the same bank and queries.
* ``bench_hints``: surrogate hints/s (backend alone and the full parse/anchor/encode path), and the
  openai backend's requests/s against a local server at concurrency 8 next to concurrency 1.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hcrmp_data.hints.conditions import FIELDS, GRID_SIZE, Condition, vectors_from_bins
from hcrmp_data.seeding import rng


def random_conditions(n: int, seed: int, purpose: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keys, SCM vectors, scenario bins) of ``n`` distinct conditions drawn uniformly from the grid."""
    g = rng(seed, "bench", purpose)
    keys = np.unique(g.integers(0, GRID_SIZE, size=int(n * 1.05) + 16))
    keys = g.permutation(keys)[:n]
    bins = np.zeros((len(keys), len(FIELDS)), dtype=np.int64)
    rest = keys.copy()
    for j in range(len(FIELDS) - 1, -1, -1):
        size = FIELDS[j][1]
        bins[:, j] = rest % size
        rest //= size
    return keys, vectors_from_bins(bins), bins[:, 0]


def _quantiles_us(samples_ns: list[int]) -> tuple[float, float]:
    arr = np.asarray(samples_ns, dtype=np.float64) / 1000.0
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


def bench_scm(sizes: tuple[int, ...] = (10_000, 100_000), queries: int = 2000, brute_queries: int = 300,
              seed: int = 0) -> dict[str, dict[str, float]]:
    """p50/p99 of the bank's fallback search, and the brute-force p99, per bank size (microseconds).

    Latencies are wall-clock; the ``cpu_*`` keys are the same searches in thread CPU time (what a
    search costs when other processes preempt this one). The extra keys (``recall``, ``build_s``,
    ``cpu_*``, ``bruteforce_p50_us``) are dropped by ``bench scm --json``, which prints exactly the
    documented shape.
    """
    import faiss

    from hcrmp_data.hints.bank import NearestBank
    from hcrmp_data.hints.conditions import VECTOR_DIM

    faiss.omp_set_num_threads(1)
    out: dict[str, dict[str, float]] = {}
    for size in sizes:
        keys, vecs, parts = random_conditions(size, seed, f"bank-{size}")
        _, qs, q_parts = random_conditions(queries, seed, f"queries-{size}")
        bank = NearestBank(VECTOR_DIM)
        t0 = time.perf_counter()
        bank.add_many(keys, vecs, parts)
        build_s = time.perf_counter() - t0
        for q, part in zip(qs[:50], q_parts[:50], strict=True):  # warm-up
            bank.nearest(q, int(part))
        fast_ns, fast_cpu, found = [], [], []
        wall, cpu = time.perf_counter_ns, time.thread_time_ns
        for q, part in zip(qs, q_parts.tolist(), strict=True):
            c, t = cpu(), wall()
            pos, dist = bank.nearest(q, part)
            fast_ns.append(wall() - t)
            fast_cpu.append(cpu() - c)
            found.append(dist)
        brute_ns, brute_cpu, agree = [], [], 0
        for i, q in enumerate(qs[:brute_queries]):
            c, t = cpu(), wall()
            _, dist = bank.brute_force(q)
            brute_ns.append(wall() - t)
            brute_cpu.append(cpu() - c)
            agree += abs(dist - found[i]) <= 1e-6
        p50, p99 = _quantiles_us(fast_ns)
        b50, b99 = _quantiles_us(brute_ns)
        c50, c99 = _quantiles_us(fast_cpu)
        _, bc99 = _quantiles_us(brute_cpu)
        out[str(size)] = {"p50_us": round(p50, 1), "p99_us": round(p99, 1), "bruteforce_p99_us": round(b99, 1),
                          "bruteforce_p50_us": round(b50, 1), "cpu_p50_us": round(c50, 1),
                          "cpu_p99_us": round(c99, 1), "bruteforce_cpu_p99_us": round(bc99, 1),
                          "recall": agree / min(brute_queries, len(qs)), "build_s": round(build_s, 3)}
    return out


def bench_hints(conditions: int = 1000, samples: int = 4, openai_requests: int = 400, delay_ms: float = 20.0,
                seed: int = 0) -> dict[str, Any]:
    """Surrogate hints/s and openai requests/s (concurrency 8 vs 1) against a local server."""
    from hcrmp_data.hints.backends import Request
    from hcrmp_data.hints.backends.localserver import serve, well_formed
    from hcrmp_data.hints.backends.openai import OpenAIBackend
    from hcrmp_data.hints.backends.surrogate import SurrogateBackend
    from hcrmp_data.hints.config import HintsConfig, OpenAIConfig
    from hcrmp_data.hints.gen import _Retrieved, generate_rows
    from hcrmp_data.hints.prompts import TEMPLATE_VERSION, render_prompt
    from hcrmp_data.kb.priors import WeightPrior

    keys, _, _ = random_conditions(conditions, seed, "hints")
    conds = {Condition.from_key(int(k)).prompt_hash(TEMPLATE_VERSION): Condition.from_key(int(k)) for k in keys}
    prior = WeightPrior(lo=(0.4, 0.1, 0.05), hi=(0.9, 0.5, 0.4))
    retrieved = [_Retrieved(("p-001", "p-002", "p-003"), (0.9, 0.8, 0.7), ("rule a", "rule b", "rule c"),
                            (prior, prior, prior))] * len(conds)
    config = HintsConfig(samples=samples)
    backend = SurrogateBackend(config.surrogate, config.temperature, config.seed)
    requests = [Request(ph, s, s, render_prompt(c), c, (prior,)) for ph, c in conds.items() for s in range(samples)]
    t0 = time.perf_counter()
    backend.complete(requests)
    backend_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    table = generate_rows(conds, retrieved, config, backend, "kb-bench")
    full_s = time.perf_counter() - t0
    result: dict[str, Any] = {
        "surrogate": {"hints": table.num_rows, "backend_hints_per_s": round(len(requests) / backend_s, 1),
                      "pipeline_hints_per_s": round(table.num_rows / full_s, 1)},
    }
    reqs = requests[:openai_requests]
    rates = {}
    with serve(well_formed(delay_ms / 1000.0)) as (url, _received):
        for concurrency in (1, 8):
            n = len(reqs) if concurrency == 8 else max(len(reqs) // 8, 20)
            oa = OpenAIBackend(OpenAIConfig(base_url=url, model="local", concurrency=concurrency))
            t0 = time.perf_counter()
            replies = oa.complete(reqs[:n])
            rates[concurrency] = n / (time.perf_counter() - t0)
            if any(r.transport_error for r in replies):
                raise RuntimeError("the local server failed a benchmark request")
    result["openai"] = {"server_delay_ms": delay_ms, "requests": len(reqs),
                        "requests_per_s_c8": round(rates[8], 1), "requests_per_s_c1": round(rates[1], 1),
                        "speedup": round(rates[8] / rates[1], 2)}
    return result

"""Coverage and informativeness of the condition grid: hints from training rollouts, replayed on others.

Usage: python benchmarks/hints_coverage.py [--home DIR] [--episodes 5] [--json]

Builds scripted rollouts of every scenario x density with seed 0 (training) and seed 1 (evaluation),
a hash-embedder KB and surrogate hints for the training conditions, then replays (1) the training
rollouts and (2) the evaluation rollouts through the Semantic Cache and prints coverage, distinct
conditions per episode and within-episode weight spread (hcrmp_data.hints.report). Takes a few
minutes (SUMO); artifacts are reused on a second run.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--home", default=None)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from hcrmp_data.hints.config import HintsConfig
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.hints.report import replay_report
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.names import DENSITIES, SCENARIOS
    from hcrmp_data.rollout import RolloutConfig, build_rollout

    home = args.home or tempfile.mkdtemp(prefix="hcrmp-coverage-")
    t0 = time.perf_counter()
    rollouts: dict[int, list[str]] = {0: [], 1: []}
    for seed in (0, 1):
        for scenario in SCENARIOS:
            for density in DENSITIES:
                cfg = RolloutConfig(scenario=scenario, density=density, episodes=args.episodes, seed=seed)
                rollouts[seed].append(build_rollout(home, cfg).artifact.id)
    kb = build_kb(home, embedder="hash").artifact.id
    hints = gen_hints(home, HintsConfig(), conditions=rollouts[0], kb=kb)
    out = {
        "home": home,
        "episodes_per_cell": args.episodes,
        "hints": hints.artifact.id,
        "hint_conditions": hints.summary["conditions"],
        "train_replay": replay_report(hints.artifact, rollouts[0], run_seed=0, home=home),
        "eval_replay": replay_report(hints.artifact, rollouts[1], run_seed=1, home=home),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for name in ("train_replay", "eval_replay"):
        r = out[name]
        print(f"{name}: coverage {r['coverage']:.3f}, distinct conditions {r['distinct_conditions']}, "
              f"{r['distinct_conditions_per_episode']:.1f} per episode, within-episode safety-weight std "
              f"{r['within_episode_weight_std']:.3f}, shares {r['shares']}")


if __name__ == "__main__":
    main()

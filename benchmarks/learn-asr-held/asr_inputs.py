"""What hcrmp's ASR inputs were in a `bench learn` evaluation, and whether its actions depend on them.

    python benchmarks/learn-asr-held/asr_inputs.py LEARN.json --home H [--method hcrmp]
    python benchmarks/learn-asr-held/asr_inputs.py LEARN.json --home H --cell merging/medium --episodes 10

Without ``--cell``: per cell, the share of the evaluation's Semantic Cache lookups delivered in time,
and of the hints it used (delivered or fallen back to) the share hallucinated, the share whose
scenario class is not the cell's, and the mean fallback distance.

With ``--cell``: replays the evaluation's logged observations through the checkpoint's policy (Beta
mean, as evaluation acts), with the state's hint entries as logged and with them altered, and prints
the mean throttle command over the steps where the ego stood (below 0.5 m/s). Open loop: each variant
acts in the states the logged policy visited, so it says what the policy reads, not where it would
drive. The logged variant must reproduce the logged actions (checked).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import duckdb
import numpy as np

from hcrmp_data.names import SCENARIOS  # a condition's scenario index, so the scenario vector's order
from hcrmp_data.sim.observation import EGO_FIELDS, NAV_FIELDS, ROAD_FIELDS

OBJECTS_AT = len(EGO_FIELDS) + len(ROAD_FIELDS) + len(NAV_FIELDS)  # the raw observation's agent slots start here


def _used_hints(art: Path, ev: str, hints: str) -> str:
    return (f"select l.*, h.hallucinated, h.scenario_vec, h.object_vec from '{art}/eval/{ev}/lookups.parquet' l "
            f"left join '{art}/hints/{hints}/hints.parquet' h on h.prompt_hash = coalesce(l.source_prompt_hash, "
            f"l.prompt_hash) and h.sample = coalesce(l.source_sample, l.sample)")


def sources(doc: dict, art: Path, method: str) -> None:
    print("| cell | SR | lookups | delivered | hallucinated | other scenario class | mean fallback distance |")
    print("|---|---|---|---|---|---|---|")
    for r in doc["rows"]:
        if r["method"] != method:
            continue
        cell = f"{r['scenario']}/{r['density']}"
        k = SCENARIOS.index(r["scenario"]) + 1
        n, delivered, hallucinated, other, dist = duckdb.sql(
            f"select count(*), avg((outcome = 'delivered')::int), avg(hallucinated::int), "
            f"avg((scenario_vec[{k}] <> 1)::int), avg(distance) filter (where outcome <> 'delivered') "
            f"from ({_used_hints(art, r['eval'], doc['inputs']['hints'][cell])})").fetchall()[0]
        print(f"| {cell} | {r['SR']:.0f} | {n} | {100 * delivered:.0f}% | {100 * hallucinated:.0f}% | "
              f"{100 * other:.0f}% | {dist:.2f} |")


def counterfactual(doc: dict, art: Path, method: str, cell: str, episodes: int) -> None:
    from hcrmp_data.rl.policy import MeanPolicy, load_policy

    row = next(r for r in doc["rows"] if r["method"] == method and f"{r['scenario']}/{r['density']}" == cell)
    model = load_policy(art / "checkpoint" / row["checkpoints"][0])
    hints = {}
    for e, s, sv, ov, *w in duckdb.sql(f"select episode, step, scenario_vec, object_vec, safety, efficiency, comfort "
                                       f"from ({_used_hints(art, row['eval'], doc['inputs']['hints'][cell])})"
                                       ).fetchall():
        asr = np.array((sv or [0.0] * 4) + (ov or [0.0] * 9), np.float32)
        hints[(e, s)] = (asr, (np.array(w) / sum(w)).astype(np.float32))
    by_episode: dict[int, list[tuple]] = {}
    for e, *rest in duckdb.sql(f"select episode, step, obs, ego_speed, action_throttle from "
                               f"'{art}/eval/{row['eval']}/steps.parquet' order by episode, step").fetchall():
        by_episode.setdefault(e, []).append(rest)
    chosen = sorted(by_episode)[:episodes]
    variants = {
        "as logged": lambda o, a, w: (o, a, w),
        "ASR zero": lambda o, a, w: (o, np.zeros_like(a), w),
        "lambda equal": lambda o, a, w: (o, a, np.full(3, 1 / 3, np.float32)),
        "no agents in the raw state": lambda o, a, w: (np.r_[o[:OBJECTS_AT], np.zeros(len(o) - OBJECTS_AT)], a, w),
    }
    for name, alter in variants.items():
        policy, out = MeanPolicy(model), []
        for ep in chosen:
            policy.reset()
            held = hints[(ep, 0)]  # every episode looks a hint up at step 0, then at each hint period
            for step, obs, speed, logged in by_episode[ep]:
                held = hints.get((ep, step), held)
                asr, w = held
                o, a, lam = alter(np.array(obs, np.float32), asr, w)
                throttle = float(policy(np.r_[o, a, lam].astype(np.float32))[0])
                out.append((speed, logged, throttle))
        speed, logged, throttle = (np.array(x) for x in zip(*out, strict=True))
        if name == "as logged":
            assert np.allclose(logged, throttle, atol=1e-5), "the replay does not reproduce the logged actions"
        stand = speed < 0.5
        print(f"{name:28s} standing steps {int(stand.sum())}: mean throttle {throttle[stand].mean():+.3f}, "
              f"share > +0.05 {100 * (throttle[stand] > 0.05).mean():.1f}%")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("learn", type=Path)
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--method", default="hcrmp")
    parser.add_argument("--cell", help="SCENARIO/DENSITY: replay this cell's evaluation with altered hint entries")
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    doc = json.loads(args.learn.read_text())
    art = args.home / "artifacts"
    if args.cell:
        counterfactual(doc, art, args.method, args.cell, args.episodes)
    else:
        sources(doc, art, args.method)


if __name__ == "__main__":
    main()

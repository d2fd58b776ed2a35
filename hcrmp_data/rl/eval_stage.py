"""The eval stage: an ``eval`` artifact in the store, from checkpoint artifacts of the train stage.

``evaluate_checkpoints`` runs every checkpoint deterministically (Beta mean) on the fixed
evaluation seeds (>= 2**31, disjoint from training's, the same for every method) and writes an
``eval`` artifact: ``episodes``, ``steps``, ``lookups``, ``misses``, ``metrics`` (+ ``metrics.md``,
``metrics.csv``, ``metrics.json``), with confidence intervals from a hierarchical bootstrap over
training seeds, then episodes within each seed (``rl.stats``). Episodes run in spawned worker
processes, one SUMO simulation per process at a time.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.names import COMPONENTS, DENSITIES
from hcrmp_data.rl.config import EvalConfig
from hcrmp_data.rl.methods import Method, get_method
from hcrmp_data.rl.outputs import metrics_csv, metrics_markdown
from hcrmp_data.rl.stats import metrics_rows
from hcrmp_data.rl.train_stage import CHECKPOINT_FORMAT, TRAIN_COMMAND, misses_table
from hcrmp_data.seeding import derive_seed
from hcrmp_data.store.result import StageResult
from hcrmp_data.workers import spawn_pool

EVAL_FORMAT = 1
EVAL_IMPL = 6  # bump when evaluation writes other rows for the same inputs (6: the task shared by the critics)
EVAL_RUN_SEED = 20_240_501  # the SCM draws of evaluation: the same for every method (paired comparisons)
EVAL_SEED_FLAG = 1 << 31  # evaluation plan seeds have this bit set; training seeds never do


def eval_seeds(scenario: str, density: str, episodes: int) -> list[tuple[int, str]]:
    """(plan seed, density) of each evaluation episode: the same for every method and training seed.

    Seeds have bit 31 set; training plan seeds lie below 2**31, so the two sets are disjoint.
    ``mixed`` draws each episode's density from its index.
    """
    out = []
    for j in range(episodes):
        d = density if density != "mixed" else DENSITIES[derive_seed(0, "eval-density", j) % len(DENSITIES)]
        out.append((EVAL_SEED_FLAG | derive_seed(0, "eval", scenario, density, j), d))
    return out


@dataclass(frozen=True)
class _Checkpoint:
    artifact: Any
    config: dict[str, Any]
    method: Method
    hints_path: str | None


def open_checkpoint(store: Any, ref: str) -> _Checkpoint:
    """A checkpoint artifact, checked: kind, format, file hashes, observation layout."""
    from hcrmp_data.store.verify import check_artifact

    try:
        artifact = store.open(ref)
    except HcrmpError as exc:
        raise HcrmpError(f"--checkpoint {ref}: {exc}") from None
    if artifact.kind != "checkpoint":
        raise HcrmpError(f"--checkpoint {ref}: artifact {artifact.id} is a {artifact.kind!r} artifact, "
                         "not a checkpoint")
    artifact.require_format(CHECKPOINT_FORMAT, regenerate=TRAIN_COMMAND)
    check = check_artifact(artifact.path, lambda i: store.path_for(i) if store.exists(i) else None,
                           allow_missing_inputs=True)
    if check.problems:
        first = check.problems[0]
        raise HcrmpError(f"--checkpoint {artifact.id}: {first.file}: {first.message} (the artifact does not match "
                         f"its manifest; retrain with {TRAIN_COMMAND})")
    config = dict(artifact.config)
    method = get_method(str(config.get("method")))
    layout = json.loads(artifact.file("layout.json").read_text())
    from hcrmp_data.sim.observation import obs_size

    expected = obs_size(int(config["max_agents"])) + method.hint_dim
    if int(layout.get("obs_dim", -1)) != expected or layout.get("method") != method.name:
        raise HcrmpError(
            f"--checkpoint {artifact.id}: trained for observation layout {layout.get('obs_dim')} entries "
            f"({layout.get('method')}: {layout.get('hint_features')}), this hcrmp-data builds {expected} for "
            f"--method {method.name}; retrain it with {TRAIN_COMMAND}"
        )
    hints_path = None
    if method.needs_hints:
        hints_ids = [i for i in artifact.inputs if i.startswith("hints-")]
        if not hints_ids or not store.exists(hints_ids[0]):
            raise HcrmpError(f"--checkpoint {artifact.id}: its hints artifact {hints_ids[:1]} is not in {store.root}; "
                             "evaluation replays the same hints")
        hints_path = str(store.path_for(hints_ids[0]))
    return _Checkpoint(artifact, config, method, hints_path)


def evaluate_checkpoints(home: str | Path, refs: Sequence[str], config: EvalConfig, workers: int = 1,
                         replay_hints: Sequence[str] = ()) -> StageResult:
    """Evaluate checkpoints on the fixed seeds and write (or find) the eval artifact.

    Args:
        replay_hints: topped-up hints ids (``gen-hints --top-up``); the checkpoints that trained on
            the version one of them extends replay it instead, so conditions first met in
            training are answered from the memory bank at evaluation, as the SCM would have them.
    """
    import hcrmp_data.rl.schemas  # noqa: F401
    from hcrmp_data.store import ArtifactSpec, Store

    if not refs:
        raise ConfigError("eval: give --checkpoint ID (repeatable: one per training seed)")
    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1")
    store = Store(home)
    ckpts = [open_checkpoint(store, r) for r in refs]
    ckpts = sorted({c.artifact.id: c for c in ckpts}.values(), key=lambda c: c.artifact.id)
    replay = _replayed(store, ckpts, replay_hints)
    ckpts = [dataclasses.replace(c, hints_path=str(store.path_for(replay[_hints_id(c)])))
             if _hints_id(c) in replay else c for c in ckpts]
    scenario = config.scenario or _same(ckpts, "scenario", "--scenario")
    density = config.density or _same(ckpts, "density", "--density")
    identity = {**dataclasses.asdict(config), "scenario": scenario, "density": density, "seed_scheme": 1,
                "eval_run_seed": EVAL_RUN_SEED}
    if replay:  # only with a top-up: an eval without one is identified by the rest of its config alone
        identity["replay_hints"] = dict(sorted(replay.items()))
    spec = ArtifactSpec(kind="eval", format_version=EVAL_FORMAT, impl_version=EVAL_IMPL, config=identity,
                        inputs=(*(c.artifact.id for c in ckpts), *sorted(set(replay.values()))),
                        determinism="platform")
    seeds = eval_seeds(scenario, density, config.episodes)

    def fill(writer: Any) -> None:
        import pyarrow as pa

        from hcrmp_data.hints.schemas import LOOKUPS
        from hcrmp_data.rl.schemas import EVAL_EPISODES, EVAL_STEPS, arrow_schema

        episodes, steps, lookups = _run_episodes(ckpts, scenario, seeds, workers, str(store.home))
        ep = pa.Table.from_pylist(episodes, schema=arrow_schema(EVAL_EPISODES))
        st = pa.Table.from_pylist(steps, schema=arrow_schema(EVAL_STEPS))
        lk = pa.concat_tables(lookups) if lookups else arrow_schema(LOOKUPS).empty_table()
        writer.write_table("episodes", ep, sort_by=[("checkpoint", "ascending"), ("episode", "ascending")])
        writer.write_table("steps", st, sort_by=[("checkpoint", "ascending"), ("episode", "ascending"),
                                                 ("step", "ascending")])
        writer.write_table("lookups", lk, sort_by=[("episode", "ascending"), ("step", "ascending")])
        writer.write_table("misses", misses_table(lk), sort_by=[("prompt_hash", "ascending")])
        rows = metrics_rows(episodes, scenario, density, config)
        from hcrmp_data.rl.schemas import EVAL_METRICS

        writer.write_table("metrics", pa.Table.from_pylist(rows, schema=arrow_schema(EVAL_METRICS)),
                           sort_by=[("method", "ascending")])
        writer.write_bytes("metrics.md", metrics_markdown(rows, config.confidence).encode())
        writer.write_bytes("metrics.csv", metrics_csv(rows).encode())
        writer.write_json("metrics.json", rows)
        writer.set_summary({"metrics": rows, "episodes": len(episodes), "checkpoints": [c.artifact.id for c in ckpts],
                            "scenario": scenario, "density": density})

    artifact, created = store.build(spec, fill)
    return StageResult(artifact, created, dict(artifact.summary))


def _hints_id(ckpt: _Checkpoint) -> str | None:
    return Path(ckpt.hints_path).name if ckpt.hints_path else None


def _replayed(store: Any, ckpts: Sequence[_Checkpoint], topped_ids: Sequence[str]) -> dict[str, str]:
    """Training hints id -> the topped-up id that extends it (directly or in steps), for each of ``topped_ids``."""
    used = {_hints_id(c) for c in ckpts}
    out: dict[str, str] = {}
    for ref in topped_ids:
        topped = chain = store.open(ref)
        while chain.id not in used and chain.summary.get("topped_up_from"):
            chain = store.open(str(chain.summary["topped_up_from"]))
        if topped.kind != "hints" or chain.id == topped.id or chain.id not in used:
            raise ConfigError(f"eval: replay hints {topped.id} is not a top-up (gen-hints --top-up) of the hints "
                              "any given checkpoint was trained on")
        out[chain.id] = topped.id
    return out


def _same(ckpts: Sequence[_Checkpoint], key: str, flag: str) -> str:
    values = sorted({str(c.config[key]) for c in ckpts})
    if len(values) != 1:
        raise ConfigError(f"eval: the checkpoints were trained on different {key}s ({', '.join(values)}); "
                          f"choose one with {flag}")
    return values[0]


def eval_env_spec(ck: _Checkpoint, scenario: str, home: str) -> Any:
    """The learner env a checkpoint is evaluated in: its hints through a fresh Semantic Cache per episode,
    the cache's draws from ``EVAL_RUN_SEED`` (the density comes with each episode's reset)."""
    from hcrmp_data.rl.envs import EnvSpec

    cfg = ck.config
    return EnvSpec(ck.method.name, scenario, "medium", EVAL_RUN_SEED, hint_period=int(cfg["hint_period"]),
                   hints=ck.hints_path, home=home, cache=dict(cfg.get("scm") or {}), cache_per_episode=True,
                   max_agents=int(cfg["max_agents"]))


def _run_episodes(ckpts: Sequence[_Checkpoint], scenario: str, seeds: Sequence[tuple[int, str]], workers: int,
                  home: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[Any]]:
    """Every checkpoint's episodes over one pool of worker processes, merged in (checkpoint, episode) order.

    A task is one checkpoint's share of the episodes; each worker runs its tasks one after another,
    so a process never holds two simulations, and the merged rows do not depend on ``workers``.
    """
    jobs = [(j, s, d) for j, (s, d) in enumerate(seeds)]
    per_ckpt = max(1, min(workers, len(jobs)))
    tasks = []
    for ck in ckpts:
        spec = eval_env_spec(ck, scenario, home)
        meta = {"checkpoint": ck.artifact.id, "method": ck.method.name, "train_seed": int(ck.config["seed"])}
        tasks += [(str(ck.artifact.path), spec, jobs[i::per_ckpt], meta) for i in range(per_ckpt)]
    with spawn_pool(min(workers, len(tasks))) as pool:
        results = list(pool.map(_episodes_worker, *zip(*tasks, strict=True)))
    episodes = sorted((e for r in results for e in r[0]), key=lambda e: (e["checkpoint"], e["episode"]))
    steps = sorted((s for r in results for s in r[1]), key=lambda s: (s["checkpoint"], s["episode"], s["step"]))
    lookups = [t for r in results for t in r[2] if t is not None]
    return episodes, steps, lookups


def _episodes_worker(policy_path: str, spec: Any, jobs: Sequence[tuple[int, int, str]],
                     meta: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[Any]]:
    """Run deterministic episodes in this (spawned) process: one SUMO simulation at a time."""
    import torch

    from hcrmp_data.rl.envs import make_learner_env
    from hcrmp_data.rl.policy import MeanPolicy, load_policy

    torch.set_num_threads(1)
    policy = MeanPolicy(load_policy(policy_path))
    env = make_learner_env(spec)
    episodes: list[dict[str, Any]] = []
    steps: list[dict[str, Any]] = []
    raw = env.raw_dim
    try:
        for j, seed, density in jobs:
            obs, info = env.reset(options={"episode_seed": seed, "density": density, "episode": j})
            policy.reset()
            total, t, done = 0.0, 0, False
            while not done:
                action = policy(obs)
                ego = env.unwrapped.ego
                weights = env.hint_weights
                before = {"time": 0.1 * t, "ego_x": ego.x, "ego_y": ego.y, "ego_heading": ego.heading,
                          "ego_speed": ego.speed, "ego_accel": ego.accel, "ego_yaw_rate": ego.yaw_rate,
                          "ego_steer": ego.steer, "obs": np.asarray(obs[:raw], np.float32).tolist()}
                obs, reward, terminated, truncated, info = env.step(action)
                reward = info.get("env_reward", reward)  # the env's scalar for every method (llm-reward shapes it)
                steps.append({"checkpoint": meta["checkpoint"], "episode": j, "step": t, **before,
                              "action_throttle": float(action[0]), "action_steer": float(action[1]),
                              "reward": float(reward), **{f"reward_{c}": float(info["rewards"][c]) for c in COMPONENTS},
                              "terminated": bool(terminated), "truncated": bool(truncated),
                              **{f"hint_{c}": float(w) for c, w in zip(COMPONENTS, weights, strict=True)}})
                total += float(reward)
                t += 1
                done = terminated or truncated
            m = info["metrics"]
            plan = env.unwrapped.plan
            episodes.append({**meta, "episode": j, "seed": seed, "sumo_seed": int(plan.sumo_seed),
                             "scenario": spec.scenario, "density": density,
                             "policy": f"checkpoint:{meta['checkpoint']}",
                             "outcome": info["outcome"], "steps": t, "return": total, **{k: float(m[k]) for k in m}})
        lookups = [env.drain_lookups()] if env.method.needs_hints else []
    finally:
        env.close()
    return episodes, steps, lookups


__all__ = ["EVAL_FORMAT", "EVAL_IMPL", "EVAL_RUN_SEED", "EVAL_SEED_FLAG", "eval_seeds", "evaluate_checkpoints",
           "open_checkpoint"]

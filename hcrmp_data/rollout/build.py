"""The rollout stage: config, episode seeds, worker fan-out and the artifact it writes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hcrmp_data.errors import ConfigError
from hcrmp_data.rollout.config import POLICIES, RolloutConfig
from hcrmp_data.seeding import derive_seed
from hcrmp_data.store.result import StageResult
from hcrmp_data.workers import spawn_pool

ROLLOUT_KIND = "rollout"
FORMAT_VERSION = 1  # tables episodes, steps, agents, conditions as in rollout/schemas.py
IMPL_VERSION = 6  # bump when this stage writes other rows for the same config (6: the task shared by the critics)
COMMAND = "hcrmp-data rollout"


def episode_seed(seed: int, episode: int) -> int:
    """Seed of episode ``episode``: the same for every policy, so rollouts of two policies are paired."""
    return derive_seed(seed, "rollout", episode)


def _resolve_policy(policy: str, home: Path) -> tuple[str, str | None, dict[str, Any], tuple[str, ...]]:
    """(policy kind, checkpoint path, identity for the config, input artifact ids: a hint-method
    checkpoint's id and its hints')."""
    import json

    from hcrmp_data.store import Store, file_hash

    if policy in POLICIES:
        return policy, None, {"policy": policy}, ()
    path = Path(policy)
    if path.is_dir():
        manifest = path / "manifest.json"
        if not manifest.is_file():
            raise ConfigError(f"--policy {policy}: {manifest} is missing; not a checkpoint directory")
        config = json.loads(manifest.read_text()).get("config", {})
        if _reads_hints(config):
            raise ConfigError(f"--policy {policy}: a {config.get('method')} checkpoint reads hints; give its artifact "
                              "id under the --home that holds its hints artifact, as `eval --checkpoint` does")
        identity = {"policy": "checkpoint", "checkpoint_manifest": file_hash(manifest)}
        return "checkpoint", str(path.resolve()), identity, ()
    store = Store(home)
    try:
        artifact = store.open(policy)
    except Exception as exc:
        raise ConfigError(
            f"--policy {policy!r}: not scripted, random, a checkpoint directory or an artifact id under "
            f"{store.root} ({exc})"
        ) from exc
    if not _reads_hints(artifact.config):
        return "checkpoint", str(artifact.path), {"policy": "checkpoint"}, (artifact.id,)
    from hcrmp_data.rl.eval_stage import open_checkpoint

    hints = Path(open_checkpoint(store, artifact.id).hints_path or "").name  # checked as eval checks it
    return "checkpoint", str(artifact.path), {"policy": "checkpoint"}, (artifact.id, hints)


def _reads_hints(checkpoint_config: dict[str, Any]) -> bool:
    from hcrmp_data.rl.methods import METHODS

    method = METHODS.get(str(checkpoint_config.get("method")))
    return method is not None and method.needs_hints


def _hint_spec(config: RolloutConfig, home: Path, checkpoint: str, hints: str) -> Any:
    """The learner env of a hint-method checkpoint: its hints through a fresh Semantic Cache per episode.

    As in its evaluation (``rl.eval_stage``): the checkpoint's hint period, memory-bank settings and
    observation slots; the cache's late and missed answers are drawn from the rollout's seed.
    """
    from hcrmp_data.rl.envs import EnvSpec
    from hcrmp_data.store import Store

    store = Store(home)
    cfg = store.open(checkpoint).config
    return EnvSpec(str(cfg["method"]), config.scenario, config.density, config.seed,
                   hint_period=int(cfg["hint_period"]), hints=str(store.path_for(hints)), home=str(home),
                   cache=dict(cfg.get("scm") or {}), cache_per_episode=True, max_agents=int(cfg["max_agents"]))


def build_rollout(home: str | Path, config: RolloutConfig,
                  progress: Callable[[int], None] | None = None) -> StageResult:
    """Run the episodes in spawned workers and write (or find) the rollout artifact under ``home``."""
    import pyarrow as pa

    import hcrmp_data.rollout.schemas  # noqa: F401  (registers the tables)
    from hcrmp_data.hints.prompts import TEMPLATE_VERSION
    from hcrmp_data.paths import logs_dir
    from hcrmp_data.rollout.worker import RolloutJob, pin_env_threads, run_job
    from hcrmp_data.store import ArtifactSpec, Store

    pin_env_threads(1)
    home = Path(home)
    kind, ckpt_path, policy_identity, inputs = _resolve_policy(config.policy, home)
    hint_spec = _hint_spec(config, home, *inputs) if len(inputs) > 1 else None
    identity = {k: v for k, v in asdict(config).items() if k not in ("workers", "policy")}
    identity.update(policy_identity, template_version=TEMPLATE_VERSION)
    spec = ArtifactSpec(kind=ROLLOUT_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION,
                        config=identity, inputs=inputs, determinism="platform")
    store = Store(home)
    summary: dict[str, Any] = {}

    def fill(writer: Any) -> None:
        episodes = list(range(config.episodes))
        n_workers = max(1, min(config.workers, len(episodes)))
        chunks = [tuple(episodes[i::n_workers]) for i in range(n_workers)]
        jobs = [RolloutJob(config.scenario, config.density, chunk, tuple(episode_seed(config.seed, e) for e in chunk),
                           config.seed, kind, ckpt_path, config.hint_period, str(logs_dir(home)), TEMPLATE_VERSION,
                           hint_spec)
                for chunk in chunks]
        results = []
        with spawn_pool(n_workers) as pool:
            for result in pool.map(run_job, jobs):
                results.append(result)
                if progress:
                    progress(result["episodes"].num_rows)
        order = [("episode", "ascending"), ("step", "ascending")]
        for name in ("episodes", "steps", "agents", "conditions"):
            table = pa.concat_tables([r[name] for r in results])
            sort = [("episode", "ascending")] if name == "episodes" else order
            if name == "agents":
                sort = [*order, ("agent_id", "ascending")]
            writer.write_table(name, table, sort_by=sort)
        summary.update(_summary(pa.concat_tables([r["episodes"] for r in results]),
                                pa.concat_tables([r["conditions"] for r in results]), config))
        writer.set_summary(summary)

    artifact, created = store.build(spec, fill)
    return StageResult(artifact, created, dict(artifact.summary))


def _summary(episodes: Any, conditions: Any, config: RolloutConfig) -> dict[str, Any]:
    """Outcome counts, the paper's metrics and the conditions' informativeness."""
    from hcrmp_data.names import METRIC_NAMES
    from hcrmp_data.sim.metrics import aggregate

    rows = episodes.to_pylist()
    metrics = aggregate([{m: r[m] for m in METRIC_NAMES} | {"outcome": r["outcome"]} for r in rows])
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    per_episode: dict[int, set[int]] = {}
    for ep, key in zip(conditions.column("episode").to_pylist(), conditions.column("condition_key").to_pylist(),
                       strict=True):
        per_episode.setdefault(ep, set()).add(key)
    distinct = sorted(set(conditions.column("prompt_hash").to_pylist()))
    counts = [len(v) for v in per_episode.values()]
    return {
        "scenario": config.scenario,
        "density": config.density,
        "episodes": len(rows),
        "outcomes": dict(sorted(outcomes.items())),
        "metrics": metrics,
        "conditions": conditions.num_rows,
        "distinct_conditions": len(distinct),
        "distinct_conditions_per_episode": sum(counts) / len(counts) if counts else 0.0,
    }

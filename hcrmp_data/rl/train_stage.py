"""The train stage: a ``checkpoint`` artifact in the store, from a method, a config and a hints artifact.

``train_checkpoint`` resolves a method (``rl.methods``) into a ``PPOConfig`` and env specs, trains
with SUMO envs in spawned workers, and writes a ``checkpoint`` artifact::

    policy/               the PPO checkpoint directory (safetensors weights, config, RNG state,
                          progress; its own manifest ``checkpoint.json``) - ``policy.load_policy``
                          reads the artifact
    curve.parquet         one row per update: losses, returns, per-critic figures, hint shares
    curve.png             the learning curve (and the hint outcome shares)
    lookups.parquet       every Semantic Cache lookup of the run (hints.schemas.LOOKUPS)
    misses.parquet        conditions the hints lacked, for ``gen-hints --top-up``
    layout.json           the observation layout (raw entries, hint entries, method)

Inputs: the hints artifact and the KB it was built from. Timings (steps/s) are in the manifest's
summary only, never in a hashed file, so the same command gives the same content hash.
``--iterations K`` (llm-reward) trains K + 1 times and revises the hints from each run's outcomes
in between; every round's hints and checkpoint are artifacts of their own. ``rl.eval_stage``
evaluates the checkpoints.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from collections.abc import Callable, Sequence
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hcrmp_data.config import deep_merge, from_dict, to_dict
from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.names import COMPONENTS
from hcrmp_data.rl.config import DEFAULT_PPO, TrainConfig
from hcrmp_data.rl.methods import Method, get_method
from hcrmp_data.rl.outputs import curve_png, write_tensorboard
from hcrmp_data.rl.stats import last_finite
from hcrmp_data.store.result import StageResult
from hcrmp_data.workers import exit_with_parent

if TYPE_CHECKING:
    import pyarrow as pa

    from hcrmp_data.rl.ppo import CurveRow, PPOConfig
    from hcrmp_data.store import Artifact

CHECKPOINT_FORMAT = 2  # policy/ names its manifest checkpoint.json: store scans take any manifest.json for an artifact
CHECKPOINT_IMPL = 8  # bump when training writes other bytes for the same config (8: observation normalisation)
HINTS_FORMAT = 1  # the hints artifact format this stage reads
OUTCOME_COLUMNS = {"delivered": "hint_delivered", "late->fallback": "hint_late", "invalid->fallback": "hint_invalid",
                   "miss->fallback": "hint_missed", "miss->default": "hint_missed",
                   "bank_empty->default": "hint_default"}  # hint_missed: the hints lacked the condition
TRAIN_COMMAND = "hcrmp-data train"
EPISODE_OUTCOMES = ("success", "collision", "off_road", "timeout", "stuck")  # info["outcome"]: the share_* columns


def resolve_ppo(config: TrainConfig, method: Method) -> PPOConfig:
    """The full PPOConfig of a run: DEFAULT_PPO, then ``config.ppo`` overrides, then the method's fields."""
    from hcrmp_data.rl.ppo import PPOConfig

    data = deep_merge(json.loads(json.dumps(DEFAULT_PPO)), config.ppo)  # JSON copy: tuples as lists
    data.update(seed=config.seed, total_steps=config.steps, reward_components=list(method.reward_components))
    ppo = from_dict(PPOConfig, data, where="train.ppo")
    if ppo.vector_env != "async":
        raise ConfigError("train.ppo.vector_env: SUMO envs run in worker processes (libsumo never runs in the "
                          "parent); leave it 'async'")
    return ppo


def resolve_scm(config: TrainConfig) -> dict[str, Any]:
    """The run's Semantic Cache config with every field filled: part of the checkpoint's identity."""
    from hcrmp_data.hints.cache import CacheConfig

    return dataclasses.asdict(from_dict(CacheConfig, config.scm, where="train.scm"))


def open_hints(store: Any, ref: str, method: Method) -> Artifact:
    """The hints artifact of a run, checked: kind, format version, and retrieval as the method needs."""
    try:
        artifact = store.open(ref)
    except HcrmpError as exc:
        raise HcrmpError(f"--hints {ref}: {exc}") from None
    if artifact.kind != "hints":
        raise HcrmpError(f"--hints {ref}: artifact {artifact.id} is a {artifact.kind!r} artifact, not hints")
    artifact.require_format(HINTS_FORMAT, regenerate="hcrmp-data gen-hints")
    retrieval = bool(artifact.config.get("retrieval", True))
    if method.retrieval is True and not retrieval:
        raise ConfigError(f"--hints {artifact.id} was generated with --no-retrieval (no CSA); --method "
                          f"{method.name} needs hints with retrieval (use --method hcrmp-no-csa for this one)")
    if method.retrieval is False and retrieval:
        raise ConfigError(f"--method {method.name} needs hints generated with --no-retrieval; {artifact.id} used "
                          "retrieval: run hcrmp-data gen-hints ... --no-retrieval")
    return artifact


def train_spec(home: str | Path, config: TrainConfig, hints: str | None) -> tuple[Any, Method, PPOConfig, Any]:
    """(ArtifactSpec, method, PPOConfig, hints artifact or None) of a train command, all validated."""
    import hcrmp_data.rl.schemas  # noqa: F401  (registers the tables)
    from hcrmp_data.store import ArtifactSpec, Store

    method = get_method(config.method)
    if config.iterations and method.name != "llm-reward":
        raise ConfigError(f"--iterations is an llm-reward option; --method {method.name} has no reflection rounds")
    store = Store(home)
    hints_artifact = None
    inputs: tuple[str, ...] = ()
    if method.needs_hints:
        if hints is None:
            raise ConfigError(f"--method {method.name} reads hints through the Semantic Cache: give --hints HINTS_ID")
        hints_artifact = open_hints(store, hints, method)
        kb_ids = tuple(i for i in hints_artifact.inputs if i.startswith("kb-"))
        inputs = (hints_artifact.id, *kb_ids)
    ppo = resolve_ppo(config, method)
    # every TrainConfig field, so a new one cannot be left out; ppo and scm resolved, unused fields None
    identity = {**dataclasses.asdict(config), "method": method.name, "ppo": to_dict(ppo),
                "semantic_embedder": config.semantic_embedder if method.reward == "semantic" else None,
                "scm": resolve_scm(config) if method.needs_hints else None}
    spec = ArtifactSpec(kind="checkpoint", format_version=CHECKPOINT_FORMAT, impl_version=CHECKPOINT_IMPL,
                        config=identity, inputs=inputs, determinism="platform")
    return spec, method, ppo, hints_artifact


def train_checkpoint(home: str | Path, config: TrainConfig, hints: str | None = None, workers: int | None = None,
                     progress: Callable[[CurveRow, dict[str, float]], None] | None = None) -> StageResult:
    """Train ``config.method`` and write (or find) its checkpoint artifact.

    Args:
        hints: hints artifact id (required by hint methods, ignored by the others).
        workers: env processes simulating at once (default: all envs); never changes the result.
        progress: called after every update with the curve row and the hint shares of that update.
    """
    from hcrmp_data.rl.envs import EnvSpec
    from hcrmp_data.store import Store

    if config.iterations:
        return _reflection_rounds(home, config, hints, workers, progress)
    spec, method, ppo, hints_artifact = train_spec(home, config, hints)
    store = Store(home)
    home_str = str(store.home)
    scm = spec.config["scm"] or {}
    _check_workers(workers, ppo.n_envs)
    timings: dict[str, Any] = {}

    def fill(writer: Any) -> None:
        run_dir = writer.dir / "run"  # per-update checkpoints and lookups; removed before the manifest
        run_dir.mkdir(parents=True, exist_ok=True)
        last = run_dir / "last"
        policy_done = (writer.dir / "policy" / "checkpoint.json").is_file()
        if not policy_done:
            start_update = _completed_updates(last)
            for part in [*run_dir.glob("lookups-*.parquet"), *run_dir.glob("outcomes-*.json")]:
                if int(part.stem.split("-")[1]) > start_update:
                    part.unlink()
            specs = [EnvSpec(method.name, config.scenario, config.density, config.seed, index=i, n_envs=ppo.n_envs,
                             total_steps=ppo.n_updates * ppo.batch_size, steps_done=start_update * ppo.batch_size,
                             episode_base=start_update * ppo.batch_size, hint_period=config.hint_period,
                             hints=str(hints_artifact.path) if hints_artifact is not None else None,
                             home=home_str, cache=scm, max_agents=config.max_agents,
                             demo_starts=config.demo_starts, demo_horizon=config.demo_horizon,
                             stuck_limit=config.stuck_limit, timeout_penalty=config.timeout_penalty)
                     for i in range(ppo.n_envs)]
            semantic = config.semantic_embedder if method.reward == "semantic" else None

            def report(row: CurveRow, shares: dict[str, float]) -> None:
                timings.setdefault("steps_per_s", []).append(row.steps_per_s)
                if progress is not None:
                    progress(row, shares)

            t0 = time.perf_counter()
            args = (ppo, specs, method.name, semantic, workers, run_dir, start_update > 0)
            if ppo.n_envs == 1:  # the learner moves into the env's worker: no per-step IPC
                _train_in_child(args, report)
            else:
                _run_training(*args, in_process=False, report=report)
            timings["wall_s"] = time.perf_counter() - t0
            _write_policy(last, writer.dir / "policy", method, config)
        _finish(writer, run_dir, method, config, ppo, hints_artifact, timings, store.home / "tensorboard" / spec.id)

    artifact, created = store.build(spec, fill)
    return StageResult(artifact, created, dict(artifact.summary))


def reflect_weights(weights: np.ndarray, factors: dict[str, float]) -> np.ndarray:
    """Reward weights ``[N, 3]`` times the reflection's per-component factors, renormalised onto the simplex."""
    w = np.asarray(weights, np.float64) * np.array([factors[c] for c in COMPONENTS])
    return w / w.sum(axis=1, keepdims=True)


def reflect_hints(home: str | Path, hints: Artifact, checkpoint: Artifact, round_: int) -> Artifact:
    """A new hints version: ``hints`` with every parsed hint's weights revised from ``checkpoint``'s outcomes.

    Its inputs are the old hints, the checkpoint whose statistics were fed back, and the KB, so the
    lineage of every round is in the store; the rows are otherwise unchanged (raw weights included).
    """
    import pyarrow as pa

    import hcrmp_data.hints.schemas  # noqa: F401  (the hints table schema checks the rows)
    from hcrmp_data.hints.reflection import RULE, RULE_RATE, backend_of, reflect
    from hcrmp_data.store import ArtifactSpec, Store

    outcomes = dict(checkpoint.summary.get("outcomes") or {})
    table = hints.table("hints")
    parsed = np.asarray(table.column("parsed").to_pylist(), dtype=bool)
    old = np.array([[np.nan if v is None else v for v in table.column(c).to_pylist()] for c in COMPONENTS]).T
    mean = {c: float(np.mean(old[parsed, j])) if parsed.any() else 1.0 / 3 for j, c in enumerate(COMPONENTS)}
    answer = reflect(backend_of(dict(hints.config)), outcomes, mean, round_)
    new = reflect_weights(np.where(parsed[:, None], old, 1.0), answer.factors)
    for j, c in enumerate(COMPONENTS):
        values = [float(new[i, j]) if parsed[i] else None for i in range(len(parsed))]
        table = table.set_column(table.schema.get_field_index(c), c, pa.array(values, pa.float64()))
    reflection = {"round": round_, "rule": RULE, "rate": RULE_RATE, "of": hints.id, "checkpoint": checkpoint.id,
                  "outcomes": outcomes, **answer.to_dict()}
    config = {**hints.config, "reflection": reflection}
    inputs = (hints.id, checkpoint.id, *(i for i in hints.inputs if i.startswith("kb-")))
    spec = ArtifactSpec(kind="hints", format_version=HINTS_FORMAT, impl_version=1, config=config, inputs=inputs,
                        determinism="platform")

    def fill(writer: Any) -> None:
        writer.write_table("hints", table, sort_by=[("prompt_hash", "ascending"), ("sample", "ascending")])
        writer.set_summary({**dict(hints.summary), "reflection": reflection})

    artifact, _ = Store(home).build(spec, fill)
    return artifact


def _reflection_rounds(home: str | Path, config: TrainConfig, hints: str | None, workers: int | None,
                       progress: Callable[[CurveRow, dict[str, float]], None] | None) -> StageResult:
    """llm-reward --iterations K: train, feed the outcomes back, train on the revised hints; K times."""
    from hcrmp_data.store import Store

    store = Store(home)
    one_round = dataclasses.replace(config, iterations=0)
    rounds: list[dict[str, Any]] = []
    ref = hints
    for r in range(config.iterations + 1):
        result = train_checkpoint(home, one_round, ref, workers=workers, progress=progress)
        rounds.append({"round": r, "hints": result.summary.get("hints"), "checkpoint": result.artifact.id,
                       "outcomes": result.summary.get("outcomes")})
        if r < config.iterations:
            revised = reflect_hints(home, open_hints(store, str(ref), get_method(config.method)), result.artifact,
                                    r + 1)
            ref = revised.id
    return StageResult(result.artifact, result.created, {**result.summary, "rounds": rounds})


def _run_training(ppo: PPOConfig, specs: Sequence[Any], method_name: str, semantic: str | None,
                  workers: int | None, run_dir: Path, resume: bool, *, in_process: bool,
                  report: Callable[[CurveRow, dict[str, float]], None]) -> None:
    """``ppo.train`` over the specs' envs; after each update the lookups are drained into ``run_dir``."""
    from hcrmp_data.rl.envs import env_fns, make_worker_envs
    from hcrmp_data.rl.ppo import train

    method = get_method(method_name)
    holder: dict[str, Any] = {}

    def make_envs(fns: Sequence[Any]) -> Any:
        holder["envs"] = make_worker_envs(fns, workers, semantic, in_process=in_process)
        return holder["envs"]

    def on_update(row: CurveRow) -> None:
        counts: dict[str, int] = {}
        for env_counts in holder["envs"].call("drain_outcomes"):
            for k, v in env_counts.items():
                counts[k] = counts.get(k, 0) + v
        part = run_dir / f"outcomes-{row.update:06d}.json"
        part.with_suffix(".partial").write_text(json.dumps(counts, sort_keys=True))
        part.with_suffix(".partial").rename(part)
        report(row, _drain(holder["envs"], run_dir, row.update) if method.needs_hints else {})

    train(ppo, env_fns(specs), weight_fn=_hint_weights if method.weights == "hint" else None,
          checkpoint_dir=run_dir, resume=resume, on_update=on_update, make_envs=make_envs)


def _child_main(args: tuple[Any, ...], queue: Any) -> None:
    """The spawned learner process of a one-env run: the env lives here, libsumo never in the parent."""
    exit_with_parent()
    try:
        _run_training(*args, in_process=True, report=lambda row, shares: queue.put(("update", row, shares)))
        queue.put(("done", None, None))
    except BaseException as exc:  # noqa: BLE001  (every failure goes back to the parent, which re-raises it)
        try:
            queue.put(("error", exc, None))
        except Exception:  # noqa: BLE001  (an unpicklable exception: send its text)
            queue.put(("error", HcrmpError(f"training failed: {type(exc).__name__}: {exc}"), None))


def _train_in_child(args: tuple[Any, ...], report: Callable[[CurveRow, dict[str, float]], None]) -> None:
    """Run ``_run_training`` in one spawned process (same bytes as async envs: tests/rl sync-vs-async)."""
    import queue as queue_mod

    ctx = get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_child_main, args=(args, q), daemon=True)
    proc.start()
    kind = ""
    try:
        while True:
            try:
                kind, payload, shares = q.get(timeout=1.0)
            except queue_mod.Empty:
                if not proc.is_alive():
                    raise HcrmpError(f"the training process died (exit code {proc.exitcode})") from None
                continue
            if kind == "update":
                report(payload, shares)
            elif kind == "error":
                raise payload
            else:
                break
    finally:
        if proc.is_alive() and kind != "done":
            proc.terminate()
        proc.join()


def _check_workers(workers: int | None, n_envs: int) -> None:
    if workers is not None and not 1 <= workers <= n_envs:
        raise ConfigError(f"--workers {workers}: give 1..{n_envs} (one SUMO process per env, libsumo's rule; "
                          f"fewer workers than envs step them in rotation)")


def _hint_weights(obs: np.ndarray, infos: dict[str, Any]) -> np.ndarray:
    """weight_fn: the lambda each env's hint wrapper has in force (``info["hint_weights"]``)."""
    w = np.asarray(infos["hint_weights"], dtype=np.float64)
    return w / w.sum(axis=1, keepdims=True)


def _completed_updates(last: Path) -> int:
    """Updates in the run's last checkpoint (0 without one)."""
    state = last / "state.json"
    if not (last / "manifest.json").is_file() or not state.is_file():
        return 0
    return int(json.loads(state.read_text())["progress"]["update"])


def _drain(envs: Any, run_dir: Path, update: int) -> dict[str, float]:
    """Pull every env's new lookups, store them as this update's part, return the outcome shares."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [t for t in envs.call("drain_lookups") if t is not None]
    if not tables:
        return {}
    table = pa.concat_tables(tables)
    tmp = run_dir / f"lookups-{update:06d}.parquet.partial"
    pq.write_table(table, tmp)
    tmp.rename(run_dir / f"lookups-{update:06d}.parquet")
    return _shares(table)


def _shares(table: pa.Table) -> dict[str, float]:
    outcomes = table.column("outcome").to_pylist()
    n = max(len(outcomes), 1)
    shares = dict.fromkeys(OUTCOME_COLUMNS.values(), 0.0)
    for outcome, column in OUTCOME_COLUMNS.items():
        shares[column] += outcomes.count(outcome) / n
    return shares


def _write_policy(last: Path, target: Path, method: Method, config: TrainConfig) -> None:
    """The final checkpoint, with wall-clock fields zeroed so its bytes depend only on the inputs."""
    from hcrmp_data.rl.checkpoint import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(last)
    progress = dict(ckpt.progress)
    progress["curve"] = [{**row, "steps_per_s": 0.0} for row in progress["curve"]]
    progress["method"] = method.name
    progress["hint_dim"] = method.hint_dim
    save_checkpoint(target, config=ckpt.config, model=ckpt.model, optimizer=ckpt.optimizer, rng=ckpt.rng,
                    progress=progress, manifest_name="checkpoint.json")  # manifest.json names are the store's


def _finish(writer: Any, run_dir: Path, method: Method, config: TrainConfig, ppo: PPOConfig,
            hints_artifact: Artifact | None, timings: dict[str, Any], tensorboard_dir: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hcrmp_data.rl.checkpoint import load_checkpoint
    from hcrmp_data.sim.observation import obs_size

    ckpt = load_checkpoint(writer.dir / "policy")
    names = list(method.reward_components) or ["reward"]
    rows = [dict(r) for r in ckpt.progress["curve"]]
    parts = {int(p.stem.split("-")[1]): p for p in run_dir.glob("lookups-*.parquet")} if run_dir.exists() else {}
    per_update = {u: _shares(pq.read_table(p)) for u, p in sorted(parts.items())}
    outcome_parts = {int(p.stem.split("-")[1]): json.loads(p.read_text())
                     for p in run_dir.glob("outcomes-*.json")} if run_dir.exists() else {}
    flat = []
    for r in rows:
        out: dict[str, Any] = {}
        for key, value in r.items():
            if key == "steps_per_s":
                continue
            if isinstance(value, list):
                out.update({f"{key}/{n}": float(v) for n, v in zip(names, value, strict=True)})
            else:
                out[key] = value
        shares = per_update.get(int(r["update"]), {})
        out.update({c: float(shares.get(c, math.nan)) for c in OUTCOME_COLUMNS.values()})
        ended = outcome_parts.get(int(r["update"]), {})
        n_ended = sum(ended.values())
        out.update({f"share_{o}": (ended.get(o, 0) / n_ended if n_ended else math.nan) for o in EPISODE_OUTCOMES})
        flat.append(out)
    curve = pa.Table.from_pylist(flat)
    if not writer.has_table("curve"):
        writer.write_table("curve", curve, sort_by=[("update", "ascending")])
    if method.needs_hints and not writer.has_table("lookups"):
        from hcrmp_data.hints.schemas import LOOKUPS, arrow_schema

        tables = [pq.read_table(parts[u]) for u in sorted(parts)]
        lookups = pa.concat_tables(tables) if tables else arrow_schema(LOOKUPS).empty_table()
        writer.write_table("lookups", lookups, sort_by=[("run_seed", "ascending"), ("episode", "ascending"),
                                                        ("step", "ascending")])
        writer.write_table("misses", misses_table(lookups), sort_by=[("prompt_hash", "ascending")])
    writer.write_bytes("curve.png", curve_png(flat, method, OUTCOME_COLUMNS))
    layout = {"method": method.name, "raw_dim": obs_size(config.max_agents), "hint_dim": method.hint_dim,
              "obs_dim": obs_size(config.max_agents) + method.hint_dim, "max_agents": config.max_agents,
              "hint_features": (["scenario_vec(4)", "object_vec(9)"] if method.asr else [])
              + (["lambda(safety, efficiency, comfort)"] if method.weights_in_obs else []),
              "frames": ppo.network.frames, "critics": names}
    writer.write_json("layout.json", layout)
    lookups_total = writer.has_table("lookups")
    summary: dict[str, Any] = {
        "method": method.name, "paper_row": method.paper_row, "scenario": config.scenario, "density": config.density,
        "env_steps": int(ckpt.progress["env_steps"]), "updates": int(ckpt.progress["update"]),
        "final_mean_return": last_finite([r["mean_return"] for r in rows]),
        "steps_per_s": float(np.mean(timings["steps_per_s"])) if timings.get("steps_per_s") else None,
        "wall_s": timings.get("wall_s"),
        "hints": hints_artifact.id if hints_artifact is not None else None,
        "outcomes": {o: sum(p.get(o, 0) for p in outcome_parts.values()) for o in EPISODE_OUTCOMES},
        "tensorboard": write_tensorboard(tensorboard_dir, flat),
    }
    if method.needs_hints and lookups_total:
        all_parts = [pq.read_table(parts[u]) for u in sorted(parts)]
        if all_parts:
            everything = pa.concat_tables(all_parts)
            summary["scm"] = {"lookups": everything.num_rows, "shares": _shares(everything),
                              "misses": len(set(everything.filter(_is_miss(everything)).column("prompt_hash")
                                                .to_pylist()))}
    writer.set_summary(summary)
    if run_dir.exists():
        shutil.rmtree(run_dir)


def _is_miss(table: pa.Table) -> Any:
    import pyarrow as pa
    import pyarrow.compute as pc

    return pc.is_in(table.column("outcome"), value_set=pa.array(["miss->fallback", "miss->default"]))


def misses_table(lookups: pa.Table) -> pa.Table:
    """Distinct missed conditions with their counts (hints.schemas.MISSES), for ``gen-hints --top-up``."""
    import pyarrow as pa

    from hcrmp_data.hints.conditions import Condition
    from hcrmp_data.hints.schemas import MISSES, arrow_schema

    missed = lookups.filter(_is_miss(lookups)).select(["prompt_hash", "condition_key"]).to_pylist()
    counts: dict[str, list[Any]] = {}
    for row in missed:
        entry = counts.setdefault(row["prompt_hash"], [row["condition_key"], 0])
        entry[1] += 1
    items = sorted(counts.items())
    cols = {"prompt_hash": [k for k, _ in items], "condition_key": [v[0] for _, v in items],
            "condition_json": [Condition.from_key(v[0]).canonical_json() for _, v in items],
            "count": [v[1] for _, v in items]}
    schema = arrow_schema(MISSES)
    return pa.table([pa.array(cols[f.name], type=f.type) for f in schema], schema=schema)


__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_IMPL", "EPISODE_OUTCOMES", "HINTS_FORMAT", "OUTCOME_COLUMNS",
           "TRAIN_COMMAND", "misses_table", "open_hints", "reflect_hints", "reflect_weights", "resolve_ppo",
           "resolve_scm", "train_checkpoint", "train_spec"]

"""``export-minari``: a rollout's episodes as a Minari dataset, for offline-RL code (``minari.load_dataset``).

What goes where (Minari's episode layout: N steps, N + 1 observations):

* ``observations[t]``, t < N: ``steps.obs`` of step t (s_t, the env's ``Box(104)`` float32 vector,
  named by ``hcrmp_data.sim.observation.obs_fields``).
* ``observations[N]``: the final observation, which a rollout does not store. With ``final_obs="replay"``
  each episode is replayed in a SUMO worker from its stored seed and actions, every replayed
  observation, reward and end flag is checked against the stored ones, and the last observation is
  taken; ``final_obs="nan"`` stores NaN instead.
* ``actions``, ``rewards``, ``terminations``, ``truncations``: copies of the ``steps`` columns
  ``action_throttle``/``action_steer``, ``reward``, ``terminated``, ``truncated``.
* ``infos["reward_<component>"]``: the reward components; index t + 1 is step t (index 0, the reset, NaN).
* Episode metadata: ``seed`` (Minari's: what ``env.reset(seed=...)`` got), ``hcrmp_episode``, ``sumo_seed``,
  ``outcome``. Dataset metadata: ``hcrmp_rollout``, ``hcrmp_rollout_content_hash``, ``hcrmp_data_version``
  and the rest of the ``hcrmp_*`` keys; ``env_spec`` for ``dataset.recover_environment()``.

The dataset lands at ``ROOT/<dataset id>/data`` with ``ROOT`` = ``HOME/exports/minari`` unless given;
``ROOT`` is a Minari datasets folder: ``MINARI_DATASETS_PATH=ROOT`` makes ``minari.load_dataset(id)``
find it. It is built in a hidden temp folder under ``ROOT`` and renamed into place.

Example::

    from hcrmp_data.export.minari_dataset import export_minari

    result = export_minari(home, "rollout-1a2b")            # hcrmp/trilemma-medium-v0 for a trilemma/medium rollout
    import minari
    dataset = minari.MinariDataset(result.path)
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import uuid
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.export.episodes import open_rollout
from hcrmp_data.names import COMPONENTS as REWARD_COMPONENTS

if TYPE_CHECKING:
    import numpy as np

    from hcrmp_data.store import Artifact

EXPORT_VERSION = 1  # what this module writes (layout above); part of "is it the same dataset"
EXPORTS_DIR = "exports"
MINARI_DIR = "minari"  # HOME/exports/minari: the default Minari datasets folder
DATA_FORMAT = "arrow"  # Minari's pyarrow storage (its hdf5 storage would need h5py)
NAMESPACE = "hcrmp"
FINAL_OBS = ("replay", "nan")
INSTALL_HINT = "install the minari extra: pip install 'hcrmp-data[minari]'"
DATASETS_ENV = "MINARI_DATASETS_PATH"
# The "same dataset" test: an existing dataset with these metadata values is this export.
SOURCE_KEYS = ("hcrmp_rollout", "hcrmp_rollout_content_hash", "hcrmp_export_version", "hcrmp_final_observation")
_STEP_COLUMNS = ["episode", "step", "obs", "action_throttle", "action_steer", "reward",
                 *[f"reward_{c}" for c in REWARD_COMPONENTS], "terminated", "truncated"]
# Minari warns about metadata we have no value for (no e-mail, no public code link); nothing to fix.
_QUIET = (r"`code_permalink` is set to None", r"`author_email` is set to None", r"env_spec is None")


@dataclass(frozen=True)
class MinariResult:
    """The dataset written (or found already there): its id, data folder and size."""

    dataset_id: str
    path: Path  # ROOT/<dataset id>/data: what ``minari.MinariDataset(path)`` opens
    root: Path  # the Minari datasets folder (MINARI_DATASETS_PATH for ``minari.load_dataset``)
    rollout: str
    episodes: int
    steps: int
    created: bool  # False: the same export was already there, nothing was written

    def to_json(self) -> dict[str, Any]:
        return {"dataset_id": self.dataset_id, "path": str(self.path), "episodes": self.episodes,
                "steps": self.steps, "rollout": self.rollout, "root": str(self.root), "created": self.created}


@dataclass
class _Episode:
    """One rollout episode as Minari wants it (``obs`` has the N stored rows; the final one is added)."""

    episode: int
    seed: int
    sumo_seed: int
    outcome: str
    obs: np.ndarray  # (N, obs_dim) float32: s_0 .. s_{N-1}
    actions: np.ndarray  # (N, 2) float32
    rewards: np.ndarray  # (N,) float32
    components: dict[str, np.ndarray]  # reward component -> (N,) float32
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool


def default_root(home: str | Path) -> Path:
    """``HOME/exports/minari``: the Minari datasets folder exports go to by default."""
    return Path(home) / EXPORTS_DIR / MINARI_DIR


def default_dataset_id(scenario: str, density: str) -> str:
    """``hcrmp/<scenario>-<density>-v0`` (underscores become hyphens, as in Minari's own ids)."""
    return f"{NAMESPACE}/{scenario.replace('_', '-')}-{density}-v0"


def check_dataset_id(dataset_id: str) -> str:
    """``dataset_id`` if Minari accepts it as ``namespace/name-vN``, else an error saying the form."""
    from minari.dataset.minari_dataset import parse_dataset_id

    example = default_dataset_id("trilemma", "medium")
    try:
        namespace, _name, _version = parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # TypeError: Minari's parser on an id without -vN
        raise HcrmpError(f"--dataset-id {dataset_id!r}: Minari ids look like namespace/name-vN "
                         f"(letters, digits, - and _), e.g. {example}") from None
    if namespace is None:
        raise HcrmpError(f"--dataset-id {dataset_id!r}: give a namespace, e.g. {example}")
    return dataset_id


def _import_minari() -> Any:
    try:
        import minari
    except ImportError:
        raise HcrmpError(f"export-minari needs the minari package: {INSTALL_HINT}") from None
    return minari


def export_minari(home: str | Path, rollout: str, out: str | Path | None = None, dataset_id: str | None = None,
                  *, force: bool = False, final_obs: str = "replay") -> MinariResult:
    """Write every episode of rollout ``rollout`` as the Minari dataset ``dataset_id`` under ``out``.

    Args:
        home: the hcrmp-data output root holding the rollout.
        rollout: rollout artifact id, unique prefix or directory.
        out: the Minari datasets folder (default ``HOME/exports/minari``).
        dataset_id: ``namespace/name-vN`` (default ``hcrmp/<scenario>-<density>-v0``).
        force: rebuild even when a dataset of that id exists (replacing it, whatever it was made from).
        final_obs: ``replay`` (rebuild s_N in a SUMO worker, checked step by step) or ``nan``.

    Returns:
        What is there now; ``created`` is False when the same export already existed (nothing rewritten).
    """
    minari = _import_minari()
    from hcrmp_data import __version__
    from hcrmp_data.store import Store

    if final_obs not in FINAL_OBS:
        raise HcrmpError(f"--final-obs {final_obs!r}: choose one of {', '.join(FINAL_OBS)}")
    home = Path(home)
    artifact = open_rollout(Store(home), rollout)
    episodes = _read_episodes(artifact)
    scenario, density, policy = _one_cell(artifact)
    dataset_id = check_dataset_id(dataset_id or default_dataset_id(scenario, density))
    root = Path(out) if out is not None else default_root(home)
    target = root / dataset_id
    source = {"hcrmp_rollout": artifact.id, "hcrmp_rollout_content_hash": artifact.manifest["content_hash"],
              "hcrmp_export_version": EXPORT_VERSION, "hcrmp_final_observation": final_obs}
    n_steps = sum(len(e.rewards) for e in episodes)
    result = MinariResult(dataset_id, target / "data", root, artifact.id, len(episodes), n_steps, True)
    if target.exists() and not force:
        found = _existing_source(target)
        if found == source:
            return dataclasses.replace(result, created=False)
        what = "is not an export of an hcrmp-data rollout"
        if found:
            what = (f"was exported from {found['hcrmp_rollout']} (export version {found['hcrmp_export_version']}, "
                    f"{found['hcrmp_final_observation']} final observations)")
        raise HcrmpError(f"{target}: Minari dataset {dataset_id} exists and {what}; pass --force to replace "
                         f"it, or choose another --dataset-id (e.g. {_next_version(root, dataset_id)})")

    from hcrmp_data.sim.observation import spaces

    obs_space, act_space = spaces()
    width = int(obs_space.shape[0])
    if episodes[0].obs.shape[1] != width:
        raise HcrmpError(f"{artifact.id}: stored observations have {episodes[0].obs.shape[1]} entries, the env's "
                         f"Box has {width}: this export reads rollouts of the default vector env only")
    finals = (_replay_finals(home, artifact.id, scenario, density, episodes) if final_obs == "replay"
              else [_nan_obs(width) for _ in episodes])

    root.mkdir(parents=True, exist_ok=True)
    tmp_root = root / f".tmp-{uuid.uuid4().hex[:12]}"
    try:
        with _datasets_path(tmp_root), warnings.catch_warnings():
            for message in _QUIET:
                warnings.filterwarnings("ignore", message=message, category=UserWarning)
            buffers = [_buffer(ep, final) for ep, final in zip(episodes, finals, strict=True)]
            env_spec = _env_spec(scenario, density)
            dataset = minari.create_dataset_from_buffers(
                dataset_id, buffers, observation_space=obs_space, action_space=act_space, eval_env=env_spec,
                algorithm_name=policy, author="hcrmp-data", requirements=[f"hcrmp-data=={__version__}"],
                description=_description(artifact, scenario, density, policy, len(episodes), n_steps, final_obs),
                data_format=DATA_FORMAT)
            storage = dataset.storage
            # env_spec (no env is made here: constructing one would touch the home's log folder)
            storage.update_metadata({"env_spec": env_spec.to_json(), **source, **_extra_metadata(
                artifact, scenario, density, policy, __version__)})
            storage.update_episode_metadata(
                [{"hcrmp_episode": ep.episode, "sumo_seed": ep.sumo_seed, "outcome": ep.outcome} for ep in episodes],
                list(range(len(episodes))))
        _move_into_place(tmp_root, root, dataset_id, replace=target.exists())
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return result


# -- reading the rollout ---------------------------------------------------------------------------------


def _read_episodes(artifact: Artifact) -> list[_Episode]:
    """Every episode of the rollout, checked: steps 0..N-1 in order, one end flag, on the last step only."""
    import numpy as np
    import pyarrow.compute as pc

    meta = sorted(artifact.table("episodes").to_pylist(), key=lambda r: r["episode"])
    if [r["episode"] for r in meta] != list(range(len(meta))) or not meta:
        raise HcrmpError(f"{artifact.id}: episodes are not numbered 0..n-1; rebuild it with hcrmp-data rollout")
    steps = artifact.dataset("steps").to_table(columns=_STEP_COLUMNS).sort_by(
        [("episode", "ascending"), ("step", "ascending")])
    ep_col = steps.column("episode").to_numpy()
    bounds = np.searchsorted(ep_col, np.arange(len(meta) + 1), side="left")
    out = []
    for row, lo, hi in zip(meta, bounds[:-1], bounds[1:], strict=True):
        part = steps.slice(int(lo), int(hi - lo))
        e = int(row["episode"])

        def col(name: str, table: Any = part) -> np.ndarray:
            return np.asarray(table.column(name).to_numpy(zero_copy_only=False))

        n = part.num_rows
        if n == 0 or n != row["steps"] or not np.array_equal(col("step"), np.arange(n)):
            raise HcrmpError(f"{artifact.id}: episode {e} has {n} step rows, not steps 0..{row['steps'] - 1}; "
                             "the artifact is damaged (hcrmp-data verify)")
        term, trunc = col("terminated").astype(bool), col("truncated").astype(bool)
        ends = np.flatnonzero(term | trunc)
        if ends.tolist() != [n - 1] or bool(term[-1]) == bool(trunc[-1]):
            raise HcrmpError(f"{artifact.id}: episode {e} does not end exactly once, on its last step; "
                             "the artifact is damaged (hcrmp-data verify)")
        obs_list = part.column("obs").combine_chunks()
        obs = np.asarray(pc.list_flatten(obs_list).to_numpy(zero_copy_only=False), dtype=np.float32)
        out.append(_Episode(
            episode=e, seed=int(row["seed"]), sumo_seed=int(row["sumo_seed"]), outcome=str(row["outcome"]),
            obs=obs.reshape(n, -1), actions=np.stack([col("action_throttle"), col("action_steer")], axis=1),
            rewards=col("reward"), components={c: col(f"reward_{c}") for c in REWARD_COMPONENTS},
            terminated=term, truncated=trunc))
    return out


def _one_cell(artifact: Artifact) -> tuple[str, str, str]:
    """(scenario, density, policy) shared by every episode of the rollout."""
    cells = {(r["scenario"], r["density"], r["policy"]) for r in artifact.table("episodes").to_pylist()}
    if len(cells) != 1:
        raise HcrmpError(f"{artifact.id}: episodes of several scenarios/densities/policies: {sorted(cells)}")
    return next(iter(cells))


def _existing_source(target: Path) -> dict[str, Any] | None:
    """The source keys of the dataset at ``target``, or None when it is not one of our exports."""
    try:
        metadata = json.loads((target / "data" / "metadata.json").read_text())
    except (OSError, ValueError):
        return None
    if not all(k in metadata for k in SOURCE_KEYS):
        return None
    return {k: metadata[k] for k in SOURCE_KEYS}


def _next_version(root: Path, dataset_id: str) -> str:
    """The first ``-vN`` of ``dataset_id`` not taken under ``root``."""
    stem, _, version = dataset_id.rpartition("-v")
    n = int(version) + 1
    while (root / f"{stem}-v{n}").exists():
        n += 1
    return f"{stem}-v{n}"


# -- spaces, env spec, metadata --------------------------------------------------------------------------


def _env_spec(scenario: str, density: str) -> Any:
    """The registered env of the scenario with the rollout's density (``dataset.recover_environment()``)."""
    import gymnasium as gym

    from hcrmp_data.sim.registration import ENV_IDS, register_envs

    register_envs()
    spec = gym.spec(ENV_IDS[scenario])
    return dataclasses.replace(spec, kwargs={**spec.kwargs, "density": density})


def _description(artifact: Artifact, scenario: str, density: str, policy: str, episodes: int, steps: int,
                 final_obs: str) -> str:
    final = ("replayed from each episode's seed and actions (every step checked against the stored one)"
             if final_obs == "replay" else "NaN (not stored by the rollout)")
    return (f"{episodes} episodes ({steps} steps) of hcrmp-data's {scenario} driving condition at {density} traffic "
            f"density, driven by the {policy} policy; exported from rollout artifact {artifact.id} "
            f"({artifact.manifest['content_hash']}). Observations: the env's Box(104) vector "
            "(hcrmp_data.sim.observation.obs_fields); actions: throttle/brake and steering in [-1, 1]; rewards: the "
            "env's scalar reward, its components in infos reward_safety/efficiency/comfort (index t+1 = step t). "
            f"Final observations: {final}.")


def _extra_metadata(artifact: Artifact, scenario: str, density: str, policy: str, version: str) -> dict[str, Any]:
    return {"hcrmp_data_version": version, "hcrmp_scenario": scenario, "hcrmp_density": density,
            "hcrmp_policy": policy, "hcrmp_rollout_format_version": artifact.format_version,
            "hcrmp_reward_components": list(REWARD_COMPONENTS)}


def _nan_obs(width: int) -> np.ndarray:
    import numpy as np

    return np.full(width, np.nan, dtype=np.float32)


def _buffer(ep: _Episode, final: np.ndarray) -> Any:
    import numpy as np
    from minari.data_collector import EpisodeBuffer

    infos = {f"reward_{c}": [float("nan"), *ep.components[c].astype(np.float64).tolist()] for c in REWARD_COMPONENTS}
    return EpisodeBuffer(
        seed=ep.seed, observations=np.concatenate([ep.obs, final[None].astype(np.float32)]), actions=ep.actions,
        rewards=ep.rewards, terminations=ep.terminated, truncations=ep.truncated, infos=infos)


# -- writing ---------------------------------------------------------------------------------------------


@contextmanager
def _datasets_path(root: Path) -> Iterator[None]:
    """Point Minari's datasets folder at ``root`` for the duration (Minari reads it on every call)."""
    old = os.environ.get(DATASETS_ENV)
    os.environ[DATASETS_ENV] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(DATASETS_ENV, None)
        else:
            os.environ[DATASETS_ENV] = old


def _move_into_place(tmp_root: Path, root: Path, dataset_id: str, replace: bool) -> None:
    """Rename the finished dataset from the temp folder to ``root``; namespace files follow when missing."""
    built, target = tmp_root / dataset_id, root / dataset_id
    target.parent.mkdir(parents=True, exist_ok=True)
    for meta in sorted(tmp_root.rglob("namespace_metadata.json")):
        dest = root / meta.relative_to(tmp_root)
        if dest.parent.is_dir() and not dest.exists():
            shutil.copyfile(meta, dest)
    old = tmp_root / ".replaced"
    if replace:
        os.rename(target, old)
    try:
        os.rename(built, target)
    except OSError as exc:
        if replace:
            os.rename(old, target)
        raise HcrmpError(f"{target}: could not move the dataset into place ({exc}); another export of "
                         f"{dataset_id} may have finished meanwhile: rerun") from None


# -- the final observation: replay in a SUMO worker ------------------------------------------------------


@dataclass(frozen=True)
class _ReplayJob:
    scenario: str
    density: str
    log_dir: str
    episodes: list[_Episode]


def _replay_finals(home: Path, rollout_id: str, scenario: str, density: str,
                   episodes: list[_Episode]) -> list[np.ndarray]:
    """s_N of every episode, from a spawned worker (libsumo stays out of this process)."""
    from hcrmp_data.paths import logs_dir
    from hcrmp_data.workers import spawn_pool

    job = _ReplayJob(scenario, density, str(logs_dir(home)), episodes)
    with spawn_pool(1) as pool:
        finals, problems = pool.submit(replay_episodes, job).result()
    if problems:
        episode, problem = next(iter(problems.items()))
        raise HcrmpError(
            f"{rollout_id}: replaying episode {episode} from its seed and actions diverged from the stored data "
            f"({problem}), so its final observation cannot be rebuilt here (a rollout built on another platform: "
            "hcrmp-data show for its platform); export on the machine that built it, or pass --final-obs nan")
    return [finals[ep.episode] for ep in episodes]


def replay_episodes(job: _ReplayJob) -> tuple[dict[int, np.ndarray], dict[int, str]]:
    """Worker: step each episode's stored actions from its seed; its final observations and any divergence."""
    import numpy as np

    from hcrmp_data.rollout.worker import pin_env_threads
    from hcrmp_data.sim.registration import make_env

    pin_env_threads(1)
    env = make_env(job.scenario, job.density, log_dir=job.log_dir)
    finals: dict[int, np.ndarray] = {}
    problems: dict[int, str] = {}
    try:
        for ep in job.episodes:
            obs, _info = env.reset(seed=ep.seed)
            n = len(ep.rewards)
            for t in range(n):
                if not np.array_equal(np.asarray(obs, dtype=np.float32), ep.obs[t]):
                    problems[ep.episode] = f"observation of step {t}"
                    break
                obs, reward, terminated, truncated, _ = env.step(ep.actions[t])
                if np.float32(reward) != ep.rewards[t]:
                    problems[ep.episode] = f"reward of step {t}"
                    break
                if (terminated, truncated) != (bool(ep.terminated[t]), bool(ep.truncated[t])):
                    problems[ep.episode] = f"end flags of step {t}"
                    break
            else:
                finals[ep.episode] = np.asarray(obs, dtype=np.float32)
            if problems:
                break
    finally:
        env.close()
    return finals, problems

"""Run a policy over scenarios x densities and tabulate the paper's metrics.

Each (scenario, density) cell runs in a spawned worker process (libsumo: one simulation per
process, never imported in the parent). Episode seeds are derived from (seed, "drive", index), the
same for every cell and every policy, so tables of different policies are paired.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import METRIC_NAMES
from hcrmp_data.seeding import derive_seed
from hcrmp_data.sim.metrics import aggregate
from hcrmp_data.sim.scenarios import check_names
from hcrmp_data.workers import spawn_pool

POLICIES = ("scripted", "random")


@dataclass(frozen=True)
class DriveCell:
    """One table cell's work."""

    scenario: str
    density: str
    episodes: int
    seed: int
    policy: str
    log_dir: str


def expand(names: Iterable[str], allowed: tuple[str, ...], what: str) -> list[str]:
    """``all`` -> every allowed name; otherwise validate each name."""
    out: list[str] = []
    for name in names:
        if name == "all":
            out.extend(n for n in allowed if n not in out)
        elif name in allowed:
            if name not in out:
                out.append(name)
        else:
            raise ConfigError(f"unknown {what} {name!r}; choose from: all, {', '.join(allowed)}")
    return out


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """The episode seeds every cell of a drive uses."""
    return [derive_seed(seed, "drive", i) for i in range(episodes)]


def play_episode(env: Any, act: Callable[[Any], Any], **reset: Any) -> tuple[dict, int]:
    """Reset ``env`` with ``reset`` (``seed=`` or ``options=``), act until the episode ends.

    Returns the last step's info (``outcome``, ``metrics``) and the number of steps taken. The one
    episode loop of every policy that is not learning (``drive``, the learn bench's references).
    """
    obs, _ = env.reset(**reset)
    steps, done, info = 0, False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        steps += 1
        done = terminated or truncated
    return info, steps


def run_cell(cell: DriveCell) -> dict:
    """Run one cell's episodes in this process; returns its table row and per-episode metrics."""
    import numpy as np

    from hcrmp_data.sim.registration import make_env
    from hcrmp_data.sim.scripted import ScriptedDriver

    env = make_env(cell.scenario, cell.density, log_dir=cell.log_dir)
    driver = ScriptedDriver()
    action_rng = np.random.default_rng(derive_seed(cell.seed, "random-policy", cell.scenario, cell.density))
    episodes = []
    try:
        if cell.policy == "scripted":
            act = driver
        else:
            def act(_obs: Any) -> Any:
                return action_rng.uniform(-1.0, 1.0, size=2).astype(np.float32)
        for ep_seed in episode_seeds(cell.seed, cell.episodes):
            driver.reset()
            info, _ = play_episode(env, act, seed=ep_seed)
            episodes.append({"seed": ep_seed, "outcome": info["outcome"], **info["metrics"]})
    finally:
        env.close()
    row = {"scenario": cell.scenario, "density": cell.density, "episodes": cell.episodes, **aggregate(episodes)}
    return {"row": row, "episodes": episodes}


def drive(scenarios: list[str], densities: list[str], episodes: int, seed: int, policy: str, log_dir: Path,
          workers: int = 2, progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Table rows (SR/CR in percent) for every scenario x density, in input order."""
    if policy not in POLICIES:
        raise ConfigError(f"unknown policy {policy!r}; choose one of: {', '.join(POLICIES)}")
    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    cells = []
    for s in scenarios:
        for d in densities:
            check_names(s, d)
            cells.append(DriveCell(s, d, episodes, seed, policy, str(log_dir)))
    results: dict[tuple[str, str], dict] = {}
    with spawn_pool(max(1, min(workers, len(cells)))) as pool:
        futures = {pool.submit(run_cell, c): c for c in cells}
        for fut in as_completed(futures):
            cell = futures[fut]
            results[(cell.scenario, cell.density)] = fut.result()
            if progress:
                progress(results[(cell.scenario, cell.density)]["row"])
    return [results[(c.scenario, c.density)]["row"] for c in cells]


def format_table(rows: list[dict]) -> str:
    """A Markdown table of drive rows."""
    head = "| scenario | density | episodes | " + " | ".join(METRIC_NAMES) + " |"
    sep = "|" + "---|" * (3 + len(METRIC_NAMES))
    lines = [head, sep]
    for r in rows:
        vals = " | ".join(f"{r[m]:.1f}" if m in ("SR", "CR", "TD") else f"{r[m]:.2f}" for m in METRIC_NAMES)
        lines.append(f"| {r['scenario']} | {r['density']} | {r['episodes']} | {vals} |")
    return "\n".join(lines)


__all__ = ["drive", "expand", "format_table", "run_cell"]

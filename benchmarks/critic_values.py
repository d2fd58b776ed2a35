"""Each critic's value along a checkpoint's evaluation episodes: where a policy stands, what its critics expect.

Replays the first ``--episodes`` of the checkpoint's evaluation episodes (the same plan seeds, hints and
Semantic Cache draws as ``hcrmp-data eval``, actions at the Beta mean) and reads the critics on the
window the actor acts on. It answers "why does this policy stop?": if the critics value standing above
driving, the policy learned to stand; if not, the actor failed to follow them. Training divides every
critic's reward by a running scale (``ppo.normalize_reward``); the values are multiplied back by the
checkpoint's last scale, so they are in reward units and compare across runs.

    python benchmarks/critic_values.py --home H CHECKPOINT_ID [CHECKPOINT_ID ...] --episodes 20 --json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
import numpy as np
import torch

from hcrmp_data.names import COMPONENTS
from hcrmp_data.rl.advantages import ReturnScale
from hcrmp_data.rl.checkpoint import load_checkpoint
from hcrmp_data.rl.envs import make_learner_env
from hcrmp_data.rl.eval_stage import eval_env_spec, eval_seeds, open_checkpoint
from hcrmp_data.rl.policy import MeanPolicy, checkpoint_dir_of, load_policy
from hcrmp_data.store import Store

STANDING = 0.5  # m/s: below this the ego counts as standing


def critic_values(home: Path, ref: str, episodes: int) -> dict:
    """Outcomes, episode lengths, when each first stands, and the critics' mean values at the start,
    while driving and while standing."""
    ck = open_checkpoint(Store(home), ref)
    cfg = ck.config
    scenario, density = str(cfg["scenario"]), str(cfg["density"])
    policy = MeanPolicy(load_policy(ck.artifact.path))
    scale = _reward_scale(ck)
    env = make_learner_env(eval_env_spec(ck, scenario, str(home)))
    outcomes: dict[str, int] = {}
    first_stop: list[float | None] = []
    lengths: list[int] = []
    start, driving, standing = [], [], []
    try:
        for j, (seed, d) in enumerate(eval_seeds(scenario, density, episodes)):
            obs, info = env.reset(options={"episode_seed": seed, "density": d, "episode": j})
            policy.reset()
            t, done, stop = 0, False, None
            while not done:
                action = policy(obs)  # fills the window the critics read
                with torch.no_grad():
                    values = scale * policy.model.values(torch.from_numpy(policy.window[None]))[:, 0].numpy()
                speed = env.unwrapped.ego.speed
                if t == 0:
                    start.append(values)
                if speed < STANDING and t > 0:
                    stop = 0.1 * t if stop is None else stop
                    standing.append(values)
                else:
                    driving.append(values)
                obs, _, terminated, truncated, info = env.step(action)
                t += 1
                done = terminated or truncated
            outcomes[info["outcome"]] = outcomes.get(info["outcome"], 0) + 1
            first_stop.append(None if stop is None else round(stop, 1))
            lengths.append(t)
    finally:
        env.close()

    def mean(rows: list) -> dict[str, float] | None:
        return dict(zip(COMPONENTS, np.round(np.mean(rows, axis=0), 3).tolist(), strict=True)) if rows else None

    return {"checkpoint": ck.artifact.id, "method": ck.method.name, "scenario": scenario, "density": density,
            "train_seed": int(cfg["seed"]), "episodes": episodes, "reward_scale": round(scale, 4), "outcomes": outcomes,
            "steps": lengths, "first_standing_s": first_stop,
            "standing_step_share": round(len(standing) / (len(standing) + len(driving)), 3),
            "value_at_start": mean(start), "value_driving": mean(driving), "value_standing": mean(standing)}


def _reward_scale(ck: Any) -> float:
    """The running return scale training divided every critic's reward by at its end (1 without one)."""
    state = load_checkpoint(checkpoint_dir_of(ck.artifact.path), training_state=False).progress.get("return_scale")
    if not state:
        return 1.0
    scale = ReturnScale(len(state["returns"]), float(ck.config["ppo"]["gamma"]))
    scale.load(state)
    return scale.scale


@click.command()
@click.option("--home", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True,
              help="Store root that holds the checkpoints and their hints.")
@click.argument("checkpoints", nargs=-1, required=True)
@click.option("--episodes", type=click.IntRange(1), default=20, show_default=True,
              help="The first N of the checkpoint's evaluation episodes.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document.")
def main(home: Path, checkpoints: tuple[str, ...], episodes: int, as_json: bool) -> None:
    torch.set_num_threads(1)
    rows = [critic_values(home, ref, episodes) for ref in checkpoints]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        click.echo(f"{r['checkpoint']} {r['method']} {r['scenario']}/{r['density']} seed {r['train_seed']}: "
                   f"{r['outcomes']}, standing {r['standing_step_share']:.0%} of steps")
        for key in ("value_at_start", "value_driving", "value_standing"):
            click.echo(f"  {key}: {r[key]}")


if __name__ == "__main__":
    main()

"""Instructions per env step against raw libsumo, counted by valgrind: a load-independent cross-check
of ``hcrmp-data bench env`` on a shared machine.

    python benchmarks/env_instructions.py record SCENARIO EPISODES.json      # scripted episodes, 3 bench seeds
    valgrind --tool=callgrind --callgrind-out-file=/dev/null \\
        python benchmarks/env_instructions.py env SCENARIO EPISODES.json N     # N = 1 and 3
    (same with ``raw``)

Each replay first runs one untimed warm-up episode; (instructions at N=3 - at N=1) / (steps at N=3 -
steps at N=1) is the cost of one step, with everything that runs once per process cancelled out.
The env side replays the recorded actions, so the scripted driver's own work is not counted; the raw
side moves the ego along the recorded poses, as ``hcrmp-data bench env`` does.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from hcrmp_data.seeding import derive_seed
from hcrmp_data.sim.bench import WARM_UP_SEED, raw_episodes

SEEDS = [derive_seed(0, "bench", i) for i in range(3)]
LOG_DIR = "hcrmp-home/logs"


def record(scenario: str, path: str) -> None:
    from hcrmp_data.sim.bench import env_episode
    from hcrmp_data.sim.env import HcrmpDrivingEnv
    from hcrmp_data.sim.scripted import ScriptedDriver

    class Recording(ScriptedDriver):
        def __call__(self, obs):  # noqa: ANN001, ANN204
            action = super().__call__(obs)
            self.actions.append(action.tolist())
            return action

        def reset(self) -> None:
            super().reset()
            self.actions = []

    env = HcrmpDrivingEnv(scenario, "medium", log_dir=LOG_DIR)
    driver = Recording()
    episodes = {}
    for seed in [WARM_UP_SEED, *SEEDS]:
        trajectory = env_episode(env, driver, seed)["trajectory"]
        episodes[str(seed)] = {"actions": driver.actions, "trajectory": trajectory}
    with open(path, "w") as fh:
        json.dump(episodes, fh)


def replay_env(scenario: str, episodes: dict[str, list], n: int) -> int:
    from hcrmp_data.sim.env import HcrmpDrivingEnv

    env = HcrmpDrivingEnv(scenario, "medium", log_dir=LOG_DIR)
    steps = 0
    for k, seed in enumerate([WARM_UP_SEED, *SEEDS[:n]]):
        env.reset(seed=seed)
        for action in episodes[str(seed)]["actions"]:
            env.step(np.asarray(action, dtype=np.float32))
        steps += len(episodes[str(seed)]["actions"]) if k else 0
    env.close()
    return steps


def main() -> None:
    mode, scenario, path = sys.argv[1:4]
    if mode == "record":
        record(scenario, path)
        return
    n = int(sys.argv[4])
    with open(path) as fh:
        episodes = json.load(fh)
    if mode == "env":
        steps = replay_env(scenario, episodes, n)
    else:
        seeds = [WARM_UP_SEED, *SEEDS[:n]]  # the warm-up first, as replay_env; N=3 - N=1 cancels it
        trajectories = [episodes[str(s)]["trajectory"] for s in seeds]
        steps = raw_episodes(scenario, "medium", seeds, trajectories, LOG_DIR)["steps"] - len(trajectories[0]["poses"])
    print("STEPS", steps)


if __name__ == "__main__":
    main()

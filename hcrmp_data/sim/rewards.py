"""Reward components, one per critic of the multi-critic PPO (safety, efficiency, comfort).

The env reports each component in ``info["rewards"]`` and a scalar reward that is their weighted
sum ``sum_i w_i r_i`` with the weights of ``RewardWeights`` (all three required: a missing weight is
an error, never a silent zero). Components per 0.1 s step:

    safety      -0.1 * risk, where risk = clip((2 s - TTC) / 2 s, 0, 1) for the nearest visible agent
                ahead in the ego lane or, where the ego's lane ends (merging's acceleration lane), for
                that end, whichever is larger (no risk term on the step that ends by a crash)
    efficiency  0.1 * min(p, 2 - p) with p = progress along the road / (speed limit * dt), clipped at
                -0.1 (its peak 0.1 is at the speed limit)
    comfort     -0.01 * min(1, (a_long / 3)^2 + (jerk / 10)^2 + (a_lat / 3)^2), units m/s^2 and m/s^3
    + the task  a third of it in each component: a time cost of 0.02 every step, and on the last step
                -10 for a collision or leaving the road, +1 for reaching the goal (the env's summed
                reward gets the task in full)

The scales are chosen so that each term ranks behaviours the way a driver would:

* The terminal penalty outweighs everything a poor policy can collect by staying on the road, so
  leaving the road is never the easy way out of an episode.
* Comfort is at most a tenth of the best efficiency reward. A stochastic policy's throttle noise makes
  jerk, which saturates the comfort term; at the efficiency term's own size it would make every driving
  step cost about what it earns, while a car standing still pays nothing (no acceleration, no jerk), so
  standing still would be the optimum (docs/rl.md, "Learning to drive").
* Speeding does not pay: progress beyond the speed limit earns less, as much less as it is faster
  (a tent, as CARLA agents' target-speed terms). With progress merely capped at the limit a faster car
  loses nothing and reaches the goal sooner, and trained policies learn to drive 30-35 m/s on 25 m/s
  roads into the traffic ahead.
* The task is every critic's. Multi-critic methods weight the critics by lambda (Eq. 2). With the
  crash penalty in safety alone and the goal's bonus and the time cost in efficiency (version 5), an
  LLM's safety-heavy lambda (0.6-0.7) made a crash about 5 times dearer against progress and waiting
  5 times cheaper than ppo's summed reward does, and hcrmp learned to stop and wait for the time limit
  in 7 of 9 cells (docs/rl.md, "Version 6"). Shared, ``sum_i lambda_i r_i`` carries a third of the task
  whatever lambda is: lambda chooses how to drive (risk against progress against comfort), not
  whether to finish. Methods with one critic sum the components and see the same reward as before.
* Time costs: without the time cost a car standing still until the time limit pays nothing, and under
  a noisy policy that beats driving, which risks the terminal penalty. With it standing still costs
  0.02 per step, at most 0.02 / (1 - gamma) = 4 discounted at gamma 0.995: less than a crash, so a
  policy never prefers crashing to waiting, but waiting is not free. Training adds half of the crash's
  penalty at the time limit (``train.timeout_penalty``, rl.envs; version 8): a timeout fails the task.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from hcrmp_data.config import unknown_and_missing
from hcrmp_data.errors import ConfigError
from hcrmp_data.names import COMPONENTS

TERMINAL_PENALTY = 10.0  # the task's outcome on a collision or leaving the road (see the module docstring)
SUCCESS_BONUS = 1.0  # the task's outcome on reaching the goal
COMFORT_SCALE = 0.01  # the largest comfort penalty per step, a tenth of the best efficiency reward
TIME_COST = 0.02  # the task's cost per step, shared by the critics: driving slower than a fifth of the limit loses
# A change to any of them must bump the rollout, checkpoint and eval implementation versions, which put it in their ids


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the scalar reward; each critic still sees its own component."""

    safety: float  # weight of the safety component
    efficiency: float  # weight of the efficiency component
    comfort: float  # weight of the comfort component

    def __post_init__(self) -> None:
        for name in COMPONENTS:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or value != value or value < 0:
                raise ConfigError(f"reward weight {name!r} must be a number >= 0, got {value!r}")

    @classmethod
    def from_mapping(cls, weights: Mapping[str, float]) -> RewardWeights:
        """Build from a dict; a missing or unknown component is an error that names it."""
        unknown, missing = unknown_and_missing(weights, COMPONENTS)
        if unknown:
            raise ConfigError(f"unknown reward component {unknown!r}; components: {', '.join(COMPONENTS)}")
        if missing:
            raise ConfigError(f"reward weight {missing!r} is missing; give all of: {', '.join(COMPONENTS)}")
        return cls(**{c: float(weights[c]) for c in COMPONENTS})

    def combine(self, rewards: Mapping[str, float]) -> float:
        """The scalar reward: weighted sum of the components."""
        return (self.safety * rewards["safety"] + self.efficiency * rewards["efficiency"]
                + self.comfort * rewards["comfort"])


DEFAULT_WEIGHTS = RewardWeights(safety=1.0, efficiency=1.0, comfort=1.0)


def failure_shares() -> dict[str, float]:
    """The failure's penalty as each component carries it: a third of the task's -10 (module docstring)."""
    return {c: -TERMINAL_PENALTY / len(COMPONENTS) for c in COMPONENTS}


def components(*, collided: bool, off_road: bool, success: bool, risk: float, progress: float,
               speed_limit: float, dt: float, accel: float, jerk: float, lat_accel: float) -> dict[str, float]:
    """The three reward components of one step (see module docstring for the definitions)."""
    failed = collided or off_road
    task = -TIME_COST + (-TERMINAL_PENALTY if failed else (SUCCESS_BONUS if success else 0.0))
    task_third = task / len(COMPONENTS)
    safety = (0.0 if failed else -0.1 * risk) + task_third
    share = progress / (speed_limit * dt)  # 1.0 = driving at the speed limit
    efficiency = max(-0.1, 0.1 * min(share, 2.0 - share)) + task_third
    effort = (accel / 3.0) ** 2 + (jerk / 10.0) ** 2 + (lat_accel / 3.0) ** 2
    comfort = -COMFORT_SCALE * min(1.0, effort) + task_third
    return {"safety": safety, "efficiency": efficiency, "comfort": comfort}

"""Every ``--method`` of ``hcrmp-data train`` as a named, frozen config, and its row in the paper.

A method fixes *what the learner sees and optimises*: which critics, where lambda comes from, which
hint features are appended to the raw state, what the scalar reward is, and how traffic density is
scheduled. The PPO hyperparameters are shared by all methods (``default_ppo``), so a comparison
isolates the method. docs/rl.md ("Methods") has the table and each method's departures from its
original paper.

    method          paper row                               critics  lambda            obs + hints     reward
    ppo             Vanilla PPO (Tables 1-2)                1        -                 raw             env scalar
    mc-ppo          (none; isolates what the LLM adds)      3        fixed 1/3         raw             components
    hcrmp           HCRMP (Tables 1-3)                      3        hint (SCM)        raw+ASR+lambda  components
    hcrmp-no-asr    HCRMP w/o ASR (Table 3)                 3        hint (SCM)        raw+lambda      components
    hcrmp-no-csa    HCRMP w/o CSA (Table 3)                 3        hint, no-RAG art. raw+ASR+lambda  components
    hcrmp-no-scm    (none: the paper has no SCM row)        3        hint; late=1/3    raw+ASR+lambda  components
    llm-reward      AutoReward (iter=0 / iter=K)            1        -                 raw             lambda(hint).r
    vlm-reward      VLM-RL                                  1        -                 raw             env + semantic
    curriculum-ppo  E2ECLA                                  1        -                 raw             env scalar
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import COMPONENTS

ASR_DIM = 13  # 4 scenario-level + 9 object-level (hints.encoding)
WEIGHTS_DIM = len(COMPONENTS)  # lambda: one weight per reward component

# VLM-RL's contrastive language goals, rewritten for the condition text of ``hints.conditions.describe``.
POSITIVE_GOAL = ("Traffic flows smoothly: the road ahead is clear and the ego vehicle keeps a safe distance, "
                 "with no vehicle or pedestrian near its path.")
NEGATIVE_GOAL = ("A collision is imminent: a vehicle or a pedestrian is critical, right next to or in front "
                 "of the ego vehicle.")
SEMANTIC_SCALE = 0.1  # per-step semantic reward = scale * (cos(text, positive) - cos(text, negative))

# curriculum-ppo: the density of an episode by the share of the training budget already spent.
CURRICULUM: tuple[tuple[float, str], ...] = ((0.0, "low"), (1.0 / 3.0, "medium"), (2.0 / 3.0, "high"))


@dataclass(frozen=True)
class Method:
    """One ``--method``: what is fed to and optimised by the shared PPO core."""

    name: str  # the --method value
    paper_row: str  # the row of the paper's tables it reproduces ("" when the paper has none)
    critics: Literal[1, 3]  # 1: one critic on the scalar reward; 3: safety/efficiency/comfort critics
    weights: Literal["none", "equal", "hint"]  # lambda of A_int: none (1 critic), fixed 1/3, the hint's
    asr: bool  # append the hint's 4 + 9 ASR vectors to the raw state
    weights_in_obs: bool  # append lambda to the raw state (the paper: hints are input to actor and critics)
    needs_hints: bool  # reads a hints artifact through the Semantic Cache
    retrieval: bool | None  # the hints artifact must (True) / must not (False) use KB retrieval; None: any
    fallback: Literal["cache", "equal"]  # a late/missing hint: the SCM's nearest entry, or equal weights
    reward: Literal["env", "hint", "semantic"]  # scalar: env's, lambda(hint) . components, env + semantic
    density: Literal["fixed", "curriculum"]  # traffic density per episode: as asked, or the CURRICULUM
    summary: str  # one line for --help and docs

    @property
    def hint_dim(self) -> int:
        """Entries appended to the raw observation (before frame stacking)."""
        return (ASR_DIM if self.asr else 0) + (WEIGHTS_DIM if self.weights_in_obs else 0)

    @property
    def reward_components(self) -> tuple[str, ...]:
        return COMPONENTS if self.critics == 3 else ()


def _m(name: str, row: str, critics: Literal[1, 3], weights: Literal["none", "equal", "hint"], asr: bool,
       in_obs: bool, retrieval: bool | None, fallback: Literal["cache", "equal"],
       reward: Literal["env", "hint", "semantic"], density: Literal["fixed", "curriculum"], summary: str) -> Method:
    needs = weights == "hint" or reward == "hint" or asr
    return Method(name, row, critics, weights, asr, in_obs, needs, retrieval if needs else None, fallback, reward,
                  density, summary)


METHODS: dict[str, Method] = {m.name: m for m in (
    _m("ppo", "Vanilla PPO", 1, "none", False, False, None, "cache", "env", "fixed",
       "vanilla PPO: one critic on the env's summed reward, no hints"),
    _m("mc-ppo", "", 3, "equal", False, False, None, "cache", "env", "fixed",
       "multi-critic PPO with fixed equal weights (what the LLM weights add, isolated)"),
    _m("hcrmp", "HCRMP", 3, "hint", True, True, True, "cache", "env", "fixed",
       "the full method: ASR state + CSA weights through the Semantic Cache"),
    _m("hcrmp-no-asr", "HCRMP w/o ASR", 3, "hint", False, True, True, "cache", "env", "fixed",
       "ablation: no semantic state (lambda still an input)"),
    _m("hcrmp-no-csa", "HCRMP w/o CSA", 3, "hint", True, True, False, "cache", "env", "fixed",
       "ablation: hints generated with --no-retrieval (no KB passages, no anchoring)"),
    _m("hcrmp-no-scm", "", 3, "hint", True, True, True, "equal", "env", "fixed",
       "ablation: late and missing hints fall back to equal weights instead of the cache"),
    _m("llm-reward", "AutoReward (iter=0 / iter=K)", 1, "none", False, False, True, "cache", "hint", "fixed",
       "AutoReward-style: the hint's weights define the single scalar reward"),
    _m("vlm-reward", "VLM-RL", 1, "none", False, False, None, "cache", "semantic", "fixed",
       "VLM-RL-style: env reward + MiniLM similarity of the condition text to language goals"),
    _m("curriculum-ppo", "E2ECLA", 1, "none", False, False, None, "cache", "env", "curriculum",
       "E2ECLA-style: vanilla PPO through increasing density (low, medium, high by thirds)"),
)}


def get_method(name: str) -> Method:
    """The named method; an unknown name is an error listing the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise ConfigError(f"--method {name!r}: unknown method; choose one of {', '.join(METHODS)}") from None


def curriculum_density(progress: float) -> str:
    """The curriculum's density once ``progress`` (env steps / total steps, in [0, 1]) is spent."""
    density = CURRICULUM[0][1]
    for start, name in CURRICULUM:
        if progress >= start:
            density = name
    return density


__all__ = ["ASR_DIM", "COMPONENTS", "CURRICULUM", "METHODS", "Method", "WEIGHTS_DIM", "curriculum_density",
           "get_method"]

"""The offline LLM: a documented rule-based reasoner plus a calibrated hallucination model.

Reasoner (what a careful LLM would answer, from the condition and the prompt's passages):

* scenario class: the condition's topology class (overtaking, merging, emergency_obstacle,
  urban_pedestrian);
* critical agents: every occupied object category, criticality low/medium/high from its threat bin;
* weights: danger ``g`` = highest threat / 3, density ``d`` in {0, 1, 2}, then
  safety = 0.25 + 0.08 d + 0.40 g + 0.10 [lane ends within 60 m] + 0.10 [pedestrian visible],
  efficiency = 0.45 - 0.06 d - 0.25 g + 0.10 [ego below half the limit],
  comfort = 0.30 - 0.05 g (each floored at 0.05), normalised; with passages, blended 75/25 with the
  centre of the passages' combined prior. Sampling at temperature T > 0 draws the weights from a
  Dirichlet around them with concentration 40 / T, so samples of one condition differ.

Hallucination model (the paper: a state-of-the-art LLM was non-hallucinating on 57.95% of essential
driving tasks): each response hallucinates with probability ``rate`` = 0.4205 by default; the first
kind is drawn from ``kinds`` (weights over wrong_scenario, dropped_agent, misplaced_agent,
skewed_weights, inverted_weights; kinds that cannot apply, e.g. dropping an agent when there is none,
are left out of the draw so the rate stays exact), a second distinct kind with ``second_kind_prob``.
Latency: lognormal with median ``latency_median_ms`` and log-sd ``latency_sigma``, plus a stall of
U(2, 6) s with probability ``stall_prob`` (a server hiccup). Every draw comes from
``rng(seed, "surrogate", prompt_hash, sample)``: samples differ, replays are exact.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np

from hcrmp_data.hints.anchoring import prior_centre
from hcrmp_data.hints.backends import Reply, Request
from hcrmp_data.hints.conditions import OBJECT_CATEGORIES, Condition
from hcrmp_data.hints.config import HALLUCINATION_KINDS, SURROGATE_MODEL, SurrogateConfig
from hcrmp_data.hints.prompts import CRITICALITY_LABELS, SCENARIO_LABELS
from hcrmp_data.names import COMPONENTS
from hcrmp_data.seeding import rng

MODEL = SURROGATE_MODEL
def rule_weights(condition: Condition, priors: Sequence = ()) -> dict[str, float]:
    """The reasoner's weights for a condition (before sampling noise and hallucinations)."""
    f = condition.fields
    threats = condition.threats
    g = max(threats) / 3.0
    d = f["density"]
    ped = threats[OBJECT_CATEGORIES.index("pedestrian")] > 0
    safety = 0.25 + 0.08 * d + 0.40 * g + 0.10 * (f["lane_end"] == 2) + 0.10 * ped
    efficiency = 0.45 - 0.06 * d - 0.25 * g + 0.10 * (f["ego_speed"] <= 1)
    comfort = 0.30 - 0.05 * g
    raw = np.maximum([safety, efficiency, comfort], 0.05)
    w = raw / raw.sum()
    if priors:
        centre = prior_centre(priors)
        w = 0.75 * w + 0.25 * np.array([centre[a] for a in COMPONENTS])
    return dict(zip(COMPONENTS, (float(x) for x in w), strict=True))


def rule_agents(condition: Condition) -> list[tuple[str, str]]:
    """Every occupied category with its criticality (threat 1 low, 2 medium, 3 high)."""
    return [(c, CRITICALITY_LABELS[t - 1]) for c, t in zip(OBJECT_CATEGORIES, condition.threats, strict=True) if t]


_MIRROR = {"front": "rear", "rear": "front", "left": "right", "right": "left", "front_left": "front_right",
           "front_right": "front_left", "rear_left": "rear_right", "rear_right": "rear_left",
           "pedestrian": "front"}


class SurrogateBackend:
    """Deterministic stand-in for an LLM; ``temperature`` controls the spread of sampled weights."""

    name = "surrogate"

    def __init__(self, config: SurrogateConfig | None = None, temperature: float = 0.7, seed: int = 0) -> None:
        self.config = config or SurrogateConfig()
        self.temperature = temperature
        self.seed = seed
        self.model = MODEL

    def complete(self, requests: Sequence[Request]) -> list[Reply]:
        rules: dict[str, dict[str, float]] = {}  # the K samples of a condition share its rule weights
        out = []
        for r in requests:
            if r.prompt_hash not in rules:
                rules[r.prompt_hash] = rule_weights(r.condition, r.priors)
            out.append(self.answer(r, rules[r.prompt_hash]))
        return out

    def answer(self, request: Request, base: dict[str, float] | None = None) -> Reply:
        """One reply: JSON text, the drawn latency, and whether (and how) it hallucinated.

        ``base``: the condition's rule weights when the caller already has them (same value).
        """
        cfg = self.config
        g = rng(self.seed, "surrogate", request.prompt_hash, request.sample)
        cond = request.condition
        scenario = SCENARIO_LABELS[cond["scenario"]]
        agents = rule_agents(cond)
        if base is None:
            base = rule_weights(cond, request.priors)
        w = np.array([base[a] for a in COMPONENTS])
        if self.temperature > 0:
            w = g.dirichlet(np.maximum(w, 1e-3) * 40.0 / self.temperature)
        kinds: list[str] = []
        if g.random() < cfg.rate:
            kinds.append(self._draw_kind(g, len(agents), ()))
            if g.random() < cfg.second_kind_prob:
                left = len(agents) - (kinds[0] == "dropped_agent")  # what the second kind can act on
                extra = self._draw_kind(g, left, tuple(kinds))
                if extra:
                    kinds.append(extra)
        kinds = [k for k in kinds if k]  # "" when no configured kind can apply to this response
        for kind in kinds:
            if kind == "wrong_scenario":
                others = [s for s in SCENARIO_LABELS if s != scenario]
                scenario = others[int(g.integers(len(others)))]
            elif kind == "dropped_agent":
                order = sorted(range(len(agents)), key=lambda i: -CRITICALITY_LABELS.index(agents[i][1]))
                agents = [a for i, a in enumerate(agents) if i != order[0]]
            elif kind == "misplaced_agent":
                i = int(g.integers(len(agents)))
                agents[i] = (_MIRROR[agents[i][0]], agents[i][1])
            elif kind == "skewed_weights":
                src, dst = g.permutation(3)[:2]
                moved = w[src] * g.uniform(0.4, 0.8)
                w[src] -= moved
                w[dst] += moved
            elif kind == "inverted_weights":
                order = np.argsort(w, kind="stable")
                w = w.copy()
                w[order] = np.sort(w)[::-1]
        latency = cfg.latency_median_ms * math.exp(cfg.latency_sigma * g.standard_normal())
        if g.random() < cfg.stall_prob:
            latency += g.uniform(2000.0, 6000.0)
        rounded = _round_to_simplex(w)
        text = json.dumps({
            "scenario_class": scenario,
            "critical_agents": [{"direction": d, "criticality": c} for d, c in agents],
            "weights": dict(zip(COMPONENTS, rounded, strict=True)),
            "rationale": f"{scenario}; {len(agents)} critical agents",
        }, sort_keys=True)
        return Reply(text=text, latency_ms=round(latency, 3), hallucinated=bool(kinds),
                     hallucination_kinds=tuple(kinds))

    def _draw_kind(self, g: np.random.Generator, n_agents: int, taken: tuple[str, ...]) -> str:
        names = [k for k in HALLUCINATION_KINDS if k not in taken and self.config.kinds.get(k, 0.0) > 0
                 and (n_agents > 0 or k not in ("dropped_agent", "misplaced_agent"))]
        if not names:
            return ""
        p = np.array([self.config.kinds[k] for k in names], dtype=np.float64)
        return names[int(g.choice(len(names), p=p / p.sum()))]


def _round_to_simplex(w: np.ndarray, digits: int = 4) -> list[float]:
    """Round to ``digits`` decimals keeping the sum exactly representable as one (largest absorbs)."""
    w = np.clip(np.asarray(w, dtype=np.float64), 0.0, None)
    w = w / w.sum()
    r = [round(float(x), digits) for x in w]
    i = int(np.argmax(r))
    r[i] = round(1.0 - sum(r[j] for j in range(len(r)) if j != i), digits)
    return r

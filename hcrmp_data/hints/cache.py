"""The Semantic Cache Module (SCM): how training and evaluation replay pre-generated hints, offline.

The replay contract (docs/hints.md):

* At each hint period the run asks ``lookup(condition, episode, step)``. Which of the condition's K
  samples it gets, and the latency of that response, are drawn from ``rng(run seed, "scm", episode,
  step)``: the latency from the hints artifact's recorded latency distribution (all its rows),
  compared with the delivery window (default 1 s). So one condition is sometimes late, sometimes not.
* The memory bank is causal: it holds only hints this run has received in time (optionally
  pre-seeded from a named hints artifact, as history), one entry per condition key, keyed by the
  condition's structured vector (``conditions.condition_vector``); a newer delivery of the same
  condition replaces the entry's hint.
* A late, unparsable or missing hint is replaced by the nearest *other* entry in the bank: the
  request's own response is never in the bank (it was not delivered) and, by default
  (``exclude_same_condition``), neither is an earlier entry of the same condition used, so a fallback
  is always another condition's full hint (ASR vectors and anchored weights). An empty bank gives the
  fixed default hint.
* Every lookup is logged with its outcome (``delivered``, ``late->fallback``, ``invalid->fallback``,
  ``miss->fallback``, ``miss->default``: a missing hint on an empty bank, ``bank_empty->default``: a
  late or invalid one on an empty bank); ``write_tables`` puts the ``lookups`` and ``misses`` tables
  into the run's artifact, and ``gen-hints --top-up RUN_ID`` fills the misses.
* ``preseed`` names the replayed artifact itself as that history: its conditions are the LLM's
  answers from before the run (the rollout phase), so a miss falls back to the nearest of them.

No backend and no text embedding is called: a lookup is a dict access, two draws and, on a
fallback, one nearest-neighbour search.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.hints.bank import BankConfig, NearestBank
from hcrmp_data.hints.conditions import VECTOR_DIM, Condition, condition_from_obs, condition_vector
from hcrmp_data.hints.encoding import OBJECT_DIM, SCENARIO_DIM
from hcrmp_data.hints.prompts import TEMPLATE_VERSION
from hcrmp_data.names import COMPONENTS
from hcrmp_data.seeding import rng

if TYPE_CHECKING:
    import pyarrow as pa

    from hcrmp_data.store import Artifact

OUTCOMES: tuple[str, ...] = ("delivered", "late->fallback", "invalid->fallback", "miss->fallback",
                             "miss->default", "bank_empty->default")


@dataclass(frozen=True)
class CacheConfig:
    """Replay settings of a run (``[scm]`` of a pipeline file)."""

    window_ms: float = 1000.0  # delivery window: a response slower than this is late
    default_weights: tuple[float, float, float] = (0.5, 0.3, 0.2)  # safety, efficiency, comfort on an empty bank
    exclude_same_condition: bool = True  # a fallback never uses an earlier entry of the same condition
    preseed: bool = False  # start the bank with the replayed hints' own conditions (their history), not empty
    bank: BankConfig = field(default_factory=BankConfig)  # nearest-neighbour index settings

    def __post_init__(self) -> None:
        if self.window_ms <= 0:
            raise ConfigError(f"scm.window_ms: must be > 0, got {self.window_ms}")
        w = self.default_weights
        if len(w) != 3 or any(not 0 <= x <= 1 for x in w) or abs(sum(w) - 1.0) > 1e-6:
            raise ConfigError(f"scm.default_weights {w}: three weights in [0, 1] summing to 1")


@dataclass(frozen=True)
class CachedHint:
    """What a lookup returns: the full hint the policy uses now, and where it came from."""

    outcome: str
    scenario_vec: np.ndarray  # float32 [4]
    object_vec: np.ndarray  # float32 [9]
    weights: np.ndarray  # float64 [3]: safety, efficiency, comfort (anchored)
    source_prompt_hash: str | None  # the condition whose hint this is (None: the default)
    source_sample: int  # its sample index (-1: the default)
    distance: float  # SCM vector distance to the source condition (0 when delivered)

    @property
    def features(self) -> np.ndarray:
        """float32 [13]: scenario then object vector, what ASR appends to the state."""
        return np.concatenate([self.scenario_vec, self.object_vec]).astype(np.float32)


@dataclass(frozen=True)
class _Sample:
    sample: int
    parsed: bool
    scenario_vec: np.ndarray
    object_vec: np.ndarray
    weights: np.ndarray


def _load_table(hints: Any, home: str | os.PathLike[str] | None) -> tuple[pa.Table, str | None]:
    import pyarrow as pa

    if isinstance(hints, pa.Table):
        return hints, None
    from hcrmp_data.store import Artifact, Store

    artifact = hints if isinstance(hints, Artifact) else Store(home).open(hints)
    if artifact.kind != "hints":
        raise HcrmpError(f"artifact {artifact.id} is a {artifact.kind!r} artifact, not hints; pass a hints-... id")
    artifact.require_format(1, regenerate="hcrmp-data gen-hints")
    return artifact.table("hints"), artifact.id


def _samples(table: pa.Table) -> dict[str, list[_Sample]]:
    cols = ["prompt_hash", "sample", "parsed", "scenario_vec", "object_vec", *COMPONENTS]
    data = table.select(cols).sort_by([("prompt_hash", "ascending"), ("sample", "ascending")]).to_pydict()
    out: dict[str, list[_Sample]] = {}
    zero_s, zero_o = np.zeros(SCENARIO_DIM, np.float32), np.zeros(OBJECT_DIM, np.float32)
    for i, ph in enumerate(data["prompt_hash"]):
        ok = bool(data["parsed"][i])
        out.setdefault(ph, []).append(_Sample(
            int(data["sample"][i]), ok,
            np.asarray(data["scenario_vec"][i], np.float32) if ok else zero_s,
            np.asarray(data["object_vec"][i], np.float32) if ok else zero_o,
            np.array([data[a][i] for a in COMPONENTS], np.float64) if ok else np.full(3, np.nan),
        ))
    return out


class SemanticCache:
    """Replays a hints artifact for one run under the SCM contract (module docstring)."""

    def __init__(self, hints: str | Artifact | pa.Table, run_seed: int, config: CacheConfig | None = None,
                 history: str | Artifact | pa.Table | None = None,
                 home: str | os.PathLike[str] | None = None) -> None:
        """
        Args:
            hints: the hints artifact (id, prefix, path or Artifact) or its ``hints`` table.
            run_seed: the run's seed; with (episode, step) it fixes every draw.
            config: window, default hint, bank settings.
            history: a hints artifact whose first parsed sample of every condition pre-seeds the bank.
            home: the store root for ids (default as the CLI's).
        """
        self.config = config or CacheConfig()
        self.run_seed = int(run_seed)
        table, self.hints_id = _load_table(hints, home)
        self._samples = _samples(table)
        lat = np.array([x for x in table.column("latency_ms").to_pylist() if x is not None], dtype=np.float64)
        lat = np.sort(lat[np.isfinite(lat)])
        if len(lat) == 0:
            raise HcrmpError("the hints table records no latency; regenerate it with hcrmp-data gen-hints")
        self._latencies = lat
        self.bank = NearestBank(VECTOR_DIM, self.config.bank)
        self._payload: list[tuple[str, _Sample]] = []
        self._log: dict[str, list[Any]] = {}
        self._misses: dict[str, list[Any]] = {}
        self.history_id: str | None = None
        if history is not None:
            table, self.history_id = _load_table(history, home)
            self._preseed(table)
        elif self.config.preseed:
            self.history_id = self.hints_id
            self._preseed(table)

    def _preseed(self, table: pa.Table) -> None:
        texts = dict(zip(table.column("prompt_hash").to_pylist(), table.column("condition_json").to_pylist(),
                         strict=True))
        for ph, samples in _samples(table).items():
            first = next((s for s in samples if s.parsed), None)
            if first is not None:
                self._insert(Condition.from_json(texts[ph]), ph, first)

    def _insert(self, condition: Condition, ph: str, sample: _Sample) -> None:
        pos = self.bank.add(condition.key, condition_vector(condition), condition["scenario"])
        if pos == len(self._payload):
            self._payload.append((ph, sample))
        else:
            self._payload[pos] = (ph, sample)

    # ---- the replay API ---------------------------------------------------------------------------
    def lookup(self, condition: Condition, episode: int, step: int) -> CachedHint:
        """The hint the run gets for ``condition`` at (episode, step); logged."""
        g = rng(self.run_seed, "scm", int(episode), int(step))
        ph = condition.prompt_hash(TEMPLATE_VERSION)
        samples = self._samples.get(ph)
        sample, latency = -1, float("nan")
        if samples is None:
            outcome = "miss->fallback"
            entry = self._misses.setdefault(ph, [condition.key, condition.canonical_json(), 0])
            entry[2] += 1
        else:
            chosen = samples[int(g.integers(len(samples)))]
            sample = chosen.sample
            latency = float(self._latencies[int(g.integers(len(self._latencies)))])
            if not chosen.parsed:
                outcome = "invalid->fallback"
            elif latency > self.config.window_ms:
                outcome = "late->fallback"
            else:
                self._insert(condition, ph, chosen)
                hint = CachedHint("delivered", chosen.scenario_vec, chosen.object_vec, chosen.weights, ph,
                                  chosen.sample, 0.0)
                self._record(condition, ph, episode, step, hint, sample, latency)
                return hint
        hint = self._fallback(condition, outcome)
        self._record(condition, ph, episode, step, hint, sample, latency)
        return hint

    def lookup_obs(self, obs: np.ndarray, scenario: str, density: str, episode: int, step: int,
                   max_agents: int = 10) -> CachedHint:
        """``lookup`` for the condition of a vector observation."""
        return self.lookup(condition_from_obs(obs, scenario, density, max_agents), episode, step)

    def _fallback(self, condition: Condition, outcome: str) -> CachedHint:
        exclude = self.bank.position(condition.key) if self.config.exclude_same_condition else None
        pos, dist = self.bank.nearest(condition_vector(condition), condition["scenario"], exclude=exclude)
        if pos < 0:
            zeros_s, zeros_o = np.zeros(SCENARIO_DIM, np.float32), np.zeros(OBJECT_DIM, np.float32)
            empty = "miss->default" if outcome == "miss->fallback" else "bank_empty->default"  # keep the miss
            return CachedHint(empty, zeros_s, zeros_o, np.array(self.config.default_weights), None,
                              -1, float("nan"))
        ph, s = self._payload[pos]
        return CachedHint(outcome, s.scenario_vec, s.object_vec, s.weights, ph, s.sample, dist)

    def _record(self, condition: Condition, ph: str, episode: int, step: int, hint: CachedHint, sample: int,
                latency: float) -> None:
        row = {"run_seed": self.run_seed, "episode": int(episode), "step": int(step), "prompt_hash": ph,
               "condition_key": condition.key, "scenario": condition.scenario, "density": condition.density,
               "outcome": hint.outcome, "sample": sample, "latency_ms": latency,
               "source_prompt_hash": hint.source_prompt_hash, "source_sample": hint.source_sample,
               "distance": hint.distance, "bank_size": len(self.bank),
               **{a: float(w) for a, w in zip(COMPONENTS, hint.weights, strict=True)}}
        for key, value in row.items():
            self._log.setdefault(key, []).append(value)

    # ---- reporting -------------------------------------------------------------------------------
    @property
    def lookups(self) -> int:
        return len(self._log.get("outcome", []))

    def shares(self) -> dict[str, float]:
        """Share of lookups per outcome, plus ``coverage``: the share whose condition the hints hold."""
        outcomes = self._log.get("outcome", [])
        n = len(outcomes)
        out = {o: (outcomes.count(o) / n if n else 0.0) for o in OUTCOMES}
        out["coverage"] = 1.0 - out["miss->fallback"] - out["miss->default"] if n else 0.0
        return out

    def lookups_table(self) -> pa.Table:
        """Every lookup, in order (schema ``hints.schemas.LOOKUPS``)."""
        import pyarrow as pa

        from hcrmp_data.hints.schemas import LOOKUPS, arrow_schema

        schema = arrow_schema(LOOKUPS)
        return pa.table([pa.array(self._log.get(f.name, []), type=f.type) for f in schema], schema=schema)

    def misses_table(self) -> pa.Table:
        """Distinct missed conditions with their counts, sorted by prompt hash (``gen-hints --top-up``)."""
        import pyarrow as pa

        from hcrmp_data.hints.schemas import MISSES, arrow_schema

        items = sorted(self._misses.items())
        cols = {"prompt_hash": [k for k, _ in items], "condition_key": [v[0] for _, v in items],
                "condition_json": [v[1] for _, v in items], "count": [v[2] for _, v in items]}
        schema = arrow_schema(MISSES)
        return pa.table([pa.array(cols[f.name], type=f.type) for f in schema], schema=schema)

    def write_tables(self, writer: Any) -> dict[str, Any]:
        """Write ``lookups`` and ``misses`` into a run's artifact writer; returns the summary figures.

        Build the run's artifact with the hints id among its inputs, so ``gen-hints --top-up`` finds
        the version to extend.
        """
        writer.write_table("lookups", self.lookups_table(),
                           sort_by=[("run_seed", "ascending"), ("episode", "ascending"), ("step", "ascending")])
        writer.write_table("misses", self.misses_table(), sort_by=[("prompt_hash", "ascending")])
        summary = {"scm": {"lookups": self.lookups, "shares": self.shares(), "hints": self.hints_id,
                           "history": self.history_id, "misses": len(self._misses)}}
        writer.set_summary(summary)
        return summary


def open_cache(hints: str | Path, run_seed: int, home: str | Path | None = None,
               config: CacheConfig | Mapping[str, Any] | None = None, history: str | None = None) -> SemanticCache:
    """Shorthand: a SemanticCache over a hints artifact id (config as a CacheConfig or a dict)."""
    if isinstance(config, Mapping):
        from hcrmp_data.config import from_dict

        config = from_dict(CacheConfig, config, where="scm")
    return SemanticCache(hints, run_seed, config, history=history, home=home)

"""One episode of a rollout artifact in memory: ego track, other agents per step, hint periods, hints."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError

if TYPE_CHECKING:
    import numpy as np
    import pyarrow as pa

    from hcrmp_data.store import Artifact, Store

ROLLOUT_FORMAT = 1  # the rollout tables this module reads (rollout/schemas.py)
HINTS_FORMAT = 1  # the hints table this module reads (hints/schemas.py)
AGENT_TYPES = ("vehicle", "pedestrian", "static")


@dataclass
class EpisodeData:
    """Columns of one episode, as numpy arrays (steps) and a per-step list of agent rows."""

    episode: int
    seed: int
    scenario: str
    density: str
    policy: str
    outcome: str
    metrics: dict[str, float]
    steps: dict[str, np.ndarray]  # steps-table columns (obs dropped), one entry per control step
    agents: dict[str, np.ndarray]  # agents-table columns of this episode, sorted by (step, agent_id)
    agent_rows: list[slice]  # agent_rows[i]: the slice of ``agents`` at step index i
    conditions: list[dict[str, Any]]  # conditions-table rows of this episode (one per hint period)
    hints: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # prompt_hash -> samples

    @property
    def num_steps(self) -> int:
        return len(self.steps["step"])


@dataclass(frozen=True)
class HintsSource:
    """Which hints artifact an export used, or why there is none."""

    artifact: Artifact | None
    reason: str  # why no hints artifact, when ``artifact`` is None


def open_rollout(store: Store, ref: str) -> Artifact:
    """The rollout artifact ``ref`` (id, prefix or path), format-checked."""
    artifact = store.open(ref)
    if artifact.kind != "rollout" or "steps" not in artifact.tables:
        raise HcrmpError(f"{ref}: artifact {artifact.id} is a {artifact.kind!r} artifact, not a rollout with a "
                         "steps table; pass a rollout id (hcrmp-data ls rollout)")
    return artifact.require_format(ROLLOUT_FORMAT, regenerate="hcrmp-data rollout")


def find_hints(store: Store, rollout: Artifact, ref: str | None) -> HintsSource:
    """The hints artifact given by ``ref``, else the newest one built from ``rollout``, else a reason."""
    if ref is not None:
        artifact = store.open(ref)
        if artifact.kind != "hints" or "hints" not in artifact.tables:
            raise HcrmpError(f"--hints {ref}: artifact {artifact.id} is a {artifact.kind!r} artifact without a "
                             "hints table")
        return HintsSource(artifact.require_format(HINTS_FORMAT, regenerate="hcrmp-data gen-hints"), "")
    built = [a for a in store.list("hints") if rollout.id in a.inputs]
    if not built:
        return HintsSource(None, f"no hints artifact built from {rollout.id} in {store.root} "
                                 f"(hcrmp-data gen-hints --conditions {rollout.id})")
    return HintsSource(built[-1].require_format(HINTS_FORMAT, regenerate="hcrmp-data gen-hints"), "")


def _columns(table: pa.Table) -> dict[str, np.ndarray]:
    import numpy as np

    return {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}


def _hint_samples(hints: Artifact, prompt_hashes: set[str]) -> dict[str, list[dict[str, Any]]]:
    """Samples of the hints of the given conditions, with the critical agents parsed from the response."""
    import pyarrow.compute as pc

    from hcrmp_data.hints.parse import parse_response

    table = hints.table("hints")
    table = table.filter(pc.is_in(table.column("prompt_hash"), value_set=_string_array(sorted(prompt_hashes))))
    keep = ["prompt_hash", "sample", "status", "scenario_class", "safety", "efficiency", "comfort", "raw_safety",
            "raw_efficiency", "raw_comfort", "hallucinated", "hallucination_kinds", "latency_ms", "response"]
    out: dict[str, list[dict[str, Any]]] = {}
    for row in table.select(keep).to_pylist():
        parsed = parse_response(row.pop("response")) if row["status"] == "ok" else None
        row["critical_agents"] = [{"direction": d, "criticality": c} for d, c in (parsed.agents if parsed else ())]
        out.setdefault(row["prompt_hash"], []).append(row)
    for samples in out.values():
        samples.sort(key=lambda r: r["sample"])
    return out


def _string_array(values: Sequence[str]) -> pa.Array:
    import pyarrow as pa

    return pa.array(values, type=pa.string())


def load_episodes(rollout: Artifact, episodes: Sequence[int] | None = None,
                  hints: Artifact | None = None) -> list[EpisodeData]:
    """The chosen episodes of a rollout (all when ``episodes`` is None), in the order given."""
    import numpy as np
    import pyarrow.compute as pc

    ep_rows = {r["episode"]: r for r in rollout.table("episodes").to_pylist()}
    chosen = sorted(ep_rows) if episodes is None else list(episodes)
    missing = [e for e in chosen if e not in ep_rows]
    if missing:
        raise HcrmpError(f"--episode {missing[0]}: {rollout.id} has episodes {min(ep_rows)}..{max(ep_rows)}")
    if len(set(chosen)) != len(chosen):
        raise HcrmpError("--episode: each episode at most once")
    wanted = _int_array(chosen)
    steps = _filtered(rollout, "steps", wanted, drop=("obs",))
    agents = _filtered(rollout, "agents", wanted)
    conditions = _filtered(rollout, "conditions", wanted)
    hint_rows = _hint_samples(hints, set(conditions.column("prompt_hash").to_pylist())) if hints else {}
    out = []
    for e in chosen:
        meta = ep_rows[e]
        st = _columns(steps.filter(pc.equal(steps.column("episode"), e)).sort_by("step"))
        ag = _columns(agents.filter(pc.equal(agents.column("episode"), e)).sort_by(
            [("step", "ascending"), ("agent_id", "ascending")]))
        bounds = np.searchsorted(ag["step"], st["step"], side="left") if len(ag["step"]) else np.zeros(
            len(st["step"]), dtype=int)
        ends = np.searchsorted(ag["step"], st["step"], side="right") if len(ag["step"]) else bounds
        conds = conditions.filter(pc.equal(conditions.column("episode"), e)).sort_by("step").select(
            ["step", "time", "prompt_hash", "condition_key", "condition_json"]).to_pylist()
        out.append(EpisodeData(
            episode=e, seed=int(meta["seed"]), scenario=meta["scenario"], density=meta["density"],
            policy=meta["policy"], outcome=meta["outcome"],
            metrics={k: float(meta[k]) for k in ("SR", "CR", "AS", "TD", "TS", "SV", "AV")},
            steps=st, agents=ag, agent_rows=[slice(int(a), int(b)) for a, b in zip(bounds, ends, strict=True)],
            conditions=conds, hints={c["prompt_hash"]: hint_rows.get(c["prompt_hash"], []) for c in conds},
        ))
    return out


def _int_array(values: Sequence[int]) -> pa.Array:
    import pyarrow as pa

    return pa.array(values, type=pa.int32())


def _filtered(artifact: Artifact, table: str, episodes: pa.Array, drop: tuple[str, ...] = ()) -> pa.Table:
    """Rows of ``table`` whose episode is in ``episodes`` (a filtered scan: the table may be large)."""
    import pyarrow.dataset as ds

    dataset = artifact.dataset(table)
    columns = [n for n in dataset.schema.names if n not in drop]
    return dataset.to_table(columns=columns, filter=ds.field("episode").isin(episodes))


def net_file(scenario: str) -> Path:
    """The shipped network of a scenario (lane polylines for the exports)."""
    from hcrmp_data.sim.networks import net_path

    return net_path(scenario)

"""The gen-hints stage: every distinct condition of some rollouts -> K sampled, parsed, anchored hints.

Inputs: rollout artifacts (their ``conditions`` tables), a KB index (top-k passages per condition,
unless ``retrieval`` is off: the no-CSA ablation) and, for a top-up, a run's ``misses`` table and the
hints artifact it replayed. Output: a ``hints`` artifact whose ``hints`` table has one row per
(condition, sample), sorted by (prompt_hash, sample). A top-up copies the old rows and adds the
missing conditions, so the new version's lineage includes the old one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.hints.conditions import Condition
from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.hints.prompts import TEMPLATE_VERSION
from hcrmp_data.names import COMPONENTS
from hcrmp_data.store.result import StageResult

if TYPE_CHECKING:
    import pyarrow as pa

    from hcrmp_data.store import Artifact

HINTS_KIND = "hints"
FORMAT_VERSION = 1  # the hints table of hints/schemas.py
IMPL_VERSION = 2  # bump when this stage writes other rows for the same config and inputs (2: exact CSA projection)
COMMAND = "hcrmp-data gen-hints"
DEFAULT_WINDOW_MS = 1000.0  # the SCM delivery window, for the summary's late share


@dataclass(frozen=True)
class _Retrieved:
    ids: tuple[str, ...] = ()
    scores: tuple[float, ...] = ()
    texts: tuple[str, ...] = ()
    priors: tuple[Any, ...] = ()


def make_backend(config: HintsConfig) -> Any:
    """The configured backend object (``complete(requests) -> replies``)."""
    if config.backend == "surrogate":
        from hcrmp_data.hints.backends.surrogate import SurrogateBackend

        return SurrogateBackend(config.surrogate, temperature=config.temperature, seed=config.seed)
    from hcrmp_data.hints.backends.openai import OpenAIBackend

    return OpenAIBackend(config.openai, temperature=config.temperature)


def conditions_of(artifacts: Sequence[Artifact]) -> dict[str, Condition]:
    """Distinct conditions (by prompt hash of the current template) of rollout or misses artifacts."""
    out: dict[str, Condition] = {}
    for artifact in artifacts:
        table_name = "conditions" if "conditions" in artifact.tables else "misses"
        if table_name not in artifact.tables:
            raise HcrmpError(
                f"artifact {artifact.id} has neither a conditions nor a misses table; pass rollout ids to "
                "--conditions and a run with a misses table to --top-up"
            )
        for text in set(artifact.table(table_name, columns=["condition_json"]).column(0).to_pylist()):
            cond = Condition.from_json(text)
            out[cond.prompt_hash(TEMPLATE_VERSION)] = cond
    return dict(sorted(out.items()))


def retrieve(kb: Any, conditions: Sequence[Condition], k: int) -> list[_Retrieved]:
    """Top-k passages for each condition's description (one batched search)."""
    from hcrmp_data.hints.conditions import describe

    found = kb.search_batch([describe(c) for c in conditions], k=k) if conditions else []
    return [_Retrieved(tuple(r.ids), tuple(float(s) for s in r.scores), tuple(h.passage.text for h in r.hits),
                       tuple(r.priors)) for r in found]


def generate_rows(conditions: dict[str, Condition], retrieved: Sequence[_Retrieved], config: HintsConfig,
                  backend: Any, kb_id: str | None,
                  progress: Callable[[int], None] | None = None, chunk: int = 256) -> pa.Table:
    """Ask the backend for K samples of every condition and build the hints table (unsorted)."""
    import pyarrow as pa

    from hcrmp_data.hints.anchoring import anchor
    from hcrmp_data.hints.backends import Request
    from hcrmp_data.hints.encoding import object_vector, scenario_vector
    from hcrmp_data.hints.parse import parse_response
    from hcrmp_data.hints.prompts import PassageRef, render_prompt
    from hcrmp_data.hints.schemas import HINTS, arrow_schema
    from hcrmp_data.seeding import derive_seed

    requests = []
    for (ph, cond), ret in zip(conditions.items(), retrieved, strict=True):
        passages = [PassageRef(i, t, s) for i, t, s in zip(ret.ids, ret.texts, ret.scores, strict=True)]
        prompt = render_prompt(cond, passages)
        for sample in range(config.samples):
            requests.append((Request(ph, sample, derive_seed(config.seed, "hint", ph, sample), prompt, cond,
                                     ret.priors), ret))
    cols: dict[str, list[Any]] = {f.name: [] for f in HINTS.columns}
    model = getattr(backend, "model", "")
    for start in range(0, len(requests), chunk):
        batch = requests[start : start + chunk]
        replies = backend.complete([r for r, _ in batch])
        for (req, ret), reply in zip(batch, replies, strict=True):
            parsed = parse_response(reply.text) if reply.transport_error is None else None
            status = parsed.status if parsed is not None else "transport_error"
            detail = parsed.detail if parsed is not None else str(reply.transport_error)
            ok = parsed is not None and parsed.ok
            raw = parsed.weights if ok else {}
            anchored = anchor(raw, list(ret.priors) if config.retrieval else []) if ok else {}
            cond = req.condition
            row = {
                "prompt_hash": req.prompt_hash, "sample": req.sample, "condition_key": cond.key,
                "condition_json": cond.canonical_json(), "scenario": cond.scenario, "density": cond.density,
                "seed": req.seed, "backend": config.backend, "model": model, "temperature": config.temperature,
                "template_version": TEMPLATE_VERSION, "kb_id": kb_id if config.retrieval else None,
                "kb_ids": list(ret.ids), "kb_scores": list(ret.scores), "prompt": req.prompt,
                "response": reply.text, "status": status, "status_detail": detail, "parsed": ok,
                "scenario_class": parsed.scenario_class if ok else None,
                "scenario_vec": scenario_vector(parsed.scenario_class).tolist() if ok else None,
                "object_vec": object_vector(parsed.agents).tolist() if ok else None,
                **{f"raw_{a}": raw.get(a) for a in COMPONENTS},
                **{a: anchored.get(a) for a in COMPONENTS},
                "hallucinated": reply.hallucinated, "hallucination_kinds": list(reply.hallucination_kinds),
                "latency_ms": reply.latency_ms, "prompt_tokens": reply.prompt_tokens,
                "completion_tokens": reply.completion_tokens,
            }
            for key, value in row.items():
                cols[key].append(value)
        if progress:
            progress(len(batch))
    schema = arrow_schema(HINTS)
    return pa.table([pa.array(cols[f.name], type=f.type) for f in schema], schema=schema)


def summarise(table: pa.Table, window_ms: float = DEFAULT_WINDOW_MS) -> dict[str, Any]:
    """Counts of every parse status, hallucination rate and kinds, latency quantiles, weight spread."""
    import numpy as np

    status = table.column("status").to_pylist()
    counts: dict[str, int] = {}
    for s in status:
        counts[s] = counts.get(s, 0) + 1
    hall = [h for h in table.column("hallucinated").to_pylist() if h is not None]
    kinds: dict[str, int] = {}
    for ks in table.column("hallucination_kinds").to_pylist():
        for k in ks or ():
            kinds[k] = kinds.get(k, 0) + 1
    lat = np.array([x for x in table.column("latency_ms").to_pylist() if x is not None and math.isfinite(x)])
    safety = np.array([x for x in table.column("safety").to_pylist() if x is not None])
    n = table.num_rows
    return {
        "conditions": len(set(table.column("prompt_hash").to_pylist())),
        "rows": n,
        "parsed_share": counts.get("ok", 0) / n if n else 0.0,
        "status_counts": dict(sorted(counts.items())),
        "hallucination_rate": sum(hall) / len(hall) if hall else None,
        "hallucination_kinds": dict(sorted(kinds.items())),
        "latency_ms": {"mean": float(lat.mean()), "p50": float(np.percentile(lat, 50)),
                       "p95": float(np.percentile(lat, 95))} if len(lat) else None,
        "late_share": float((lat > window_ms).mean()) if len(lat) else None,
        "window_ms": window_ms,
        "safety_weight": {"mean": float(safety.mean()), "std": float(safety.std())} if len(safety) else None,
    }


def informativeness(table: pa.Table, rollouts: Sequence[Artifact]) -> dict[str, float]:
    """How much the hints say along the input rollouts' episodes (no SCM draws: each condition's mean).

    ``distinct_conditions_per_episode`` and ``within_episode_weight_std`` (std of the condition's mean
    anchored safety weight along an episode, averaged over episodes); a grid collapsed to (scenario,
    density) would give 1 and 0. ``hints.report.replay_report`` measures the same through the SCM.
    """
    import numpy as np

    sums: dict[str, list[float]] = {}
    for ph, w in zip(table.column("prompt_hash").to_pylist(), table.column("safety").to_pylist(), strict=True):
        if w is not None:
            sums.setdefault(ph, []).append(w)
    mean = {ph: float(np.mean(v)) for ph, v in sums.items()}
    distinct, stds = [], []
    for artifact in rollouts:
        per_episode: dict[int, list[str]] = {}
        data = artifact.table("conditions", columns=["episode", "condition_json"]).to_pydict()
        for ep, text in zip(data["episode"], data["condition_json"], strict=True):
            per_episode.setdefault(ep, []).append(Condition.from_json(text).prompt_hash(TEMPLATE_VERSION))
        for hashes in per_episode.values():
            distinct.append(len(set(hashes)))
            weights = [mean[h] for h in hashes if h in mean]
            if weights:
                stds.append(float(np.std(weights)))
    return {"distinct_conditions_per_episode": float(np.mean(distinct)) if distinct else 0.0,
            "within_episode_weight_std": float(np.mean(stds)) if stds else 0.0}


def _open_kind(store: Any, ref: str, kind: str, flag: str) -> Artifact:
    artifact = store.open(ref)
    if artifact.kind != kind:
        raise HcrmpError(f"{flag} {ref}: artifact {artifact.id} is a {artifact.kind!r} artifact, not {kind!r}")
    return artifact


def gen_hints(home: str | Path, config: HintsConfig, conditions: Sequence[str] = (), kb: str | None = None,
              top_up: str | Sequence[str] | None = None, base_hints: str | None = None,
              progress: Callable[[int], None] | None = None) -> StageResult:
    """Write (or find) the hints artifact for the conditions of ``conditions`` rollouts (and/or a top-up).

    Args:
        conditions: rollout artifact ids (or prefixes) whose conditions tables to cover.
        kb: KB artifact id for retrieval; None = the latest KB (ignored when ``config.retrieval`` is off).
        top_up: one or more artifacts with a ``misses`` table (training or evaluation runs); their misses
            are pooled into one new version.
        base_hints: the hints artifact to top up; default: the hints artifact among ``top_up``'s inputs
            (the runs must then have replayed the same one).
    """
    import hcrmp_data.hints.schemas  # noqa: F401  (registers the hints table)
    from hcrmp_data.rollout.worker import pin_env_threads
    from hcrmp_data.store import ArtifactSpec, Store

    pin_env_threads(1)
    store = Store(home)
    rollouts = [_open_kind(store, ref, "rollout", "--conditions") for ref in conditions]
    for r in rollouts:
        r.require_format(1, regenerate="hcrmp-data rollout")
    runs = [top_up] if isinstance(top_up, str) else list(top_up or ())
    if not conditions and not runs:
        raise ConfigError("gen-hints: give --conditions ROLLOUT_ID... and/or --top-up MISSES_ID")
    misses = [store.open(ref) for ref in runs]
    old = None
    for ref, run in zip(runs, misses, strict=True):
        if "misses" not in run.tables:
            raise HcrmpError(f"--top-up {ref}: artifact {run.id} has no misses table (written by a run's "
                             "SemanticCache.write_tables)")
    if misses:
        if base_hints is None:
            found = sorted({i for run in misses for i in run.inputs if i.startswith(f"{HINTS_KIND}-")})
            if not found:
                raise HcrmpError(f"--top-up {runs[0]}: {misses[0].id} was not built from a hints artifact; name "
                                 "the hints version to extend with --hints ID")
            if len(found) > 1:
                raise HcrmpError(f"--top-up: the runs replayed different hints ({', '.join(found)}); top them up "
                                 "one hints version at a time, or name the one to extend with --hints ID")
            base_hints = found[0]
        old = _open_kind(store, base_hints, HINTS_KIND, "--hints")
        old.require_format(FORMAT_VERSION, regenerate=COMMAND)
    wanted = conditions_of([*rollouts, *misses])
    if old is not None:
        have = set(old.table("hints", columns=["prompt_hash"]).column(0).to_pylist())
        wanted = {ph: c for ph, c in wanted.items() if ph not in have}
    kb_obj = None
    if config.retrieval:
        from hcrmp_data.kb.retrieval import open_kb

        kb_obj = open_kb(kb, home)
    inputs = tuple(a.id for a in ([old] if old is not None else []) + misses + rollouts) \
        + ((kb_obj.id,) if kb_obj is not None and kb_obj.id else ())
    spec = ArtifactSpec(kind=HINTS_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION,
                        config=config.identity(), inputs=inputs, determinism="platform")

    def fill(writer: Any) -> None:
        import pyarrow as pa

        retrieved = retrieve(kb_obj, list(wanted.values()), config.top_k) if kb_obj is not None \
            else [_Retrieved() for _ in wanted]
        table = generate_rows(wanted, retrieved, config, make_backend(config), kb_obj.id if kb_obj else None,
                              progress)
        if old is not None:
            table = pa.concat_tables([old.table("hints").cast(table.schema), table])
        writer.write_table("hints", table, sort_by=[("prompt_hash", "ascending"), ("sample", "ascending")])
        summary = summarise(table)
        if rollouts:
            summary["informativeness"] = informativeness(table, rollouts)
        summary["new_conditions"] = len(wanted)
        summary["backend"] = config.backend
        summary["retrieval"] = config.retrieval
        if old is not None:
            summary["topped_up_from"] = old.id
        writer.set_summary(summary)

    artifact, created = store.build(spec, fill)
    return StageResult(artifact, created, dict(artifact.summary))

"""Retrieval quality on the labelled condition descriptions in ``kb/eval/queries.jsonl``.

Metrics, per embedder, averaged over queries:
- hit@k: 1 if any relevant passage is among the top k;
- recall@k: |relevant in top k| / min(k, |relevant|), so a query with more than k relevant passages can
  still reach 1;
- MRR: 1 / rank of the first relevant passage in the full ranking (every passage is ranked).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.config import unknown_and_missing
from hcrmp_data.kb.corpus import Corpus, CorpusError, read_jsonl
from hcrmp_data.names import SCENARIOS

QUERY_FIELDS = ("id", "text", "style", "scenario", "relevant", "split")
REQUIRED_QUERY_FIELDS = QUERY_FIELDS[:5]
SPLITS = ("dev", "test")  # dev: used while improving the corpus; test: written later, never tuned on
GROUP_FIELDS = ("group", "description", "passages")
GROUPS_FILE = "groups.jsonl"  # next to the queries file; "@name" in a query's relevant list expands to it
STYLES = ("natural", "structured", "rendered")  # rendered: exactly hints.conditions.describe()
DEFAULT_QUERIES = Path("eval") / "queries.jsonl"  # relative to the corpus root


@dataclass(frozen=True)
class EvalQuery:
    """One labelled condition description."""

    id: str  # stable query id, e.g. "q-017"
    text: str  # the description, as a person or the prompt renderer would write it
    style: str  # "natural" or "structured"
    scenario: str  # the env scenario it describes
    relevant: tuple[str, ...]  # ids of the passages that answer it
    split: str = "dev"  # "dev" or "test" (held out)


@dataclass(frozen=True)
class QueryResult:
    """How one query fared."""

    query: EvalQuery
    top: tuple[str, ...]  # top-k ids
    first_relevant_rank: int | None  # rank of the first relevant passage in the full ranking

    @property
    def hit(self) -> bool:
        return any(pid in self.query.relevant for pid in self.top)

    @property
    def recall(self) -> float:
        found = sum(pid in self.query.relevant for pid in self.top)
        return found / min(len(self.top), len(self.query.relevant))

    @property
    def reciprocal_rank(self) -> float:
        return 1.0 / self.first_relevant_rank if self.first_relevant_rank else 0.0


@dataclass(frozen=True)
class EvalReport:
    """Averages over all queries, and per style."""

    embedder: str
    revision: str
    k: int
    results: tuple[QueryResult, ...]
    seconds: dict[str, float] = field(default_factory=dict)

    def metrics(self, style: str | None = None, split: str | None = None) -> dict[str, float]:
        rows = [
            r
            for r in self.results
            if (style is None or r.query.style == style) and (split is None or r.query.split == split)
        ]
        n = len(rows)
        if n == 0:
            return {"queries": 0, f"hit@{self.k}": 0.0, f"recall@{self.k}": 0.0, "mrr": 0.0}
        return {
            "queries": n,
            f"hit@{self.k}": round(sum(r.hit for r in rows) / n, 4),
            f"recall@{self.k}": round(sum(r.recall for r in rows) / n, 4),
            "mrr": round(sum(r.reciprocal_rank for r in rows) / n, 4),
        }

    def misses(self) -> list[dict[str, Any]]:
        """Queries with no relevant passage in the top k (what to look at when improving the corpus)."""
        return [
            {
                "query": r.query.id,
                "text": r.query.text,
                "top": list(r.top),
                "relevant": list(r.query.relevant),
            }
            for r in self.results
            if not r.hit
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "embedder": self.embedder,
            "revision": self.revision,
            "k": self.k,
            **self.metrics(),
            "by_style": {s: self.metrics(s) for s in STYLES},
            "by_split": {s: self.metrics(split=s) for s in SPLITS},
            "seconds": self.seconds,
            "misses": self.misses(),
        }


def load_groups(path: str | Path, corpus: Corpus | None = None) -> dict[str, tuple[str, ...]]:
    """Read the rule groups: passages that state the same rule (in different instruments).

    Labelling a query with a group rather than with hand-picked members keeps the labels complete:
    every restatement of a rule that answers the query counts as relevant, not only those remembered.
    """
    path = Path(path)
    known = set(corpus.ids()) if corpus is not None else None
    groups: dict[str, tuple[str, ...]] = {}
    for where, obj in read_jsonl(path):
        if not isinstance(obj, Mapping):
            raise CorpusError(f"{where}: expected a JSON object per line")
        unknown, missing = unknown_and_missing(obj, GROUP_FIELDS)
        if unknown:
            raise CorpusError(f"{where}: unknown field {unknown!r}; fields are {', '.join(GROUP_FIELDS)}")
        if missing:
            raise CorpusError(f"{where}: missing field {missing!r}")
        name, members = obj["group"], obj["passages"]
        if not isinstance(name, str) or not name or name in groups:
            raise CorpusError(f"{where}: field 'group': {name!r} is empty, not a string or defined twice")
        if not isinstance(members, list) or not members or not all(isinstance(m, str) for m in members):
            raise CorpusError(f"{where}: field 'passages': expected a non-empty list of passage ids")
        if known is not None:
            absent = [m for m in members if m not in known]
            if absent:
                raise CorpusError(f"{where}: field 'passages': {absent[0]!r} is not a passage id in the corpus")
        groups[name] = tuple(dict.fromkeys(members))
    return groups


def load_queries(
    path: str | Path, corpus: Corpus | None = None, groups: Mapping[str, Sequence[str]] | None = None
) -> list[EvalQuery]:
    """Read and validate the eval set; relevant ids must exist in ``corpus`` when one is given.

    ``groups`` defaults to ``groups.jsonl`` next to ``path`` (when it exists); a relevant entry
    ``"@name"`` stands for every passage of that group.
    """
    path = Path(path)
    if not path.is_file():
        raise CorpusError(f"{path}: no such eval file; the shipped one is kb/eval/queries.jsonl")
    if groups is None:
        groups_path = path.parent / GROUPS_FILE
        groups = load_groups(groups_path, corpus) if groups_path.is_file() else {}
    known = set(corpus.ids()) if corpus is not None else None
    queries: list[EvalQuery] = []
    seen: dict[str, str] = {}
    texts: dict[str, str] = {}
    passage_texts = {p.text.lower() for p in corpus.passages} if corpus is not None else set()
    for where, obj in read_jsonl(path):
        query = _parse_query(obj, where, known, groups)
        if query.id in seen:
            raise CorpusError(f"{where}: field 'id': duplicate query id {query.id!r} (first at {seen[query.id]})")
        if query.text.lower() in texts:
            raise CorpusError(f"{where}: field 'text': same text as query {texts[query.text.lower()]}")
        if query.text.lower() in passage_texts:
            raise CorpusError(f"{where}: field 'text': copies a passage; describe a situation instead")
        seen[query.id] = where
        texts[query.text.lower()] = query.id
        queries.append(query)
    if not queries:
        raise CorpusError(f"{path}: the eval set is empty")
    return queries


def _parse_query(obj: Any, where: str, known: set[str] | None, groups: Mapping[str, Sequence[str]]) -> EvalQuery:
    if not isinstance(obj, Mapping):
        raise CorpusError(f"{where}: expected a JSON object per line")
    unknown, missing = unknown_and_missing(obj, QUERY_FIELDS, REQUIRED_QUERY_FIELDS)
    if unknown:
        raise CorpusError(f"{where}: unknown field {unknown!r}; fields are {', '.join(QUERY_FIELDS)}")
    if missing:
        raise CorpusError(f"{where}: missing field {missing!r}")
    split = obj.get("split", "dev")
    if split not in SPLITS:
        raise CorpusError(f"{where}: field 'split': {split!r} is not one of {', '.join(SPLITS)}")
    for name in ("id", "text", "style", "scenario"):
        if not isinstance(obj[name], str) or not obj[name].strip():
            raise CorpusError(f"{where}: field {name!r}: expected a non-empty string")
    if obj["style"] not in STYLES:
        raise CorpusError(f"{where}: field 'style': {obj['style']!r} is not one of {', '.join(STYLES)}")
    if obj["scenario"] not in SCENARIOS:
        raise CorpusError(f"{where}: field 'scenario': {obj['scenario']!r} is not one of {', '.join(SCENARIOS)}")
    relevant = obj["relevant"]
    if not isinstance(relevant, list) or not relevant or not all(isinstance(r, str) for r in relevant):
        raise CorpusError(f"{where}: field 'relevant': expected a non-empty list of passage ids")
    expanded: list[str] = []
    for entry in relevant:
        if entry.startswith("@"):
            if entry[1:] not in groups:
                raise CorpusError(f"{where}: field 'relevant': no group {entry[1:]!r} in {GROUPS_FILE}")
            expanded.extend(groups[entry[1:]])
        else:
            expanded.append(entry)
    if known is not None:
        absent = [r for r in expanded if r not in known]
        if absent:
            raise CorpusError(f"{where}: field 'relevant': {absent[0]!r} is not a passage id in the corpus")
    relevant = expanded
    return EvalQuery(
        id=obj["id"].strip(),
        text=" ".join(obj["text"].split()),
        style=obj["style"],
        scenario=obj["scenario"],
        relevant=tuple(dict.fromkeys(relevant)),
        split=split,
    )


def evaluate(kb: Any, queries: Sequence[EvalQuery], k: int = 3) -> EvalReport:
    """Score a KnowledgeBase on the labelled queries."""
    import time

    start = time.perf_counter()
    rankings = kb.rank_all([q.text for q in queries])
    elapsed = time.perf_counter() - start
    results = []
    for query, ranking in zip(queries, rankings, strict=True):
        relevant = set(query.relevant)
        first = next((i + 1 for i, pid in enumerate(ranking) if pid in relevant), None)
        results.append(QueryResult(query=query, top=tuple(ranking[:k]), first_relevant_rank=first))
    return EvalReport(
        embedder=kb.embedder.name,
        revision=kb.embedder.revision,
        k=k,
        results=tuple(results),
        seconds={"rank_all": round(elapsed, 4)},
    )

"""The regulatory corpus: JSONL passages under ``kb/passages/``, strictly validated.

One passage per line, so every error names the file and the line. ``kb/schema.md`` documents the fields;
:data:`FIELDS` is the machine-readable form of the same list.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcrmp_data.config import canonical_json
from hcrmp_data.errors import HcrmpError
from hcrmp_data.kb.priors import PriorError, WeightPrior
from hcrmp_data.names import SCENARIOS

KINDS: tuple[str, ...] = ("regulation", "guideline", "standard", "prior")
"""regulation: a statute or code; guideline: official advice or a rating protocol; standard: ISO/IEEE/UN
technical figures; prior: a driving or engineering prior stated by this project (cited to its origin)."""

FIELDS: dict[str, str] = {
    "id": "stable id: topic prefix, dash, three digits, e.g. 'ovt-012'; never reuse a retired id",
    "text": "the rule restated in this project's own words (40 to 900 characters, never a quotation)",
    "situation": "optional: when the rule applies, in a driver's plain words (at most 200 characters)",
    "questions": "optional: 1 to 4 questions a driver or planner would ask that this passage answers, written "
    "from the passage itself (doc2query; each at most 160 characters)",
    "source": "the public instrument restated, e.g. 'UK Highway Code'",
    "provision": "article/rule/section within the source, or its section topic where unsure",
    "jurisdiction": "where the source applies: international, un, eu, uk, de, fr, cn, jp, us, au, project",
    "kind": "one of " + ", ".join(KINDS),
    "tags": "topic tags: non-empty list of lowercase snake_case words",
    "scenarios": "non-empty list drawn from " + ", ".join(SCENARIOS),
    "prior": 'bounds on critic weights, e.g. {"safety": [0.5, 1.0]}; omitted attributes are [0, 1]',
}

JURISDICTIONS: tuple[str, ...] = (
    "international",
    "un",
    "eu",
    "uk",
    "de",
    "fr",
    "cn",
    "jp",
    "us",
    "au",
    "project",
)

PASSAGES_DIR = "passages"
MIN_TEXT, MAX_TEXT = 40, 900  # MiniLM reads 256 word pieces (~1000 characters); longer text is cut off
MAX_SITUATION = 200
MAX_QUESTIONS, MAX_QUESTION = 4, 160  # questions per passage, characters per question
OPTIONAL_FIELDS = ("situation", "questions")
_ID_RE = re.compile(r"^[a-z]{2,5}-\d{3}$")
_TAG_RE = re.compile(r"^[a-z][a-z0-9_]*$")


class CorpusError(HcrmpError):
    """The corpus (or the eval set) is unreadable or invalid; the message names file, line and field."""


@dataclass(frozen=True)
class Passage:
    """One rule or prior of the knowledge base."""

    id: str  # stable id, e.g. "ovt-012"
    text: str  # the rule in this project's own words
    source: str  # the public instrument it restates
    provision: str  # article/rule number or section topic
    jurisdiction: str  # one of JURISDICTIONS
    kind: str  # one of KINDS
    tags: tuple[str, ...]  # topic tags
    scenarios: tuple[str, ...]  # subset of SCENARIOS, in SCENARIOS order
    prior: WeightPrior  # bounds on the critic weights
    situation: str = ""  # when the rule applies, in plain words ("" when not given)
    questions: tuple[str, ...] = ()  # questions the passage answers, from its own content (doc2query)

    def to_record(self) -> dict[str, Any]:
        """The JSON form (one corpus line); ``prior`` holds only the bounded attributes."""
        record: dict[str, Any] = {
            "id": self.id,
            "text": self.text,
            "source": self.source,
            "provision": self.provision,
            "jurisdiction": self.jurisdiction,
            "kind": self.kind,
            "tags": list(self.tags),
            "scenarios": list(self.scenarios),
            "prior": self.prior.to_json(),
        }
        if self.situation:
            record["situation"] = self.situation
        if self.questions:
            record["questions"] = list(self.questions)
        return record


@dataclass(frozen=True)
class Corpus:
    """The validated passages, sorted by id, and the hash that identifies their content."""

    passages: tuple[Passage, ...]  # sorted by id
    files: tuple[str, ...]  # the files read, relative to the corpus root
    sha256: str  # hash of the canonical content (see corpus_sha256)

    def __len__(self) -> int:
        return len(self.passages)

    def ids(self) -> list[str]:
        """Passage ids in index order."""
        return [p.id for p in self.passages]

    def get(self, passage_id: str) -> Passage:
        """The passage with this id; a KeyError names the id."""
        for passage in self.passages:
            if passage.id == passage_id:
                return passage
        raise KeyError(passage_id)


def corpus_sha256(passages: tuple[Passage, ...] | list[Passage]) -> str:
    """SHA-256 of the canonical JSON of the passages sorted by id.

    Independent of file names, line order and whitespace, so moving a passage between files keeps the
    hash (and the KB artifact) unchanged, while editing any field changes it.
    """
    records = [p.to_record() for p in sorted(passages, key=lambda p: p.id)]
    return hashlib.sha256(canonical_json(records).encode("utf-8")).hexdigest()


def corpus_files(root: str | Path) -> tuple[Path, list[Path]]:
    """The corpus root and its JSONL files: a file, a folder of *.jsonl, or a folder with passages/."""
    root = Path(root)
    if not root.exists():
        raise CorpusError(f"{root}: no such corpus file or folder; pass --corpus kb/ (the shipped corpus)")
    if root.is_file():
        return root.parent, [root]
    base = root / PASSAGES_DIR if (root / PASSAGES_DIR).is_dir() else root
    files = sorted(base.glob("*.jsonl"))
    if not files:
        raise CorpusError(
            f"{base}: no *.jsonl passage files; the corpus is one JSON object per line in "
            f"{root}/{PASSAGES_DIR}/*.jsonl (see kb/schema.md)"
        )
    return root, files


def load_corpus(root: str | Path) -> Corpus:
    """Read and validate every passage; the first problem raises a CorpusError naming file and line."""
    root_dir, files = corpus_files(root)
    passages: list[Passage] = []
    seen: dict[str, str] = {}
    for path in files:
        for where, obj in _read_jsonl(path):
            passage = parse_passage(obj, where)
            if passage.id in seen:
                raise CorpusError(
                    f"{where}: field 'id': duplicate id {passage.id!r}, first defined at {seen[passage.id]}; "
                    "give this passage a new id"
                )
            seen[passage.id] = where
            passages.append(passage)
    if not passages:
        raise CorpusError(
            f"{root}: the corpus is empty (no passages in {', '.join(str(f) for f in files)}); "
            "add one JSON object per line (see kb/schema.md)"
        )
    passages.sort(key=lambda p: p.id)
    rel = tuple(str(_relative(f, root_dir)) for f in files)
    return Corpus(passages=tuple(passages), files=rel, sha256=corpus_sha256(passages))


def parse_passage(obj: Any, where: str) -> Passage:
    """Validate one decoded JSON line; ``where`` ("file:line") prefixes every error."""
    if not isinstance(obj, Mapping):
        raise CorpusError(f"{where}: expected a JSON object per line, got {type(obj).__name__}")
    unknown = sorted(set(obj) - set(FIELDS))
    if unknown:
        raise CorpusError(f"{where}: unknown field {unknown[0]!r}; fields are {', '.join(FIELDS)}")
    missing = [name for name in FIELDS if name not in obj and name not in OPTIONAL_FIELDS]
    if missing:
        raise CorpusError(f"{where}: missing field {missing[0]!r} ({FIELDS[missing[0]]})")
    pid = _string(obj, "id", where)
    if not _ID_RE.match(pid):
        raise CorpusError(f"{where}: field 'id': {pid!r} is not like 'ovt-012' ({FIELDS['id']})")
    text = " ".join(_string(obj, "text", where).split())
    if not MIN_TEXT <= len(text) <= MAX_TEXT:
        raise CorpusError(
            f"{where}: field 'text': {len(text)} characters, expected {MIN_TEXT} to {MAX_TEXT}; "
            "state one rule per passage and split longer ones"
        )
    situation = ""
    if "situation" in obj:
        situation = " ".join(_string(obj, "situation", where).split())
        if len(situation) > MAX_SITUATION:
            raise CorpusError(
                f"{where}: field 'situation': {len(situation)} characters, at most {MAX_SITUATION}; "
                "describe the situation in one short sentence"
            )
    questions: list[str] = []
    if "questions" in obj:
        questions = [" ".join(q.split()) for q in _string_list(obj, "questions", where)]
        if len(questions) > MAX_QUESTIONS:
            raise CorpusError(
                f"{where}: field 'questions': {len(questions)} questions, at most {MAX_QUESTIONS}; keep the ones "
                "that say best what the passage answers"
            )
        for question in questions:
            if not question or len(question) > MAX_QUESTION:
                raise CorpusError(
                    f"{where}: field 'questions': {question[:40]!r} has {len(question)} characters, expected "
                    f"1 to {MAX_QUESTION}; ask one short question"
                )
    jurisdiction = _string(obj, "jurisdiction", where)
    if jurisdiction not in JURISDICTIONS:
        raise CorpusError(f"{where}: field 'jurisdiction': {jurisdiction!r} is not one of {', '.join(JURISDICTIONS)}")
    kind = _string(obj, "kind", where)
    if kind not in KINDS:
        raise CorpusError(f"{where}: field 'kind': {kind!r} is not one of {', '.join(KINDS)}")
    tags = _string_list(obj, "tags", where)
    for tag in tags:
        if not _TAG_RE.match(tag):
            raise CorpusError(f"{where}: field 'tags': {tag!r} is not a lowercase snake_case word")
    scenarios = _string_list(obj, "scenarios", where)
    for scenario in scenarios:
        if scenario not in SCENARIOS:
            raise CorpusError(f"{where}: field 'scenarios': {scenario!r} is not one of {', '.join(SCENARIOS)}")
    try:
        prior = WeightPrior.from_json(obj["prior"])
    except PriorError as exc:
        raise CorpusError(f"{where}: field 'prior': {exc}") from exc
    return Passage(
        id=pid,
        text=text,
        source=_string(obj, "source", where),
        provision=_string(obj, "provision", where),
        jurisdiction=jurisdiction,
        kind=kind,
        tags=tuple(dict.fromkeys(tags)),
        scenarios=tuple(s for s in SCENARIOS if s in scenarios),
        prior=prior,
        situation=situation,
        questions=tuple(dict.fromkeys(questions)),
    )


def _read_jsonl(path: Path) -> Iterator[tuple[str, Any]]:
    """Yield ("file:line", decoded object) for every non-blank line; lines starting with // are comments."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CorpusError(f"{path}: cannot read corpus file ({exc.strerror}); check its permissions") from exc
    try:
        content = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise CorpusError(f"{path}:{line}: not valid UTF-8; save the file as UTF-8") from exc
    for number, line in enumerate(content.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("//"):
            continue
        where = f"{path}:{number}"
        try:
            obj = json.loads(stripped)
        except json.JSONDecodeError as exc:
            raise CorpusError(
                f"{where}: malformed JSON at column {exc.colno}: {exc.msg}; each line must be one JSON object"
            ) from exc
        yield where, obj


def read_jsonl(path: str | Path) -> Iterator[tuple[str, Any]]:
    """Public form of the JSONL reader (the eval set uses it too)."""
    return _read_jsonl(Path(path))


def _string(obj: Mapping[str, Any], name: str, where: str) -> str:
    value = obj[name]
    if not isinstance(value, str) or not value.strip():
        raise CorpusError(f"{where}: field {name!r}: expected a non-empty string ({FIELDS[name]})")
    return value.strip()


def _string_list(obj: Mapping[str, Any], name: str, where: str) -> list[str]:
    value = obj[name]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise CorpusError(f"{where}: field {name!r}: expected a non-empty list of strings ({FIELDS[name]})")
    return list(value)


def _relative(path: Path, root: Path) -> Path:
    try:
        return path.resolve().relative_to(root.resolve())
    except ValueError:
        return path

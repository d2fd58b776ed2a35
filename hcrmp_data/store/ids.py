"""Artifact ids: a content address of *what was asked for*, not of what came out.

``id = kind + "-" + sha256(canonical JSON of kind, format version, implementation version, config,
input ids)[:16]``. The implementation version is part of it so that a stage whose code changed what it
produces (a fixed bug) gets a new id instead of silently reusing a stale artifact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from hcrmp_data.config import canonical_json
from hcrmp_data.errors import HcrmpError

ID_SCHEME = 1  # bump only if the identity document below changes shape (it renames every artifact)
ID_HEX_LEN = 16
KIND_PATTERN = r"[a-z][a-z0-9_]*"
_KIND_RE = re.compile(rf"^{KIND_PATTERN}$")
_ID_RE = re.compile(rf"^({KIND_PATTERN})-([0-9a-f]{{{ID_HEX_LEN},64}})$")

Determinism = Literal["exact", "platform"]
DETERMINISM_CLASSES: tuple[str, ...] = ("exact", "platform")


def is_artifact_id(text: str) -> bool:
    """True when ``text`` has the shape of an artifact id (``kind-<hex>``)."""
    return bool(_ID_RE.match(text))


def kind_of(artifact_id: str) -> str:
    """The kind encoded in an id; raises HcrmpError for something that is not an id."""
    match = _ID_RE.match(artifact_id)
    if not match:
        raise HcrmpError(
            f"{artifact_id!r} is not an artifact id (expected KIND-HEX, e.g. kb-0123456789abcdef); "
            "list ids with `hcrmp-data ls`"
        )
    return match.group(1)


def _plain_config(config: Any) -> dict[str, Any]:
    """Config as the plain JSON dict that is hashed and stored (dataclasses are converted)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        config = dataclasses.asdict(config)
    if not isinstance(config, Mapping):
        raise HcrmpError(f"artifact config must be a mapping or dataclass, got {type(config).__name__}")
    try:
        return json.loads(canonical_json(config))
    except (TypeError, ValueError) as exc:
        raise HcrmpError(
            f"artifact config is not canonical JSON ({exc}); use str/int/float/bool/None, lists and "
            "string-keyed tables only, and no NaN or infinity"
        ) from exc


@dataclass(frozen=True)
class ArtifactSpec:
    """Everything that determines an artifact's id: what to build and from which inputs.

    Build it from the stage's resolved dataclass config so that two runs asking for the same thing
    share one artifact, and any change to code (``impl_version``), format or config gets a new one.
    """

    kind: str  # stage name, e.g. "kb", "rollout"; lowercase letters, digits, underscores
    format_version: int  # layout of the files; readers check it (Artifact.require_format)
    impl_version: int  # bumped when stage code changes what it produces for the same config
    config: Mapping[str, Any] = field(default_factory=dict)  # resolved config, JSON-able or a dataclass
    inputs: tuple[str, ...] = ()  # ids of the artifacts this one is computed from, in meaningful order
    determinism: Determinism = "platform"  # "exact": same bytes on any platform; see docs/store.md

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not _KIND_RE.match(self.kind):
            raise HcrmpError(
                f"artifact kind {self.kind!r} is invalid: use lowercase letters, digits and underscores, "
                "starting with a letter (e.g. 'kb', 'rollout')"
            )
        for name in ("format_version", "impl_version"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise HcrmpError(f"artifact {self.kind!r}: {name} must be an integer >= 1, got {value!r}")
        if self.determinism not in DETERMINISM_CLASSES:
            raise HcrmpError(
                f"artifact {self.kind!r}: determinism must be one of {DETERMINISM_CLASSES}, "
                f"got {self.determinism!r}"
            )
        if isinstance(self.inputs, str):
            raise HcrmpError(f"artifact {self.kind!r}: inputs must be a sequence of ids, not one string")
        inputs = tuple(self.inputs)
        for input_id in inputs:
            if not isinstance(input_id, str) or not is_artifact_id(input_id):
                raise HcrmpError(f"artifact {self.kind!r}: input {input_id!r} is not an artifact id")
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "config", _plain_config(self.config))

    def identity(self) -> dict[str, Any]:
        """The document whose hash is the id (creation time, host and determinism are not in it)."""
        return {
            "id_scheme": ID_SCHEME,
            "kind": self.kind,
            "format_version": self.format_version,
            "impl_version": self.impl_version,
            "config": dict(self.config),
            "inputs": list(self.inputs),
        }

    @property
    def id(self) -> str:
        """Deterministic id ``kind-<16 hex>``; same spec, same id, on any machine."""
        digest = hashlib.sha256(canonical_json(self.identity()).encode("ascii")).hexdigest()
        return f"{self.kind}-{digest[:ID_HEX_LEN]}"


def id_from_manifest(manifest: Mapping[str, Any]) -> str:
    """Recompute the id a manifest claims, from its identity fields (used by verify)."""
    spec = ArtifactSpec(
        kind=manifest["kind"],
        format_version=manifest["format_version"],
        impl_version=manifest["impl_version"],
        config=manifest["config"],
        inputs=tuple(manifest["inputs"]),
        determinism=manifest.get("determinism", "platform"),
    )
    return spec.id

"""The top-level Python API: lazy names that resolve to the real objects, and an instant import."""

from __future__ import annotations

import subprocess
import sys

import pytest

import hcrmp_data


def test_lazy_names_resolve() -> None:
    from hcrmp_data.hints.cache import SemanticCache
    from hcrmp_data.sim import make_env
    from hcrmp_data.store import open_artifact

    assert hcrmp_data.open_artifact is open_artifact
    assert hcrmp_data.make_env is make_env
    assert hcrmp_data.SemanticCache is SemanticCache
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        hcrmp_data.nope  # noqa: B018


def test_import_loads_nothing_heavy() -> None:
    heavy = "{'torch', 'libsumo', 'faiss', 'duckdb'}"
    code = f"import sys, hcrmp_data, hcrmp_data.cli; print(sorted({heavy} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr

"""hcrmp-data: offline, deterministic reproduction toolkit for HCRMP on SUMO.

The public Python API beside the CLI (each name imports its module on first use, so
``import hcrmp_data`` and ``hcrmp-data --help`` stay instant)::

    import hcrmp_data as hd
    art = hd.open_artifact("rollout-0123abcd...")        # or a path; .table("steps") -> pyarrow.Table
    con = art.duckdb()                                    # DuckDB views over its tables
    env = hd.make_env("trilemma", "high")                 # Gymnasium env over SUMO (one per process)
    policy = hd.load_policy("checkpoint-...")             # id or path of a checkpoint artifact
    cache = hd.SemanticCache(hd.open_artifact("hints-..."), run_seed=0)
    kb = hd.open_kb(None)                                 # the latest KB artifact under the home
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "open_artifact": ("hcrmp_data.store", "open_artifact"),
    "Store": ("hcrmp_data.store", "Store"),
    "make_env": ("hcrmp_data.sim", "make_env"),
    "make_vec_env": ("hcrmp_data.sim", "make_vec_env"),
    "SemanticCache": ("hcrmp_data.hints.cache", "SemanticCache"),
    "open_cache": ("hcrmp_data.hints.cache", "open_cache"),
    "open_kb": ("hcrmp_data.kb", "open_kb"),
}

__all__ = ["__version__", "load_policy", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'hcrmp_data' has no attribute {name!r}")


def load_policy(ref: str, home: str | None = None) -> Any:
    """The trained policy network of a checkpoint artifact, by id (under the home) or by path, in eval mode."""
    from pathlib import Path

    from hcrmp_data.rl.policy import load_policy as _load
    from hcrmp_data.store import open_artifact

    path = Path(ref)
    return _load(path if path.exists() else open_artifact(ref, home=home).path)

"""hcrmp-data: offline, deterministic reproduction toolkit for HCRMP on SUMO.

Heavy dependencies (libsumo, torch, faiss, duckdb) are imported where used, never here,
so that ``import hcrmp_data`` and ``hcrmp-data --help`` stay instant.
"""

from __future__ import annotations

__version__ = "0.1.0"

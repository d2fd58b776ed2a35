"""The C twins of the env's per-step kernels (``_native.c``), or None where the package was built
without a C compiler, or where ``HCRMP_KERNELS=python`` asks for the plain-Python kernels (to compare or
to rule the C ones out); then the plain-Python kernels run, with the same answers bit for bit.

``c`` is read at each call, so a test can set it to None to run the Python kernels.
"""

from __future__ import annotations

import os
from types import ModuleType

KERNELS_ENV = "HCRMP_KERNELS"  # "python": use the plain-Python kernels even where the C ones are built

try:
    from hcrmp_data.sim import _native as _compiled
except ImportError:  # an install without a C compiler: slower, same answers
    _compiled = None

c: ModuleType | None = None if os.environ.get(KERNELS_ENV, "").lower() == "python" else _compiled


def kernels() -> str:
    """Which kernels the env steps with: ``"c"`` or ``"python"`` (benchmarks report it)."""
    return "python" if c is None else "c"

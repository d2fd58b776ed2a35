"""One way to derive seeds: every random draw comes from (run seed, purpose).

Deriving with SHA-256 rather than ``seed + i`` keeps streams for different purposes
independent and stable when new purposes are added.
"""

from __future__ import annotations

import hashlib
import os
import random

import numpy as np

_MASK_31 = (1 << 31) - 1  # SUMO's --seed and many libraries want a non-negative int32


def derive_seed(seed: int, *purpose: str | int) -> int:
    """A 31-bit seed for ``purpose`` derived from ``seed``; same inputs, same output, any platform."""
    text = "/".join([str(int(seed)), *map(str, purpose)])
    digest = hashlib.sha256(text.encode()).digest()
    return int.from_bytes(digest[:8], "little") & _MASK_31


def rng(seed: int, *purpose: str | int) -> np.random.Generator:
    """A numpy Generator for ``purpose`` (PCG64, platform-independent streams)."""
    return np.random.Generator(np.random.PCG64(derive_seed(seed, *purpose)))


def pin_threads(n: int = 1) -> dict[str, int]:
    """Pin BLAS/OpenMP/torch thread counts so reductions run in a fixed order; return what was set."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)
    settings = {"omp": n}
    try:
        import torch

        torch.set_num_threads(n)
        settings["torch"] = torch.get_num_threads()
    except ImportError:  # torch is a dependency, but seeding must not require it
        pass
    return settings


def seed_everything(seed: int) -> None:
    """Seed Python, numpy's legacy global RNG and torch from one run seed."""
    random.seed(derive_seed(seed, "python"))
    np.random.seed(derive_seed(seed, "numpy-global"))
    try:
        import torch

        torch.manual_seed(derive_seed(seed, "torch"))
    except ImportError:
        pass

"""The platform fingerprint recorded in every manifest, and the key that says "same platform".

Floating-point results of torch, FAISS and SUMO can change with the CPU instruction set (FMA, AVX-512
kernels), the library versions and the thread count. ``platform_key`` hashes what can change bits:
CPU architecture and ISA level, OS, Python minor version, and torch/numpy/faiss/SUMO versions. Thread
counts are recorded (the determinism policy pins them) but not keyed: a different count on the same
platform is a policy violation that ``verify --lock`` should report as a mismatch, not excuse.

Nothing here imports torch, faiss or libsumo: versions come from package metadata so the fingerprint
is the same whether or not a stage happened to load them (and libsumo never enters this process).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import sys
from functools import lru_cache
from typing import Any

from hcrmp_data import __version__
from hcrmp_data.config import canonical_json

# Distribution names whose versions go into every manifest.
RECORDED_PACKAGES = (
    "numpy",
    "pyarrow",
    "torch",
    "faiss-cpu",
    "libsumo",
    "eclipse-sumo",
    "duckdb",
    "click",
    "safetensors",
    "gymnasium",
    "sentence-transformers",
)
# Of those, the ones whose version can change numeric results (part of the platform key).
KEYED_PACKAGES = ("numpy", "torch", "faiss-cpu", "libsumo")
KEYED_FIELDS = ("machine", "isa_level", "system", "python", "byteorder", "versions")
THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

_X86_LEVELS = (
    ("x86-64-v2", {"cx16", "lahf_lm", "popcnt", "pni", "sse4_1", "sse4_2", "ssse3"}),
    ("x86-64-v3", {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"}),
    ("x86-64-v4", {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}),
)


def package_version(name: str) -> str | None:
    """Installed version of a distribution, or None; never imports the package."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def package_versions() -> dict[str, str | None]:
    """Versions of hcrmp-data, Python and the packages that shape artifacts."""
    versions: dict[str, str | None] = {"hcrmp-data": __version__, "python": platform.python_version()}
    versions.update({name: package_version(name) for name in RECORDED_PACKAGES})
    return versions


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() in ("flags", "Features"):
                    return set(value.split())
    except OSError:
        pass
    return set()


def isa_level(machine: str | None = None, flags: set[str] | None = None) -> str:
    """Instruction-set level: ``x86-64-v1..v4``, ``aarch64[+sve]``, or the bare machine name."""
    machine = (machine or platform.machine()).lower()
    flags = _cpu_flags() if flags is None else flags
    if machine in ("x86_64", "amd64"):
        level = "x86-64-v1"
        for name, needed in _X86_LEVELS:
            if not needed <= flags:
                break
            level = name
        return level
    if machine in ("aarch64", "arm64"):
        return "aarch64+sve" if "sve" in flags else "aarch64"
    return machine or "unknown"


def thread_settings() -> dict[str, Any]:
    """Thread counts in effect: the pinning env vars, and torch/faiss when already loaded."""
    threads: dict[str, Any] = {var: os.environ.get(var) for var in THREAD_ENV}
    threads["cpu_count"] = os.cpu_count()
    torch = sys.modules.get("torch")
    if torch is not None:
        threads["torch"] = torch.get_num_threads()
    faiss = sys.modules.get("faiss")
    if faiss is not None and hasattr(faiss, "omp_get_max_threads"):
        threads["faiss"] = faiss.omp_get_max_threads()
    return threads


def policy_checks(threads: dict[str, Any] | None = None) -> dict[str, bool]:
    """Determinism-policy facts about this process, recorded in manifests and surfaced by verify.

    ``threads_pinned``: every pinning variable is set to one value and torch (if loaded) agrees,
    as ``hcrmp_data.seeding.pin_threads`` leaves it. ``libsumo_in_parent``: libsumo was imported
    in this process, which the policy forbids for a process that starts environment workers.
    """
    threads = thread_settings() if threads is None else threads
    values = {threads.get(var) for var in THREAD_ENV}
    pinned = len(values) == 1 and None not in values
    if pinned and "torch" in threads:
        pinned = str(threads["torch"]) == next(iter(values))
    return {"threads_pinned": pinned, "libsumo_in_parent": "libsumo" in sys.modules}


@lru_cache(maxsize=1)
def _static_fingerprint() -> dict[str, Any]:
    return {
        "machine": platform.machine(),
        "isa_level": isa_level(),
        "system": platform.system(),
        "python": f"{sys.implementation.name}-{sys.version_info.major}.{sys.version_info.minor}",
        "byteorder": sys.byteorder,
        "versions": {name: package_version(name) for name in KEYED_PACKAGES},
    }


def platform_key(fingerprint: dict[str, Any] | None = None) -> str:
    """Short hash of the keyed part of a fingerprint: equal keys mean "matching platform"."""
    fp = fingerprint if fingerprint is not None else _static_fingerprint()
    keyed = {k: fp.get(k) for k in KEYED_FIELDS}
    return hashlib.sha256(canonical_json(keyed).encode("ascii")).hexdigest()[:16]


def fingerprint() -> dict[str, Any]:
    """The platform block of a manifest: keyed fields, the key, and the recorded thread counts."""
    fp = dict(_static_fingerprint())
    fp["versions"] = dict(fp["versions"])
    fp["key"] = platform_key(fp)
    fp["threads"] = thread_settings()
    return fp


def describe_difference(a: dict[str, Any], b: dict[str, Any]) -> str:
    """Human summary of how two fingerprints differ, e.g. ``torch 2.13.0 vs 2.14.0``."""
    parts = []
    for key in ("machine", "isa_level", "system", "python", "byteorder"):
        if a.get(key) != b.get(key):
            parts.append(f"{key} {a.get(key)} vs {b.get(key)}")
    va, vb = a.get("versions") or {}, b.get("versions") or {}
    for name in sorted(set(va) | set(vb)):
        if va.get(name) != vb.get(name):
            parts.append(f"{name} {va.get(name)} vs {vb.get(name)}")
    return ", ".join(parts) or "no keyed difference"

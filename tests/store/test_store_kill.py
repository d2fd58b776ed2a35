"""A writer killed with SIGKILL mid-build leaves nothing that reads as done, and a rerun completes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import ArtifactWriter, Store
from hcrmp_data.store.verify import verify

from .helpers import spec, steps_table

CHILD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import pyarrow as pa
    from hcrmp_data.store import ArtifactSpec, Store

    home, marker = sys.argv[1], Path(sys.argv[2])
    spec = ArtifactSpec(kind="tst_rollout", format_version=1, impl_version=1,
                        config={"seed": 7, "density": "high", "gamma": 0.99})

    def build(writer):
        writer.write_table("first", pa.table({"episode": [0, 1], "step": [0, 0]}))
        with open(writer.path("log/half.txt"), "w") as fh:  # a library file, half written
            fh.write("partial line without end")
            fh.flush()
            marker.write_text(spec.id)
            time.sleep(120)  # killed here
            fh.write(" never written")

    Store(home).build(spec, build)
    """
)


def _run_child_until_marker(tmp_path: Path, home: Path) -> subprocess.Popen[bytes]:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    marker = tmp_path / "marker"
    child = subprocess.Popen([sys.executable, str(script), str(home), str(marker)])
    deadline = time.monotonic() + 30
    while not marker.exists():
        if child.poll() is not None or time.monotonic() > deadline:
            child.kill()
            pytest.fail(f"child writer exited early or hung (status {child.returncode})")
        time.sleep(0.02)
    return child


def test_sigkill_mid_write_then_rerun_completes(tmp_path: Path) -> None:
    home = tmp_path / "home"
    store = Store(home)
    s = spec()
    child = _run_child_until_marker(tmp_path, home)
    try:
        # While the child lives, its lock keeps a second writer out.
        with pytest.raises(HcrmpError, match=rf"being built by another process \(pid {child.pid}\)"):
            store.build(s, lambda w: None)
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL

    # Nothing half-written is accepted as an artifact.
    assert not store.exists(s.id)
    assert store.list() == [] and store.latest("tst_rollout") is None
    with pytest.raises(HcrmpError, match="no artifact"):
        store.open(s.id)
    report = verify(None, store)
    assert report.ok and report.checks == []
    [temp] = store.temp_dirs()
    assert temp.id == s.id and not temp.busy, "a dead writer's lock is released by the kernel"

    # The rerun resumes in the same temp dir: keeps the whole table, redoes the half file.
    seen: dict[str, bool] = {}

    def build(writer: ArtifactWriter) -> None:
        seen["first_kept"] = writer.has_table("first")
        writer.write_table("second", steps_table())
        writer.path("log/half.txt").write_text("complete line\n")

    artifact, created = store.build(s, build)
    assert created and seen["first_kept"]
    assert artifact.id == s.id and sorted(artifact.tables) == ["first", "second"]
    assert artifact.file("log/half.txt").read_text() == "complete line\n"
    assert verify(artifact.id, store).ok
    assert store.temp_dirs() == []
    assert store.build(s, build)[1] is False

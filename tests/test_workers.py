"""Worker processes end with their parent (hcrmp_data.workers): the guard alone, and a SIGKILLed repro's tree."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hcrmp_data.workers import POLL_S, exit_with_parent

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process trees from /proc")

# Importable by spawned children (PYTHONPATH): an intermediate process starts one guarded child of each kind,
# prints its pid once the guard is armed, and sleeps until the test SIGKILLs it.
HELPER = '''
import multiprocessing as mp
import os
import time

from hcrmp_data import workers


def guarded(ready):
    workers.exit_with_parent()
    ready.set()
    time.sleep(600)


def watched(ready):
    workers._start_watchdog(mp.parent_process())  # the path of platforms without prctl
    ready.set()
    time.sleep(600)


def late(flag):
    parent = mp.parent_process()
    while os.getppid() == parent.pid:  # arm only once the parent is gone: prctl alone would never fire
        time.sleep(0.05)
    workers.exit_with_parent()
    open(flag, "w").close()
    time.sleep(600)


def main(kind, flag):
    ctx = mp.get_context("spawn")
    if kind == "pool":
        pool = workers.spawn_pool(1)  # held: an unreferenced executor shuts down and its worker exits
        pid = pool.submit(os.getpid).result()
    else:
        ready = ctx.Event()
        proc = ctx.Process(target=globals()[kind], args=(flag if kind == "late" else ready,))
        proc.start()
        pid = proc.pid
        if kind != "late":
            ready.wait(60)
    print(pid, flush=True)
    time.sleep(600)
'''


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, ppid, start time) from /proc, None once the pid is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[19])


def _is_tracker(pid: int) -> bool:
    try:
        return b"resource_tracker" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _tree(root: int) -> dict[int, tuple[int, int]]:
    """Every live process under ``root`` (root included): pid -> (ppid, start time)."""
    children: dict[int, list[int]] = {}
    procs: dict[int, tuple[int, int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) is not None and stat[0] not in "ZX":
            children.setdefault(stat[1], []).append(int(entry.name))
            procs[int(entry.name)] = stat[1], stat[2]
    found, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if pid in procs:
            found[pid] = procs[pid]
            todo += children.get(pid, [])
    return found


def _survivors(tree: dict[int, tuple[int, int]], within_s: float) -> list[int]:
    """The processes of ``tree`` still running (not zombies, pid not reused) after up to ``within_s``."""
    deadline = time.monotonic() + within_s
    while True:
        alive = [pid for pid, (_, start) in tree.items()
                 if (stat := _stat(pid)) is not None and stat[0] not in "ZX" and stat[2] == start]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


def _kill_all(pids: list[int]) -> None:
    """Clean up after a failure: the survivors would otherwise hold memory until the machine restarts."""
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.parametrize("kind", ["guarded", "watched", "late", "pool"])
def test_a_guarded_child_dies_with_its_parent(tmp_path: Path, kind: str) -> None:
    """SIGKILL of the intermediate process ends its guarded child (and its resource tracker) within seconds."""
    (tmp_path / "orphan_helper.py").write_text(HELPER)
    flag = tmp_path / "survived"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    top = subprocess.Popen([sys.executable, "-c", f"import orphan_helper; orphan_helper.main({kind!r}, {str(flag)!r})"],
                           env=env, stdout=subprocess.PIPE, start_new_session=True)
    try:
        assert top.stdout is not None
        child = int(top.stdout.readline())
        tree = _tree(top.pid)
        assert child in tree and any(_is_tracker(pid) for pid in tree), tree
    finally:
        top.kill()
        top.wait()
    left = _survivors(tree, within_s=3 * POLL_S + 2)
    _kill_all(left)
    assert not left, f"{kind}: still running after the parent's SIGKILL: {sorted(left)}"
    assert not flag.exists(), "the guard returned in a child whose parent was already gone"


def test_the_guard_is_a_no_op_outside_a_multiprocessing_child() -> None:
    """The test process (no multiprocessing parent) keeps running and starts no watchdog thread."""
    exit_with_parent()
    assert not [t for t in threading.enumerate() if t.name == "exit-with-parent"]


# Reaches eval in seconds and stays there a while (200 episodes); train's kill point trains 100x longer.
STALLED = """
[pipeline]
name = "orphans"
stages = ["train", "eval"]
[train]
methods = ["ppo"]
scenarios = ["trilemma"]
densities = ["medium"]
seeds = [0]
steps = 64
[train.ppo]
n_envs = 2
n_steps = 32
minibatch_size = 64
n_epochs = 1
network = { frames = 2, hidden_sizes = [16], gru_size = 16 }
[eval]
episodes = 200
bootstrap = 100
workers = 2
"""


def _stage_tree(top: subprocess.Popen[bytes], home: Path, stage: str, timeout_s: float) -> dict[int, tuple[int, int]]:
    """The repro's tree once two of ``stage``'s workers run under its pool worker (--jobs 2): train's env
    workers run before the checkpoint exists, the eval workers are the ones new after it."""
    in_train: set[int] = set()
    deadline = time.monotonic() + timeout_s
    while True:
        assert top.poll() is None, f"repro ended before its {stage} workers started"
        assert time.monotonic() < deadline, f"the {stage} workers did not start in time"
        tree = _tree(top.pid)
        trained = any((home / "artifacts" / "checkpoint").glob("*/manifest.json"))
        workers = {pid for pid, (ppid, _) in tree.items() if ppid not in (top.pid, os.getpid())}
        if not trained:
            in_train |= workers
        if len(workers - in_train if trained else workers) >= 2 and trained == (stage == "eval"):
            return tree
        time.sleep(0.1)


@pytest.mark.parametrize("stage", ["train", "eval"])
def test_a_killed_repro_leaves_no_process(tmp_path: Path, stage: str) -> None:
    """SIGKILL of ``repro`` ends every process of its tree within 10 s: the pool worker (--jobs 2), the env or
    eval workers it spawned, and multiprocessing's resource tracker."""
    profile = tmp_path / "orphans.toml"
    profile.write_text(STALLED if stage == "eval" else STALLED.replace("steps = 64", "steps = 6400"))
    home = tmp_path / "home"
    top = subprocess.Popen([sys.executable, "-m", "hcrmp_data", "--home", str(home), "repro", "--profile",
                            str(profile), "--jobs", "2"], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    left: list[int] = []
    try:
        tree = _stage_tree(top, home, stage, timeout_s=120)
        tracked = any(_is_tracker(pid) for pid in tree)
        top.kill()  # the top process only: its workers are on their own
        top.wait()
        left = _survivors(tree, within_s=10)
    finally:
        top.kill()
        _kill_all(left)
    assert len(tree) >= 5 and tracked, tree  # repro, resource tracker, pool worker, two workers under it
    assert not left, f"{stage}: still running 10 s after the repro's SIGKILL: {sorted(left)}"

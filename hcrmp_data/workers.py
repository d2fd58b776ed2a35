"""Worker processes end with their parent, so a killed run leaves no process behind.

Every process this package starts (pool workers, env workers, the one-env learner, the learn bench's
queue manager) calls ``exit_with_parent`` first. On Linux the kernel kills the worker when its parent
dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); elsewhere a daemon thread looks at the parent once a
second. A worker's own workers follow it the same way, so SIGKILL of the top process ends the whole
tree within seconds, and multiprocessing's resource tracker then reads end-of-file on its pipe and
exits by itself. The guard draws no random numbers and changes nothing a worker computes.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing.process import BaseProcess

POLL_S = 1.0  # how often the watchdog looks at its parent (platforms without prctl)
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_EXIT_CODE = 70  # exit status of a worker that found its parent gone (the kernel's kill is SIGKILL)


def exit_with_parent() -> None:
    """End this process when the process that started it ends (a no-op outside a multiprocessing child).

    Safe to call more than once: a pool initializer and an env factory may both call it in one worker.
    Assumes the ``spawn`` or ``fork`` start method, where the starting process is the OS parent.
    """
    import multiprocessing

    parent = multiprocessing.parent_process()
    if parent is not None:
        _guard(parent)


def spawn_pool(max_workers: int) -> ProcessPoolExecutor:
    """A pool of spawned processes (libsumo: one simulation each) that end when this process does."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    return ProcessPoolExecutor(max_workers=max_workers, mp_context=get_context("spawn"),
                               initializer=exit_with_parent)


@functools.cache
def _guard(parent: BaseProcess) -> None:
    """Arm once per process: the kernel's signal where there is one, else the watchdog thread."""
    if not (sys.platform.startswith("linux") and _kill_on_parent_death()):
        _start_watchdog(parent)
    elif os.getppid() != parent.pid:  # the parent died before prctl: the kernel will never signal us
        os._exit(_EXIT_CODE)


def _kill_on_parent_death() -> bool:
    """Ask Linux for SIGKILL when the parent dies; False where prctl is unavailable.

    SIGKILL, not SIGTERM: a worker inside libsumo or torch must stop too, and it holds nothing that
    needs cleanup the parent's own SIGKILL skipped. The kernel ties the signal to the parent *thread*
    that started us; every spawn here runs on a thread that outlives its children (the caller's, or
    ProcessPoolExecutor's manager thread).
    """
    import ctypes
    import signal

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    return prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0


def _start_watchdog(parent: BaseProcess) -> None:
    """Exit once the parent is gone: POSIX reparents us (``getppid`` changes), Windows closes its sentinel."""

    def watch() -> None:
        while os.getppid() == parent.pid and parent.is_alive():
            time.sleep(POLL_S)
        os._exit(_EXIT_CODE)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()

"""Where the train and eval stages run: in this process (default), a local process pool, or Ray tasks.

Every engine runs the same module-level task functions with the same arguments, and the tasks pin
their own threads and seeds (``ppo.train``, the eval workers), so the artifacts do not depend on the
engine: a Ray run writes the bytes a local run writes (tests/pipelines/test_engines.py). Each task
keeps the one-simulation-per-process rule itself: training and evaluation spawn their own env workers.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, Protocol

from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.workers import spawn_pool

ENGINES = ("local", "ray")


class Engine(Protocol):
    """Runs task functions; ``inline`` engines run them at submit time (progress bars then work)."""

    inline: bool

    def submit(self, fn: Callable[..., Any], *args: Any, cpus: int = 1) -> Future[Any]: ...

    def close(self) -> None: ...


class InlineEngine:
    """The default: each task runs in this process when submitted, one after another."""

    inline = True

    def submit(self, fn: Callable[..., Any], *args: Any, cpus: int = 1) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001  (handed to the caller through the future, like a pool)
            future.set_exception(exc)
        return future

    def close(self) -> None:
        return None


class PoolEngine:
    """A local pool of spawned processes: ``jobs`` tasks at once (each still spawns its own env workers)."""

    inline = False

    def __init__(self, jobs: int) -> None:
        self._pool = spawn_pool(jobs)

    def submit(self, fn: Callable[..., Any], *args: Any, cpus: int = 1) -> Future[Any]:
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayEngine:
    """Ray tasks on a running cluster (``address``) or a local Ray instance started here.

    The store must be one folder every node sees (a shared file system): tasks write their
    artifacts there with the store's usual temp-dir-and-rename, guarded by its per-id lock.
    """

    inline = False

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise HcrmpError("--engine ray needs the ray extra: pip install 'hcrmp-data[ray]'") from None
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            ray.init(address=address, num_cpus=num_cpus if address is None else None, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        self._cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remotes: dict[tuple[Callable[..., Any], int], Any] = {}

    def submit(self, fn: Callable[..., Any], *args: Any, cpus: int = 1) -> Future[Any]:
        cpus = max(1, min(cpus, self._cpus))  # a request larger than the cluster would wait forever
        key = (fn, cpus)
        if key not in self._remotes:
            self._remotes[key] = self._ray.remote(num_cpus=cpus, max_retries=0)(fn)
        return self._remotes[key].remote(*args).future()

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()


@dataclass(frozen=True)
class EngineOptions:
    """``repro --engine/--jobs/--ray-address``."""

    name: str = "local"  # local or ray
    jobs: int = 1  # local: train/eval tasks at once (1: in this process, with progress bars)
    address: str | None = None  # ray: cluster address (None: start a local Ray instance)
    num_cpus: int | None = None  # ray, local instance: CPUs to give it (None: all)

    def __post_init__(self) -> None:
        if self.name not in ENGINES:
            raise ConfigError(f"--engine {self.name!r}: choose {' or '.join(ENGINES)}")
        if self.jobs < 1:
            raise ConfigError(f"--jobs {self.jobs}: must be >= 1")
        if self.name != "ray" and self.address is not None:
            raise ConfigError("--ray-address is an --engine ray option")

    def make(self) -> Engine:
        if self.name == "ray":
            return RayEngine(self.address, self.num_cpus)
        return InlineEngine() if self.jobs == 1 else PoolEngine(self.jobs)

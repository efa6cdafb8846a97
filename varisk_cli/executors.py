"""Where rollouts run: in-process, a local process pool, or a Dask cluster.

Every executor evaluates a batch ``(thetas (B, D), seeds (B,))`` (and the trial index of each
rollout, None for evaluation rollouts) and returns the B rollouts in order. A rollout depends only
on its θ and its own seed, so the trials table is identical whatever the executor and worker count
(tested). Batches are split into one contiguous chunk per worker and each chunk goes through
``Task.rollout_seeds`` (the MuJoCo tasks step a chunk together).

Local pool workers die with the process that started them (Linux: ``PR_SET_PDEATHSIG``), so a
``kill -9`` of `varisk run` leaves no worker behind, nor the `command` processes a worker started;
a second Ctrl-C kills them too, instead of waiting for every chunk in flight.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.factory import TaskSpec, build_task
from varisk_cli.tasks.base import Rollout

Trials = Sequence[int | None] | None


def _worker_init(parent: int) -> None:
    """Workers leave Ctrl-C to the parent, which stops the run after the shard in flight, and die
    with it: a worker outliving a killed run would finish its chunk (and its commands) for nobody."""
    import signal

    from varisk_cli.processes import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(signal.SIGKILL, parent)


def run_chunk(spec: TaskSpec, thetas: np.ndarray, seeds: Sequence[int], trials: Trials = None) -> list[Rollout]:
    """Evaluate one chunk in this process (the function worker processes run)."""
    task = build_task(spec)
    return task.rollout_seeds(np.asarray(thetas, dtype=float), [int(s) for s in seeds],
                              list(trials) if trials is not None else [None] * len(seeds))


def build_check(spec: TaskSpec) -> str:
    """Build the task here and return where varisk was imported from (run on every Dask worker)."""
    import varisk_cli

    build_task(spec)
    return str(varisk_cli.__file__)


def _chunks(n: int, parts: int) -> list[slice]:
    parts = max(1, min(parts, n))
    edges = np.linspace(0, n, parts + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


def _part(trials: Trials, s: slice) -> list[int | None] | None:
    return None if trials is None else list(trials[s])


class Executor(Protocol):
    def map(self, spec: TaskSpec, thetas: np.ndarray, seeds: Sequence[int], trials: Trials = None) -> list[Rollout]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """In-process; the whole batch goes to ``rollout_batch`` at once."""

    workers = 1

    def map(self, spec: TaskSpec, thetas: np.ndarray, seeds: Sequence[int], trials: Trials = None) -> list[Rollout]:
        return run_chunk(spec, thetas, seeds, trials)

    def close(self) -> None:
        pass


class ProcessExecutor:
    """A local pool of ``workers`` processes (spawned, so MuJoCo's threads are never forked)."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                         initializer=_worker_init, initargs=(os.getpid(),))

    def map(self, spec: TaskSpec, thetas: np.ndarray, seeds: Sequence[int], trials: Trials = None) -> list[Rollout]:
        futs = [self._pool.submit(run_chunk, spec, thetas[s], list(seeds[s]), _part(trials, s))
                for s in _chunks(len(seeds), self.workers)]
        try:
            return [r for f in futs for r in f.result()]
        except KeyboardInterrupt:  # the second Ctrl-C: stop now, not after every worker's chunk
            self._kill_workers()
            raise

    def _kill_workers(self) -> None:
        """SIGKILL the pool's processes (their commands get SIGTERM, `processes.die_with_parent`);
        the chunks in flight are lost, as the shard they belong to is never stored."""
        for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
            proc.kill()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


#: Seconds a Dask client waits for the scheduler at ``--address`` before the run is refused.
CONNECT_TIMEOUT_S = 10.0


class DaskExecutor:
    """A Dask distributed cluster: the scheduler at ``address``, or a LocalCluster on loopback."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise UserError("--executor", "dask is not installed", "pip install 'varisk[dask]'") from None
        self._cluster: Any = None
        self.address = address
        if address:
            try:
                self._client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
            except (OSError, TimeoutError) as exc:
                raise UserError("--address", f"cannot reach a Dask scheduler at {address}: {exc}",
                                "start one (dask scheduler) or leave --address out for a local cluster") from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        else:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address=None)
            self._client = Client(self._cluster)
            self.workers = workers

    def check(self, spec: TaskSpec) -> None:
        """Every worker must build the task (varisk, the user's module, the MJCF assets) before a
        run is created: a worker that cannot is refused up front, with nothing written."""
        if self._cluster is not None:
            return  # local workers share this interpreter's installation
        try:
            self._client.run(build_check, spec)
        except UserError as exc:
            raise UserError("--address", f"a worker of the Dask cluster at {self.address} cannot build the task: "
                            f"{exc.message}", "install varisk (pip install 'varisk[dask]') and the task's module on "
                            "every worker, e.g. start `dask worker` with the same PYTHONPATH as varisk") from None
        except ImportError as exc:
            raise UserError("--address", f"a worker of the Dask cluster at {self.address} cannot import varisk: {exc}",
                            "install varisk (pip install 'varisk[dask]') in every worker's environment") from None

    def map(self, spec: TaskSpec, thetas: np.ndarray, seeds: Sequence[int], trials: Trials = None) -> list[Rollout]:
        futs = [self._client.submit(run_chunk, spec, thetas[s], list(seeds[s]), _part(trials, s), pure=False)
                for s in _chunks(len(seeds), self.workers)]
        return [r for chunk in self._client.gather(futs) for r in chunk]

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int = 1, address: str | None = None) -> Executor:
    if kind == "serial":
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(workers, address)
    raise UserError("--executor", f"unknown executor {kind!r}", "use serial, process or dask")

"""The two ways to run a sweep's tasks: a local process pool or a dask.distributed cluster.

Both run the same module-level task function on plain data (`worker`), behind one small
interface (submit, wait, result, abort, close); the suite (hftpc_bench/studies/suite.py)
uses them with its own task function.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.plugins import PLUGINS_ENV
from hftpc_bench.studies.sweep.worker import pin_threads, run_task

INSTALL_HINT = "install the extra: pip install -e .[distributed]"
#: what a worker runs: a task's plain data -> its result row
TaskFunction = Callable[[dict], dict]


def _init_worker(pids: Any, parent: int | None = None, plugins: str | None = None) -> None:
    """Process-pool initializer: pinned threads; Ctrl-C is the parent's to handle; the pid
    put into `pids` (a SimpleQueue), so that an abort can stop a running closed loop; the
    worker exits with the process that started the pool (`parent`), even after a SIGKILL
    of it (a worker's own parent is the forkserver, so both are watched). `plugins`: the
    parent's HFTPC_BENCH_PLUGINS now. A forked worker inherits the forkserver's environment,
    which is the one of the first pool this process started: a later sweep with other
    plugins (or none) would otherwise load the first one's."""
    import signal

    if plugins is None:
        os.environ.pop(PLUGINS_ENV, None)
    else:
        os.environ[PLUGINS_ENV] = plugins

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pin_threads()
    from hftpc_bench.studies.sweep.orphans import exit_with_parent

    exit_with_parent(parent)
    pids.put(os.getpid())


class Executor:
    """The two ways to run tasks, behind one small interface."""

    description: str = ""
    capacity: int = 1

    def submit(self, spec: dict) -> Any:
        raise NotImplementedError

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        raise NotImplementedError

    def result(self, future: Any) -> dict:
        return future.result()

    def abort(self) -> None:
        """Drop what has not finished; stop the workers promptly."""

    def close(self) -> None:
        pass


class LocalExecutor(Executor):
    """concurrent.futures processes; forkserver (spawn where unavailable), no fork.

    `task` is the function each worker runs on a task's plain data (the sweep's `run_task`,
    the suite's `suite_task`).
    """

    def __init__(self, workers: int, task: TaskFunction = run_task) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        methods = mp.get_all_start_methods()
        ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            # imported once in the server, inherited by every forked worker (a failed
            # preload is skipped by multiprocessing, so a missing controller cannot break this)
            ctx.set_forkserver_preload(["hftpc_bench.studies.sweep.worker",
                                        "hftpc_bench.studies.run",
                                        "hftpc_bench.loop.closed_loop",
                                        "hftpc_bench.controllers.registry"])
        self.worker_pids = ctx.SimpleQueue()  # each worker puts its pid here as it starts
        self.pids: set[int] = set()  # the pids read from it so far
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                        initializer=_init_worker,
                                        initargs=(self.worker_pids, os.getpid(),
                                                  os.environ.get(PLUGINS_ENV)))
        self.task = task
        self.capacity = workers
        self.description = f"processes ({ctx.get_start_method()}), {workers} worker(s)"

    def submit(self, spec: dict) -> Any:
        return self.pool.submit(self.task, spec)

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def workers(self) -> list[Any]:
        """This pool's worker processes: the children of this process whose pid a worker of
        this pool reported from its initializer."""
        import multiprocessing as mp

        while not self.worker_pids.empty():
            self.pids.add(self.worker_pids.get())
        return [p for p in mp.active_children() if p.pid in self.pids]

    def abort(self) -> None:
        procs = self.workers()
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # a running closed loop cannot be cancelled; its worker can
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)

    def close(self) -> None:
        self.pool.shutdown(wait=True)
        self.worker_pids.close()


class DaskExecutor(Executor):
    """The same task function on a dask.distributed cluster (existing or local); its
    futures' keys are `key_prefix`-<task id>."""

    def __init__(self, scheduler: str, workers: int, task: TaskFunction = run_task,
                 key_prefix: str = "hftpc-sweep") -> None:
        distributed = import_distributed()
        self.cluster = None
        if scheduler == "local":
            with _sigint_ignored():  # inherited by the worker processes: Ctrl-C is ours
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=40)
            self.client = distributed.Client(self.cluster)
            self.description = f"dask LocalCluster, {workers} worker(s) x 1 thread"
        else:
            try:
                self.client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"cannot connect to the dask scheduler at '{scheduler}' "
                                 f"({exc})", key="--scheduler") from None
            self.description = f"dask scheduler {scheduler}"
        threads = sum(w.get("nthreads", 1)
                      for w in self.client.scheduler_info().get("workers", {}).values())
        self.capacity = max(1, threads)
        self.client.run(pin_threads)
        self.submitted: list[Any] = []
        self.task, self.key_prefix = task, key_prefix

    def submit(self, spec: dict) -> Any:
        fut = self.client.submit(self.task, spec, key=f"{self.key_prefix}-{spec['task_id']}",
                                 pure=False)
        self.submitted.append(fut)
        return fut

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        deadline = time.monotonic() + timeout
        while True:
            done = [f for f in futures if f.done()]
            if done or time.monotonic() >= deadline:
                return done
            time.sleep(0.05)

    def abort(self) -> None:
        try:
            self.client.cancel([f for f in self.submitted if not f.done()], force=True)
        except Exception:  # noqa: BLE001 - best effort while stopping
            pass

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while child processes start (an ignored signal survives exec), so a
    terminal's Ctrl-C reaches only this process, which stops the sweep cleanly."""
    import signal

    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"--scheduler needs dask.distributed; {INSTALL_HINT}",
                         key="--scheduler") from None
    return distributed

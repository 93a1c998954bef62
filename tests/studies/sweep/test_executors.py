"""The local process pool: an abort stops a task that is still running."""

from __future__ import annotations

import time

import pytest

from hftpc_bench.studies.sweep.executors import LocalExecutor


@pytest.mark.slow
def test_abort_terminates_a_running_task():
    """A closed loop cannot be cancelled once it runs; abort() stops its worker instead (the
    pool's workers report their pid from the initializer)."""
    ex = LocalExecutor(1, task=time.sleep)  # the "task" sleeps for its spec's seconds
    try:
        fut = ex.submit(120)
        deadline = time.monotonic() + 600  # a hang guard, not a speed check
        while not ex.workers():
            assert time.monotonic() < deadline, "no worker reported its pid within 600 s"
            time.sleep(0.05)
        procs = ex.workers()
        assert len(procs) == 1 and procs[0].is_alive() and not fut.done()
        t0 = time.monotonic()
        ex.abort()
        assert time.monotonic() - t0 < 10
        assert not procs[0].is_alive()
    finally:
        try:
            ex.close()
        except Exception:  # noqa: BLE001 - the pool is broken by the abort
            pass

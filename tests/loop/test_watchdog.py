"""Issue 27: a controller step that hangs, exits or is interrupted cannot take the run down:
the wall budget's watchdog stops a hung step; sys.exit and KeyboardInterrupt are recorded."""

from __future__ import annotations

import math
import time

import pytest

from benchmarks import hostile
from hftpc_bench.controllers.registry import make_controller
from hftpc_bench.loop import closed_loop as simulate
from hftpc_bench.loop.watchdog import WallWatchdog
from hftpc_bench.spec.scenario import load_scenario_text


def _misbehaving(sc, action, at: int = 3):
    """qp-mpc whose step `at` does `action(result)` (raise, sleep, or return a changed one)."""
    ctrl = make_controller("qp-mpc", sc)
    real = ctrl.step

    def step(ctx):
        res = real(ctx)
        return action(res) if ctx.k >= at else res

    ctrl.step = step
    return ctrl


@pytest.mark.slow
def test_a_hung_step_is_stopped_by_the_wall_budget():
    sc = load_scenario_text(hostile.tiny(steps=50))
    ctrl = _misbehaving(sc, lambda res: time.sleep(120))
    t0 = time.perf_counter()
    run = simulate.simulate_controller(sc, "qp-mpc", controller=ctrl, max_wall_s=1.0)
    assert time.perf_counter() - t0 < 60  # not the 120 s of the sleep
    assert run.status == "timeout" and run.steps_run == 3
    assert "inside step 3" in run.message
    assert [e.kind for e in run.events] == ["step_over_budget"]


def test_the_watchdog_is_off_outside_its_block():
    import signal

    before = signal.getsignal(signal.SIGALRM)
    with WallWatchdog(0.2) as dog:
        assert dog.active
    assert signal.getsignal(signal.SIGALRM) == before
    assert signal.getitimer(signal.ITIMER_REAL)[0] == 0.0


@pytest.mark.parametrize("exc, status, word", [
    (SystemExit(0), "failed", "sys.exit(0)"),
    (KeyboardInterrupt(), "interrupted", "KeyboardInterrupt in step 3"),
])
def test_sys_exit_and_keyboard_interrupt_in_a_step_are_recorded(exc, status, word):
    sc = load_scenario_text(hostile.tiny())

    def boom(res):
        raise exc

    stop = simulate.StopFlag()
    run = simulate.simulate_controller(sc, "qp-mpc", controller=_misbehaving(sc, boom),
                                       stop=stop)
    assert run.status == status and run.steps_run == 3 and word in run.message
    assert stop.stopped == (status == "interrupted")


def test_a_negative_solve_time_is_invalid_data():
    import dataclasses

    sc = load_scenario_text(hostile.tiny())
    run = simulate.simulate_controller(sc, "qp-mpc", controller=_misbehaving(
        sc, lambda res: dataclasses.replace(res, solve_time_s=-5.0), at=0))
    assert all(math.isnan(v) for v in run.log.solve_ms)
    assert [e.kind for e in run.events] == ["invalid_solve_time"]


def test_the_first_stop_reason_is_kept():
    stop = simulate.StopFlag()
    for sig in ("SIGTERM", "SIGINT", "SIGHUP"):
        stop.set(f"stopped by signal {sig}")
    assert stop.reason == "stopped by signal SIGTERM"

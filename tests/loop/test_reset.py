"""`Controller.reset()`: an instance handed to the closed loop again runs exactly like a
fresh one (the loop calls reset before step 0), over whole runs for the two controllers
with the most step state (hftpc's vertex set and gain, qp-mpc's blended prediction); every
registered controller's reset is checked by tests/controllers/test_conformance.py."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.controllers import make_controller
from hftpc_bench.controllers.base import ControllerInfo
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario

from ..conftest import scenario_path

SIGNALS = ("x", "u", "x_hat", "gamma", "iterations", "certified")


def _same_run(a, b) -> None:
    assert a.status == b.status and a.steps_run == b.steps_run
    for name in SIGNALS:
        np.testing.assert_array_equal(getattr(a.log, name), getattr(b.log, name), err_msg=name)
    assert list(a.log.status) == list(b.log.status)


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "controller", "steps"), [
    ("switched_process", "hftpc", 40),  # fault detected: the faulty vertex set, u_comp
    ("fuzzy_pendulum", "qp-mpc", 30),  # T-S: the blended prediction kept between steps
])
def test_a_reused_instance_runs_like_a_fresh_one(scenario, controller, steps) -> None:
    sc = load_scenario(scenario_path(scenario))
    fresh = simulate_controller(sc, controller, steps=steps)
    inst = make_controller(controller, sc)
    first = simulate_controller(sc, controller, steps=steps, controller=inst)
    again = simulate_controller(sc, controller, steps=steps, controller=inst)
    _same_run(fresh, first)
    _same_run(fresh, again)  # without reset, the second run would start from the first's end
    # the run's counters start again (a no-op reset doubles them: counted 80 of 40 steps)
    keys = ("counts",) if controller == "hftpc" else ("blended_steps", "blended_rebuilds")
    assert [again.describe[k] for k in keys] == [fresh.describe[k] for k in keys]


@pytest.mark.slow
def test_info_names_the_solver_not_the_route() -> None:
    # a scenario whose design solve Clarabel certifies: on servo_network the all-modes design
    # LMI is infeasible, and the SCS fallback then grinds for a minute before the per-mode
    # remedy (what this test checks does not need that)
    sc = load_scenario(scenario_path("kothare1996_angular"))
    sc = with_settings(sc, "hftpc", fallback_solver="scs")
    info = make_controller("hftpc", sc).info()
    assert isinstance(info, ControllerInfo)
    assert info.solver == "clarabel" and info.route == "direct"
    assert info.solvers_used == "clarabel"  # the fallback counts once a step used it
    assert ControllerInfo("clarabel", fallback_solver="scs", fallback_steps=2).solvers_used == (
        "clarabel+scs")
    assert make_controller("qp-mpc", sc).info().solver == "daqp"

"""The contract every registered controller keeps (controllers/base.py, docs/extending.md),
checked on each name the registry holds — a plugin's controller too, when the test runs
with HFTPC_BENCH_PLUGINS naming its file (tests/controllers/test_tube_plugin.py does):

* `info()` is a ControllerInfo naming a solver, `describe()` a dict that JSON can hold;
* a step returns a ControlResult with u of shape (m,), finite and inside the input bounds,
  and a known status word;
* `reset()` forgets the steps: after other steps and a reset, the same context gives the
  same input as the first step did;
* a NaN estimate never passes for a success: the controller raises an HftpcError (the loop
  records it) or says the step failed, and any finite input it returns is inside the bounds;
* a one-step closed loop runs (the loop calls reset on a reused instance).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hftpc_bench.controllers import make_controller
from hftpc_bench.controllers.base import ControlContext, ControllerInfo, ControlResult
from hftpc_bench.controllers.registry import controller_names
from hftpc_bench.errors import HftpcError
from hftpc_bench.evaluation.statuses import STATUS_GROUPS, status_group
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.spec.scenario import load_scenario_text
from tests.spec.test_scenario import MINIMAL

U_MAX = 2.0
SCENARIO = MINIMAL + f"  bounds: {{u_max: {U_MAX}}}\n"


def _context(sc, x: list[float], k: int = 0) -> ControlContext:
    m, p = sc.model.m, sc.model.p
    x = np.asarray(x, float)
    rows = int(sc.model.delay.d_max) + 1
    ref = np.ones(len(sc.model.tracked))
    return ControlContext(k, k * sc.Ts, x, np.tile(x, (rows, 1)), np.zeros(m), np.zeros(p),
                          np.ones(len(sc.model.modes)), ref, np.tile(ref, (51, 1)), False,
                          np.zeros(m))


def _inside(u: np.ndarray) -> bool:
    return bool(np.all(u >= -U_MAX - 1e-9) and np.all(u <= U_MAX + 1e-9))


@pytest.fixture(scope="module")
def scenario():
    return load_scenario_text(SCENARIO)


@pytest.mark.slow
@pytest.mark.parametrize("name", controller_names())
def test_every_registered_controller_keeps_the_contract(scenario, name) -> None:
    sc = scenario
    ctrl = make_controller(name, sc)
    info = ctrl.info()
    assert isinstance(info, ControllerInfo) and isinstance(info.solver, str) and info.solver
    assert isinstance(ctrl.describe(), dict)
    json.dumps(ctrl.describe(), default=str)  # summary.json's `design` entry

    first = ctrl.step(_context(sc, [0.5, 0.0]))
    assert isinstance(first, ControlResult)
    u = np.asarray(first.u, float)
    assert u.shape == (sc.model.m,) and np.all(np.isfinite(u)) and _inside(u), u
    assert first.status in STATUS_GROUPS and not first.failed, first.status

    for k, x in enumerate(([1.5, -0.3], [-0.8, 0.4]), start=1):  # state the reset must drop
        ctrl.step(_context(sc, x, k))
    ctrl.reset()
    again = ctrl.step(_context(sc, [0.5, 0.0]))
    np.testing.assert_allclose(again.u, first.u, rtol=1e-7, atol=1e-9)
    assert again.status == first.status

    ctrl.reset()
    try:
        bad = ctrl.step(_context(sc, [float("nan"), 0.0]))
    except HftpcError:
        pass  # a documented failure: the loop records it and stops the run
    else:
        assert bad.failed or status_group(bad.status) in ("failed", "infeasible"), bad.status
        ub = np.asarray(bad.u, float)
        assert ub.shape == (sc.model.m,)
        if np.all(np.isfinite(ub)):
            assert _inside(ub), ub

    run = simulate_controller(sc, name, steps=1, controller=ctrl)
    assert run.steps_run == 1 and run.status == "ok", run.message
    assert np.all(np.isfinite(run.log.u)) and _inside(np.asarray(run.log.u))


def test_the_registry_lists_every_shipped_controller() -> None:
    """The parametrisation above reads the registry, so it cannot miss a controller that
    ships in the package (each module registers itself on discovery)."""
    shipped = {"hftpc", "hftpc-offline", "qp-mpc", "robust-qp-mpc"}
    assert shipped <= set(controller_names())

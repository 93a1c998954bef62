"""The simulated world of a closed loop: the same world for every controller, and a run
longer than the scenario's steps draws its plant's sequences for the steps it runs."""

from __future__ import annotations

import textwrap
from dataclasses import replace

import numpy as np
import pytest

from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.loop.simulator import Simulator
from hftpc_bench.spec.scenario import load_scenario_text

# random delays, a random parameter, measurement and process noise: every random stream
DOC = textwrap.dedent("""\
    name: drawn
    Ts: 0.1
    steps: 30
    seed: 5
    model:
      modes:
        - A: [[1.0, 0.1], [0.0, 0.9]]
          B: [[0.0], [0.1]]
          C: [[1.0, 0.0]]
          Ad: [[0.0, 0.0], [0.02, 0.0]]
      weights: {Q0: [[1.0, 0.0], [0.0, 0.1]], R0: 0.1}
      bounds: {u_min: [-5.0], u_max: [5.0]}
      delay: {min: 0, max: 2}
    plant:
      parameter: {draw: per_step, range: [-0.05, 0.05], A_coeff: [[0.0, 0.0], [0.0, 1.0]]}
    delay: {kind: random, range: [0, 2]}
    noise: {measurement_std: 0.001, process_std: [0.001, 0.001]}
    initial: {x0: [0.3, 0.0]}
    observer: {estimate: none}
    controllers:
      run: [qp-mpc]
      qp-mpc: {horizon: 5}
    """)


@pytest.fixture(scope="module")
def sc():
    return load_scenario_text(DOC)


def test_two_simulators_of_one_seed_are_the_same_world(sc):
    a, b = Simulator(sc, sc.steps, sc.seed), Simulator(sc, sc.steps, sc.seed)
    other = Simulator(sc, sc.steps, sc.seed + 1)
    u = np.array([0.5])
    for k in range(10):
        ma, mb = a.measure(k), b.measure(k)
        np.testing.assert_array_equal(ma.y_meas, mb.y_meas)
        assert a.delay(k) == b.delay(k)
        a.step(u, k), b.step(u, k), other.step(u, k)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, other.x)
    assert len(set(a.delays.tolist())) > 1  # the delays are drawn


def test_a_run_longer_than_the_scenario_is_the_scenario_with_more_steps(sc):
    """steps > sc.steps (an IndexError at the delay sequence once): the plant's delays and
    parameter draws are drawn for the steps run, as the scenario with `steps: 45` does."""
    longer = simulate_controller(sc, "qp-mpc", steps=45)
    assert longer.status == "ok" and longer.steps_run == 45
    assert len(Simulator(sc, 45, sc.seed).delays) == 45
    same = simulate_controller(replace(sc, steps=45), "qp-mpc")
    for key in ("x", "u", "y", "x_hat", "delay"):
        np.testing.assert_array_equal(getattr(longer.log, key), getattr(same.log, key),
                                      err_msg=key)
    assert set(longer.log.delay[30:].tolist()) <= {0, 1, 2}


def test_a_shorter_run_is_the_first_rows_of_the_full_world(sc):
    """steps < sc.steps keeps the scenario's world (its draws of sc.steps steps)."""
    short, full = simulate_controller(sc, "qp-mpc", steps=12), simulate_controller(sc, "qp-mpc")
    np.testing.assert_array_equal(short.log.delay, full.log.delay[:12])
    np.testing.assert_array_equal(short.log.x, full.log.x[:12])

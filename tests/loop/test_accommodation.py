"""Per-controller fault accommodation and estimation in the closed loop: each controller's
own observer and detector, `fault_accommodation: none`, labelled variants."""

from __future__ import annotations

import numpy as np
import pytest

import hftpc_bench.loop.closed_loop as loop
import hftpc_bench.loop.fault_estimation as estimation
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario_text

# a double integrator-like plant with an actuator bias from t = 1 s: qp-mpc compensates
# the estimated bias; without it the output keeps an offset
FAULTY = """\
name: faulty
Ts: 0.1
steps: 60
seed: 3
model:
  modes:
    - A: [[1.0, 0.1], [0.0, 0.9]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  weights: {Q0: [[1.0, 0.0], [0.0, 0.1]], R0: 0.1}
  bounds: {u_min: [-20.0], u_max: [20.0]}
faults:
  - {target: actuator, index: 0, kind: bias, onset: 1.0, magnitude: 2.0}
reference: {kind: constant, value: 1.0}
noise: {measurement_std: [0.001, 0.001]}
observer: {estimate: actuator, detection_threshold: 0.5}
controllers:
  run: [qp-mpc, same, plain]
  qp-mpc: {horizon: 5}
  same: {base: qp-mpc}
  plain: {base: qp-mpc, fault_accommodation: none}
"""

TRAJECTORY = ("x", "u", "y", "x_hat", "fa_hat", "fault_detected")


@pytest.fixture(scope="module")
def sc():
    return load_scenario_text(FAULTY)


@pytest.fixture
def seen(monkeypatch):
    """{controller name: the contexts its controller was handed}."""
    out: dict[str, list] = {}
    real = loop.make_controller

    def make(name, scenario):
        ctrl = real(name, scenario)
        inner = ctrl.step

        def step(ctx):
            out.setdefault(name, []).append(ctx)
            return inner(ctx)

        ctrl.step = step
        return ctrl

    monkeypatch.setattr(loop, "make_controller", make)
    return out


def _same_rows(a, b) -> None:
    for key in TRAJECTORY:
        np.testing.assert_array_equal(getattr(a.log, key), getattr(b.log, key), err_msg=key)


def test_a_variant_with_its_bases_settings_is_its_base(sc):
    base, same = simulate_controller(sc, "qp-mpc"), simulate_controller(sc, "same")
    assert same.controller == "same" and base.status == same.status == "ok"
    _same_rows(base, same)


def test_a_variant_without_the_estimate_is_its_base_set_so(sc):
    """The label changes nothing but the name: `plain` is qp-mpc with
    fault_accommodation: none, step for step."""
    plain = simulate_controller(sc, "plain")
    direct = simulate_controller(with_settings(sc, "qp-mpc", fault_accommodation="none"),
                                 "qp-mpc")
    _same_rows(plain, direct)


def test_without_the_estimate_the_controller_is_handed_none(sc, seen):
    plain = simulate_controller(sc, "plain")
    full = simulate_controller(sc, "qp-mpc")
    ctxs = seen["plain"]
    assert all(not c.fault_detected and not c.fa_hat.any() and not c.fs_hat.any()
               for c in ctxs)
    # its own observer and detector still ran: the rows record the estimate and detection
    assert np.abs(plain.log.fa_hat[-10:, 0]).min() > 1.0  # the bias of 2.0 is estimated
    assert plain.log.fault_detected[-1]
    assert any(c.fault_detected for c in seen["qp-mpc"])
    # and the estimate matters: qp-mpc with it tracks, without it keeps an offset
    e_full = np.abs(full.log.y_true[-10:, 0] - 1.0).max()
    e_plain = np.abs(plain.log.y_true[-10:, 0] - 1.0).max()
    assert e_full < 0.05 < e_plain


def test_each_loop_builds_its_own_observer_and_detector(sc, monkeypatch):
    made = {"observer": [], "detector": []}
    real_obs, real_det = estimation.make_estimator, estimation.FaultDetector

    def observer(*a, **k):
        made["observer"].append(real_obs(*a, **k))
        return made["observer"][-1]

    def detector(*a, **k):
        made["detector"].append(real_det(*a, **k))
        return made["detector"][-1]

    monkeypatch.setattr(estimation, "make_estimator", observer)
    monkeypatch.setattr(estimation, "FaultDetector", detector)
    alone = simulate_controller(sc, "plain")
    simulate_controller(sc, "qp-mpc")
    after = simulate_controller(sc, "plain")
    assert len({id(o) for o in made["observer"]}) == 3
    assert len({id(d) for d in made["detector"]}) == 3
    _same_rows(alone, after)  # nothing of one loop's estimation leaks into the next


def test_a_controller_with_an_observer_of_its_own(sc):
    """`observer:` in a controller's settings changes its loop's observer only."""
    text = FAULTY.replace("  plain: {base: qp-mpc, fault_accommodation: none}\n",
                          "  plain: {base: qp-mpc, fault_accommodation: none, "
                          "observer: {estimate: none}}\n")
    own = load_scenario_text(text)
    state_only = simulate_controller(own, "plain")
    assert not state_only.log.fa_hat.any() and not state_only.log.fault_detected.any()
    _same_rows(simulate_controller(sc, "qp-mpc"), simulate_controller(own, "qp-mpc"))
    # the augmented observer of the other `plain` estimated the bias (an unattributed
    # disturbance for it): the two `plain`s differ only in their observer
    assert np.abs(simulate_controller(sc, "plain").log.fa_hat[-1, 0]) > 1.0

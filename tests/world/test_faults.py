"""Every fault kind acts on the plant's signals exactly as specified."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.model.records import FaultEvent
from hftpc_bench.world.faults import FaultInjector


def inj(*events, m=2, p=2):
    return FaultInjector(tuple(events), m, p)


def test_loss_of_effectiveness_scales_one_actuator_from_onset_to_end():
    f = inj(FaultEvent("actuator", 0, "loe", onset=1.0, magnitude=0.4, end=2.0))
    u = np.array([10.0, 3.0])
    np.testing.assert_allclose(f.actuate(u, 0.99), [10.0, 3.0])
    np.testing.assert_allclose(f.actuate(u, 1.0), [6.0, 3.0])
    np.testing.assert_allclose(f.actuate(u, 1.99), [6.0, 3.0])
    np.testing.assert_allclose(f.actuate(u, 2.0), [10.0, 3.0])


def test_successive_loe_phases_replace_each_other_and_overlaps_multiply():
    f = inj(FaultEvent("actuator", 0, "loe", 0.0, 0.45, end=1.6),
            FaultEvent("actuator", 0, "loe", 1.6, 0.35, end=3.8),
            FaultEvent("actuator", 0, "loe", 3.8, 0.55))
    u = np.array([1.0, 0.0])
    assert f.actuate(u, 0.0)[0] == pytest.approx(0.55)
    assert f.actuate(u, 2.0)[0] == pytest.approx(0.65)
    assert f.actuate(u, 5.0)[0] == pytest.approx(0.45)
    g = inj(FaultEvent("actuator", 1, "loe", 0.0, 0.5), FaultEvent("actuator", 1, "loe", 0.0, 0.5))
    assert g.actuate(np.array([0.0, 1.0]), 1.0)[1] == pytest.approx(0.25)


def test_bias_and_drift():
    f = inj(FaultEvent("actuator", 1, "bias", 1.0, 0.7),
            FaultEvent("actuator", 0, "drift", 2.0, 0.5))
    np.testing.assert_allclose(f.actuate(np.zeros(2), 0.5), [0.0, 0.0])
    np.testing.assert_allclose(f.actuate(np.zeros(2), 1.5), [0.0, 0.7])
    np.testing.assert_allclose(f.actuate(np.zeros(2), 4.0), [1.0, 0.7])


def test_intermittent_pulses_of_loss_and_overpressure():
    f = inj(FaultEvent("actuator", 0, "intermittent", 1.0, 0.5, period=1.0, duty=0.25,
                       overshoot=0.0))
    u = np.array([2.0, 0.0])
    assert f.actuate(u, 1.1)[0] == pytest.approx(1.0)  # pulse on
    assert f.actuate(u, 1.5)[0] == pytest.approx(2.0)  # pulse off
    assert f.actuate(u, 2.2)[0] == pytest.approx(1.0)  # next pulse
    over = inj(FaultEvent("actuator", 0, "intermittent", 0.0, 0.0, overshoot=0.3, duty=0.5))
    assert over.actuate(u, 0.1)[0] == pytest.approx(2.6)


def test_sensor_loss_of_accuracy_bias_and_freeze():
    f = inj(FaultEvent("sensor", 0, "loss_of_accuracy", 0.0, 0.55, end=1.0),
            FaultEvent("sensor", 1, "bias", 0.5, -0.2),
            FaultEvent("sensor", 0, "freeze", 2.0, 0.0))
    assert f.sense(np.array([1.0, 1.0]), 0.5)[0] == pytest.approx(0.45)
    assert f.sense(np.array([1.0, 1.0]), 0.5)[1] == pytest.approx(0.8)
    assert f.sense(np.array([1.0, 1.0]), 1.5)[0] == pytest.approx(1.0)
    assert f.sense(np.array([3.0, 0.0]), 2.0)[0] == pytest.approx(3.0)  # frozen here
    assert f.sense(np.array([7.0, 0.0]), 2.5)[0] == pytest.approx(3.0)  # held
    assert f.sense(np.array([9.0, 0.0]), 9.0)[0] == pytest.approx(3.0)


def test_faults_never_touch_other_channels():
    f = inj(FaultEvent("actuator", 0, "loe", 0.0, 1.0), FaultEvent("sensor", 1, "freeze", 0.0, 0))
    np.testing.assert_allclose(f.actuate(np.array([5.0, 5.0]), 1.0), [0.0, 5.0])
    np.testing.assert_allclose(f.sense(np.array([5.0, 5.0]), 1.0)[0], 5.0)
    assert f.onsets == [0.0]


def test_stuck_actuator_holds_its_onset_output_until_end_whatever_is_commanded():
    f = inj(FaultEvent("actuator", 1, "stuck", onset=1.0, magnitude=0.0, end=3.0))
    np.testing.assert_allclose(f.actuate(np.array([1.0, 0.5]), 0.5), [1.0, 0.5])
    np.testing.assert_allclose(f.actuate(np.array([1.0, 0.7]), 1.0), [1.0, 0.7])  # onset
    np.testing.assert_allclose(f.actuate(np.array([-2.0, -5.0]), 2.0), [-2.0, 0.7])
    np.testing.assert_allclose(f.actuate(np.array([0.0, 4.0]), 3.0), [0.0, 4.0])  # released
    f.reset()
    np.testing.assert_allclose(f.actuate(np.array([0.0, 9.0]), 1.5), [0.0, 9.0])  # new run


def test_stuck_holds_the_output_of_the_channel_after_its_other_faults():
    f = inj(FaultEvent("actuator", 0, "loe", 0.0, 0.5),
            FaultEvent("actuator", 0, "stuck", 1.0, 0.0))
    assert f.actuate(np.array([4.0, 0.0]), 1.0)[0] == pytest.approx(2.0)
    assert f.actuate(np.array([8.0, 0.0]), 1.5)[0] == pytest.approx(2.0)

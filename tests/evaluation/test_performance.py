"""Error, constraint and fault metrics against signals whose answers are known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hftpc_bench.evaluation import metrics as M

# --------------------------------------------------------------------------- band


def test_band_takes_the_larger_of_absolute_and_relative() -> None:
    assert M.band(1.0, 0.02, 0.05) == pytest.approx(0.05)
    assert M.band(0.1, 0.02, 0.05) == pytest.approx(0.02)
    with pytest.raises(ValueError):
        M.band(1.0, -0.1, 0.05)


def test_reference_amplitude_uses_initial_error_for_a_constant_reference() -> None:
    assert M.reference_amplitude([1.0, 1.0, 1.0], [-0.7, 0.0, 0.0]) == pytest.approx(0.7)
    assert M.reference_amplitude([0.0, 0.6, 0.1], [0.1, 0.0, 0.0]) == pytest.approx(0.6)


# --------------------------------------------------------------------------- convergence


@pytest.mark.parametrize("tau,eps", [(0.5, 0.02), (0.2, 0.05), (1.3, 0.001)])
def test_convergence_time_of_decaying_exponential(tau: float, eps: float) -> None:
    Ts = 0.001
    t = np.arange(0, 12 * tau, Ts)
    e = np.exp(-t / tau)
    expected = tau * math.log(1 / eps)
    got = M.convergence_time(t, e, eps)
    assert expected - 1e-12 <= got <= expected + Ts


def test_convergence_time_edge_cases() -> None:
    t = np.arange(10) * 0.1
    assert M.convergence_time(t, np.zeros(10), 0.01) == 0.0
    e = np.zeros(10)
    e[-1] = 1.0
    assert math.isnan(M.convergence_time(t, e, 0.01))  # out of band at the last sample
    e = np.zeros(10)
    e[3] = np.nan  # NaN counts as outside the band
    assert M.convergence_time(t, e, 0.01) == pytest.approx(0.4)
    assert math.isnan(M.convergence_time(t, e, 0.01, start=5.0))  # empty window


def test_convergence_time_in_a_window_is_measured_from_its_start() -> None:
    Ts = 0.02
    t = np.arange(0, 6, Ts)
    e = np.zeros_like(t)
    e[(t >= 1.6 - 1e-9) & (t < 1.9 - 1e-9)] = 0.5  # a fault transient of 0.3 s at 1.6 s
    e[t >= 5.0 - 1e-9] = 0.5  # out of band later, after the window closes
    assert M.convergence_time(t, e, 0.1, start=1.6, end=3.8) == pytest.approx(0.3)
    assert M.convergence_time(t, e, 0.1, start=0.0, end=1.6) == 0.0
    assert math.isnan(M.convergence_time(t, e, 0.1, start=3.8))


def test_chattering_interval_of_square_wave_is_its_amplitude() -> None:
    Ts = 0.001
    t = np.arange(0, 3, Ts)
    square = 0.01 * np.where(np.sin(2 * np.pi * 5 * t + 0.1) >= 0, 1.0, -1.0)
    e = np.where(t < 1.0, 1.0, square)  # a transient, then chattering inside the band
    lo, hi = M.chattering_interval(t, e, 0.02, 0.0, None)
    assert (lo, hi) == (-0.01, 0.01)
    assert M.convergence_time(t, e, 0.02) == pytest.approx(1.0, abs=Ts)
    assert all(map(math.isnan, M.chattering_interval(t, np.ones_like(t), 0.02)))


def test_error_range() -> None:
    assert M.error_range([0.3, -1.5, 0.6, np.nan]) == (-1.5, 0.6)
    assert all(map(math.isnan, M.error_range([])))


# --------------------------------------------------------------------------- integrals


def test_iae_of_a_unit_step_error_is_its_length() -> None:
    e = np.r_[np.zeros(13), np.ones(37)]
    assert M.iae(e, 0.25) == 9.25
    assert M.iae(-e, 0.25) == 9.25


def test_ise() -> None:
    e = np.r_[np.zeros(5), 2.0 * np.ones(8)]
    assert M.ise(e, 0.5) == 16.0
    with pytest.raises(ValueError):
        M.ise(e, 0.0)


def test_chattering_index_of_square_waves() -> None:
    Ts = 0.01
    n = 101
    alt = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)  # flips every sample: TV = 2(n-1)
    assert M.chattering_index(alt, Ts) == pytest.approx(2.0 / Ts)
    period4 = np.tile([1.0, 1.0, -1.0, -1.0], 25)  # 100 samples, 49 jumps of 2
    assert M.chattering_index(period4, Ts) == pytest.approx(49 * 2 / (99 * Ts))
    two = np.column_stack([alt, np.full(n, 3.0)])  # a constant channel adds nothing
    assert M.chattering_index(two, Ts) == pytest.approx(2.0 / Ts)
    assert math.isnan(M.chattering_index([1.0], Ts))


def test_max_violation() -> None:
    v = np.array([[1.0, 5.0], [-3.0, 0.0], [0.5, -9.0]])
    assert M.max_violation(v, [-1.0, -np.inf], [2.0, np.inf]) == pytest.approx(2.0)
    assert M.max_violation(v, [-1.0, -10.0], [2.0, 4.0]) == pytest.approx(2.0)
    assert M.max_violation(v, -np.inf, np.inf) == 0.0
    assert M.max_violation(v, None, 4.5) == pytest.approx(0.5)
    assert M.max_violation(np.array([np.inf]), -np.inf, np.inf) == 0.0
    with pytest.raises(ValueError):
        M.max_violation(v, [0, 0, 0], None)


# --------------------------------------------------------------------------- faults


def test_detection_delay() -> None:
    t = np.arange(40) * 0.1
    det = np.zeros(40, dtype=bool)
    det[3] = True  # a false alarm before the onset does not count
    det[17:] = True
    assert M.detection_delay(t, det, 1.2) == pytest.approx(0.5)
    assert math.isnan(M.detection_delay(t, np.zeros(40, dtype=bool), 1.2))
    assert math.isnan(M.detection_delay(t, det, None))


def test_fault_estimation_rms() -> None:
    true = np.zeros((4, 2))
    est = np.array([[2.0, -2.0], [2.0, -2.0], [np.nan, 2.0], [-2.0, 2.0]])
    assert M.fault_estimation_rms(true, est) == pytest.approx(2.0)
    assert M.fault_estimation_rms(true, est, mask=[True, False, False, False]) == 2.0
    assert math.isnan(M.fault_estimation_rms(true, np.full((4, 2), np.nan)))


# --------------------------------------------------------------------------- properties


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-2, 2, allow_nan=False), min_size=1, max_size=60),
    st.floats(0.0, 1.0),
)
def test_convergence_properties(values: list[float], eps: float) -> None:
    e = np.array(values)
    t = np.arange(e.size) * 0.1
    ct = M.convergence_time(t, e, eps)
    lo, hi = M.chattering_interval(t, e, eps)
    if math.isnan(ct):
        assert abs(e[-1]) > eps and math.isnan(lo)
    else:
        assert 0.0 <= ct <= t[-1] + 1e-12
        assert -eps <= lo <= hi <= eps
        elo, ehi = M.error_range(e)
        assert elo <= lo and hi <= ehi


def test_times_are_on_the_sample_grid_not_float_noise() -> None:
    """t accumulated in floating point (t(k+1) = t(k) + 0.1, as a loop's clock): the
    convergence time from the sample nearest 6.0 s of a signal already in the band is 0
    (not 8.9e-16 s), and 3 samples later 0.3 (not 0.30000000000000004); a detection 2
    samples after the onset reads 0.2."""
    from hftpc_bench.evaluation import performance as P

    t = np.cumsum(np.full(120, 0.1)) - 0.1
    assert t[63] - 6.0 != 0.3 and t[60] != 6.0  # the grid itself is not exact
    e = np.zeros(120)
    assert P.convergence_time(t, e, 0.05, start=6.0 - 1e-9) == 0.0
    e[60:63] = 1.0
    assert P.convergence_time(t, e, 0.05, start=6.0) == 0.3
    det = t >= t[62]
    assert P.detection_delay(t, det, 6.0) == 0.2
    assert P.convergence_time(t, e, 0.05, start=6.05) == pytest.approx(0.25)  # off-grid kept

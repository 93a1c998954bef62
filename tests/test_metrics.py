"""Metrics against signals whose answers are known exactly (or to one sample)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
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


# --------------------------------------------------------------------------- timing


def test_timing_stats_by_hand() -> None:
    s = M.timing_stats([4.0, 1.0, np.nan, 3.0, 100.0, 2.0])
    # sorted finite values 1, 2, 3, 4, 100; linear percentile at rank q*(n-1)
    assert s["n"] == 5
    assert s["median"] == 3.0
    assert s["p95"] == pytest.approx(4.0 + 0.8 * 96.0)
    assert s["p99"] == pytest.approx(4.0 + 0.96 * 96.0)
    assert s["max"] == 100.0
    assert s["mean"] == pytest.approx(22.0)
    empty = M.timing_stats([])
    assert empty["n"] == 0 and all(math.isnan(empty[k]) for k in ("median", "p99", "max"))


def test_deadline_misses_counts_strictly_longer_steps() -> None:
    assert M.deadline_misses([1.0, 20.0, 20.001, 35.0, np.nan], 0.02) == 2


def test_shifted_geometric_mean() -> None:
    assert M.shifted_geometric_mean([0.0, 0.0]) == pytest.approx(0.0)
    assert M.shifted_geometric_mean([5.0]) == pytest.approx(5.0)
    x = np.array([1.0, 10.0, 100.0])
    expected = math.exp(np.mean(np.log(x + 10.0))) - 10.0
    assert M.shifted_geometric_mean(x) == pytest.approx(expected)
    with pytest.raises(ValueError):
        M.shifted_geometric_mean([-20.0])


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


# --------------------------------------------------------------------------- summary


def _steps(n: int = 101, Ts: float = 0.01, onset: float = 0.5) -> pd.DataFrame:
    """One controller: e = -exp(-t/0.1) first, a fault at `onset` giving -0.5 exp(-(t-on)/0.05)."""
    k = np.arange(n)
    t = k * Ts
    r = np.ones(n)
    y = np.where(t < onset - 1e-9, 1 - np.exp(-t / 0.1), 1 - 0.5 * np.exp(-(t - onset) / 0.05))
    u = np.where(k % 2 == 0, 1.0, 0.0)
    fa_true = np.where(t >= onset - 1e-9, 0.3, 0.0)
    df = pd.DataFrame(
        {
            "controller": "hftpc",
            "k": k,
            "t": t,
            "mode": np.where(t < 0.3, 0, 1),
            "r_0": r,
            "y_0": y + 0.001,
            "ytrue_0": y,
            "x_0": y,
            "xhat_0": y,
            "u_0": u,
            "fa_true_0": fa_true,
            "fa_hat_0": fa_true + 0.1,
            "fs_true_0": 0.0,
            "fs_hat_0": np.nan,
            "delay": 0,
            "status": np.where(k == 7, "infeasible", "optimal"),
            "certified": np.where(k == 9, 0.0, 1.0),
            "failed": k == 7,
            "solve_ms": np.full(n, 2.0),
            "step_ms": np.full(n, 3.0),
            "iterations": 5,
            "gamma": 1.0,
            "vertex_set": "all",
            "fault_detected": t >= onset + 0.05 - 1e-9,
            "warmup": k == 0,
        }
    )
    df.loc[0, ["solve_ms", "step_ms"]] = [900.0, 1000.0]  # the compiling first solve
    return df


KW = dict(Ts=0.01, band_abs=0.02, band_rel=0.02, fault_onsets=[0.5], steps_total=101)


def test_summarize_controller_keys_and_values() -> None:
    s = M.summarize_controller(_steps(), u_min=[-2.0], u_max=[0.5], y_min=None, y_max=[0.99], **KW)
    assert set(s) == {
        "status",
        "metrics",
        "timing",
        "failed_steps",
        "uncertified_steps",
        "steps_run",
        "steps_total",
        "status_counts",
        "status_groups",
        "stability",
    }
    assert set(s["metrics"]) == {
        "convergence_time_s",
        "convergence_time_faulty_s",
        "convergence_time_faulty_per_phase_s",
        "chattering_interval",
        "chattering_interval_faulty",
        "error_range",
        "chattering_index",
        "iae",
        "ise",
        "max_violation",
        "max_input_violation",
        "max_output_violation",
        "fault_estimation_rms",
        "detection_delay_s",
        "false_alarm_time_s",
        "band",
        "output_interval",
        "output_interval_faulty",
        "fault_onsets",
        "setpoint_steps_s",
        "tight_band",
    }
    m = s["metrics"]
    assert s["status"] == "ok"
    assert m["band"] == pytest.approx(0.02)  # A = |e(0)| = 1
    assert 0.1 * math.log(50) <= m["convergence_time_s"] <= 0.1 * math.log(50) + 0.01
    assert 0.05 * math.log(25) <= m["convergence_time_faulty_s"] <= 0.05 * math.log(25) + 0.01
    assert m["convergence_time_faulty_per_phase_s"] == [m["convergence_time_faulty_s"]]
    assert m["error_range"] == [-1.0, pytest.approx(-0.5 * math.exp(-0.5 / 0.05))]
    assert m["max_input_violation"] == pytest.approx(0.5)
    assert m["max_output_violation"] == pytest.approx(0.01 - 0.5 * math.exp(-10.0))
    assert m["max_violation"] == pytest.approx(0.5)
    assert m["fault_estimation_rms"] == pytest.approx(0.1)  # the all-NaN sensor estimate drops
    assert m["detection_delay_s"] == pytest.approx(0.05)
    assert m["chattering_index"] == pytest.approx(1.0 / 0.01)
    # timing excludes the warm-up row
    assert s["timing"]["solve_ms"]["max"] == 2.0 and s["timing"]["solve_ms"]["n"] == 100
    assert s["timing"]["step_ms"]["median"] == 3.0
    assert s["timing"]["overhead_ratio"] == pytest.approx(1.5)
    assert s["timing"]["deadline_misses"] == 0
    assert s["failed_steps"] == 1 and s["uncertified_steps"] == 1
    assert s["status_counts"] == {"infeasible": 1, "optimal": 100}
    assert (s["steps_run"], s["steps_total"]) == (101, 101)
    json.dumps(s, allow_nan=False)


def test_summarize_controller_nan_becomes_none_and_status_words() -> None:
    df = _steps()
    df["fa_hat_0"] = np.nan
    df["fault_detected"] = False
    s = M.summarize_controller(df, **{**KW, "fault_onsets": []})
    assert s["metrics"]["convergence_time_faulty_s"] is None  # no faults
    assert s["metrics"]["convergence_time_faulty_per_phase_s"] == []
    assert s["metrics"]["chattering_interval_faulty"] == [None, None]
    assert s["metrics"]["detection_delay_s"] is None
    assert s["metrics"]["fault_estimation_rms"] is None
    json.dumps(s, allow_nan=False)

    bad = _steps()
    bad.loc[60:, "x_0"] = np.inf
    assert M.summarize_controller(bad, **KW)["status"] == "diverged"
    failed = _steps()
    failed["failed"] = True
    assert M.summarize_controller(failed, **KW)["status"] == "failed"


def test_start_up_fault_belongs_to_the_initial_phase() -> None:
    s = M.summarize_controller(_steps(), **{**KW, "fault_onsets": [0.0, 0.5]})
    assert s["metrics"]["convergence_time_faulty_per_phase_s"] == [
        s["metrics"]["convergence_time_faulty_s"]
    ]
    assert s["metrics"]["convergence_time_s"] is not None


def test_json_safe() -> None:
    obj = {
        "a": np.float64(np.nan),
        "b": (np.int64(3), np.float32(1.5), float("inf")),
        "c": np.array([1.0, np.nan]),
        1: np.bool_(True),
    }
    out = M.json_safe(obj)
    assert out == {"a": None, "b": [3, 1.5, None], "c": [1.0, None], "1": True}
    assert type(out["b"][0]) is int and type(out["1"]) is bool
    json.dumps(out, allow_nan=False)


def test_definitions_cover_the_summary_metrics() -> None:
    for key in ("convergence_time_s", "chattering_interval", "error_range", "iae", "band"):
        assert M.METRIC_DEFINITIONS[key]


def test_detector_raised_before_any_fault_is_a_false_alarm() -> None:
    df = _steps()
    df["fault_detected"] = df["t"] >= 0.2  # raised at 0.2 s, the fault comes at 0.5 s
    s = M.summarize_controller(df, **KW)
    assert s["metrics"]["false_alarm_time_s"] == pytest.approx(0.2)
    df["fault_detected"] = df["t"] >= 0.55
    s = M.summarize_controller(df, **KW)
    assert s["metrics"]["false_alarm_time_s"] is None
    assert s["metrics"]["detection_delay_s"] == pytest.approx(0.05)


def test_setpoint_steps_end_the_initial_phase() -> None:
    Ts = 0.1
    t = np.arange(60) * Ts
    r = np.where(t < 3.0, 1.0, 0.6)
    y = np.where(t < 1.0, 0.0, r)  # reaches each set-point at once (at 1.0 s, then at 3.0 s)
    assert M.setpoint_steps(t, r, 0.02) == [pytest.approx(3.0)]
    df = pd.DataFrame({"k": np.arange(60), "t": t, "r_0": r, "ytrue_0": y, "u_0": 0.0})
    s = M.summarize_controller(df, Ts=Ts, band_abs=0.02, band_rel=0.0, fault_onsets=[],
                               steps_total=60)
    # converged 1.0 s after the start, judged before the set-point step at 3.0 s
    assert s["metrics"]["convergence_time_s"] == pytest.approx(1.0)

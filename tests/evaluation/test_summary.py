"""One controller's summary from a step log with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from hftpc_bench.evaluation import metrics as M
from hftpc_bench.evaluation.step_log import StepLog

# --------------------------------------------------------------------------- summary


def summarize(df: pd.DataFrame, **kw) -> dict:
    """summarize_controller of a steps table, as summary.json's dict."""
    return M.summarize_controller(StepLog.from_frame(df), **kw).to_dict()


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
    s = summarize(_steps(), u_min=[-2.0], u_max=[0.5], y_min=None, y_max=[0.99], **KW)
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
        "band_lost",
    }
    m = s["metrics"]
    assert m["band_lost"] == {}  # it converges and stays in the band
    assert s["status"] == "uncertified"  # step 9 is uncertified: never plain ok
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
    s = summarize(df, **{**KW, "fault_onsets": []})
    assert s["metrics"]["convergence_time_faulty_s"] is None  # no faults
    assert s["metrics"]["convergence_time_faulty_per_phase_s"] == []
    assert s["metrics"]["chattering_interval_faulty"] == [None, None]
    assert s["metrics"]["detection_delay_s"] is None
    assert s["metrics"]["fault_estimation_rms"] is None
    json.dumps(s, allow_nan=False)

    bad = _steps()
    bad.loc[60:, "x_0"] = np.inf
    assert summarize(bad, **KW)["status"] == "diverged"
    failed = _steps()
    failed["failed"] = True
    assert summarize(failed, **KW)["status"] == "failed"


def test_start_up_fault_belongs_to_the_initial_phase() -> None:
    s = summarize(_steps(), **{**KW, "fault_onsets": [0.0, 0.5]})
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
    from hftpc_bench.evaluation.metric_catalog import metric

    for key in ("convergence_time_s", "chattering_interval", "error_range", "iae", "band"):
        assert metric(key).definition
    assert M.METRIC_DEFINITIONS["error"]  # what the metrics are computed on


def test_detector_raised_before_any_fault_is_a_false_alarm() -> None:
    df = _steps()
    df["fault_detected"] = df["t"] >= 0.2  # raised at 0.2 s, the fault comes at 0.5 s
    s = summarize(df, **KW)
    assert s["metrics"]["false_alarm_time_s"] == pytest.approx(0.2)
    df["fault_detected"] = df["t"] >= 0.55
    s = summarize(df, **KW)
    assert s["metrics"]["false_alarm_time_s"] is None
    assert s["metrics"]["detection_delay_s"] == pytest.approx(0.05)


def test_setpoint_steps_end_the_initial_phase() -> None:
    Ts = 0.1
    t = np.arange(60) * Ts
    r = np.where(t < 3.0, 1.0, 0.6)
    y = np.where(t < 1.0, 0.0, r)  # reaches each set-point at once (at 1.0 s, then at 3.0 s)
    assert M.setpoint_steps(t, r, 0.02) == [pytest.approx(3.0)]
    df = pd.DataFrame({"k": np.arange(60), "t": t, "r_0": r, "ytrue_0": y, "u_0": 0.0})
    s = summarize(df, Ts=Ts, band_abs=0.02, band_rel=0.0, fault_onsets=[],
                               steps_total=60)
    # converged 1.0 s after the start, judged before the set-point step at 3.0 s
    assert s["metrics"]["convergence_time_s"] == pytest.approx(1.0)


def test_faulty_convergence_time_is_the_worst_of_two_fault_phases() -> None:
    """Two fault phases: the error returns into the band 0.3 s after the first onset (2.0 s)
    and 1.0 s after the second (5.0 s). The faulty-case convergence time is the worst phase
    (1.0 s; the min would read 0.3 s), and each phase's own figure is kept."""
    Ts = 0.1
    t = np.arange(90) * Ts
    r = np.ones_like(t)
    y = np.ones_like(t)
    y[(t > 1.95) & (t < 2.25)] = 0.5  # out of the band for 0.3 s after 2.0 s
    y[(t > 4.95) & (t < 5.95)] = 0.5  # out of the band for 1.0 s after 5.0 s
    df = pd.DataFrame({"k": np.arange(90), "t": t, "r_0": r, "ytrue_0": y, "u_0": 0.0})
    s = summarize(df, Ts=Ts, band_abs=0.02, band_rel=0.0, fault_onsets=[2.0, 5.0],
                  steps_total=90)
    met = s["metrics"]
    assert met["convergence_time_faulty_per_phase_s"] == [pytest.approx(0.3),
                                                          pytest.approx(1.0)]
    assert met["convergence_time_faulty_s"] == pytest.approx(1.0)


def test_a_run_with_most_steps_failed_does_not_read_ok():
    """Issue 27: 11 of 12 failed steps is no working controller."""
    from hftpc_bench.evaluation.statuses import mostly_failed

    assert mostly_failed(11, 12) and not mostly_failed(6, 12) and not mostly_failed(0, 0)

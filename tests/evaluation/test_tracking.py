"""The reference trajectory (trajectory.py), the controllers' `target` setting, and the
Table 4.4 metrics that separate two good trackers (tracking_metrics.py), on known answers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hftpc_bench.controllers.qp_mpc.controller as Q
from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.controllers.qp_mpc.problem import build_qp
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.trajectory import trajectory_map
from hftpc_bench.evaluation import metrics as M
from hftpc_bench.evaluation import tracking as T
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import ReferenceSpec, Switching
from hftpc_bench.model.references import setpoint_steps
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text
from tests.conftest import scenario_path
from tests.controllers.test_trajectory import double_integrator, sine
from tests.spec.test_scenario import MINIMAL

TS = 0.02
OMEGA = 2 * np.pi * 0.5


def summarize(df, **kw) -> dict:
    """summarize_controller of a steps table, as summary.json's dict."""
    return M.summarize_controller(StepLog.from_frame(df), **kw).to_dict()


def test_target_setting_is_validated_in_the_yaml() -> None:
    sc = load_scenario_text(MINIMAL + "controllers:\n  hftpc: {target: static}\n")
    assert sc.settings_of("hftpc").target == "static" and sc.settings_of("qp-mpc").target == "auto"
    with pytest.raises(Exception, match="target"):
        load_scenario_text(MINIMAL + "controllers:\n  qp-mpc: {target: moving}\n")


# ----------------------------------------------------------------------------- controllers


def test_qp_mpc_stage_targets_are_the_trajectory_and_reach_r_k_plus_N() -> None:
    model = double_integrator()
    mode = model.modes[0]
    N = 10
    st = QPMPCSettings(horizon=N, target="trajectory")
    r = sine(0, N + 1)
    tm = trajectory_map(model, mode, N + 1, with_fault=True)
    tr = tm.at(r, np.zeros(1))
    # started on the trajectory, the plan is the trajectory's input
    plan = solve_qp(build_qp(model, mode, tr.x[0][None], np.zeros(1), r, np.zeros(1), st),
                    "daqp")
    assert np.allclose(plan.x, tr.u[:N, 0], atol=1e-6)
    # the static target's terminal stage reads r(k+N), the last row of the preview
    static = st.model_copy(update={"target": "static"})
    moved = r.copy()
    moved[N] += 0.1
    q1 = build_qp(model, mode, [[0.0, 0.0]], np.zeros(1), r, np.zeros(1), static)
    q2 = build_qp(model, mode, [[0.0, 0.0]], np.zeros(1), moved, np.zeros(1), static)
    assert not np.allclose(q1.q, q2.q)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["qp-mpc", "hftpc"])
def test_closed_loop_tracks_a_sinusoid_with_the_trajectory_and_lags_without(name) -> None:
    text = (MINIMAL.replace("steps: 20", "steps: 150")
            + "reference: {kind: sine, amplitude: 0.5, frequency: 0.2}\n")
    worst = {}
    for target in ("static", "trajectory"):
        sc = load_scenario_text(
            text + f"controllers:\n  hftpc: {{target: {target}}}\n  qp-mpc: {{target: {target}}}\n")
        run = simulate_controller(sc, name)
        assert run.status == "ok" and run.describe["target"] == target
        e = run.log.y_true[:, 0] - run.log.r[:, 0]
        worst[target] = float(np.abs(e[50:]).max())
        if name == "hftpc":
            assert run.describe["counts"]["uncertified"] == 0
    # max |e| after 5 s (observer from defaults, not the exact state): 0.026 against 0.35
    # (qp-mpc) and 0.63 (hftpc) with the static target
    assert worst["trajectory"] < 0.1 * 0.5 and worst["static"] > 0.5 * 0.5


def test_auto_is_recorded_and_static_where_the_reference_is_piecewise_constant() -> None:
    sc = load_scenario(scenario_path("switched_process"))
    assert Q.QPMPC(sc).describe()["target"] == "static"
    sc = load_scenario(scenario_path("hybrid_arm"))
    d = Q.QPMPC(sc).describe()
    assert (d["target"], d["target_setting"]) == ("trajectory", "auto")


# ----------------------------------------------------------------------------- metrics


def test_output_interval_is_the_range_of_the_output_after_convergence() -> None:
    t = np.arange(100) * 0.1
    r = np.sin(t)
    e = np.where(t < 2.0, 0.5, 0.01)  # enters the band 0.02 at t = 2 for good
    y = r + e
    lo, hi = T.output_interval(t, y, e, 0.02)
    tail = y[t >= 2.0 - 1e-9]
    assert (lo, hi) == (tail.min(), tail.max())
    assert T.output_interval(t, y, np.full(100, 0.5), 0.02) == (pytest.approx(math.nan,
                                                                              nan_ok=True),) * 2


def test_peak_abs_error_within_a_window() -> None:
    t = np.arange(10) * 1.0
    e = np.array([0, 1, -5, 2, 0, 0, -3, 0, 0, 0], float)
    assert T.peak_abs_error(t, e) == 5.0
    assert T.peak_abs_error(t, e, 3.0, 9.0) == 3.0
    assert T.peak_abs_error(t, e, 3.0, 6.0) == 2.0  # [3, 6): t = 6 is outside
    assert math.isnan(T.peak_abs_error(t, e, 20.0, 30.0))


def test_fault_onset_table_recovery_into_eps_and_eps_over_4() -> None:
    Ts, tau, on = 0.001, 0.1, 1.0
    t = np.arange(3000) * Ts
    e = np.where(t >= on - 1e-12, 0.1 * np.exp(-(t - on) / tau), 0.0)
    rows = T.fault_onset_table(t, e, 0.02, [(on, 2.5), (2.5, 3.0)])
    first = rows[0]
    assert first["onset_s"] == on and first["peak_abs_error"] == pytest.approx(0.1)
    assert first["recovery_s"] == pytest.approx(tau * math.log(0.1 / 0.02), abs=Ts)
    assert first["recovery_tight_s"] == pytest.approx(tau * math.log(0.1 / 0.005), abs=Ts)
    assert first["tight_band"] == pytest.approx(0.005)
    assert rows[1]["recovery_s"] == 0.0  # already in the band at its onset


def test_judged_end_leaves_out_only_an_excursion_within_the_lead_before_a_known_step() -> None:
    t = np.arange(60) * 0.1  # phase [0, 6), set-point step at 6
    e = np.where((t >= 5.5 - 1e-9), 0.5, 0.0)  # out of the band from 5.5 s on
    assert T.judged_end(t, e, 0.02, 0.0, 6.0, [6.0, 12.0], 2.0) == pytest.approx(5.5)
    assert T.judged_end(t, e, 0.02, 0.0, 6.0, [6.0], 0.3) == 6.0  # earlier than the lead
    assert T.judged_end(t, e, 0.02, 0.0, 6.0, [12.0], 2.0) == 6.0  # a fault onset: whole
    back = np.where((t >= 5.0 - 1e-9) & (t < 5.3 - 1e-9), 0.5, 0.0)  # back in before the step
    assert T.judged_end(t, back, 0.02, 0.0, 6.0, [6.0], 2.0) == 6.0
    assert T.judged_end(t, np.ones(60), 0.02, 0.0, 6.0, [6.0], 2.0) == 6.0  # never in
    with pytest.raises(ValueError):
        T.judged_end(t, e, 0.02, 0.0, 1.0, [], -1.0)


def test_union_interval() -> None:
    nan = math.nan
    assert T.union_interval([(0.0, 1.0), (-1.0, 0.5), (nan, nan)]) == (-1.0, 1.0)
    assert all(math.isnan(v) for v in T.union_interval([(nan, nan)]))


def test_setpoint_steps_come_from_the_specification_not_from_sample_differences() -> None:
    Ts, steps = 0.02, 400
    fast = (ReferenceSpec("raised_cosine", amplitude=0.3, frequency=1.0),)
    t = np.arange(steps) * Ts
    r = 0.3 * (1 - np.cos(2 * np.pi * t))
    assert len(M.setpoint_steps(t, r, 0.02)) > 100  # |dr| per sample: spurious "steps"
    assert setpoint_steps(fast, Switching(), Ts, steps) == []
    step = (ReferenceSpec("step", value=0.0, final=1.0, time=1.0),)
    assert setpoint_steps(step, Switching(), Ts, steps) == [pytest.approx(1.0)]
    sc = load_scenario(scenario_path("switched_process"))
    got = setpoint_steps(sc.references, sc.model.switching, sc.Ts, sc.steps)
    assert got and all(0 < s < sc.steps * sc.Ts for s in got)


def _anticipating_run() -> tuple[object, dict]:
    """In the band from t = 0.5, out of it 0.1 s before the set-point step at t = 2 (it
    previews the step), in again 0.3 s after it."""
    import pandas as pd

    Ts = 0.01
    t = np.arange(400) * Ts
    r = np.where(t < 2.0 - 1e-9, 0.0, 1.0)
    e = np.where(t < 0.5, 0.3, 0.0)
    e = np.where((t >= 1.9 - 1e-9) & (t < 2.3 - 1e-9), 0.2, e)
    df = pd.DataFrame({"k": np.arange(400), "t": t, "r_0": r, "ytrue_0": r + e,
                       "u_0": np.zeros(400), "solve_ms": 1.0, "step_ms": 1.0})
    kw = dict(Ts=Ts, band_abs=0.02, band_rel=0.0, fault_onsets=[], steps_total=400)
    return df, kw


def test_convergence_is_not_spoiled_by_anticipating_a_known_step() -> None:
    df, kw = _anticipating_run()
    ahead = summarize(df, setpoint_times=[2.0], anticipation_s=0.2, **kw)
    blind = summarize(df, setpoint_times=[2.0], anticipation_s=0.0, **kw)
    assert ahead["metrics"]["convergence_time_s"] == pytest.approx(0.5)
    assert blind["metrics"]["convergence_time_s"] is None  # left the band before the step
    assert ahead["metrics"]["setpoint_steps_s"] == [2.0]
    assert ahead["metrics"]["output_interval"] == [0.0, 0.0]


def test_summary_has_per_onset_rows_and_the_output_interval() -> None:
    import pandas as pd

    Ts = 0.01
    t = np.arange(300) * Ts
    r = 0.5 * np.ones(300)
    e = np.where(t >= 1.0 - 1e-9, 0.1 * np.exp(-(t - 1.0) / 0.1), 0.0)
    df = pd.DataFrame({"k": np.arange(300), "t": t, "r_0": r, "ytrue_0": r + e,
                       "u_0": np.zeros(300), "solve_ms": 1.0, "step_ms": 1.0})
    s = summarize(df, Ts=Ts, band_abs=0.02, band_rel=0.0, fault_onsets=[1.0],
                               steps_total=300, setpoint_times=[])
    m = s["metrics"]
    assert m["output_interval"] == [0.5, 0.5]
    (row,) = m["fault_onsets"]
    assert row["peak_abs_error"] == pytest.approx(0.1)
    assert row["recovery_s"] == pytest.approx(0.1 * math.log(5), abs=Ts)
    assert row["recovery_tight_s"] == pytest.approx(0.1 * math.log(20), abs=Ts)
    # the output's range from the first sample back in the band (t = 1.17 s) on
    assert m["output_interval_faulty"] == pytest.approx([0.5, 0.5 + 0.1 * math.exp(-1.7)])


def test_measurement_cov_per_output_is_the_kalman_filters_v() -> None:
    from hftpc_bench.errors import InputError
    from hftpc_bench.estimation.observer import _filter_gain

    two = MINIMAL.replace("C: [[1.0, 0.0]]", "C: [[1.0, 0.0], [0.0, 1.0]]")
    sc = load_scenario_text(two + "observer: {measurement_cov: [1.0e-6, 1.0e-2]}\n")
    assert sc.observer.measurement_cov == (1e-6, 1e-2)
    with pytest.raises(InputError, match="measurement_cov has 3 entries"):
        load_scenario_text(two + "observer: {measurement_cov: [1, 2, 3]}\n")
    with pytest.raises(InputError, match="must be > 0"):
        load_scenario_text(two + "observer: {measurement_cov: [1.0e-6, 0]}\n")
    # a scalar is the same V on every output; a noisier second output gets less gain
    mode = sc.model.modes[0]
    same = dataclasses.replace(sc.observer, measurement_cov=1e-6)
    both = dataclasses.replace(sc.observer, measurement_cov=(1e-6, 1e-6))
    args = (mode.A, mode.C, 2, mode.name)
    assert np.array_equal(_filter_gain(*args[:2], same, *args[2:]),
                          _filter_gain(*args[:2], both, *args[2:]))
    noisy = _filter_gain(*args[:2], sc.observer, *args[2:])
    assert np.abs(noisy[:, 1]).max() < np.abs(_filter_gain(*args[:2], same, *args[2:])[:, 1]).max()


def test_fault_phases_attribute_setpoint_steps_and_follow_a_permanent_fault() -> None:
    """switched_process's timeline: set-point steps every 3 s, a 1.5 s fault at 6.0 s (the
    instant of a set-point step) and a permanent freeze at 11.7 s (0.3 s before one)."""
    from hftpc_bench.evaluation.tracking import fault_phases

    steps = [3.0, 6.0, 9.0, 12.0, 15.0]
    windows = [[0.0, 1.5], [6.0, 7.5], [11.7, None]]
    ph = fault_phases(0.0, 18.0, 0.1, [6.0, 11.7], steps, windows)
    got = [(p.start, p.end, p.fault_onset_s, p.setpoint_step_s) for p in ph]
    assert got == [(6.0, 9.0, 6.0, 6.0),  # the step at the onset: attributed, not hidden
                   (11.7, 15.0, 11.7, 12.0),  # not cut to 3 samples before the 12.0 step
                   (15.0, 18.0, 11.7, 15.0)]  # the frozen sensor is judged after 12 s too
    # without the windows (a summary from before they were recorded): each onset's phase
    ph = fault_phases(0.0, 18.0, 0.1, [6.0, 11.7], steps, None)
    assert [(p.start, p.end) for p in ph] == [(6.0, 9.0), (11.7, 15.0)]

"""The recorder: one StepRecord per step in, a StepLog of the rows so far out, with the
signals derived from the records (the applied faults, the measurement, t, the warm-up row)."""

from __future__ import annotations

import numpy as np

from hftpc_bench.loop.recorder import Recorder, StepRecord, empty_log, gain_row
from hftpc_bench.spec.scenario import load_scenario_text


def _record(k: int) -> StepRecord:
    x = np.array([k, -k], float)
    return StepRecord(
        mode=k % 2, mode_ctrl=0, y_true=np.array([x[0]]), y_faulty=np.array([x[0] + 0.5]),
        y_meas=np.array([x[0] + 0.51]), x=x, x_hat=x + 0.1, u=np.array([1.0 * k]),
        u_eff=np.array([0.5 * k]), fa_hat=np.array([-0.4 * k]), fs_hat=np.array([0.5]),
        delay=k % 3, solve_ms=np.nan if k == 1 else 2.0, step_ms=3.0, step_cpu_ms=2.5,
        plant_ms=0.1, gamma=np.nan, certified=1.0, residual=0.2, iterations=k, failed=k == 2,
        fault_detected=k >= 1, status="optimal" if k != 2 else "failed", solver_status=None,
        error="boom" if k == 2 else None, vertex_set="", gain=gain_row(np.eye(1) * k))


def test_records_become_the_log_rows_in_step_order():
    rec = Recorder(5, 2, 1, 1, refs=np.arange(7.0).reshape(7, 1), Ts=0.1)
    for k in range(3):
        rec.append(_record(k))
    log = rec.log()
    assert len(log) == 3 and log.k.tolist() == [0, 1, 2]
    np.testing.assert_allclose(log.t, [0.0, 0.1, 0.2])
    assert log.r[:, 0].tolist() == [0.0, 1.0, 2.0]
    np.testing.assert_array_equal(log.x, [[0, 0], [1, -1], [2, -2]])
    np.testing.assert_array_equal(log.x_hat, log.x + 0.1)
    np.testing.assert_array_equal(log.y[:, 0], log.x[:, 0] + 0.51)  # the measurement
    np.testing.assert_allclose(log.fa_true[:, 0], [0.0, -0.5, -1.0])  # u_eff - u
    np.testing.assert_allclose(log.fs_true[:, 0], 0.5)  # y_faulty - y_true
    assert log.warmup.tolist() == [True, False, False]
    assert log.mode.tolist() == [0, 1, 0] and log.delay.tolist() == [0, 1, 2]
    assert log.failed.tolist() == [False, False, True]
    assert log.status.tolist() == ["optimal", "optimal", "failed"]
    assert log.error.tolist() == [None, None, "boom"] and np.isnan(log.solve_ms[1])
    assert log.gain.tolist() == [[0.0], [1.0], [2.0]]
    assert type(log.gain[1][0]) is float
    rec.append(_record(3))
    assert len(rec.log()) == 4 and len(log) == 3  # a log handed out keeps its rows


def test_an_empty_log_has_the_channels_and_dtypes_of_a_run():
    sc = load_scenario_text("""
name: e
Ts: 0.1
steps: 5
model:
  modes:
    - {A: [[0.9, 0.1], [0.0, 0.8]], B: [[0.0], [0.1]], C: [[1.0, 0.0]]}
  weights: {Q0: 1.0, R0: 1.0}
""")
    log = empty_log(sc)
    assert len(log) == 0 and log.x.shape == (0, 2) and log.y.shape == (0, 1)
    assert log.mode.dtype == np.int64 and log.failed.dtype == bool
    assert log.status.dtype == object


def test_gain_row_is_a_row_major_list_of_python_floats():
    assert gain_row(None) is None
    assert gain_row(np.array([[1.0, 2.0], [3.0, 4.0]])) == [1.0, 2.0, 3.0, 4.0]
    row = gain_row(np.array([[1, 2]], dtype=np.float32))
    assert row == [1.0, 2.0] and all(type(v) is float for v in row)

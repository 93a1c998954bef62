"""The typed step log: the named steps.parquet columns are made from it and read back."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from hftpc_bench.evaluation.step_log import VECTOR_SIGNALS, StepLog
from hftpc_bench.loop.closed_loop import rows_frame, simulate_controller
from hftpc_bench.spec.scenario import load_scenario
from tests.conftest import SCENARIOS


def _run():
    sc = replace(load_scenario(SCENARIOS / "switched_process.yaml"), steps=12)
    return simulate_controller(sc, "qp-mpc")


def test_columns_split_each_vector_signal_in_file_order() -> None:
    log = _run().log
    cols = log.columns()
    prefixes = [c.rsplit("_", 1)[0] for c in cols if c.rsplit("_", 1)[-1].isdigit()]
    assert list(dict.fromkeys(prefixes)) == [p for _, p in VECTOR_SIGNALS]
    np.testing.assert_array_equal(cols["x_1"], log.x[:, 1])
    np.testing.assert_array_equal(cols["xhat_0"], log.x_hat[:, 0])
    assert list(cols)[:4] == ["k", "t", "mode", "mode_ctrl"]
    assert list(cols)[-5:] == ["status", "solver_status", "error", "vertex_set", "gain"]


@pytest.mark.slow
def test_from_frame_reads_the_written_table_back() -> None:
    run = _run()
    df = run.frame()
    back = StepLog.from_frame(df.iloc[::-1])  # sorted by k on the way in
    pd.testing.assert_frame_equal(back.frame(run.controller), df)


def test_rows_and_rows_frame_are_the_same_slice() -> None:
    run = _run()
    part = rows_frame(run.controller, run.log, 3, 8)
    pd.testing.assert_frame_equal(part, run.frame().iloc[3:8].reset_index(drop=True))
    assert len(run.log.rows(3, 8)) == 5


def test_a_missing_column_reads_as_not_recorded() -> None:
    df = pd.DataFrame({"t": [0.0, 0.1], "r_0": [1.0, 1.0], "y_0": [0.5, 0.9]})
    log = StepLog.from_frame(df)
    np.testing.assert_array_equal(log.y_true, log.y)  # the measurement stands in
    assert log.x.shape == (2, 0) and not log.failed.any() and np.isnan(log.solve_ms).all()
    assert list(log.iterations) == [-1, -1] and list(log.k) == [0, 1]

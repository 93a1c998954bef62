"""report.html's table: the better cell per row by the metric's direction, rows without
information folded, the dissertation's figures beside the cells they compare with."""

from __future__ import annotations

import copy

from hftpc_bench.reporting import row_values as RV
from hftpc_bench.reporting.report_table import report_table
from hftpc_bench.reporting.table import ALL_STEPS_ROW, TABLE_ROWS, TIMING_ROWS

from .synthetic_run import synthetic_run


def test_best_follows_the_direction_and_ties_get_no_mark() -> None:
    lower = TIMING_ROWS[2]
    assert RV.best(lower, {"a": 1.0, "b": 2.0}, {"a": "1.000", "b": "2.000"}) == {"a"}
    assert RV.best(lower, {"a": 1.0, "b": 1.0001}, {"a": "1.000", "b": "1.000"}) == set()
    narrow = TABLE_ROWS[4]
    assert RV.best(narrow, {"a": [-1.0, 1.0], "b": [0.5, 1.0]},
                   {"a": "-1 ~ 1", "b": "0.5 ~ 1"}) == {"b"}
    sooner = TABLE_ROWS[1]  # never converged (—) is the worst, not left out
    assert RV.best(sooner, {"a": None, "b": 3.0}, {"a": "—", "b": "3.000"}) == {"b"}
    assert RV.best(sooner, {"a": None, "b": None}, {"a": "—", "b": "—"}) == set()
    each = "Peak |e| after each fault onset (rad)"  # better at every onset, or no mark
    assert RV.best(each, {"a": [1.0, 2.0], "b": [2.0, 3.0]}, {"a": "x", "b": "y"}) == {"a"}
    assert RV.best(each, {"a": [1.0, 4.0], "b": [2.0, 3.0]}, {"a": "x", "b": "y"}) == set()
    assert RV.best("Run status (steps run / total)", {"a": None, "b": None},
                   {"a": "ok", "b": "failed"}) == set()


def test_the_page_table_marks_the_faster_controller_and_folds_empty_rows() -> None:
    _, summary = synthetic_run()  # hftpc 4 ms per step, qp-mpc 1 ms
    out = report_table(summary, summary["meta"])
    html = str(out["html"])
    row = html.split("Step time median (ms), solver steps</th>", 1)[1].split("</tr>", 1)[0]
    cells = row.split("<td")[1:]
    assert 'class="best"' not in cells[0] and 'class="best"' in cells[1]  # qp-mpc faster
    folded = dict(out["folded"])
    assert "Failed steps" in folded and folded["Failed steps"] == "zero for every controller"
    assert ALL_STEPS_ROW in folded  # the same numbers as the solver-steps row
    assert "Failed steps</th>" not in html


def test_dissertation_figures_sit_under_their_controllers_only_where_given() -> None:
    _, summary = synthetic_run()
    meta = copy.deepcopy(summary["meta"])
    meta["dissertation_table"] = {TABLE_ROWS[1]: {"MPC approach": "0.8", "HFTPC": "0.2"}}
    html = str(report_table(summary, meta)["html"])
    row = html.split(TABLE_ROWS[1] + "</th>", 1)[1].split("</tr>", 1)[0]
    hftpc_cell, qp_cell = row.split("<td")[1:3]
    assert "dissertation: 0.2" in hftpc_cell and "dissertation: 0.8" in qp_cell
    assert html.count("dissertation:") == 2  # no empty dissertation columns elsewhere
    assert "Dissertation" not in html  # no extra column when the controllers match


def test_cells_are_their_text_with_the_number_beside() -> None:
    _, summary = synthetic_run()
    rows = dict(RV.numbered_rows(summary, summary["meta"]))
    cell = rows[TIMING_ROWS[2]]["qp-mpc"]
    assert isinstance(cell, str) and cell.startswith("1.0")  # reads as before
    assert abs(cell.value - summary["controllers"]["qp-mpc"]["timing"]["step_ms"]["median"]) \
        < 1e-12


def test_rows_zero_as_printed_are_folded_and_output_ranges_have_no_better_side() -> None:
    assert RV.no_information(["0.000 / 0.000", "0.000 / 0.000"],
                             {"a": [0.0, 4.4e-16], "b": [0.0, 4.4e-16]}) is not None
    assert RV.no_information(["0.000 / 0.010", "0.000 / 0.000"], {"a": None, "b": None}) is None
    assert RV.direction(TABLE_ROWS[0]) is None and RV.direction(TABLE_ROWS[2]) is None

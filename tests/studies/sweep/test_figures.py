"""Sweep figures: labelled metrics, no panel of float noise, points without a value shown,
no p10-p90 band over too few tasks (checked on the matplotlib objects)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hftpc_bench.studies.sweep import figures


def _tasks(per_point: int) -> pd.DataFrame:
    rows = []
    for c in ("hftpc", "qp-mpc"):
        for mag in (0.1, 0.3, 0.5):
            for s in range(per_point):
                rows.append({"controller": c, "faults.0.magnitude": mag,
                             "metrics.iae": mag + 0.01 * s,
                             "metrics.convergence_time_faulty_s": np.nan if mag == 0.5 else 1.0,
                             "timing.step_ms.median": 2.0 + 1e-16 * s})
    return pd.DataFrame(rows)


PLAN = {"sweep": "t", "controllers": ["hftpc", "qp-mpc"],
        "axes": [{"key": "faults.0.magnitude", "column": "faults.0.magnitude", "kind": "grid",
                  "values": [0.1, 0.3, 0.5]}]}


def _figure(monkeypatch, tmp_path, per_point: int):
    seen = []

    def capture(fig, *a, **k):
        seen.append(fig)
        return orig(fig, *a, **k)

    from matplotlib.figure import Figure
    orig = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", capture)
    paths = figures.axis_figures(_tasks(per_point), PLAN, tmp_path)
    assert len(paths) == 1 and paths[0].stat().st_size > 1000
    return seen[0]


@pytest.mark.slow
def test_metrics_are_labelled_with_units_and_noise_is_not_drawn(monkeypatch, tmp_path):
    fig = _figure(monkeypatch, tmp_path, per_point=2)
    iae, conv, step = fig.axes[:3]
    assert iae.get_ylabel() == "IAE (rad·s)" and "(s)" in conv.get_ylabel()
    assert "timing" not in step.get_ylabel() and "(ms)" in step.get_ylabel()
    assert any("the same for every point: 2" in t.get_text() for t in step.texts)
    assert step.get_yscale() == "linear"  # no log axis stretching 1e-16 apart


@pytest.mark.slow
def test_points_without_a_value_are_marked_and_two_tasks_get_no_band(monkeypatch, tmp_path):
    fig = _figure(monkeypatch, tmp_path, per_point=2)
    conv = fig.axes[1]
    marks = [ln for ln in conv.get_lines() if "no value" in ln.get_label()]
    assert len(marks) == 2 and all(np.allclose(ln.get_xdata(), 0.5) for ln in marks)
    assert not fig.axes[0].collections or all(
        type(c).__name__ != "FillBetweenPolyCollection" and type(c).__name__ != "PolyCollection"
        for c in fig.axes[0].collections)
    banded = _figure(monkeypatch, tmp_path, per_point=figures.BAND_MIN_SAMPLES)
    assert any("Poly" in type(c).__name__ for c in banded.axes[0].collections)

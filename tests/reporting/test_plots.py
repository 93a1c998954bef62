"""Figures: which are drawn and what is on their axes (checked on the matplotlib objects)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hftpc_bench.reporting import plots


def _df(modes: list[int], fault_scale: dict[str, float]) -> pd.DataFrame:
    rows = []
    for c, scale in fault_scale.items():
        for k, m in enumerate(modes):
            rows.append({"controller": c, "k": k, "t": 0.1 * k, "mode": m, "r_0": 1.0,
                         "y_0": 0.9, "ytrue_0": 0.9, "u_0": 0.5, "fa_true_0": scale * k,
                         "fa_hat_0": scale * k + 0.01, "step_ms": 1.0 + k, "solve_ms": 0.5,
                         "warmup": k == 0})
    return pd.DataFrame(rows)


META = {"Ts": 0.1, "u_min": [-1.0], "u_max": [1.0], "tracked_output": 0, "fault_onsets": [0.2],
        "scenario": "t", "labels": {"names": {"inputs": ["torque"], "outputs": ["angle"]},
                                    "units": {"inputs": ["N m"], "outputs": ["rad"]}}}


def test_one_mode_gets_no_mode_figure_two_modes_do(tmp_path):
    one = plots.make_all(_df([0] * 6, {"a": 1.0}), {**META, "mode_names": ["only"]},
                         tmp_path / "one")
    two = plots.make_all(_df([0, 1, 1, 0, 1, 0], {"a": 1.0}), {**META, "mode_names": ["m1", "m2"]},
                         tmp_path / "two")
    assert "mode.png" not in {p.name for p in one}
    assert "mode.png" in {p.name for p in two} and all(p.stat().st_size > 1000 for p in two)


def _fault_axes(monkeypatch, df) -> list:
    """The axes plot_faults draws (captured instead of saved)."""
    seen = {}
    monkeypatch.setattr(plots, "save_png", lambda fig, path: seen.setdefault("fig", fig))
    plots.plot_faults(df, META, "unused.png")
    return [ax for ax in seen["fig"].axes if ax.get_lines()]


def test_one_fault_truth_per_axes(monkeypatch):
    shared = _fault_axes(monkeypatch, _df([0] * 5, {"a": 1.0, "b": 1.0}))
    own = _fault_axes(monkeypatch, _df([0] * 5, {"a": 1.0, "b": 2.0}))
    for axes in (shared, own):
        for ax in axes:
            assert [ln.get_label() for ln in ax.get_lines()].count("truth") == 1
    assert len(shared) == 1 and len(own) == 2  # a controller-dependent truth: one panel each
    assert "torque (N m)" in shared[0].get_ylabel()
    assert np.allclose(own[1].get_lines()[0].get_ydata(), 2.0 * np.arange(5))

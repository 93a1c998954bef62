"""Figures: which are drawn and what is on their axes (checked on the matplotlib objects)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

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


@pytest.mark.slow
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


@pytest.mark.slow
def test_one_fault_truth_per_axes(monkeypatch):
    shared = _fault_axes(monkeypatch, _df([0] * 5, {"a": 1.0, "b": 1.0}))
    own = _fault_axes(monkeypatch, _df([0] * 5, {"a": 1.0, "b": 2.0}))
    for axes in (shared, own):
        for ax in axes:
            assert [ln.get_label() for ln in ax.get_lines()].count("truth") == 1
    assert len(shared) == 1 and len(own) == 2  # a controller-dependent truth: one panel each
    assert "torque (N m)" in shared[0].get_ylabel()
    assert np.allclose(own[1].get_lines()[0].get_ydata(), 2.0 * np.arange(5))


def _axes_of(monkeypatch, module, fn, df, meta) -> list:
    seen = {}
    monkeypatch.setattr(module, "save_png", lambda fig, path: seen.setdefault("fig", fig))
    fn(df, meta, "unused.png")
    return seen["fig"].axes


def test_a_controller_dependent_truth_gives_every_channel_per_controller_panels(monkeypatch):
    df = _df([0] * 5, {"a": 1.0, "b": 2.0})
    df["fa_true_1"], df["fa_hat_1"] = 0.3, 0.3  # the same truth under both controllers
    axes = _fault_axes(monkeypatch, df)
    assert len(axes) == 4  # 2 channels x 2 controllers, not 2 + 1 overlaid
    assert [ax.get_ylabel().rsplit("(", 1)[-1] for ax in axes] == ["a)", "b)", "a)", "b)"]


def test_the_detector_flag_is_drawn_where_it_fired(monkeypatch):
    df = _df([0] * 5, {"a": 1.0})
    df["fault_detected"] = df["k"] >= 3
    ax = _fault_axes(monkeypatch, df)[0]
    flags = [ln for ln in ax.get_lines() if "detector raised" in ln.get_label()]
    assert len(flags) == 1 and np.allclose(flags[0].get_xdata(), 0.3)


def test_outputs_zoom_into_each_fault_onset(monkeypatch):
    df = _df([0] * 10, {"a": 1.0})
    axes = _axes_of(monkeypatch, plots, plots.plot_outputs, df, {**META, "fault_onsets": [0.0, 0.3,
                                                                                          0.6]})
    assert len(axes) == 3  # the full run and one window per onset after the start
    assert [ax.get_title() for ax in axes[1:]] == ["zoom: fault onset at 0.3 s",
                                                   "zoom: fault onset at 0.6 s"]
    assert axes[1].get_xlim()[0] < 0.3 < axes[1].get_xlim()[1]


def test_input_bounds_far_from_the_signal_do_not_squeeze_it(monkeypatch):
    df = _df([0] * 5, {"a": 1.0})
    ax = _axes_of(monkeypatch, plots, plots.plot_inputs, df, {**META, "u_min": [-8.0],
                                                               "u_max": [8.0]})[0]
    lo, hi = ax.get_ylim()
    assert -1.0 < lo < 0.5 < hi < 1.0  # u = 0.5 throughout: scaled to it, not to ±8
    assert "off scale" in " ".join(t.get_text() for t in ax.texts)
    near = _axes_of(monkeypatch, plots, plots.plot_inputs, df, META)[0]  # ±1: drawn
    assert any(ln.get_label() == "input bound" for ln in near.get_lines())


def test_a_fuzzy_model_shows_rule_weights_that_sum_to_one(monkeypatch):
    from hftpc_bench.reporting import plots_more

    df = _df([0] * 5, {"a": 1.0})
    df["x_0"] = np.linspace(-0.8, 0.8, 5)
    fuzzy = {"premise_index": 0, "memberships": [
        {"shape": "sigmoid_band", "center": 0.39, "slope": 14.0}, {"shape": "complement"}]}
    meta = {**META, "mode_names": ["rule1_near_0", "rule2_far"], "figures": {"fuzzy": fuzzy}}
    ax = _axes_of(monkeypatch, plots_more, plots.plot_mode, df, meta)[0]
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("h")]
    assert [ln.get_label() for ln in lines] == ["h1: rule1 near 0", "h2: rule2 far"]
    total = lines[0].get_ydata() + lines[1].get_ydata()
    assert np.allclose(total, 1.0) and 0.0 < lines[0].get_ydata()[2] <= 1.0
    assert lines[0].get_ydata()[0] < 0.05  # far from 0: rule 1 has no weight


def test_detection_draws_the_norm_of_the_estimate_against_the_threshold(monkeypatch):
    from hftpc_bench.reporting import plots_more

    df = _df([0] * 5, {"a": 1.0})
    df["residual"] = 0.01 + df["k"] * 0.01
    meta = {**META, "figures": {"detector": {"threshold": 0.3, "hold": 3}}}
    nax, rax = _axes_of(monkeypatch, plots_more, plots_more.plot_detection, df, meta)[:2]
    thr = [ln for ln in nax.get_lines() if ln.get_label().startswith("threshold 0.3")]
    assert len(thr) == 1 and np.allclose(thr[0].get_ydata(), 0.3)
    assert rax.get_yscale() == "log"

"""The figures a control engineer expects from a run, one function per figure.

Each function takes the full per-step DataFrame (all controllers, column ``controller``), a
small ``meta`` dict (``Ts``, ``u_min``/``u_max``, ``y_min``/``y_max``, ``tracked_output``,
``fault_onsets``, ``scenario``; optional ``controllers`` for the order, ``band``,
``reference_index``, ``output_unit``, ``labels`` (names and units of states, inputs and
outputs from the scenario), ``mode_names``) and an output path, and returns the path written.
Legends sit outside the axes (right), so no data is hidden under them.

Figures are drawn with matplotlib's object API on an Agg canvas, so nothing here touches
pyplot's global state (safe in worker processes and threads) and nothing happens at import.
Sizes, dpi, colours and ordering are fixed, and no timestamps are drawn, so the same data
gives the same picture.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hftpc_bench.reporting.canvas import (
    DPI,
    FIG_WIDTH,
    ROW_HEIGHT,
    add_title,
    as_array,
    bound_list,
    controller_order,
    controller_rows,
    draw_onsets,
    indexed_columns,
    legend_outside,
    line_color,
    log_ticks,
    mark_no_data,
    new_figure,
    output_unit,
    reference_column,
    save_png,
    select_headless_backend,
    signal_label,
    time_axis,
    tracked_output,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

__all__ = [
    "FIGURES",
    "plot_outputs",
    "plot_inputs",
    "plot_errors",
    "plot_mode",
    "plot_faults",
    "plot_timing",
    "make_all",
    "mode_count",
]

# --------------------------------------------------------------------------- figures


def plot_outputs(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Tracked output (true, and as measured where noise makes them differ) against the
    reference, per controller."""
    Ts = float(meta.get("Ts", 1.0))
    i = tracked_output(meta)
    fig, axes = new_figure(1, 1)
    ax = axes[0, 0]
    names = controller_order(df, meta)
    ref_drawn = False
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        t = time_axis(d, Ts)
        if not ref_drawn and reference_column(meta) in d.columns:
            ax.plot(t, as_array(d[reference_column(meta)]), color="k", ls="--", lw=1.2,
                    label="reference", zorder=3)
            ref_drawn = True
        true = as_array(d[f"ytrue_{i}"]) if f"ytrue_{i}" in d.columns else None
        if f"y_{i}" in d.columns:
            meas = as_array(d[f"y_{i}"])
            # the measurement is drawn only where it is not the true output itself
            if true is None or np.nanmax(np.abs(meas - true), initial=0.0) > 1e-9:
                ax.plot(t, meas, color=line_color(j), lw=0.6, alpha=0.35, zorder=1,
                        label=f"{name} (measured)")
        if true is not None:
            ax.plot(t, true, color=line_color(j), lw=1.5, zorder=2, label=f"{name}")
    for key, lab in (("y_min", "bound"), ("y_max", None)):
        b = bound_list(meta, key, i + 1)[i]
        if math.isfinite(b):
            ax.axhline(b, color="0.5", lw=0.8, ls="-.", label=lab)
    draw_onsets(ax, meta)
    if not names:
        mark_no_data(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(signal_label(meta, "outputs", i, "y") if meta.get("labels") else
                  f"y_{i} ({output_unit(meta)})")
    ax.grid(True, lw=0.3)
    legend_outside(ax)
    add_title(fig, meta, "tracked output vs reference")
    return save_png(fig, path)


def plot_inputs(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Each input channel per controller, with its bounds as horizontal lines."""
    Ts = float(meta.get("Ts", 1.0))
    u_cols = indexed_columns(list(df.columns), "u_")
    rows = max(1, len(u_cols))
    fig, axes = new_figure(rows, 1)
    names = controller_order(df, meta)
    lo = bound_list(meta, "u_min", len(u_cols))
    hi = bound_list(meta, "u_max", len(u_cols))
    for r, col in enumerate(u_cols):
        ax = axes[r, 0]
        for j, name in enumerate(names):
            d = controller_rows(df, name)
            ax.step(time_axis(d, Ts), as_array(d[col]), where="post", color=line_color(j),
                    lw=1.0, label=name)
        for b, lab in ((lo[r], "bound"), (hi[r], None)):
            if math.isfinite(b):
                ax.axhline(b, color="0.3", lw=0.9, ls="-.", label=lab)
        draw_onsets(ax, meta, label=False)
        ax.set_ylabel(signal_label(meta, "inputs", int(col[2:]), "u"), fontsize=8)
        ax.grid(True, lw=0.3)
        if r == 0 and names:
            legend_outside(ax)
    if not u_cols:
        mark_no_data(axes[0, 0])
    axes[-1, 0].set_xlabel("time (s)")
    add_title(fig, meta, "inputs")
    return save_png(fig, path)


def plot_errors(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Tracking error e = ytrue - r per controller, with the convergence band if known."""
    Ts = float(meta.get("Ts", 1.0))
    i = tracked_output(meta)
    fig, axes = new_figure(1, 1)
    ax = axes[0, 0]
    names = controller_order(df, meta)
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        if f"ytrue_{i}" in d.columns and reference_column(meta) in d.columns:
            e = as_array(d[f"ytrue_{i}"]) - as_array(d[reference_column(meta)])
            ax.plot(time_axis(d, Ts), e, color=line_color(j), lw=1.1, label=name)
    eps = meta.get("band")
    if eps is not None and math.isfinite(float(eps)):
        ax.axhspan(-float(eps), float(eps), color="0.85", zorder=0, label=f"band ±{float(eps):.3g}")
    ax.axhline(0.0, color="k", lw=0.6)
    draw_onsets(ax, meta)
    if not names:
        mark_no_data(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"e = y − r ({output_unit(meta)})")
    ax.grid(True, lw=0.3)
    if names:
        legend_outside(ax)
    add_title(fig, meta, "tracking error")
    return save_png(fig, path)


def mode_count(df: pd.DataFrame, meta: dict) -> int:
    """How many modes the scenario has (meta['mode_names']), else how many the data shows."""
    declared = meta.get("mode_names")
    if declared:
        return len(declared)
    return int(df["mode"].nunique()) if "mode" in df.columns else 0


def plot_mode(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """The mode (switching signal) each controller's plant was in, as steps on a discrete
    axis labelled with the mode names (make_all leaves it out for a one-mode scenario)."""
    Ts = float(meta.get("Ts", 1.0))
    names = controller_order(df, meta)
    rows = max(1, len(names))
    fig, axes = new_figure(rows, 1, row_height=1.0 + 0.25 * max(mode_count(df, meta), 1))
    declared = [str(v) for v in meta.get("mode_names") or []]
    numeric = "mode" in df.columns and np.issubdtype(df["mode"].dtype, np.number)
    if declared and numeric:
        ticks = list(range(len(declared)))
        tick_labels = declared
    elif "mode" in df.columns:
        values = sorted({v for v in df["mode"].tolist()}, key=str) if not numeric else \
            sorted({int(v) for v in df["mode"].dropna().tolist()})
        ticks, tick_labels = values, [str(v) for v in values]
    else:
        ticks, tick_labels = [], []
    for j, name in enumerate(names):
        ax = axes[j, 0]
        d = controller_rows(df, name)
        if "mode" in d.columns:
            if numeric:
                m = as_array(d["mode"])
                ax.set_yticks(ticks, tick_labels, fontsize=7)
            else:
                m = np.array([ticks.index(v) for v in d["mode"].tolist()], dtype=float)
                ax.set_yticks(range(len(ticks)), tick_labels, fontsize=7)
            ax.step(time_axis(d, Ts), m, where="post", color=line_color(j), lw=1.2)
            lo = min(ticks) if numeric and ticks else 0
            hi = max(ticks) if numeric and ticks else max(len(ticks) - 1, 0)
            ax.set_ylim(lo - 0.5, hi + 0.5)
        else:
            mark_no_data(ax, "no mode column")
        draw_onsets(ax, meta, label=False)
        ax.set_ylabel(f"mode\n{name}", fontsize=8)
        ax.grid(True, axis="x", lw=0.3)
    if not names:
        mark_no_data(axes[0, 0])
    axes[-1, 0].set_xlabel("time (s)")
    add_title(fig, meta, "mode / switching signal")
    return save_png(fig, path)


def plot_faults(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Fault truth against each controller's estimate, actuator channels then sensor ones."""
    Ts = float(meta.get("Ts", 1.0))
    cols = list(df.columns)
    def _silent(c: str) -> bool:  # a channel with no fault and no estimate: no panel
        h = c.replace("_true_", "_hat_")
        vals = [np.nan_to_num(as_array(df[x])) for x in (c, h) if x in df.columns]
        return all(not np.any(np.abs(v) > 1e-12) for v in vals)

    pairs = [
        (c, c.replace("_true_", "_hat_"))
        for kind in ("fa", "fs")
        for c in indexed_columns(cols, f"{kind}_true_")
        if not _silent(c)
    ]
    names = controller_order(df, meta)

    def shared_truth(tc: str) -> bool:  # the same truth under every controller?
        series = [as_array(controller_rows(df, n)[tc]) for n in names]
        return all(len(v) == len(series[0]) and np.allclose(v, series[0], equal_nan=True)
                   for v in series[1:])

    # one truth per axes: a channel whose truth is the same under every controller gets one
    # panel; one whose truth depends on the controller's own input (a loss of effectiveness
    # scales u) gets one panel per controller, each with its own truth
    panels: list[tuple[str, str, list[str]]] = []
    for tc, hc in pairs:
        if not names or shared_truth(tc):
            panels.append((tc, hc, names))
        else:
            panels += [(tc, hc, [n]) for n in names]
    rows = max(1, len(panels))
    fig, axes = new_figure(rows, 1)
    for r, (tc, hc, who) in enumerate(panels):
        ax = axes[r, 0]
        for name in who:
            j = names.index(name)
            d = controller_rows(df, name)
            t = time_axis(d, Ts)
            if name == who[0]:
                ax.plot(t, as_array(d[tc]), color="k", lw=1.3, label="truth")
            if hc in d.columns:
                ax.plot(t, as_array(d[hc]), color=line_color(j), lw=0.9, ls="--",
                        label=f"{name} estimate")
        draw_onsets(ax, meta, label=False)
        kind = "actuator" if tc.startswith("fa_") else "sensor"
        k = int(tc.rsplit("_", 1)[1])
        channel = signal_label(meta, "inputs" if kind == "actuator" else "outputs", k,
                         "u" if kind == "actuator" else "y")
        whose = f"\n({who[0]})" if len(who) == 1 and len(names) > 1 else ""
        ax.set_ylabel(f"{kind} fault\n{channel}{whose}", fontsize=8)
        ax.grid(True, lw=0.3)
        legend_outside(ax)
    if not pairs:
        mark_no_data(axes[0, 0], "no fault columns")
    axes[-1, 0].set_xlabel("time (s)")
    add_title(fig, meta, "faults: truth vs estimate (additive equivalent)")
    return save_png(fig, path)


def plot_timing(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Per-step controller time over the run (log scale, against Ts) and its distribution:
    the empirical CDF per controller of the step times over its solver steps (the timed
    steps that called a solver, the set the timing statistics use: docs/methods.md).

    Non-positive or missing times cannot be drawn on a log axis and are left out; the
    warm-up row (each controller's first step, left out of the timing statistics; hftpc
    compiles at design time, so it is not a compiling solve) is marked with a cross.
    """
    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    Ts = float(meta.get("Ts", 1.0))
    fig = Figure(figsize=(FIG_WIDTH, ROW_HEIGHT + 0.9), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    trace, ecdf = fig.subplots(1, 2, width_ratios=(1.5, 1.0))
    names = controller_order(df, meta)
    drawn = False
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        if "step_ms" not in d.columns:
            continue
        t = time_axis(d, Ts)
        warm = (
            d["warmup"].eq(True).to_numpy(dtype=bool, na_value=False)
            if "warmup" in d.columns
            else np.zeros(len(d), dtype=bool)
        )
        v = as_array(d["step_ms"]).copy()
        v[~(v > 0)] = np.nan
        if not np.isfinite(v).any():
            continue
        drawn = True
        trace.plot(t, v, color=line_color(j), lw=0.8)
        if warm.any():
            trace.plot(t[warm], v[warm], "x", color=line_color(j), ms=6)
        solver_step = (np.isfinite(as_array(d["solve_ms"])) if "solve_ms" in d.columns
                       else np.ones(len(d), dtype=bool))
        sample = np.sort(v[~warm & np.isfinite(v) & solver_step])
        if sample.size:
            ecdf.step(sample, np.arange(1, sample.size + 1) / sample.size, where="post",
                      color=line_color(j), lw=1.3,
                      label=f"{name} (n = {sample.size} solver steps, "
                            f"median {np.median(sample):.3g} ms)")
    for ax in (trace,):
        ax.axhline(Ts * 1000.0, color="k", lw=1.0, ls="--")
    ecdf.axvline(Ts * 1000.0, color="k", lw=1.0, ls="--", label=f"Ts = {Ts * 1000.0:g} ms")
    trace.set_yscale("log")
    ecdf.set_xscale("log")
    log_ticks(trace, "y")
    log_ticks(ecdf, "x")
    if not drawn:
        mark_no_data(trace, "no timing data")
    trace.set_xlabel("time (s)")
    trace.set_ylabel("controller step time (ms)")
    trace.set_title("per step (x: warm-up), dashed: Ts", fontsize=8)
    ecdf.set_xlabel("controller step time (ms)")
    ecdf.set_ylabel("share of steps ≤ x")
    ecdf.set_ylim(0.0, 1.02)
    ecdf.set_title("distribution over the solver steps (ECDF)", fontsize=8)
    for ax in (trace, ecdf):
        ax.grid(True, which="major", lw=0.3)
    handles, labels = ecdf.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, fontsize=7, loc="outside lower center", ncol=2,
                   frameon=False)
    add_title(fig, meta, "controller step time")
    return save_png(fig, path)


#: file name -> figure function, in the order reports show them
FIGURES = {
    "outputs.png": plot_outputs,
    "inputs.png": plot_inputs,
    "errors.png": plot_errors,
    "mode.png": plot_mode,
    "faults.png": plot_faults,
    "timing.png": plot_timing,
}


def make_all(df: pd.DataFrame, meta: dict, out_dir: Path | str) -> list[Path]:
    """Write every figure into `out_dir` (created if needed); returns the paths in order.
    A one-mode scenario gets no mode figure (it would be a flat line)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stale = out / "mode.png"
    skip = {"mode.png"} if mode_count(df, meta) <= 1 else set()
    if skip and stale.exists():  # a rebuild must not keep an old run's mode figure
        stale.unlink()
    return [fn(df, meta, out / name) for name, fn in FIGURES.items() if name not in skip]

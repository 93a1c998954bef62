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

from hftpc_bench.reporting import zoom
from hftpc_bench.reporting.canvas import (
    DPI,
    FIG_WIDTH,
    ROW_HEIGHT,
    add_title,
    as_array,
    blank_figure,
    bound_list,
    controller_order,
    controller_rows,
    draw_onsets,
    indexed_columns,
    legend_outside,
    line_color,
    line_style,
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
from hftpc_bench.reporting.plots_more import (
    plot_certificate,
    plot_detection,
    plot_fuzzy_mode,
    plot_states,
    readable,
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
    "plot_states",
    "plot_detection",
    "plot_certificate",
    "make_all",
    "mode_count",
]

# --------------------------------------------------------------------------- figures


def plot_outputs(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Tracked output (true) against the reference, per controller: the whole run, and below
    it a zoomed window after each fault onset and set-point step (zoom.py), where the
    controllers differ; the zoomed spans are shaded on the full-run panel."""
    Ts = float(meta.get("Ts", 1.0))
    i = tracked_output(meta)
    names = controller_order(df, meta)
    series: list[tuple[str, int, np.ndarray, np.ndarray]] = []
    ref: tuple[np.ndarray, np.ndarray] | None = None
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        t = time_axis(d, Ts)
        if ref is None and reference_column(meta) in d.columns:
            ref = (t, as_array(d[reference_column(meta)]))
        if f"ytrue_{i}" in d.columns:
            series.append((name, j, t, as_array(d[f"ytrue_{i}"])))
    t_end = max((float(t[-1]) for _, _, t, _ in series if t.size), default=0.0)
    evs = zoom.events(meta, t_end) if series else []
    fig = blank_figure(ROW_HEIGHT * (2.0 if evs else 1.0) + 0.8)
    rows = 2 if evs else 1
    gs = fig.add_gridspec(rows, max(1, len(evs)), height_ratios=(1.3, 1.0)[:rows])
    ax = fig.add_subplot(gs[0, :])
    zooms = [fig.add_subplot(gs[1, c]) for c in range(len(evs))]
    ylabel = (signal_label(meta, "outputs", i, "y") if meta.get("labels") else
              f"y_{i} ({output_unit(meta)})")
    for a in [ax, *zooms]:
        if ref is not None:
            a.plot(*ref, color="k", ls="--", lw=1.2, label="reference", zorder=3)
        for name, j, t, y in series:
            a.plot(t, y, color=line_color(j), ls=line_style(j), lw=1.4, zorder=2, label=name)
        a.grid(True, lw=0.3)
    for key, lab in (("y_min", "output bound"), ("y_max", None)):
        b = bound_list(meta, key, i + 1)[i]
        if math.isfinite(b):
            ax.axhline(b, color="0.5", lw=0.8, ls="-.", label=lab)
    draw_onsets(ax, meta)
    for z, (t0, what) in zip(zooms, evs, strict=True):
        lo, hi = zoom.window(t0, t_end, meta, len(evs))
        ax.axvspan(lo, hi, color="0.92", zorder=0)
        z.set_xlim(lo, hi)
        lim = zoom.y_limits([(t, y) for _, _, t, y in series] + ([ref] if ref else []), lo, hi)
        if lim:
            z.set_ylim(*lim)
        z.axvline(t0, color="0.35", ls="--", lw=0.9)
        z.set_title(f"zoom: {what} at {t0:g} s", fontsize=8)
        z.tick_params(labelsize=7)
        z.set_xlabel("time (s)", fontsize=8)
    if zooms:
        zooms[0].set_ylabel(ylabel, fontsize=8)
    if not names:
        mark_no_data(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    legend_outside(ax)
    add_title(fig, meta, "tracked output vs reference" + (" (shaded: zoomed below)" if evs else ""))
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
        vals = []
        for j, name in enumerate(names):
            d = controller_rows(df, name)
            v = as_array(d[col])
            vals.append(v[np.isfinite(v)])
            ax.step(time_axis(d, Ts), v, where="post", color=line_color(j), ls=line_style(j),
                    lw=1.1 if j == 0 else 0.9, alpha=1.0 if j == 0 else 0.85, label=name)
        data = np.concatenate(vals) if vals else np.array([])
        dlo, dhi = (float(data.min()), float(data.max())) if data.size else (0.0, 1.0)
        reach = max(dhi - dlo, abs(dlo), abs(dhi), 1e-9)  # a bound this near is drawn
        off = []
        for b, lab in ((lo[r], "input bound"), (hi[r], "input bound")):
            if not math.isfinite(b):
                continue
            if dlo - reach <= b <= dhi + reach:  # near the signal: drawn
                drawn = any(ln.get_label() == lab for ln in ax.get_lines())
                ax.axhline(b, color="0.3", lw=0.9, ls="-.", label=None if drawn else lab)
                dlo, dhi = min(dlo, b), max(dhi, b)
            else:
                off.append(f"{b:g}")
        pad = 0.08 * max(dhi - dlo, 1e-9)
        ax.set_ylim(dlo - pad, dhi + pad)
        if off:
            ax.text(0.995, 0.03, "bound " + ", ".join(off) + " off scale", ha="right",
                    va="bottom", transform=ax.transAxes, fontsize=7, color="0.3",
                    bbox={"fc": "white", "ec": "none", "alpha": 0.8})
        draw_onsets(ax, meta, label=r == 0)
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
    """Tracking error e = ytrue - r per controller: e itself (the band ±ε as dashed lines,
    the axes scaled to the data, not to the band), and |e| on a log axis against ε, which
    keeps a settled error (10⁻³ of the transient) readable."""
    Ts = float(meta.get("Ts", 1.0))
    i = tracked_output(meta)
    unit = output_unit(meta)
    fig, axes = new_figure(2, 1, row_height=ROW_HEIGHT * 0.9)
    ax, lax = axes[0, 0], axes[1, 0]
    names = controller_order(df, meta)
    drawn = False
    for j, name in enumerate(names):
        d = controller_rows(df, name)
        if f"ytrue_{i}" in d.columns and reference_column(meta) in d.columns:
            e = as_array(d[f"ytrue_{i}"]) - as_array(d[reference_column(meta)])
            t = time_axis(d, Ts)
            ax.plot(t, e, color=line_color(j), ls=line_style(j), lw=1.1, label=name)
            a = np.abs(e)
            a[~(a > 0)] = np.nan
            if np.isfinite(a).any() and np.nanmax(a) > np.nanmin(a):
                drawn = True
                lax.plot(t, a, color=line_color(j), ls=line_style(j), lw=0.9, label=name)
    eps = meta.get("band")
    if eps is not None and math.isfinite(float(eps)):
        eps = float(eps)
        ax.axhline(eps, color="0.3", lw=0.8, ls=":", label=f"band ±ε, ε = {eps:.3g} {unit}")
        ax.axhline(-eps, color="0.3", lw=0.8, ls=":")
        if drawn:
            lax.axhline(eps, color="0.3", lw=0.8, ls=":", label=f"ε = {eps:.3g} {unit}")
    ax.axhline(0.0, color="k", lw=0.5)
    draw_onsets(ax, meta)
    draw_onsets(lax, meta, label=False)
    if drawn:
        lax.set_yscale("log")
        log_ticks(lax, "y")
    if not names:
        mark_no_data(ax)
    lax.set_xlabel("time (s)")
    ax.set_ylabel(f"e = y − r ({unit})", fontsize=8)
    lax.set_ylabel(f"|e| ({unit}), log", fontsize=8)
    for a in (ax, lax):
        a.grid(True, lw=0.3)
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
    if (meta.get("figures") or {}).get("fuzzy"):
        return plot_fuzzy_mode(df, meta, path)
    Ts = float(meta.get("Ts", 1.0))
    names = controller_order(df, meta)
    rows = max(1, len(names))
    fig, axes = new_figure(rows, 1, row_height=1.0 + 0.25 * max(mode_count(df, meta), 1))
    declared = [readable(str(v)) for v in meta.get("mode_names") or []]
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
    # one truth per axes. A loss of effectiveness scales the controller's own input, so its
    # additive equivalent (u_eff - u) differs per controller: then every channel gets one
    # panel per controller (a consistent layout), each with its own truth
    per_ctrl = bool(names) and not all(shared_truth(tc) for tc, _ in pairs)
    panels: list[tuple[str, str, list[str]]] = []
    for tc, hc in pairs:
        panels += [(tc, hc, [n]) for n in names] if per_ctrl else [(tc, hc, names)]
    window = max(3, int(round(0.25 / Ts)))
    rows = max(1, len(panels))
    fig, axes = new_figure(rows, 1, row_height=ROW_HEIGHT * (0.8 if rows > 2 else 1.0))
    for r, (tc, hc, who) in enumerate(panels):
        ax = axes[r, 0]
        for name in who:
            j = names.index(name)
            d = controller_rows(df, name)
            t = time_axis(d, Ts)
            if name == who[0]:
                ax.plot(t, as_array(d[tc]), color="k", lw=1.3, label="truth")
            if hc in d.columns:
                est = as_array(d[hc])
                ax.plot(t, est, color=line_color(j), lw=0.6, alpha=0.35)
                smooth = pd_rolling(est, window)
                ax.plot(t, smooth, color=line_color(j), lw=1.1, ls=line_style(j),
                        label=f"{name} estimate ({window * Ts:.2g} s mean; raw pale)")
            if "fault_detected" in d.columns:
                flag = d["fault_detected"].to_numpy(dtype=bool, na_value=False)
                if flag.any():
                    t_det = float(t[np.argmax(flag)])
                    ax.axvline(t_det, color=line_color(j), lw=1.2, ls=":",
                               label=f"{name} detector raised ({t_det:g} s)")
        draw_onsets(ax, meta, label=r == 0)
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
    why = ("\na loss of effectiveness acts as u_eff − u: each controller's truth is its own; "
           "the threshold on ‖f̂‖: detection.png" if per_ctrl else "")
    add_title(fig, meta, "faults: truth (additive equivalent) vs estimate" + why)
    return save_png(fig, path)


def pd_rolling(v: np.ndarray, window: int) -> np.ndarray:
    """A centred moving mean over `window` samples (NaN where fewer than half are finite)."""
    import pandas as pd

    return pd.Series(v).rolling(window, center=True, min_periods=max(1, window // 2)).mean(
        ).to_numpy(dtype=float)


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
    "errors.png": plot_errors,
    "inputs.png": plot_inputs,
    "states.png": plot_states,
    "mode.png": plot_mode,
    "faults.png": plot_faults,
    "detection.png": plot_detection,
    "certificate.png": plot_certificate,
    "timing.png": plot_timing,
}


def make_all(df: pd.DataFrame, meta: dict, out_dir: Path | str) -> list[Path]:
    """Write every figure into `out_dir` (created if needed); returns the paths in order.
    A one-mode scenario gets no mode figure (it would be a flat line)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    skip = {"mode.png"} if mode_count(df, meta) <= 1 else set()
    if not any(c.startswith(("fa_hat_", "fs_hat_")) for c in df.columns):
        skip.add("detection.png")  # no fault estimate: nothing to detect with
    for name in skip:  # a rebuild must not keep an old run's figure
        if (out / name).exists():
            (out / name).unlink()
    return [fn(df, meta, out / name) for name, fn in FIGURES.items() if name not in skip]

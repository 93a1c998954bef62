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
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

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
    "log_ticks",
    "select_headless_backend",
]

FIG_WIDTH = 9.0
ROW_HEIGHT = 2.6
DPI = 110
# fixed colour per controller position (tab10 without the reference's black)
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")
# PNG text chunks: none that vary between runs or matplotlib versions
_PNG_METADATA = {"Software": None}


# --------------------------------------------------------------------------- helpers


def select_headless_backend() -> None:
    """Select Agg unless pyplot is already in use (never hijack an interactive session).

    The figures below do not need pyplot at all; this only makes a later pyplot import in a
    headless process pick a backend that cannot fail.
    """
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")


def _new_figure(rows: int = 1, cols: int = 1, *, sharex: bool = True,
                row_height: float = ROW_HEIGHT) -> tuple[Figure, Any]:
    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIG_WIDTH, row_height * rows + 0.6), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes


def _save(fig: Figure, path: Path | str) -> Path:
    """Rendered in memory, then written atomically: a full disk or a kill leaves the old
    figure or none, never a 0-byte or half PNG."""
    import io

    from hftpc_bench.storage.run_dir import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png", metadata=_PNG_METADATA)
    return write_atomic(path, buf.getvalue())


def _controllers(df: pd.DataFrame, meta: dict) -> list[str]:
    """Controller order: meta['controllers'] if given, else order of first appearance."""
    present: list[str] = []
    if "controller" in df.columns:
        for c in df["controller"].tolist():
            c = str(c)
            if c not in present:
                present.append(c)
    wanted = meta.get("controllers")
    if wanted:
        ordered = [str(c) for c in wanted if str(c) in present]
        return ordered + [c for c in present if c not in ordered]
    return present


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def _sub(df: pd.DataFrame, name: str) -> pd.DataFrame:
    d = df[df["controller"].astype(str) == name]
    return d.sort_values("k", kind="stable") if "k" in d.columns else d


def _indexed(columns: Sequence[str], prefix: str) -> list[str]:
    out = []
    for c in columns:
        if c.startswith(prefix) and c[len(prefix) :].isdigit():
            out.append((int(c[len(prefix) :]), c))
    return [c for _, c in sorted(out)]


def _num(values: Any) -> np.ndarray:
    return np.asarray(values, dtype=float)


def _time(d: pd.DataFrame, Ts: float) -> np.ndarray:
    return _num(d["t"]) if "t" in d.columns else np.arange(len(d)) * Ts


def _bound_list(meta: dict, key: str, size: int) -> list[float]:
    """A bound from meta as `size` floats (None/missing -> unbounded)."""
    fill = -math.inf if key.endswith("min") else math.inf
    b = meta.get(key)
    if b is None:
        return [fill] * size
    vals = [fill if v is None else float(v) for v in np.atleast_1d(np.asarray(b, dtype=object))]
    if len(vals) == 1:
        return vals * size
    return (vals + [fill] * size)[:size]


def _onsets(ax: Axes, meta: dict, label: bool = True) -> None:
    """Fault onsets as dashed lines, those within the plotted run only (a shortened run
    does not reach the later ones)."""
    end = ax.dataLim.x1 if ax.has_data() else math.inf
    shown = [t for t in sorted(float(o) for o in meta.get("fault_onsets") or []) if t <= end]
    for i, t in enumerate(shown):
        ax.axvline(
            t, color="0.35", ls="--", lw=0.9, label="fault onset" if (label and i == 0) else None
        )


def _title(fig: Figure, meta: dict, what: str) -> None:
    scen = meta.get("scenario")
    fig.suptitle(f"{scen}: {what}" if scen else what, fontsize=11)


def _no_data(ax: Axes, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def _finish(fig: Figure) -> None:
    """Nothing left to do: the figures use the constrained layout (legends outside)."""


def _legend(ax: Axes, ncol: int = 1) -> None:
    """The legend to the right of the axes, outside the data."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, fontsize=7, ncol=ncol, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)


def log_ticks(ax: Axes, axis: str = "y") -> None:
    """Readable log-axis ticks as plain numbers (0.5, 2, 10, 200), not 2×10⁰: 1, 2, 5 per
    decade, or one per decade when the data spans many (call it after plotting)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    target = ax.yaxis if axis == "y" else ax.xaxis
    lo, hi = ax.dataLim.intervaly if axis == "y" else ax.dataLim.intervalx
    wide = ax.has_data() and lo > 0 and hi / lo > 300  # beyond ~2.5 decades: 1-2-5 crowds
    target.set_major_locator(LogLocator(base=10, subs=(1.0,) if wide else (1.0, 2.0, 5.0)))
    target.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    target.set_minor_formatter(NullFormatter())


def _label(meta: dict, kind: str, i: int, symbol: str) -> str:
    """A signal's axis label from the scenario's names/units: "angle (rad)", else "y_0"."""
    labels = meta.get("labels") or {}
    names = (labels.get("names") or {}).get(kind) or []
    units = (labels.get("units") or {}).get(kind) or []
    name = names[i] if i < len(names) and names[i] else f"{symbol}_{i}"
    unit = units[i] if i < len(units) and units[i] else ""
    return f"{name} ({unit})" if unit else name


def _y_index(meta: dict) -> int:
    return int(meta.get("tracked_output", 0) or 0)


def _r(meta: dict) -> str:
    """The reference column of the tracked output (r_0 unless meta says otherwise)."""
    return f"r_{int(meta.get('reference_index', 0) or 0)}"


def _unit(meta: dict) -> str:
    units = ((meta.get("labels") or {}).get("units") or {}).get("outputs") or []
    i = _y_index(meta)
    if i < len(units) and units[i]:
        return str(units[i])
    return str(meta.get("output_unit", "rad"))


# --------------------------------------------------------------------------- figures


def plot_outputs(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Tracked output (true, and as measured where noise makes them differ) against the
    reference, per controller."""
    Ts = float(meta.get("Ts", 1.0))
    i = _y_index(meta)
    fig, axes = _new_figure(1, 1)
    ax = axes[0, 0]
    names = _controllers(df, meta)
    ref_drawn = False
    for j, name in enumerate(names):
        d = _sub(df, name)
        t = _time(d, Ts)
        if not ref_drawn and _r(meta) in d.columns:
            ax.plot(t, _num(d[_r(meta)]), color="k", ls="--", lw=1.2, label="reference",
                    zorder=3)
            ref_drawn = True
        true = _num(d[f"ytrue_{i}"]) if f"ytrue_{i}" in d.columns else None
        if f"y_{i}" in d.columns:
            meas = _num(d[f"y_{i}"])
            # the measurement is drawn only where it is not the true output itself
            if true is None or np.nanmax(np.abs(meas - true), initial=0.0) > 1e-9:
                ax.plot(t, meas, color=_color(j), lw=0.6, alpha=0.35, zorder=1,
                        label=f"{name} (measured)")
        if true is not None:
            ax.plot(t, true, color=_color(j), lw=1.5, zorder=2, label=f"{name}")
    for key, lab in (("y_min", "bound"), ("y_max", None)):
        b = _bound_list(meta, key, i + 1)[i]
        if math.isfinite(b):
            ax.axhline(b, color="0.5", lw=0.8, ls="-.", label=lab)
    _onsets(ax, meta)
    if not names:
        _no_data(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_label(meta, "outputs", i, "y") if meta.get("labels") else
                  f"y_{i} ({_unit(meta)})")
    ax.grid(True, lw=0.3)
    _legend(ax)
    _title(fig, meta, "tracked output vs reference")
    _finish(fig)
    return _save(fig, path)


def plot_inputs(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Each input channel per controller, with its bounds as horizontal lines."""
    Ts = float(meta.get("Ts", 1.0))
    u_cols = _indexed(list(df.columns), "u_")
    rows = max(1, len(u_cols))
    fig, axes = _new_figure(rows, 1)
    names = _controllers(df, meta)
    lo = _bound_list(meta, "u_min", len(u_cols))
    hi = _bound_list(meta, "u_max", len(u_cols))
    for r, col in enumerate(u_cols):
        ax = axes[r, 0]
        for j, name in enumerate(names):
            d = _sub(df, name)
            ax.step(_time(d, Ts), _num(d[col]), where="post", color=_color(j), lw=1.0, label=name)
        for b, lab in ((lo[r], "bound"), (hi[r], None)):
            if math.isfinite(b):
                ax.axhline(b, color="0.3", lw=0.9, ls="-.", label=lab)
        _onsets(ax, meta, label=False)
        ax.set_ylabel(_label(meta, "inputs", int(col[2:]), "u"), fontsize=8)
        ax.grid(True, lw=0.3)
        if r == 0 and names:
            _legend(ax)
    if not u_cols:
        _no_data(axes[0, 0])
    axes[-1, 0].set_xlabel("time (s)")
    _title(fig, meta, "inputs")
    _finish(fig)
    return _save(fig, path)


def plot_errors(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Tracking error e = ytrue - r per controller, with the convergence band if known."""
    Ts = float(meta.get("Ts", 1.0))
    i = _y_index(meta)
    fig, axes = _new_figure(1, 1)
    ax = axes[0, 0]
    names = _controllers(df, meta)
    for j, name in enumerate(names):
        d = _sub(df, name)
        if f"ytrue_{i}" in d.columns and _r(meta) in d.columns:
            e = _num(d[f"ytrue_{i}"]) - _num(d[_r(meta)])
            ax.plot(_time(d, Ts), e, color=_color(j), lw=1.1, label=name)
    eps = meta.get("band")
    if eps is not None and math.isfinite(float(eps)):
        ax.axhspan(-float(eps), float(eps), color="0.85", zorder=0, label=f"band ±{float(eps):.3g}")
    ax.axhline(0.0, color="k", lw=0.6)
    _onsets(ax, meta)
    if not names:
        _no_data(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"e = y − r ({_unit(meta)})")
    ax.grid(True, lw=0.3)
    if names:
        _legend(ax)
    _title(fig, meta, "tracking error")
    _finish(fig)
    return _save(fig, path)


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
    names = _controllers(df, meta)
    rows = max(1, len(names))
    fig, axes = _new_figure(rows, 1, row_height=1.0 + 0.25 * max(mode_count(df, meta), 1))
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
        d = _sub(df, name)
        if "mode" in d.columns:
            if numeric:
                m = _num(d["mode"])
                ax.set_yticks(ticks, tick_labels, fontsize=7)
            else:
                m = np.array([ticks.index(v) for v in d["mode"].tolist()], dtype=float)
                ax.set_yticks(range(len(ticks)), tick_labels, fontsize=7)
            ax.step(_time(d, Ts), m, where="post", color=_color(j), lw=1.2)
            lo = min(ticks) if numeric and ticks else 0
            hi = max(ticks) if numeric and ticks else max(len(ticks) - 1, 0)
            ax.set_ylim(lo - 0.5, hi + 0.5)
        else:
            _no_data(ax, "no mode column")
        _onsets(ax, meta, label=False)
        ax.set_ylabel(f"mode\n{name}", fontsize=8)
        ax.grid(True, axis="x", lw=0.3)
    if not names:
        _no_data(axes[0, 0])
    axes[-1, 0].set_xlabel("time (s)")
    _title(fig, meta, "mode / switching signal")
    _finish(fig)
    return _save(fig, path)


def plot_faults(df: pd.DataFrame, meta: dict, path: Path | str) -> Path:
    """Fault truth against each controller's estimate, actuator channels then sensor ones."""
    Ts = float(meta.get("Ts", 1.0))
    cols = list(df.columns)
    def _silent(c: str) -> bool:  # a channel with no fault and no estimate: no panel
        h = c.replace("_true_", "_hat_")
        vals = [np.nan_to_num(_num(df[x])) for x in (c, h) if x in df.columns]
        return all(not np.any(np.abs(v) > 1e-12) for v in vals)

    pairs = [
        (c, c.replace("_true_", "_hat_"))
        for kind in ("fa", "fs")
        for c in _indexed(cols, f"{kind}_true_")
        if not _silent(c)
    ]
    names = _controllers(df, meta)

    def shared_truth(tc: str) -> bool:  # the same truth under every controller?
        series = [_num(_sub(df, n)[tc]) for n in names]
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
    fig, axes = _new_figure(rows, 1)
    for r, (tc, hc, who) in enumerate(panels):
        ax = axes[r, 0]
        for name in who:
            j = names.index(name)
            d = _sub(df, name)
            t = _time(d, Ts)
            if name == who[0]:
                ax.plot(t, _num(d[tc]), color="k", lw=1.3, label="truth")
            if hc in d.columns:
                ax.plot(t, _num(d[hc]), color=_color(j), lw=0.9, ls="--",
                        label=f"{name} estimate")
        _onsets(ax, meta, label=False)
        kind = "actuator" if tc.startswith("fa_") else "sensor"
        k = int(tc.rsplit("_", 1)[1])
        channel = _label(meta, "inputs" if kind == "actuator" else "outputs", k,
                         "u" if kind == "actuator" else "y")
        whose = f"\n({who[0]})" if len(who) == 1 and len(names) > 1 else ""
        ax.set_ylabel(f"{kind} fault\n{channel}{whose}", fontsize=8)
        ax.grid(True, lw=0.3)
        _legend(ax)
    if not pairs:
        _no_data(axes[0, 0], "no fault columns")
    axes[-1, 0].set_xlabel("time (s)")
    _title(fig, meta, "faults: truth vs estimate (additive equivalent)")
    _finish(fig)
    return _save(fig, path)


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
    names = _controllers(df, meta)
    drawn = False
    for j, name in enumerate(names):
        d = _sub(df, name)
        if "step_ms" not in d.columns:
            continue
        t = _time(d, Ts)
        warm = (
            d["warmup"].eq(True).to_numpy(dtype=bool, na_value=False)
            if "warmup" in d.columns
            else np.zeros(len(d), dtype=bool)
        )
        v = _num(d["step_ms"]).copy()
        v[~(v > 0)] = np.nan
        if not np.isfinite(v).any():
            continue
        drawn = True
        trace.plot(t, v, color=_color(j), lw=0.8)
        if warm.any():
            trace.plot(t[warm], v[warm], "x", color=_color(j), ms=6)
        solver_step = (np.isfinite(_num(d["solve_ms"])) if "solve_ms" in d.columns
                       else np.ones(len(d), dtype=bool))
        sample = np.sort(v[~warm & np.isfinite(v) & solver_step])
        if sample.size:
            ecdf.step(sample, np.arange(1, sample.size + 1) / sample.size, where="post",
                      color=_color(j), lw=1.3,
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
        _no_data(trace, "no timing data")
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
    _title(fig, meta, "controller step time")
    return _save(fig, path)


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

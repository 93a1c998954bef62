"""The drawing kit every figure of a run shares: canvas, colours, saving, and the axes
decoration (fault onsets, legends outside the data, labels from the scenario, log ticks).

An Agg canvas per figure through matplotlib's object API, never pyplot's global state, so
figures are safe in worker processes and threads; fixed sizes, dpi, colours and PNG metadata
make the same data give the same bytes.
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

FIG_WIDTH = 9.0
ROW_HEIGHT = 2.6
DPI = 110
# fixed colour per controller position (tab10 without the reference's black)
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")
# PNG text chunks: none that vary between runs or matplotlib versions
PNG_METADATA = {"Software": None}


def select_headless_backend() -> None:
    """Select Agg unless pyplot is already in use (never hijack an interactive session).

    The figures do not need pyplot at all; this only makes a later pyplot import in a
    headless process pick a backend that cannot fail.
    """
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")


def new_figure(rows: int = 1, cols: int = 1, *, sharex: bool = True,
               row_height: float = ROW_HEIGHT) -> tuple[Figure, Any]:
    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIG_WIDTH, row_height * rows + 0.6), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes


def blank_figure(height: float) -> Figure:
    """An empty figure of the run figures' width, for layouts subplots() cannot make."""
    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIG_WIDTH, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


#: line styles per controller position, so overlapping traces stay distinguishable in grey
LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1)), (0, (1, 1)))


def line_style(i: int) -> Any:
    return LINESTYLES[i % len(LINESTYLES)]


def save_png(fig: Figure, path: Path | str) -> Path:
    """Rendered in memory, then written atomically: a full disk or a kill leaves the old
    figure or none, never a 0-byte or half PNG."""
    import io

    from hftpc_bench.storage.run_dir import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png", metadata=PNG_METADATA)
    return write_atomic(path, buf.getvalue())


def controller_order(df: pd.DataFrame, meta: dict) -> list[str]:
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


def line_color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def controller_rows(df: pd.DataFrame, name: str) -> pd.DataFrame:
    d = df[df["controller"].astype(str) == name]
    return d.sort_values("k", kind="stable") if "k" in d.columns else d


def indexed_columns(columns: Sequence[str], prefix: str) -> list[str]:
    out = []
    for c in columns:
        if c.startswith(prefix) and c[len(prefix) :].isdigit():
            out.append((int(c[len(prefix) :]), c))
    return [c for _, c in sorted(out)]


def as_array(values: Any) -> np.ndarray:
    return np.asarray(values, dtype=float)


def time_axis(d: pd.DataFrame, Ts: float) -> np.ndarray:
    return as_array(d["t"]) if "t" in d.columns else np.arange(len(d)) * Ts


def bound_list(meta: dict, key: str, size: int) -> list[float]:
    """A bound from meta as `size` floats (None/missing -> unbounded)."""
    fill = -math.inf if key.endswith("min") else math.inf
    b = meta.get(key)
    if b is None:
        return [fill] * size
    vals = [fill if v is None else float(v) for v in np.atleast_1d(np.asarray(b, dtype=object))]
    if len(vals) == 1:
        return vals * size
    return (vals + [fill] * size)[:size]


def draw_onsets(ax: Axes, meta: dict, label: bool = True) -> None:
    """Fault onsets as dashed lines, those within the plotted run only (a shortened run
    does not reach the later ones)."""
    end = ax.dataLim.x1 if ax.has_data() else math.inf
    shown = [t for t in sorted(float(o) for o in meta.get("fault_onsets") or []) if t <= end]
    for i, t in enumerate(shown):
        ax.axvline(
            t, color="0.35", ls="--", lw=0.9, label="fault onset" if (label and i == 0) else None
        )


def add_title(fig: Figure, meta: dict, what: str) -> None:
    scen = meta.get("scenario")
    fig.suptitle(f"{scen}: {what}" if scen else what, fontsize=11)


def mark_no_data(ax: Axes, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def legend_outside(ax: Axes, ncol: int = 1) -> None:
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


def signal_label(meta: dict, kind: str, i: int, symbol: str) -> str:
    """A signal's axis label from the scenario's names/units: "angle (rad)", else "y_0"."""
    labels = meta.get("labels") or {}
    names = (labels.get("names") or {}).get(kind) or []
    units = (labels.get("units") or {}).get(kind) or []
    name = names[i] if i < len(names) and names[i] else f"{symbol}_{i}"
    unit = units[i] if i < len(units) and units[i] else ""
    return f"{name} ({unit})" if unit else name


def tracked_output(meta: dict) -> int:
    return int(meta.get("tracked_output", 0) or 0)


def reference_column(meta: dict) -> str:
    """The reference column of the tracked output (r_0 unless meta says otherwise)."""
    return f"r_{int(meta.get('reference_index', 0) or 0)}"


def output_unit(meta: dict) -> str:
    units = ((meta.get("labels") or {}).get("units") or {}).get("outputs") or []
    i = tracked_output(meta)
    if i < len(units) and units[i]:
        return str(units[i])
    return str(meta.get("output_unit", "rad"))

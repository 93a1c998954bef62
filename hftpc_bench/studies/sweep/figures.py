"""figures/vs_<axis>.png: every plotted metric against each axis, one line (median and
p10-p90 band over the tasks) or scatter per controller.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hftpc_bench.evaluation.signals import FLOAT_NOISE as NOISE
from hftpc_bench.studies.sweep.aggregate import dist
from hftpc_bench.studies.sweep.spec import Axis, Scalar

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

#: metrics plotted against every axis (one line per controller)
PLOT_METRICS = ("metrics.iae", "metrics.convergence_time_faulty_s", "timing.step_ms.median")


_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def _plan_cell(values: list, v: Any) -> Scalar:
    """Axis.cell for the values stored in plan.json."""
    return Axis("", (), "grid", tuple(values), 0).cell(v)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "axis"


def axis_figures(tasks: pd.DataFrame, plan: dict, fig_dir: Path) -> list[Path]:
    """One figure per axis, one row per plotted metric, one line (median, p10-p90 band) or
    scatter per controller."""
    import io

    from hftpc_bench.reporting.canvas import select_headless_backend
    from hftpc_bench.storage.run_dir import write_atomic

    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metrics = [m for m in PLOT_METRICS if m in tasks.columns]
    if not metrics:
        return []
    ctrls = list(plan["controllers"])
    out: list[Path] = []
    fig_dir.mkdir(parents=True, exist_ok=True)
    for ax_spec in plan["axes"]:
        col = ax_spec["column"]
        if col not in tasks.columns:
            continue
        fig = Figure(figsize=(8.0, 2.6 * len(metrics) + 0.6), dpi=100)
        FigureCanvasAgg(fig)
        axs = fig.subplots(len(metrics), 1, sharex=True, squeeze=False)[:, 0]
        xs_all = tasks[col]
        numeric = all(isinstance(v, (int, float, np.integer, np.floating))
                      and not isinstance(v, bool) for v in xs_all)
        cats: list[str] = []
        if not numeric:  # categories in the sweep file's order
            for v in [str(_plan_cell(ax_spec["values"], v)) for v in ax_spec["values"]] + [
                    str(v) for v in xs_all]:
                if v not in cats:
                    cats.append(v)
        many = numeric and len(set(xs_all)) > 12
        for row, m in enumerate(metrics):
            a = axs[row]
            for i, c in enumerate(ctrls):
                d = tasks[tasks["controller"] == c]
                if not len(d):
                    continue
                y = np.asarray(d[m], dtype=float)
                x = (np.asarray(d[col], dtype=float) if numeric
                     else np.array([cats.index(str(v)) for v in d[col]], dtype=float))
                color = _COLORS[i % len(_COLORS)]
                if many:
                    a.scatter(x, y, s=12, color=color, label=c, alpha=0.7)
                    continue
                ux = np.unique(x)
                med, lo, hi = [], [], []
                for u in ux:
                    s = dist(y[x == u])
                    med.append(np.nan if s["median"] is None else s["median"])
                    lo.append(np.nan if s["p10"] is None else s["p10"])
                    hi.append(np.nan if s["p90"] is None else s["p90"])
                a.plot(ux, med, marker="o", color=color, label=c)
                a.fill_between(ux, lo, hi, color=color, alpha=0.15, linewidth=0)
            vals = np.asarray(tasks[m], dtype=float)
            fin = vals[np.isfinite(vals)]
            if fin.size and np.abs(fin).max() < NOISE:  # call noise noise, not a 1e-16 axis
                a.text(0.5, 0.5, f"every value is 0 to float noise (|v| < {NOISE:g})",
                       transform=a.transAxes, ha="center", va="center", fontsize=8,
                       color="0.4")
                a.set_ylim(-1.0, 1.0)
            if not np.isfinite(vals).any():
                a.text(0.5, 0.5, "no finite values (undefined, e.g. no fault phase in the run, "
                       "or never converged)", transform=a.transAxes, ha="center", va="center",
                       fontsize=8, color="0.4")
                a.set_yticks([])
            a.set_ylabel(m.split(".", 1)[1] if m.startswith("metrics.") else m, fontsize=8)
            if m.startswith("timing."):
                ymin = np.nanmin(np.asarray(tasks[m], dtype=float)) if len(tasks) else np.nan
                if np.isfinite(ymin) and ymin > 0:
                    a.set_yscale("log")
            a.grid(True, alpha=0.3)
        axs[0].legend(fontsize=8, loc="best")
        axs[-1].set_xlabel(ax_spec["key"])
        if cats:
            axs[-1].set_xticks(range(len(cats)), cats, rotation=30, fontsize=7)
        fig.suptitle(f"{plan['sweep']}: metrics vs {ax_spec['key']} (median, p10–p90 band)",
                     fontsize=10)
        fig.tight_layout()
        path = fig_dir / f"vs_{_slug(ax_spec['key'])}.png"
        buf = io.BytesIO()  # written atomically: never a half PNG
        fig.savefig(buf, format="png", metadata={"Software": None})
        out.append(write_atomic(path, buf.getvalue()))
    return out

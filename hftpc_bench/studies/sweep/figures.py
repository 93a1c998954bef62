"""figures/vs_<axis>.png: every plotted metric against each axis, one line (median, and
the p10-p90 band over the tasks where a point has enough of them) or scatter per
controller, in the run figures' colours; a point without a value (not converged) is marked
at the top edge, and a metric equal at every point is stated, not drawn as float noise.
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


#: what each plotted metric is, with its unit ("{u}": the scenario's output unit)
METRIC_LABELS = {"metrics.iae": "IAE ({u}·s)",
                 "metrics.convergence_time_faulty_s": "convergence after\nthe faults, worst (s)",
                 "timing.step_ms.median": "median controller\nstep time (ms)"}
#: a p10–p90 band needs this many tasks per point (fewer: the tasks are drawn as dots)
BAND_MIN_SAMPLES = 5


def metric_label(m: str, unit: str = "rad") -> str:
    return METRIC_LABELS.get(m, m.rsplit(".", 1)[-1].replace("_", " ")).replace("{u}", unit)


def _constant(y: np.ndarray) -> bool:
    """Every finite value equal up to float noise (1e-9 relative): a flat panel of 1e-16
    wiggles says nothing."""
    f = y[np.isfinite(y)]
    return f.size > 0 and float(f.max() - f.min()) <= 1e-9 * max(1.0, float(np.abs(f).max()))


def _plan_cell(values: list, v: Any) -> Scalar:
    """Axis.cell for the values stored in plan.json."""
    return Axis("", (), "grid", tuple(values), 0).cell(v)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "axis"


def axis_figures(tasks: pd.DataFrame, plan: dict, fig_dir: Path) -> list[Path]:
    """One figure per axis, one row per plotted metric, one line (median, p10-p90 band) or
    scatter per controller."""
    import io

    from hftpc_bench.reporting.canvas import line_color, line_style, select_headless_backend
    from hftpc_bench.storage.run_dir import write_atomic

    select_headless_backend()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.transforms import blended_transform_factory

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
        fig = Figure(figsize=(9.0, 2.4 * len(metrics) + 0.8), dpi=100, layout="constrained")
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
                color = line_color(i)
                nan = ~np.isfinite(y)
                if nan.any():  # not converged / undefined: marked at the top edge, not dropped
                    a.plot(x[nan], np.ones(int(nan.sum())), "v", color=color, ms=6, alpha=0.8,
                           transform=blended_transform_factory(a.transData, a.transAxes),
                           label=f"{c}: no value (▼, e.g. not converged)", clip_on=False)
                if many:
                    a.scatter(x, y, s=12, color=color, label=c, alpha=0.7)
                    continue
                ux = np.unique(x)
                med, lo, hi, n = [], [], [], []
                for u in ux:
                    s = dist(y[x == u])
                    med.append(np.nan if s["median"] is None else s["median"])
                    lo.append(np.nan if s["p10"] is None else s["p10"])
                    hi.append(np.nan if s["p90"] is None else s["p90"])
                    n.append(int(np.isfinite(y[x == u]).sum()))
                a.plot(ux, med, marker="o", color=color, ls=line_style(i), label=c)
                if min(n, default=0) >= BAND_MIN_SAMPLES:
                    a.fill_between(ux, lo, hi, color=color, alpha=0.15, linewidth=0)
                elif max(n, default=0) > 1:  # too few for a band: every task as a dot
                    a.scatter(x[~nan], y[~nan], s=8, color=color, alpha=0.5)
            allv = np.asarray(tasks[m], dtype=float)
            fin = allv[np.isfinite(allv)]
            if fin.size and np.abs(fin).max() < NOISE:  # call noise noise, not a 1e-16 axis
                a.text(0.5, 0.5, f"every value is 0 to float noise (|v| < {NOISE:g})",
                       transform=a.transAxes, ha="center", va="center", fontsize=8,
                       color="0.4")
                a.set_ylim(-1.0, 1.0)
            elif _constant(allv):
                a.text(0.5, 0.5, f"the same for every point: {np.nanmedian(allv):.4g}",
                       transform=a.transAxes, ha="center", va="center", fontsize=8,
                       color="0.3", bbox={"fc": "white", "ec": "0.8"})
                a.set_yticks([])
            if not np.isfinite(allv).any():
                a.text(0.5, 0.5, "no finite values (undefined, e.g. no fault phase in the run, "
                       "or never converged)", transform=a.transAxes, ha="center", va="center",
                       fontsize=8, color="0.4")
                a.set_yticks([])
            a.set_ylabel(metric_label(m, str(plan.get("output_unit") or "rad")), fontsize=8)
            if m.startswith("timing.") and not _constant(allv):
                ymin = np.nanmin(np.asarray(tasks[m], dtype=float)) if len(tasks) else np.nan
                if np.isfinite(ymin) and ymin > 0:
                    a.set_yscale("log")
            a.grid(True, alpha=0.3)
        handles, labels = axs[0].get_legend_handles_labels()
        for a in axs[1:]:  # the no-value markers of every panel, once
            for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
                if lab not in labels:
                    handles.append(h)
                    labels.append(lab)
        if handles:
            fig.legend(handles, labels, fontsize=8, loc="outside lower center", frameon=False,
                       ncol=min(4, len(handles)))
        axs[-1].set_xlabel(ax_spec.get("label") or ax_spec["key"])
        if cats:
            axs[-1].set_xticks(range(len(cats)), cats, rotation=30, fontsize=7)
        band = (f"median, p10–p90 band where ≥ {BAND_MIN_SAMPLES} tasks per point" if not many
                else "one dot per task")
        fig.suptitle(f"{plan['sweep']}: metrics vs {ax_spec['key']} ({band})", fontsize=10)
        path = fig_dir / f"vs_{_slug(ax_spec['key'])}.png"
        buf = io.BytesIO()  # written atomically: never a half PNG
        fig.savefig(buf, format="png", metadata={"Software": None})
        out.append(write_atomic(path, buf.getvalue()))
    return out

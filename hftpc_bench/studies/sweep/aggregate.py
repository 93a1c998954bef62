"""Statistics across a sweep's points: per controller the success rate and the distribution
(median, p10, p90) of every metric over the tasks, the step-time ratio of the sweep's
subject and reference, and aggregate.md, the tables people read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from hftpc_bench.evaluation.comparison import Comparison, comparison_of
from hftpc_bench.evaluation.metric_catalog import metric, metrics, ordered
from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.reporting.cells import fmt_value

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

#: the columns aggregate.md lists after the catalog's metrics (aggregate.json holds every
#: numeric metric), and how it names them (the keys stay in aggregate.json and tasks.parquet)
OTHER_TABLE_COLUMNS = ("timing.step_ms.median", "timing.solve_ms.median", "failed_steps",
                       "uncertified_steps")
METRIC_LABELS = {
    "timing.step_ms.median": "Step time median (ms)",
    "timing.solve_ms.median": "Solve time median (ms)",
    "failed_steps": "Failed steps", "uncertified_steps": "Uncertified steps",
}


def table_metrics() -> tuple[str, ...]:
    """The columns aggregate.md lists: each catalog metric a sweep aggregates by its median
    (evaluation/metric_catalog.py), then OTHER_TABLE_COLUMNS."""
    chosen = ordered(m for m in metrics() if m.sweep == "median")
    return tuple(f"metrics.{m.key}" for m in chosen) + OTHER_TABLE_COLUMNS


def metric_label(column: str) -> str:
    """How aggregate.md names a column: its metric's label, else METRIC_LABELS, else the key."""
    key = column.removeprefix("metrics.")
    if column.startswith("metrics.") and any(m.key == key for m in metrics()):
        return metric(key).title
    return METRIC_LABELS.get(column, column)


#: shift (ms) of the shifted geometric mean of per-task median step times
SGM_SHIFT_MS = 1.0


def dist(values: Any) -> dict:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"median": None, "p10": None, "p90": None, "n": 0}
    return {"median": float(np.percentile(a, 50)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "n": int(a.size)}


def _numeric_columns(df: pd.DataFrame) -> list[str]:
    import pandas as pd

    keep = []
    for c in df.columns:
        if c.startswith(("metrics.", "timing.")) or c in ("failed_steps", "uncertified_steps",
                                                          "steps_run", "task_wall_s",
                                                          "wall.total_s"):
            if pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c]):
                keep.append(c)
    return keep


def aggregate(plan: dict, tasks: pd.DataFrame | None) -> dict:
    """Per controller over the finished tasks: counts, success rate, status counts, the
    distribution of every numeric metric and the shifted geometric mean of the step time
    (`figures` left empty for the report to fill)."""
    from hftpc_bench.evaluation.metrics import shifted_geometric_mean

    controllers = list(plan["controllers"])
    per_ctrl_total = {c: sum(t["controller"] == c for t in plan["tasks"]) for c in controllers}
    agg: dict[str, Any] = {"sweep": plan["sweep"], "tasks_total": len(plan["tasks"]),
                           "tasks_done": 0 if tasks is None else int(len(tasks)),
                           "axes": plan["axes"], "controllers": {},
                           "sgm_shift_ms": SGM_SHIFT_MS, "figures": []}
    agg["complete"] = agg["tasks_done"] == agg["tasks_total"]
    for c in controllers:
        d = tasks[tasks["controller"] == c] if tasks is not None else None
        n = 0 if d is None else int(len(d))
        entry: dict[str, Any] = {"tasks": per_ctrl_total[c], "done": n}
        if n:
            succ = int(d["success"].astype(bool).sum())
            entry.update({
                "success": succ, "success_rate": succ / n,
                "status_counts": {str(k): int(v) for k, v in
                                  d["status"].value_counts().sort_index().items()},
                "metrics": {col: dist(d[col]) for col in _numeric_columns(d)},
            })
            if "timing.step_ms.median" in d.columns:
                v = np.asarray(d["timing.step_ms.median"], dtype=float)
                entry["step_ms_median_sgm"] = shifted_geometric_mean(v[np.isfinite(v)],
                                                                     SGM_SHIFT_MS)
        agg["controllers"][c] = entry
    sg = {c: agg["controllers"][c].get("step_ms_median_sgm") for c in controllers}
    pair = comparison_of(controllers, plan.get("compare"))  # evaluation/comparison.py
    if pair is not None and sg.get(pair.subject) and sg.get(pair.reference):
        # step_time_sgm_ratio_hftpc_over_qp_mpc for the default pair
        agg[pair.key(SGM_RATIO)] = step_time_ratio(sg[pair.subject], sg[pair.reference])
    return agg


SGM_RATIO = "step_time_sgm_ratio"


def sgm_ratio(agg: dict, plan: dict) -> tuple[Comparison, float] | None:
    """(the pair, its shifted-geometric-mean step-time ratio) of an aggregate, if any."""
    pair = comparison_of(list(agg["controllers"]), plan.get("compare"))
    if pair is None or agg.get(pair.key(SGM_RATIO)) is None:
        return None
    return pair, agg[pair.key(SGM_RATIO)]


def markdown(agg: dict, tasks: pd.DataFrame | None, plan: dict) -> str:
    ctrls = list(agg["controllers"])
    lines = [f"# Sweep `{agg['sweep']}`", "",
             f"{agg['tasks_done']} of {agg['tasks_total']} tasks done"
             + ("" if agg["complete"] else " (incomplete: rerun with --resume)") + ".", "",
             "Axes: " + "; ".join(f"`{a['key']}` ({a['kind']}, {len(a['values'])} values)"
                                  for a in agg["axes"]), "",
             "## Success", "",
             "| controller | tasks | done | ok | success rate | statuses |",
             "|---|---:|---:|---:|---:|---|"]
    for c in ctrls:
        e = agg["controllers"][c]
        rate = e.get("success_rate")
        sc = ", ".join(f"{k}: {v}" for k, v in (e.get("status_counts") or {}).items())
        lines.append(f"| {c} | {e['tasks']} | {e['done']} | {e.get('success', 0)} | "
                     f"{'—' if rate is None else f'{100 * rate:.0f} %'} | {sc} |")
    lines += ["", "## Metric distributions over tasks: median [p10, p90] (n finite)", "",
              "| metric | " + " | ".join(ctrls) + " |", "|---|" + "---:|" * len(ctrls)]
    for m in table_metrics():
        cells = []
        for c in ctrls:
            s = (agg["controllers"][c].get("metrics") or {}).get(m)
            cells.append("—" if not s or not s["n"] else
                         f"{fmt_value(s['median'])} [{fmt_value(s['p10'])}, "
                         f"{fmt_value(s['p90'])}] ({s['n']})")
        lines.append(f"| {metric_label(m)} | " + " | ".join(cells) + " |")
    lines += _point_tables(tasks, plan, ctrls)
    lines += ["", f"Shifted geometric mean (shift {SGM_SHIFT_MS:g} ms) of the per-task median "
              "controller step time:", ""]
    for c in ctrls:
        lines.append(f"* {c}: {fmt_value(agg['controllers'][c].get('step_ms_median_sgm'))} ms")
    ratio = sgm_ratio(agg, plan)
    if ratio is not None:
        lines.append(f"* ratio {ratio[0].label}: {fmt_value(ratio[1])}")
    if agg["figures"]:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in agg["figures"]]
    if tasks is not None and len(tasks):
        bad = tasks[~tasks["success"].astype(bool)]
        if len(bad):
            lines += ["", f"## Tasks that did not succeed ({len(bad)})", "",
                      "| task | controller | point | status | message |", "|---|---|---:|---|---|"]
            for _, r in bad.head(50).iterrows():
                msg = str(r.get("message", "")).replace("|", "/").replace("\n", " ")[:160]
                lines.append(f"| {r['task_id']} | {r['controller']} | {r['point']} | "
                             f"{r['run_status']} | {msg} |")
    lines += ["", "Metric definitions: see any run's table.md (hftpc_bench.evaluation.metrics)."]
    return "\n".join(lines) + "\n"


def _point_tables(tasks: pd.DataFrame | None, plan: dict, ctrls: list[str]) -> list[str]:
    """One table per grid point (its axis values in the heading): every listed metric per
    controller, as each task measured it (one task per point and controller)."""
    import pandas as pd

    if tasks is None or not len(tasks) or "point" not in tasks.columns:
        return []
    axes = plan.get("axes") or []
    columns = [m for m in table_metrics() if m in tasks.columns]
    out = ["", "## Per grid point", ""]
    for point, rows in tasks.groupby("point", sort=True):
        where = ", ".join(f"`{a['key']}` = {fmt_value(rows[a['column']].iloc[0])}"
                          for a in axes if a.get("column") in rows.columns)
        out += [f"### Point {point}: {where}" if where else f"### Point {point}", "",
                "| metric | " + " | ".join(ctrls) + " |", "|---|" + "---:|" * len(ctrls)]
        by_ctrl = {c: rows[rows["controller"] == c] for c in ctrls}
        status = [str(by_ctrl[c]["run_status"].iloc[0]) if len(by_ctrl[c]) else "—"
                  for c in ctrls]
        out.append("| Run status | " + " | ".join(status) + " |")
        for m in columns:
            cells = []
            for c in ctrls:
                v = by_ctrl[c][m] if len(by_ctrl[c]) else None
                cells.append("—" if v is None or len(v) == 0 or pd.isna(v.iloc[0])
                             else fmt_value(_scalar(v.iloc[0])))
            out.append(f"| {metric_label(m)} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def _scalar(v: Any) -> Any:
    """A numpy scalar as a Python number (for fmt_value)."""
    return v.item() if hasattr(v, "item") else v


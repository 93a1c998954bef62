"""A plugin file that adds one metric, ITAE, as docs/extending.md ("Adding a metric") shows:
one record and one pure function. `--plugin tests/plugins/itae_metric.py` puts it into
table.md, report.html, summary.json, the sweep aggregates and the regression gate."""

from __future__ import annotations

import numpy as np

from hftpc_bench.evaluation.metric_catalog import Metric, MetricInputs, register_metric


def itae(m: MetricInputs) -> float:
    """Integral of time-weighted absolute error, rectangle rule: sum_k (t_k - t_0) |e(k)| Ts."""
    return float(np.sum((m.t - m.t0) * np.abs(m.e)) * m.Ts)


ITAE = register_metric(Metric(
    "itae", itae, label="ITAE", unit="rad·s²", better="lower", row=True, gate="tolerance",
    sweep="median",
    definition="Integral of time-weighted absolute error, rectangle rule: "
    "sum_k (t_k - t_0) |e(k)| * Ts (a late error weighs more than an early one)."))

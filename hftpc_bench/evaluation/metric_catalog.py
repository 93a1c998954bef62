"""The metric catalog: one record per metric, and the one list of them that summary.json,
table.md, report.html, the sweep aggregates and the regression gate are generated from.

A record (`Metric`) says what the metric is (key, label, unit, plain-English definition),
how a table prints it (format, which way is better, whether it has a row of its own), whether
`hftpc-bench regress` gates it and how a sweep aggregates it; its `compute` is a pure function
of the run (`MetricInputs`, metric_inputs.py), `empty` its value when no step ran. Adding a
metric is one record + one function, registered with `register_metric` (docs/extending.md):

* summary.json: every metric, in catalog order (`TrackingMetrics`, summary.py);
* table.md / report.html: a row for each `row=True` metric and its definition under the table
  (reporting/metric_rows.py); the shipped rows keep their places, new ones come after the
  last metric row;
* sweeps: aggregate.json holds every numeric metric; aggregate.md lists those with
  `sweep="median"` (studies/sweep/aggregate.py);
* regress: the metrics with a `gate` (studies/regress/deterministic.py).

Views list metrics in `REPORT_ORDER`, then the rest in catalog order. Asking for a key that
is not in the catalog raises `UnknownMetricError`: a misspelled key never prints "—".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.evaluation.band_exit import band_lost
from hftpc_bench.evaluation.metric_inputs import MetricInputs
from hftpc_bench.evaluation.performance import (
    chattering_index,
    chattering_interval,
    convergence_time,
    detection_delay,
    error_range,
    fault_estimation_rms,
    iae,
    ise,
)
from hftpc_bench.evaluation.tracking import (
    TIGHT_BAND_FACTOR,
    fault_onset_table,
    output_interval,
    union_interval,
)
from hftpc_bench.plugins import note_registration

__all__ = ["OUTPUT_UNIT", "REPORT_ORDER", "Metric", "MetricInputs", "UnknownMetricError",
           "metric", "metric_by_label", "metrics", "ordered", "register_metric",
           "unregister_metric"]

#: how a table prints the value: general(v) (6 significant digits), fixed(v) (a time,
#: 4 decimals), interval([lo, hi]); "none": the metric has no standard cell
Format = Literal["general", "fixed", "interval", "none"]
#: which way is better, for report.html's best-per-row mark (reporting/row_values.py):
#: lower; narrower (an interval's width); sooner (a time that may never come: never is worst);
#: lower_each (one value per fault onset); None: no better side
Better = Literal["lower", "narrower", "sooner", "lower_each"] | None
#: how `hftpc-bench regress` gates the metric against the baseline: within the metric
#: tolerances (regress/deterministic.py's Tolerances), exactly, or not at all
Gate = Literal["tolerance", "exact"] | None
#: what aggregate.md lists over a sweep's tasks: the median [p10, p90] (n finite), or nothing
#: (aggregate.json holds every numeric metric's distribution either way)
SweepAggregate = Literal["median"] | None

#: the unit of the tracked output in a record's label and unit; table.row_label prints the
#: scenario's output unit in its place
OUTPUT_UNIT = "rad"

NAN = math.nan


def _nan() -> float:
    return NAN


def _nan_pair() -> list[float]:
    return [NAN, NAN]


@dataclass(frozen=True)
class Metric:
    """One metric: what it is, how it is computed, shown, gated and aggregated."""

    key: str  # its key in summary.json's "metrics" (and metrics.<key> in a sweep)
    compute: Callable[[MetricInputs], Any]  # the value from a run with at least one step
    empty: Callable[[], Any] = _nan  # the value when no step ran ("undefined")
    label: str = ""  # its table row's text ("(rad)": the output's unit); "" = the key
    unit: str = ""  # the value's unit (OUTPUT_UNIT for the output's), "" if none
    definition: str = ""  # plain English, printed under table.md
    fmt: Format = "general"
    better: Better = None
    row: bool = False  # a row of its own in table.md and report.html
    define_in_table: bool = True  # print the definition under table.md (when it has one)
    gate: Gate = None
    sweep: SweepAggregate = None

    def __post_init__(self) -> None:
        if not self.key.isidentifier():
            raise ValueError(f"a metric key is a Python identifier; got {self.key!r}")

    @property
    def title(self) -> str:
        """How a table names it: the label, else the key."""
        return self.label or self.key


class UnknownMetricError(UnknownNameError):
    """A metric key (or row label) that is not in the catalog."""


# --------------------------------------------------------------------------- functions


def _convergence_time(m: MetricInputs) -> float:
    return convergence_time(m.t, m.e, m.eps, m.t0, m.first_end)


def _convergence_time_faulty(m: MetricInputs) -> float:
    per_phase = m.per_phase_convergence
    if not per_phase or any(math.isnan(p) for p in per_phase):
        return NAN
    return max(per_phase)


def _chattering_interval(m: MetricInputs) -> list[float]:
    return list(chattering_interval(m.t, m.e, m.eps, m.t0, m.first_end))


def _fault_estimation_rms(m: MetricInputs) -> float:
    """Over each fault channel whose truth and estimate are both recorded."""
    log = m.log
    fa_c = min(log.fa_true.shape[1], log.fa_hat.shape[1])
    fs_c = min(log.fs_true.shape[1], log.fs_hat.shape[1])
    if not fa_c + fs_c:
        return NAN
    return fault_estimation_rms(np.hstack([log.fa_true[:, :fa_c], log.fs_true[:, :fs_c]]),
                                np.hstack([log.fa_hat[:, :fa_c], log.fs_hat[:, :fs_c]]))


def _detection_delay(m: MetricInputs) -> float:
    if not m.sorted_onsets:
        return NAN
    return detection_delay(m.t, m.detected, max(m.sorted_onsets[0], m.t0))


def _false_alarm_time(m: MetricInputs) -> float:
    """A detector raised before any fault exists is a false alarm, not a fast detection."""
    first_fault = m.sorted_onsets[0] if m.sorted_onsets else math.inf
    early = np.flatnonzero(m.detected & (m.t < first_fault - 1e-12))
    return float(m.t[early[0]]) if early.size else NAN


def _output_interval_faulty(m: MetricInputs) -> list[float]:
    return list(union_interval([output_interval(m.t, m.y, m.e, m.eps, on, nxt)
                                for on, nxt in m.judged_phases]))


def _fault_onsets(m: MetricInputs) -> list[dict[str, float]]:
    table = fault_onset_table(m.t, m.e, m.eps, m.phase_windows, TIGHT_BAND_FACTOR,
                              m.setpoint_steps, m.anticipation_s)
    return [{**row, "fault_onset_s": ph.fault_onset_s, "setpoint_step_s": ph.setpoint_step_s}
            for row, ph in zip(table, m.fault_phases, strict=True)]


# --------------------------------------------------------------------------- the catalog

_OUT = f"({OUTPUT_UNIT})"

#: the shipped metrics, in summary.json's key order
_SHIPPED: tuple[Metric, ...] = (
    Metric("convergence_time_s", _convergence_time, label="Convergence time (s)", unit="s",
           fmt="fixed", better="sooner", row=True, gate="tolerance", sweep="median",
           definition="Initial phase (start of the run up to the first fault onset or "
           "set-point step after the start, or the end): the first time t_c after which "
           "|e| <= eps at every sample until the end of the phase, minus the phase start. 0 "
           "if |e| <= eps throughout; not converged (—) if |e| > eps at the last sample of "
           "the phase. A fault present from start-up belongs to this phase."),
    Metric("convergence_time_faulty_s", _convergence_time_faulty,
           label="Convergence time, faulty case (s)", unit="s", fmt="none", better="sooner",
           row=True, gate="tolerance", sweep="median",
           definition="For each fault phase (a fault onset after the start, or a set-point "
           "step while a fault is still active; fault_phases): the convergence time measured "
           "from its start within [start, next onset or set-point step, or end); the figure "
           "reported is the largest over the fault phases (not converged if any phase did "
           "not converge)."),
    Metric("convergence_time_faulty_per_phase_s", lambda m: m.per_phase_convergence,
           empty=list, unit="s", fmt="none"),
    Metric("chattering_interval", _chattering_interval, empty=_nan_pair,
           label=f"Error interval after convergence {_OUT}", unit=OUTPUT_UNIT, fmt="interval",
           better="narrower", row=True,
           definition="[min e, max e] over the initial phase after its convergence instant."),
    Metric("chattering_interval_faulty", lambda m: m.faulty_chattering, empty=_nan_pair,
           label=f"Error interval after convergence, faulty case {_OUT}", unit=OUTPUT_UNIT,
           fmt="none", better="narrower", row=True,
           definition="[min e, max e] over the union of the fault phases, each taken after "
           "its own convergence instant (phases that never converge contribute nothing)."),
    Metric("error_range", lambda m: list(error_range(m.e)), empty=_nan_pair,
           label=f"Error dynamics {_OUT}", unit=OUTPUT_UNIT, fmt="interval",
           better="narrower", row=True,
           definition="Error dynamics: [min e, max e] over the whole run."),
    Metric("chattering_index",
           lambda m: chattering_index(m.u, m.Ts) if m.u.shape[1] else NAN,
           label="Chattering index (input TV / s)", unit="input/s", better="lower", row=True,
           definition="Total variation of the input, sum_k sum_j |u_j(k+1) - u_j(k)|, "
           "divided by the duration (N-1)*Ts; units of u per second."),
    Metric("iae", lambda m: iae(m.e, m.Ts), label="IAE", unit=f"{OUTPUT_UNIT}·s",
           better="lower", row=True, gate="tolerance", sweep="median",
           definition="Integral of absolute error, rectangle rule: sum_k |e(k)| * Ts."),
    Metric("ise", lambda m: ise(m.e, m.Ts), label="ISE", unit=f"{OUTPUT_UNIT}²·s",
           better="lower", gate="tolerance", sweep="median", define_in_table=False,
           definition="Integral of squared error, rectangle rule: sum_k e(k)^2 * Ts."),
    Metric("max_violation", lambda m: max(m.input_violation, m.output_violation),
           label="Max constraint violation", better="lower", row=True, gate="tolerance",
           sweep="median", define_in_table=False,
           definition="Largest constraint violation over samples and channels, "
           "max(v - v_max, v_min - v, 0); infinite bounds are ignored. Inputs u against u "
           "bounds, true outputs against y bounds; the overall figure is the larger of the "
           "two."),
    Metric("max_input_violation", lambda m: m.input_violation, better="lower"),
    Metric("max_output_violation", lambda m: m.output_violation, better="lower"),
    Metric("fault_estimation_rms", _fault_estimation_rms, label="Fault estimation RMS",
           better="lower", row=True, sweep="median", define_in_table=False,
           definition="Root mean square of (fault estimate - fault truth) over all actuator "
           "and sensor fault channels and all samples where both are finite."),
    Metric("detection_delay_s", _detection_delay, label="Fault detection delay (s)", unit="s",
           fmt="fixed", better="sooner", row=True, gate="tolerance",
           definition="First time at or after the first fault onset at which the fault "
           "detector is raised, minus that onset; — if never raised. A detector still raised "
           "at the onset by an earlier false alarm has not detected anything: then only a new "
           "rise at or after the onset counts (— if there is none)."),
    Metric("false_alarm_time_s", _false_alarm_time, label="False alarm at (s)", unit="s",
           fmt="fixed", row=True,
           definition="Time at which the fault detector was raised before any fault existed "
           "(a false alarm; the detector then stays raised); — if it was not."),
    Metric("band", lambda m: m.eps, unit=OUTPUT_UNIT,
           definition="eps = max(eps_abs, eps_rel * A), where A = max(peak-to-peak of the "
           "reference over the run, |e(0)|)."),
    Metric("output_interval",
           lambda m: list(output_interval(m.t, m.y, m.e, m.eps, m.t0, m.first_end)),
           empty=_nan_pair, label=f"Chattering interval of position {_OUT}", unit=OUTPUT_UNIT,
           fmt="none", row=True,
           definition="Chattering interval of position (Table 4.4's meaning): [min y, max y] "
           "of the tracked output over the initial phase after its convergence instant; the "
           "faulty case over the fault phases after theirs. Shown next to the error's "
           "interval."),
    Metric("output_interval_faulty", _output_interval_faulty, empty=_nan_pair,
           label=f"Chattering interval, faulty case {_OUT}", unit=OUTPUT_UNIT, fmt="none",
           row=True),
    Metric("fault_onsets", _fault_onsets, empty=list, fmt="none", better="lower_each",
           definition="Per fault onset after the start, within its fault phase: the peak |e| "
           "and the recovery time from the onset until |e| is back in the band for good, in "
           "eps and in the tighter band eps/4 (— if it does not get back before the phase "
           "ends)."),
    Metric("setpoint_steps_s", lambda m: m.setpoint_steps, empty=list, unit="s", fmt="none"),
    Metric("tight_band", lambda m: m.eps * TIGHT_BAND_FACTOR, unit=OUTPUT_UNIT),
    Metric("band_lost", lambda m: band_lost(m.t, m.e, m.eps, m.Ts, m.log.failed,
                                            m.log.certified),
           empty=dict, fmt="none"),  # band_exit.band_lost; {}: the band was held
)

#: the order in which tables, sweep aggregates and the regression gate list the metrics they
#: show (summary.json keeps the catalog's); metrics not named here follow in catalog order
REPORT_ORDER: tuple[str, ...] = ("iae", "ise", "convergence_time_s",
                                 "convergence_time_faulty_s", "chattering_index",
                                 "max_violation", "detection_delay_s", "false_alarm_time_s",
                                 "fault_estimation_rms")

_catalog: dict[str, Metric] = {m.key: m for m in _SHIPPED}


def metrics() -> tuple[Metric, ...]:
    """Every registered metric, in catalog order (summary.json's)."""
    return tuple(_catalog.values())


def metric(key: str) -> Metric:
    """The record of `key`; UnknownMetricError (naming the known keys) if there is none."""
    try:
        return _catalog[key]
    except KeyError:
        raise UnknownMetricError(f"unknown metric {key!r}; the catalog has "
                                 f"{', '.join(sorted(_catalog))}") from None


def metric_by_label(label: str) -> Metric | None:
    """The metric whose table row is `label`, or None (a row that is not one metric's)."""
    for m in _catalog.values():
        if m.row and m.title == label:
            return m
    return None


def ordered(selected: Iterable[Metric], placed: Iterable[str] = ()) -> list[Metric]:
    """`selected` in REPORT_ORDER, then the rest in catalog order, leaving out the keys in
    `placed` (a view that shows those elsewhere; each must be a known key)."""
    skip = {metric(k).key for k in placed}
    chosen = {m.key for m in selected} - skip
    rank = {k: i for i, k in enumerate(REPORT_ORDER)}
    keys = [k for k in _catalog if k in chosen]
    return [_catalog[k] for k in sorted(keys, key=lambda k: rank.get(k, len(rank)))]


def register_metric(record: Metric, *, replace: bool = False) -> Metric:
    """Add `record` to the catalog (after the others); a key that exists already is refused
    unless `replace` (then the record takes the old one's place). Returns the record."""
    if not isinstance(record, Metric):
        raise TypeError(f"register_metric takes a Metric record; got {type(record).__name__}")
    if record.key in _catalog and not replace:
        raise InputError(f"metric '{record.key}' is registered already; pass replace=True "
                         "to replace it")
    if record.row and any(m.row and m.title == record.title and m.key != record.key
                          for m in _catalog.values()):
        raise ValueError(f"metric {record.key!r}: another metric's row is {record.title!r}")
    _catalog[record.key] = record
    note_registration()
    return record


def unregister_metric(key: str) -> Metric:
    """Undo `register_metric(record)` for `key` (a test's or a plugin's metric): a shipped
    metric that was replaced gets its shipped record back; a shipped one cannot be removed."""
    record = metric(key)
    shipped = {m.key: m for m in _SHIPPED}
    if key in shipped:
        if record is shipped[key]:
            raise ValueError(f"metric {key!r} is a shipped metric; it cannot be removed")
        _catalog[key] = shipped[key]
    else:
        del _catalog[key]
    return record

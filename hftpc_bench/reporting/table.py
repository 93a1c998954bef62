"""The Table 4.4-shaped comparison of a run (table.md), and its rows for the terminal.

The table is a pure, deterministic function of (summary, meta) as summary.json stores them
(a dict read from JSON: NaN and None read alike), so `rebuild` reproduces what the run wrote.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.evaluation.metric_catalog import metric
from hftpc_bench.evaluation.metrics import METRIC_DEFINITIONS
from hftpc_bench.evaluation.statuses import run_status_text
from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.evaluation.tracking import TRACKING_DEFINITIONS
from hftpc_bench.reporting import cpu_rows, pair_rows
from hftpc_bench.reporting.ablation import ablation_findings, ablation_section
from hftpc_bench.reporting.cells import (
    DASH,
    NA,
    as_float,
    count,
    fixed,
    general,
    interval,
    is_finite,
    ratio_text,
    value_at,
)
from hftpc_bench.reporting.lost_loop import lost_loop_sentences
from hftpc_bench.reporting.metric_rows import definition_lines, metric_row, other_metric_rows

#: the definitions of what the metrics are over (the metrics' own are in their records)
_CONCEPTS = {**METRIC_DEFINITIONS, **TRACKING_DEFINITIONS}

__all__ = [
    "TABLE_ROWS",
    "TRACKING_ROWS",
    "summary_controllers",
    "table_markdown",
    "table_rows",
    "row_label",
]


DISSERTATION_COLUMNS = (
    ("MPC approach", "Dissertation: MPC (QP)"),
    ("HFTPC", "Dissertation: HFTPC"),
)

#: the metrics of the dissertation's Table 4.4, in its order; their rows' wording (unit
#: "rad") is their records' (evaluation/metric_catalog.py)
TABLE_KEYS = ("output_interval", "convergence_time_s", "output_interval_faulty",
              "convergence_time_faulty_s", "error_range")
TABLE_ROWS = tuple(metric(k).title for k in TABLE_KEYS)

SOLVE_MEDIAN_ROW = "Solve time median (ms), solver steps"
SOLVE_P99_ROW = "Solve time p99 (ms), solver steps"
STEP_MEDIAN_ROW = "Step time median (ms), solver steps"
STEP_P99_ROW = "Step time p99 (ms), solver steps"
MISSES_ROW = "Deadline misses (step > Ts)"
FAILED_ROW = "Failed steps"
UNCERTIFIED_ROW = "Uncertified steps"
#: the timing and step-count rows (the metric rows are the catalog's)
TIMING_ROWS = (SOLVE_MEDIAN_ROW, SOLVE_P99_ROW, STEP_MEDIAN_ROW, STEP_P99_ROW, MISSES_ROW,
               FAILED_ROW, UNCERTIFIED_ROW)

PEAK_ROW = "Peak |e| after each fault onset (rad)"
RECOVERY_ROW = "Recovery into ε after each fault onset (s)"
RECOVERY_TIGHT_ROW = "Recovery into ε/4 after each fault onset (s)"
#: rows that separate two good trackers, placed after the Table 4.4 row they refine
#: (tracking.py): the error's interval next to the output's, and per fault onset
TRACKING_ROWS = (metric("chattering_interval").title,
                 metric("chattering_interval_faulty").title, PEAK_ROW, RECOVERY_ROW,
                 RECOVERY_TIGHT_ROW)
#: the metric rows of the table's first block (Table 4.4 and the tracking rows); every other
#: metric with a row follows the step counts (metric_rows.other_metric_rows)
_FIRST_BLOCK = ("output_interval", "chattering_interval", "convergence_time_s",
                "output_interval_faulty", "chattering_interval_faulty",
                "convergence_time_faulty_s", "error_range")

RATIO_ROW = pair_rows.ratio_row_name()  # of the default pair; a named pair's names it
STABILITY_ROW = "Closed loop: verdict (growth per step, last half)"
RHO_ROW = "Spectral radius of the true closed loop"
COUNTS_ROW = "Timed steps: solver called / solved / at target / failed (of n)"
ALL_STEPS_ROW = "Step time median (ms), all timed steps"
STATUS_ROW = "Run status (steps run / total)"

# the definitions printed under the table, in this order (a concept's or a metric's key);
# other metrics' definitions follow (metric_rows.definition_lines)
_DEFINITION_KEYS = (
    "error",
    "band",
    "convergence_time_s",
    "convergence_time_faulty_s",
    "chattering_interval",
    "chattering_interval_faulty",
    "output_interval",
    "fault_onsets",
    "setpoint_steps",
    "error_range",
    "iae",
    "chattering_index",
    "timing",
    "step_sets",
    "overhead_ratio",
    "deadline_misses",
    "step_cpu_ms",
    "failed_steps",
    "uncertified_steps",
    "detection_delay_s",
    "false_alarm_time_s",
    "stability",
    "status_groups",
)


# --------------------------------------------------------------------------- row cells


def _count_if_ran(c: Mapping, key: str) -> str:
    """A step count, or "—" for a controller that ran no step (its design failed): zero
    failed steps out of zero would read as a clean run."""
    return count(c.get(key)) if as_float(c.get("steps_run")) != 0 else DASH


def _has_fault_phases(c: Mapping) -> bool:
    per_phase = value_at(c, "metrics", "convergence_time_faulty_per_phase_s")
    return isinstance(per_phase, (list, tuple)) and len(per_phase) > 0


def _faulty_convergence(c: Mapping) -> str:
    """Per-phase convergence times as 'lo ~ hi' (the dissertation's shape), or one value."""
    per_phase = value_at(c, "metrics", "convergence_time_faulty_per_phase_s")
    if not isinstance(per_phase, (list, tuple)) or not per_phase:
        return NA
    missing = sum(1 for p in per_phase if not is_finite(p))
    if missing:
        return f"{DASH} ({missing} of {len(per_phase)} phases not converged)"
    vals = [as_float(p) for p in per_phase]
    lo, hi = min(vals), max(vals)
    return fixed(hi) if fixed(lo) == fixed(hi) else f"{fixed(lo)} ~ {fixed(hi)}"


def _faulty_interval(c: Mapping, key: str = "chattering_interval_faulty") -> str:
    if not _has_fault_phases(c):
        return NA
    return interval(value_at(c, "metrics", key))


def _position_interval(c: Mapping) -> str:
    """Table 4.4's "chattering interval of position": the output's range after convergence
    (summaries written before it was recorded show the error's interval, as they did)."""
    m = value_at(c, "metrics") or {}
    return interval(m.get("output_interval", m.get("chattering_interval")))


def _position_interval_faulty(c: Mapping) -> str:
    m = value_at(c, "metrics") or {}
    key = "output_interval_faulty" if "output_interval_faulty" in m else \
        "chattering_interval_faulty"
    return _faulty_interval(c, key)


def _per_onset(c: Mapping, key: str) -> str:
    """One value per fault onset after the start, in onset order, joined by " / "."""
    rows = value_at(c, "metrics", "fault_onsets")
    if not isinstance(rows, (list, tuple)) or not rows:
        return NA
    return " / ".join(fixed(r.get(key) if isinstance(r, Mapping) else None) for r in rows)


def _onset_words(r: Mapping) -> str:
    """A phase's start, and what else began it (tracking.fault_phases)."""
    on, fault, step = r.get("onset_s"), r.get("fault_onset_s"), r.get("setpoint_step_s")
    if step is None or fault is None:
        return fixed(on)
    if fault != on:
        return f"{fixed(on)} (set-point step under the fault since {fixed(fault)})"
    return f"{fixed(on)} (with the set-point step at {fixed(step)}: its peak includes the jump)"


def _onsets_shown(ctrls: Mapping[str, Mapping]) -> str:
    for c in ctrls.values():
        rows = value_at(c, "metrics", "fault_onsets")
        if isinstance(rows, (list, tuple)) and rows:
            return ", ".join(_onset_words(r) for r in rows if isinstance(r, Mapping))
    return ""


def _status(c: Mapping) -> str:
    # the loop's own ending (interrupted, timeout, design_failed, ...) when it says more
    status = run_status_text(c.get("status", DASH), c.get("uncertified_steps"))
    run_status = c.get("run_status")
    if run_status and run_status not in ("ok", status):
        status = f"{status}, {run_status}"
    return f"{status} ({count(c.get('steps_run'))} / {count(c.get('steps_total'))})"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def summary_controllers(summary: Mapping) -> dict[str, Mapping]:
    ctrls = summary.get("controllers") or {}
    if not isinstance(ctrls, Mapping):
        raise InputError("summary 'controllers' must map controller names to their results")
    return {str(k): (v if isinstance(v, Mapping) else {}) for k, v in ctrls.items()}


def _median_step(c: Mapping) -> float:
    """The headline step time: median over the solver steps (metrics.step_set_timing)."""
    return as_float(value_at(c, "timing", "step_ms", "median"))


def _with_n(c: Mapping, *keys: str) -> str:
    """A timing statistic with the number of samples it is over, e.g. '1.234 (n=25)'."""
    v = fixed(value_at(c, *keys))
    n = value_at(c, *keys[:-1], "n")
    return v if v == DASH or n is None else f"{v} (n={count(n)})"


def _step_counts(c: Mapping) -> str:
    k = value_at(c, "timing", "counts")
    if not isinstance(k, Mapping):
        return DASH
    return (f"{count(k.get('solver_called'))} / {count(k.get('solved'))} / "
            f"{count(k.get('at_target'))} / {count(k.get('failed'))} "
            f"(of {count(k.get('timed'))})")


def _stability(c: Mapping) -> str:
    st = c.get("stability")
    if not isinstance(st, Mapping) or not st.get("verdict"):
        return DASH
    g = as_float(st.get("growth_rate"))
    return f"{st['verdict']} ({g:.5f})" if math.isfinite(g) else str(st["verdict"])


def _growing_sentence(name: str, c: Mapping) -> str:
    st = c.get("stability") or {}
    rho = as_float(st.get("spectral_radius"))
    rho_txt = (f"; the spectral radius of the true closed loop at its gain is {rho:.5f}"
               if math.isfinite(rho) else "")
    return (f"Unstable: the closed loop of {name} is growing, by "
            f"{as_float(st.get('growth_rate')):.5f} per step over the last "
            f"{count(st.get('window_steps'))} steps{rho_txt}.")


def _solver_steps_text(c: Mapping) -> str:
    k = value_at(c, "timing", "counts") or {}
    return f"{count(k.get('solver_called'))} of {count(k.get('timed'))} timed steps"


def _speed_sentence(ctrls: Mapping[str, Mapping], a: str, b: str) -> str:
    ta, tb = _median_step(ctrls[a]), _median_step(ctrls[b])
    if not (math.isfinite(ta) and math.isfinite(tb)) or ta <= 0 or tb <= 0:
        return f"Per-step time of {a} and {b} cannot be compared (timing missing)."
    ratio = step_time_ratio(ta, tb)
    over = (f"over the steps that called a solver ({a}: {_solver_steps_text(ctrls[a])}; "
            f"{b}: {_solver_steps_text(ctrls[b])})")
    if ta == tb:
        return (f"Per solved step, {a} and {b} are equally fast (median step time "
                f"{fixed(ta)} ms {over}).")
    fast, slow = (a, b) if ta < tb else (b, a)
    tf, tsl = min(ta, tb), max(ta, tb)
    return (
        f"Per solved step, {fast} is faster: median controller step time {fixed(tf)} ms "
        f"against {fixed(tsl)} ms for {slow}, {ratio_text(tsl / tf)} times faster "
        f"(ratio {a} / {b} = {ratio_text(ratio)}; {over})."
    )


def _convergence_sentence(ctrls: Mapping[str, Mapping], a: str, b: str, key: str, what: str) -> str:
    ca = as_float(value_at(ctrls[a], "metrics", key))
    cb = as_float(value_at(ctrls[b], "metrics", key))
    fa, fb = math.isfinite(ca), math.isfinite(cb)
    if fa and fb:
        if fixed(ca) == fixed(cb):
            return f"{what}: {a} and {b} converge equally fast ({fixed(ca)} s)."
        fast, slow = (a, b) if ca < cb else (b, a)
        return (
            f"{what}: {fast} converges faster ({fixed(min(ca, cb))} s against "
            f"{fixed(max(ca, cb))} s for {slow})."
        )
    if fa or fb:
        ok, bad = (a, b) if fa else (b, a)
        return (
            f"{what}: {ok} converges ({fixed(ca if fa else cb)} s); {bad} does not settle "
            "in the band."
        )
    return f"{what}: neither {a} nor {b} settles in the band."


# --------------------------------------------------------------------------- table.md


def table_rows(summary: Mapping, meta: Mapping) -> list[tuple[str, list[str]]]:
    """The rows of the comparison table: (canonical row name, one cell per controller in the
    order of ``summary["controllers"]``), the cells as table.md prints them. The one model
    of the table, for table.md, the terminal summary and `run --json`."""
    meta = meta or {}
    ctrls = summary_controllers(summary)
    names = list(ctrls)

    def per(fn: Any) -> list[str]:
        return [fn(ctrls[n]) for n in names]

    def row(key: str, cell: Any = None) -> tuple[str, list[str]]:
        return metric_row(key, ctrls, names, cell)

    rows: list[tuple[str, list[str]]] = [
        row("output_interval", _position_interval),
        row("chattering_interval"),
        row("convergence_time_s"),
        row("output_interval_faulty", _position_interval_faulty),
        row("chattering_interval_faulty", _faulty_interval),
        row("convergence_time_faulty_s", _faulty_convergence),
        (PEAK_ROW, per(lambda c: _per_onset(c, "peak_abs_error"))),
        (RECOVERY_ROW, per(lambda c: _per_onset(c, "recovery_s"))),
        (RECOVERY_TIGHT_ROW, per(lambda c: _per_onset(c, "recovery_tight_s"))),
        row("error_range"),
        (SOLVE_MEDIAN_ROW, per(lambda c: _with_n(c, "timing", "solve_ms", "median"))),
        (SOLVE_P99_ROW, per(lambda c: _with_n(c, "timing", "solve_ms", "p99"))),
        (STEP_MEDIAN_ROW, per(lambda c: _with_n(c, "timing", "step_ms", "median"))),
        (STEP_P99_ROW, per(lambda c: _with_n(c, "timing", "step_ms", "p99"))),
        *cpu_rows.cpu_time_rows(ctrls, names),
        (ALL_STEPS_ROW, per(lambda c: _with_n(c, "timing", "step_ms_all_steps", "median"))),
        (COUNTS_ROW, per(_step_counts)),
        (MISSES_ROW, per(lambda c: count(value_at(c, "timing", "deadline_misses")))),
        cpu_rows.cpu_misses_row(ctrls, names),
        (FAILED_ROW, per(lambda c: _count_if_ran(c, "failed_steps"))),
        (UNCERTIFIED_ROW, per(lambda c: _count_if_ran(c, "uncertified_steps"))),
        *other_metric_rows(ctrls, names, _FIRST_BLOCK),
        (STABILITY_ROW, per(_stability)),
        (RHO_ROW, per(lambda c: general(value_at(c, "stability", "spectral_radius"), 6))),
    ]
    ratio = pair_rows.ratio_row(ctrls, names, meta)  # the run's subject / reference
    if ratio is not None:
        rows.append(ratio)
    rows.append((STATUS_ROW, per(_status)))
    return rows


def row_label(canonical: str, meta: Mapping) -> str:
    """A row's printed name: "(rad)" becomes the scenario's output unit."""
    return canonical.replace("(rad)", f"({(meta or {}).get('output_unit', 'rad')})")


def table_markdown(summary: Mapping, meta: Mapping) -> str:
    """The comparison table in the shape of the dissertation's Table 4.4, plus timing rows.

    One column per controller, in the order of ``summary["controllers"]``; with
    ``meta["dissertation_table"]`` two more columns carry the dissertation's own figures.
    Below the table: the band used, the metric definitions, and plain sentences saying which
    controller is faster per step and which converges faster, whichever way it goes.
    Deterministic: the same (summary, meta) gives the same bytes; NaN and None print as "—".
    """
    meta = meta or {}
    ctrls = summary_controllers(summary)
    names = list(ctrls)
    unit = str(meta.get("output_unit", "rad"))
    diss = meta.get("dissertation_table") or None
    if diss is not None and not isinstance(diss, Mapping):
        raise InputError("meta 'dissertation_table' must map row names to column values")
    rows = table_rows(summary, meta)

    header = ["Comparison results"] + names
    if diss is not None:
        header += [label + " ¹" for _, label in DISSERTATION_COLUMNS]

    title = summary.get("scenario") or meta.get("scenario") or "run"
    lines = [f"# Comparison: {title}", ""]
    lines.append(_row(header))
    lines.append("|" + "|".join(["---"] + [":---:"] * (len(header) - 1)) + "|")
    for canonical, cells in rows:
        label = row_label(canonical, meta)
        out = [label] + cells
        if diss is not None:
            ref = diss.get(canonical) or diss.get(label) or {}
            out += [
                str(ref.get(key, "")) if isinstance(ref, Mapping) else ""
                for key, _ in DISSERTATION_COLUMNS
            ]
        lines.append(_row(out))
    lines.append("")
    if diss is not None:
        lines.append(
            "¹ The dissertation's own figures (Table 4.4, robot arm) for a plant whose "
            "parameters are lost; they are shown for shape, agreement digit for digit is not "
            "expected."
        )
        lines.append("")
    lines.append(
        f"{DASH}: not converged (or undefined). {NA}: does not apply (no fault after the start "
        "of the run)."
    )
    onsets = _onsets_shown(ctrls)
    if onsets:
        lines.append(f"Per-onset rows: fault onsets at {onsets} s, in that order.")
    lines.extend(cpu_rows.load_lines(summary, ctrls, names))
    steps = meta.get("setpoint_steps")
    if isinstance(steps, (list, tuple)):
        lead = general(meta.get("anticipation_s"))
        lines.append(
            f"Set-point steps of the reference's specification: {len(steps)}"
            + (f" (a phase ending at one is judged up to {lead} s before it)" if steps else "")
            + "."
        )
    lines.append("")

    # band
    bands = [(n, as_float(value_at(ctrls[n], "metrics", "band"))) for n in names]
    shown = {general(b) for _, b in bands}
    if len(shown) == 1 and bands:
        lines.append(f"Convergence band ε = {general(bands[0][1])} {unit}.")
    elif bands:
        lines.append(
            "Convergence band ε: " + ", ".join(f"{n} {general(b)} {unit}" for n, b in bands) + "."
        )
    ba, br = meta.get("band_abs"), meta.get("band_rel")
    if ba is not None or br is not None:
        lines.append(f"(ε_abs = {general(ba)} {unit}, ε_rel = {general(br)} of the amplitude.)")
    lines.append("")

    lines += ablation_section(ctrls, meta, names)  # variants that differ only in that

    # plain sentences, whichever way they go
    lines.append("## Findings")
    lines.append("")
    pair = pair_rows.findings_pair(names, meta)
    if pair is None:
        lines.append("Only one controller ran; there is nothing to compare.")
    else:
        a, b = pair
        lines.append(_speed_sentence(ctrls, a, b))
        cpu_sentence = cpu_rows.cpu_speed_sentence(ctrls, a, b)
        if cpu_sentence:
            lines.extend(["", cpu_sentence])
        lines.append("")
        lines.append(_convergence_sentence(ctrls, a, b, "convergence_time_s", "Initial phase"))
        if _has_fault_phases(ctrls[a]) or _has_fault_phases(ctrls[b]):
            lines.append("")
            lines.append(
                _convergence_sentence(
                    ctrls, a, b, "convergence_time_faulty_s", "After the faults (worst phase)"
                )
            )
    for sentence in lost_loop_sentences(ctrls, names, unit) + ablation_findings(
            ctrls, meta, names):
        lines.append("")
        lines.append(sentence)
    for n in names:
        if value_at(ctrls[n], "stability", "verdict") == "growing":
            lines.append("")
            lines.append(_growing_sentence(n, ctrls[n]))
    bad = [n for n in names if ctrls[n].get("status") not in ("ok", "growing", "uncertified",
                                                                 None)]
    for n in bad:
        lines.append("")
        lines.append(
            f"Note: the run of {n} ended with status '{ctrls[n].get('status')}'; its figures "
            "cover the steps it ran."
        )
    lines.append("")

    # definitions
    lines.append("## Metric definitions")
    lines.append("")
    lines += definition_lines(_DEFINITION_KEYS, _CONCEPTS)
    lines.append("")
    return "\n".join(lines)

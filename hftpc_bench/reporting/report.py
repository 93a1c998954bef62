"""Reports of a run: the Table 4.4-shaped comparison (table.md), figures and report.html.

Everything here is a function of what the run directory stores (summary.json with its
``meta``, steps.parquet, manifest.json), so `rebuild` reproduces what the run wrote: the
table is a pure, deterministic function of (summary, meta), with NaN and None read alike
(summary.json stores NaN as null).
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.evaluation.metrics import METRIC_DEFINITIONS
from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.evaluation.tracking import TRACKING_DEFINITIONS
from hftpc_bench.storage.run_dir import write_atomic

_DEFINITIONS = {**METRIC_DEFINITIONS, **TRACKING_DEFINITIONS}

__all__ = [
    "TABLE_ROWS",
    "TRACKING_ROWS",
    "table_markdown",
    "table_rows",
    "render_html",
    "write_atomic",
    "write_report",
    "rebuild",
]

DASH = "—"  # not converged / undefined
NA = "n/a"  # does not apply (e.g. faulty-case rows of a run without faults)

DISSERTATION_COLUMNS = (
    ("MPC approach", "Dissertation: MPC (QP)"),
    ("HFTPC", "Dissertation: HFTPC"),
)

#: The five rows of the dissertation's Table 4.4, in its order and wording (unit "rad").
TABLE_ROWS = (
    "Chattering interval of position (rad)",
    "Convergence time (s)",
    "Chattering interval, faulty case (rad)",
    "Convergence time, faulty case (s)",
    "Error dynamics (rad)",
)

TIMING_ROWS = (
    "Solve time median (ms), solver steps",
    "Solve time p99 (ms), solver steps",
    "Step time median (ms), solver steps",
    "Step time p99 (ms), solver steps",
    "Deadline misses (step > Ts)",
    "Failed steps",
    "Uncertified steps",
    "IAE",
    "Chattering index (input TV / s)",
    "Max constraint violation",
    "Fault detection delay (s)",
    "False alarm at (s)",
    "Fault estimation RMS",
)

#: rows that separate two good trackers, placed after the Table 4.4 row they refine
#: (tracking_metrics.py): the error's interval next to the output's, and per fault onset
TRACKING_ROWS = (
    "Error interval after convergence (rad)",
    "Error interval after convergence, faulty case (rad)",
    "Peak |e| after each fault onset (rad)",
    "Recovery into ε after each fault onset (s)",
    "Recovery into ε/4 after each fault onset (s)",
)

RATIO_ROW = "Per-step time ratio hftpc / qp-mpc (solver steps)"
STABILITY_ROW = "Closed loop: verdict (growth per step, last half)"
RHO_ROW = "Spectral radius of the true closed loop"
COUNTS_ROW = "Timed steps: solver called / solved / at target / failed (of n)"
ALL_STEPS_ROW = "Step time median (ms), all timed steps"
STATUS_ROW = "Run status (steps run / total)"

# the definitions printed under the table, in this order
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
    "failed_steps",
    "uncertified_steps",
    "detection_delay_s",
    "false_alarm_time_s",
    "stability",
    "status_groups",
)


# --------------------------------------------------------------------------- formatting


def fmt_value(v: Any, digits: int = 4) -> str:
    """A table cell: "—" for a missing value, floats to `digits` significant digits."""
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _num(x: Any) -> float:
    """A float from a summary value; None, NaN and non-numbers all become NaN."""
    if x is None or isinstance(x, bool):
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _finite(x: Any) -> bool:
    return math.isfinite(_num(x))


def _fixed(x: Any, digits: int = 3) -> str:
    v = _num(x)
    if not math.isfinite(v):
        return DASH
    s = f"{v:.{digits}f}"
    return s[1:] if s.startswith("-") and float(s) == 0.0 else s  # no "-0.000"


def _general(x: Any, sig: int = 4) -> str:
    v = _num(x)
    if not math.isfinite(v):
        return DASH
    return "0" if v == 0 else f"{v:.{sig}g}"


def _count(x: Any) -> str:
    v = _num(x)
    return str(int(v)) if math.isfinite(v) else DASH


def _count_if_ran(c: Mapping, key: str) -> str:
    """A step count, or "—" for a controller that ran no step (its design failed): zero
    failed steps out of zero would read as a clean run."""
    return _count(c.get(key)) if _num(c.get("steps_run")) != 0 else DASH


def _interval(pair: Any) -> str:
    if not isinstance(pair, (list, tuple)) or len(pair) != 2:
        return DASH
    lo, hi = pair
    if not (_finite(lo) and _finite(hi)):
        return DASH
    return f"{_fixed(lo)} ~ {_fixed(hi)}"


def _get(d: Any, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, Mapping):
            return None
        d = d.get(k)
    return d


def _has_fault_phases(c: Mapping) -> bool:
    per_phase = _get(c, "metrics", "convergence_time_faulty_per_phase_s")
    return isinstance(per_phase, (list, tuple)) and len(per_phase) > 0


def _faulty_convergence(c: Mapping) -> str:
    """Per-phase convergence times as 'lo ~ hi' (the dissertation's shape), or one value."""
    per_phase = _get(c, "metrics", "convergence_time_faulty_per_phase_s")
    if not isinstance(per_phase, (list, tuple)) or not per_phase:
        return NA
    missing = sum(1 for p in per_phase if not _finite(p))
    if missing:
        return f"{DASH} ({missing} of {len(per_phase)} phases not converged)"
    vals = [_num(p) for p in per_phase]
    lo, hi = min(vals), max(vals)
    return _fixed(hi) if _fixed(lo) == _fixed(hi) else f"{_fixed(lo)} ~ {_fixed(hi)}"


def _faulty_interval(c: Mapping, key: str = "chattering_interval_faulty") -> str:
    if not _has_fault_phases(c):
        return NA
    return _interval(_get(c, "metrics", key))


def _position_interval(c: Mapping) -> str:
    """Table 4.4's "chattering interval of position": the output's range after convergence
    (summaries written before it was recorded show the error's interval, as they did)."""
    m = _get(c, "metrics") or {}
    return _interval(m.get("output_interval", m.get("chattering_interval")))


def _position_interval_faulty(c: Mapping) -> str:
    m = _get(c, "metrics") or {}
    key = "output_interval_faulty" if "output_interval_faulty" in m else \
        "chattering_interval_faulty"
    return _faulty_interval(c, key)


def _per_onset(c: Mapping, key: str) -> str:
    """One value per fault onset after the start, in onset order, joined by " / "."""
    rows = _get(c, "metrics", "fault_onsets")
    if not isinstance(rows, (list, tuple)) or not rows:
        return NA
    return " / ".join(_fixed(r.get(key) if isinstance(r, Mapping) else None) for r in rows)


def _onsets_shown(ctrls: Mapping[str, Mapping]) -> str:
    for c in ctrls.values():
        rows = _get(c, "metrics", "fault_onsets")
        if isinstance(rows, (list, tuple)) and rows:
            return ", ".join(_fixed(r.get("onset_s")) for r in rows if isinstance(r, Mapping))
    return ""


def _status(c: Mapping) -> str:
    # the loop's own ending (interrupted, timeout, design_failed, ...) when it says more
    status = c.get("status", DASH)
    run_status = c.get("run_status")
    if run_status and run_status not in ("ok", status):
        status = f"{status}, {run_status}"
    return f"{status} ({_count(c.get('steps_run'))} / {_count(c.get('steps_total'))})"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _controllers(summary: Mapping) -> dict[str, Mapping]:
    ctrls = summary.get("controllers") or {}
    if not isinstance(ctrls, Mapping):
        raise InputError("summary 'controllers' must map controller names to their results")
    return {str(k): (v if isinstance(v, Mapping) else {}) for k, v in ctrls.items()}


def _median_step(c: Mapping) -> float:
    """The headline step time: median over the solver steps (metrics.step_set_timing)."""
    return _num(_get(c, "timing", "step_ms", "median"))


def _with_n(c: Mapping, *keys: str) -> str:
    """A timing statistic with the number of samples it is over, e.g. '1.234 (n=25)'."""
    v = _fixed(_get(c, *keys))
    n = _get(c, *keys[:-1], "n")
    return v if v == DASH or n is None else f"{v} (n={_count(n)})"


def _step_counts(c: Mapping) -> str:
    k = _get(c, "timing", "counts")
    if not isinstance(k, Mapping):
        return DASH
    return (f"{_count(k.get('solver_called'))} / {_count(k.get('solved'))} / "
            f"{_count(k.get('at_target'))} / {_count(k.get('failed'))} "
            f"(of {_count(k.get('timed'))})")


def _stability(c: Mapping) -> str:
    st = c.get("stability")
    if not isinstance(st, Mapping) or not st.get("verdict"):
        return DASH
    g = _num(st.get("growth_rate"))
    return f"{st['verdict']} ({g:.5f})" if math.isfinite(g) else str(st["verdict"])


def _growing_sentence(name: str, c: Mapping) -> str:
    st = c.get("stability") or {}
    rho = _num(st.get("spectral_radius"))
    rho_txt = (f"; the spectral radius of the true closed loop at its gain is {rho:.5f}"
               if math.isfinite(rho) else "")
    return (f"Unstable: the closed loop of {name} is growing, by "
            f"{_num(st.get('growth_rate')):.5f} per step over the last "
            f"{_count(st.get('window_steps'))} steps{rho_txt}.")


def _solver_steps_text(c: Mapping) -> str:
    k = _get(c, "timing", "counts") or {}
    return f"{_count(k.get('solver_called'))} of {_count(k.get('timed'))} timed steps"


def _pair(names: list[str]) -> tuple[str, str] | None:
    """The two controllers the sentences compare: hftpc vs qp-mpc, else the first two."""
    if "hftpc" in names and "qp-mpc" in names:
        return "hftpc", "qp-mpc"
    if len(names) >= 2:
        return names[0], names[1]
    return None


def _speed_sentence(ctrls: Mapping[str, Mapping], a: str, b: str) -> str:
    ta, tb = _median_step(ctrls[a]), _median_step(ctrls[b])
    if not (math.isfinite(ta) and math.isfinite(tb)) or ta <= 0 or tb <= 0:
        return f"Per-step time of {a} and {b} cannot be compared (timing missing)."
    ratio = step_time_ratio(ta, tb)
    over = (f"over the steps that called a solver ({a}: {_solver_steps_text(ctrls[a])}; "
            f"{b}: {_solver_steps_text(ctrls[b])})")
    if ta == tb:
        return (f"Per solved step, {a} and {b} are equally fast (median step time "
                f"{_fixed(ta)} ms {over}).")
    fast, slow = (a, b) if ta < tb else (b, a)
    tf, tsl = min(ta, tb), max(ta, tb)
    return (
        f"Per solved step, {fast} is faster: median controller step time {_fixed(tf)} ms "
        f"against {_fixed(tsl)} ms for {slow}, {tsl / tf:.3g} times faster "
        f"(ratio {a} / {b} = {ratio:.3g}; {over})."
    )


def _convergence_sentence(ctrls: Mapping[str, Mapping], a: str, b: str, key: str, what: str) -> str:
    ca, cb = _num(_get(ctrls[a], "metrics", key)), _num(_get(ctrls[b], "metrics", key))
    fa, fb = math.isfinite(ca), math.isfinite(cb)
    if fa and fb:
        if _fixed(ca) == _fixed(cb):
            return f"{what}: {a} and {b} converge equally fast ({_fixed(ca)} s)."
        fast, slow = (a, b) if ca < cb else (b, a)
        return (
            f"{what}: {fast} converges faster ({_fixed(min(ca, cb))} s against "
            f"{_fixed(max(ca, cb))} s for {slow})."
        )
    if fa or fb:
        ok, bad = (a, b) if fa else (b, a)
        return (
            f"{what}: {ok} converges ({_fixed(ca if fa else cb)} s); {bad} does not settle "
            "in the band."
        )
    return f"{what}: neither {a} nor {b} settles in the band."


# --------------------------------------------------------------------------- table.md


def table_rows(summary: Mapping, meta: Mapping) -> list[tuple[str, list[str]]]:
    """The rows of the comparison table: (canonical row name, one cell per controller in the
    order of ``summary["controllers"]``), the cells as table.md prints them. The one model
    of the table, for table.md, the terminal summary and `run --json`."""
    meta = meta or {}
    ctrls = _controllers(summary)
    names = list(ctrls)

    def per(fn: Any) -> list[str]:
        return [fn(ctrls[n]) for n in names]

    rows: list[tuple[str, list[str]]] = [
        (TABLE_ROWS[0], per(_position_interval)),
        (TRACKING_ROWS[0], per(lambda c: _interval(_get(c, "metrics", "chattering_interval")))),
        (TABLE_ROWS[1], per(lambda c: _fixed(_get(c, "metrics", "convergence_time_s")))),
        (TABLE_ROWS[2], per(_position_interval_faulty)),
        (TRACKING_ROWS[1], per(_faulty_interval)),
        (TABLE_ROWS[3], per(_faulty_convergence)),
        (TRACKING_ROWS[2], per(lambda c: _per_onset(c, "peak_abs_error"))),
        (TRACKING_ROWS[3], per(lambda c: _per_onset(c, "recovery_s"))),
        (TRACKING_ROWS[4], per(lambda c: _per_onset(c, "recovery_tight_s"))),
        (TABLE_ROWS[4], per(lambda c: _interval(_get(c, "metrics", "error_range")))),
        (TIMING_ROWS[0], per(lambda c: _with_n(c, "timing", "solve_ms", "median"))),
        (TIMING_ROWS[1], per(lambda c: _with_n(c, "timing", "solve_ms", "p99"))),
        (TIMING_ROWS[2], per(lambda c: _with_n(c, "timing", "step_ms", "median"))),
        (TIMING_ROWS[3], per(lambda c: _with_n(c, "timing", "step_ms", "p99"))),
        (ALL_STEPS_ROW, per(lambda c: _with_n(c, "timing", "step_ms_all_steps", "median"))),
        (COUNTS_ROW, per(_step_counts)),
        (TIMING_ROWS[4], per(lambda c: _count(_get(c, "timing", "deadline_misses")))),
        (TIMING_ROWS[5], per(lambda c: _count_if_ran(c, "failed_steps"))),
        (TIMING_ROWS[6], per(lambda c: _count_if_ran(c, "uncertified_steps"))),
        (TIMING_ROWS[7], per(lambda c: _general(_get(c, "metrics", "iae")))),
        (TIMING_ROWS[8], per(lambda c: _general(_get(c, "metrics", "chattering_index")))),
        (TIMING_ROWS[9], per(lambda c: _general(_get(c, "metrics", "max_violation")))),
        (TIMING_ROWS[10], per(lambda c: _fixed(_get(c, "metrics", "detection_delay_s")))),
        (TIMING_ROWS[11], per(lambda c: _fixed(_get(c, "metrics", "false_alarm_time_s")))),
        (TIMING_ROWS[12], per(lambda c: _general(_get(c, "metrics", "fault_estimation_rms")))),
        (STABILITY_ROW, per(_stability)),
        (RHO_ROW, per(lambda c: _general(_get(c, "stability", "spectral_radius"), 6))),
    ]
    if "hftpc" in ctrls and "qp-mpc" in ctrls:
        th, tq = _median_step(ctrls["hftpc"]), _median_step(ctrls["qp-mpc"])
        r = step_time_ratio(th, tq)
        ratio = DASH if r is None else f"{r:.3g}"
        rows.append(
            (
                RATIO_ROW,
                [
                    ratio if n == "hftpc" else ("1 (reference)" if n == "qp-mpc" else "")
                    for n in names
                ],
            )
        )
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
    ctrls = _controllers(summary)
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
    steps = meta.get("setpoint_steps")
    if isinstance(steps, (list, tuple)):
        lead = _general(meta.get("anticipation_s"))
        lines.append(
            f"Set-point steps of the reference's specification: {len(steps)}"
            + (f" (a phase ending at one is judged up to {lead} s before it)" if steps else "")
            + "."
        )
    lines.append("")

    # band
    bands = [(n, _num(_get(ctrls[n], "metrics", "band"))) for n in names]
    shown = {_general(b) for _, b in bands}
    if len(shown) == 1 and bands:
        lines.append(f"Convergence band ε = {_general(bands[0][1])} {unit}.")
    elif bands:
        lines.append(
            "Convergence band ε: " + ", ".join(f"{n} {_general(b)} {unit}" for n, b in bands) + "."
        )
    ba, br = meta.get("band_abs"), meta.get("band_rel")
    if ba is not None or br is not None:
        lines.append(f"(ε_abs = {_general(ba)} {unit}, ε_rel = {_general(br)} of the amplitude.)")
    lines.append("")

    # plain sentences, whichever way they go
    lines.append("## Findings")
    lines.append("")
    pair = _pair(names)
    if pair is None:
        lines.append("Only one controller ran; there is nothing to compare.")
    else:
        a, b = pair
        lines.append(_speed_sentence(ctrls, a, b))
        lines.append("")
        lines.append(_convergence_sentence(ctrls, a, b, "convergence_time_s", "Initial phase"))
        if _has_fault_phases(ctrls[a]) or _has_fault_phases(ctrls[b]):
            lines.append("")
            lines.append(
                _convergence_sentence(
                    ctrls, a, b, "convergence_time_faulty_s", "After the faults (worst phase)"
                )
            )
    for n in names:
        if _get(ctrls[n], "stability", "verdict") == "growing":
            lines.append("")
            lines.append(_growing_sentence(n, ctrls[n]))
    bad = [n for n in names if ctrls[n].get("status") not in ("ok", "growing", None)]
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
    for key in _DEFINITION_KEYS:
        lines.append(f"- **{key}**: {_DEFINITIONS[key]}")
    lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------- files


def _read_json(path: Path, *, required: bool) -> Any:
    if not path.exists():
        if required:
            raise InputError(f"{path.name} not found in the run directory", file=str(path.parent))
        return None
    from hftpc_bench.storage.run_dir import read_json

    return read_json(path)


# --------------------------------------------------------------------------- HTML

#: the files of a run directory the page links to (relative links, beside report.html)
DATA_FILES = ("steps.parquet", "summary.json", "table.md", "manifest.json")
_FIGURE_ORDER = ("outputs", "inputs", "errors", "mode", "faults", "timing")


def _templates():
    """The jinja2 environment of hftpc_bench/templates (autoescaped: every value is text)."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    return Environment(loader=FileSystemLoader(Path(__file__).resolve().parents[1] / "templates"),
                       autoescape=select_autoescape(("html",)), keep_trailing_newline=True)


def page_css() -> str:
    """The one style sheet of the run report and the index page."""
    css = Path(__file__).resolve().parents[1] / "templates" / "style.css"
    return css.read_text(encoding="utf-8")


def render_page(template: str, **context: Any) -> str:
    """A page from hftpc_bench/templates/<template>, with the shared style."""
    return _templates().get_template(template).render(css=page_css(), **context)


def markdown_to_html(md: str) -> str:
    """CommonMark with pipe tables (markdown-it-py); raw HTML in the text is escaped."""
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False}).enable("table").render(md)


def _table_section(table_md: str) -> str:
    """table.md as HTML without its own title (the page has one h1)."""
    lines = table_md.splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return markdown_to_html("\n".join(lines))


def _status_rows(summary: Mapping) -> list[dict]:
    rows = []
    for name, c in _controllers(summary).items():
        counts = c.get("status_counts") or {}
        text = ", ".join(f"{k}: {_count(v)}" for k, v in counts.items()) if counts else DASH
        rows.append({"name": name, "status": str(c.get("status", DASH)),
                     "steps": f"{_count(c.get('steps_run'))} / {_count(c.get('steps_total'))}",
                     "counts": text, "message": str(c.get("message") or "")})
    return rows


def render_html(run_dir: Path | str) -> Path:
    """Write ``report.html``: one self-contained page (inline CSS, PNGs as data URIs) from
    templates/report.html, linking to the run's data files beside it.

    Reads manifest.json, summary.json, table.md and figures/*.png; a missing manifest, table
    or figure is stated on the page rather than failing the report.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("run directory not found", file=str(run_dir))
    summary = _read_json(run_dir / "summary.json", required=True)
    if not isinstance(summary, Mapping):
        raise InputError("summary.json must hold a JSON object", file=str(run_dir / "summary.json"))
    manifest = _read_json(run_dir / "manifest.json", required=False)
    table_path = run_dir / "table.md"
    table_md = table_path.read_text(encoding="utf-8") if table_path.exists() else None

    title = str(summary.get("scenario") or _get(summary, "meta", "scenario") or run_dir.name)
    pngs = sorted((run_dir / "figures").glob("*.png")) if (run_dir / "figures").is_dir() else []
    pngs.sort(key=lambda p: (_FIGURE_ORDER.index(p.stem) if p.stem in _FIGURE_ORDER
                             else len(_FIGURE_ORDER), p.name))
    figures = [{"stem": p.stem, "name": p.name,
                "b64": base64.b64encode(p.read_bytes()).decode("ascii")} for p in pngs]
    page = render_page(
        "report.html", title=f"hftpc-bench report: {title}", scenario=title,
        seed=summary.get("seed"), status=summary.get("status", DASH),
        started=(manifest or {}).get("started") if isinstance(manifest, Mapping) else None,
        data_files=[{"name": f, "href": f, "present": (run_dir / f).exists()}
                    for f in DATA_FILES],
        table_html=_table_section(table_md) if table_md is not None else None,
        controllers=_status_rows(summary), figures=figures,
        manifest_json=(json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=False)
                       if manifest is not None else None))
    return write_atomic(run_dir / "report.html", page)


# --------------------------------------------------------------------------- rebuild


def _plot_meta(summary: Mapping, meta: Mapping) -> dict:
    """meta for the figures: controller order and the band from the summary, if not given."""
    pm = dict(meta)
    ctrls = _controllers(summary)
    pm.setdefault("controllers", list(ctrls))
    if "band" not in pm:
        bands = [_num(_get(c, "metrics", "band")) for c in ctrls.values()]
        bands = [b for b in bands if math.isfinite(b)]
        if bands:
            pm["band"] = max(bands)
    pm.setdefault("scenario", summary.get("scenario"))
    return pm


def write_report(
    run_dir: Path | str, summary: Mapping, df: Any = None, *, plots: bool = True
) -> dict[str, Any]:
    """Write table.md, figures/ (when `plots` and a steps DataFrame are given) and report.html.

    The one code path for a fresh run and for `rebuild`, so both write the same table.
    The meta used is ``summary["meta"]``.
    """
    run_dir = Path(run_dir)
    meta = summary.get("meta") or {}
    table_path = write_atomic(run_dir / "table.md", table_markdown(summary, meta))
    figures: list[Path] = []
    from hftpc_bench.storage.run_dir import refuse_symlink

    for name in ("figures", "table.md", "report.html"):
        refuse_symlink(run_dir / name)
    if plots and df is not None:
        from hftpc_bench.reporting.plots import make_all

        figures = make_all(df, _plot_meta(summary, meta), run_dir / "figures")
    report = render_html(run_dir)
    return {"table": table_path, "figures": figures, "report": report}


def rebuild(run_dir: Path | str, *, plots: bool = True) -> dict[str, Any]:
    """Regenerate table.md, figures and report.html from what the run directory stores."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("run directory not found", file=str(run_dir))
    from hftpc_bench.storage.run_dir import writer_state

    state, pid = writer_state(run_dir)
    if state == "running":
        raise InputError(f"the run is still being written (pid {pid}); wait for it",
                         file=str(run_dir))
    if state == "crashed" and not (run_dir / "summary.json").exists():
        from hftpc_bench.errors import RunFailedError

        raise RunFailedError(f"{run_dir}: the run did not complete: its writer (pid {pid}) "
                             "stopped without finishing (killed or crashed); the steps "
                             "computed up to the last flush are in steps.partial/")
    summary = _read_json(run_dir / "summary.json", required=True)
    if not isinstance(summary, Mapping):
        raise InputError("summary.json must hold a JSON object", file=str(run_dir / "summary.json"))
    df = None
    if plots:
        steps = run_dir / "steps.parquet"
        if not steps.exists():
            raise InputError(
                "steps.parquet not found, so the figures cannot be redrawn (rebuild without "
                "plots to regenerate only the table and the page)",
                file=str(run_dir),
            )
        from hftpc_bench.storage.run_dir import read_parquet

        df = read_parquet(steps)
    return write_report(run_dir, summary, df, plots=plots)

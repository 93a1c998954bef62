"""What the gate reports: the verdict of a run (`RegressReport`), its deterministic and timing
tables and the verdict line CI logs show.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hftpc_bench.studies.regress import timing_gate as tg
from hftpc_bench.studies.regress.benchmark_set import (
    CONTROLLERS,
    PAIR_LABEL,
    REPEAT_BUDGET_S,
)
from hftpc_bench.studies.regress.deterministic import (
    CROSS_ENVIRONMENT,
    DETERMINISTIC_ITERATIONS,
    Check,
    fmt_counts,
    fmt_number,
    headline_metrics,
)
from hftpc_bench.studies.regress.measure import CALIB_DESCRIPTION, STEP_CPU_SHARE
from hftpc_bench.studies.regress.timing import TimingCheck, base_signal


@dataclass
class RegressReport:
    """What the gate checked and found; `exit_code` is the CLI's (0 ok, 1 regression)."""

    baseline_path: Path
    updated: bool
    settings: dict
    checks: list[Check] = field(default_factory=list)
    timing: list[TimingCheck] = field(default_factory=list)
    integrity: list[str] = field(default_factory=list)  # baseline edited outside --update
    warnings: list[str] = field(default_factory=list)
    calibration_ms: float = float("nan")
    baseline_calibration_ms: float | None = None
    current: dict = field(default_factory=dict)  # the run as a baseline document
    elapsed_s: float = 0.0
    passes_run: int = 1
    #: how the environment differs from the baseline's, when it does: the trajectories and
    #: metrics were then compared within deterministic.CROSS_ENVIRONMENT, not STRICT
    widened_by: list[str] = field(default_factory=list)
    #: the CPU model of the baseline's timings when it is not this machine's: normalized
    #: timings do not carry across CPU models (AMD vs Intel moved qp-mpc by -25 %..+58 %),
    #: so the timing verdict is then reported and never fails the gate
    timing_other_cpu: str | None = None
    #: the reference the timing was judged against in this job (A/B), e.g. a commit; None:
    #: no A/B timing (then `reference_note` says why and the baseline's timings were used)
    reference: str | None = None
    reference_note: str = ""
    #: how the reference's pyproject.toml dependencies differ from the current code's
    dependency_changes: list[str] = field(default_factory=list)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed and not c.warn_only]

    @property
    def timing_slower(self) -> list[TimingCheck]:
        """Confirmed slowdowns: slower in two judged passes."""
        return [t for t in self.timing if t.verdict == "slower" and t.subject in CONTROLLERS]

    @property
    def timing_unjudged(self) -> list[tuple[str, str]]:
        """(scenario, controller) pairs with a signal flagged once and never judged again,
        or with no signal judged at all (busy in every pass). A busy wall-time `solve`
        beside a judged `step` (which includes the solve) leaves the pair judged."""
        by: dict[tuple[str, str], list[str]] = {}
        for t in self.timing:
            if t.subject in CONTROLLERS:
                by.setdefault((t.scenario, t.subject), []).append(t.verdict)
        judged = {"same", "slower", "faster"}
        return [pair for pair, finals in by.items() if "unconfirmed" in finals
                or ("busy" in finals and not judged & set(finals))]

    @property
    def regressed(self) -> bool:
        return (bool(self.failures) or bool(self.integrity)
                or (self.timing_gates and bool(self.timing_slower)))

    @property
    def timing_gates(self) -> bool:
        """Whether a confirmed slowdown fails the gate: asked for, and judged against the
        reference in this job (A/B) or against baseline timings from this CPU model."""
        asked = bool(self.settings.get("fail_on_timing", False))
        return asked and (self.reference is not None or not self.timing_other_cpu)

    @property
    def exit_code(self) -> int:
        return 1 if self.regressed else 0

    def slower_summary(self) -> str:
        """Which controller is slower on which scenarios, and where (in the solver or not)."""
        by: dict[tuple[str, str], list[str]] = {}
        sigs: dict[tuple[str, str], set[str]] = {}
        for t in self.timing_slower:
            sigs.setdefault((t.scenario, t.subject), set()).add(t.signal)
        solve = {(t.scenario, t.subject): t.verdict for t in self.timing if t.signal == "solve"}
        for (name, ctrl), ss in sigs.items():
            if "solve" in ss:
                where = "in the solver call"
            elif solve.get((name, ctrl)) in ("same", "faster"):
                where = "outside the solver call"
            else:  # the solver's own time was not judged (busy, n/a): no attribution
                where = "whole step; the solver call not judged"
            by.setdefault((ctrl, where), []).append(name)
        return "; ".join(f"{ctrl} on {', '.join(names)} ({where})"
                         for (ctrl, where), names in by.items())

    def verdict_line(self) -> str:
        if self.updated:
            return f"baseline written to {self.baseline_path}"
        if self.integrity:
            det = f"baseline integrity: {len(self.integrity)} problem(s); "
        else:
            det = ""
        widened = f"; {self.widened_note()}" if self.widened_by else ""
        det += (f"deterministic: {len(self.failures)} regression(s) in {len(self.checks)} checks"
                f"{widened}" if self.failures
                else f"deterministic: ok ({len(self.checks)} checks{widened})")
        slow = self.timing_slower
        unj = self.timing_unjudged
        unj_txt = (f"; {len(unj)} pair(s) not judged (busy machine in every pass, or flagged "
                   f"once and not re-judged): "
                   + ", ".join(f"{c} on {n}" for n, c in unj)) if unj else ""
        passes = f" [{self.passes_run} pass(es)]"
        if self.reference is not None:
            deps = ("; the reference's dependencies differ (pyproject.toml), both ran in this "
                    "venv") if self.dependency_changes else ""
            head = f"timing (A/B in this job against reference {self.reference}{deps})"
        elif self.timing_other_cpu:
            head = (f"timing NOT judged ({self.reference_note}; the baseline's timings are "
                    f"from another CPU, {self.timing_other_cpu})")
        else:
            head = (f"timing not judged against a reference ({self.reference_note}); "
                    "against the baseline's timings (same CPU model)")
        if not slow:
            verdict = ("reported only: no confirmed slowdown" if self.timing_other_cpu
                       and self.reference is None else "ok (no confirmed slowdown)")
            tim = f"{head}: {verdict}" + unj_txt + passes
        else:
            if self.timing_gates:
                tail = "failing: --fail-on-timing"
            elif self.timing_other_cpu and self.reference is None:
                tail = "not failing: baseline timings from another CPU"
            else:
                tail = "not failing: pass --fail-on-timing"
            npairs = len({(t.scenario, t.subject) for t in slow})
            tim = (f"{head}: {npairs} pair(s) confirmed slower ({tail}): "
                   f"{self.slower_summary()}"
                   + unj_txt + passes)
        return f"{det}; {tim}"

    def widened_note(self) -> str:
        """Which differences of the environment widened the tolerances (names only)."""
        names = ", ".join(dict.fromkeys(d.split(" ", 1)[0] for d in self.widened_by))
        return f"tolerance widened: environment differs ({names})"

    def render(self, verbose: bool = False) -> str:
        """The plain-text tables CI logs show (`verbose`: with the gates' full definitions)."""
        return render_report(self, verbose=verbose)


def _fmt_threshold(sig: Mapping | None) -> str:
    thr = None if sig is None else sig.get("threshold")
    return "—" if thr is None else f"+{float(thr):.0%}"


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return out


def render_report(rep: RegressReport, verbose: bool = False) -> str:
    """The report: the two tables and the verdict; `verbose` adds the gates' definitions
    (also in docs/regress.md)."""
    s = rep.settings
    lines = [f"hftpc-bench regress: baseline {rep.baseline_path}"
             + (" (written now)" if rep.updated else "")
             + f"; calibration median {rep.calibration_ms:.4g} ms this run"
             + ("" if rep.baseline_calibration_ms is None
                else f", baseline {rep.baseline_calibration_ms:.4g} ms")]
    if not verbose:
        lines.append("definitions of the gates: --verbose, or docs/regress.md")
        return render_tables(rep, lines)
    steps = ", ".join(f"{k}={v}" for k, v in s["steps"].items())
    lines.append(f"benchmark set: {len(s['steps'])} scenario(s) x {len(CONTROLLERS)} controllers "
                 f"({', '.join(CONTROLLERS)}), seed {s['seed']}, repeats {s['repeats']}, "
                 f"BLAS threads {s.get('blas_threads', '?')}; "
                 f"steps: {steps}")
    tol = s["tolerances"]
    traj_rtol, metric_rtol = tol["trajectory_rtol"], tol["metric_rtol"]
    widened = ""
    if rep.widened_by:
        traj_rtol = CROSS_ENVIRONMENT.trajectory_rtol
        metric_rtol = CROSS_ENVIRONMENT.metric_rtol
        widened = (f"; {rep.widened_note()}: rtol {traj_rtol:g} / {metric_rtol:g} instead of "
                   f"{tol['trajectory_rtol']:g} / {tol['metric_rtol']:g} ("
                   + "; ".join(rep.widened_by[:4]) + ")")
    lines.append(f"deterministic gates: statuses, status counts, certified/uncertified/failed "
                 f"counts exact; trajectories max|a-b| <= atol + rtol*max|baseline| per x and u "
                 f"(rtol {traj_rtol:g}, atol {tol['trajectory_atol']:g}); metrics "
                 f"{', '.join(headline_metrics())} within rtol {metric_rtol:g}, "
                 f"atol {tol['metric_atol']:g}; iterations exact for "
                 f"{', '.join(sorted(DETERMINISTIC_ITERATIONS))} when the environment matches"
                 + widened)
    t = s["timing"]
    ab = t.get("ab")
    if rep.reference is not None and isinstance(ab, dict):
        lines.append(f"timing gate, A/B in this job: the reference ({ab['how']}) and the "
                     f"current code, each in a fresh worker process (the reference imported "
                     f"from its checkout, both in this venv, one BLAS thread); per pair "
                     f"{ab['order']}; repeats per side {ab['repeats']}; statistic "
                     f"{ab['statistic']}; flagged beyond +{ab['threshold']:.0%} with "
                     f"Mann-Whitney U p < {t['alpha']:g}; a flag is re-measured in two new "
                     f"processes and fails only when confirmed (up to "
                     f"{t.get('max_passes', '?')} passes); a side with unpreempted samples "
                     f"for < {t['min_cpu_share']:.0%} of a pair's steps is busy; fails the "
                     "gate only with --fail-on-timing"
                     + (" (on)" if s.get("fail_on_timing") else " (off)"))
        return render_tables(rep, lines)
    base_cal = ("" if rep.baseline_calibration_ms is None
                else f", baseline {rep.baseline_calibration_ms:.4g} ms")
    lines.append(f"timing gate: per-step time of the whole step and of the solver call, over "
                 f"the solver steps (fastest of up to {s['repeats']} repeats; extra "
                 f"repeats of a pair within {s.get('repeat_budget_s', REPEAT_BUDGET_S):g} s) / "
                 f"calibration "
                 f"median ({CALIB_DESCRIPTION}): {rep.calibration_ms:.4g} ms this run{base_cal}; "
                 f"flagged when the normalized time moves beyond the pair's threshold (median of "
                 f"per-step ratios; threshold = max({t['threshold']:.0%}, "
                 f"{t.get('noise_factor', tg.NOISE_FACTOR):g} x the largest change between the "
                 f"baseline's {t.get('noise_passes', '?')} unchanged passes)) and Mann-Whitney "
                 f"U p < {t['alpha']:g}; a flag is re-measured in a fresh process and fails "
                 f"only when confirmed (up to {t.get('max_passes', '?')} passes); a step's time "
                 f"counts only if the step had the CPU >= {STEP_CPU_SHARE:.0%} of its wall "
                 f"time, and a pass with such samples for < {t['min_cpu_share']:.0%} of a "
                 f"pair's steps is busy (re-measured, not judged); fails the gate only with "
                 f"--fail-on-timing"
                 + (" (on)" if s.get("fail_on_timing") else " (off)"))
    return render_tables(rep, lines)


def render_tables(rep: RegressReport, lines: list[str]) -> str:
    """The deterministic and timing tables (or, after --update, the recorded baseline), the
    warnings and the verdict line, after the header `lines`."""
    if rep.updated:
        lines.append("")
        rows = []
        for name, sdoc in rep.current.get("scenarios", {}).items():
            for ctrl, e in sdoc["controllers"].items():
                med = (e["timing"].get("step_ms") or {}).get("median")
                smed = ((e["timing"].get("solve") or {}).get("ms") or {}).get("median")
                rows.append([name, ctrl, f"{e['run_status']} ({e['steps_run']} steps)",
                             fmt_counts(e["status_counts"]),
                             "—" if med is None else f"{med:.3g}",
                             "—" if smed is None else f"{smed:.3g}",
                             *(_fmt_threshold(base_signal(e["timing"], sig))
                               for sig in tg.SIGNALS)])
        lines += _table(["scenario", "controller", "run", "statuses",
                         "step ms (median, solver steps)", "solve ms (median)",
                         "step: detects >", "solve: detects >"], rows)
        lines.append("detects >: the smallest slowdown the timing gate flags for that pair "
                     "(its threshold, from the spread of the unchanged passes recorded now)")
    else:
        lines.append("")
        lines.append("Deterministic gates")
        rows = []
        pairs: dict[tuple[str, str], list[Check]] = {}
        for c in rep.checks:
            pairs.setdefault((c.scenario, c.controller), []).append(c)
        for (name, ctrl), cs in pairs.items():
            by = {c.check: c for c in cs}
            bad = [c for c in cs if not c.passed and not c.warn_only]
            warn = [c for c in cs if not c.passed and c.warn_only]
            metrics_ok = all(by[m].passed for m in headline_metrics() if m in by)
            counts_ok = all(by[k].passed for k in ("status counts", "certified steps",
                                                   "uncertified steps", "failed steps"))
            rows.append([name, ctrl, by["run status"].current,
                         "same" if counts_ok else "CHANGED",
                         ("n/a" if by["iterations"].current == "not reported" else "same")
                         if by["iterations"].passed else
                         ("differs (not gated)" if by["iterations"].warn_only else "CHANGED"),
                         by["x trajectory"].current, by["u trajectory"].current,
                         "same" if metrics_ok else "CHANGED",
                         "REGRESSION" if bad else ("ok (warnings)" if warn else "ok")])
        lines += _table(["scenario", "controller", "run", "counts", "iterations", "x", "u",
                         "metrics", "verdict"], rows)
        moved = [c for c in rep.checks if not c.passed]
        if moved:
            lines.append("")
            lines.append("What moved")
            for c in moved:
                tag = "warning" if c.warn_only else "REGRESSION"
                more = f" ({c.detail})" if c.detail else ""
                lines.append(f"  [{tag}] {c.scenario} / {c.controller} / {c.check}: "
                             f"{c.baseline} -> {c.current}{more}")
        lines.append("")
        if rep.integrity:
            lines.append("")
            lines += [f"  [REGRESSION] baseline integrity: {p}" for p in rep.integrity]
        lines.append("")
        if rep.reference is not None:
            lines.append(f"Timing, A/B in this job: the reference {rep.reference} and the "
                         "current code, each in its own fresh process, interleaved per pair "
                         "(signal: step = the whole controller step, CPU time; solve = the "
                         "solver call inside it, wall time; reference/now: median over the "
                         "solver steps of each step's fastest repeat, both / the same "
                         "calibration median; change and per pass: now / reference - 1, the "
                         "ratio of the medians, the gate's statistic; detects >: the threshold "
                         f"on it; {PAIR_LABEL}: the ratio of their step times, now against the "
                         "reference's, reported only)")
        else:
            lines.append("Timing (signal: step = the whole controller step, solve = the solver "
                         "call inside it; baseline/now: normalized median time over the solver "
                         "steps, now = first pass; change: now / baseline - 1 (ratio of the "
                         "medians); paired: the gate's statistic, the median of per-step "
                         "ratios, per pass; detects >: the pair's threshold on it, the "
                         f"smallest slowdown flagged; {PAIR_LABEL}: ratio of step times in the "
                         "same run, reported only)")
        trows = []
        for t_ in rep.timing:
            paired = " / ".join("—" if c is None else f"{c:+.1%}" for c in t_.changes) or (
                "—" if t_.change is None else f"{t_.change:+.1%}")
            ratio = (t_.current / t_.baseline - 1.0
                     if t_.current is not None and t_.baseline not in (None, 0) else None)
            trows.append([t_.scenario, t_.subject, t_.signal, fmt_number(t_.baseline),
                          fmt_number(t_.current), "—" if ratio is None else f"{ratio:+.1%}", paired,
                          "—" if t_.p_value is None else f"{t_.p_value:.2g}",
                          "—" if t_.threshold is None else f"+{t_.threshold:.0%}",
                          ", ".join(t_.passes) or "—", t_.verdict, t_.note])
        ab = rep.reference is not None
        lines += _table(["scenario", "subject", "signal", "reference" if ab else "baseline",
                         "now", "change", "per pass" if ab else "paired", "p (MWU)",
                         "detects >", "passes", "verdict", "note"], trows)
    if rep.warnings:
        lines.append("")
        lines += [f"warning: {w}" for w in rep.warnings]
    lines.append("")
    lines.append(f"{rep.verdict_line()} [{rep.elapsed_s:.1f} s]")
    return "\n".join(lines)

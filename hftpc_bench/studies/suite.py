"""`suite`: every controller on every problem of a test set, and a qpbenchmark-style report.

A task is one (problem, controller) closed loop, run from plain data (the problem's YAML
text) by `suite_task` in the sweep's executors (local processes or dask). Its outcome is a
success when its closed loop succeeded (evaluation/success.py: completed, converged into
the band, no violation, no failed and no uncertified step) and every known answer of the
problem for that controller passes. Otherwise the reasons are listed.

Report (docs/benchmark-sets.md), scored by qpbenchmark's rules (suite_scores.py): per
controller the success rate and the shifted geometric means (shift 10) of the per-step time
and closed-loop cost ratios to the best on each problem, all over every problem of the set
(a failure or a task not run at the budget), with n beside each and a warning below 10;
Dolan-More performance profiles with the same denominator; the failures with their reasons;
each known answer pass/fail.

Closed-loop cost: sum_k x_k' Q0 x_k + u_k' R0 u_k over the run (regulation problems, zero
reference), else the integral of the squared tracking error (metrics `ise`).
"""

from __future__ import annotations

import math
import os
import time
import traceback
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hftpc_bench.errors import InputError, RunFailedError
from hftpc_bench.evaluation.metrics import json_safe
from hftpc_bench.evaluation.success import VIOLATION_TOL, bound_scale, failure_reasons
from hftpc_bench.spec.testsets import TestSet
from hftpc_bench.studies import suite_scores as scores


def _known_values(sc, log, summary: dict) -> dict[str, Any]:
    """The measurable quantities known answers refer to (None where they do not apply), from
    the step log of the run."""
    out: dict[str, Any] = dict.fromkeys(("gamma0", "F0", "norm_F0", "radius_F0"))
    recorded = len(log.k) > 0
    if recorded:
        g = log.gamma[0]
        out["gamma0"] = None if g is None or not math.isfinite(float(g)) else float(g)
        gain = log.gain[0]
        if gain is not None:
            F = np.asarray(gain, float).reshape(sc.model.m, -1)
            out["F0"] = F.ravel().tolist()
            out["norm_F0"] = float(np.linalg.norm(F, 2))
            pl = sc.plant
            if pl.kind == "linear" and len(pl.modes) == 1 and F.shape[1] == sc.model.n and (
                    pl.parameter is None or pl.parameter.draw == "fixed"):
                A, B = np.asarray(pl.modes[0].A), np.asarray(pl.modes[0].B)
                if pl.parameter is not None:
                    A = A + pl.parameter.value * pl.parameter.A_coeff
                    B = B + pl.parameter.value * pl.parameter.B_coeff
                out["radius_F0"] = float(np.abs(np.linalg.eigvals(A + B @ F)).max())
    met = summary.get("metrics") or {}
    out["settling_time"] = met.get("convergence_time_s")
    out["max_abs_u"] = float(np.abs(np.asarray(log.u, float)).max()) if recorded else None
    return out


def _closed_loop_cost(sc, log) -> tuple[float, str]:
    """sum x'Q0x + u'R0u over the recorded steps of a regulation problem (the literature's
    cost); ISE where the reference is not zero."""
    regulation = all(r.kind == "constant" and r.value == 0.0 for r in sc.references)
    if not regulation or not len(log.k):
        return float("nan"), "ise"
    X, U = np.asarray(log.x, float), np.asarray(log.u, float)
    Q, R = np.asarray(sc.model.Q0), np.asarray(sc.model.R0)
    return float(np.einsum("ki,ij,kj->", X, Q, X) + np.einsum("ki,ij,kj->", U, R, U)), "xQx+uRu"


def _reasons(summary: dict, sc) -> list[str]:
    return failure_reasons(summary, bound_scale(sc))


MEMORY_LIMIT_GB = 4.0  # address space per worker process (HFTPC_SUITE_MEMORY_GB overrides)


def _limit_memory() -> None:
    """Cap the worker's address space: a task whose memory runs away (measured: hftpc on a
    random problem with a state delay grew by ~0.4 GB per step) then fails with MemoryError
    (a result) instead of drawing the machine's OOM killer onto other processes."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not on POSIX
        return
    gb = float(os.environ.get("HFTPC_SUITE_MEMORY_GB", MEMORY_LIMIT_GB))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    want = int(gb * 2**30)
    if hard != resource.RLIM_INFINITY:
        want = min(want, hard)
    if soft == resource.RLIM_INFINITY or soft > want:
        resource.setrlimit(resource.RLIMIT_AS, (want, hard))


def suite_task(spec: dict) -> dict:
    """One (problem, controller) closed loop from plain data; never raises (errors are rows)."""
    from hftpc_bench.studies.sweep.worker import pin_threads

    pin_threads()
    _limit_memory()
    t0, c0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"task_id": spec["task_id"], "problem": spec["problem"],
                           "controller": spec["controller"]}
    try:
        from hftpc_bench.loop.closed_loop import simulate_controller
        from hftpc_bench.spec.scenario import scenario_from_doc
        from hftpc_bench.spec.yaml_source import SourceDoc
        from hftpc_bench.studies.run import scenario_meta, summarize_run

        sc = scenario_from_doc(SourceDoc(spec["text"], spec["file"]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = simulate_controller(sc, spec["controller"], max_wall_s=spec.get("max_wall_s"))
            summary = summarize_run(sc, run, scenario_meta(sc, [spec["controller"]]), sc.steps)
        why = _reasons(summary, sc)
        cost, cost_kind = _closed_loop_cost(sc, run.log)
        if cost_kind == "ise":
            cost = (summary.get("metrics") or {}).get("ise")
        timing = summary.get("timing") or {}
        row.update({
            "run_status": summary.get("run_status"), "success": not why,
            "reasons": "; ".join(why), "steps_run": int(summary.get("steps_run") or 0),
            "steps_total": sc.steps, "Ts_ms": 1000.0 * float(sc.Ts),
            "step_ms_median": (timing.get("step_ms") or {}).get("median"),
            "solve_ms_median": (timing.get("solve_ms") or {}).get("median"),
            "cost": None if cost is None or not math.isfinite(float(cost)) else float(cost),
            "cost_kind": cost_kind,
            "failed_steps": int(summary.get("failed_steps") or 0),
            "uncertified_steps": int(summary.get("uncertified_steps") or 0),
            "settling_time_s": (summary.get("metrics") or {}).get("convergence_time_s"),
            "known_values": _known_values(sc, run.log, summary),
            "error": ""})
    except Exception as exc:  # noqa: BLE001 - a failing task is a result
        row.update({"run_status": "error", "success": False,
                    "reasons": f"error: {type(exc).__name__}: {exc}",
                    "error": "".join(traceback.format_exception(exc)[-4:]),
                    "known_values": {}})
    row["task_wall_s"] = time.perf_counter() - t0
    row["task_cpu_s"] = time.process_time() - c0  # what the task cost a free core
    return row


def _executor(workers: int, scheduler: str | None):
    """The sweep's executors, running `suite_task` instead of the sweep's task."""
    from hftpc_bench.studies.sweep.executors import DaskExecutor, LocalExecutor

    if scheduler is not None:
        return DaskExecutor(scheduler, workers, suite_task, "hftpc-suite")
    return LocalExecutor(workers, suite_task)


@dataclass
class SuiteOutcome:
    out_dir: Path
    report: dict
    wall_s: float
    executor: str


def _specs(ts: TestSet, controllers: list[str] | None, max_wall_s: float | None) -> list[dict]:
    specs = []
    for p in ts.problems:
        for c in (controllers or p.controllers):
            specs.append({"task_id": f"{p.id}--{c}", "problem": p.id, "controller": c,
                          "text": p.text, "file": p.file, "max_wall_s": max_wall_s})
    return specs


def _error_row(s: dict, reason: str) -> dict:
    return {"task_id": s["task_id"], "problem": s["problem"], "controller": s["controller"],
            "run_status": "error", "success": False, "known_values": {}, "reasons": reason}


def _drive(specs: list[dict], workers: int, scheduler: str | None, stop, rows: list[dict],
           bar) -> tuple[str, int]:
    """Run the tasks; a worker process that dies (a crash in a native solver) breaks the
    pool: the tasks it had in flight are run again one at a time in a fresh pool at the end,
    so the one that crashes is named and the others still get their result."""
    from concurrent.futures.process import BrokenProcessPool

    pending: deque = deque(specs)
    suspects: list[dict] = []
    solo = False
    crashed = 0
    desc = ""
    while (pending or (suspects and not solo)) and not stop.stopped:
        if not pending:  # second pass: the suspects, one at a time
            pending, suspects, solo = deque(suspects), [], True
        ex = _executor(1 if solo else workers, scheduler)
        desc = desc or ex.description
        inflight: dict = {}
        window = 1 if solo else 2 * ex.capacity
        broken = False
        try:
            while (pending or inflight) and not stop.stopped and not broken:
                while pending and len(inflight) < window:
                    s = pending.popleft()
                    try:
                        inflight[ex.submit(s)] = s
                    except BrokenProcessPool:
                        pending.appendleft(s)
                        broken = True
                        break
                for fut in ex.wait(list(inflight), timeout=0.25):
                    s = inflight.pop(fut)
                    try:
                        rows.append(ex.result(fut))
                    except BrokenProcessPool:
                        broken = True
                        if solo:
                            crashed += 1
                            rows.append(_error_row(s, "the worker process died running this "
                                                      "task (a native solver's abort, e.g. an "
                                                      "allocation beyond the memory cap)"))
                        else:
                            suspects.append(s)
                        continue
                    except Exception as exc:  # noqa: BLE001 - a failing worker is a result
                        rows.append(_error_row(s, f"worker: {type(exc).__name__}: {exc}"))
                    if bar:
                        bar.advance(1)
            if broken:
                suspects.extend(inflight.values())
                inflight.clear()
            if stop.stopped:
                ex.abort()
        finally:
            if broken:
                ex.abort()
            try:
                ex.close()
            except Exception:  # noqa: BLE001
                pass
    return desc, crashed


def run_suite(ts: TestSet, *, controllers: list[str] | None = None, workers: int | None = None,
              scheduler: str | None = None, out: str | Path | None = None,
              max_wall_s: float | None = None, figures: bool = True,
              progress=None, argv: list[str] | None = None) -> SuiteOutcome:
    """Run every (problem, controller) task, then write report.json, report.md, figures."""
    from hftpc_bench.controllers.registry import entry

    for c in controllers or ():  # registered, or a variant every problem defines
        lacking = [p.id for p in ts.problems if c not in p.variants]
        if lacking and len(lacking) < len(ts.problems):
            raise InputError(f"controller variant '{c}' is not defined in problem(s) "
                             f"{', '.join(lacking)}", key="--controllers")
        if lacking:
            entry(c, key="--controllers")
    workers = int(workers) if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError("--workers must be >= 1", key="--workers")
    from hftpc_bench.storage.run_dir import out_path
    from hftpc_bench.studies.suite_dir import lock_suite_dir

    out_dir = out_path(out) if out is not None else Path("results") / f"suite-{ts.name}"
    lock = lock_suite_dir(out_dir)  # one suite per directory; never the user's files
    try:
        return _run_suite_locked(ts, out_dir, controllers, workers, scheduler, max_wall_s,
                                 figures, progress, argv)
    finally:
        lock.release()


def _run_suite_locked(ts: TestSet, out_dir: Path, controllers: list[str] | None, workers: int,
                      scheduler: str | None, max_wall_s: float | None, figures: bool,
                      progress, argv: list[str] | None) -> SuiteOutcome:
    """run_suite's work, with the directory's writer lock held."""
    from hftpc_bench.loop.closed_loop import StopFlag
    from hftpc_bench.storage.environment import environment
    from hftpc_bench.storage.run_dir import utc_now, write_atomic, write_json
    from hftpc_bench.studies.run import stop_on_signals
    from hftpc_bench.studies.suite_dir import record_suite_files
    from hftpc_bench.studies.sweep.worker import THREAD_ENV, restore_env

    specs = _specs(ts, controllers, max_wall_s if max_wall_s is not None else ts.max_wall_s)
    started, t0 = utc_now(), time.perf_counter()
    rows: list[dict] = []
    stop = StopFlag()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    saved = {v: os.environ.get(v) for v in THREAD_ENV}
    for v in THREAD_ENV:
        os.environ[v] = "1"
    with stop_on_signals(stop), restore_env(saved):
        bar = progress(f"suite {ts.name}", len(specs)) if progress else None
        try:
            desc, crashed = _drive(specs, workers, scheduler, stop, rows, bar)
        finally:
            if bar:
                bar.close()
    wall = time.perf_counter() - t0
    if not rows:
        raise RunFailedError("the suite was stopped before any task finished")
    order = {s["task_id"]: i for i, s in enumerate(specs)}
    rows.sort(key=lambda r: order.get(r["task_id"], 0))
    report = build_report(ts, rows)
    report["run"] = {"started": started, "finished": utc_now(),
                     "wall_s": wall, "executor": desc, "workers": workers,
                     "scheduler": scheduler, "load_average_1min_at_start": load0,
                     "load_average_1min_at_end": os.getloadavg()[0]
                     if hasattr(os, "getloadavg") else float("nan"),
                     "status": "interrupted" if stop.stopped else "complete",
                     "tasks": len(specs), "tasks_done": len(rows),
                     "worker_crashes": crashed,
                     "memory_limit_gb_per_worker": float(os.environ.get(
                         "HFTPC_SUITE_MEMORY_GB", MEMORY_LIMIT_GB)),
                     "tasks_cpu_s": float(sum(r.get("task_cpu_s") or 0.0 for r in rows)),
                     "command_line": argv, **environment()}
    if figures and callable(getattr(progress, "note", None)):
        progress.note(f"suite {ts.name}: writing the performance profiles ...")
    if figures:
        report["figures"] = [str(p.relative_to(out_dir)) for p in
                             performance_profiles(report, out_dir / "figures")]
    record_suite_files(out_dir, report.get("figures", []))
    write_json(out_dir / "tasks.json", json_safe(rows))
    write_json(out_dir / "report.json", json_safe(report))
    write_atomic(out_dir / "report.md", markdown(report))
    return SuiteOutcome(out_dir, report, wall, desc)


def build_report(ts: TestSet, rows: list[dict]) -> dict:
    """The report's figures by qpbenchmark's rules (suite_scores.py); a task with a failed
    known answer is marked a failure in `rows` (in place) before anything is scored."""
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    checks = []
    pmap = {p.id: p for p in ts.problems}
    rmap = {(r["problem"], r["controller"]): r for r in rows}
    for pid in problems:
        for k in pmap[pid].known:
            r = rmap.get((pid, k.controller))
            got = None if r is None else (r.get("known_values") or {}).get(k.quantity)
            ok, text = k.check(got)
            checks.append({"problem": pid, "controller": k.controller, "quantity": k.quantity,
                           "published": list(k.value), "rtol": k.rtol, "atol": k.atol,
                           "measured": got, "pass": ok, "text": text, "source": k.source,
                           "note": k.note})
    scores.apply_known_answers(rows, checks)
    t_ratio, t_sgm = scores.ratios(rows, problems, ctrls, "step_ms_median")
    c_ratio, c_sgm = scores.ratios(rows, problems, ctrls, "cost")
    per_ctrl = scores.per_controller(rows, problems, ctrls, t_sgm, c_sgm)
    failures = [{"problem": r["problem"], "controller": r["controller"],
                 "reasons": r.get("reasons", "")} for r in rows if not r.get("success")]
    common = [p for p in problems if all(math.isfinite(v) for v in t_ratio[p].values())]
    return {"testset": ts.name, "description": ts.description, "file": ts.file,
            "controllers": ctrls, "n_problems": len(problems),
            "commonly_solved": len(common), "per_controller": per_ctrl,
            "sgm_problems": len(problems), "sgm_warning": scores.sgm_warning(len(problems)),
            "step_time_ratios": t_ratio, "cost_ratios": c_ratio,
            "step_time_ratios_at_budget": t_sgm, "cost_ratios_at_budget": c_sgm,
            "failures": failures, "known_answers": checks,
            "known_answers_passed": sum(c["pass"] for c in checks),
            "provenance": {p.id: p.provenance for p in ts.problems},
            "definitions": {
                **scores.DEFINITIONS,
                "violation": f"beyond {VIOLATION_TOL:g} x max(1, |bound|)",
                "step_time": "median per-step controller time of the closed loop (ms)",
                "cost": "sum_k x'Q0x + u'R0u over the run (regulation), else ISE"}}


def performance_profiles(report: dict, fig_dir: Path) -> list[Path]:
    """Dolan-More profiles of the step-time and cost ratios, one figure each, in the run
    figures' colours and line styles (reporting/canvas.py), the legend beside the data."""
    from hftpc_bench.reporting.canvas import (
        legend_outside,
        line_color,
        line_style,
        log_ticks,
        new_figure,
        save_png,
    )

    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, what in (("step_time_ratios", "per-step time"), ("cost_ratios", "closed-loop cost")):
        ratios = report[key]
        fig, axes = new_figure(1, 1, row_height=3.4)
        ax = axes[0, 0]
        finite = [v for p in ratios.values() for v in p.values() if math.isfinite(v)]
        tmax = max(finite + [1.0]) * 1.2
        taus = np.logspace(0, math.log10(max(tmax, 1.01)), 300)
        for i, c in enumerate(report["controllers"]):
            vals = np.array([ratios[p].get(c, math.inf) for p in ratios])
            ax.step(taus, [(vals <= t).mean() for t in taus], where="post", label=c,
                    color=line_color(i), ls=line_style(i), lw=1.4)
        ax.set_xscale("log")
        log_ticks(ax, "x")
        ax.set_xlabel(f"tau ({what} / best on the problem)")
        ax.set_ylabel("share of problems within tau")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{report['testset']}: performance profile, {what} "
                     f"({report['n_problems']} problems)", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        legend_outside(ax)
        paths.append(save_png(fig, fig_dir / f"profile_{key.removesuffix('_ratios')}.png"))
    return paths


def _f(x: Any) -> str:
    from hftpc_bench.reporting.cells import fmt_value

    return fmt_value(x, 3) if x is not None else "—"


def markdown(rep: dict) -> str:
    run = rep.get("run", {})
    lines = [f"# Test set `{rep['testset']}`: {rep['n_problems']} problems", "",
             rep.get("description", "").strip(), "",
             f"{run.get('tasks_done')} of {run.get('tasks')} tasks in {run.get('wall_s', 0):.0f} s "
             f"({run.get('executor')}; load average {run.get('load_average_1min_at_start', 0):.2f}"
             f" at start, {run.get('load_average_1min_at_end', 0):.2f} at end; the tasks' own "
             f"CPU time {run.get('tasks_cpu_s', 0):.0f} s in all).", "",
             "| controller | success rate | solved | not run | SGM step-time ratio (n) | "
             "SGM cost ratio (n) | median step (ms) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for c, s in rep["per_controller"].items():
        n = s["sgm_problems"]
        lines.append(f"| {c} | {100 * s['success_rate']:.1f} % | {s['successes']} / "
                     f"{s['problems']} | {s.get('not_run', 0)} | "
                     f"{_f(s['sgm_step_time_ratio'])} (n = {n}) | "
                     f"{_f(s['sgm_cost_ratio'])} (n = {n}) | {_f(s['median_step_ms'])} |")
    d = rep["definitions"]
    if rep.get("sgm_warning"):
        lines += ["", rep["sgm_warning"]]
    lines += ["", f"SGM: {d['sgm']}. Profiles: {d['profile']}. Step time: "
              f"{d['step_time']}. Cost: {d['cost']}. Success: {d['success']}; a constraint "
              f"violation is one {d['violation']}.", ""]
    if rep["known_answers"]:
        lines += [f"## Known answers: {rep['known_answers_passed']} of "
                  f"{len(rep['known_answers'])} pass", "",
                  "| problem | controller | quantity | reference | tolerance | measured | "
                  "result |", "|---|---|---|---|---|---|---|"]
        for k in rep["known_answers"]:
            pub = k["published"][0] if len(k["published"]) == 1 else k["published"]
            tol = " ".join(t for t in (f"rtol {k['rtol']:g}" if k["rtol"] else "",
                                       f"atol {k['atol']:g}" if k["atol"] else "") if t)
            lines.append(f"| {k['problem']} | {k['controller']} | {k['quantity']} | {pub} | "
                         f"{tol} | {k['text']} | {'pass' if k['pass'] else 'FAIL'} |")
        notes = [k for k in rep["known_answers"] if k.get("note")]
        if notes:
            lines += [""] + [f"* {k['problem']} {k['quantity']}: {k['note']}" for k in notes]
        lines.append("")
    lines += [f"## Failures ({len(rep['failures'])})", ""]
    if rep["failures"]:
        lines += ["| problem | controller | reasons |", "|---|---|---|"]
        lines += [f"| {f['problem']} | {f['controller']} | {f['reasons']} |"
                  for f in rep["failures"]]
    else:
        lines.append("none")
    if rep.get("figures"):
        lines += ["", "## Figures", ""] + [f"![{p}]({p})" for p in rep["figures"]]
    lines += ["", "## Provenance", ""] + [f"* {p}: {v}" for p, v in rep["provenance"].items()]
    return "\n".join(lines) + "\n"

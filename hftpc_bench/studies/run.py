"""`run`: every selected controller on the same scenario, then the run directory.

Signals (Ctrl-C, SIGTERM) stop the loops after the current step; the run directory is
still written, marked `interrupted`, with every completed step.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

from hftpc_bench.controllers.registry import controller_designs
from hftpc_bench.controllers.trajectory import resolve_target
from hftpc_bench.errors import RunFailedError
from hftpc_bench.evaluation.json_values import json_safe
from hftpc_bench.evaluation.machine_load import LoadProbe
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.evaluation.summary import ControllerSummary, summarize_controller
from hftpc_bench.loop.closed_loop import ControllerRun, StopFlag, rows_frame, simulate_controller
from hftpc_bench.model.records import Scenario
from hftpc_bench.model.references import setpoint_steps
from hftpc_bench.reporting.figure_meta import figure_meta
from hftpc_bench.storage.environment import environment
from hftpc_bench.storage.run_dir import (
    new_run_dir,
    refuse_symlink,
    utc_now,
    write_json,
    write_parquet,
)
from hftpc_bench.studies.summaries import (
    RunSummary,
    ScenarioMeta,
    StepTimeRatios,
    SummaryFailure,
    true_closed_loop_radius,
)
from hftpc_bench.world.faults import FaultInjector
from hftpc_bench.world.plants.registry import plant_entry

PARTIAL_DIR = "steps.partial"  # the rows flushed while the loops run; removed once complete


@dataclass
class RunOutcome:
    run_dir: Path
    summary: dict
    runs: list[ControllerRun]
    status: str  # complete | interrupted | incomplete (a part of the results failed)
    errors: list[str] = field(default_factory=list)  # what failed after the loops
    typed: RunSummary | None = None  # `summary` as its typed record
    stop_reason: str = ""  # why the loops stopped early (interrupted), else ""


def scenario_record(sc: Scenario, controllers: list[str]) -> ScenarioMeta:
    """What the report needs besides the step rows (stored in summary.json)."""
    b = sc.model.bounds
    ti = sc.metrics.tracked_output
    return ScenarioMeta.from_values({
        "scenario": sc.name,
        "Ts": sc.Ts,
        "steps": sc.steps,
        "u_min": b.u_min.tolist(), "u_max": b.u_max.tolist(),
        "y_min": b.y_min.tolist(), "y_max": b.y_max.tolist(),
        "tracked_output": int(sc.model.tracked[ti]),
        "reference_index": int(ti),
        "fault_onsets": FaultInjector(sc.faults, sc.model.m, sc.model.p).onsets,
        "fault_windows": FaultInjector(sc.faults, sc.model.m, sc.model.p).windows,
        "band_abs": sc.metrics.band_abs, "band_rel": sc.metrics.band_rel,
        "controllers": controllers,
        "dissertation_table": sc.annotations.get("dissertation_table"),
        "output_unit": plant_entry(sc.plant.kind).output_unit,
        # set-point steps of the reference's specification, and the preview lead before them
        "setpoint_steps": setpoint_steps(sc.references, sc.model.switching, sc.Ts, sc.steps),
        "anticipation_s": preview_lead_s(sc, controllers),
        "mode_names": [md.name for md in sc.model.modes],
        "labels": {
            "names": {k: sc.labels.names_of(k, size) for k, size in _sizes(sc).items()},
            "units": {k: sc.labels.units_of(k, size) for k, size in _sizes(sc).items()}},
        "designs": controller_designs(sc, controllers),  # controllers/registry.py
        "figures": figure_meta(sc),
        "compare": named_pair(sc, controllers),
    })


def named_pair(sc: Scenario, controllers: list[str]) -> list[str] | None:
    """The scenario's own pair (controllers.compare or --compare) when both of it run."""
    if sc.compare is None or not set(sc.compare) <= set(controllers):
        return None
    return list(sc.compare)


def scenario_meta(sc: Scenario, controllers: list[str]) -> dict:
    """`scenario_record` as summary.json's `meta` dict (a thin adapter for the studies that
    hand it to `summarize_run`)."""
    return scenario_record(sc, controllers).to_dict()


def preview_lead_s(sc: Scenario, controllers: list[str]) -> float:
    """How far ahead the run's controllers see the reference: the longest of their previews
    r(k..k+N) (each controller's own length; loop/closed_loop.py)."""
    from hftpc_bench.controllers.registry import preview_steps

    return max((preview_steps(sc, n) for n in controllers), default=0) * sc.Ts


def _sizes(sc: Scenario) -> dict[str, int]:
    return {"states": sc.model.n, "inputs": sc.model.m, "outputs": sc.model.p}


def controller_summary(sc: Scenario, run: ControllerRun, meta: ScenarioMeta | None,
                       steps_total: int) -> ControllerSummary:
    """One controller's typed summary: its metrics from the step log, then the loop's own
    facts (status, events, design, wall time)."""
    if meta is None:
        raise ValueError("no scenario meta to summarize against (it failed)")
    if run.steps_run == 0:
        out = ControllerSummary(status="failed", metrics=None, timing=None, failed_steps=0,
                                uncertified_steps=0, steps_run=0, steps_total=steps_total)
    else:
        b = sc.model.bounds
        out = summarize_controller(
            run.log, Ts=sc.Ts, tracked_output=meta.tracked_output,
            reference_index=meta.reference_index, band_abs=sc.metrics.band_abs,
            band_rel=sc.metrics.band_rel, fault_onsets=meta.fault_onsets,
            steps_total=steps_total, u_min=b.u_min, u_max=b.u_max, y_min=b.y_min, y_max=b.y_max,
            setpoint_times=meta.setpoint_steps, anticipation_s=meta.anticipation_s or 0.0,
            fault_windows=meta.fault_windows)
        if out.stability is not None:
            own = replace(sc, observer=sc.observer_of(run.controller))  # its own observer
            radius = true_closed_loop_radius(own, run.log.gain,
                                             int(out.stability.window_steps or 0))
            out = out.with_run(stability=replace(out.stability, spectral_radius=radius))
    status = out.status
    if run.status in ("diverged", "failed", "design_failed"):
        status = "diverged" if run.status == "diverged" else "failed"
    return out.with_run(status=status, run_status=run.status,
                        solver_status_counts=_word_counts(run.log) if run.steps_run else None,
                        message=run.message, events=run.events, design=run.describe,
                        wall=wall_partition(run))


def _word_counts(log: StepLog) -> dict[str, int]:
    """The backends' own status words, counted (steps without one left out)."""
    counts: dict[str, int] = {}
    for w in log.solver_status:
        if w is not None and w == w:
            counts[str(w)] = counts.get(str(w), 0) + 1
    return {k: counts[k] for k in sorted(counts)}


def summarize_run(sc: Scenario, run: ControllerRun, meta: ScenarioMeta | dict,
                  steps_total: int) -> dict:
    """`controller_summary` as summary.json's dict (a thin adapter for the studies; `meta`
    may be `scenario_meta`'s dict)."""
    if not isinstance(meta, ScenarioMeta):
        meta = ScenarioMeta(**meta)
    return controller_summary(sc, run, meta, steps_total).to_dict()


def wall_partition(run: ControllerRun) -> dict:
    """Where a closed loop's wall time went (seconds; see ControllerRun):
    total = design + controller + observer + plant + flush + harness, with

    * design: building the controller and the observer (once, before the loop);
    * controller: the controller steps;
    * observer: observer step, fault detector and mode selection (the fault-estimation
      part of the control scheme);
    * plant: plant simulation incl. fault injection, sensing and measurement noise;
    * flush: writing the rows to steps.partial/ while the loop runs (`run` only);
    * harness: everything else (setup, step contexts, recording, progress).

    `harness_share` is the harness as a share of the closed loop's wall time without the
    design time (harness_s / (total_s - design_s)), the figure the <= 10 % target is about;
    `harness_share_of_total` divides by total_s instead; `observer_share` is observer_s /
    (total_s - design_s). (Before this partition, `harness_share` was (total - controller -
    plant step) / total: it counted design, observer, detector, mode selection and sensing
    as harness.)"""
    total, design = run.wall_s, run.design_s
    loop = max(total - design, 1e-12)
    harness = run.harness_s
    return {"total_s": total, "design_s": design, "controller_s": run.controller_s,
            "observer_s": run.observer_s, "plant_s": run.plant_s, "flush_s": run.flush_s,
            "harness_s": harness,
            "harness_ms_per_step": 1e3 * harness / max(run.steps_run, 1),
            "harness_share": harness / loop,
            "harness_share_of_total": harness / max(total, 1e-12),
            "observer_share": run.observer_s / loop}


class ThrottledProgress:
    """Forwards a closed loop's per-step `progress(1)` calls to `advance(n)` at most every
    `interval` seconds, so a fast loop does not redraw a progress bar each step; `flush()`
    hands over the rest, so the final count is exact."""

    def __init__(self, advance: Callable[[int], None], interval: float = 0.1) -> None:
        self._advance = advance
        self.interval = interval
        self.pending = 0
        self._next = time.perf_counter() + interval

    def __call__(self, n: int = 1) -> None:
        self.pending += n
        now = time.perf_counter()
        if now >= self._next:
            self._next = now + self.interval
            n, self.pending = self.pending, 0
            self._advance(n)

    def flush(self) -> None:
        if self.pending:
            n, self.pending = self.pending, 0
            self._advance(n)


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """One BLAS thread: per-step solves are small, and threads competing on 2 cores make
    the timings noisy and slower (measured: >100 ms vs 3-6 ms per T-S QP-MPC step)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a declared dependency
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@contextmanager
def stop_on_signals(stop: StopFlag) -> Iterator[None]:
    """SIGINT/SIGTERM set the stop flag instead of killing the process mid-write."""
    previous = {}

    def handler(signum, _frame):
        stop.set(f"stopped by signal {signal.Signals(signum).name}")

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, handler)
        except ValueError:  # not in the main thread
            pass
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def run_scenario(sc: Scenario, controllers: list[str] | None = None, *,
                 out: str | Path | None = None, results_base: str | Path = "results",
                 steps: int | None = None, seed: int | None = None, plots: bool = True,
                 force: bool = False, progress_factory: Callable | None = None,
                 max_wall_s: float | None = None, argv: list[str] | None = None) -> RunOutcome:
    """Run the controllers in turn on the same scenario and write the run directory."""
    from hftpc_bench.studies.run_args import prepare_run

    sc, names = prepare_run(sc, controllers, steps, seed, max_wall_s)
    run_dir, lock = new_run_dir(results_base, sc.name, out=out, force=force)
    try:
        return _run_locked(sc, names, run_dir, plots=plots, progress_factory=progress_factory,
                           max_wall_s=max_wall_s, argv=argv)
    finally:
        lock.release()


def _run_locked(sc: Scenario, names: list[str], run_dir: Path, *, plots: bool,
                progress_factory: Callable | None, max_wall_s: float | None,
                argv: list[str] | None) -> RunOutcome:
    """The run proper, with the directory's writer lock held (see run_scenario)."""
    manifest = {
        "scenario": sc.name, "scenario_file": sc.source_file,
        "scenario_hash": sc.content_hash, "seed": sc.seed, "steps": sc.steps,
        "controllers": names, "command_line": argv if argv is not None else sys.argv,
        "variants": dict(sc.variants),  # label -> its registered base (spec/variants.py)
        "started": utc_now(), "finished": None, "status": "running", "pid": os.getpid(),
        "settings": json_safe({**{n: vars_of(s) for n, s in sc.controller_settings.items()},
                               "observer": vars_of(sc.observer)}),
        # the controllers with an observer of their own (`controllers.<name>.observer`)
        "observers": json_safe({n: vars_of(o) for n, o in sc.controller_observers.items()}),
        # each controller's target as resolved from its `target` setting (auto: the
        # trajectory for smooth references; trajectory.resolve_target)
        "targets": {n: resolve_target(s.target, sc.references)
                    for n, s in sc.controller_settings.items()
                    if n in names and hasattr(s, "target")},
        **environment(),
    }
    stop = StopFlag()
    runs: list[ControllerRun] = []
    # the handlers stay installed while the results are written: a late Ctrl-C or SIGTERM
    # cannot cut a write short (each file is also written atomically)
    with stop_on_signals(stop):
        write_json(run_dir / "manifest.json", manifest)
        probe = LoadProbe.start()
        try:
            with single_threaded_blas():
                for name in names:
                    if stop.stopped:
                        break
                    bar = progress_factory(name, sc.steps) if progress_factory else None
                    tick = ThrottledProgress(bar.advance) if bar else None
                    try:
                        runs.append(simulate_controller(sc, name, stop=stop,
                                                        max_wall_s=max_wall_s, progress=tick,
                                                        flush=_flusher(run_dir, name)))
                    finally:
                        if bar:
                            tick.flush()
                            bar.close()
            status = "interrupted" if stop.stopped else "complete"
            loop_reason = stop.reason if stop.stopped else None  # a later signal: see below
            if not runs:
                manifest.update({"finished": utc_now(), "status": "interrupted",
                                 "stop_reason": stop.reason or None})
                write_json(run_dir / "manifest.json", manifest)
                raise RunFailedError("the run was stopped before any controller ran")
            manifest["load"] = load = json_safe(probe.finish())
            _announce(progress_factory, "writing steps.parquet, summary.json, table.md"
                      + (", figures" if plots else "") + " and report.html ...")
            outcome = _write_results(sc, run_dir, runs, status, plots, load)
            outcome.stop_reason = loop_reason or ""
            manifest.update({"finished": utc_now(), "status": outcome.status,
                             "stop_reason": loop_reason,
                             "solvers_used": json_safe({r.controller: _solver_of(r)
                                                        for r in runs})})
            if outcome.errors:
                manifest["errors"] = outcome.errors
            if stop.stopped and loop_reason is None:  # the loops had all finished
                manifest["signal_while_writing"] = (f"{stop.reason}, received after every "
                                                    "loop had finished (the results were "
                                                    "still written whole)")
            write_json(run_dir / "manifest.json", manifest)
        except BaseException as exc:
            if manifest["status"] == "running":  # say so rather than leave "running" behind
                manifest.update({"finished": utc_now(), "status": "failed",
                                 "error": f"{type(exc).__name__}: {exc}"})
                try:
                    write_json(run_dir / "manifest.json", manifest)
                except Exception:  # noqa: BLE001 - the original error matters more
                    pass
            raise
    if all(r.steps_run == 0 for r in runs):
        raise RunFailedError("no controller could run: " + "; ".join(
            f"{r.controller}: {r.message}" for r in runs))
    return outcome


def _solver_of(run: ControllerRun) -> str | None:
    """The solver a controller ran (manifest `solvers_used`): hftpc's and hftpc-offline's SDP
    solver (plus the fallback solver when a step used it), qp-mpc's QP backend. hftpc's
    `backend` is its route to the solver ("direct", "cvxpy"), not a solver."""
    return None if run.info is None else run.info.solvers_used


def _flusher(run_dir: Path, name: str) -> Callable[[int, int, StepLog], None]:
    """Writes each chunk of rows a running loop hands over to steps.partial/ (atomically), so
    a killed run keeps every step up to the last flush."""
    import pyarrow  # noqa: F401 - imported here, not in the first flush inside the loop

    part_dir = run_dir / PARTIAL_DIR
    failed: list[str] = []

    def flush(start: int, stop: int, log: StepLog) -> None:
        if failed:  # one failure (a full disk, ...) stops the flushing, never the loop
            return
        try:
            refuse_symlink(part_dir)
            part_dir.mkdir(exist_ok=True)
            write_parquet(part_dir / f"{name}-{start:09d}.parquet",
                          rows_frame(name, log, start, stop))
        except Exception as exc:  # noqa: BLE001 - the rows stay in memory for steps.parquet
            failed.append(f"{type(exc).__name__}: {exc}")

    return flush


def _guarded(errors: list[str], what: str, fn: Callable, *args, **kwargs):
    """Everything after the loops runs guarded: a failure is recorded (and returns None), so
    the steps written before it stay and the rest is still attempted."""
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - recorded in the manifest and the summary
        errors.append(f"{what}: {type(exc).__name__}: {exc}")
        return None


def _announce(progress: object, text: str) -> None:
    """Tell the user about a silent phase through the progress object, if it can."""
    note = getattr(progress, "note", None)
    if callable(note):
        note(text)


def _write_results(sc: Scenario, run_dir: Path, runs: list[ControllerRun], status: str,
                   plots: bool, load: dict | None = None) -> RunOutcome:
    """steps.parquet first (the data), then summary.json and the report of the completed
    steps, each guarded: a failing metric or figure is recorded, the steps remain."""
    import shutil

    import pandas as pd

    frames = [r.frame() for r in runs]
    df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    write_parquet(run_dir / "steps.parquet", df)
    shutil.rmtree(run_dir / PARTIAL_DIR, ignore_errors=True)  # all of it is in steps.parquet
    errors: list[str] = []
    typed = build_run_summary(sc, runs, status, errors, load=load)
    summary = typed.to_dict()
    write_json(run_dir / "summary.json", summary)
    from hftpc_bench.reporting.rebuild import write_report

    _guarded(errors, "report", write_report, run_dir, summary, df, plots=plots)
    return RunOutcome(run_dir, summary, runs, "incomplete" if errors else status, errors, typed)


def build_run_summary(sc: Scenario, runs: list[ControllerRun], status: str,
                      errors: list[str] | None = None, *,
                      load: dict | None = None) -> RunSummary:
    """summary.json's content: per-controller metrics and timing, the meta, the ratios.

    Each part is guarded: a failure is appended to `errors` (and to the summary's
    `errors`), and the controller's entry says so, so a failing metric never loses the
    steps (the run directory's steps.parquet is written before this)."""
    errors = [] if errors is None else errors
    meta = _guarded(errors, "scenario meta", scenario_record, sc, [r.controller for r in runs])
    ctrls: dict[str, ControllerSummary | SummaryFailure] = {}
    for r in runs:
        c = _guarded(errors, f"summary of {r.controller}", controller_summary, sc, r, meta,
                     sc.steps)
        ctrls[r.controller] = c if c is not None else SummaryFailure(
            r.status, r.message, errors[-1], r.steps_run, sc.steps)
    ratios = _guarded(errors, "step-time ratios", StepTimeRatios.of, ctrls,
                      named_pair(sc, [r.controller for r in runs]))
    return RunSummary(sc.name, sc.content_hash, sc.seed, status, meta, ctrls, ratios,
                      list(errors) or None, load)


def vars_of(obj) -> dict:
    from dataclasses import asdict, is_dataclass

    return asdict(obj) if is_dataclass(obj) else dict(obj)


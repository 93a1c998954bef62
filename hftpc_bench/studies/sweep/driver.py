"""The sweep driver: run every task not already done, a bounded window of them in flight,
write each result part as it finishes, stop cleanly on SIGINT/SIGTERM (what finished is
kept; ``--resume`` runs the rest), then consolidate and write the report.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hftpc_bench.errors import InputError, RunFailedError
from hftpc_bench.spec.yaml_source import format_path
from hftpc_bench.studies.sweep.aggregate import aggregate, markdown
from hftpc_bench.studies.sweep.executors import (
    DaskExecutor,
    Executor,
    LocalExecutor,
    import_distributed,
)
from hftpc_bench.studies.sweep.figures import axis_figures
from hftpc_bench.studies.sweep.spec import Sweep, Task
from hftpc_bench.studies.sweep.store import (
    clear_sweep,
    consolidate,
    finished_task_ids,
    lock_out,
    plan_doc,
    prepare_out,
    read_plan,
    write_part,
)
from hftpc_bench.studies.sweep.worker import THREAD_ENV, error_row, restore_env, task_spec

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd


@dataclass
class SweepOutcome:
    out_dir: Path
    status: str  # complete | interrupted
    tasks_total: int
    done: int  # tasks with a result in parts/ (this session and earlier ones)
    ran: int  # tasks run in this session
    skipped: int  # tasks already done (resume)
    errors: int
    exec_s: float  # wall time from starting the executor to the last result
    executor: str
    aggregate: dict = field(default_factory=dict)
    stop_reason: str = ""


ProgressFactory = Callable[[str, int], Any]


def run_sweep(sweep: Sweep, *, workers: int | None = None, scheduler: str | None = None,
              out: str | Path | None = None, resume: bool = False,
              progress_factory: ProgressFactory | None = None,
              argv: list[str] | None = None, figures: bool = True,
              force: bool = False) -> SweepOutcome:
    """Run every task not already done, write parts as they finish, then the report.

    SIGINT/SIGTERM stop submitting, drop the running tasks, keep every finished part and
    return status 'interrupted' (the CLI exits 3). Nothing is written before the output
    directory is known to be usable and the executor has started.
    """
    workers = int(workers) if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError("--workers must be >= 1", key="--workers")
    if scheduler is not None:
        import_distributed()
    from hftpc_bench.storage.run_dir import out_path

    out_dir = out_path(out) if out is not None else Path("results") / f"sweep-{sweep.name}"
    if force and resume:
        raise InputError("--force starts the sweep anew and --resume continues it; pass one",
                         key="--force")
    if not force:
        prepare_out(sweep, out_dir, resume)
    lock = lock_out(out_dir)
    try:
        if force:
            clear_sweep(out_dir)  # under the lock: only the files a sweep writes
        prev = prepare_out(sweep, out_dir, resume)  # again, under the lock
        return _run_sweep_in(sweep, out_dir, prev, workers=workers, scheduler=scheduler,
                             resume=resume, progress_factory=progress_factory, argv=argv,
                             figures=figures)
    finally:
        lock.release()


def _run_sweep_in(sweep: Sweep, out_dir: Path, prev: dict | None, *, workers: int,
                  scheduler: str | None, resume: bool, progress_factory: ProgressFactory | None,
                  argv: list[str] | None, figures: bool) -> SweepOutcome:
    """run_sweep's work, with the directory's lock held."""
    from hftpc_bench.loop.closed_loop import StopFlag
    from hftpc_bench.storage.environment import environment
    from hftpc_bench.storage.run_dir import utc_now, write_json
    from hftpc_bench.studies.run import stop_on_signals

    parts = out_dir / "parts"
    done_ids = finished_task_ids(parts)
    todo = [t for t in sweep.tasks if t.task_id not in done_ids]
    skipped = len(sweep.tasks) - len(todo)
    stale = len(done_ids - {t.task_id for t in sweep.tasks})  # from an edited sweep

    stop = StopFlag()
    ran = errors = 0
    broken = ""
    executor_desc = "none (nothing to run)"
    session: dict[str, Any] = {
        "started": utc_now(), "finished": None,
        "command_line": argv if argv is not None else sys.argv, "executor": executor_desc,
        "workers": workers, "scheduler": scheduler, "resume": resume,
        "tasks_to_run": len(todo), "tasks_skipped": skipped, "stale_parts_ignored": stale,
        "tasks_run": 0, "status": "running"}
    manifest = {
        "sweep": sweep.name, "description": sweep.description, "sweep_file": sweep.file,
        "sweep_hash": sweep.file_hash, "base_scenario": sweep.base_file,
        "base_hash": sweep.base_hash, "seed": sweep.seed, "steps": sweep.steps,
        "seed_from_axis": sweep.seed_from_axis, "controllers": list(sweep.controllers),
        "set": {format_path(p): v for p, v in sweep.fixed},
        "axes": [{"key": a.key, "kind": a.kind, "n_values": len(a.values)} for a in sweep.axes],
        "n_points": len(sweep.points), "n_tasks": len(sweep.tasks),
        "status": "running", "sessions": list((prev or {}).get("sessions", [])) + [session],
        **environment(),
    }

    def start_files() -> None:
        parts.mkdir(parents=True, exist_ok=True)
        write_json(out_dir / "plan.json", plan_doc(sweep))
        write_json(out_dir / "manifest.json", manifest)

    try:
        t_exec = time.perf_counter()
        if not todo:
            start_files()
        else:
            saved_env = {var: os.environ.get(var) for var in THREAD_ENV}
            for var in THREAD_ENV:  # inherited by every spawned worker before numpy loads
                os.environ[var] = "1"
            with stop_on_signals(stop), restore_env(saved_env):
                t_exec = time.perf_counter()  # worker start-up counts: the user waits for it too
                ex: Executor = (DaskExecutor(scheduler, workers) if scheduler is not None
                                else LocalExecutor(workers))
                executor_desc = session["executor"] = ex.description
                bar = progress_factory(f"sweep {sweep.name}", len(todo)) if progress_factory \
                    else None
                inflight: dict[Any, Task] = {}

                def harvest(fut: Any) -> str:
                    nonlocal ran, errors
                    row, dead = _collect(ex, fut, sweep, inflight.pop(fut))
                    if not dead:
                        write_part(parts, row)
                        ran += 1
                        errors += row["status"] == "error"
                        if bar:
                            bar.advance(1)
                    return dead

                try:
                    start_files()
                    pending = deque(todo)
                    window = 2 * ex.capacity  # submit lazily: a stop leaves little to cancel
                    while (pending or inflight) and not stop.stopped and not broken:
                        while pending and len(inflight) < window and not stop.stopped:
                            t = pending.popleft()
                            inflight[ex.submit(task_spec(sweep, t))] = t
                        for fut in ex.wait(list(inflight), timeout=0.25):
                            broken = harvest(fut)
                            if broken:
                                break
                    if stop.stopped or broken:  # keep what finished meanwhile, drop the rest
                        for fut in [f for f in inflight if f.done()]:
                            harvest(fut)
                        ex.abort()
                        _quiet_close(ex)
                    else:
                        ex.close()
                except BaseException:
                    ex.abort()
                    _quiet_close(ex)
                    raise
                finally:
                    if bar:
                        bar.close()
        exec_s = time.perf_counter() - t_exec
        status = "interrupted" if (stop.stopped or broken) else "complete"
        tasks_df = consolidate(out_dir)
        note = getattr(progress_factory, "note", None)
        if callable(note):
            note(f"sweep {sweep.name}: writing the aggregate report"
                 + (" and figures" if figures else "") + " ...")
        agg = build_report(out_dir, tasks_df, figures=figures)
        done = agg.get("tasks_done", 0)
        session.update({"finished": utc_now(), "tasks_run": ran, "status": status,
                        "stop_reason": stop.reason or broken or None, "exec_s": exec_s})
        manifest["status"] = status
        write_json(out_dir / "manifest.json", manifest)
        if broken:
            raise RunFailedError(f"{broken}; {done} of {len(sweep.tasks)} tasks are done (kept in "
                                 f"{parts}); rerun with --resume to finish")
        if status == "complete" and tasks_df is not None and len(tasks_df) and bool(
                (tasks_df["status"] == "error").all()):
            first = str(tasks_df["message"].iloc[0])
            raise RunFailedError(f"every task failed to run; the first: {first} (see "
                                 f"{out_dir / 'tasks.parquet'})")
        return SweepOutcome(out_dir, status, len(sweep.tasks), done, ran, skipped, errors, exec_s,
                            executor_desc, agg, stop.reason)
    except BaseException as exc:
        if session["status"] == "running" and (out_dir / "manifest.json").exists():
            # say so rather than leave a "running" session behind (a later --resume reads it)
            session.update({"finished": utc_now(), "status": "failed",
                            "error": f"{type(exc).__name__}: {exc}"})
            manifest["status"] = "failed"
            try:
                write_json(out_dir / "manifest.json", manifest)
            except Exception:  # noqa: BLE001 - the original error matters more
                pass
        raise


def _collect(ex: Executor, fut: Any, sweep: Sweep, task: Task) -> tuple[dict, str]:
    """A finished future's row; a dead worker pool is reported, not written as a result."""
    try:
        return ex.result(fut), ""
    except Exception as exc:  # noqa: BLE001
        from concurrent.futures.process import BrokenProcessPool

        if isinstance(exc, BrokenProcessPool):
            return {}, "a worker process died (BrokenProcessPool)"
        return error_row(sweep, task, f"{type(exc).__name__}: {exc}"), ""


def _quiet_close(ex: Executor) -> None:
    try:
        ex.close()
    except Exception:  # noqa: BLE001 - stopping anyway
        pass


def build_report(out_dir: str | Path, tasks: pd.DataFrame | None = None, *,
                 figures: bool = True) -> dict:
    """aggregate.json, aggregate.md and figures/ from tasks.parquet (rebuilt from the parts)."""
    from hftpc_bench.evaluation.metrics import json_safe
    from hftpc_bench.storage.run_dir import refuse_symlink, write_atomic, write_json

    out_dir = Path(out_dir)
    plan = read_plan(out_dir)
    for name in ("figures", "aggregate.json", "aggregate.md", "tasks.parquet"):
        refuse_symlink(out_dir / name)
    if tasks is None:
        tasks = consolidate(out_dir)
    agg = aggregate(plan, tasks)
    if figures and tasks is not None and len(tasks):
        agg["figures"] = [str(p.relative_to(out_dir)) for p in
                          axis_figures(tasks, plan, out_dir / "figures")]
    agg = json_safe(agg)
    write_json(out_dir / "aggregate.json", agg)
    write_atomic(out_dir / "aggregate.md", markdown(agg, tasks, plan))
    return agg

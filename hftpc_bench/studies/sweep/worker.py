"""One task in a worker process: the (point, controller) closed loop from plain data.

A task carries only the base scenario's *text* and the overrides; the worker rebuilds the
scenario and the controller itself, so no solver state is ever pickled and the same
function runs in a local process pool or on a dask cluster (`executors`).
"""

from __future__ import annotations

import os
import time
import traceback
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from hftpc_bench.evaluation.success import bound_scale, failure_reasons
from hftpc_bench.spec.yaml_source import SourceDoc
from hftpc_bench.studies.sweep.spec import Sweep, Task, doc_with

#: environment variables that pin BLAS/OpenMP to one thread (set before numpy loads in a worker)
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def pin_threads() -> None:
    """One BLAS/OpenMP thread per worker: parallelism comes from the processes."""
    for var in THREAD_ENV:
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # the env vars (set before numpy loads in spawned workers) suffice
        return
    threadpool_limits(1)


def task_spec(sweep: Sweep, task: Task) -> dict:
    """Everything a worker needs, as plain data (no Scenario, no cvxpy objects)."""
    return {
        "task_id": task.task_id, "point": task.point.index, "controller": task.controller,
        "seed": task.point.seed, "steps": sweep.steps, "max_wall_s": sweep.max_wall_s,
        "base_text": sweep.base_text, "base_file": sweep.base_file,
        "overrides": [[list(p), v] for p, v in sweep.overrides(task.point)],
        "axes": sweep.axis_row(task.point),
    }


def _flatten(obj: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(obj, dict):
        for k, v in obj.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _flatten(v, f"{prefix}[{i}]", out)
    elif obj is None:
        out[prefix] = float("nan")  # undefined / not converged: NaN keeps columns numeric
    elif isinstance(obj, (bool, np.bool_)):
        out[prefix] = bool(obj)
    elif isinstance(obj, (int, np.integer)):
        out[prefix] = int(obj)
    elif isinstance(obj, (float, np.floating)):
        out[prefix] = float(obj)
    else:
        out[prefix] = str(obj)


def run_task(spec: dict) -> dict:
    """Run one (point, controller) closed loop from plain data; return one flat result row.

    Never raises for a problem of the task itself: an exception becomes a row with status
    'error', so one bad point cannot take the sweep down.
    """
    pin_threads()
    t0 = time.perf_counter()
    row: dict[str, Any] = {"task_id": spec["task_id"], "point": int(spec["point"]),
                           "controller": spec["controller"], "seed": int(spec["seed"])}
    row.update(spec["axes"])
    caught: list[str] = []
    try:
        from dataclasses import replace

        from hftpc_bench.loop.closed_loop import simulate_controller
        from hftpc_bench.spec.scenario import scenario_from_doc
        from hftpc_bench.studies.run import scenario_meta, summarize_run

        doc = doc_with(SourceDoc(spec["base_text"], spec["base_file"]),
                        [(tuple(p), v) for p, v in spec["overrides"]])
        sc = scenario_from_doc(doc)
        if spec["steps"] is not None:
            sc = replace(sc, steps=int(spec["steps"]))
        with warnings.catch_warnings(record=True) as wlist:
            warnings.simplefilter("always")
            run = simulate_controller(sc, spec["controller"], seed=int(spec["seed"]),
                                      max_wall_s=spec["max_wall_s"])
            meta = scenario_meta(sc, [spec["controller"]])
            summary = summarize_run(sc, run, meta, sc.steps)
        caught = sorted({f"{w.category.__name__}: {w.message}" for w in wlist})
        row["steps"] = int(sc.steps)
        row["status"] = summary.get("status", "failed")
        row["run_status"] = summary.get("run_status", run.status)
        row["message"] = summary.get("message") or ""
        row["n_events"] = len(summary.get("events") or [])
        why = failure_reasons(summary, bound_scale(sc))
        row["success"] = not why
        row["reasons"] = "; ".join(why)
        flat: dict[str, Any] = {}
        for key in ("metrics", "timing", "wall", "status_counts"):
            _flatten(summary.get(key) or {}, key, flat)
        for key in ("failed_steps", "uncertified_steps", "steps_run", "steps_total"):
            flat[key] = int(summary.get(key) or 0)
        row.update(flat)
        row["traceback"] = ""
    except Exception as exc:  # noqa: BLE001 - failure is a result, recorded in the row
        row.update({"steps": int(spec["steps"] or 0), "status": "error", "run_status": "error",
                    "success": False,
                    "message": f"{type(exc).__name__}: {exc}",
                    "traceback": "".join(traceback.format_exception(exc)[-6:])})
    row.setdefault("success", False)  # evaluation/success.py: the suite's meaning
    row.setdefault("reasons", row.get("message", ""))
    row["warnings"] = " | ".join(caught)[:2000]
    row["task_wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}" if hasattr(os, "uname") else str(
        os.getpid())
    return row


def error_row(sweep: Sweep, task: Task, message: str) -> dict:
    """The row of a task whose worker could not return a result (e.g. it died)."""
    return {"task_id": task.task_id, "point": task.point.index, "controller": task.controller,
            "seed": task.point.seed, **sweep.axis_row(task.point), "steps": sweep.steps or 0,
            "status": "error", "run_status": "error", "message": message, "traceback": "",
            "success": False, "warnings": "", "task_wall_s": float("nan"), "worker": ""}


@contextmanager
def restore_env(saved: dict[str, str | None]) -> Iterator[None]:
    """Give the caller's environment back once the workers have inherited the pinning."""
    try:
        yield
    finally:
        for var, val in saved.items():
            if val is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = val

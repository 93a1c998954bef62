"""The sweep directory on disk: plan.json, one parquet part per finished task (written
atomically, so a killed sweep keeps what finished), tasks.parquet, and the writer lock.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from hftpc_bench.errors import InputError
from hftpc_bench.studies.sweep.spec import Sweep

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

#: columns that measure time (differ between otherwise identical runs)
TIMING_PREFIXES = ("timing.", "wall.", "task_wall_s", "worker")


def _part_path(parts: Path, task_id: str, error: bool = False) -> Path:
    return parts / (f"{task_id}.error.parquet" if error else f"{task_id}.parquet")


def write_part(parts: Path, row: dict) -> Path:
    import pandas as pd

    from hftpc_bench.storage.run_dir import write_parquet

    error = row.get("status") == "error"
    path = write_parquet(_part_path(parts, row["task_id"], error), pd.DataFrame([row]))
    if not error:  # a retried task that now succeeded supersedes its error part
        stale = _part_path(parts, row["task_id"], True)
        if stale.exists():
            stale.unlink()
    return path


def plan_doc(sweep: Sweep) -> dict:
    from hftpc_bench.evaluation.metrics import json_safe

    plan = {
        "sweep": sweep.name, "controllers": list(sweep.controllers),
        "axes": [{"key": a.key, "column": a.column, "kind": a.kind, "values": list(a.values)}
                 for a in sweep.axes],
        "tasks": [{"task_id": t.task_id, "point": t.point.index, "controller": t.controller,
                   "seed": t.point.seed, "axes": sweep.axis_row(t.point)} for t in sweep.tasks],
    }
    if sweep.compare is not None:  # the default pair writes no key (as before it existed)
        plan["compare"] = list(sweep.compare)
    return json_safe(plan)


#: what a sweep writes into its directory (all that --force removes)
SWEEP_FILES = ("manifest.json", "plan.json", "tasks.parquet", "aggregate.json", "aggregate.md")


def clear_sweep(out: Path) -> None:
    """--force: remove a previous sweep's files (only the files a sweep writes)."""
    for name in SWEEP_FILES:
        (out / name).unlink(missing_ok=True)
    for sub, pattern in (("parts", "*.parquet"), ("figures", "*.png")):
        if (out / sub).is_dir():
            for f in (out / sub).glob(pattern):
                f.unlink()


def prepare_out(sweep: Sweep, out: Path, resume: bool) -> dict | None:
    """Refuse to mix sweeps in one directory; return the previous manifest when resuming."""
    from hftpc_bench.storage.run_dir import read_json

    if out.exists() and not out.is_dir():
        raise InputError("the output path exists and is not a directory; choose another --out",
                         file=str(out))
    manifest_path = out / "manifest.json"
    if manifest_path.exists():
        prev = read_json(manifest_path)
        if not isinstance(prev, dict):
            raise InputError("must hold a JSON object", file=str(manifest_path))
        if not resume:
            raise InputError("the output directory already holds a sweep; pass --resume to "
                             "continue it, --force to start it anew, or choose another --out",
                             file=str(out))
        if prev.get("sweep") != sweep.name:
            raise InputError(f"the output directory holds sweep '{prev.get('sweep')}', not "
                             f"'{sweep.name}'", file=str(out))
        return prev
    if (out / "parts").is_dir() and any((out / "parts").glob("*.parquet")) and not resume:
        raise InputError("the output directory holds task results; pass --resume, --force "
                         "or choose another --out", file=str(out))
    return None


def lock_out(out_dir: Path):
    """The sweep directory, created, with its writer lock (one sweep writes it at a time)."""
    from hftpc_bench.storage.run_dir import LOCK_NAME, DirLock, refuse_symlink

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot create the output directory ({exc})", file=str(out_dir)) \
            from None
    for name in ("parts", "figures", "manifest.json", "plan.json"):
        refuse_symlink(out_dir / name)
    from hftpc_bench.storage.ownership import claim

    claim(out_dir, "sweep", ("plan.json",), "sweep directory")  # never the user's folder
    return DirLock(out_dir / LOCK_NAME, "the sweep directory")


def _usable_part(path: Path) -> bool:
    """A part left by a kill may be empty or cut short: such a part is removed (its task is
    run again), never trusted."""
    import pyarrow.parquet as pq

    try:
        pq.read_metadata(path)
        return True
    except Exception:  # noqa: BLE001 - any unreadable file
        try:
            path.unlink()
        except OSError:
            pass
        return False


def finished_task_ids(parts: Path) -> set[str]:
    """The tasks with a usable result part (error parts do not count: resume reruns them)."""
    return {p.name[: -len(".parquet")] for p in parts.glob("*.parquet")
            if not p.name.endswith(".error.parquet") and _usable_part(p)} \
        if parts.is_dir() else set()


def read_plan(out_dir: Path) -> dict:
    """plan.json, checked for the fields the report reads (a malformed one: exit 2)."""
    from hftpc_bench.storage.run_dir import read_json_object

    path = out_dir / "plan.json"
    plan = read_json_object(path)
    for key, kind in (("sweep", str), ("controllers", list), ("axes", list), ("tasks", list)):
        if not isinstance(plan.get(key), kind):
            raise InputError(f"key '{key}' is missing or not a {kind.__name__}", file=str(path))
    for i, t in enumerate(plan["tasks"]):
        if not isinstance(t, dict) or not isinstance(t.get("task_id"), str) \
                or "controller" not in t:
            raise InputError(f"tasks[{i}] needs 'task_id' and 'controller'", file=str(path))
    for i, a in enumerate(plan["axes"]):
        if not isinstance(a, dict) or "column" not in a:
            raise InputError(f"axes[{i}] needs 'column'", file=str(path))
    return plan


def consolidate(out_dir: str | Path) -> pd.DataFrame | None:
    """parts/*.parquet of the tasks in plan.json -> tasks.parquet (one row per task).

    Parts of tasks no longer in the plan (an edited sweep) are left alone but not included.
    """
    import pandas as pd

    from hftpc_bench.storage.run_dir import read_parquet, write_parquet

    out_dir = Path(out_dir)
    plan = read_plan(out_dir)
    parts = out_dir / "parts"
    order = {t["task_id"]: i for i, t in enumerate(plan["tasks"])}
    frames = []
    for tid in order:
        p = _part_path(parts, tid)
        if not p.exists():
            p = _part_path(parts, tid, True)
        if p.exists():
            frames.append(read_parquet(p))
    if not frames:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # parts may lack some metric columns
        df = pd.concat(frames, ignore_index=True, sort=False)
    df["_order"] = df["task_id"].map(order)
    df = df.sort_values("_order", kind="stable").drop(columns="_order").reset_index(drop=True)
    lead = ["task_id", "point", "controller", "seed"] + [a["column"] for a in plan["axes"]] + [
        "status", "run_status", "success", "message"]
    lead = [c for c in lead if c in df.columns]
    df = df[lead + [c for c in df.columns if c not in lead]]
    write_parquet(out_dir / "tasks.parquet", df)
    return df


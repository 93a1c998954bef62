"""`sweep`: grid and Monte Carlo robustness studies over one base scenario.

A sweep file names a base scenario, the controllers, a master seed, optional fixed overrides
(``set: {key.path: value}``) and *axes*; each axis is a key path into the base scenario's YAML
document (``faults[2].magnitude``, ``plant.parameters.mass_scale``, ``seed``) with either grid
``values`` or seeded ``random`` draws (``{low, high, count}``, ``integer: true``, or
``{choices, count}``). A *point* is one combination of axis values: the product of the grid
axes times the Monte Carlo samples (all random axes are drawn jointly, so they share one
``count``). A *task* is one (point, controller) closed loop.

Seeds: each point's seed comes from ``SeedSequence(seed).spawn(n_points)``; when an axis sweeps
the scenario's own ``seed`` key, that value is the point's seed instead. Steps: ``--steps``,
else the sweep's ``steps``, else the scenario's, replace the run length as ``run --steps``
does (fault onsets past a shortened end are simply not reached).

Why it is built this way:

* every point's document is validated up front with the same `scenario_from_doc` as ``run``,
  so a bad value fails in a second with the sweep file, the axis and the line, before any
  worker starts;
* a task carries only the base scenario's *text* and the overrides (plain data); the worker
  rebuilds the scenario and the controller itself, so no solver state is ever pickled and the
  same function runs in a local process pool or on a dask cluster;
* every point gets one seed from ``SeedSequence(master).spawn(n_points)``, shared by all
  controllers, so they see the same plant, delays and noise;
* each finished task is written at once as its own small parquet part (atomic rename), so a
  killed sweep keeps what finished and ``--resume`` skips it; task ids are hashes of what
  determines the result, so a changed sweep never reuses a stale part.

The output directory (default ``results/sweep-<name>/``)::

    manifest.json     environment(), sweep and base hashes, every session's command line,
                      executor, workers, counts and status (complete | interrupted)
    plan.json         every task: id, point, controller, seed, axis values
    parts/<id>.parquet        one row per finished task, written atomically as it finishes
    parts/<id>.error.parquet  a task whose worker raised (run again by --resume)
    tasks.parquet     the parts of this plan, consolidated (rebuilt by every report)
    aggregate.json, aggregate.md, figures/vs_<axis>.png
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
import sys
import time
import traceback
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from hftpc_bench.errors import InputError, RunFailedError
from hftpc_bench.reporting.cells import fmt_value
from hftpc_bench.spec.yaml_source import SourceDoc, format_path

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

__all__ = [
    "Axis",
    "Point",
    "Task",
    "Sweep",
    "SweepOutcome",
    "load_sweep",
    "parse_key_path",
    "apply_override",
    "run_task",
    "run_sweep",
    "consolidate",
    "build_report",
    "TIMING_PREFIXES",
]

#: environment variables that pin BLAS/OpenMP to one thread (set before numpy loads in a worker)
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
#: columns that measure time (differ between otherwise identical runs)
TIMING_PREFIXES = ("timing.", "wall.", "task_wall_s", "worker")
#: metrics plotted against every axis (one line per controller)
PLOT_METRICS = ("metrics.iae", "metrics.convergence_time_faulty_s", "timing.step_ms.median")
#: metrics listed in aggregate.md (aggregate.json holds every numeric metric)
TABLE_METRICS = ("metrics.iae", "metrics.ise", "metrics.convergence_time_s",
                 "metrics.convergence_time_faulty_s", "metrics.max_violation",
                 "metrics.fault_estimation_rms", "timing.step_ms.median",
                 "timing.solve_ms.median", "failed_steps", "uncertified_steps")
#: how aggregate.md names the metrics (the keys stay in aggregate.json and tasks.parquet)
METRIC_LABELS = {
    "metrics.iae": "IAE", "metrics.ise": "ISE",
    "metrics.convergence_time_s": "Convergence time (s)",
    "metrics.convergence_time_faulty_s": "Convergence time, faulty case (s)",
    "metrics.max_violation": "Max constraint violation",
    "metrics.fault_estimation_rms": "Fault estimation RMS",
    "timing.step_ms.median": "Step time median (ms)",
    "timing.solve_ms.median": "Solve time median (ms)",
    "failed_steps": "Failed steps", "uncertified_steps": "Uncertified steps",
}
#: shift (ms) of the shifted geometric mean of per-task median step times
SGM_SHIFT_MS = 1.0
INSTALL_HINT = "install the extra: pip install -e .[distributed]"

Scalar = Union[float, int, str, bool]  # noqa: UP007 (a runtime alias on 3.10)

# ----------------------------------------------------------------------------- sweep file


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RandomIn(_Strict):
    low: float | None = None
    high: float | None = None
    integer: bool = False
    choices: list[Any] | None = Field(None, min_length=1)
    count: int = Field(ge=1, le=1_000_000)


class AxisIn(_Strict):
    key: str
    values: list[Any] | None = Field(None, min_length=1)
    random: RandomIn | None = None


class SweepIn(_Strict):
    name: str = Field(min_length=1, max_length=100)
    description: str = ""
    base: str
    controllers: list[str] = Field(min_length=1)
    steps: int | None = Field(None, ge=1, le=10_000_000)
    seed: int = Field(0, ge=0)
    max_wall_s: float | None = Field(None, gt=0)
    set: dict[str, Any] = {}
    axes: list[AxisIn] = Field(min_length=1)


    @field_validator("name")
    @classmethod
    def _usable_name(cls, v: str) -> str:
        from hftpc_bench.spec.scenario import check_run_name

        return check_run_name(v)  # the name becomes results/sweep-<name>


_SWEEP_KEYS = sorted({f for m in (SweepIn, AxisIn, RandomIn) for f in m.model_fields})


@dataclass(frozen=True)
class Axis:
    """One swept key path with its values (grid) or its drawn values (random)."""

    key: str
    path: tuple
    kind: str  # grid | random
    values: tuple
    index: int  # position in the sweep file's axes list

    @property
    def column(self) -> str:
        return f"axis.{self.key}"

    def cell(self, v: Any) -> Scalar:
        """A value as a table cell of one type per axis (parquet needs a column type):
        numbers (float if any is), strings, booleans, else JSON text."""
        vals = self.values
        if all(_is_number(x) for x in vals):
            return float(v) if any(isinstance(x, float) for x in vals) else int(v)
        if all(isinstance(x, str) for x in vals) or all(isinstance(x, bool) for x in vals):
            return v
        return json.dumps(v, sort_keys=True)


@dataclass(frozen=True)
class Point:
    index: int
    values: tuple  # one per axis, in the order of Sweep.axes
    doc_hash: str
    seed: int


@dataclass(frozen=True)
class Task:
    task_id: str
    point: Point
    controller: str


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: every point's scenario document is known to be valid."""

    name: str
    description: str
    file: str
    file_hash: str
    base_file: str
    base_text: str
    base_hash: str
    controllers: tuple[str, ...]
    steps: int | None  # None: each point's own scenario steps
    seed: int
    max_wall_s: float | None
    axes: tuple[Axis, ...]
    points: tuple[Point, ...]
    tasks: tuple[Task, ...]
    seed_from_axis: bool = False
    fixed: tuple[tuple[tuple, Any], ...] = ()  # the sweep file's `set:` overrides

    def overrides(self, point: Point) -> list[tuple[tuple, Any]]:
        """The `set:` overrides, then this point's axis values."""
        return list(self.fixed) + [(ax.path, v)
                                   for ax, v in zip(self.axes, point.values, strict=True)]

    def axis_row(self, point: Point) -> dict[str, Scalar]:
        return {ax.column: ax.cell(v) for ax, v in zip(self.axes, point.values, strict=True)}


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


_SEGMENT = re.compile(r"^([^.\[\]\s]+)((?:\[\d+\])*)$")


def parse_key_path(key: str) -> tuple:
    """'faults[2].magnitude' -> ('faults', 2, 'magnitude'); ValueError says what is wrong."""
    key = key.strip()
    if not key:
        raise ValueError("the key path is empty")
    path: list = []
    for seg in key.split("."):
        m = _SEGMENT.match(seg)
        if not m:
            raise ValueError(f"'{key}' is not a key path like faults[2].magnitude or "
                             f"plant.parameters.mass_scale (bad part '{seg}')")
        path.append(m.group(1))
        path.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return tuple(path)


class _PathError(ValueError):
    pass


def apply_override(data: Any, path: tuple, value: Any) -> None:
    """Set `path` in a parsed YAML document in place.

    Every parent must exist in the document (a typo fails here, not as a silently added key);
    the last mapping key may be new, since the scenario schema decides whether it is allowed.
    """
    node = data
    for i, part in enumerate(path):
        where = format_path(path[: i + 1])
        last = i == len(path) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise _PathError(f"'{format_path(path[:i])}' is not a list in the base scenario")
            if part >= len(node):
                raise _PathError(f"'{where}' does not exist: '{format_path(path[:i])}' has "
                                 f"{len(node)} entries in the base scenario (numbered from 0)")
        else:
            if not isinstance(node, dict):
                what = "a list" if isinstance(node, list) else "a value"
                raise _PathError(f"'{format_path(path[:i]) if i else '(document)'}' is {what}, "
                                 f"not a mapping, so '{where}' does not exist")
            if part not in node and not last:
                keys = ", ".join(str(k) for k in node) or "none"
                raise _PathError(f"'{where}' is not in the base scenario (keys there: {keys})")
        if last:
            node[part] = copy.deepcopy(value)
        else:
            node = node[part]


def _doc_with(base: SourceDoc, overrides: Iterable[tuple[tuple, Any]]) -> SourceDoc:
    """A copy of the base document with the overrides applied (lines stay the base's)."""
    doc = copy.copy(base)
    doc.data = copy.deepcopy(base.data)
    for path, value in overrides:
        apply_override(doc.data, path, value)
    return doc


def _doc_hash(data: Any) -> str:
    canonical = json.dumps(data, sort_keys=True, default=str).encode()
    return hashlib.sha256(canonical).hexdigest()[:16]


def _sweep_error(doc: SourceDoc, exc: ValidationError) -> InputError:
    err = exc.errors()[0]
    path = tuple(p for p in err["loc"] if not (isinstance(p, str) and ("[" in p or "-" in p)))
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        import difflib

        close = difflib.get_close_matches(str(path[-1]), _SWEEP_KEYS, n=1, cutoff=0.7)
        msg = f"unknown key '{path[-1]}'" + (f" (did you mean '{close[0]}'?)" if close else "")
        msg += f"; a sweep file takes {', '.join(SweepIn.model_fields)}"
    elif err["type"] == "missing":
        msg = f"missing required key '{path[-1]}'"
    else:
        got = err.get("input")
        if got is not None and not isinstance(got, (dict, list)):
            msg = f"{msg} (got {got!r})"
    return doc.error(msg, path, InputError)


def _draw(ax: AxisIn, i: int, doc: SourceDoc, master_seed: int) -> tuple:
    """Seeded draws of a random axis (own stream per axis, independent of the task seeds)."""
    r = ax.random
    where = ("axes", i, "random")
    rng = np.random.default_rng(np.random.SeedSequence(master_seed, spawn_key=(0x5EE9, i)))
    if r.choices is not None:
        if r.low is not None or r.high is not None:
            raise doc.error("give either 'choices' or 'low' and 'high', not both", where,
                            InputError)
        idx = rng.integers(0, len(r.choices), size=r.count)
        return tuple(copy.deepcopy(r.choices[int(j)]) for j in idx)
    if r.low is None or r.high is None:
        raise doc.error("a random axis needs 'low' and 'high' (uniform) or 'choices'", where,
                        InputError)
    if not (math.isfinite(r.low) and math.isfinite(r.high)) or r.low > r.high:
        raise doc.error(f"random range needs finite low <= high (got {r.low}, {r.high})",
                        where, InputError)
    if r.integer:
        lo, hi = math.ceil(r.low), math.floor(r.high)
        if lo > hi:
            raise doc.error(f"no integer lies in [{r.low}, {r.high}]", where, InputError)
        return tuple(int(v) for v in rng.integers(lo, hi + 1, size=r.count))
    return tuple(float(v) for v in rng.uniform(r.low, r.high, size=r.count))


def _point_seed(ss: np.random.SeedSequence) -> int:
    """A 63-bit integer seed from a spawned SeedSequence (fits parquet's int64)."""
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def _task_id(controller: str, point: Point, steps: int | None, max_wall_s: float | None) -> str:
    payload = json.dumps({"doc": point.doc_hash, "point": point.index, "seed": point.seed,
                          "controller": controller, "steps": steps, "max_wall_s": max_wall_s},
                         sort_keys=True)
    return f"{controller}-{hashlib.sha256(payload.encode()).hexdigest()[:12]}"


def load_sweep(path: str | Path, *, steps: int | None = None) -> Sweep:
    """Read and validate a sweep file and every point's scenario (InputError, exit 2).

    `steps` (the command line's --steps) overrides the sweep's and the scenario's steps.
    """
    from hftpc_bench.model.records import CONTROLLER_NAMES
    from hftpc_bench.spec.scenario import resolve_shipped, scenario_from_doc

    if steps is not None and steps < 1:
        raise InputError("--steps must be >= 1", key="--steps")
    doc = SourceDoc.from_path(resolve_shipped(path, "sweeps"))
    if not isinstance(doc.data, dict):
        raise InputError("a sweep file is a mapping (name, base, controllers, seed, axes)",
                         file=doc.file, line=1)
    try:
        spec = SweepIn.model_validate(doc.data)
    except ValidationError as exc:
        raise _sweep_error(doc, exc) from None
    for i, name in enumerate(spec.controllers):
        if name not in CONTROLLER_NAMES:
            raise doc.error(f"unknown controller '{name}'; known: {', '.join(CONTROLLER_NAMES)}",
                            ("controllers", i), InputError)
        if name in spec.controllers[:i]:
            raise doc.error(f"controller '{name}' is listed twice", ("controllers", i),
                            InputError)
    base_path = (Path(doc.file).parent / spec.base)
    if not base_path.is_file():
        raise doc.error(f"base scenario '{spec.base}' not found (looked for {base_path})",
                        ("base",), InputError)
    base = SourceDoc.from_path(base_path)
    try:
        scenario_from_doc(base)
    except InputError as exc:
        raise doc.error(f"the base scenario is invalid: {exc}", ("base",), InputError) from None
    if not isinstance(base.data, dict):  # pragma: no cover - scenario_from_doc rejects it
        raise doc.error("the base scenario is not a mapping", ("base",), InputError)

    base_hash = _doc_hash(base.data)
    # set: fixed overrides of every point, applied to the base before the axes
    fixed: list[tuple[tuple, Any]] = []
    for key, value in spec.set.items():
        where = ("set", key)
        try:
            key_path = parse_key_path(key)
        except ValueError as exc:
            raise doc.error(str(exc), where, InputError) from None
        fixed.append((key_path, value))
        try:
            fdoc = _doc_with(base, fixed)
        except _PathError as exc:
            raise doc.error(str(exc), where, InputError) from None
        try:
            scenario_from_doc(fdoc)
        except InputError as exc:
            raise doc.error(f"set '{key}' = {value!r} makes the scenario invalid: {exc}", where,
                            InputError) from None
    if fixed:
        base = _doc_with(base, fixed)  # the axes below vary this document

    # axes: key paths, values, single-axis validation (pinpoints the value at fault)
    axes: list[Axis] = []
    random_count: tuple[int, int] | None = None
    for i, ax in enumerate(spec.axes):
        where = ("axes", i)
        try:
            key_path = parse_key_path(ax.key)
        except ValueError as exc:
            raise doc.error(str(exc), where + ("key",), InputError) from None
        for other in axes:
            short = min(len(other.path), len(key_path))
            if other.path[:short] == key_path[:short]:
                raise doc.error(f"axis '{ax.key}' overlaps axis '{other.key}' (axes "
                                f"[{other.index}])", where + ("key",), InputError)
        for fpath, _ in fixed:
            short = min(len(fpath), len(key_path))
            if fpath[:short] == key_path[:short]:
                raise doc.error(f"axis '{ax.key}' overlaps '{format_path(fpath)}' under 'set'",
                                where + ("key",), InputError)
        if (ax.values is None) == (ax.random is None):
            raise doc.error("an axis needs either 'values' (grid) or 'random' (draws)", where,
                            InputError)
        if key_path == ("steps",) and (spec.steps is not None):
            raise doc.error("axis 'steps' conflicts with the sweep's own 'steps'; drop one",
                            where + ("key",), InputError)
        if ax.values is not None:
            vals = tuple(ax.values)
            for j, v in enumerate(vals):
                if any(_same(v, w) for w in vals[:j]):
                    raise doc.error(f"value {v!r} repeats in this grid axis",
                                    where + ("values", j), InputError)
            kind = "grid"
        else:
            vals = _draw(ax, i, doc, spec.seed)
            kind = "random"
            if random_count is None:
                random_count = (ax.random.count, i)
            elif ax.random.count != random_count[0]:
                raise doc.error(f"random axes are drawn jointly (one Monte Carlo sample draws "
                                f"every random axis), so they need the same count; axes"
                                f"[{random_count[1]}] has {random_count[0]}",
                                where + ("random", "count"), InputError)
        try:  # the key path must lead somewhere in the base document
            _doc_with(base, [(key_path, vals[0])])
        except _PathError as exc:
            raise doc.error(str(exc), where + ("key",), InputError) from None
        axes.append(Axis(ax.key, key_path, kind, vals, i))

    # points: product of grid axes x joint random samples; full validation of each
    grid = [a for a in axes if a.kind == "grid"]
    rand = [a for a in axes if a.kind == "random"]
    n_samples = len(rand[0].values) if rand else 1
    combos = list(itertools.product(*[range(len(a.values)) for a in grid]))
    n_points = len(combos) * n_samples
    seeds = np.random.SeedSequence(spec.seed).spawn(n_points)
    seed_from_axis = any(a.path == ("seed",) for a in axes)
    points: list[Point] = []
    for ci, combo in enumerate(combos):
        for s in range(n_samples):
            vals_by_axis: dict[int, Any] = {}
            for a, j in zip(grid, combo, strict=True):
                vals_by_axis[a.index] = a.values[j]
            for a in rand:
                vals_by_axis[a.index] = a.values[s]
            values = tuple(vals_by_axis[a.index] for a in axes)
            index = ci * n_samples + s
            pdoc = _validate_point(doc, base, axes, values, combo, scenario_from_doc)
            seed = (int(pdoc.data.get("seed", 0)) if seed_from_axis
                    else _point_seed(seeds[index]))
            points.append(Point(index, values, _doc_hash(pdoc.data), seed))
    tasks = tuple(Task(_task_id(c, p, steps or spec.steps, spec.max_wall_s), p, c)
                  for c in spec.controllers for p in points)
    return Sweep(
        name=spec.name, description=spec.description, file=doc.file,
        file_hash=hashlib.sha256(doc.text.encode()).hexdigest()[:16],
        base_file=str(base_path), base_text=base.text, base_hash=base_hash,
        controllers=tuple(spec.controllers), steps=steps or spec.steps, seed=spec.seed,
        max_wall_s=spec.max_wall_s, axes=tuple(axes), points=tuple(points), tasks=tasks,
        seed_from_axis=seed_from_axis, fixed=tuple(fixed))


def _same(a: Any, b: Any) -> bool:
    """Equal values of one kind (1 and 1.0 are the same number; True is not 1)."""
    if _is_number(a) and _is_number(b):
        return a == b
    return type(a) is type(b) and a == b


def _validate_point(doc: SourceDoc, base: SourceDoc, axes: Sequence[Axis], values: tuple,
                    combo: tuple, build: Callable[[SourceDoc], Any]) -> SourceDoc:
    """Validate one point's document; on failure name the axis value to blame if one alone
    breaks the scenario, else the combination."""
    pdoc = _doc_with(base, [(a.path, v) for a, v in zip(axes, values, strict=True)])
    try:
        build(pdoc)
        return pdoc
    except InputError as exc:
        combined = exc
    grid_pos = iter(combo)
    for a, v in zip(axes, values, strict=True):
        where = ("axes", a.index) + (("values", next(grid_pos)) if a.kind == "grid"
                                     else ("random",))
        try:
            build(_doc_with(base, [(a.path, v)]))
        except InputError as exc:
            raise doc.error(f"axis '{a.key}' = {v!r} makes the scenario invalid: {exc}", where,
                            InputError) from None
    label = ", ".join(f"{a.key} = {v!r}" for a, v in zip(axes, values, strict=True))
    raise doc.error(f"the point {label} makes the scenario invalid: {combined}", ("axes",),
                    InputError)


# ----------------------------------------------------------------------------- the worker


def _pin_threads() -> None:
    """One BLAS/OpenMP thread per worker: parallelism comes from the processes."""
    for var in THREAD_ENV:
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # the env vars (set before numpy loads in spawned workers) suffice
        return
    threadpool_limits(1)


def _init_worker() -> None:
    """Process-pool initializer: pinned threads; Ctrl-C is the parent's to handle."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _pin_threads()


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
    _pin_threads()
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

        doc = _doc_with(SourceDoc(spec["base_text"], spec["base_file"]),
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
        flat: dict[str, Any] = {}
        for key in ("metrics", "timing", "wall", "status_counts"):
            _flatten(summary.get(key) or {}, key, flat)
        for key in ("failed_steps", "uncertified_steps", "steps_run", "steps_total"):
            flat[key] = int(summary.get(key) or 0)
        row.update(flat)
        row["traceback"] = ""
    except Exception as exc:  # noqa: BLE001 - failure is a result, recorded in the row
        row.update({"steps": int(spec["steps"] or 0), "status": "error", "run_status": "error",
                    "message": f"{type(exc).__name__}: {exc}",
                    "traceback": "".join(traceback.format_exception(exc)[-6:])})
    row["success"] = row["status"] == "ok" and row["run_status"] == "ok"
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


# ----------------------------------------------------------------------------- executors


class _Executor:
    """The two ways to run tasks, behind one small interface."""

    description: str = ""
    capacity: int = 1

    def submit(self, spec: dict) -> Any:
        raise NotImplementedError

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        raise NotImplementedError

    def result(self, future: Any) -> dict:
        return future.result()

    def abort(self) -> None:
        """Drop what has not finished; stop the workers promptly."""

    def close(self) -> None:
        pass


class _LocalExecutor(_Executor):
    """concurrent.futures processes; forkserver (spawn where unavailable), no fork."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        methods = mp.get_all_start_methods()
        ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            # imported once in the server, inherited by every forked worker (a failed
            # preload is skipped by multiprocessing, so a missing controller cannot break this)
            ctx.set_forkserver_preload(["hftpc_bench.studies.sweep.driver",
                                        "hftpc_bench.studies.run",
                                        "hftpc_bench.loop.closed_loop",
                                        "hftpc_bench.controllers._load_all"])
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                        initializer=_init_worker)
        self.capacity = workers
        self.description = f"processes ({ctx.get_start_method()}), {workers} worker(s)"

    def submit(self, spec: dict) -> Any:
        return self.pool.submit(run_task, spec)

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)

    def abort(self) -> None:
        procs = list((getattr(self.pool, "_processes", None) or {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # a running closed loop cannot be cancelled; its worker can
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)

    def close(self) -> None:
        self.pool.shutdown(wait=True)


class _DaskExecutor(_Executor):
    """The same task function on a dask.distributed cluster (existing or local)."""

    def __init__(self, scheduler: str, workers: int) -> None:
        distributed = _import_distributed()
        self.cluster = None
        if scheduler == "local":
            with _sigint_ignored():  # inherited by the worker processes: Ctrl-C is ours
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=40)
            self.client = distributed.Client(self.cluster)
            self.description = f"dask LocalCluster, {workers} worker(s) x 1 thread"
        else:
            try:
                self.client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"cannot connect to the dask scheduler at '{scheduler}' "
                                 f"({exc})", key="--scheduler") from None
            self.description = f"dask scheduler {scheduler}"
        threads = sum(w.get("nthreads", 1)
                      for w in self.client.scheduler_info().get("workers", {}).values())
        self.capacity = max(1, threads)
        self.client.run(_pin_threads)
        self.submitted: list[Any] = []

    def submit(self, spec: dict) -> Any:
        fut = self.client.submit(run_task, spec, key=f"hftpc-sweep-{spec['task_id']}",
                                 pure=False)
        self.submitted.append(fut)
        return fut

    def wait(self, futures: Sequence[Any], timeout: float) -> list[Any]:
        deadline = time.monotonic() + timeout
        while True:
            done = [f for f in futures if f.done()]
            if done or time.monotonic() >= deadline:
                return done
            time.sleep(0.05)

    def abort(self) -> None:
        try:
            self.client.cancel([f for f in self.submitted if not f.done()], force=True)
        except Exception:  # noqa: BLE001 - best effort while stopping
            pass

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while child processes start (an ignored signal survives exec), so a
    terminal's Ctrl-C reaches only this process, which stops the sweep cleanly."""
    import signal

    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"--scheduler needs dask.distributed; {INSTALL_HINT}",
                         key="--scheduler") from None
    return distributed


# ----------------------------------------------------------------------------- the driver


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


def _part_path(parts: Path, task_id: str, error: bool = False) -> Path:
    return parts / (f"{task_id}.error.parquet" if error else f"{task_id}.parquet")


def _write_part(parts: Path, row: dict) -> Path:
    import pandas as pd

    from hftpc_bench.storage.run_dir import write_parquet

    error = row.get("status") == "error"
    path = write_parquet(_part_path(parts, row["task_id"], error), pd.DataFrame([row]))
    if not error:  # a retried task that now succeeded supersedes its error part
        stale = _part_path(parts, row["task_id"], True)
        if stale.exists():
            stale.unlink()
    return path


def _plan(sweep: Sweep) -> dict:
    from hftpc_bench.evaluation.metrics import json_safe

    return json_safe({
        "sweep": sweep.name, "controllers": list(sweep.controllers),
        "axes": [{"key": a.key, "column": a.column, "kind": a.kind, "values": list(a.values)}
                 for a in sweep.axes],
        "tasks": [{"task_id": t.task_id, "point": t.point.index, "controller": t.controller,
                   "seed": t.point.seed, "axes": sweep.axis_row(t.point)} for t in sweep.tasks],
    })


#: what a sweep writes into its directory (all that --force removes)
SWEEP_FILES = ("manifest.json", "plan.json", "tasks.parquet", "aggregate.json", "aggregate.md")


def _clear_sweep(out: Path) -> None:
    """--force: remove a previous sweep's files (only the files a sweep writes)."""
    for name in SWEEP_FILES:
        (out / name).unlink(missing_ok=True)
    for sub, pattern in (("parts", "*.parquet"), ("figures", "*.png")):
        if (out / sub).is_dir():
            for f in (out / sub).glob(pattern):
                f.unlink()


def _prepare_out(sweep: Sweep, out: Path, resume: bool) -> dict | None:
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
        _import_distributed()
    out_dir = Path(out) if out is not None else Path("results") / f"sweep-{sweep.name}"
    if force and resume:
        raise InputError("--force starts the sweep anew and --resume continues it; pass one",
                         key="--force")
    if not force:
        _prepare_out(sweep, out_dir, resume)
    lock = _lock_out(out_dir)
    try:
        if force:
            _clear_sweep(out_dir)  # under the lock: only the files a sweep writes
        prev = _prepare_out(sweep, out_dir, resume)  # again, under the lock
        return _run_sweep_in(sweep, out_dir, prev, workers=workers, scheduler=scheduler,
                             resume=resume, progress_factory=progress_factory, argv=argv,
                             figures=figures)
    finally:
        lock.release()


def _lock_out(out_dir: Path):
    """The sweep directory, created, with its writer lock (one sweep writes it at a time)."""
    from hftpc_bench.storage.run_dir import LOCK_NAME, DirLock, refuse_symlink

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot create the output directory ({exc})", file=str(out_dir)) \
            from None
    for name in ("parts", "figures", "manifest.json", "plan.json"):
        refuse_symlink(out_dir / name)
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


def _run_sweep_in(sweep: Sweep, out_dir: Path, prev: dict | None, *, workers: int,
                  scheduler: str | None, resume: bool, progress_factory: ProgressFactory | None,
                  argv: list[str] | None, figures: bool) -> SweepOutcome:
    """run_sweep's work, with the directory's lock held."""
    from hftpc_bench.loop.closed_loop import StopFlag
    from hftpc_bench.storage.environment import environment
    from hftpc_bench.storage.run_dir import utc_now, write_json
    from hftpc_bench.studies.run import stop_on_signals

    parts = out_dir / "parts"
    done_ids = {p.name[: -len(".parquet")] for p in parts.glob("*.parquet")
                if not p.name.endswith(".error.parquet") and _usable_part(p)} \
        if parts.is_dir() else set()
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
        write_json(out_dir / "plan.json", _plan(sweep))
        write_json(out_dir / "manifest.json", manifest)

    try:
        t_exec = time.perf_counter()
        if not todo:
            start_files()
        else:
            saved_env = {var: os.environ.get(var) for var in THREAD_ENV}
            for var in THREAD_ENV:  # inherited by every spawned worker before numpy loads
                os.environ[var] = "1"
            with stop_on_signals(stop), _restore_env(saved_env):
                t_exec = time.perf_counter()  # worker start-up counts: the user waits for it too
                ex: _Executor = (_DaskExecutor(scheduler, workers) if scheduler is not None
                                 else _LocalExecutor(workers))
                executor_desc = session["executor"] = ex.description
                bar = progress_factory(f"sweep {sweep.name}", len(todo)) if progress_factory \
                    else None
                inflight: dict[Any, Task] = {}

                def harvest(fut: Any) -> str:
                    nonlocal ran, errors
                    row, dead = _collect(ex, fut, sweep, inflight.pop(fut))
                    if not dead:
                        _write_part(parts, row)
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
        aggregate = build_report(out_dir, tasks_df, figures=figures)
        done = aggregate.get("tasks_done", 0)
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
                            executor_desc, aggregate, stop.reason)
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


@contextmanager
def _restore_env(saved: dict[str, str | None]) -> Iterator[None]:
    """Give the caller's environment back once the workers have inherited the pinning."""
    try:
        yield
    finally:
        for var, val in saved.items():
            if val is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = val


def _collect(ex: _Executor, fut: Any, sweep: Sweep, task: Task) -> tuple[dict, str]:
    """A finished future's row; a dead worker pool is reported, not written as a result."""
    try:
        return ex.result(fut), ""
    except Exception as exc:  # noqa: BLE001
        from concurrent.futures.process import BrokenProcessPool

        if isinstance(exc, BrokenProcessPool):
            return {}, "a worker process died (BrokenProcessPool)"
        return error_row(sweep, task, f"{type(exc).__name__}: {exc}"), ""


def _quiet_close(ex: _Executor) -> None:
    try:
        ex.close()
    except Exception:  # noqa: BLE001 - stopping anyway
        pass


# ----------------------------------------------------------------------------- results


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


def _dist(values: Any) -> dict:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"median": None, "p10": None, "p90": None, "n": 0}
    return {"median": float(np.percentile(a, 50)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "n": int(a.size)}


def _numeric_columns(df: pd.DataFrame) -> list[str]:
    import pandas as pd

    keep = []
    for c in df.columns:
        if c.startswith(("metrics.", "timing.")) or c in ("failed_steps", "uncertified_steps",
                                                          "steps_run", "task_wall_s",
                                                          "wall.total_s"):
            if pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c]):
                keep.append(c)
    return keep


def build_report(out_dir: str | Path, tasks: pd.DataFrame | None = None, *,
                 figures: bool = True) -> dict:
    """aggregate.json, aggregate.md and figures/ from tasks.parquet (rebuilt from the parts)."""
    from hftpc_bench.evaluation.metrics import json_safe, shifted_geometric_mean
    from hftpc_bench.storage.run_dir import refuse_symlink, write_atomic, write_json

    out_dir = Path(out_dir)
    plan = read_plan(out_dir)
    for name in ("figures", "aggregate.json", "aggregate.md", "tasks.parquet"):
        refuse_symlink(out_dir / name)
    if tasks is None:
        tasks = consolidate(out_dir)
    controllers = list(plan["controllers"])
    per_ctrl_total = {c: sum(t["controller"] == c for t in plan["tasks"]) for c in controllers}
    agg: dict[str, Any] = {"sweep": plan["sweep"], "tasks_total": len(plan["tasks"]),
                           "tasks_done": 0 if tasks is None else int(len(tasks)),
                           "axes": plan["axes"], "controllers": {},
                           "sgm_shift_ms": SGM_SHIFT_MS, "figures": []}
    agg["complete"] = agg["tasks_done"] == agg["tasks_total"]
    for c in controllers:
        d = tasks[tasks["controller"] == c] if tasks is not None else None
        n = 0 if d is None else int(len(d))
        entry: dict[str, Any] = {"tasks": per_ctrl_total[c], "done": n}
        if n:
            succ = int(d["success"].astype(bool).sum())
            entry.update({
                "success": succ, "success_rate": succ / n,
                "status_counts": {str(k): int(v) for k, v in
                                  d["status"].value_counts().sort_index().items()},
                "metrics": {col: _dist(d[col]) for col in _numeric_columns(d)},
            })
            if "timing.step_ms.median" in d.columns:
                v = np.asarray(d["timing.step_ms.median"], dtype=float)
                entry["step_ms_median_sgm"] = shifted_geometric_mean(v[np.isfinite(v)],
                                                                     SGM_SHIFT_MS)
        agg["controllers"][c] = entry
    sg = {c: agg["controllers"][c].get("step_ms_median_sgm") for c in controllers}
    if sg.get("hftpc") and sg.get("qp-mpc"):
        agg["step_time_sgm_ratio_hftpc_over_qp_mpc"] = sg["hftpc"] / sg["qp-mpc"]
    if figures and tasks is not None and len(tasks):
        agg["figures"] = [str(p.relative_to(out_dir)) for p in
                          _figures(tasks, plan, out_dir / "figures")]
    agg = json_safe(agg)
    write_json(out_dir / "aggregate.json", agg)
    write_atomic(out_dir / "aggregate.md", _markdown(agg, tasks, plan))
    return agg


def _markdown(agg: dict, tasks: pd.DataFrame | None, plan: dict) -> str:
    ctrls = list(agg["controllers"])
    lines = [f"# Sweep `{agg['sweep']}`", "",
             f"{agg['tasks_done']} of {agg['tasks_total']} tasks done"
             + ("" if agg["complete"] else " (incomplete: rerun with --resume)") + ".", "",
             "Axes: " + "; ".join(f"`{a['key']}` ({a['kind']}, {len(a['values'])} values)"
                                  for a in agg["axes"]), "",
             "## Success", "",
             "| controller | tasks | done | ok | success rate | statuses |",
             "|---|---:|---:|---:|---:|---|"]
    for c in ctrls:
        e = agg["controllers"][c]
        rate = e.get("success_rate")
        sc = ", ".join(f"{k}: {v}" for k, v in (e.get("status_counts") or {}).items())
        lines.append(f"| {c} | {e['tasks']} | {e['done']} | {e.get('success', 0)} | "
                     f"{'—' if rate is None else f'{100 * rate:.0f} %'} | {sc} |")
    lines += ["", "## Metric distributions over tasks: median [p10, p90] (n finite)", "",
              "| metric | " + " | ".join(ctrls) + " |", "|---|" + "---:|" * len(ctrls)]
    for m in TABLE_METRICS:
        cells = []
        for c in ctrls:
            s = (agg["controllers"][c].get("metrics") or {}).get(m)
            cells.append("—" if not s or not s["n"] else
                         f"{fmt_value(s['median'])} [{fmt_value(s['p10'])}, "
                         f"{fmt_value(s['p90'])}] ({s['n']})")
        lines.append(f"| {METRIC_LABELS.get(m, m)} | " + " | ".join(cells) + " |")
    lines += _point_tables(tasks, plan, ctrls)
    lines += ["", f"Shifted geometric mean (shift {SGM_SHIFT_MS:g} ms) of the per-task median "
              "controller step time:", ""]
    for c in ctrls:
        lines.append(f"* {c}: {fmt_value(agg['controllers'][c].get('step_ms_median_sgm'))} ms")
    if agg.get("step_time_sgm_ratio_hftpc_over_qp_mpc") is not None:
        lines.append(f"* ratio hftpc / qp-mpc: "
                     f"{fmt_value(agg['step_time_sgm_ratio_hftpc_over_qp_mpc'])}")
    if agg["figures"]:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in agg["figures"]]
    if tasks is not None and len(tasks):
        bad = tasks[~tasks["success"].astype(bool)]
        if len(bad):
            lines += ["", f"## Tasks that did not succeed ({len(bad)})", "",
                      "| task | controller | point | status | message |", "|---|---|---:|---|---|"]
            for _, r in bad.head(50).iterrows():
                msg = str(r.get("message", "")).replace("|", "/").replace("\n", " ")[:160]
                lines.append(f"| {r['task_id']} | {r['controller']} | {r['point']} | "
                             f"{r['run_status']} | {msg} |")
    lines += ["", "Metric definitions: see any run's table.md (hftpc_bench.evaluation.metrics)."]
    return "\n".join(lines) + "\n"


def _point_tables(tasks: pd.DataFrame | None, plan: dict, ctrls: list[str]) -> list[str]:
    """One table per grid point (its axis values in the heading): every listed metric per
    controller, as each task measured it (one task per point and controller)."""
    import pandas as pd

    if tasks is None or not len(tasks) or "point" not in tasks.columns:
        return []
    axes = plan.get("axes") or []
    metrics = [m for m in TABLE_METRICS if m in tasks.columns]
    out = ["", "## Per grid point", ""]
    for point, rows in tasks.groupby("point", sort=True):
        where = ", ".join(f"`{a['key']}` = {fmt_value(rows[a['column']].iloc[0])}"
                          for a in axes if a.get("column") in rows.columns)
        out += [f"### Point {point}: {where}" if where else f"### Point {point}", "",
                "| metric | " + " | ".join(ctrls) + " |", "|---|" + "---:|" * len(ctrls)]
        by_ctrl = {c: rows[rows["controller"] == c] for c in ctrls}
        status = [str(by_ctrl[c]["run_status"].iloc[0]) if len(by_ctrl[c]) else "—"
                  for c in ctrls]
        out.append("| Run status | " + " | ".join(status) + " |")
        for m in metrics:
            cells = []
            for c in ctrls:
                v = by_ctrl[c][m] if len(by_ctrl[c]) else None
                cells.append("—" if v is None or len(v) == 0 or pd.isna(v.iloc[0])
                             else fmt_value(_scalar(v.iloc[0])))
            out.append(f"| {METRIC_LABELS.get(m, m)} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def _scalar(v: Any) -> Any:
    """A numpy scalar as a Python number (for fmt_value)."""
    return v.item() if hasattr(v, "item") else v


_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def _plan_cell(values: list, v: Any) -> Scalar:
    """Axis.cell for the values stored in plan.json."""
    return Axis("", (), "grid", tuple(values), 0).cell(v)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "axis"


def _figures(tasks: pd.DataFrame, plan: dict, fig_dir: Path) -> list[Path]:
    """One figure per axis, one row per plotted metric, one line (median, p10-p90 band) or
    scatter per controller."""
    import io

    import matplotlib

    from hftpc_bench.storage.run_dir import write_atomic

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metrics = [m for m in PLOT_METRICS if m in tasks.columns]
    if not metrics:
        return []
    ctrls = list(plan["controllers"])
    out: list[Path] = []
    fig_dir.mkdir(parents=True, exist_ok=True)
    for ax_spec in plan["axes"]:
        col = ax_spec["column"]
        if col not in tasks.columns:
            continue
        fig = Figure(figsize=(8.0, 2.6 * len(metrics) + 0.6), dpi=100)
        FigureCanvasAgg(fig)
        axs = fig.subplots(len(metrics), 1, sharex=True, squeeze=False)[:, 0]
        xs_all = tasks[col]
        numeric = all(isinstance(v, (int, float, np.integer, np.floating))
                      and not isinstance(v, bool) for v in xs_all)
        cats: list[str] = []
        if not numeric:  # categories in the sweep file's order
            for v in [str(_plan_cell(ax_spec["values"], v)) for v in ax_spec["values"]] + [
                    str(v) for v in xs_all]:
                if v not in cats:
                    cats.append(v)
        many = numeric and len(set(xs_all)) > 12
        for row, m in enumerate(metrics):
            a = axs[row]
            for i, c in enumerate(ctrls):
                d = tasks[tasks["controller"] == c]
                if not len(d):
                    continue
                y = np.asarray(d[m], dtype=float)
                x = (np.asarray(d[col], dtype=float) if numeric
                     else np.array([cats.index(str(v)) for v in d[col]], dtype=float))
                color = _COLORS[i % len(_COLORS)]
                if many:
                    a.scatter(x, y, s=12, color=color, label=c, alpha=0.7)
                    continue
                ux = np.unique(x)
                med, lo, hi = [], [], []
                for u in ux:
                    s = _dist(y[x == u])
                    med.append(np.nan if s["median"] is None else s["median"])
                    lo.append(np.nan if s["p10"] is None else s["p10"])
                    hi.append(np.nan if s["p90"] is None else s["p90"])
                a.plot(ux, med, marker="o", color=color, label=c)
                a.fill_between(ux, lo, hi, color=color, alpha=0.15, linewidth=0)
            if not np.isfinite(np.asarray(tasks[m], dtype=float)).any():
                a.text(0.5, 0.5, "no finite values (undefined, e.g. no fault phase in the run, "
                       "or never converged)", transform=a.transAxes, ha="center", va="center",
                       fontsize=8, color="0.4")
                a.set_yticks([])
            a.set_ylabel(m.split(".", 1)[1] if m.startswith("metrics.") else m, fontsize=8)
            if m.startswith("timing."):
                ymin = np.nanmin(np.asarray(tasks[m], dtype=float)) if len(tasks) else np.nan
                if np.isfinite(ymin) and ymin > 0:
                    a.set_yscale("log")
            a.grid(True, alpha=0.3)
        axs[0].legend(fontsize=8, loc="best")
        axs[-1].set_xlabel(ax_spec["key"])
        if cats:
            axs[-1].set_xticks(range(len(cats)), cats, rotation=30, fontsize=7)
        fig.suptitle(f"{plan['sweep']}: metrics vs {ax_spec['key']} (median, p10–p90 band)",
                     fontsize=10)
        fig.tight_layout()
        path = fig_dir / f"vs_{_slug(ax_spec['key'])}.png"
        buf = io.BytesIO()  # written atomically: never a half PNG
        fig.savefig(buf, format="png", metadata={"Software": None})
        out.append(write_atomic(path, buf.getvalue()))
    return out

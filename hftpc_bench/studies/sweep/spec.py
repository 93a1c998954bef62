"""The sweep file: its schema, axes, points and seeds, validated up front.

Every point's scenario document is validated here with the same `scenario_from_doc` as
``run``, so a bad value fails in a second, naming the sweep file, the axis and the line,
before any worker starts (the format: hftpc_bench/studies/sweep/__init__.py).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from hftpc_bench.errors import InputError
from hftpc_bench.spec.schema import CompareIn
from hftpc_bench.spec.yaml_source import SourceDoc, format_path

Scalar = Union[float, int, str, bool]  # noqa: UP007 (a runtime alias on 3.10)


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
    compare: CompareIn | None = None  # default: the base scenario's controllers.compare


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
    # (subject, reference) of the aggregate's ratio; None: hftpc / qp-mpc when both run
    compare: tuple[str, str] | None = None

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


def doc_with(base: SourceDoc, overrides: Iterable[tuple[tuple, Any]]) -> SourceDoc:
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


def load_sweep(path: str | Path, *, steps: int | None = None,
               compare: str | None = None) -> Sweep:
    """Read and validate a sweep file and every point's scenario (InputError, exit 2).

    `steps` (the command line's --steps) overrides the sweep's and the scenario's steps;
    `compare` (--compare SUBJECT,REFERENCE) the sweep's and the base scenario's pair.
    """
    from hftpc_bench.controllers.registry import controller_names, unknown_message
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
    base_path = (Path(doc.file).parent / spec.base)
    if not base_path.is_file():
        raise doc.error(f"base scenario '{spec.base}' not found (looked for {base_path})",
                        ("base",), InputError)
    base = SourceDoc.from_path(base_path)
    try:
        base_sc = scenario_from_doc(base)
    except InputError as exc:
        raise doc.error(f"the base scenario is invalid: {exc}", ("base",), InputError) from None
    labels = [label for label, _ in base_sc.variants]  # the base scenario's variants
    for i, name in enumerate(spec.controllers):
        if name not in controller_names() + labels:
            raise doc.error(unknown_message(name, labels), ("controllers", i), InputError)
        if name in spec.controllers[:i]:
            raise doc.error(f"controller '{name}' is listed twice", ("controllers", i),
                            InputError)
    pair = _sweep_pair(doc, spec, base_sc, compare)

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
            fdoc = doc_with(base, fixed)
        except _PathError as exc:
            raise doc.error(str(exc), where, InputError) from None
        try:
            scenario_from_doc(fdoc)
        except InputError as exc:
            raise doc.error(f"set '{key}' = {value!r} makes the scenario invalid: {exc}", where,
                            InputError) from None
    if fixed:
        base = doc_with(base, fixed)  # the axes below vary this document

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
            doc_with(base, [(key_path, vals[0])])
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
        seed_from_axis=seed_from_axis, fixed=tuple(fixed), compare=pair)


def _sweep_pair(doc: SourceDoc, spec: SweepIn, base_sc: Any,
                compare: str | None) -> tuple[str, str] | None:
    """The pair the aggregate compares: --compare, else the sweep's `compare:`, else the
    base scenario's (when both of it run in the sweep); each checked against `controllers`."""
    from hftpc_bench.evaluation.comparison import parse_compare

    if compare is not None:
        try:
            names = parse_compare(compare).names
        except ValueError as exc:
            raise InputError(str(exc), key="--compare") from None
        for name in names:
            if name not in spec.controllers:
                raise InputError(f"'{name}' is not among the sweep's controllers "
                                 f"({', '.join(spec.controllers)})", key="--compare")
        return names
    if spec.compare is not None:
        names = (spec.compare.subject, spec.compare.reference)
        for side, name in zip(("subject", "reference"), names, strict=True):
            if name not in spec.controllers:
                raise doc.error(f"the {side} '{name}' of the comparison is not among the "
                                f"sweep's controllers ({', '.join(spec.controllers)})",
                                ("compare", side), InputError)
        if names[0] == names[1]:
            raise doc.error("the subject and the reference are the same controller",
                            ("compare",), InputError)
        return names
    own = base_sc.compare
    return own if own is not None and set(own) <= set(spec.controllers) else None


def _same(a: Any, b: Any) -> bool:
    """Equal values of one kind (1 and 1.0 are the same number; True is not 1)."""
    if _is_number(a) and _is_number(b):
        return a == b
    return type(a) is type(b) and a == b


def _validate_point(doc: SourceDoc, base: SourceDoc, axes: Sequence[Axis], values: tuple,
                    combo: tuple, build: Callable[[SourceDoc], Any]) -> SourceDoc:
    """Validate one point's document; on failure name the axis value to blame if one alone
    breaks the scenario, else the combination."""
    pdoc = doc_with(base, [(a.path, v) for a, v in zip(axes, values, strict=True)])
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
            build(doc_with(base, [(a.path, v)]))
        except InputError as exc:
            raise doc.error(f"axis '{a.key}' = {v!r} makes the scenario invalid: {exc}", where,
                            InputError) from None
    label = ", ".join(f"{a.key} = {v!r}" for a, v in zip(axes, values, strict=True))
    raise doc.error(f"the point {label} makes the scenario invalid: {combined}", ("axes",),
                    InputError)


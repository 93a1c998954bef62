"""Test sets of robust-MPC problems: `scenarios/sets/<name>/set.yaml` (docs/benchmark-sets.md).

A set lists problems, each a scenario file (referenced by a path relative to the set file, so
the shipped scenarios are not copied) with its provenance and, where published, its known
answers; or it generates its problems (`generate:`, the `random` set) from a seed, so that 48
random problems are not 48 files to keep in step with the generator.

Known answers are checked per controller on the closed loop's first step or its metrics:
`gamma0` (the LMI's gamma at k = 0), `F0` (the gain applied at k = 0, row-major), `norm_F0`,
`radius_F0` (spectral radius of the true plant's A + B F0: fixed linear plants only),
`settling_time` (the convergence time into the scenario's band), `max_abs_u`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, ValidationError, field_validator

from hftpc_bench.errors import InputError
from hftpc_bench.spec.yaml_source import SourceDoc


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class KnownIn(_Strict):
    quantity: Literal["gamma0", "F0", "norm_F0", "radius_F0", "settling_time", "max_abs_u"]
    controller: str = "hftpc"
    value: FiniteFloat | list[FiniteFloat]
    rtol: FiniteFloat = Field(0.0, ge=0)
    atol: FiniteFloat = Field(0.0, ge=0)
    source: str = ""
    note: str = ""


class ProblemIn(_Strict):
    file: str
    id: str | None = None
    provenance: str
    controllers: list[str] | None = None  # default: the set's
    known: list[KnownIn] = []
    note: str = ""


class GenerateIn(_Strict):
    count: int = Field(ge=1, le=10_000)
    seed: int = Field(ge=0)
    n: list[int] = Field(min_length=2, max_length=2)
    m: list[int] = Field(min_length=2, max_length=2)
    L: list[int] = Field(min_length=2, max_length=2)
    steps: int = Field(40, ge=1, le=100_000)


class SetIn(_Strict):
    name: str = Field(max_length=100)
    description: str = ""
    controllers: list[str] = ["hftpc", "qp-mpc", "robust-qp-mpc"]
    problems: list[ProblemIn] = []
    generate: GenerateIn | None = None
    max_wall_s: FiniteFloat | None = Field(None, gt=0)  # per task (closed loop)

    @field_validator("name")
    @classmethod
    def _usable_name(cls, v: str) -> str:
        from hftpc_bench.spec.schema import check_run_name

        return check_run_name(v)  # the name becomes results/suite-<name>


@dataclass(frozen=True)
class Known:
    quantity: str
    controller: str
    value: tuple[float, ...]
    rtol: float
    atol: float
    source: str
    note: str

    def check(self, got: Any) -> tuple[bool, str]:
        """(passed, text) for the measured value `got` (None: not available)."""
        if got is None:
            return False, "not available"
        g = np.atleast_1d(np.asarray(got, float)).ravel()
        want = np.asarray(self.value, float)
        if g.shape != want.shape or not np.all(np.isfinite(g)):
            return False, f"got {np.round(g, 6).tolist()}"
        tol = np.maximum(self.atol, self.rtol * np.abs(want))
        err = np.abs(g - want)
        ok = bool(np.all(err <= tol))
        shown = g[0] if g.size == 1 else np.round(g, 4).tolist()
        return ok, f"got {shown:.6g}" if g.size == 1 else f"got {shown}"


@dataclass(frozen=True)
class Problem:
    """One scenario of a set: its text (the worker rebuilds it), provenance, known answers."""

    id: str
    text: str
    file: str
    provenance: str
    controllers: tuple[str, ...]
    known: tuple[Known, ...] = ()
    note: str = ""
    tags: dict = field(default_factory=dict)
    variants: tuple[str, ...] = ()  # the labelled variants its scenario defines


@dataclass(frozen=True)
class TestSet:
    name: str
    description: str
    file: str
    controllers: tuple[str, ...]
    problems: tuple[Problem, ...]
    max_wall_s: float | None = None


def sets_root() -> Path | None:
    """The shipped scenarios/sets folder (the installed package's, or the checkout's:
    scenario.shipped_root)."""
    from hftpc_bench.spec.scenario import shipped_root

    root = shipped_root("scenarios") / "sets"
    return root if root.is_dir() else None


def set_names() -> list[str]:
    root = sets_root()
    return sorted(p.parent.name for p in root.glob("*/set.yaml")) if root else []


def resolve_set(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.is_dir() and (p / "set.yaml").is_file():
        return p / "set.yaml"
    root = sets_root()
    if root is not None and (root / str(name_or_path) / "set.yaml").is_file():
        return root / str(name_or_path) / "set.yaml"
    import difflib

    close = difflib.get_close_matches(str(name_or_path), set_names(), n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise InputError(f"unknown test set '{name_or_path}'{hint}; shipped: "
                     f"{', '.join(set_names())}", key="TESTSET")


def load_testset(name_or_path: str | Path) -> TestSet:
    """Read and validate a set file; every problem's scenario is validated up front."""
    from hftpc_bench.controllers.registry import controller_names, unknown_message
    from hftpc_bench.spec.scenario import scenario_from_doc

    path = resolve_set(name_or_path)
    doc = SourceDoc.from_path(path)
    try:
        st = SetIn.model_validate(doc.data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x[:1].isupper()))
        raise doc.error(str(err["msg"]).removeprefix("Value error, "), loc, InputError) from None
    problems: list[Problem] = []
    for i, pr in enumerate(st.problems):
        fpath = (path.parent / pr.file).resolve()
        if not fpath.is_file():
            raise doc.error(f"problem file '{pr.file}' not found (relative to {path.parent})",
                            ("problems", i, "file"), InputError)
        problem = SourceDoc.from_path(fpath)  # the scenario reader's checks: UTF-8, 8 MB cap
        text = problem.text
        labels = tuple(lb for lb, _ in scenario_from_doc(problem).variants)  # invalid: fail here
        ctrls = tuple(pr.controllers or st.controllers)
        for j, name in enumerate(ctrls):  # registered, or a variant the problem defines
            if name not in controller_names() + list(labels):
                where = (("problems", i, "controllers", j) if pr.controllers else
                         ("controllers", st.controllers.index(name)))
                raise doc.error(unknown_message(name, labels) + (
                    "" if pr.controllers else f" (problem {pr.id or fpath.stem})"), where,
                    InputError)
        known = tuple(Known(k.quantity, k.controller, tuple(np.atleast_1d(k.value).tolist()),
                            float(k.rtol), float(k.atol), k.source, k.note) for k in pr.known)
        for j, k in enumerate(known):
            if k.controller not in ctrls:
                raise doc.error(f"known answer for '{k.controller}', which this problem does not "
                                "run", ("problems", i, "known", j, "controller"), InputError)
        problems.append(Problem(pr.id or fpath.stem, text, str(fpath), pr.provenance, ctrls,
                                known, pr.note, variants=labels))
    if st.generate is not None:
        for i, name in enumerate(st.controllers):  # generated problems define no variants
            if name not in controller_names():
                raise doc.error(unknown_message(name), ("controllers", i), InputError)
        _check_generate_size(st.generate, doc)
        problems.extend(generate_random_set(st.generate, tuple(st.controllers), str(path)))
    ids = [p.id for p in problems]
    dup = sorted({x for x in ids if ids.count(x) > 1})
    if dup:
        raise doc.error(f"problem ids repeat: {', '.join(dup)}", ("problems",), InputError)
    if not problems:
        raise doc.error("the set has no problems", ("problems",), InputError)
    return TestSet(st.name, st.description, str(path), tuple(st.controllers), tuple(problems),
                   st.max_wall_s)


# ------------------------------------------------------------------ random polytopic family


def random_problem(rng: np.random.Generator, index: int, n: int, m: int, L: int,
                   delay: str, steps: int) -> dict:
    """One open-loop unstable polytopic problem as a scenario document (plain data).

    A0 is a Gaussian matrix scaled to spectral radius rho in [1.02, 1.2] (unstable); B0
    Gaussian; the L vertices are A0 + dA_j, B0 (1 + db_j) with |dA_j| ~ 0.06 rho, db_j in
    [-0.25, 0.25] per input, re-centred so that the nominal model (A0, B0) is their mean.
    `delay`: "none"; "state" (Ad, 0.08-scaled, model bounds [0, 1], plant delay drawn in
    [0, 1]); "input" (one step of input delay, exactly, as the augmented state [x; u(k-1)]).
    The true plant is drawn over the vertices (Dirichlet, switching with dwell 5, or
    adversarial, by index // 3, so that every delay kind meets every plant kind); x0 on the
    unit sphere; |u| <= u_max with u_max drawn in [1, 3].
    """
    rho = float(rng.uniform(1.02, 1.2))
    A0 = rng.standard_normal((n, n)) / np.sqrt(n)
    A0 *= rho / max(np.abs(np.linalg.eigvals(A0)).max(), 1e-9)
    B0 = rng.standard_normal((n, m))
    dA = rng.standard_normal((L, n, n)) * (0.06 * rho / np.sqrt(n))
    dA -= dA.mean(axis=0)
    db = rng.uniform(-0.25, 0.25, size=(L, m))
    db -= db.mean(axis=0)
    As = [A0 + dA[j] for j in range(L)]
    Bs = [B0 * (1.0 + db[j]) for j in range(L)]
    Ad = None
    nx = n
    if delay == "input":
        def aug(A, B):
            top = np.hstack([A, B])
            return np.vstack([top, np.zeros((m, n + m))]), np.vstack([np.zeros((n, m)),
                                                                      np.eye(m)])
        A0, B0 = aug(A0, B0)
        pairs = [aug(A, B) for A, B in zip(As, Bs, strict=True)]
        As, Bs = [p[0] for p in pairs], [p[1] for p in pairs]
        nx = n + m
    elif delay == "state":
        Ad = (rng.standard_normal((n, n)) * 0.08 / np.sqrt(n))
    u_max = float(np.round(rng.uniform(1.0, 3.0), 3))
    x0 = rng.standard_normal(nx)
    if delay == "input":
        x0[n:] = 0.0
    x0 /= np.linalg.norm(x0)
    kinds = [{"kind": "random"}, {"kind": "switching", "dwell": 5}, {"kind": "adversarial"}]
    r = lambda M: np.round(np.asarray(M, float), 6).tolist()  # noqa: E731
    mode: dict[str, Any] = {"A": r(A0), "B": r(B0), "C": r(np.eye(nx)),
                            "vertices": [{"A": r(A), "B": r(B)} for A, B in
                                         zip(As, Bs, strict=True)]}
    doc: dict[str, Any] = {
        "name": f"random_{index:03d}",
        "description": f"random polytopic family: n={n} m={m} L={L}, delay {delay}, "
                       f"open-loop spectral radius {rho:.3f}",
        "Ts": 0.1, "steps": int(steps), "seed": int(rng.integers(0, 2**31 - 1)),
        "model": {"modes": [mode], "weights": {"Q0": 1.0, "R0": 0.1},
                  "bounds": {"u_max": [u_max] * m}},
        "plant": {"kind": "linear", "uncertainty": kinds[(index // 3) % 3]},
        "initial": {"x0": r(x0), "x0_hat": r(x0)},
        "observer": {"design": "measured_state", "estimate": "none"},
        # hftpc's per-step solve budget: one step was measured at 49 s without it (n = 4,
        # state delay bounds [0, 2]: every step failed)
        "controllers": {"hftpc": {"fault_corners": False, "compensate": False,
                                  "time_limit_s": 1.0}},
        "metrics": {"band_abs": 0.02, "band_rel": 0.0},
    }
    if Ad is not None:
        mode["Ad"] = r(Ad)
        for v in mode["vertices"]:
            v["Ad"] = r(Ad)
        doc["model"]["delay"] = {"min": 0, "max": 1}
        doc["delay"] = {"kind": "random", "range": [0, 1]}
    return doc


def flow_yaml(doc: dict) -> str:
    """Two block levels, JSON (a YAML subset) below: ~50x faster than yaml.dump for matrices,
    and every second-level key keeps its own line for error messages."""
    import json

    lines = []
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"{k}:")
            lines += [f"  {k2}: {json.dumps(v2)}" for k2, v2 in v.items()]
        else:
            lines.append(f"{k}: {json.dumps(v)}")
    return "\n".join(lines) + "\n"


def generate_random_set(gen: GenerateIn, controllers: tuple[str, ...],
                        file: str) -> list[Problem]:
    """The `count` problems of a `generate:` block, reproducible from its seed alone."""
    children = np.random.SeedSequence(gen.seed).spawn(gen.count)
    delays = ("none", "state", "input")
    out = []
    for i, ss in enumerate(children):
        rng = np.random.default_rng(ss)
        n = int(rng.integers(gen.n[0], gen.n[1] + 1))
        m = int(rng.integers(gen.m[0], min(gen.m[1], n) + 1))
        L = int(rng.integers(gen.L[0], gen.L[1] + 1))
        delay = delays[i % 3]
        doc = random_problem(rng, i, n, m, L, delay, gen.steps)
        text = flow_yaml(doc)
        out.append(Problem(doc["name"], text, f"{file}#generate[{i}]",
                           f"generated: seed {gen.seed}, child {i} (testsets.random_problem)",
                           controllers, (), "",
                           {"n": n, "m": m, "L": L, "delay": delay,
                            "plant": doc["plant"]["uncertainty"]["kind"]}))
    return out


#: bytes of problem text per matrix entry of a generated problem (JSON, 6 decimals), measured
BYTES_PER_ENTRY = 12


def _check_generate_size(gen: GenerateIn, doc: SourceDoc) -> None:
    """A `generate:` block is estimated before anything is generated: the problems' text
    (count x (L + 1) vertices x (n + m)^2 entries at most) against the memory limit
    (loop/guards.py), so 10 000 problems of n = 200 are refused at once, not after minutes."""
    from hftpc_bench.loop.guards import MEMORY_LIMIT_ENV, memory_limit_bytes

    nx = gen.n[1] + gen.m[1]
    est = gen.count * (gen.L[1] + 1) * (nx * nx + nx * gen.m[1]) * BYTES_PER_ENTRY
    limit = memory_limit_bytes()
    if est > limit:
        raise doc.error(f"{gen.count} generated problems of up to n = {gen.n[1]}, m = "
                        f"{gen.m[1]}, L = {gen.L[1]} need an estimated {est / 1e9:.3g} GB for "
                        f"their text alone, beyond the limit of {limit / 1e9:g} GB (fewer or "
                        f"smaller problems, or set {MEMORY_LIMIT_ENV}; docs/bad-inputs.md)",
                        ("generate",), InputError)

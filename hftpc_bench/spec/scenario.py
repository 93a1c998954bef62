"""YAML scenario -> validated, frozen `Scenario`. Pydantic lives here only (the edge).

Every error names the file, the key path and the YAML line, and is an `InputError` (exit 2).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    FiniteFloat,
    ValidationError,
    field_validator,
)

from hftpc_bench.errors import DimensionError, InputError, ScenarioError
from hftpc_bench.model.records import (
    Bounds,
    ControllerModel,
    DelayBounds,
    DelaySequence,
    FaultEvent,
    HFTPCSettings,
    Membership,
    MetricSettings,
    Mode,
    NoiseSpec,
    ObserverSettings,
    OfflineSettings,
    ParameterDraw,
    PlantSpec,
    PolytopeDraw,
    QPMPCSettings,
    ReferenceSpec,
    RegionRule,
    RobustQPSettings,
    Scenario,
    SchedulePhase,
    SignalLabels,
    Switching,
    Vertex,
    frozen_array,
)
from hftpc_bench.model.systems import zoh
from hftpc_bench.spec.yaml_source import SourceDoc, format_path

NAMED_PLANTS = ("cart_pendulum", "hybrid_actuator_arm")
MATRIX_HINT = "a number, a list of numbers or a list of rows of numbers"
MAX_ENTRY = 1e12  # model matrices and weights: larger entries overflow ctrb/obsv/Riccati work
MAX_NAME = 100  # characters: the name becomes a directory name (most file systems: 255 bytes)
MAX_DESCRIPTION = 10_000  # characters: a description is a sentence or a paragraph
MAX_STEPS = 10_000_000  # the schema's cap on steps (file and --steps alike)


def _number(x: Any) -> float | None:
    """x as a float if it is a number (or a numeric string such as YAML's `1e-3`), else None."""
    if isinstance(x, bool):
        return None
    if isinstance(x, (int, float)):
        try:
            return float(x)
        except OverflowError:
            return None
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            return None
    return None


def _check_matrix(v: Any) -> Any:
    """A number, a list of numbers or a list of equally long rows of numbers (floats out);
    .inf/.nan pass here and are judged where the entry's meaning is known."""
    if _number(v) is not None:
        return _number(v)
    if isinstance(v, list):
        flat = [_number(x) for x in v]
        if all(f is not None for f in flat):
            return flat
        if all(isinstance(r, list) for r in v):
            rows = [[_number(x) for x in r] for r in v]
            if all(f is not None for r in rows for f in r):
                if len({len(r) for r in rows}) > 1:
                    raise ValueError("the rows have different lengths "
                                     f"({', '.join(str(len(r)) for r in rows)})")
                return rows
    raise ValueError(f"expected {MATRIX_HINT}")


def _not_bool(v: Any) -> Any:
    """YAML's true/false are not counts (pydantic would read `steps: true` as 1)."""
    if isinstance(v, bool):
        raise ValueError("expected an integer, not true/false")
    return v


# numbers where nan/inf make no sense are finite; matrices are checked entry by entry later
Number = FiniteFloat
Count = Annotated[int, BeforeValidator(_not_bool)]
MatrixIn = Annotated[Any, AfterValidator(_check_matrix)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class VertexIn(_Strict):
    A: MatrixIn | None = None
    B: MatrixIn | None = None
    Ad: MatrixIn | None = None


class ModeIn(_Strict):
    name: str | None = None
    A: MatrixIn
    B: MatrixIn
    C: MatrixIn
    Ad: MatrixIn | None = None
    E: MatrixIn | None = None
    c: MatrixIn | None = None
    vertices: list[VertexIn] | None = None


class DelayBoundsIn(_Strict):
    min: int = Field(0, ge=0)
    max: int = Field(0, ge=0)


class FaultBoundsIn(_Strict):
    loe_max: MatrixIn = 0.0


class WeightsIn(_Strict):
    Q0: MatrixIn
    R0: MatrixIn


class BoundsIn(_Strict):
    u_min: MatrixIn | None = None
    u_max: MatrixIn | None = None
    y_min: MatrixIn | None = None
    y_max: MatrixIn | None = None


class RegionIn(_Strict):
    mode: int = Field(ge=0)
    a: list[Number] | None = None  # hyperplane a . s <= b
    b: Number = 0.0
    index: int | None = Field(None, ge=0)  # shorthand: s[index] <op> value
    op: Literal["<=", "<", ">=", ">"] | None = None
    value: Number | None = None


class PhaseIn(_Strict):
    mode: int = Field(ge=0)
    duration: FiniteFloat = Field(gt=0)


class MembershipIn(_Strict):
    shape: Literal["sigmoid_band", "sigmoid", "gaussian", "triangle", "complement"]
    center: Number = 0.0
    slope: Number = 1.0
    width: Number = 1.0
    left: Number = -1.0
    right: Number = 1.0


class SwitchingIn(_Strict):
    kind: Literal["single", "regions", "schedule", "fuzzy"] = "single"
    signal: Literal["x", "y"] = "x"
    regions: list[RegionIn] = []
    default_mode: int = Field(0, ge=0)
    schedule: list[PhaseIn] = []
    repeat: bool = True
    premise_index: int = Field(0, ge=0)
    memberships: list[MembershipIn] = []


class SignalsIn(_Strict):
    """One label per state, input and output (model.names / model.units; optional)."""

    states: list[str] | None = None
    inputs: list[str] | None = None
    outputs: list[str] | None = None


class ModelIn(_Strict):
    time: Literal["discrete", "continuous"] = "discrete"
    modes: list[ModeIn] = Field(min_length=1)
    delay: DelayBoundsIn = DelayBoundsIn()
    faults: FaultBoundsIn = FaultBoundsIn()
    weights: WeightsIn
    bounds: BoundsIn = BoundsIn()
    tracked: list[int] = Field([0], min_length=1)
    switching: SwitchingIn = SwitchingIn()
    names: SignalsIn = SignalsIn()
    units: SignalsIn = SignalsIn()


class ParameterIn(_Strict):
    name: str = "p"
    draw: Literal["fixed", "per_step"] = "fixed"
    value: Number = 0.0
    range: list[Number] | None = None
    A_coeff: MatrixIn | None = None
    B_coeff: MatrixIn | None = None


class UncertaintyIn(_Strict):
    """plant.uncertainty: the true plant drawn over the polytope (models.PolytopeDraw)."""

    kind: Literal["fixed", "random", "switching", "adversarial"]
    source: Literal["model", "plant"] | None = None
    weights: list[Number] | None = None  # fixed
    concentration: FiniteFloat | None = Field(None, gt=0)  # random
    dwell: int | None = Field(None, ge=1)  # switching
    order: Literal["random", "cyclic"] | None = None  # switching


class PlantIn(_Strict):
    kind: Literal["linear", "cart_pendulum", "hybrid_actuator_arm"] = "linear"
    modes: list[ModeIn] | None = None
    parameter: ParameterIn | None = None
    uncertainty: UncertaintyIn | None = None
    parameters: dict[str, Number] = {}
    x_max: float = Field(1e6, gt=0)


class DelayIn(_Strict):
    kind: Literal["constant", "periodic", "random"] = "constant"
    value: int = Field(0, ge=0)
    sequence: list[int] = []
    range: list[int] | None = None


class FaultIn(_Strict):
    target: Literal["actuator", "sensor"]
    index: int = Field(0, ge=0)
    kind: Literal["loe", "bias", "drift", "loss_of_accuracy", "freeze", "intermittent"]
    onset: FiniteFloat = Field(ge=0)
    magnitude: FiniteFloat = 0.0
    end: FiniteFloat | None = None
    period: FiniteFloat = Field(1.0, gt=0)
    duty: FiniteFloat = Field(0.5, gt=0, le=1)
    overshoot: FiniteFloat = 0.0


class ReferenceIn(_Strict):
    kind: Literal["constant", "step", "sine", "raised_cosine", "phases"] = "constant"
    value: Number = 0.0
    final: Number = 0.0
    time: Number = 0.0
    amplitude: Number = 0.0
    frequency: Number = Field(0.0, ge=0)
    offset: Number = 0.0
    phase_values: list[Number] = []


class InitialIn(_Strict):
    x0: list[Number] | None = None
    x0_hat: list[Number] | None = None


class NoiseIn(_Strict):
    measurement_std: MatrixIn = 0.0
    process_std: MatrixIn = 0.0


class ObserverIn(_Strict):
    design: Literal["kalman", "poles", "lmi", "measured_state"] = "kalman"
    estimate: Literal["actuator", "sensor", "none"] = "actuator"
    poles: list[Number] = []
    process_cov_state: FiniteFloat = Field(1e-4, gt=0)
    process_cov_fault: FiniteFloat = Field(1e-2, gt=0)
    # one variance for every output, or one per output (a Kalman filter's V = diag)
    measurement_cov: FiniteFloat | list[FiniteFloat] = 1e-4
    decay_rate: FiniteFloat = Field(0.7, gt=0, lt=1)
    detection_threshold: FiniteFloat = Field(0.05, gt=0)
    detection_hold: Count = Field(3, ge=1)


class _ReblendIn(_Strict):
    """T-S models: the largest membership change for which a controller keeps what it
    computed from the blended model (qp-mpc: the prediction; hftpc: the target)."""

    reblend_tolerance: FiniteFloat = 1e-2  # models.*Settings

    @field_validator("reblend_tolerance")
    @classmethod
    def _non_negative_tolerance(cls, v: float) -> float:
        if v < 0:
            raise ValueError("reblend_tolerance must be >= 0 (the largest membership change "
                             "for which what was computed from the blended T-S model is "
                             "reused; 0 recomputes it every step)")
        return v


class QPMPCIn(_ReblendIn):
    horizon: Count = Field(20, ge=1, le=500)
    qp_solver: str = "daqp"
    du_weight: FiniteFloat = Field(0.0, ge=0)
    terminal: Literal["dare", "none"] = "dare"
    warm_start: bool = True
    time_limit_s: FiniteFloat | None = Field(None, gt=0)
    target: Literal["trajectory", "static", "auto"] = "auto"


class HFTPCIn(_ReblendIn):
    sdp_solver: str = "clarabel"
    fallback_solver: str | None = None
    delay_method: Literal["augmented", "lk"] = "augmented"
    delay_reduce: bool = True
    accept_certified_inaccurate: bool = True
    fault_corners: bool = True
    compensate: bool = True
    certificate_tol: FiniteFloat = Field(1e-6, gt=0)
    per_mode_remedy: bool = True
    time_limit_s: FiniteFloat | None = Field(None, gt=0)
    backend: Literal["auto", "direct", "cvxpy"] = "auto"
    target: Literal["trajectory", "static", "auto"] = "auto"


class OfflineIn(_ReblendIn):
    n_ellipsoids: Count = Field(40, ge=2, le=500)
    ratio: float = Field(0.9, gt=0, lt=1)
    sdp_solver: str = "clarabel"


class RobustQPIn(_Strict):
    horizon: int = Field(20, ge=1, le=500)
    robust_horizon: int = Field(1, ge=1, le=20)
    qp_solver: str = "daqp"
    du_weight: FiniteFloat = Field(0.0, ge=0)
    terminal: Literal["dare", "none"] = "dare"
    warm_start: bool = True
    max_scenarios: int = Field(512, ge=1, le=100_000)
    fault_corners: bool = True
    target: Literal["trajectory", "static", "auto"] = "auto"


class ControllersIn(_Strict):
    run: list[str] = Field(["hftpc", "qp-mpc"], min_length=1)
    hftpc: HFTPCIn = HFTPCIn()
    qp_mpc: QPMPCIn = Field(QPMPCIn(), alias="qp-mpc")
    hftpc_offline: OfflineIn = Field(OfflineIn(), alias="hftpc-offline")
    robust_qp_mpc: RobustQPIn = Field(RobustQPIn(), alias="robust-qp-mpc")


class MetricsIn(_Strict):
    band_abs: FiniteFloat = Field(0.02, ge=0)
    band_rel: FiniteFloat = Field(0.02, ge=0)
    tracked_output: int = Field(0, ge=0)


class ScenarioIn(_Strict):
    name: str = Field(max_length=MAX_NAME)
    description: str = Field("", max_length=MAX_DESCRIPTION)
    Ts: FiniteFloat
    steps: Count = Field(ge=1, le=MAX_STEPS)
    seed: Count = Field(0, ge=0)
    model: ModelIn
    plant: PlantIn = PlantIn()
    delay: DelayIn = DelayIn()
    faults: list[FaultIn] = []
    reference: list[ReferenceIn] | ReferenceIn = ReferenceIn()
    initial: InitialIn = InitialIn()
    noise: NoiseIn = NoiseIn()
    observer: ObserverIn = ObserverIn()
    controllers: ControllersIn = ControllersIn()
    metrics: MetricsIn = MetricsIn()
    sources: dict[str, str] = {}
    dissertation_table: dict[str, dict[str, str]] | None = None

    @field_validator("Ts")
    @classmethod
    def _positive_ts(cls, v: float) -> float:
        if not v > 0:
            raise ValueError("sample time Ts must be > 0")
        return v

    @field_validator("name")
    @classmethod
    def _usable_name(cls, v: str) -> str:
        return check_run_name(v)  # the name becomes a directory name (results/<name>-<time>)


def check_run_name(v: str) -> str:
    """A name that becomes one directory name: no separators, no '..', no control
    characters (a scenario's and a sweep's name alike)."""
    if not v.strip() or v.strip() in (".", "..") or any(
            c in v for c in "/\\:") or any(ord(c) < 32 for c in v):
        raise ValueError("the name must be non-empty, without '/', '\\', ':' or control "
                         "characters (it names the run directory)")
    return v


# ----------------------------------------------------------------------------------------


_TYPE_WORDS = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true/false"}
_ALIASES = {"qp_mpc": "qp-mpc", "hftpc_offline": "hftpc-offline",
            "robust_qp_mpc": "robust-qp-mpc"}
_TYPE_MESSAGES = {"model_type": "expected a mapping", "dict_type": "expected a mapping",
                  "list_type": "expected a list", "string_type": "expected a string",
                  "finite_number": "expected a finite number (not .nan or .inf)"}


def _is_branch_tag(part: Any) -> bool:
    """A union branch or validator name that pydantic puts into `loc` (not a key of the file)."""
    return isinstance(part, str) and ("[" in part or part in _TYPE_WORDS
                                      or (part[:1].isupper() and part.endswith("In")))


def _clean_loc(data: Any, loc: tuple) -> tuple[tuple, int | None, str | None]:
    """The key path of `loc` in the document; where (and which) the first branch tag was."""
    path: list = []
    node, present = data, True
    tag_at, tag = None, None
    for part in loc:
        key = part
        if isinstance(part, str) and isinstance(node, dict) and part not in node:
            key = _ALIASES.get(part, part)  # the file may use either spelling
        if present and isinstance(node, dict) and key in node:
            node = node[key]
            path.append(key if isinstance(key, str) else str(key))  # as the YAML text has it
        elif (present and isinstance(node, list) and isinstance(key, int)
              and 0 <= key < len(node)):
            node = node[key]
            path.append(key)
        elif _is_branch_tag(part):
            if tag_at is None:
                tag_at, tag = len(path), part
        else:
            path.append(key)
            present = False
    return tuple(path), tag_at, tag


def _branch_word(tag: str | None) -> str:
    if tag is None:
        return "a value"
    if tag.startswith("list["):
        return "a list"
    return _TYPE_WORDS.get(tag, "a mapping")


def _got(value: Any) -> str:
    if isinstance(value, dict):
        return " (got a mapping)"
    if isinstance(value, list):
        return " (got a list)"
    return "" if value is None else f" (got {value!r})"


def _pydantic_error(doc: SourceDoc, exc: ValidationError) -> ScenarioError:
    """The first validation error as one sentence at its key path (union branches folded)."""
    errors = exc.errors()
    cleaned = [_clean_loc(doc.data, tuple(e["loc"])) for e in errors]
    err, (path, tag_at, _) = errors[0], cleaned[0]
    if tag_at is not None:  # a union: report the branch that got furthest, or all branches
        root = path[:tag_at]
        group = [(e, c) for e, c in zip(errors, cleaned, strict=True)
                 if c[1] == tag_at and c[0][:tag_at] == root]
        err, (path, _, _) = max(group, key=lambda ec: len(ec[1][0]))
        if len(path) == len(root):
            words = list(dict.fromkeys(_branch_word(c[2]) for _, c in group))
            return doc.error("expected " + " or ".join(words) + _got(err.get("input")), path)
    msg = str(err["msg"])
    if err["type"] == "extra_forbidden":
        msg = f"unknown key '{path[-1]}'" + _did_you_mean(path)
    elif err["type"] == "missing":
        msg = f"missing required key '{path[-1]}'"
        typo = _typo_of_missing(doc.data, path)
        if typo:  # point at the typo's line
            return doc.error(f"{msg}; found '{typo}': did you mean '{path[-1]}'?",
                             (*path[:-1], typo))
    else:
        msg = _TYPE_MESSAGES.get(err["type"], msg.removeprefix("Value error, "))
        got = err.get("input")
        if not isinstance(got, (dict, list)) or err["type"].endswith(("_type", "_parsing")):
            msg += _got(got)
    return doc.error(msg, path)


_KNOWN_KEYS = {f for m in (ScenarioIn, ModelIn, ModeIn, PlantIn, ControllersIn, QPMPCIn, HFTPCIn,
                           OfflineIn, ObserverIn, FaultIn, ReferenceIn, SwitchingIn, MetricsIn,
                           BoundsIn, WeightsIn, DelayIn, InitialIn, NoiseIn, SignalsIn,
                           UncertaintyIn, RobustQPIn)
               for f in m.model_fields} | {"qp-mpc", "hftpc-offline", "robust-qp-mpc"}


def _typo_of_missing(data: Any, path: tuple) -> str | None:
    """A key beside the missing one that looks like a typo of it (`stepz:` for `steps`)."""
    import difflib

    for part in path[:-1]:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    if not isinstance(data, dict):
        return None
    strays = [str(k) for k in data if str(k) not in _KNOWN_KEYS]
    close = difflib.get_close_matches(str(path[-1]), strays, n=1, cutoff=0.75)
    return close[0] if close else None


def _did_you_mean(path: tuple) -> str:
    import difflib

    key = str(path[-1])
    close = difflib.get_close_matches(key, sorted(_KNOWN_KEYS), n=1, cutoff=0.75)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _norm(x: np.ndarray) -> float:
    """Euclidean norm without overflow warnings for huge entries."""
    big = float(np.abs(x).max()) if x.size else 0.0
    return 0.0 if big == 0.0 else big * float(np.linalg.norm(x / big))


def _as_array(doc: SourceDoc, value: Any, path: tuple, what: str) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise doc.error(f"{what}: expected {MATRIX_HINT} (rows of equal length)", path,
                        DimensionError) from None


def _finite_matrix(doc: SourceDoc, value: Any, path: tuple, shape: tuple[int, int] | None = None,
                   what: str = "matrix") -> np.ndarray:
    arr = _as_array(doc, value, path, what)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1) if shape is None or shape[0] == 1 else arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise doc.error(f"{what} must be a list of rows", path, DimensionError)
    if not np.all(np.isfinite(arr)):
        raise doc.error(f"{what} has non-finite entries (nan/inf)", path)
    if arr.size and float(np.abs(arr).max()) > MAX_ENTRY:
        raise doc.error(f"{what} has an entry of magnitude {float(np.abs(arr).max()):.3g}; "
                        f"entries beyond {MAX_ENTRY:.0e} overflow the design computations "
                        "(rescale the units)", path)
    if shape is not None and arr.shape != shape:
        raise doc.error(f"incompatible dimensions of {what}; expected {shape} but found "
                        f"{arr.shape}", path, DimensionError)
    return arr


def _vector(doc: SourceDoc, value: Any, path: tuple, size: int, what: str,
            allow_inf: bool = False) -> np.ndarray:
    arr = _as_array(doc, value, path, what).ravel()
    if arr.size == 1 and size != 1:
        arr = np.full(size, arr[0])
    if arr.size != size:
        raise doc.error(f"{what} must have {size} entries, found {arr.size}", path,
                        DimensionError)
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        raise doc.error(f"{what} has non-finite entries", path)
    return arr


def _square_weight(doc: SourceDoc, value: Any, path: tuple, size: int, name: str,
                   definite: bool) -> np.ndarray:
    arr = _as_array(doc, value, path, name)
    if arr.ndim == 0 or (arr.ndim == 1 and arr.size == 1):
        arr = float(arr.ravel()[0]) * np.eye(size)
    elif arr.ndim == 1 and arr.size == size:
        arr = np.diag(arr)
    arr = _finite_matrix(doc, arr, path, (size, size), name)
    if not np.allclose(arr, arr.T, atol=1e-10 * max(1.0, np.abs(arr).max())):
        raise doc.error(f"{name} must be symmetric", path)
    eig = np.linalg.eigvalsh(arr)
    if definite and eig.min() <= 0:
        raise doc.error(f"{name} must be positive definite (smallest eigenvalue {eig.min():.3g})",
                        path)
    if not definite and eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        raise doc.error(f"{name} must be positive semidefinite (smallest eigenvalue "
                        f"{eig.min():.3g})", path)
    return arr


def _build_mode(doc: SourceDoc, spec: ModeIn, path: tuple, i: int, time: str, Ts: float,
                dims: tuple[int, int, int] | None) -> Mode:
    A = _finite_matrix(doc, spec.A, path + ("A",), None, "A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise doc.error(f"A must be square; found {A.shape}", path + ("A",), DimensionError)
    if dims is not None and n != dims[0]:
        raise doc.error(f"mode {i} has {n} states but mode 0 has {dims[0]}", path + ("A",),
                        DimensionError)
    B = _finite_matrix(doc, spec.B, path + ("B",), None, "B")
    if B.ndim == 2 and B.shape[0] == 1 and n != 1:
        B = B.reshape(-1, 1)
    if B.shape[0] != n:
        raise doc.error(f"incompatible dimensions of B; expected ({n}, m) but found {B.shape}",
                        path + ("B",), DimensionError)
    m = B.shape[1]
    C = _finite_matrix(doc, spec.C, path + ("C",), None, "C")
    if C.shape[1] != n:
        raise doc.error(f"incompatible dimensions of C; expected (p, {n}) but found {C.shape}",
                        path + ("C",), DimensionError)
    p = C.shape[0]
    if dims is not None and (m, p) != dims[1:]:
        raise doc.error(f"mode {i} has {m} inputs and {p} outputs; mode 0 has {dims[1]} and "
                        f"{dims[2]}", path, DimensionError)
    Ad = (np.zeros((n, n)) if spec.Ad is None
          else _finite_matrix(doc, spec.Ad, path + ("Ad",), (n, n), "Ad"))
    E = B.copy() if spec.E is None else _finite_matrix(doc, spec.E, path + ("E",), None, "E")
    if E.shape != (n, m):
        raise doc.error(f"incompatible dimensions of E; expected ({n}, {m}) (actuator fault "
                        f"distribution) but found {E.shape}", path + ("E",), DimensionError)
    c = np.zeros(n) if spec.c is None else _vector(doc, spec.c, path + ("c",), n, "c")
    verts_in = spec.vertices or [VertexIn()]
    raw_vertices = []
    for j, v in enumerate(verts_in):
        vp = path + ("vertices", j)
        Av = A if v.A is None else _finite_matrix(doc, v.A, vp + ("A",), (n, n), "vertex A")
        Bv = B if v.B is None else _finite_matrix(doc, np.array(v.B, float).reshape(n, -1)
                                                  if np.size(v.B) == n * m else v.B,
                                                  vp + ("B",), (n, m), "vertex B")
        Adv = Ad if v.Ad is None else _finite_matrix(doc, v.Ad, vp + ("Ad",), (n, n),
                                                     "vertex Ad")
        raw_vertices.append((Av, Bv, Adv))
    if time == "continuous":
        # the delayed state x(t - d Ts) is held over a sample like an input (that is what the
        # plants do), so Ad is discretised exactly as an input matrix
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked below
            A_d, B_d, c_d = zoh(A, B, Ts, c)
            _, E_d, _ = zoh(A, E, Ts)
            _, Ad_d, _ = zoh(A, Ad, Ts)
            verts = []
            for Av, Bv, Adv in raw_vertices:
                Avd, Bvd, _ = zoh(Av, Bv, Ts)
                _, Advd, _ = zoh(Av, Adv, Ts)
                verts.append(Vertex(frozen_array(Avd), frozen_array(Bvd), frozen_array(Advd)))
        A, B, E, c, Ad = A_d, B_d, E_d, c_d, Ad_d
        mats = [A, B, E, c, Ad] + [np.asarray(x) for v in verts for x in (v.A, v.B, v.Ad)]
        if not all(np.all(np.isfinite(x)) for x in mats):
            raise doc.error(f"the zero-order-hold discretisation at Ts = {Ts:g} s overflows "
                            "(entries too large for this sample time)", path + ("A",))
    else:
        verts = [Vertex(frozen_array(a), frozen_array(b), frozen_array(d))
                 for a, b, d in raw_vertices]
    return Mode(spec.name or f"mode{i + 1}", frozen_array(A), frozen_array(B), frozen_array(C),
                frozen_array(Ad), frozen_array(E), frozen_array(c), tuple(verts))


def _build_modes(doc, specs, path, time, Ts) -> tuple[Mode, ...]:
    modes: list[Mode] = []
    for i, spec in enumerate(specs):
        dims = (modes[0].n, modes[0].m, modes[0].p) if modes else None
        modes.append(_build_mode(doc, spec, path + (i,), i, time, Ts, dims))
    return tuple(modes)


def _membership(spec: MembershipIn) -> Membership:
    return Membership(spec.shape, float(spec.center), float(spec.slope), float(spec.width),
                      float(spec.left), float(spec.right))


def _build_switching(doc, sw: SwitchingIn, n_modes: int, n: int, p: int) -> Switching:
    base = ("model", "switching")
    sig_dim = n if sw.signal == "x" else p

    def check_mode(mode: int, path: tuple) -> None:
        if mode >= n_modes:
            raise doc.error(f"mode {mode} does not exist (the model has {n_modes} modes, "
                            f"numbered from 0)", path)

    check_mode(sw.default_mode, base + ("default_mode",))
    regions = []
    for i, r in enumerate(sw.regions):
        rp = base + ("regions", i)
        check_mode(r.mode, rp + ("mode",))
        if r.a is not None:
            a = _vector(doc, r.a, rp + ("a",), sig_dim, "region normal a")
            b = float(r.b)
        elif r.index is not None and r.op is not None and r.value is not None:
            if r.index >= sig_dim:
                raise doc.error(f"index {r.index} out of range for signal '{sw.signal}' of size "
                                f"{sig_dim}", rp + ("index",))
            a = np.zeros(sig_dim)
            sign = 1.0 if r.op in ("<=", "<") else -1.0
            a[r.index] = sign
            b = sign * float(r.value)
        else:
            raise doc.error("a region needs either 'a' and 'b' (a . s <= b) or 'index', 'op' and "
                            "'value'", rp)
        regions.append(RegionRule(r.mode, frozen_array(a), b))
    for i, ph in enumerate(sw.schedule):
        check_mode(ph.mode, base + ("schedule", i, "mode"))
    if sw.kind == "regions" and not regions:
        raise doc.error("switching kind 'regions' needs at least one region", base + ("regions",))
    if sw.kind == "schedule" and not sw.schedule:
        raise doc.error("switching kind 'schedule' needs phases", base + ("schedule",))
    for i, mb in enumerate(sw.memberships):
        if mb.shape == "gaussian" and not mb.width > 0:
            raise doc.error(f"a gaussian membership needs width > 0 (got {mb.width:g})",
                            base + ("memberships", i, "width"))
        if mb.shape == "triangle" and not mb.left <= mb.center <= mb.right:
            raise doc.error("a triangle membership needs left <= center <= right",
                            base + ("memberships", i))
    mems = tuple(_membership(m) for m in sw.memberships)
    if sw.kind == "fuzzy":
        if len(mems) != n_modes:
            raise doc.error(f"fuzzy switching needs one membership per mode ({n_modes}), found "
                            f"{len(mems)}", base + ("memberships",))
        if sw.premise_index >= n:
            raise doc.error(f"premise_index {sw.premise_index} out of range for {n} states",
                            base + ("premise_index",))
        from hftpc_bench.model.switching import membership_values

        grid = np.linspace(-10, 10, 2001)
        vals = np.array([membership_values(mems, z) for z in grid])
        if np.any(vals < -1e-9) or np.max(np.abs(vals.sum(axis=1) - 1.0)) > 1e-6:
            worst = float(grid[np.argmax(np.abs(vals.sum(axis=1) - 1.0))])
            raise doc.error(f"memberships must be >= 0 and sum to one (they do not at "
                            f"z = {worst:.3g}); use shape 'complement' for the last rule",
                            base + ("memberships",))
    if sw.kind == "single" and n_modes > 1:
        raise doc.error(f"the model has {n_modes} modes but switching kind is 'single'; choose "
                        "'regions', 'schedule' or 'fuzzy'", base + ("kind",))
    return Switching(sw.kind, sw.signal, tuple(regions), sw.default_mode,
                     tuple(SchedulePhase(ph.mode, ph.duration) for ph in sw.schedule),
                     sw.repeat, sw.premise_index, mems)


def _bounds(doc, b: BoundsIn, m: int, p: int) -> Bounds:
    base = ("model", "bounds")

    def vec(v, key, size, default):
        if v is None:
            return np.full(size, default)
        return _vector(doc, v, base + (key,), size, key, allow_inf=True)

    u_max = vec(b.u_max, "u_max", m, np.inf)
    u_min = vec(b.u_min, "u_min", m, -np.inf) if b.u_min is not None else -u_max
    y_max = vec(b.y_max, "y_max", p, np.inf)
    y_min = vec(b.y_min, "y_min", p, -np.inf) if b.y_min is not None else -y_max
    for lo, hi, key in ((u_min, u_max, "u_min"), (y_min, y_max, "y_min")):
        if np.any(lo > hi):
            raise doc.error(f"bounds with min > max ({lo.tolist()} > {hi.tolist()})",
                            base + (key,))
    return Bounds(*(frozen_array(v) for v in (u_min, u_max, y_min, y_max)))


def _plant(doc, sc: ScenarioIn, model: ControllerModel) -> PlantSpec:
    pl = sc.plant
    base = ("plant",)
    n, m = model.n, model.m
    if pl.kind == "linear":
        if pl.parameters:
            raise doc.error("'parameters' is for named plants; a linear plant takes 'modes' and "
                            "'parameter'", base + ("parameters",))
        if pl.modes is not None:
            modes = _build_modes(doc, pl.modes, base + ("modes",), sc.model.time, sc.Ts)
            if len(modes) != len(model.modes):
                raise doc.error(f"the plant has {len(modes)} modes but the model has "
                                f"{len(model.modes)}", base + ("modes",), DimensionError)
            if (modes[0].n, modes[0].m, modes[0].p) != (n, m, model.p):
                raise doc.error("plant dimensions differ from the model's", base + ("modes",),
                                DimensionError)
        else:
            modes = model.modes
        param = None
        if pl.parameter is not None:
            pp = pl.parameter
            pb = base + ("parameter",)
            if pp.range is not None and len(pp.range) != 2:
                raise doc.error("range must be [low, high]", pb + ("range",))
            lo, hi = (float(pp.value), float(pp.value)) if pp.range is None else map(float,
                                                                                   pp.range)
            if lo > hi:
                raise doc.error("range with low > high", pb + ("range",))
            if pp.draw == "per_step" and pp.range is None:
                raise doc.error("a per_step parameter needs a range", pb + ("range",))
            Ac = (np.zeros((n, n)) if pp.A_coeff is None
                  else _finite_matrix(doc, pp.A_coeff, pb + ("A_coeff",), (n, n), "A_coeff"))
            Bc = (np.zeros((n, m)) if pp.B_coeff is None
                  else _finite_matrix(doc, pp.B_coeff, pb + ("B_coeff",), (n, m), "B_coeff"))
            if sc.model.time == "continuous":
                raise doc.error("parameter draws are defined on discrete models only", pb)
            param = ParameterDraw(pp.name, pp.draw, float(pp.value), lo, hi, frozen_array(Ac),
                                  frozen_array(Bc))
        unc = _uncertainty(doc, pl, model, modes, param)
        return PlantSpec("linear", modes, param, {}, (), pl.x_max, unc)
    from hftpc_bench.world.plants import named_plant_parameters

    if pl.uncertainty is not None:
        raise doc.error("'uncertainty' (the plant drawn over the polytope) is for linear plants",
                        base + ("uncertainty",))
    try:
        params = named_plant_parameters(pl.kind, dict(pl.parameters), n, m)
    except InputError as exc:
        raise doc.error(exc.detail, base + ("parameters",)) from None
    return PlantSpec(pl.kind, (), None, params, tuple(md.Ad for md in model.modes), pl.x_max)


_UNCERTAINTY_KEYS = {"fixed": {"weights"}, "random": {"concentration"},
                     "switching": {"dwell", "order"}, "adversarial": set()}


def _uncertainty(doc, pl: PlantIn, model: ControllerModel, modes: tuple[Mode, ...],
                 param: ParameterDraw | None) -> PolytopeDraw | None:
    """plant.uncertainty checked against the vertices it draws over; plant.modes[].vertices
    are refused unless it uses them (they would be silently ignored otherwise)."""
    base = ("plant", "uncertainty")
    own = [i for i, md in enumerate(pl.modes or []) if md.vertices]
    u = pl.uncertainty
    if u is None:
        if own:
            raise doc.error("plant vertices are used only by 'plant.uncertainty' (the true plant "
                            "drawn over them); add it or remove the vertices",
                            ("plant", "modes", own[0], "vertices"))
        return None
    if param is not None:
        raise doc.error("give either 'parameter' (A + p A_coeff) or 'uncertainty' (the "
                        "polytope), not both", base)
    for key in ("weights", "concentration", "dwell", "order"):
        if getattr(u, key) is not None and key not in _UNCERTAINTY_KEYS[u.kind]:
            raise doc.error(f"'{key}' is not used by uncertainty kind '{u.kind}' (it takes "
                            f"{', '.join(sorted(_UNCERTAINTY_KEYS[u.kind])) or 'no options'})",
                            base + (key,))
    source = u.source or ("plant" if own else "model")
    if source == "plant":
        if pl.modes is None or len(own) != len(pl.modes):
            raise doc.error("source 'plant' needs 'vertices' in every plant mode", base
                            + ("source",) if u.source else base)
        verts = tuple(md.vertices for md in modes)
    else:
        if own:
            raise doc.error("source 'model' draws over the model's vertices; the plant's own "
                            "vertices would be ignored", ("plant", "modes", own[0], "vertices"))
        verts = tuple(md.vertices for md in model.modes)
    counts = {len(v) for v in verts}
    if len(counts) != 1:
        raise doc.error(f"every mode needs the same number of vertices to draw one weight "
                        f"vector (found {sorted(counts)})", base)
    L = counts.pop()
    weights: tuple[float, ...] = ()
    if u.kind == "fixed":
        if u.weights is None or len(u.weights) != L:
            raise doc.error(f"kind 'fixed' needs 'weights' with one entry per vertex ({L})",
                            base + ("weights",))
        w = np.array(u.weights, float)
        if np.any(w < 0) or abs(w.sum() - 1.0) > 1e-9:
            raise doc.error("weights must be >= 0 and sum to one (a convex combination)",
                            base + ("weights",))
        weights = tuple(float(v) for v in w)
    return PolytopeDraw(u.kind, source, weights,
                        1.0 if u.concentration is None else float(u.concentration),
                        1 if u.dwell is None else int(u.dwell),
                        u.order or "random", verts)


def _delay(doc, d: DelayIn, bounds: DelayBounds) -> DelaySequence:
    base = ("delay",)
    if d.kind == "constant":
        values = [d.value]
        seq = DelaySequence("constant", d.value)
    elif d.kind == "periodic":
        if not d.sequence:
            raise doc.error("a periodic delay needs a non-empty 'sequence'", base + ("sequence",))
        if min(d.sequence) < 0:
            raise doc.error("delays must be >= 0", base + ("sequence",))
        values = d.sequence
        seq = DelaySequence("periodic", 0, tuple(d.sequence))
    else:
        if d.range is None or len(d.range) != 2:
            raise doc.error("a random delay needs 'range: [low, high]'", base + ("range",))
        lo, hi = d.range
        if lo > hi or lo < 0:
            raise doc.error(f"delay range [{lo}, {hi}] must have 0 <= low <= high",
                            base + ("range",))
        values = [lo, hi]
        seq = DelaySequence("random", 0, (), lo, hi)
    if bounds.d_max == 0 and max(values) > 0:
        raise doc.error("the plant is delayed but the model's delay bounds are [0, 0]; set "
                        "model.delay.max", base)
    if min(values) < bounds.d_min or max(values) > bounds.d_max:
        raise doc.error(f"applied delays {min(values)}..{max(values)} lie outside the model's "
                        f"bounds [{bounds.d_min}, {bounds.d_max}]", base)
    return seq


def _faults(doc, sc: ScenarioIn, m: int, p: int) -> tuple[FaultEvent, ...]:
    out = []
    t_end = sc.steps * sc.Ts
    for i, f in enumerate(sc.faults):
        fp = ("faults", i)
        size = m if f.target == "actuator" else p
        if f.index >= size:
            what = "actuators" if f.target == "actuator" else "sensors"
            raise doc.error(f"{f.target} {f.index} does not exist: the system has {size} "
                            f"{what} (numbered from 0)", fp + ("index",))
        if f.target == "actuator" and f.kind in ("loss_of_accuracy", "freeze"):
            raise doc.error(f"fault kind '{f.kind}' applies to sensors", fp + ("kind",))
        if f.target == "sensor" and f.kind == "loe":
            raise doc.error("a sensor's loss is 'loss_of_accuracy'; 'loe' is for actuators",
                            fp + ("kind",))
        if f.onset >= t_end:
            raise doc.error(f"onset {f.onset} s is past the end of the run ({t_end:g} s)",
                            fp + ("onset",))
        if f.end is not None and f.end <= f.onset:
            raise doc.error("fault end must be after its onset", fp + ("end",))
        if f.kind in ("loe", "loss_of_accuracy") and not 0 <= f.magnitude <= 1:
            raise doc.error(f"a loss of effectiveness/accuracy is a fraction in [0, 1]; got "
                            f"{f.magnitude}", fp + ("magnitude",))
        out.append(FaultEvent(f.target, f.index, f.kind, float(f.onset), float(f.magnitude),
                              float("inf") if f.end is None else float(f.end), float(f.period),
                              float(f.duty), float(f.overshoot)))
    return tuple(out)


def _references(doc, sc: ScenarioIn, tracked: tuple[int, ...], n_phases: int):
    refs = sc.reference if isinstance(sc.reference, list) else [sc.reference]
    if len(refs) != len(tracked):
        raise doc.error(f"{len(tracked)} tracked output(s) need {len(tracked)} reference(s), found "
                        f"{len(refs)}", ("reference",), DimensionError)
    out = []
    for i, r in enumerate(refs):
        if r.kind == "phases" and len(r.phase_values) != n_phases:
            path = ("reference", i, "phase_values") if isinstance(sc.reference, list) else (
                "reference", "phase_values")
            raise doc.error(f"phase_values needs one value per schedule phase ({n_phases})", path)
        rp = ("reference", i) if isinstance(sc.reference, list) else ("reference",)
        for key in ("value", "final", "amplitude", "offset"):
            if abs(getattr(r, key)) > MAX_ENTRY:
                raise doc.error(f"a reference {key} of magnitude {abs(getattr(r, key)):.3g} is "
                                f"beyond {MAX_ENTRY:g} (the tracking errors and metrics "
                                "overflow; rescale the units)", rp + (key,))
        if any(abs(v) > MAX_ENTRY for v in r.phase_values):
            raise doc.error(f"a phase value beyond {MAX_ENTRY:g} (rescale the units)",
                            rp + ("phase_values",))
        if r.kind in ("sine", "raised_cosine") and r.frequency > 0.5 / sc.Ts:
            raise doc.error(f"frequency {r.frequency:g} Hz is above the Nyquist frequency "
                            f"1/(2 Ts) = {0.5 / sc.Ts:g} Hz of the sampled reference",
                            rp + ("frequency",))
        out.append(ReferenceSpec(r.kind, float(r.value), float(r.final), float(r.time),
                                 float(r.amplitude), float(r.frequency), float(r.offset),
                                 tuple(float(v) for v in r.phase_values)))
    return tuple(out)


def _known_solver_names(doc: SourceDoc, sc: ScenarioIn) -> None:
    from hftpc_bench.backends.qp import check_qp_solver
    from hftpc_bench.backends.sdp import check_sdp_solver
    from hftpc_bench.model.records import CONTROLLER_NAMES

    for i, name in enumerate(sc.controllers.run):
        if name not in CONTROLLER_NAMES:
            raise doc.error(f"unknown controller '{name}'; known: {', '.join(CONTROLLER_NAMES)}",
                            ("controllers", "run", i))
        if name in sc.controllers.run[:i]:
            raise doc.error(f"controller '{name}' is listed twice", ("controllers", "run", i))
    for path, name, check in (
        (("controllers", "qp-mpc", "qp_solver"), sc.controllers.qp_mpc.qp_solver, check_qp_solver),
        (("controllers", "hftpc", "sdp_solver"), sc.controllers.hftpc.sdp_solver, check_sdp_solver),
        (("controllers", "hftpc-offline", "sdp_solver"), sc.controllers.hftpc_offline.sdp_solver,
         check_sdp_solver),
        (("controllers", "robust-qp-mpc", "qp_solver"), sc.controllers.robust_qp_mpc.qp_solver,
         check_qp_solver),
    ):
        try:
            check(name)
        except InputError as exc:
            raise doc.error(exc.detail, path) from None
    if sc.controllers.hftpc.fallback_solver:
        try:
            check_sdp_solver(sc.controllers.hftpc.fallback_solver)
        except InputError as exc:
            raise doc.error(exc.detail, ("controllers", "hftpc", "fallback_solver")) from None


def scenario_from_doc(doc: SourceDoc) -> Scenario:
    """Validate a parsed document and build the frozen `Scenario`."""
    if not isinstance(doc.data, dict):
        raise ScenarioError("a scenario must be a mapping of keys (name, Ts, model, ...)",
                            file=doc.file, line=1)
    try:
        sc = ScenarioIn.model_validate(doc.data)
    except ValidationError as exc:
        raise _pydantic_error(doc, exc) from None
    mi = sc.model
    if not np.isfinite(sc.steps * sc.Ts):
        raise doc.error(f"steps x Ts = {sc.steps} x {sc.Ts:g} s is not a finite duration",
                        ("Ts",))
    modes = _build_modes(doc, mi.modes, ("model", "modes"), mi.time, sc.Ts)
    n, m, p = modes[0].n, modes[0].m, modes[0].p
    if mi.delay.min > mi.delay.max:
        raise doc.error(f"delay bounds with min {mi.delay.min} > max {mi.delay.max}",
                        ("model", "delay", "min"))
    delay_bounds = DelayBounds(mi.delay.min, mi.delay.max)
    loe = _vector(doc, mi.faults.loe_max, ("model", "faults", "loe_max"), m, "loe_max")
    if np.any(loe < 0) or np.any(loe >= 1):
        raise doc.error("loe_max entries must lie in [0, 1)", ("model", "faults", "loe_max"))
    Q0 = _square_weight(doc, mi.weights.Q0, ("model", "weights", "Q0"), n, "Q0", definite=False)
    R0 = _square_weight(doc, mi.weights.R0, ("model", "weights", "R0"), m, "R0", definite=True)
    bounds = _bounds(doc, mi.bounds, m, p)
    for i, idx in enumerate(mi.tracked):
        if not 0 <= idx < p:
            raise doc.error(f"tracked output {idx} does not exist (the system has {p} outputs)",
                            ("model", "tracked", i))
    if len(set(mi.tracked)) != len(mi.tracked):
        raise doc.error("tracked outputs repeat", ("model", "tracked"))
    if len(mi.tracked) > m:
        raise doc.error(f"{len(mi.tracked)} tracked outputs but only {m} inputs",
                        ("model", "tracked"))
    switching = _build_switching(doc, mi.switching, len(modes), n, p)
    model = ControllerModel(sc.Ts, modes, delay_bounds, frozen_array(loe), frozen_array(Q0),
                            frozen_array(R0), bounds, tuple(mi.tracked), switching)
    plant = _plant(doc, sc, model)
    delay = _delay(doc, sc.delay, delay_bounds)
    faults = _faults(doc, sc, m, p)
    n_phases = len(switching.schedule)
    references = _references(doc, sc, model.tracked, n_phases)
    x0 = np.zeros(n) if sc.initial.x0 is None else _vector(doc, sc.initial.x0,
                                                           ("initial", "x0"), n, "x0")
    if plant.kind == "linear" and plant.modes and len(x0) != plant.modes[0].n:
        raise doc.error("x0 dimension differs from the plant's", ("initial", "x0"))
    if _norm(x0) > plant.x_max:
        raise doc.error(f"the initial state has norm {_norm(x0):.3g}, beyond the "
                        f"divergence bound plant.x_max = {plant.x_max:g}", ("initial", "x0"))
    x0_hat = np.zeros(n) if sc.initial.x0_hat is None else _vector(
        doc, sc.initial.x0_hat, ("initial", "x0_hat"), n, "x0_hat")
    if _norm(x0_hat) > plant.x_max:
        raise doc.error(f"the initial estimate has norm {_norm(x0_hat):.3g}, "
                        f"beyond the divergence bound plant.x_max = {plant.x_max:g}",
                        ("initial", "x0_hat"))
    noise = NoiseSpec(
        frozen_array(_vector(doc, sc.noise.measurement_std, ("noise", "measurement_std"), p,
                             "measurement_std")),
        frozen_array(_vector(doc, sc.noise.process_std, ("noise", "process_std"), n,
                             "process_std")))
    if np.any(noise.measurement_std < 0) or np.any(noise.process_std < 0):
        raise doc.error("noise standard deviations must be >= 0", ("noise",))
    ob = sc.observer
    mcov = ob.measurement_cov
    if isinstance(mcov, list) and len(mcov) != p:
        raise doc.error(f"observer.measurement_cov has {len(mcov)} entries; the model has {p} "
                        "outputs (or give one number for all)", ("observer", "measurement_cov"),
                        DimensionError)
    if np.any(np.asarray(mcov, float) <= 0):
        raise doc.error("observer.measurement_cov must be > 0 (a variance per output)",
                        ("observer", "measurement_cov"))
    mcov = tuple(float(v) for v in mcov) if isinstance(mcov, list) else float(mcov)
    if ob.design == "poles" and ob.poles:
        n_aug = n + {"actuator": m, "sensor": p}.get(ob.estimate, 0)
        if len(ob.poles) != n_aug:
            raise doc.error(f"observer design 'poles' needs {n_aug} poles (the augmented state "
                            f"with estimate '{ob.estimate}'), found {len(ob.poles)}",
                            ("observer", "poles"), DimensionError)
        worst = max(ob.poles.count(v) for v in ob.poles)
        if worst > p:
            raise doc.error(f"a pole repeated {worst} times cannot be placed with {p} "
                            "output(s)", ("observer", "poles"))
    if ob.design == "measured_state":
        if ob.estimate != "none":
            raise doc.error("observer design 'measured_state' estimates no faults; set "
                            "observer.estimate: none", ("observer", "estimate"))
        for i, md in enumerate(model.modes):
            if np.linalg.matrix_rank(md.C) < n:
                raise doc.error(f"observer design 'measured_state' needs the whole state "
                                f"measured, but C has rank {np.linalg.matrix_rank(md.C)} < {n}",
                                ("model", "modes", i, "C"))
    if not 0 <= sc.metrics.tracked_output < len(model.tracked):
        raise doc.error(f"metrics.tracked_output indexes the tracked outputs (0..."
                        f"{len(model.tracked) - 1})", ("metrics", "tracked_output"))
    _known_solver_names(doc, sc)
    labels = _labels(doc, sc.model, model)
    canonical = json.dumps(_without_labels(doc.data), sort_keys=True, default=str).encode()
    h = hashlib.sha256(canonical).hexdigest()[:16]
    c = sc.controllers
    scenario = Scenario(
        name=sc.name,
        description=sc.description,
        source_file=doc.file,
        content_hash=h,
        Ts=float(sc.Ts),
        steps=int(sc.steps),
        seed=int(sc.seed),
        model=model,
        plant=plant,
        delay=delay,
        faults=faults,
        references=references,
        x0=frozen_array(x0),
        x0_hat=frozen_array(x0_hat),
        noise=noise,
        observer=ObserverSettings(ob.design, ob.estimate, tuple(float(v) for v in ob.poles),
                                  ob.process_cov_state, ob.process_cov_fault, mcov,
                                  ob.decay_rate, ob.detection_threshold, ob.detection_hold),
        qp_mpc=QPMPCSettings(**c.qp_mpc.model_dump()),
        hftpc=HFTPCSettings(**c.hftpc.model_dump()),
        offline=OfflineSettings(**c.hftpc_offline.model_dump()),
        metrics=MetricSettings(**sc.metrics.model_dump()),
        controllers=tuple(c.run),
        annotations={"sources": dict(sc.sources),
                     "dissertation_table": sc.dissertation_table},
        labels=labels,
        robust_qp=RobustQPSettings(**c.robust_qp_mpc.model_dump()),
    )
    from hftpc_bench.loop.guards import message, too_large

    try:
        big = too_large(scenario, scenario.controllers, scenario.steps)
    except InputError as exc:
        raise InputError(exc.detail, file=doc.file, key=exc.key) from None
    if big is not None:
        raise doc.error(message(*big), big[0].key)
    return scenario


def _labels(doc: SourceDoc, mi: ModelIn, model: ControllerModel) -> SignalLabels:
    """model.names / model.units: one entry per state, input and output when given."""
    sizes = {"states": model.n, "inputs": model.m, "outputs": model.p}
    out: dict[str, dict[str, tuple[str, ...]]] = {"names": {}, "units": {}}
    for key in ("names", "units"):
        given = getattr(mi, key)
        for kind, size in sizes.items():
            vals = getattr(given, kind)
            if vals is None:
                continue
            if len(vals) != size:
                raise doc.error(f"{len(vals)} {key} for {size} {kind}; give one per "
                                f"{kind[:-1]}", ("model", key, kind), DimensionError)
            out[key][kind] = tuple(str(v) for v in vals)
    return SignalLabels(**out)


def _without_labels(data: Any) -> Any:
    """The document without model.names / model.units: labels change no result, so they do
    not change the content hash either."""
    if not isinstance(data, dict) or not isinstance(data.get("model"), dict):
        return data
    model = {k: v for k, v in data["model"].items() if k not in ("names", "units")}
    return {**data, "model": model}


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file (raises `InputError` with file/key/line).

    `path` is a file, or the name of a shipped scenario (``hybrid_arm``,
    ``validation/kothare1996_angular``) when no such file exists."""
    return scenario_from_doc(SourceDoc.from_path(resolve_shipped(path, "scenarios")))


def load_scenario_text(text: str, file: str = "<string>") -> Scenario:
    return scenario_from_doc(SourceDoc(text, file))


__all__ = ["load_scenario", "load_scenario_text", "scenario_from_doc", "format_path",
           "NAMED_PLANTS"]


def override_settings(sc: Scenario, *, qp_solver: str | None = None,
                      sdp_solver: str | None = None, horizon: int | None = None,
                      controllers: list[str] | None = None, steps: int | None = None) -> Scenario:
    """Command-line overrides, validated like the file's own values (UnknownNameError)."""
    from dataclasses import replace

    from hftpc_bench.backends.qp import check_qp_solver
    from hftpc_bench.backends.sdp import check_sdp_solver
    from hftpc_bench.errors import UnknownNameError
    from hftpc_bench.model.records import CONTROLLER_NAMES

    for name in controllers or ():
        if name not in CONTROLLER_NAMES:
            raise UnknownNameError(f"unknown controller '{name}'; known: "
                                   f"{', '.join(CONTROLLER_NAMES)}", key="--controller")
    if qp_solver is not None:
        try:
            name = check_qp_solver(qp_solver)
        except InputError as exc:  # name the option the user typed
            raise UnknownNameError(exc.detail, key="--qp-solver") from None
        sc = replace(sc, qp_mpc=replace(sc.qp_mpc, qp_solver=name),
                     robust_qp=replace(sc.robust_qp, qp_solver=name))
    if sdp_solver is not None:
        try:
            name = check_sdp_solver(sdp_solver)
        except InputError as exc:
            raise UnknownNameError(exc.detail, key="--sdp-solver") from None
        sc = replace(sc, hftpc=replace(sc.hftpc, sdp_solver=name),
                     offline=replace(sc.offline, sdp_solver=name))
    if horizon is not None:
        if horizon < 1:
            raise InputError("the horizon must be >= 1", key="--horizon")
        schema_check(QPMPCIn, "horizon", horizon, "--horizon")
        sc = replace(sc, qp_mpc=replace(sc.qp_mpc, horizon=int(horizon)),
                     robust_qp=replace(sc.robust_qp, horizon=int(horizon)))
    if steps is not None and steps < 1:
        raise InputError("--steps must be >= 1", key="--steps")
    if steps is not None:
        schema_check(ScenarioIn, "steps", steps, "--steps")
    return sc


def shipped_root(kind: str = "scenarios") -> Path:
    """The folder of the shipped scenario (kind "scenarios") or sweep ("sweeps") files.

    A wheel carries the checkout's top-level folders inside the package (see pyproject.toml),
    found through importlib.resources; a source or editable install reads the checkout's
    top-level folder itself, the one source of the files."""
    from importlib.resources import files

    packaged = files("hftpc_bench") / kind
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / kind


def shipped_names(kind: str = "scenarios") -> dict[str, Path]:
    """Shipped files by name: the path under the folder without ``.yaml``
    (``hybrid_arm``, ``validation/kothare1996_angular``)."""
    root = shipped_root(kind)
    if not root.is_dir():
        return {}
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in sorted(root.rglob("*.yaml"))
            if p.name != "set.yaml"}  # a test set's manifest (scenarios/sets/<name>/set.yaml)


def resolve_shipped(arg: str | Path, kind: str = "scenarios") -> Path:
    """`arg` itself when it names an existing file (or looks like a path), else the shipped
    file of that name; an unknown name gets a did-you-mean and the list of names."""
    path = Path(arg)
    if path.exists() or path.suffix in (".yaml", ".yml"):
        return path
    names = shipped_names(kind)
    key = path.as_posix().removeprefix(f"{kind}/")
    if key in names:
        return names[key]
    by_stem = [p for name, p in names.items() if name.rsplit("/", 1)[-1] == key]
    if len(by_stem) == 1:  # "kothare1996_angular" for validation/kothare1996_angular
        return by_stem[0]
    import difflib

    close = difflib.get_close_matches(key, list(names), n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    known = ", ".join(names) or "none found"
    raise InputError(f"no such file, and no shipped {kind[:-1]} of that name{hint}; shipped: "
                     f"{known}", file=str(arg))


def schema_check(model: type[BaseModel], field: str, value: Any, key: str) -> None:
    """A command-line override checked by the same schema field as the file's value."""
    from pydantic import TypeAdapter

    info = model.model_fields[field]
    try:
        TypeAdapter(Annotated[(info.annotation, *info.metadata)]).validate_python(value)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(f"{str(err['msg']).removeprefix('Value error, ')} (got {value!r}; "
                         f"the file's key '{field}' has the same limit)", key=key) from None


def shipped_scenarios() -> list[Path]:
    """Scenario files shipped with the package (relative to the working directory when it
    is the checkout, as the README's example paths are)."""
    cwd = Path.cwd()
    out = []
    for p in shipped_names("scenarios").values():
        try:
            out.append(p.relative_to(cwd))
        except ValueError:
            out.append(p)
    return out

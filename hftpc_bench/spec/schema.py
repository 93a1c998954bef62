"""The YAML schema of a scenario: pydantic models (*In), the edge of the package.

The `controllers:` section is built from the controller registry (controllers/registry.py):
each registered controller's own Settings model validates its `controllers.<name>` section.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    create_model,
    field_validator,
)

from hftpc_bench.controllers.settings import Count
from hftpc_bench.evaluation.comparison import DEFAULT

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




# numbers where nan/inf make no sense are finite; matrices are checked entry by entry later
Number = FiniteFloat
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
    kind: str = "linear"  # a registered plant kind (world/plants/registry.py)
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
    kind: Literal["loe", "bias", "drift", "loss_of_accuracy", "freeze", "intermittent",
                  "stuck"]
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
    design: str = "kalman"  # a registered estimator (estimation/registry.py)
    estimate: Literal["actuator", "sensor", "none"] = "actuator"
    poles: list[Number] = []
    process_cov_state: FiniteFloat = Field(1e-4, gt=0)
    process_cov_fault: FiniteFloat = Field(1e-2, gt=0)
    # one variance for every output, or one per output (a Kalman filter's V = diag)
    measurement_cov: FiniteFloat | list[FiniteFloat] = 1e-4
    decay_rate: FiniteFloat = Field(0.7, gt=0, lt=1)
    detection_threshold: FiniteFloat = Field(0.05, gt=0)
    detection_hold: Count = Field(3, ge=1)


class CompareIn(_Strict):
    """`controllers.compare`: the pair the ratios and Findings compare (names checked
    against `run` in build_world.check_controller_names; evaluation/comparison.py)."""

    subject: str
    reference: str


class ControllersBaseIn(_Strict):
    """`controllers:` without the registry's sections (`scenario_schema` adds them)."""

    run: list[str] = Field(list(DEFAULT.names), min_length=1)  # the default pair
    compare: CompareIn | None = None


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
    controllers: ControllersBaseIn = ControllersBaseIn()
    metrics: MetricsIn = MetricsIn()
    sources: dict[str, str] = {}
    dissertation_table: dict[str, dict[str, str]] | None = None

    @field_validator("Ts")
    @classmethod
    def _positive_ts(cls, v: float) -> float:
        return check_ts(v)

    @field_validator("name")
    @classmethod
    def _usable_name(cls, v: str) -> str:
        return check_run_name(v)  # the name becomes a directory name (results/<name>-<time>)


#: the shortest sample time accepted: below a nanosecond a "sample time" is a typo or a
#: subnormal number (5e-324), and the discretisation and the metrics' times lose all meaning
MIN_TS = 1e-9


def check_ts(v: float) -> float:
    """Ts > 0 and not below MIN_TS (ValueError naming the limit)."""
    if not v > 0:
        raise ValueError("sample time Ts must be > 0")
    if not v >= MIN_TS:
        raise ValueError(f"sample time Ts must be at least {MIN_TS:g} s (a smaller value is "
                         "a typo or an underflow)")
    return v


def check_run_name(v: str) -> str:
    """A name that becomes one directory name: no separators, no '..', no control
    characters (a scenario's and a sweep's name alike)."""
    if not v.strip() or v.strip() in (".", "..") or any(
            c in v for c in "/\\:") or any(ord(c) < 32 for c in v):
        raise ValueError("the name must be non-empty, without '/', '\\', ':' or control "
                         "characters (it names the run directory)")
    if len(v.encode("utf-8")) > MAX_NAME_BYTES:
        raise ValueError(f"the name is {len(v.encode('utf-8'))} bytes in UTF-8; at most "
                         f"{MAX_NAME_BYTES} (it names the run directory, and a file name has "
                         "at most 255 bytes)")
    return v


#: a directory name is at most 255 bytes; the run directory adds -<UTC time>-<n>
MAX_NAME_BYTES = 200


# ----------------------------------------------------------------------------------------


_schemas: dict[tuple, type[ScenarioIn]] = {}


def scenario_schema() -> type[ScenarioIn]:
    """ScenarioIn whose `controllers:` has one section per registered controller, validated
    by that controller's Settings (default: the Settings' defaults)."""
    from hftpc_bench.controllers.registry import entries

    known = entries()
    key = tuple((name, e.settings, e.section_keys) for name, e in known.items())
    if key not in _schemas:
        fields: dict[str, Any] = {
            e.name.replace("-", "_"): (e.settings, Field(default_factory=e.settings,
                                                         validation_alias=AliasChoices(
                                                             *e.section_keys)))
            for e in known.values()}
        sections = create_model("ControllersIn", __base__=ControllersBaseIn, **fields)
        _schemas[key] = create_model("ScenarioIn", __base__=ScenarioIn,
                                     controllers=(sections, Field(default_factory=sections)))
    return _schemas[key]


def controller_sections(controllers: ControllersBaseIn) -> dict[str, Any]:
    """The validated Settings of every registered controller by name."""
    from hftpc_bench.controllers.registry import entries

    return {name: getattr(controllers, name.replace("-", "_")) for name in entries()}

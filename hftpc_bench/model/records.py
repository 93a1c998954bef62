"""Frozen records of a scenario, after validation. No I/O here; numpy arrays are read-only.

The controller's *model* (what a controller may know) and the simulated *plant* (the truth)
are separate records: a controller never receives a `PlantSpec`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from hftpc_bench.errors import UnknownNameError
from hftpc_bench.evaluation.comparison import DEFAULT


def frozen_array(value, ndim: int | None = None) -> np.ndarray:
    """A float copy of `value` that cannot be written to (records are shared between runs)."""
    arr = np.array(value, dtype=float)
    if ndim is not None:
        while arr.ndim < ndim:
            arr = arr.reshape(arr.shape + (1,)) if arr.ndim else arr.reshape(1)
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------------------------------
# Controller's model
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vertex:
    """One corner of a mode's parametric polytope (discrete time)."""

    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray


@dataclass(frozen=True)
class Mode:
    """A discrete-time linear mode  x+ = A x + Ad x(k-d) + B u + E f_a + c,  y = C x.

    `vertices` holds the parametric polytope of the mode (at least the nominal corner);
    `c` is a constant offset (e.g. gravity in a linearised arm), zero for most systems.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ad: np.ndarray
    E: np.ndarray
    c: np.ndarray
    vertices: tuple[Vertex, ...]

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def p(self) -> int:
        return self.C.shape[0]


@dataclass(frozen=True)
class DelayBounds:
    d_min: int = 0
    d_max: int = 0

    @property
    def delayed(self) -> bool:
        return self.d_max > 0

    @property
    def nominal(self) -> int:
        """The delay a single-model predictor (observer, QP-MPC) assumes: the midpoint."""
        return (self.d_min + self.d_max + 1) // 2


@dataclass(frozen=True)
class Bounds:
    """Box bounds; +-inf where a signal is unbounded."""

    u_min: np.ndarray
    u_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray

    @property
    def has_output_bounds(self) -> bool:
        return bool(np.isfinite(self.y_min).any() or np.isfinite(self.y_max).any())

    @property
    def has_input_bounds(self) -> bool:
        return bool(np.isfinite(self.u_min).any() or np.isfinite(self.u_max).any())


@dataclass(frozen=True)
class Membership:
    """A named membership shape of one premise variable (no code is evaluated).

    shapes: `sigmoid_band` (1 - s(slope (z - center))) * s(slope (z + center)), `sigmoid`
    s(slope (z - center)), `gaussian` exp(-((z-center)/width)^2 / 2), `triangle`
    (left, center, right), `complement` (1 - sum of the others).
    """

    shape: Literal["sigmoid_band", "sigmoid", "gaussian", "triangle", "complement"]
    center: float = 0.0
    slope: float = 1.0
    width: float = 1.0
    left: float = -1.0
    right: float = 1.0


@dataclass(frozen=True)
class RegionRule:
    """Mode `mode` is active where  a . s <= b  for signal s (state x or output y)."""

    mode: int
    a: np.ndarray
    b: float


@dataclass(frozen=True)
class SchedulePhase:
    mode: int
    duration: float


@dataclass(frozen=True)
class Switching:
    """How the active mode (or the fuzzy weights) is chosen.

    kind: `single` (one mode), `regions` (first matching rule, else `default_mode`, on the
    state or output), `schedule` (time sequence, optionally repeated: batch phases),
    `fuzzy` (T-S memberships of one premise variable).
    """

    kind: Literal["single", "regions", "schedule", "fuzzy"] = "single"
    signal: Literal["x", "y"] = "x"
    regions: tuple[RegionRule, ...] = ()
    default_mode: int = 0
    schedule: tuple[SchedulePhase, ...] = ()
    repeat: bool = True
    premise_index: int = 0
    memberships: tuple[Membership, ...] = ()


@dataclass(frozen=True)
class ControllerModel:
    """Everything a controller is allowed to know."""

    Ts: float
    modes: tuple[Mode, ...]
    delay: DelayBounds
    loe_max: np.ndarray  # (m,) bound on loss of effectiveness per actuator, 0 = none
    Q0: np.ndarray
    R0: np.ndarray
    bounds: Bounds
    tracked: tuple[int, ...]  # indices of the outputs that follow a reference
    switching: Switching

    @property
    def n(self) -> int:
        return self.modes[0].n

    @property
    def m(self) -> int:
        return self.modes[0].m

    @property
    def p(self) -> int:
        return self.modes[0].p


# ----------------------------------------------------------------------------------------
# Simulated plant, faults, delays, references, noise
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParameterDraw:
    """A plant parameter p entering A(p) = A + p * A_coeff, B(p) = B + p * B_coeff.

    draw: `fixed` (p = value), `per_step` (uniform in [low, high] each step, seeded).
    """

    name: str
    draw: Literal["fixed", "per_step"]
    value: float
    low: float
    high: float
    A_coeff: np.ndarray
    B_coeff: np.ndarray


@dataclass(frozen=True)
class PolytopeDraw:
    """The true plant anywhere in the polytope: x+ = sum_j lam_j(k) (A_j x + Ad_j x(k-d) + B_j u).

    kind: `fixed` (lam = weights), `random` (lam ~ Dirichlet(concentration) each step, 1 =
    uniform on the simplex, seeded), `switching` (one vertex held for `dwell` steps, the next
    drawn uniformly or taken in turn: `order`), `adversarial` (the vertex whose next state
    has the largest stage cost x+' Q0 x+ under the applied input). `source`: whose vertices
    (`plant`: plant.modes[].vertices, `model`: the controller model's).
    """

    kind: Literal["fixed", "random", "switching", "adversarial"]
    source: Literal["model", "plant"]
    weights: tuple[float, ...] = ()
    concentration: float = 1.0
    dwell: int = 1
    order: Literal["random", "cyclic"] = "random"
    vertices: tuple[tuple[Vertex, ...], ...] = ()  # per mode, the vertices drawn over


@dataclass(frozen=True)
class PlantSpec:
    """The truth. `kind` is a registered plant (world/plants/registry.py): `linear` uses
    `modes` (true matrices); others are named ODEs of `parameters`."""

    kind: str
    modes: tuple[Mode, ...] = ()
    parameter: ParameterDraw | None = None
    parameters: dict = field(default_factory=dict)  # named-plant physical parameters
    delay_matrices: tuple[np.ndarray, ...] = ()  # discrete Ad per mode for named plants
    x_max: float = 1e6  # divergence bound on ||x||
    uncertainty: PolytopeDraw | None = None  # linear plants: drawn over the vertices


@dataclass(frozen=True)
class DelaySequence:
    """The delay actually applied. kind: constant | periodic | random (seeded)."""

    kind: Literal["constant", "periodic", "random"] = "constant"
    value: int = 0
    sequence: tuple[int, ...] = ()
    low: int = 0
    high: int = 0


@dataclass(frozen=True)
class FaultEvent:
    """One fault actually injected into the plant (unknown to the controllers).

    kind: loe (u_eff = (1-mag) u), bias (u_eff = u + mag), drift (u + mag (t - onset)),
    loss_of_accuracy (y = (1-mag) y), freeze (y held at onset value), intermittent
    (pulses of `mag` loss, and `overshoot` gain, with `period` and `duty`),
    sensor bias (y + mag), sensor drift, stuck (an actuator whose output stays at the value
    it delivered at the onset, whatever is commanded, until `end`).
    """

    target: Literal["actuator", "sensor"]
    index: int
    kind: Literal["loe", "bias", "drift", "loss_of_accuracy", "freeze", "intermittent",
                  "stuck"]
    onset: float
    magnitude: float
    end: float = float("inf")
    period: float = 1.0
    duty: float = 0.5
    overshoot: float = 0.0


@dataclass(frozen=True)
class ReferenceSpec:
    """Reference of one tracked output.

    kind: constant (value), step (value before `time`, then `final`), sine
    (offset + amplitude sin(2 pi f t)), raised_cosine (offset + amplitude (1 - cos 2 pi f t)),
    phases (value per schedule phase, cycling with the switching schedule).
    """

    kind: Literal["constant", "step", "sine", "raised_cosine", "phases"] = "constant"
    value: float = 0.0
    final: float = 0.0
    time: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    offset: float = 0.0
    phase_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class NoiseSpec:
    measurement_std: np.ndarray  # (p,)
    process_std: np.ndarray  # (n,)


@dataclass(frozen=True)
class ObserverSettings:
    """A controller loop's estimator and fault detector: `design` names the estimator (the
    augmented-state fault observer of docs/formulations.md section 5 for kalman, poles, lmi),
    the rest are its settings."""

    # a registered estimator design (estimation/registry.py): kalman, poles, lmi, measured_state
    design: str = "kalman"
    estimate: Literal["actuator", "sensor", "none"] = "actuator"
    poles: tuple[float, ...] = ()
    process_cov_state: float = 1e-4
    process_cov_fault: float = 1e-2
    measurement_cov: float | tuple[float, ...] = 1e-4  # one for all outputs, or per output
    decay_rate: float = 0.7  # LMI design: error contraction per step
    detection_threshold: float = 0.05  # on ||f_hat||, in the fault's units
    detection_hold: int = 3  # consecutive steps above threshold before the detector fires


class SettingsMap(Mapping):
    """A read-only mapping controller name -> Settings (picklable, unlike a mappingproxy)."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, Any]) -> None:
        self._items = dict(items)

    def __getitem__(self, name: str) -> Any:
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"SettingsMap({self._items!r})"

    def with_item(self, name: str, settings: Any) -> SettingsMap:
        return SettingsMap({**self._items, name: settings})


@dataclass(frozen=True)
class MetricSettings:
    band_abs: float = 0.02
    band_rel: float = 0.02
    tracked_output: int = 0


@dataclass(frozen=True)
class SignalLabels:
    """Names and units of the states, inputs and outputs, for figures and tables only
    (never used in a computation): `names()` fills in x_i / u_i / y_i where none is given."""

    names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    units: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def names_of(self, kind: str, size: int) -> list[str]:
        given = list(self.names.get(kind) or ())
        symbol = {"states": "x", "inputs": "u", "outputs": "y"}[kind]
        return [given[i] if i < len(given) else f"{symbol}_{i}" for i in range(size)]

    def units_of(self, kind: str, size: int) -> list[str]:
        given = list(self.units.get(kind) or ())
        return [given[i] if i < len(given) else "" for i in range(size)]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: model, plant, signals and settings."""

    name: str
    description: str
    source_file: str
    content_hash: str
    Ts: float
    steps: int
    seed: int
    model: ControllerModel
    plant: PlantSpec
    delay: DelaySequence
    faults: tuple[FaultEvent, ...]
    references: tuple[ReferenceSpec, ...]  # one per tracked output
    x0: np.ndarray
    x0_hat: np.ndarray
    noise: NoiseSpec
    observer: ObserverSettings
    metrics: MetricSettings
    controllers: tuple[str, ...] = DEFAULT.names  # the default run: the default pair
    annotations: dict = field(default_factory=dict)
    labels: SignalLabels = field(default_factory=SignalLabels)
    # every registered controller's Settings (controllers/registry.py), from the YAML's
    # `controllers.<name>` section or the Settings' defaults
    controller_settings: SettingsMap = field(default_factory=lambda: SettingsMap({}))
    # labelled variants (label, base): `controllers.<label>: {base: <registered name>, ...}`,
    # whose Settings are controller_settings[label] (spec/variants.py)
    variants: tuple[tuple[str, str], ...] = ()
    # (subject, reference) the ratios compare: `controllers.compare` or --compare; None:
    # hftpc / qp-mpc when both run (evaluation/comparison.py)
    compare: tuple[str, str] | None = None

    # a controller's own observer (its `observer:` setting), else `observer` (observer_of)
    controller_observers: SettingsMap = field(default_factory=lambda: SettingsMap({}))

    def observer_of(self, name: str) -> ObserverSettings:
        """The observer design of controller `name`'s closed loop."""
        return self.controller_observers.get(name, self.observer)

    def base_of(self, name: str) -> str:
        """The registered controller behind `name` (a variant's base, else `name`)."""
        return dict(self.variants).get(name, name)

    def settings_of(self, name: str) -> Any:
        """The Settings of controller `name` (a frozen pydantic model of that controller)."""
        try:
            return self.controller_settings[name]
        except KeyError:
            raise UnknownNameError(f"the scenario has no settings for controller '{name}'; "
                                   f"known: {', '.join(self.controller_settings)}",
                                   key="controller") from None


def with_settings(sc: Scenario, name: str, **changes: Any) -> Scenario:
    """`sc` with some fields of controller `name`'s Settings changed (not re-validated:
    callers validate, as spec/overrides.py does)."""
    new = sc.settings_of(name).model_copy(update=changes)
    return replace(sc, controller_settings=sc.controller_settings.with_item(name, new))

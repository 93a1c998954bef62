"""The typed records of a run's summary.json: the scenario facts, the per-controller
summaries (evaluation/summary.py), the step-time ratio and the run as a whole.

Each record's `to_dict()` is its part of summary.json, key for key (the regression gate
compares it, the reports read it; README.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hftpc_bench.evaluation.comparison import Comparison, comparison_of
from hftpc_bench.evaluation.json_values import json_safe
from hftpc_bench.evaluation.summary import ControllerSummary
from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.model.records import Scenario


@dataclass(frozen=True)
class ScenarioMeta:
    """What the report and the metrics need besides the step rows (summary.json's `meta`);
    the values are JSON-safe (a non-finite number is None), as summary.json holds them."""

    scenario: str
    Ts: float
    steps: int
    u_min: list[float | None]
    u_max: list[float | None]
    y_min: list[float | None]
    y_max: list[float | None]
    tracked_output: int  # the output channel of the tracked error
    reference_index: int  # its reference among the tracked outputs
    fault_onsets: list[float | None]
    band_abs: float
    band_rel: float
    controllers: list[str]
    dissertation_table: Any
    output_unit: str
    setpoint_steps: list[float | None]  # of the reference's specification
    anticipation_s: float | None  # the preview lead before a set-point step
    mode_names: list[str]
    labels: dict[str, dict[str, list[str]]]
    # per controller of the run: its base, fault_accommodation and a fingerprint of its
    # other settings (reporting/ablation.py pairs the variants that differ only in that)
    designs: dict[str, dict[str, str]] = field(default_factory=dict)
    figures: dict[str, Any] | None = None  # what only the figures need (reporting/figure_meta.py)
    # [onset, end or None] of every fault event (tracking.fault_phases); None in a summary
    # written before it was recorded
    fault_windows: list[list[float | None]] | None = None
    # [subject, reference] the run names (evaluation/comparison.py); None: the default pair,
    # and then no key in summary.json (as before the pair could be named)
    compare: list[str] | None = None

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ScenarioMeta:
        """The record of summary.json's `meta` values (made JSON-safe first)."""
        return cls(**json_safe(dict(values)))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)
                if not (f.name == "compare" and self.compare is None)}


@dataclass(frozen=True)
class SummaryFailure:
    """A controller's entry when its summary could not be computed: the loop's own facts
    and the error, so the steps are never lost to a failing metric."""

    run_status: str
    message: str
    summary_error: str
    steps_run: int
    steps_total: int

    def to_dict(self) -> dict[str, Any]:
        return json_safe({"status": "failed", "run_status": self.run_status,
                          "message": self.message, "summary_error": self.summary_error,
                          "steps_run": self.steps_run, "steps_total": self.steps_total,
                          "metrics": {}, "timing": {}})


@dataclass(frozen=True)
class StepTimeRatios:
    """subject / reference median step time (evaluation/comparison.py: hftpc / qp-mpc
    unless the run names its pair), each over its solver steps (their n beside it), by wall
    time and by the step's own thread CPU time (which other load cannot inflate)."""

    pair: Comparison
    step_time: float | None
    step_set: str
    faster_per_solved_step: str | None
    solver_steps: dict[str, int | None]
    step_cpu_time: float | None = None

    @classmethod
    def of(cls, controllers: Mapping[str, ControllerSummary | SummaryFailure],
           named: object = None) -> StepTimeRatios | None:
        """None unless both controllers of the pair ran (`named`: the run's own pair)."""
        pair = comparison_of(list(controllers), named)
        if pair is None:
            return None
        s, r = pair.names
        a, n_a = _median_step(controllers[s])
        b, n_b = _median_step(controllers[r])
        ca, _ = _median_step(controllers[s], "step_cpu_ms")
        cb, _ = _median_step(controllers[r], "step_cpu_ms")
        return cls(pair, step_time_ratio(a, b), "solver_steps",
                   None if a is None or not b or a == b else s if a < b else r,
                   {s: n_a, r: n_b}, step_time_ratio(ca, cb))

    def to_dict(self) -> dict[str, Any]:
        """The keys name the pair (step_time_hftpc_over_qp_mpc for the default)."""
        return {self.pair.key("step_time"): self.step_time, "step_set": self.step_set,
                "faster_per_solved_step": self.faster_per_solved_step,
                "solver_steps": dict(self.solver_steps),
                self.pair.key("step_cpu_time"): self.step_cpu_time}


def _median_step(c: ControllerSummary | SummaryFailure, key: str = "step_ms"
                 ) -> tuple[float | None, int | None]:
    """The median step time (`key`: wall `step_ms` or `step_cpu_ms`) over the solver steps
    (None if not finite or not recorded) and its n."""
    stats = getattr(getattr(c, "timing", None), key, None)
    if stats is None:
        return None, None
    median = stats.median
    return (float(median) if np.isfinite(median) else None), int(stats.n)


@dataclass(frozen=True)
class RunSummary:
    """summary.json: the run's identity, the scenario facts, every controller's summary and
    the subject / reference ratio; `errors` lists what failed after the loops."""

    scenario: str
    scenario_hash: str
    seed: int
    status: str  # complete | interrupted
    meta: ScenarioMeta | None
    controllers: dict[str, ControllerSummary | SummaryFailure]
    ratios: StepTimeRatios | None = None
    errors: list[str] | None = None
    load: dict | None = None  # evaluation/machine_load.py: how busy the machine was

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "scenario": self.scenario, "scenario_hash": self.scenario_hash, "seed": self.seed,
            "status": self.status, "meta": {} if self.meta is None else self.meta.to_dict(),
            "controllers": {n: c.to_dict() for n, c in self.controllers.items()}}
        if self.ratios is not None:
            d["ratios"] = self.ratios.to_dict()
        if self.errors:
            d["errors"] = list(self.errors)
        if self.load is not None:
            d["load"] = dict(self.load)
        return json_safe(d)


def true_closed_loop_radius(sc: Scenario, gains: np.ndarray, window: int) -> float | None:
    """rho(A_true + B_true F) when that is the true closed loop: a single-mode linear plant
    with a fixed (or no) parameter, no delay, the measured state fed back, and one gain F
    applied (to 1e-6 relative) on every step of the last `window` steps
    (performance.closed_loop_growth). Else None: with an observer, switching, delays or a
    varying gain, A + BF is not the loop. `gains`: the step log's per-step gains."""
    pl = sc.plant
    if (pl.kind != "linear" or len(pl.modes) != 1 or sc.observer.design != "measured_state"
            or (pl.parameter is not None and pl.parameter.draw != "fixed")
            or sc.delay.kind != "constant" or sc.delay.value != 0
            or window < 1):
        return None
    md = pl.modes[0]
    if np.any(md.Ad):
        return None
    gains = np.asarray(gains, dtype=object)[-(window + 1):]
    if any(g is None or np.size(g) != md.m * md.n for g in gains):
        return None
    G = np.array([np.asarray(g, float).ravel() for g in gains])
    if not np.all(np.isfinite(G)) or np.ptp(G, axis=0).max() > 1e-6 * max(1.0, np.abs(G).max()):
        return None
    A, B = md.A, md.B
    if pl.parameter is not None:
        A = A + pl.parameter.value * pl.parameter.A_coeff
        B = B + pl.parameter.value * pl.parameter.B_coeff
    F = G[-1].reshape(md.m, md.n)
    return float(np.max(np.abs(np.linalg.eigvals(A + B @ F))))

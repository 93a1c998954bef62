"""The Python API: load a scenario, run controllers on it, get the results back as data.

    from hftpc_bench import api

    sc = api.load("hybrid_arm")                   # a shipped scenario's name, or a YAML path
    res = api.run(sc, steps=100)                  # nothing written; api.run(sc, out=DIR) writes
    res.steps                                     # pandas DataFrame, one row per controller/step
    res.controllers["hftpc"].step_ms.median       # typed summary (ms, over res...step_ms.n)
    res.table                                     # the comparison rows: text, and .value numbers

The same closed loops, metrics and table as `hftpc-bench run`; with ``out`` the run
directory (manifest, steps.parquet, summary.json, table.md, figures, report.html) is written
exactly as the command writes it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from hftpc_bench.evaluation import summary as evaluation_summary
from hftpc_bench.evaluation.success import bound_scale, failure_reasons
from hftpc_bench.evaluation.timing import TimingStats
from hftpc_bench.model.records import Scenario
from hftpc_bench.spec.scenario import load_scenario, shipped_names
from hftpc_bench.studies.summaries import RunSummary, SummaryFailure

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

    from hftpc_bench.reporting.row_values import Cell

__all__ = ["Stats", "ControllerReport", "Result", "load", "run", "scenarios"]


@dataclass(frozen=True)
class Stats:
    """A time statistic over n steps (ms); None where nothing was timed."""

    median: float | None
    p99: float | None
    max: float | None
    n: int

    @classmethod
    def of(cls, stats: TimingStats | None) -> Stats:
        if stats is None:
            return cls(None, None, None, 0)
        return cls(_finite(stats.median), _finite(stats.p99), _finite(stats.max), stats.n)


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class ControllerReport:
    """One controller's results as the API reports them: status, counts, timing, and every
    metric by its key (definitions: docs/methods.md and table.md). Made from the run's
    typed `evaluation.summary.ControllerSummary` (a different record: this one is flat,
    with times in `Stats` and the success verdict)."""

    name: str
    status: str
    steps_run: int
    steps_total: int
    failed_steps: int
    uncertified_steps: int
    deadline_misses: int | None
    step_ms: Stats
    solve_ms: Stats
    metrics: Mapping[str, Any]
    message: str
    # evaluation/success.py: the same meaning as in `suite` and `sweep` (known answers aside)
    success: bool = False
    failure_reasons: tuple[str, ...] = ()

    @classmethod
    def of(cls, name: str, c: evaluation_summary.ControllerSummary | SummaryFailure,
           scale: float = 1.0) -> ControllerReport:
        """From the run's typed summary of one controller (studies/summaries.py); `scale`:
        the bounds' scale a violation is measured against (success.bound_scale)."""
        if isinstance(c, SummaryFailure):
            return cls(name=name, status="failed", steps_run=c.steps_run,
                       steps_total=c.steps_total, failed_steps=0, uncertified_steps=0,
                       deadline_misses=None, step_ms=Stats.of(None), solve_ms=Stats.of(None),
                       metrics=MappingProxyType({}), message=c.message,
                       failure_reasons=(f"run failed: {c.message}",))
        timing = c.timing
        why = tuple(failure_reasons(c.to_dict(), scale))
        return cls(name=name, status=c.status, steps_run=c.steps_run,
                   steps_total=c.steps_total, failed_steps=c.failed_steps,
                   uncertified_steps=c.uncertified_steps,
                   deadline_misses=None if timing is None else timing.deadline_misses,
                   step_ms=Stats.of(None if timing is None else timing.step_ms),
                   solve_ms=Stats.of(None if timing is None else timing.solve_ms),
                   metrics=MappingProxyType(c.to_dict()["metrics"]),
                   message=c.message or "", success=not why, failure_reasons=why)


@dataclass(frozen=True)
class Result:
    """What a run gives back: the step table, the typed summary, the raw summary dict (as
    summary.json stores it) and the run directory if one was written."""

    scenario: Scenario
    status: str
    steps: pd.DataFrame
    controllers: Mapping[str, ControllerReport]
    summary: Mapping[str, Any]
    run_dir: Path | None

    @property
    def table(self) -> list[tuple[str, dict[str, Cell]]]:
        """The comparison rows: (row name, {controller: cell}); each cell is the text as
        table.md prints it (a str) with its number in ``cell.value`` (a float, [lo, hi]
        for an interval, a list per fault onset, or None)."""
        from hftpc_bench.reporting.row_values import numbered_rows
        from hftpc_bench.reporting.table import row_label

        meta = self.summary.get("meta") or {}
        return [(row_label(row, meta), cells) for row, cells in numbered_rows(self.summary,
                                                                            meta)]

    def table_markdown(self) -> str:
        """table.md's text (table, findings, definitions)."""
        from hftpc_bench.reporting.table import table_markdown

        return table_markdown(self.summary, self.summary.get("meta") or {})


def scenarios() -> list[str]:
    """Names of the shipped scenarios (each accepted by `load`)."""
    return list(shipped_names("scenarios"))


def load(scenario: str | Path) -> Scenario:
    """A validated scenario from a YAML file or a shipped scenario's name (InputError with
    file, key and line when it is not valid)."""
    return load_scenario(scenario)


def run(scenario: Scenario | str | Path, controllers: Sequence[str] | None = None, *,
        steps: int | None = None, seed: int | None = None, out: str | Path | None = None,
        plots: bool = True, force: bool = False,
        compare: Sequence[str] | str | None = None) -> Result:
    """Run the controllers (default: the scenario's) in turn on the same plant.

    `compare`: (subject, reference), or "SUBJECT,REFERENCE", the pair the ratios compare
    (default: the scenario's controllers.compare, else hftpc / qp-mpc when both run).

    Without `out` nothing is written; with `out` the run directory is written as
    `hftpc-bench run --out` writes it (`plots` and `force` as there). Every argument is
    checked as the command checks it (studies/run_args.py): a wrong type or value raises
    InputError naming the argument (`key`), before anything runs."""
    from hftpc_bench.studies.run_args import checked_scenario, controller_list, prepare_run

    sc = checked_scenario(scenario)
    names = controller_list(controllers)
    if compare is not None:
        from hftpc_bench.spec.overrides import override_compare

        text = compare if isinstance(compare, str) else ",".join(map(str, compare))
        sc = override_compare(sc, text, names, key="compare")
    if out is not None:
        from hftpc_bench.storage.run_dir import out_path
        from hftpc_bench.studies.run import run_scenario

        out_path(out, key="out")
        outcome = run_scenario(sc, names, out=out, steps=steps, seed=seed, plots=plots,
                               force=force, argv=["hftpc_bench.api.run"])
        sc, _ = prepare_run(sc, names, steps, seed, None)
        return _result(sc, outcome.typed, outcome.runs, outcome.status, outcome.run_dir)
    sc, names = prepare_run(sc, names, steps, seed, None, keys={
        "steps": "steps", "seed": "seed", "controllers": "controllers"})
    from hftpc_bench.loop.closed_loop import StopFlag, simulate_controller
    from hftpc_bench.studies.run import build_run_summary, single_threaded_blas

    stop = StopFlag()  # a KeyboardInterrupt inside a step stops the run, keeping its steps
    runs = []
    with single_threaded_blas():
        for name in names:
            if stop.stopped:
                break
            runs.append(simulate_controller(sc, name, stop=stop))
    status = "interrupted" if stop.stopped else "complete"
    return _result(sc, build_run_summary(sc, runs, status), runs, status, None)


def _result(sc: Scenario, summary: RunSummary, runs: list, status: str,
            run_dir: Path | None) -> Result:
    import pandas as pd

    frames = [r.frame() for r in runs]
    df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    ctrls = {n: ControllerReport.of(n, c, bound_scale(sc))
             for n, c in summary.controllers.items()}
    return Result(scenario=sc, status=status, steps=df, controllers=MappingProxyType(ctrls),
                  summary=MappingProxyType(summary.to_dict()), run_dir=run_dir)

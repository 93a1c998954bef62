"""The metric catalog: one record per metric is the one list summary.json, the table, the
sweep aggregates and the regression gate read; adding a metric is one record + one function
(tests/plugins/itae_metric.py, docs/extending.md)."""

from __future__ import annotations

import contextlib
import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.evaluation import metric_catalog as C
from hftpc_bench.evaluation.summary import TrackingMetrics
from hftpc_bench.plugins import PLUGINS_ENV, load_plugins
from hftpc_bench.reporting.cells import general
from hftpc_bench.reporting.metric_rows import definition_lines, metric_row

from ..conftest import scenario_path

ITAE_PLUGIN = Path(__file__).resolve().parents[1] / "plugins" / "itae_metric.py"
KOTHARE = scenario_path("kothare1996_constrained")


@pytest.fixture
def itae_plugin(tmp_path, monkeypatch):
    """The ITAE plugin registered in this process (a fresh copy, so it is executed again)
    and named in the environment for the processes a command starts; removed afterwards."""
    path = tmp_path / "itae_metric.py"
    shutil.copy(ITAE_PLUGIN, path)
    monkeypatch.setenv(PLUGINS_ENV, str(path))
    load_plugins()
    yield path
    C.unregister_metric("itae")


def test_summary_keys_are_the_catalog_in_its_order() -> None:
    keys = [m.key for m in C.metrics()]
    assert list(TrackingMetrics.empty().as_dict()) == keys
    assert keys[:3] == ["convergence_time_s", "convergence_time_faulty_s",
                        "convergence_time_faulty_per_phase_s"]
    empty = TrackingMetrics.empty()
    assert math.isnan(empty.iae) and empty.error_range[0] != empty.error_range[0]
    assert empty.fault_onsets == [] and empty.band_lost == {}


def test_a_misspelled_key_raises_instead_of_printing_a_dash() -> None:
    ctrls = {"a": {"metrics": {"iae": 1.0}}}
    assert metric_row("iae", ctrls, ["a"]) == ("IAE", ["1"])
    with pytest.raises(C.UnknownMetricError, match="unknown metric 'iea'"):
        metric_row("iea", ctrls, ["a"])
    with pytest.raises(C.UnknownMetricError):
        definition_lines(["iea"], {})
    with pytest.raises(C.UnknownMetricError):
        C.ordered(C.metrics(), placed=["iea"])
    with pytest.raises(C.UnknownMetricError):
        _ = TrackingMetrics.empty().iea
    with pytest.raises(ValueError, match="no row of its own"):
        metric_row("ise", ctrls, ["a"])  # ISE is in the sweeps and the gate, not the table


def test_views_list_report_order_first_then_the_catalog() -> None:
    gated = [m.key for m in C.ordered(m for m in C.metrics() if m.gate)]
    assert gated == ["iae", "ise", "convergence_time_s", "convergence_time_faulty_s",
                     "max_violation", "detection_delay_s"]
    extra = C.Metric("zz_late", lambda m: 0.0, gate="exact")
    C.register_metric(extra)
    try:
        assert [m.key for m in C.ordered(m for m in C.metrics() if m.gate)][-1] == "zz_late"
    finally:
        C.unregister_metric("zz_late")


def test_registration_refuses_duplicates_and_keeps_shipped_metrics() -> None:
    with pytest.raises(InputError, match="registered already"):
        C.register_metric(C.metric("iae"))
    with pytest.raises(ValueError, match="shipped"):
        C.unregister_metric("iae")
    shipped = C.metric("iae")
    C.register_metric(replace(shipped, label="IAE (replaced)"), replace=True)
    assert C.metric("iae").label == "IAE (replaced)"
    C.unregister_metric("iae")  # a replaced shipped metric gets its record back
    assert C.metric("iae") is shipped
    with pytest.raises(ValueError, match="identifier"):
        C.Metric("not a key", lambda m: 0.0)


def test_the_extending_guide_shows_the_itae_plugin() -> None:
    """docs/extending.md's ITAE block is the plugin file the test below runs."""
    guide = (Path(__file__).resolve().parents[2] / "docs" / "extending.md").read_text()
    section = guide.split("## Adding a metric", 1)[1]
    block = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert block.strip() and block in ITAE_PLUGIN.read_text()


def _failed_checks(rep) -> dict[str, list]:
    out: dict[str, list] = {}
    for c in rep.checks:
        if not c.passed and not c.warn_only:
            out.setdefault(c.check, []).append(c)
    return out


@pytest.mark.slow  # two closed loops, a one-task sweep and two regression runs
def test_adding_itae_is_one_record_and_one_function(itae_plugin, tmp_path, monkeypatch):
    """The issue's done-when: ITAE added by one plugin file (record + function) appears in
    table.md, summary.json, a sweep aggregate and the regression gate."""
    # a run: summary.json and table.md (and report.html)
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(KOTHARE), "--steps", "30", "--no-plots",
                                   "--out", str(out), "--quiet", "--plugin", str(itae_plugin)])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    values = {}
    for name, c in summary["controllers"].items():
        assert list(c["metrics"])[-1] == "itae"  # after the shipped metrics
        assert c["metrics"]["itae"] > 0 and c["metrics"]["itae"] != c["metrics"]["iae"]
        values[name] = c["metrics"]["itae"]
    import pandas as pd

    steps = pd.read_parquet(out / "steps.parquet")
    first = steps[steps["controller"] == "qp-mpc"]
    t = first["t"].to_numpy(float)
    e = first["ytrue_0"].to_numpy(float) - first["r_0"].to_numpy(float)
    Ts = float(t[1] - t[0])
    assert values["qp-mpc"] == pytest.approx(float(np.sum((t - t[0]) * np.abs(e)) * Ts),
                                             rel=1e-9)
    table = (out / "table.md").read_text()
    row = "| ITAE | " + " | ".join(general(values[n]) for n in summary["controllers"]) + " |"
    assert row in table
    lines = table.splitlines()
    assert lines.index(row) == [i for i, ln in enumerate(lines)
                                if ln.startswith("| Fault estimation RMS |")][0] + 1
    assert "- **itae**: Integral of time-weighted absolute error" in table
    assert ">ITAE</th>" in (out / "report.html").read_text()

    # a sweep: its workers load the plugin from the environment
    sweep = tmp_path / "one.yaml"
    sweep.write_text(f"name: one\nbase: {KOTHARE}\ncontrollers: [qp-mpc]\nsteps: 30\n"
                     "seed: 3\naxes:\n  - key: initial.x0\n    values: [[1.0, 0.0]]\n")
    res = CliRunner().invoke(app, ["sweep", str(sweep), "--workers", "1", "--out",
                                   str(tmp_path / "sweep"), "--quiet"])
    assert res.exit_code == 0, res.output
    agg = json.loads((tmp_path / "sweep" / "aggregate.json").read_text())
    dist = agg["controllers"]["qp-mpc"]["metrics"]["metrics.itae"]
    assert dist["n"] == 1 and dist["median"] > 0
    md = (tmp_path / "sweep" / "aggregate.md").read_text()
    assert any(ln.startswith("| ITAE | ") for ln in md.splitlines())

    # the regression gate: recorded in the baseline, a changed ITAE is a difference
    from hftpc_bench.studies.regress import command
    from hftpc_bench.studies.regress.command import run_regress
    from hftpc_bench.studies.regress.reference import Reference

    @contextlib.contextmanager
    def no_reference(_doc, directory=None):
        yield Reference(None, None, "the test times no reference")

    monkeypatch.setattr(command, "reference_code", no_reference)
    base = tmp_path / "baseline.json"
    scen = "kothare1996_angular"
    rep = run_regress(base, scenarios=[scen], update=True, steps=20, noise_passes=2,
                      repeats=1, reason="itae test")
    assert rep.updated and rep.exit_code == 0
    doc = json.loads(base.read_text())
    assert "itae" in doc["manifest"]["settings"]["tolerances"]["metrics"]
    for c in doc["scenarios"][scen]["controllers"].values():
        assert c["metrics"]["itae"] > 0
    rep = run_regress(base, scenarios=[scen], steps=20, repeats=1, max_passes=1)
    assert "itae" not in _failed_checks(rep)
    original = C.metric("itae")
    C.register_metric(replace(original, compute=lambda m: 1.01 * original.compute(m)),
                      replace=True)
    rep = run_regress(base, scenarios=[scen], steps=20, repeats=1, max_passes=1)
    failed = _failed_checks(rep)
    assert set(failed) == {"itae"}, failed
    assert all(c.detail.startswith("change +") for c in failed["itae"])

"""Labelled controller variants through the studies: run (CLI, API), suite, sweep."""

from __future__ import annotations

import json
import textwrap

import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench import api
from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.spec.testsets import load_testset
from hftpc_bench.studies.suite import run_suite
from hftpc_bench.studies.sweep.spec import load_sweep
from tests.loop.test_accommodation import FAULTY


@pytest.fixture
def faulty(tmp_path):
    path = tmp_path / "faulty.yaml"
    path.write_text(FAULTY.replace("steps: 60", "steps: 30"), encoding="utf-8")
    return path


def test_run_writes_each_label_as_its_own_controller(tmp_path, faulty):
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(faulty), "--no-plots", "--out", str(out),
                                   "-c", "qp-mpc", "-c", "plain"])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["controllers"]) == ["qp-mpc", "plain"]
    designs = summary["meta"]["designs"]
    assert designs["plain"]["base"] == "qp-mpc"
    assert designs["plain"]["fault_accommodation"] == "none"
    assert designs["plain"]["settings"] == designs["qp-mpc"]["settings"]
    steps = pd.read_parquet(out / "steps.parquet")
    assert set(steps["controller"]) == {"qp-mpc", "plain"}
    assert json.loads((out / "manifest.json").read_text())["variants"]["plain"] == "qp-mpc"
    table = (out / "table.md").read_text()
    assert "## Ablation: fault accommodation" in table
    assert "| qp-mpc | qp-mpc |" in table and "Fault estimate on qp-mpc" in table
    cmp = CliRunner().invoke(app, ["compare", str(out), str(out)])
    assert cmp.exit_code == 0 and "plain" in cmp.output, cmp.output


def test_an_unknown_label_on_the_command_line_exits_2(tmp_path, faulty):
    res = CliRunner().invoke(app, ["run", str(faulty), "--no-plots", "--out",
                                   str(tmp_path / "r"), "-c", "plian"])
    assert res.exit_code == 2 and "did you mean 'plain'" in res.output, res.output


def test_the_api_runs_labels(faulty):
    res = api.run(str(faulty), ["same", "plain"], steps=10)
    assert list(res.controllers) == ["same", "plain"]
    assert set(res.steps["controller"]) == {"same", "plain"}


def _set(tmp_path, controllers: str) -> object:
    (tmp_path / "faulty.yaml").write_text(FAULTY.replace("steps: 60", "steps: 20"))
    (tmp_path / "other.yaml").write_text(FAULTY.replace("steps: 60", "steps: 20").replace(
        "  plain: {base: qp-mpc, fault_accommodation: none}\n", "").replace(
        "run: [qp-mpc, same, plain]", "run: [qp-mpc]").replace("name: faulty", "name: other"))
    (tmp_path / "set.yaml").write_text(textwrap.dedent(f"""\
        name: variants
        controllers: {controllers}
        problems:
          - {{file: faulty.yaml, provenance: "stand-in"}}
        """))
    return tmp_path / "set.yaml"


@pytest.mark.slow
def test_the_suite_reports_a_row_per_variant(tmp_path):
    ts = load_testset(_set(tmp_path, "[qp-mpc, plain]"))
    out = run_suite(ts, workers=1, out=tmp_path / "out", figures=False)
    rep = json.loads((out.out_dir / "report.json").read_text())
    assert rep["controllers"] == ["qp-mpc", "plain"]
    assert set(rep["per_controller"]) == {"qp-mpc", "plain"}
    assert "| plain |" in (out.out_dir / "report.md").read_text()


def test_a_set_naming_a_variant_its_problem_lacks_is_refused(tmp_path):
    path = _set(tmp_path, "[qp-mpc, plain]")
    path.write_text(path.read_text().replace("faulty.yaml", "other.yaml"))
    with pytest.raises(InputError) as info:
        load_testset(path)
    assert info.value.key == "controllers[1]" and "unknown controller 'plain'" in str(info.value)


def test_a_sweep_takes_its_base_scenarios_labels(tmp_path, faulty):
    f = tmp_path / "sw.yaml"
    f.write_text(textwrap.dedent(f"""\
        name: sw
        base: {faulty}
        controllers: [qp-mpc, plain]
        axes:
          - key: faults[0].magnitude
            values: [1.0, 2.0]
        """))
    sw = load_sweep(f)
    assert {t.controller for t in sw.tasks} == {"qp-mpc", "plain"} and len(sw.tasks) == 4
    f.write_text(f.read_text().replace("[qp-mpc, plain]", "[qp-mpc, plian]"))
    with pytest.raises(InputError, match="did you mean 'plain'"):
        load_sweep(f)

"""Reliability: bad input is refused cleanly (exit 2, file/key/line, nothing written); failures
during a run are recorded as data and the run completes; results are never lost (atomic
writes, clean stop on SIGINT/SIGTERM, no silent overwrite); runs are reproducible."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.storage.run_dir import write_json, write_parquet
from hftpc_bench.studies.run import RunOutcome, run_scenario

from .conftest import SLOW_QP_MPC_PLUGIN
from .scenario_text import minimal_scenario

TINY = minimal_scenario(steps=12, model_extra="  bounds: {u_max: [5.0]}\n")

# a template for the run-time failures: one stable 2-state loop unless told otherwise
RUNTIME = """\
name: rt
Ts: 0.1
steps: {steps}
model:
  modes:
    - A: {A}
      B: {B}
      C: {C}
  weights: {{Q0: 1.0, R0: 1.0}}
  bounds: {bounds}
plant: {plant}
initial: {{x0: {x0}, x0_hat: {x0}}}
controllers:
{controllers}
"""
RUNTIME_DEFAULTS = {"steps": 12, "A": "[[1.0, 0.1], [0.0, 0.9]]", "B": "[[0.0], [0.1]]",
                    "C": "[[1.0, 0.0]]", "bounds": "{u_max: [5.0]}", "plant": "{x_max: 1.0e6}",
                    "x0": "[1.0, 0.0]", "controllers": "  run: [hftpc, qp-mpc]"}


def runtime_yaml(**kw: str | int) -> str:
    return RUNTIME.format(**{**RUNTIME_DEFAULTS, **kw})


def _write(tmp_path: Path, text: str | bytes, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def _line_of(text: str, marker: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if marker in line)


def _cli(*args: str):
    return CliRunner().invoke(app, [str(a) for a in args])


def _run(tmp_path: Path, text: str, controllers: list[str] | None = None,
         **kw) -> tuple[RunOutcome, pd.DataFrame, dict]:
    """Run a scenario text in-process (no plots); the outcome, steps.parquet, summary.json."""
    sc = load_scenario(_write(tmp_path, text))
    out = run_scenario(sc, controllers, out=tmp_path / "run", plots=False, **kw)
    df = pd.read_parquet(out.run_dir / "steps.parquet")
    summary = json.loads((out.run_dir / "summary.json").read_text())
    return out, df, summary


def _table(run_dir: Path) -> dict[str, dict[str, str]]:
    """table.md as {row label: {controller: cell}}."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in (run_dir / "table.md").read_text().splitlines()
            if line.startswith("|") and not line.startswith("|---")]
    names = rows[0][1:]
    return {r[0]: dict(zip(names, r[1:], strict=False)) for r in rows[1:]}


def _assert_counts_agree(run_dir: Path, df: pd.DataFrame, summary: dict) -> None:
    """summary.json and table.md carry the failed/uncertified counts of steps.parquet."""
    table = _table(run_dir)
    for name, c in summary["controllers"].items():
        rows = df[df.controller == name]
        assert c["steps_run"] == len(rows)
        assert c["failed_steps"] == int(rows["failed"].sum())
        assert c["uncertified_steps"] == int((rows["certified"] == 0.0).sum())
        assert c["status_counts"] == rows["status"].value_counts().to_dict()
        assert table["Failed steps"][name] == str(c["failed_steps"])
        if name != "qp-mpc":
            assert table["Uncertified steps"][name] == str(c["uncertified_steps"])
        assert table["Run status (steps run / total)"][name].startswith(c["status"])


# ================================================================== bad input: exit 2


def _mode1(extra: str) -> str:
    return TINY.replace("  weights:", extra + "  weights:")


BAD_INPUTS = [
    # (id, text, key, fragment of the message, marker of the expected line)
    ("matrix-is-string", TINY.replace("A: [[1.0, 0.1], [0.0, 0.9]]", "A: hello"),
     "model.modes[0].A", "expected a number, a list of numbers or a list of rows", "A: hello"),
    ("Ts-is-list", TINY.replace("Ts: 0.1", "Ts: [0.1]"), "Ts", "valid number (got a list)",
     "Ts:"),
    ("ragged-matrix", TINY.replace("A: [[1.0, 0.1], [0.0, 0.9]]", "A: [[1.0, 0.1], [0.0]]"),
     "model.modes[0].A", "rows have different lengths", "A: [[1.0"),
    ("Ad-dims", TINY.replace("      C: [[1.0, 0.0]]", "      C: [[1.0, 0.0]]\n      Ad: [[0.1]]"),
     "model.modes[0].Ad", "expected (2, 2) but found (1, 1)", "Ad:"),
    ("C-dims", TINY.replace("C: [[1.0, 0.0]]", "C: [[1.0, 0.0, 0.0]]"), "model.modes[0].C",
     "expected (p, 2) but found (1, 3)", "C: [[1.0"),
    ("E-dims",
     TINY.replace("      C: [[1.0, 0.0]]", "      C: [[1.0, 0.0]]\n      E: [[1.0, 0.0]]"),
     "model.modes[0].E", "expected (2, 1)", "E:"),
    ("modes-differ-in-n", _mode1("    - {A: [[1.0]], B: [[1.0]], C: [[1.0]]}\n"),
     "model.modes[1].A", "mode 1 has 1 states but mode 0 has 2", "- {A: [[1.0]]"),
    ("modes-differ-in-m",
     _mode1("    - {A: [[1.0, 0.0], [0.0, 1.0]], B: [[1.0, 0.0], [0.0, 1.0]], C: [[1.0, 0.0]]}\n"),
     "model.modes[1]", "mode 1 has 2 inputs and 1 outputs; mode 0 has 1 and 1",
     "- {A: [[1.0, 0.0]"),
    ("nan-in-matrix", TINY.replace("[0.0, 0.9]]", "[0.0, .nan]]"), "model.modes[0].A",
     "non-finite entries", "A: [[1.0"),
    ("inf-in-matrix", TINY.replace("B: [[0.0], [0.1]]", "B: [[.inf], [0.1]]"),
     "model.modes[0].B", "non-finite entries", "B:"),
    ("inf-Ts", TINY.replace("Ts: 0.1", "Ts: .inf"), "Ts", "finite number", "Ts:"),
    ("nan-fault-magnitude", TINY + "faults:\n  - {target: actuator, index: 0, kind: bias, "
     "onset: 0.5, magnitude: .nan}\n", "faults[0].magnitude", "finite number", "magnitude"),
    ("huge-entry", TINY.replace("[0.0, 0.9]]", "[0.0, 1.0e+300]]"), "model.modes[0].A",
     "entries beyond 1e+12", "A: [[1.0"),
    ("plant-delay-outside-bounds", _mode1("  delay: {min: 0, max: 1}\n")
     + "delay: {kind: constant, value: 2}\n", "delay",
     "applied delays 2..2 lie outside the model's bounds [0, 1]", "delay: {kind"),
    ("plant-delayed-model-not", TINY + "delay: {kind: periodic, sequence: [0, 1]}\n", "delay",
     "set model.delay.max", "delay: {kind"),
    ("unknown-controller-in-file", TINY + "controllers:\n  run: [qp-mpc, nosuch]\n",
     "controllers.run[1]", "unknown controller 'nosuch'; known: hftpc, hftpc-offline, qp-mpc",
     "run: [qp-mpc"),
    ("x0-beyond-x_max", TINY + "plant: {x_max: 10.0}\ninitial: {x0: [100.0, 0.0]}\n",
     "initial.x0", "beyond the divergence bound", "initial:"),
    ("parameter-range-length", TINY + "plant:\n  parameter: {draw: per_step, range: [0, 1, 2]}\n",
     "plant.parameter.range", "range must be [low, high]", "parameter:"),
    ("observer-pole-count", TINY + "observer: {design: poles, poles: [0.5]}\n", "observer.poles",
     "needs 3 poles", "observer:"),
    ("name-with-slash", TINY.replace("name: tiny", "name: ../escape"), "name",
     "without '/'", "name:"),
    ("non-string-key", TINY + "1: 2\n", "1", "a key must be a name", "1: 2"),
    ("complex-key", TINY + "? [a, b]\n: 2\n", None, "a key must be a plain name", "? [a, b]"),
    ("recursive-alias", TINY + "sources: &s [*s]\n", "sources[0]", "recursive anchor",
     "sources:"),
    ("python-tag", TINY + "description: !!python/object/apply:os.system ['true']\n", None,
     "could not determine a constructor", "description:"),
    ("duplicate-key-names-the-file", TINY + "steps: 30\n", "steps", "duplicate key",
     "steps: 30"),
]


@pytest.mark.parametrize("case", BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_exits_2_naming_file_key_line(tmp_path, case):
    _, text, key, fragment, marker = case
    path = _write(tmp_path, text)
    res = _cli("validate", "--no-design", path)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert f"{path}:{_line_of(text, marker)}" in res.output, res.output
    if key is not None:
        assert f"key '{key}'" in res.output, res.output
    assert fragment in res.output, res.output
    out = tmp_path / "run"
    res = _cli("run", path, "--out", out, "--no-plots", "--quiet")
    assert res.exit_code == 2 and not out.exists(), res.output
    assert res.output.startswith("error: ") and res.output.count("\n") == 1


def test_the_same_messages_from_the_library(tmp_path):
    """load_scenario raises InputError carrying file, key and line as attributes."""
    text = BAD_INPUTS[0][1]
    with pytest.raises(InputError) as info:
        load_scenario(_write(tmp_path, text))
    e = info.value
    assert e.file == str(tmp_path / "s.yaml") and e.key == "model.modes[0].A"
    assert e.line == _line_of(text, "A: hello") and e.exit_code == 2


FILE_PROBLEMS = [
    ("not-a-mapping", "- name: tiny\n- Ts: 0.1\n", "a scenario must be a mapping", True),
    ("scalar-document", "just text\n", "a scenario must be a mapping", True),
    ("empty-file", "", "the file is empty", False),
    ("comments-only", "# nothing here\n", "the file is empty", False),
    ("binary-not-utf8", b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "cannot read the file", False),
    ("control-characters", "name: \x07bell\n", "unacceptable character #x0007", True),
]


@pytest.mark.parametrize("case", FILE_PROBLEMS, ids=[c[0] for c in FILE_PROBLEMS])
def test_unreadable_or_non_scenario_files(tmp_path, case):
    _, content, fragment, has_line = case
    path = _write(tmp_path, content)
    res = _cli("validate", path)
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert f"INVALID {path}{':1' if has_line else ''}: " in res.output, res.output
    assert fragment in res.output
    res = _cli("run", path, "--out", tmp_path / "run")
    assert res.exit_code == 2 and not (tmp_path / "run").exists()


def test_missing_file_and_directory(tmp_path):
    missing = tmp_path / "nope.yaml"
    res = _cli("validate", missing)
    assert res.exit_code == 2 and f"INVALID {missing}: no such file" in res.output
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    res = _cli("validate", folder)
    assert res.exit_code == 2 and f"INVALID {folder}: cannot read the file" in res.output
    assert "Is a directory" in res.output
    for target in (missing, folder):
        res = _cli("run", target, "--out", tmp_path / "run")
        assert res.exit_code == 2 and "Traceback" not in res.output
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--controller", "nosuch"], "key '--controller': unknown controller 'nosuch'; known: "
                                 "hftpc, hftpc-offline, qp-mpc"),
    (["--qp-solver", "nosuch"], "key '--qp-solver': QP solver 'nosuch' is unknown; installed: "),
    (["--sdp-solver", "nosuch"], "key '--sdp-solver': SDP solver 'nosuch' is unknown or not "
                                 "SDP-capable; installed: "),
    (["--seed", "-1"], "key '--seed': --seed must be an integer >= 0"),
    (["--steps", "0"], "key '--steps': --steps must be >= 1"),
    (["--max-wall", "0"], "key '--max-wall': --max-wall must be > 0"),
    (["--horizon", "0"], "key '--horizon': the horizon must be >= 1"),
], ids=["controller", "qp-solver", "sdp-solver", "seed", "steps", "max-wall", "horizon"])
def test_bad_command_line_options_exit_2_before_writing(tmp_path, args, fragment):
    path = _write(tmp_path, TINY)
    out = tmp_path / "run"
    res = _cli("run", path, "--out", out, "--no-plots", *args)
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error: ") and fragment in res.output, res.output
    assert not out.exists()
    if "solver" in args[0]:  # the message lists what is installed
        assert ("daqp" if args[0] == "--qp-solver" else "clarabel") in res.output


def test_validate_reports_a_failing_check_instead_of_a_traceback(tmp_path, monkeypatch):
    import hftpc_bench.controllers.design as design
    import hftpc_bench.model.diagnostics as diagnostics

    def broken(sc):
        raise np.linalg.LinAlgError("SVD did not converge")

    path = _write(tmp_path, TINY)
    monkeypatch.setattr(design, "design_notes", broken)
    res = _cli("validate", path)
    assert res.exit_code == 0 and res.output.startswith(f"OK {path}")
    assert "the design check could not be completed (LinAlgError: SVD did not converge)" in (
        res.output)
    monkeypatch.setattr(diagnostics, "diagnose", broken)
    res = _cli("validate", "--no-design", path)
    assert res.exit_code == 0 and "spectral radius unknown" in res.output
    assert "Traceback" not in res.output


def test_out_path_that_is_a_file_is_refused(tmp_path):
    path = _write(tmp_path, TINY)
    blocker = _write(tmp_path, "keep me", "blocker")
    res = _cli("run", path, "--out", blocker, "--no-plots", "--quiet")
    assert res.exit_code == 2 and "not a directory" in res.output
    assert blocker.read_text() == "keep me"


# ================================================================== failures during a run


@pytest.mark.slow
def test_infeasible_qp_is_recorded_and_the_run_completes(tmp_path):
    # y = x1 <= 1 but x1(k+1) = x1 + 0.1 x2 = 2 whatever the input: every QP is infeasible
    text = runtime_yaml(x0="[2.0, 0.0]", bounds="{u_max: [5.0], y_max: [1.0]}",
                        controllers="  run: [qp-mpc]")
    path = _write(tmp_path, text)
    res = _cli("run", path, "--out", tmp_path / "run", "--no-plots", "--quiet")
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(tmp_path / "run" / "steps.parquet")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    c = summary["controllers"]["qp-mpc"]
    assert set(df["status"]) == {"infeasible"} and df["failed"].all()
    assert c["failed_steps"] == 12 and c["status_counts"] == {"infeasible": 12}
    assert c["status"] == "failed" and c["steps_run"] == 12
    assert np.isfinite(df[["u_0", "x_0"]].to_numpy()).all()  # the fallback input is applied
    _assert_counts_agree(tmp_path / "run", df, summary)


@pytest.mark.slow
def test_infeasible_sdp_is_recorded(tmp_path):
    # open-loop unstable and |u| <= 0.01: no invariant ellipsoid through x0 = 1 exists
    text = runtime_yaml(A="[[1.2]]", B="[[1.0]]", C="[[1.0]]", x0="[1.0]",
                        bounds="{u_max: [0.01]}")
    out, df, summary = _run(tmp_path, text, ["hftpc"])
    c = summary["controllers"]["hftpc"]
    rows = df[df.controller == "hftpc"]
    assert c["steps_run"] == 12 and c["failed_steps"] == 12 and c["uncertified_steps"] == 12
    assert set(rows["status"]) == {"failed_no_gain"}
    assert (rows["certified"] == 0.0).all()
    assert "infeasible" in " ".join(out.runs[0].describe["design_notes"])
    _assert_counts_agree(out.run_dir, df, summary)


@pytest.mark.slow
def test_uncertified_lmi_solution_is_counted_and_not_applied(tmp_path, monkeypatch):
    from hftpc_bench.controllers.hftpc import solve_attempts

    real = solve_attempts.certify
    calls = {"n": 0}

    def flaky(*args, **kwargs):  # the design solve and step 0 pass, every later one fails
        cert = real(*args, **kwargs)
        calls["n"] += 1
        return cert if calls["n"] <= 2 else dataclasses.replace(
            cert, certified=False, reason="forced by the test")

    monkeypatch.setattr(solve_attempts, "certify", flaky)
    out, df, summary = _run(tmp_path, runtime_yaml(), ["hftpc"])
    c = summary["controllers"]["hftpc"]
    assert c["uncertified_steps"] >= 10 and c["status_counts"].get("uncertified_kept_previous")
    rows = df[df.controller == "hftpc"]
    kept = rows[rows["status"] == "uncertified_kept_previous"]
    assert (kept["certified"] == 0.0).all() and kept["failed"].all()
    _assert_counts_agree(out.run_dir, df, summary)


@pytest.mark.slow
def test_a_qp_solver_that_raises_is_recorded(tmp_path, crashing_qp):
    crashing_qp("solver crashed")
    out, df, summary = _run(tmp_path, runtime_yaml(), ["qp-mpc"])
    c = summary["controllers"]["qp-mpc"]
    assert c["steps_run"] == 12 and c["status_counts"] == {"failed": 12}
    assert c["status"] == "failed" and out.status == "complete"
    assert set(df["error"]) == {"RuntimeError: solver crashed"}  # the reason, per step
    _assert_counts_agree(out.run_dir, df, summary)


@pytest.mark.slow
def test_an_sdp_solver_that_raises_is_recorded(tmp_path, monkeypatch):
    import cvxpy as cp

    def boom(self, *args, **kwargs):
        raise cp.error.SolverError("solver crashed")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    out, df, summary = _run(tmp_path, runtime_yaml(), ["hftpc"])
    rows = df[df.controller == "hftpc"]
    assert set(rows["solver_status"]) == {"solver_error"}
    assert all("solver crashed" in e for e in rows["error"])
    assert set(rows["status"]) == {"failed_no_gain"}
    assert summary["controllers"]["hftpc"]["solver_status_counts"] == {"solver_error": 12}
    _assert_counts_agree(out.run_dir, df, summary)


def test_a_controller_that_raises_keeps_the_steps_before(tmp_path, monkeypatch):
    from hftpc_bench.controllers.qp_mpc.controller import QPMPC

    real = QPMPC.step

    def step(self, ctx):
        if ctx.k == 5:
            raise ValueError("unexpected bug")
        return real(self, ctx)

    monkeypatch.setattr(QPMPC, "step", step)
    out, df, summary = _run(tmp_path, runtime_yaml(), ["qp-mpc"])
    c = summary["controllers"]["qp-mpc"]
    assert c["steps_run"] == 5 and c["run_status"] == "failed" and c["status"] == "failed"
    assert "step 5 raised ValueError: unexpected bug" in c["message"]
    assert len(df) == 5 and summary["status"] == "complete"


@pytest.mark.slow
def test_nan_state_from_the_plant_is_recorded_as_divergence(tmp_path, monkeypatch):
    from hftpc_bench.world.plants.linear import LinearPlant

    real = LinearPlant.step

    def step(self, x, u, k):
        x_next = real(self, x, u, k)
        return np.full_like(x_next, np.nan) if k == 4 else x_next

    monkeypatch.setattr(LinearPlant, "step", step)
    out, df, summary = _run(tmp_path, runtime_yaml(), ["qp-mpc", "hftpc"])
    for name, c in summary["controllers"].items():
        assert c["status"] == "diverged" and c["steps_run"] == 5, name
        assert "not finite" in c["message"] and c["events"][-1]["event"] == "diverged"
    assert np.isfinite(df[["x_0", "x_1", "u_0"]].to_numpy()).all()  # the rows before are kept
    _assert_counts_agree(out.run_dir, df, summary)


def test_infinite_input_from_the_controller_is_recorded_as_divergence(tmp_path, monkeypatch):
    from hftpc_bench.controllers.qp_mpc.controller import QPMPC

    real = QPMPC.step

    def step(self, ctx):
        res = real(self, ctx)
        if ctx.k == 3:
            res.u = np.full_like(res.u, np.inf)
        return res

    monkeypatch.setattr(QPMPC, "step", step)
    out, df, summary = _run(tmp_path, runtime_yaml(), ["qp-mpc"])
    c = summary["controllers"]["qp-mpc"]
    assert c["status"] == "diverged" and c["steps_run"] == 4 and "not finite" in c["message"]
    assert np.isinf(df["u_0"].iloc[3]) and np.isfinite(df["u_0"].iloc[:3]).all()
    _assert_counts_agree(out.run_dir, df, summary)


@pytest.mark.slow
def test_a_plant_parameter_that_blows_up(tmp_path):
    plant = ("{x_max: 1.0e6, parameter: {draw: fixed, value: 100.0, "
             "A_coeff: [[1.0, 0.0], [0.0, 1.0]]}}")
    out, df, summary = _run(tmp_path, runtime_yaml(plant=plant), ["qp-mpc"])
    c = summary["controllers"]["qp-mpc"]
    assert c["status"] == "diverged" and 0 < c["steps_run"] < 12
    assert "diverged" in _table(out.run_dir)["Run status (steps run / total)"]["qp-mpc"]


@pytest.mark.slow
def test_open_loop_unstable_plant_validates_and_diverges(tmp_path):
    text = runtime_yaml(A="[[1.5]]", B="[[1.0]]", C="[[1.0]]", x0="[1.0]", steps=30,
                        bounds="{u_max: [0.01]}", plant="{x_max: 100.0}")
    path = _write(tmp_path, text)
    res = _cli("validate", "--no-design", path)
    assert res.exit_code == 0 and "spectral radius 1.5 (open-loop unstable)" in res.output
    res = _cli("run", path, "--out", tmp_path / "run", "--no-plots", "--quiet")
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    df = pd.read_parquet(tmp_path / "run" / "steps.parquet")
    for name, c in summary["controllers"].items():
        assert c["status"] == "diverged" and c["steps_run"] == 12, name  # 1.5^12 > 100
        assert "> 100" in c["message"]
    assert _table(tmp_path / "run")["Run status (steps run / total)"] == {
        "hftpc": "diverged (12 / 30)", "qp-mpc": "diverged (12 / 30)"}
    _assert_counts_agree(tmp_path / "run", df, summary)


@pytest.mark.slow
@pytest.mark.parametrize("controller, settings, word", [
    ("qp-mpc", "{qp_solver: osqp, horizon: 60, time_limit_s: 1.0e-9}", "time limit"),
    ("hftpc", "{time_limit_s: 1.0e-9}", "user_limit"),
])
def test_per_step_time_limit_through_the_solver_option(tmp_path, controller, settings, word):
    text = runtime_yaml(controllers=f"  run: [{controller}]\n  {controller}: {settings}")
    out, df, summary = _run(tmp_path, text)
    c = summary["controllers"][controller]
    assert df["failed"].all() and c["failed_steps"] == 12
    assert all(word in s for s in df["solver_status"]), df["solver_status"].unique()
    assert any(word in k for k in c["solver_status_counts"])
    _assert_counts_agree(out.run_dir, df, summary)


@pytest.mark.slow
def test_run_level_wall_clock_limit(tmp_path, monkeypatch):
    """--max-wall stops the loop at the first step past the limit, keeping the steps run.

    The loop reads a clock that advances 1 ms per reading, whatever the machine's load (on
    the real clock a busy machine spent the 0.3 s in the design, before step 0)."""
    from hftpc_bench.loop import closed_loop

    class SteppingClock:
        def __init__(self) -> None:
            self.now = 0.0

        def perf_counter(self) -> float:
            self.now += 1e-3
            return self.now

        def __getattr__(self, name: str):
            return getattr(time, name)

    monkeypatch.setattr(closed_loop, "time", SteppingClock())
    path = _write(tmp_path, runtime_yaml(steps=400, controllers="  run: [qp-mpc]"))
    res = _cli("run", path, "--out", tmp_path / "run", "--no-plots", "--quiet",
               "--max-wall", "0.3")
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    c = summary["controllers"]["qp-mpc"]
    assert c["run_status"] == "timeout" and "wall-clock limit of 0.3 s" in c["message"]
    assert 0 < c["steps_run"] < 400
    df = pd.read_parquet(tmp_path / "run" / "steps.parquet")
    assert len(df) == c["steps_run"]
    assert _table(tmp_path / "run")["Run status (steps run / total)"]["qp-mpc"] == (
        f"ok, timeout ({c['steps_run']} / 400)")


# ================================================================== no lost results


@pytest.mark.parametrize("writer", ["json", "parquet"])
def test_failed_write_leaves_the_previous_file_intact(tmp_path, monkeypatch, writer):
    import hftpc_bench.storage.run_dir as results

    path = tmp_path / ("f.json" if writer == "json" else "f.parquet")
    old, new = ({"a": 1}, {"a": 2}) if writer == "json" else (
        pd.DataFrame({"a": [1.0]}), pd.DataFrame({"a": [2.0, 3.0]}))
    write = write_json if writer == "json" else write_parquet
    write(path, old)
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(results.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write(path, new)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no partial temp file


def test_a_failure_while_writing_marks_the_manifest_failed(tmp_path, monkeypatch):
    import hftpc_bench.studies.run as runner

    def broken(path, df):
        raise OSError("disk full")

    monkeypatch.setattr(runner, "write_parquet", broken)
    sc = load_scenario(_write(tmp_path, TINY))
    with pytest.raises(OSError):
        run_scenario(sc, ["qp-mpc"], out=tmp_path / "run", plots=False)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "failed" and "disk full" in manifest["error"]


@pytest.mark.slow
def test_rerun_into_an_existing_run_directory_needs_force(tmp_path):
    path = _write(tmp_path, TINY.replace("steps: 12", "steps: 4"))
    out = tmp_path / "run"
    args = ("run", path, "--out", out, "--no-plots", "--quiet", "--controller", "qp-mpc")
    assert _cli(*args).exit_code == 0
    before = (out / "manifest.json").read_bytes()
    res = _cli(*args)
    assert res.exit_code == 2 and "already holds a run" in res.output and "--force" in res.output
    assert (out / "manifest.json").read_bytes() == before
    assert _cli(*args, "--force", "--seed", "5").exit_code == 0
    assert json.loads((out / "manifest.json").read_text())["seed"] == 5


LONG_STEPS = 3000


@pytest.fixture(scope="module")
def interrupted_runs(tmp_path_factory):
    """Two long runs in subprocesses, stopped by SIGINT and by SIGTERM (concurrently); a
    plugin qp-mpc busy-waits 5 ms per step (tests/plugins/slow_qp_mpc.py)."""
    base = tmp_path_factory.mktemp("interrupt")
    scenario = _write(base, runtime_yaml(steps=LONG_STEPS, controllers="  run: [qp-mpc]"))
    env = {**os.environ, "HFTPC_BENCH_PLUGINS": str(SLOW_QP_MPC_PLUGIN), "SLOW_QP_MPC_S": "0.005",
           "HFTPC_BENCH_CACHE": str(base / "cache")}
    procs = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        out = base / sig.name
        procs[sig] = (out, subprocess.Popen(
            [sys.executable, "-m", "hftpc_bench.cli", "run", str(scenario), "--out", str(out),
             "--no-plots", "--quiet"], cwd=base, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True))
    results = {}
    for sig, (out, proc) in procs.items():
        deadline = time.monotonic() + 120
        while not (out / "manifest.json").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the run never started"
            time.sleep(0.05)
        time.sleep(1.5)  # some steps run
        proc.send_signal(sig)
    for sig, (out, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=600)
        results[sig] = (out, proc.returncode, stdout, stderr)
    return results


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_cleanly_keeping_completed_steps(interrupted_runs, sig):
    out, code, stdout, stderr = interrupted_runs[sig]
    assert code == 3, (stdout, stderr)
    assert "Traceback" not in stderr and "interrupted" in stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and sig.name in manifest["stop_reason"]
    assert manifest["finished"] is not None
    df = pd.read_parquet(out / "steps.parquet")
    assert 0 < len(df) < LONG_STEPS
    assert (df["k"].to_numpy() == np.arange(len(df))).all()  # every completed step, in order
    summary = json.loads((out / "summary.json").read_text())
    c = summary["controllers"]["qp-mpc"]
    assert summary["status"] == "interrupted" and c["run_status"] == "interrupted"
    assert c["steps_run"] == len(df) and c["steps_total"] == LONG_STEPS
    assert (out / "table.md").is_file() and (out / "report.html").is_file()
    # no temp files left (.hftpc-run is the run's list of its own files, storage/ownership.py)
    assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != ".hftpc-run"]


# ================================================================== reproducibility

NOISY = runtime_yaml(steps=15) + """\
noise: {measurement_std: 0.01, process_std: 0.001}
seed: 7
"""


@pytest.mark.slow
def test_same_seed_bit_identical_different_seed_differs(tmp_path):
    sc = load_scenario(_write(tmp_path, NOISY))
    runs = [run_scenario(sc, ["hftpc", "qp-mpc"], out=tmp_path / name, plots=False,
                         argv=["hftpc-bench", "run", "noisy.yaml"], **kw)
            for name, kw in (("a", {}), ("b", {}), ("c", {"seed": 8}))]
    da, db, dc = (pd.read_parquet(r.run_dir / "steps.parquet") for r in runs)
    cols = [c for c in da.columns if c.startswith(("x_", "u_", "y_"))]
    assert {"x_0", "x_1", "u_0", "y_0"} <= set(cols)
    for name in ("hftpc", "qp-mpc"):
        a, b, c = (d[d.controller == name][cols].to_numpy() for d in (da, db, dc))
        np.testing.assert_array_equal(a, b)
        assert a.tobytes() == b.tobytes()  # bit for bit
        assert not np.array_equal(a, c)
    m = json.loads((runs[0].run_dir / "manifest.json").read_text())
    assert m["scenario_hash"] == sc.content_hash and len(m["scenario_hash"]) == 16
    assert m["seed"] == 7 and json.loads((runs[2].run_dir / "manifest.json").read_text())[
        "seed"] == 8
    assert m["command_line"] == ["hftpc-bench", "run", "noisy.yaml"]
    assert m["hftpc_bench_version"] and "git_commit" in m and m["python"]
    assert {"numpy", "scipy", "cvxpy", "qpsolvers", "clarabel", "daqp"} <= set(m["versions"])
    assert m["versions"]["numpy"] == np.__version__
    for key in ("cpu_model", "cpu_count", "blas", "started", "finished", "status"):
        assert key in m, key

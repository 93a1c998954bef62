"""The SDP solver records of the LMI controllers (backends/sdp.py): the registry's facts, the
errors for unknown names, a registered record's facts reaching a real hftpc run."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from types import MappingProxyType

import cvxpy as cp
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.backends import sdp
from hftpc_bench.backends.sdp import (
    CLARABEL_FIRST,
    SDP_CAPABLE,
    SDPBackend,
    check_sdp_solver,
    installed_sdp_solvers,
    register_sdp_backend,
    sdp_backend,
)
from hftpc_bench.cli import app
from hftpc_bench.controllers.hftpc import solve_attempts
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario
from tests.conftest import ROOT

ANGULAR = ROOT / "scenarios" / "validation" / "kothare1996_angular.yaml"


def test_installed_solvers_are_lower_case_sdp_capable_names() -> None:
    installed = installed_sdp_solvers()
    assert "clarabel" in installed
    assert all(s.upper() in SDP_CAPABLE for s in installed)
    assert check_sdp_solver("CLARABEL") == "clarabel"


def test_unknown_and_not_installed_names_are_told_apart() -> None:
    with pytest.raises(UnknownNameError, match="'osqp' is unknown or not SDP-capable; "
                                               "installed: ") as err:
        check_sdp_solver("osqp")
    assert err.value.key == "sdp_solver"
    missing = [s for s in SDP_CAPABLE if s.lower() not in installed_sdp_solvers()]
    if missing:
        with pytest.raises(UnknownNameError, match="is not installed"):
            check_sdp_solver(missing[0])
    with pytest.raises(UnknownNameError, match="'nosuch' is unknown"):
        sdp_backend("nosuch")


def test_the_registry_lists_clarabel_and_scs_with_their_facts() -> None:
    cl, scs = sdp_backend("clarabel"), sdp_backend("SCS")
    assert {"clarabel", "scs"} <= set(installed_sdp_solvers())
    assert (cl.cvxpy_name, cl.package, cl.time_limit_option) == ("CLARABEL", "clarabel",
                                                                 "time_limit")
    assert cl.routes == ("direct", "cvxpy") and cl.route("auto") == "direct"
    assert cl.route("cvxpy") == "cvxpy"
    assert cl.attempts == (CLARABEL_FIRST, {}) and CLARABEL_FIRST["tol_gap_rel"] == 1e-7
    assert cl.cvxpy_warm_start is False and cl.deterministic_iterations is True
    assert cl.certificate_scaled_tol == 1e-4
    assert (scs.cvxpy_name, scs.package, scs.time_limit_option) == ("SCS", "scs",
                                                                    "time_limit_secs")
    assert scs.routes == ("cvxpy",) and scs.route("direct") == "cvxpy"  # as before: no error
    assert scs.attempts == ({},) and scs.cvxpy_warm_start is True
    assert scs.deterministic_iterations is False and scs.certificate_scaled_tol == 1e-4
    assert sdp.SDP_DETERMINISTIC_ITERATIONS == frozenset({"clarabel"})
    assert sdp.sdp_backend_packages() == ("clarabel", "scs")
    # the LMI problem's route is the record's
    assert KothareProblem.backend_for("clarabel") == "direct"
    assert KothareProblem.backend_for("scs", "direct") == "cvxpy"
    with pytest.raises(ValueError, match="unknown backend 'fast'"):
        KothareProblem.backend_for("clarabel", "fast")


def test_a_record_that_cannot_work_is_refused() -> None:
    with pytest.raises(InputError, match="direct route speaks Clarabel's own API"):
        SDPBackend("scs-direct", "SCS", routes=("direct", "cvxpy"))
    with pytest.raises(InputError, match="lower case"):
        SDPBackend("SCS2", "SCS")
    with pytest.raises(InputError, match="certificate_scaled_tol must be > 0"):
        SDPBackend("scs2", "SCS", certificate_scaled_tol=0.0)
    with pytest.raises(InputError, match="'scs' is registered already"):
        register_sdp_backend(SDPBackend("scs", "SCS"))


def test_an_unknown_sdp_solver_in_the_yaml_exits_2_naming_file_key_line(tmp_path) -> None:
    text = ANGULAR.read_text(encoding="utf-8").replace(
        "hftpc: {fault_corners: false, compensate: false}",
        "hftpc: {fault_corners: false, compensate: false, sdp_solver: nosuch}")
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "sdp_solver: nosuch" in s)
    res = CliRunner().invoke(app, ["validate", "--no-design", str(path)])
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    assert f"{path}:{line}" in res.output and "key 'controllers.hftpc.sdp_solver'" in \
        res.output, res.output
    assert "SDP solver 'nosuch' is unknown or not SDP-capable; installed: clarabel" in \
        res.output


@pytest.fixture
def scs_coarse(monkeypatch) -> SDPBackend:
    """SCS registered a second time, as "scs-coarse", with facts of its own (the registry is
    restored afterwards)."""
    monkeypatch.setattr(sdp, "_BY_NAME", dict(sdp._BY_NAME))
    return register_sdp_backend(SDPBackend(
        "scs-coarse", "SCS", time_limit_option="time_limit_secs",
        attempts=(MappingProxyType({"eps_abs": 1e-6, "eps_rel": 1e-6}),),
        certificate_scaled_tol=3e-4))


def test_an_hftpc_run_uses_a_registered_records_facts(scs_coarse, monkeypatch) -> None:
    """A real closed loop with the new name: the solver cvxpy is called with, its tolerances,
    the time-limit option, cvxpy's warm start and the certificate's scaled tolerance are
    the record's, and the run records the record's name."""
    calls: list[dict] = []
    real_solve, real_certify = cp.Problem.solve, solve_attempts.certify
    scaled: list[float] = []

    def solve_spy(self, *a, **kw):
        calls.append(kw)
        return real_solve(self, *a, **kw)

    def certify_spy(*a, **kw):
        scaled.append(kw["scaled_tol"])
        return real_certify(*a, **kw)

    monkeypatch.setattr(cp.Problem, "solve", solve_spy)
    monkeypatch.setattr(solve_attempts, "certify", certify_spy)
    sc = with_settings(load_scenario(ANGULAR), "hftpc", sdp_solver="scs-coarse",
                       time_limit_s=5.0)
    run = simulate_controller(sc, "hftpc", steps=4)
    assert calls and all(kw["solver"] == "SCS" and kw["eps_abs"] == 1e-6
                         and kw["eps_rel"] == 1e-6 and 0 < kw["time_limit_secs"] <= 5.0
                         and kw["warm_start"] is True for kw in calls)
    assert scaled and set(scaled) == {3e-4}
    assert run.info.solver == "scs-coarse" and run.info.route == "cvxpy"
    log = run.log
    assert int(np.sum(log.certified)) >= 3  # SCS at 1e-6 solves Kothare's example
    gammas = np.asarray(log.gamma, float)
    assert np.isfinite(gammas).sum() >= 3


def _cli_run(tmp_path: Path, plugin: Path, solver: str) -> Path:
    """`hftpc-bench run` in a fresh process, hftpc only, 6 steps; the run directory."""
    out = tmp_path / f"run-{solver}"
    env = {**os.environ, "MPLBACKEND": "Agg", "HFTPC_BENCH_CACHE": str(tmp_path / "cache")}
    env.pop("HFTPC_BENCH_PLUGINS", None)
    res = subprocess.run([sys.executable, "-m", "hftpc_bench", "run", str(ANGULAR), "--plugin",
                          str(plugin), "--controller", "hftpc", "--sdp-solver", solver,
                          "--steps", "6", "--no-plots", "--quiet", "--out", str(out)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return out


@pytest.mark.slow
def test_the_documented_sdp_solver_plugin_runs_through_the_cli(tmp_path) -> None:
    """docs/extending.md's record, as a plugin file: the run solves with it (its name in the
    manifest, the cvxpy route) and its tighter tolerances take SCS more iterations on every
    step than SCS's own record, with the same certified steps."""
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    found = re.search(r"<!-- extending-example: sdp-solver -->\s*```python\n(.*?)```", text,
                      re.S)
    assert found, "no sdp-solver example in docs/extending.md"
    plugin = tmp_path / "scs_tight.py"
    plugin.write_text(found.group(1), encoding="utf-8")
    tight, plain = _cli_run(tmp_path, plugin, "scs-tight"), _cli_run(tmp_path, plugin, "scs")
    manifest = json.loads((tight / "manifest.json").read_text())
    assert manifest["solvers_used"] == {"hftpc": "scs-tight"}
    design = json.loads((tight / "summary.json").read_text())["controllers"]["hftpc"]["design"]
    assert design["sdp_solver"] == "scs-tight" and design["backend"] == "cvxpy"
    a, b = pd.read_parquet(tight / "steps.parquet"), pd.read_parquet(plain / "steps.parquet")
    assert len(a) == len(b) == 6 and a.certified.all() and b.certified.all()
    assert (a.iterations.to_numpy() > b.iterations.to_numpy()).all()

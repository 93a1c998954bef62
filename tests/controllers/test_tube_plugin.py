"""Issue 29's "Done when": a tube MPC added as one plugin file, no other file changed,
appears in table.md, in the ratio row as the subject and as the reference, in summary.json's
ratios, in a sweep aggregate, in `validate`'s design notes, and passes the conformance test
(tests/controllers/test_conformance.py, run with HFTPC_BENCH_PLUGINS naming the file).

The plugin is a real tube MPC (Mayne, Seron & Raković 2005), not a stub: a nominal
condensed QP-MPC on mode 0's model with the input (and output) bounds tightened by the
tube's support, the ancillary gain K from scipy's discrete Riccati solver, the nominal state
propagated from step to step and u = v + K (x - z).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

TUBE_MPC = '''\
"""tube-mpc: a tube MPC on the nominal model of mode 0 (Mayne, Seron & Rakovic 2005)."""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla
from pydantic import Field
from qpsolvers import solve_qp

from hftpc_bench.controllers.base import ControlContext, ControlResult, ControllerInfo
from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.settings import ControllerSettings
from hftpc_bench.errors import DesignError


class TubeSettings(ControllerSettings):
    horizon: int = Field(10, ge=1, le=200)
    w_max: float = Field(0.002, ge=0)  # |w_i| <= w_max: the additive state disturbance

    def preview_steps(self) -> int:
        return 0


def tube_support(M0, AK, w):
    """sum_j |M0 AK^j| w: the support of M0 Z, Z the minimal invariant tube of the box W."""
    total, M = np.zeros(M0.shape[0]), np.eye(AK.shape[0])
    for _ in range(2000):
        term = np.abs(M0 @ M) @ w
        total += term
        if term.max(initial=0.0) < 1e-13:
            return total
        M = AK @ M
    raise DesignError("tube-mpc: A + BK does not contract (the tube has no bound)")


class TubeMPC:
    name = "tube-mpc"

    def __init__(self, scenario):
        st = self.settings = scenario.settings_of("tube-mpc")
        self.model = model = scenario.model
        self.mode = mode = model.modes[0]
        A, B, C = (np.asarray(a, float) for a in (mode.A, mode.B, mode.C))
        Q, R = np.asarray(model.Q0, float), np.asarray(model.R0, float)
        n, m = B.shape
        P = sla.solve_discrete_are(A, B, Q, R)
        self.K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        AK = A + B @ self.K
        w = np.full(n, st.w_max)
        self.h_x = tube_support(np.eye(n), AK, w)
        self.h_u = tube_support(self.K, AK, w)
        h_y = tube_support(C, AK, w)
        b = model.bounds
        self.u_lo, self.u_hi = b.u_min + self.h_u, b.u_max - self.h_u
        self.y_lo, self.y_hi = b.y_min + h_y, b.y_max - h_y
        if np.any(self.u_lo >= self.u_hi):
            raise DesignError(f"tube-mpc: the tube ({self.h_u.tolist()}) leaves no input range")
        N = st.horizon
        self.A, self.B, self.C, self.N, self.n, self.m = A, B, C, N, n, m
        Phi = np.vstack([np.linalg.matrix_power(A, i + 1) for i in range(N)])
        Gam = np.zeros((N * n, N * m))
        for i in range(N):
            for j in range(i + 1):
                Gam[i * n:(i + 1) * n, j * m:(j + 1) * m] = np.linalg.matrix_power(A, i - j) @ B
        Qbar = sla.block_diag(*([Q] * (N - 1) + [P]))
        self.Phi, self.Gam, self.QG = Phi, Gam, Qbar @ Gam
        self.H = Gam.T @ Qbar @ Gam + np.kron(np.eye(N), R)
        self.H = 0.5 * (self.H + self.H.T)
        self.Cbar = np.kron(np.eye(N), C)
        share = float(np.min((self.u_hi - self.u_lo) / (b.u_max - b.u_min)))
        self.design_notes = (f"the tube takes {1 - share:.1%} of the input range "
                             f"(w_max {st.w_max:g}, K from the discrete Riccati equation)",)
        self.reset()

    def reset(self):
        self.z = None  # the nominal state, set from the first estimate
        self.recentred = 0

    def step(self, ctx: ControlContext) -> ControlResult:
        t0 = time.perf_counter()
        x = np.asarray(ctx.x_hat, float)
        b = self.model.bounds
        x_ss, u_ss = tracking_target(self.model, self.mode, ctx.reference, ctx.fa_hat)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(x_ss))):
            return ControlResult(np.clip(np.nan_to_num(u_ss), b.u_min, b.u_max), "failed",
                                 time.perf_counter() - t0,
                                 error="the estimate or the target is not finite")
        if self.z is None or np.any(np.abs(x - self.z) > self.h_x + 1e-12):
            self.z, self.recentred = x.copy(), self.recentred + (self.z is not None)
        zd = self.z - x_ss
        q = self.QG.T @ (self.Phi @ zd)
        lb = np.tile(self.u_lo - u_ss, self.N)
        ub = np.tile(self.u_hi - u_ss, self.N)
        Y0 = self.Cbar @ (np.tile(x_ss, self.N) + self.Phi @ zd)
        CG = self.Cbar @ self.Gam
        y_hi, y_lo = np.tile(self.y_hi, self.N), np.tile(self.y_lo, self.N)
        rows_hi, rows_lo = np.isfinite(y_hi), np.isfinite(y_lo)
        G = np.vstack([CG[rows_hi], -CG[rows_lo]])
        h = np.concatenate([(y_hi - Y0)[rows_hi], (Y0 - y_lo)[rows_lo]])
        V = solve_qp(self.H, q, G if len(h) else None, h if len(h) else None, lb=lb, ub=ub,
                     solver="daqp")
        if V is None:  # the nominal problem is infeasible: the ancillary law alone
            u = np.clip(u_ss + self.K @ (x - x_ss), b.u_min, b.u_max)
            self.z = None
            return ControlResult(u, "infeasible", time.perf_counter() - t0)
        v0 = u_ss + V[: self.m]
        u = np.clip(v0 + self.K @ (x - self.z), b.u_min, b.u_max)
        self.z = self.A @ self.z + self.B @ v0
        return ControlResult(u, "optimal", time.perf_counter() - t0)

    def info(self) -> ControllerInfo:
        return ControllerInfo(solver="daqp", route="qpsolvers", design_notes=self.design_notes)

    def describe(self) -> dict:
        return {"settings": self.settings.model_dump(), "K": self.K.tolist(),
                "input_tube": self.h_u.tolist(), "recentred": self.recentred}


@register("tube-mpc", settings=TubeSettings, aliases=("tube_mpc",))
def build(scenario):
    return TubeMPC(scenario)
'''

SCENARIO = """\
name: tube_demo
Ts: 0.1
steps: 40
model:
  modes:
    - {A: [[1.0, 0.1], [0.0, 1.0]], B: [[0.005], [0.1]], C: [[1.0, 0.0]]}
  weights: {Q0: [1.0, 0.1], R0: 0.1}
  bounds: {u_max: 5.0, y_max: 1.2}
noise: {process_std: 0.001}
reference: {kind: step, value: 0.0, time: 1.0, final: 1.0}
controllers:
  run: [tube-mpc, qp-mpc]
  compare: {subject: tube-mpc, reference: qp-mpc}
  tube-mpc: {horizon: 12}
"""

SWEEP = """\
name: tube_sweep
base: s.yaml
controllers: [tube-mpc, qp-mpc]
steps: 20
axes:
  - key: controllers.tube-mpc.w_max
    values: [0.001, 0.004]
"""


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("tube")
    (base / "tube_mpc.py").write_text(TUBE_MPC, encoding="utf-8")
    (base / "s.yaml").write_text(SCENARIO, encoding="utf-8")
    (base / "sweep.yaml").write_text(SWEEP, encoding="utf-8")
    return base


def _env(work: Path, plugins: str | None = None) -> dict:
    env = {**os.environ, "MPLBACKEND": "Agg", "HFTPC_BENCH_CACHE": str(work / "cache")}
    env.pop("HFTPC_BENCH_PLUGINS", None)
    if plugins:
        env["HFTPC_BENCH_PLUGINS"] = plugins
    return env


def cli(work: Path, *args: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hftpc_bench", *map(str, args)], cwd=work,
                          env=_env(work), capture_output=True, text=True, timeout=600)


def _ratio_row(table: str) -> list[str]:
    line = next(ln for ln in table.splitlines() if ln.startswith("| Per-step time ratio"))
    return [c.strip() for c in line.strip("|").split("|")]


@pytest.mark.slow
def test_the_tube_mpc_is_compared_as_subject_and_as_reference(work) -> None:
    res = cli(work, "run", "s.yaml", "--plugin", "tube_mpc.py", "--no-plots", "--out", "r1",
              "-q")
    assert res.returncode == 0, res.stderr
    table = (work / "r1" / "table.md").read_text(encoding="utf-8")
    assert "| Comparison results | tube-mpc | qp-mpc |" in table
    row = _ratio_row(table)
    assert row[0] == "Per-step time ratio tube-mpc / qp-mpc (solver steps)"
    assert re.match(r"[0-9.]+", row[1]) and row[2] == "1 (reference)", row
    assert "ratio tube-mpc / qp-mpc = " in table  # the Findings compare the named pair
    summary = json.loads((work / "r1" / "summary.json").read_text())
    assert summary["meta"]["compare"] == ["tube-mpc", "qp-mpc"]
    assert summary["ratios"]["step_time_tube_mpc_over_qp_mpc"] > 0
    tube = summary["controllers"]["tube-mpc"]
    assert tube["steps_run"] == 40 and tube["failed_steps"] == 0
    assert tube["metrics"]["iae"] > 0  # a real controller: it tracks the step, with error

    # the tube as the reference, from the command line
    res = cli(work, "run", "s.yaml", "--plugin", "tube_mpc.py", "--compare", "qp-mpc,tube-mpc",
              "--steps", "15", "--no-plots", "--out", "r2", "-q")
    assert res.returncode == 0, res.stderr
    row = _ratio_row((work / "r2" / "table.md").read_text(encoding="utf-8"))
    assert row[0] == "Per-step time ratio qp-mpc / tube-mpc (solver steps)"
    assert row[1] == "1 (reference)" and re.match(r"[0-9.]+", row[2]), row
    ratios = json.loads((work / "r2" / "summary.json").read_text())["ratios"]
    assert ratios["step_time_qp_mpc_over_tube_mpc"] > 0

    res = cli(work, "run", "s.yaml", "--plugin", "tube_mpc.py", "--compare", "tube-mpc,hftpc",
              "--steps", "5", "--no-plots", "--out", "r3")
    assert res.returncode == 2 and "'hftpc' is not run" in res.stderr, res.stderr
    assert "key '--compare'" in res.stderr


@pytest.mark.slow
def test_the_tube_mpc_reaches_validate_and_a_sweep_aggregate(work) -> None:
    res = cli(work, "validate", "s.yaml", "--plugin", "tube_mpc.py")
    assert res.returncode == 0, res.stdout + res.stderr
    assert re.search(r"tube-mpc: the tube takes [0-9.]+% of the input range", res.stdout), \
        res.stdout

    res = cli(work, "sweep", "sweep.yaml", "--plugin", "tube_mpc.py", "--workers", "1",
              "--out", "sw", "-q")
    assert res.returncode == 0, res.stderr
    agg = json.loads((work / "sw" / "aggregate.json").read_text())
    assert agg["controllers"]["tube-mpc"]["done"] == 2
    assert agg["step_time_sgm_ratio_tube_mpc_over_qp_mpc"] > 0  # the base scenario's pair
    assert "* ratio tube-mpc / qp-mpc: " in (work / "sw" / "aggregate.md").read_text()


@pytest.mark.slow
def test_the_tube_mpc_passes_the_conformance_test(work) -> None:
    test = ROOT / "tests" / "controllers" / "test_conformance.py"
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          str(test), "-k", "tube-mpc", "-m", "slow"], cwd=ROOT,
                         env=_env(work, str(work / "tube_mpc.py")), capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert re.search(r"\b1 passed\b", res.stdout), res.stdout[-2000:]

"""What the regress tests share: the small regression set they record, the CLI runner, and
the edits a test makes to a baseline or a controller."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.studies.regress.baseline import deterministic_digest
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS

SCEN = "kothare1996_angular"
STEPS = 30


def cli(*args: str):
    return CliRunner().invoke(app, ["regress", *args])


def redigest(doc: dict) -> None:
    """What `regress --update` would record for an edited deterministic part."""
    digest = deterministic_digest(doc)
    doc["manifest"]["deterministic_sha256"] = digest
    doc["manifest"]["history"][-1]["deterministic_sha256"] = digest


def scale_qp_mpc_inputs(monkeypatch, factor: float) -> None:
    """A deterministic change: every qp-mpc input scaled by `factor`."""
    from hftpc_bench.controllers.qp_mpc import controller as qp_mpc

    original = qp_mpc.QPMPC.step

    def step(self, ctx):
        res = original(self, ctx)
        res.u = np.asarray(res.u, float) * factor
        return res

    monkeypatch.setattr(qp_mpc.QPMPC, "step", step)


def fixed_pass(base: dict, factor: float, share: float, seed: int) -> dict:
    """A timing pass made of the baseline's own samples, scaled (noise only adds)."""
    rng = np.random.default_rng(seed)
    out = {}
    for ctrl in CONTROLLERS:
        t = base["controllers"][ctrl]["timing"]
        samples = {}
        for sig in ("step", "solve"):
            bs = np.array([np.nan if v is None else v for v in t[sig]["normalized_samples"]])
            samples[sig] = bs * factor * (1.0 + 0.02 * rng.random(bs.size))
        out[(SCEN, ctrl)] = {"samples": samples, "ms": samples, "cpu_share": share,
                             "calibration_ms": 1.0}
    return out

"""A synthetic two-controller run (hftpc against qp-mpc, one actuator fault at 0.5 s) and
its run directory: the shared input of the reporting tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from hftpc_bench.evaluation.metrics import json_safe, summarize_controller
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.reporting.table import table_markdown
from hftpc_bench.storage.run_dir import write_atomic

Ts = 0.01
ONSET = 0.5


def synthetic_steps(name: str, tau: float, step_ms: float, n: int = 101) -> pd.DataFrame:
    k = np.arange(n)
    t = k * Ts
    y = np.where(t < ONSET - 1e-9, 1 - np.exp(-t / tau), 1 - 0.5 * np.exp(-(t - ONSET) / tau))
    fa = np.where(t >= ONSET - 1e-9, 0.3, 0.0)
    return pd.DataFrame(
        {
            "controller": name,
            "k": k,
            "t": t,
            "mode": np.where(t < 0.3, 0, 1),
            "r_0": 1.0,
            "y_0": y + 0.002 * np.sin(40 * t),
            "ytrue_0": y,
            "x_0": y,
            "xhat_0": y,
            "u_0": np.clip(3 * (1 - y), -1.0, 1.0),
            "u_1": 0.1 * np.sin(10 * t),
            "fa_true_0": fa,
            "fa_hat_0": fa * 0.9,
            "fa_true_1": 0.0,
            "fa_hat_1": 0.0,
            "fs_true_0": 0.0,
            "fs_hat_0": np.nan,
            "delay": 1,
            "status": "optimal",
            "certified": 1.0 if name == "hftpc" else np.nan,
            "failed": False,
            "solve_ms": np.full(n, step_ms / 2),
            "step_ms": np.full(n, step_ms) + 0.01 * (k % 3),
            "iterations": 4,
            "gamma": 1.0,
            "vertex_set": "all",
            "fault_detected": t >= ONSET + 0.03 - 1e-9,
            "warmup": k == 0,
        }
    )


META = {
    "Ts": Ts,
    "u_min": [-1.0, -0.5],
    "u_max": [1.0, 0.5],
    "y_min": [None],
    "y_max": [1.5],
    "tracked_output": 0,
    "fault_onsets": [ONSET],
    "scenario": "synthetic",
    "band_abs": 0.02,
    "band_rel": 0.02,
}


def synthetic_run(meta: dict | None = None, hftpc_ms: float = 4.0, qp_ms: float = 1.0):
    meta = dict(META if meta is None else meta)
    df = pd.concat(
        [synthetic_steps("hftpc", 0.05, hftpc_ms), synthetic_steps("qp-mpc", 0.15, qp_ms)],
        ignore_index=True,
    )
    ctrls = {}
    for name in ("hftpc", "qp-mpc"):
        ctrls[name] = summarize_controller(
            StepLog.from_frame(df[df["controller"] == name]),
            Ts=Ts,
            band_abs=0.02,
            band_rel=0.02,
            fault_onsets=[ONSET],
            steps_total=101,
            u_min=meta["u_min"],
            u_max=meta["u_max"],
            y_max=[1.5],
        ).to_dict()
    summary = {"scenario": "synthetic", "controllers": ctrls, "meta": meta}
    return df, summary


def synthetic_run_dir(tmp_path: Path) -> tuple[Path, pd.DataFrame, dict]:
    df, summary = synthetic_run()
    d = tmp_path / "run"
    (d / "figures").mkdir(parents=True)
    write_atomic(
        d / "manifest.json",
        json.dumps({"scenario": "synthetic", "seed": 0, "repo": "https://example.org/x"}),
    )
    write_atomic(d / "summary.json", json.dumps(json_safe(summary), allow_nan=False))
    write_atomic(d / "table.md", table_markdown(summary, summary["meta"]))
    return d, df, summary

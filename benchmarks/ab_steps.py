"""A/B per-step timing of controllers against another checkout, interleaved, by CPU time.

    python -m benchmarks.ab_steps --base /tmp/base-checkout --controllers qp-mpc robust-qp-mpc
    python -m benchmarks.ab_steps --base /tmp/base-checkout --controllers hftpc \\
        --scenarios fuzzy_pendulum hybrid_arm --steps 120 --reps 3

Each (scenario, controller) closed loop runs in a fresh subprocess, alternately with this
checkout's code and with the `--base` checkout's (PYTHONPATH), `--reps` times (ABAB...), so
both see the same machine state. Per side: the medians over the repetitions of the step's
thread CPU time, its wall time and the solver time (each a median over the solver steps,
the warm-up row excluded) and of overhead_ratio (median step / median solve, as summary.json
defines it); then new / base by CPU time and the largest input difference between the two
codes (the same inputs are expected where the behaviour did not change). The load average
is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEED = ("servo_network", "switched_process", "fuzzy_pendulum", "hybrid_arm")

# runs in the subprocess: one closed loop, its timing and inputs as JSON on stdout
_CHILD = r"""
import json, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
from hftpc_bench.spec.build import load_scenario
from hftpc_bench.spec.shipped import resolve_shipped
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.studies.run import single_threaded_blas
name, ctrl, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
sc = load_scenario(resolve_shipped(name))
with single_threaded_blas():
    run = simulate_controller(sc, ctrl, steps=steps or None)
df = run.frame()
called = np.isfinite(df["solve_ms"].to_numpy(float)) & ~df["warmup"].to_numpy(bool)
med = lambda c: float(np.median(df[c].to_numpy(float)[called])) if called.any() else None
u = df[[c for c in df.columns if c.startswith("u_")]].to_numpy(float)
print(json.dumps({"cpu": med("step_cpu_ms"), "wall": med("step_ms"), "solve": med("solve_ms"),
                  "n": int(called.sum()), "u": u.tolist(),
                  "gamma": df["gamma"].to_numpy(float).tolist(),
                  "statuses": df["status"].astype(str).value_counts().to_dict()}))
"""


def _one(code: Path, name: str, ctrl: str, steps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(code), "MPLBACKEND": "Agg",
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _CHILD, name, ctrl, str(steps)], env=env,
                         capture_output=True, text=True, cwd=str(code), timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"{code} {name} {ctrl}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _med(runs: list[dict], key: str) -> float:
    vals = [r[key] for r in runs if r[key] is not None]
    return float(np.median(vals)) if vals else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="checkout of the reference code")
    ap.add_argument("--controllers", nargs="+", default=["qp-mpc", "robust-qp-mpc"])
    ap.add_argument("--scenarios", nargs="+", default=list(SEED))
    ap.add_argument("--steps", type=int, default=0, help="0: the scenario's own")
    ap.add_argument("--reps", type=int, default=2)
    args = ap.parse_args(argv)
    base = Path(args.base).resolve()
    print(f"load average before: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    print("| scenario | controller | n | base CPU ms | new CPU ms | new / base (CPU) | "
          "base wall ms | new wall ms | base solve ms | new solve ms | base overhead | "
          "new overhead | max abs du | max rel dgamma |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        for ctrl in args.controllers:
            a: list[dict] = []
            b: list[dict] = []
            for _ in range(args.reps):  # ABAB
                b.append(_one(base, name, ctrl, args.steps))
                a.append(_one(ROOT, name, ctrl, args.steps))
            du = max(float(np.max(np.abs(np.array(x["u"]) - np.array(y["u"])), initial=0.0))
                     for x, y in zip(a, b, strict=True))
            ga, gb = np.array(a[0]["gamma"]), np.array(b[0]["gamma"])
            both = np.isfinite(ga) & np.isfinite(gb)
            dg = (float(np.max(np.abs(ga[both] - gb[both]) / np.maximum(np.abs(gb[both]), 1e-300)))
                  if both.any() else float("nan"))
            over = [_med([r], "wall") / _med([r], "solve") for r in a]
            over_b = [_med([r], "wall") / _med([r], "solve") for r in b]
            ca, cb = _med(a, "cpu"), _med(b, "cpu")
            print(f"| {name} | {ctrl} | {a[0]['n']} | {cb:.4f} | {ca:.4f} | {ca / cb:.3f} | "
                  f"{_med(b, 'wall'):.4f} | {_med(a, 'wall'):.4f} | {_med(b, 'solve'):.4f} | "
                  f"{_med(a, 'solve'):.4f} | {np.median(over_b):.3f} | {np.median(over):.3f} | "
                  f"{du:.3g} | {dg:.3g} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f} (1 min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

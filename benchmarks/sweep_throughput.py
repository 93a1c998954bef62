"""Sweep throughput with 1 vs 2 (or more) local worker processes, in one invocation.

Each configuration runs the whole sweep in a fresh `hftpc-bench sweep` process with its own
output directory, so every one pays the same start-up (worker processes, imports, the first
compiling solve) and none inherits a warm pool from another. Tasks/s is tasks run divided by
the executor's wall time (start of the pool to the last result; the report is excluded).
The target on a 2-core machine is a ratio >= 1.7 for 2 workers over 1.

    python benchmarks/sweep_throughput.py                      # sweeps/arm_fault_grid.yaml
    python benchmarks/sweep_throughput.py --steps 100 --workers 1 2
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_once(sweep: Path, workers: int, steps: int | None, out: Path) -> dict:
    """One full sweep in a child process; the figures come from its manifest."""
    cmd = [sys.executable, "-m", "hftpc_bench.cli", "sweep", str(sweep), "--workers",
           str(workers), "--out", str(out), "--quiet"]
    if steps is not None:
        cmd += ["--steps", str(steps)]
    env = dict(os.environ, MPLBACKEND="Agg")
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    total_s = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"sweep with {workers} worker(s) failed ({proc.returncode}):\n{proc.stderr}")
    import pandas as pd

    session = json.loads((out / "manifest.json").read_text())["sessions"][-1]
    agg = json.loads((out / "aggregate.json").read_text())
    work_s = float(pd.read_parquet(out / "tasks.parquet")["task_wall_s"].sum())
    return {"workers": workers, "tasks": session["tasks_run"], "exec_s": session["exec_s"],
            "total_s": total_s, "tasks_per_s": session["tasks_run"] / session["exec_s"],
            "ok": sum(c.get("success", 0) for c in agg["controllers"].values()),
            # summed task times: if these differ between configurations, the machine (or the
            # code) was not the same for both and the ratio says little
            "work_s": work_s, "efficiency": work_s / (session["exec_s"] * workers),
            "load_before": load_before, "load_after": os.getloadavg()[0]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", type=Path, default=ROOT / "sweeps" / "arm_fault_grid.yaml")
    ap.add_argument("--steps", type=int, default=None, help="override the sweep's steps")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    print(f"sweep {args.sweep} on {os.cpu_count()} CPU(s); steps "
          f"{args.steps or 'as in the sweep'}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="sweep-throughput-") as tmp:
        for w in args.workers:
            r = run_once(args.sweep, w, args.steps, Path(tmp) / f"w{w}")
            rows.append(r)
            print(f"  {w} worker(s): {r['tasks']} tasks ({r['ok']} ok) in {r['exec_s']:.1f} s "
                  f"-> {r['tasks_per_s']:.3f} tasks/s; summed task time {r['work_s']:.1f} s, "
                  f"parallel efficiency {100 * r['efficiency']:.0f} % (process "
                  f"{r['total_s']:.1f} s; load average {r['load_before']:.1f} -> "
                  f"{r['load_after']:.1f})", flush=True)
    base = rows[0]
    for r in rows[1:]:
        ratio = r["tasks_per_s"] / base["tasks_per_s"]
        r["ratio_over_first"] = ratio
        print(f"throughput ratio {r['workers']} / {base['workers']} worker(s): {ratio:.2f}x")
    busy = max(max(r["load_before"], r["load_after"]) for r in rows)
    if busy > (os.cpu_count() or 1) + 0.5:
        print(f"warning: load average up to {busy:.1f} on {os.cpu_count()} CPU(s): other "
              "processes competed for the cores; rerun on a quiet machine")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

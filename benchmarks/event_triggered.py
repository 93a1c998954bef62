"""Event-triggered hftpc (`resolve: when_needed`) beside the default per-step solve.

    python -m benchmarks.event_triggered                 # the four seed scenarios, full runs
    python -m benchmarks.event_triggered --steps 100 --scenarios hybrid_arm

For each scenario, hftpc runs twice on the same plant, noise and faults: `resolve:
every_step` (the dissertation's per-step solve, the default) and `resolve: when_needed`
(controllers/hftpc/reuse.py). Printed per run: the solves per timed step (steps that called
the SDP solver / timed steps), the reused steps, uncertified and failed steps, IAE, the
closed-loop cost as the suite defines it (studies/suite.py: sum x'Q0x + u'R0u for a regulation
problem, ISE otherwise; the kind is printed beside it), the convergence
time, and the controller's total thread CPU time over the run (sum of step_cpu_ms), with the
load average of the machine.
"""

from __future__ import annotations

import argparse
import math
import os
import warnings

import numpy as np

SEED = ("servo_network", "switched_process", "fuzzy_pendulum", "hybrid_arm")


def _row(sc, name: str, run) -> dict:
    from hftpc_bench.studies.run import build_run_summary
    from hftpc_bench.studies.suite import _closed_loop_cost

    summary = build_run_summary(sc, [run], "complete").to_dict()["controllers"]["hftpc"]
    t = summary["timing"]["counts"]
    df = run.frame()
    warm = df["warmup"].to_numpy(bool)
    status = df["status"].astype(str)
    cost, kind = _closed_loop_cost(sc, run.log)
    met = summary["metrics"]
    if kind == "ise":  # the suite's cost of a tracking problem is the run's ISE
        cost = met["ise"]
    return {"variant": name, "timed": t["timed"], "solves": t["solver_called"],
            "reused": int(((status == "reused_certified") & ~warm).sum()),
            "uncertified": summary["uncertified_steps"], "failed": summary["failed_steps"],
            "iae": met["iae"], "cost": cost, "cost_kind": kind,
            "convergence_s": met["convergence_time_s"],
            "cpu_s": float(np.nansum(df["step_cpu_ms"].to_numpy(float)[~warm])) / 1e3,
            "run_status": summary["status"]}


def _f(v, fmt: str) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        format(v, fmt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=list(SEED))
    ap.add_argument("--steps", type=int, default=None, help="default: the scenario's own")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.model.records import with_settings
    from hftpc_bench.spec.build import load_scenario
    from hftpc_bench.spec.shipped import resolve_shipped
    from hftpc_bench.studies.run import single_threaded_blas

    print(f"load average at the start: {os.getloadavg()[0]:.2f} (1 min), "
          f"{os.cpu_count()} cores")
    print("| scenario | resolve | solves / timed steps | reused | uncertified | failed | IAE "
          "| closed-loop cost | convergence (s) | controller CPU (s) | status |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        sc = load_scenario(resolve_shipped(name))
        if args.steps:
            from dataclasses import replace

            sc = replace(sc, steps=min(int(args.steps), sc.steps))
        for variant in ("every_step", "when_needed"):
            v = with_settings(sc, "hftpc", resolve=variant)
            with single_threaded_blas():
                r = _row(v, variant, simulate_controller(v, "hftpc"))
            print(f"| {name} | {variant} | {r['solves']} / {r['timed']} = "
                  f"{r['solves'] / max(r['timed'], 1):.3f} | {r['reused']} | {r['uncertified']} "
                  f"| {r['failed']} | {_f(r['iae'], '.6g')} | {_f(r['cost'], '.6g')} "
                  f"({r['cost_kind']}) | {_f(r['convergence_s'], '.3f')} | "
                  f"{r['cpu_s']:.2f} | {r['run_status']} |", flush=True)
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (1 min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

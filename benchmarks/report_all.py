"""`make report`: run every shipped scenario (both controllers) and write one index page.

    python -m benchmarks.report_all [--out results/reports] [--steps N] [--only NAME...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hftpc_bench.reporting.html import render_page
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.storage.run_dir import write_atomic
from hftpc_bench.studies.run import run_scenario

ROOT = Path(__file__).resolve().parent.parent


def _fmt(v, digits=3) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="results/reports")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = sorted((ROOT / "scenarios").glob("*.yaml")) + sorted(
        (ROOT / "scenarios" / "validation").glob("*.yaml"))
    rows = []
    for f in files:
        sc = load_scenario(f)
        if args.only and sc.name not in args.only:
            continue
        t0 = time.perf_counter()
        print(f"running {f.relative_to(ROOT)} ...", file=sys.stderr, flush=True)
        outcome = run_scenario(sc, None, out=out / sc.name, steps=args.steps, force=True,
                               argv=["benchmarks.report_all", str(f)])
        rows.append((sc, outcome, time.perf_counter() - t0))
    header = ["scenario", "controller", "status", "convergence (s)",
              "faulty convergence (s)", "IAE", "step ms median (n solver steps)", "step ms p99",
              "deadline misses", "failed / uncertified"]
    table = []
    for sc, outcome, _wall in rows:
        for name, c in outcome.summary["controllers"].items():
            m = c.get("metrics", {})
            t = c.get("timing", {})
            ran = bool(c.get("steps_run"))  # a design that failed ran no step: no times
            table.append({"link": f"{sc.name}/report.html", "cells": [
                sc.name, name, c.get("status"), _fmt(m.get("convergence_time_s")),
                _fmt(m.get("convergence_time_faulty_s")), _fmt(m.get("iae"), 4),
                f"{_fmt((t.get('step_ms') or {}).get('median'))} "
                f"(n={(t.get('step_ms') or {}).get('n')})" if ran else "—",
                _fmt((t.get("step_ms") or {}).get("p99")) if ran else "—",
                t.get("deadline_misses") if ran else "—",
                f"{c.get('failed_steps')} / {c.get('uncertified_steps')}" if ran else "—"]})
    page = render_page(
        "index.html", title="hftpc-bench: all shipped scenarios", header=header, rows=table,
        note="Each report states its metric definitions and bands. Timings are medians measured "
             "on this machine in one run, over the steps that called a solver (n); each "
             "controller's first row (warm-up) is not timed.")
    index = write_atomic(out / "index.html", page)
    print(f"index: {index}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The suite's scores by qpbenchmark's rules (docs/benchmark-sets.md "Scores").

qpbenchmark (qpsolvers/qpbenchmark, `qpbenchmark/results.py`) counts a solve as a success
only when the solver found a solution AND that solution passes the benchmark's own checks
(residuals, duality gap, cost error); its shifted geometric means are taken per solver over
every problem of the test set, a solve that found nothing entering at the time limit; the
success rate is over the same problems. Here, per (problem, controller):

* success = the closed loop's own success (evaluation/success.py) AND every known answer
  of that problem for that controller passes (a wrong known answer is a failure);
* the SGM of a controller is over ALL problems of the set, the same for every controller: a
  failure (or a problem the controller was not run on) enters at the budget, the step time
  at the sample time Ts (a real-time step's deadline; never below the slowest success on the
  problem) and the cost at COST_CAP_RATIO x the best success (never below the worst
  success). The ratio is to the best value on the problem (1 when every controller failed);
* the success rate and the performance profiles have the same denominator: every problem
  of the set (a failure never reaches tau in a profile);
* an SGM over fewer than MIN_SGM_PROBLEMS problems carries a warning: a mean of a handful of
  ratios ranks nothing.
"""

from __future__ import annotations

import math
from typing import Any

from hftpc_bench.evaluation.timing import shifted_geometric_mean

COST_CAP_RATIO = 10.0  # a failed task's closed-loop cost, relative to the best success
MIN_SGM_PROBLEMS = 10  # below this many problems an SGM is printed with a warning
SGM_SHIFT = 10.0  # qpbenchmark's shift


def apply_known_answers(rows: list[dict], checks: list[dict]) -> None:
    """A task with a failed known answer is not a success (reason added), in place."""
    rmap = {(r["problem"], r["controller"]): r for r in rows}
    for k in checks:
        r = rmap.get((k["problem"], k["controller"]))
        if r is None or k["pass"]:
            continue
        why = f"known answer {k['quantity']} wrong ({k['text']})"
        r["success"] = False
        r["reasons"] = "; ".join(s for s in (r.get("reasons") or "", why) if s)


def _value(r: dict | None, key: str) -> float | None:
    if r is None or not r.get("success"):
        return None
    v = r.get(key)
    return float(v) if v is not None and math.isfinite(float(v)) and float(v) >= 0 else None


def ratios(rows: list[dict], problems: list[str], ctrls: list[str], key: str
           ) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, float]]]:
    """(profile ratios: value / best success, inf for a failure; SGM ratios: the same with a
    failure or a task not run at the budget) per problem and controller."""
    by = {(r["problem"], r["controller"]): r for r in rows}
    prof: dict[str, dict[str, float]] = {}
    at_budget: dict[str, dict[str, float]] = {}
    for p in problems:
        ok = {c: v for c in ctrls if (v := _value(by.get((p, c)), key)) is not None}
        if key == "cost":
            budget = (max(COST_CAP_RATIO * min(ok.values()), max(ok.values()))
                      if ok else None)
        else:
            ts = [float(r["Ts_ms"]) for (pp, _), r in by.items()
                  if pp == p and r.get("Ts_ms") is not None]
            budget = max(ts + list(ok.values())) if (ts or ok) else None
        best = min(ok.values()) if ok else None
        prof[p] = {c: (ok[c] / best if best else 1.0) if c in ok else math.inf
                   for c in ctrls if (p, c) in by}
        row: dict[str, float] = {}
        for c in ctrls:
            if c in ok:
                row[c] = ok[c] / best if best else 1.0
            else:  # failure or not run: at the budget (1 when nothing succeeded)
                row[c] = budget / best if (best and budget) else 1.0
        at_budget[p] = row
    return prof, at_budget


def per_controller(rows: list[dict], problems: list[str], ctrls: list[str],
                   t_sgm: dict[str, dict[str, float]], c_sgm: dict[str, dict[str, float]]
                   ) -> dict[str, dict[str, Any]]:
    """Success rate, SGMs and their counts, all over every problem of the set."""
    import numpy as np

    n = len(problems)
    out = {}
    for c in ctrls:
        rc = [r for r in rows if r["controller"] == c]
        n_ok = sum(bool(r.get("success")) for r in rc)
        steps = [r["step_ms_median"] for r in rc if r.get("step_ms_median") is not None]
        out[c] = {
            "problems": n, "ran": len(rc), "not_run": n - len(rc), "successes": n_ok,
            "success_rate": n_ok / n if n else float("nan"),
            "sgm_step_time_ratio": shifted_geometric_mean([t_sgm[p][c] for p in problems],
                                                          SGM_SHIFT),
            "sgm_cost_ratio": shifted_geometric_mean([c_sgm[p][c] for p in problems],
                                                     SGM_SHIFT),
            "sgm_problems": n,
            "sgm_failures_at_budget": n - n_ok,
            "median_step_ms": float(np.median(steps)) if steps else float("nan"),
        }
    return out


def sgm_warning(n: int) -> str:
    """The warning printed under the table when the SGMs are over too few problems."""
    if n >= MIN_SGM_PROBLEMS:
        return ""
    return (f"Warning: every SGM here is over {n} problem(s), fewer than {MIN_SGM_PROBLEMS}: "
            "a mean of so few ratios does not rank the controllers (qpbenchmark's authors "
            "make the same caution); read the per-problem ratios in report.json.")


DEFINITIONS = {
    "success": "the closed loop's success (run ok, converged into the band, no constraint "
               "violation, no failed and no uncertified step) and every known answer of the "
               "problem for that controller passes",
    "sgm": f"shifted geometric mean (shift {SGM_SHIFT:g}) of value / best value on the "
           "problem, over every problem of the set (the same n for every controller); a "
           "failure or a task not run enters at the budget: the step time at Ts, the cost at "
           f"{COST_CAP_RATIO:g} x the best success (never better than a success)",
    "profile": "Dolan-More: share of all problems of the set with ratio <= tau (a failure "
               "never); the same denominator as the success rate",
}


__all__ = ["COST_CAP_RATIO", "DEFINITIONS", "MIN_SGM_PROBLEMS", "SGM_SHIFT",
           "apply_known_answers", "per_controller", "ratios", "sgm_warning"]

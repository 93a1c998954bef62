"""The deterministic gates: run status, status and step counts, iteration counts, the x and u
trajectories and the headline metrics of one (scenario, controller) pair against the
baseline's, and agreement between repeats.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hftpc_bench.backends.qp import deterministic_iteration_backends
from hftpc_bench.backends.sdp import SDP_DETERMINISTIC_ITERATIONS
from hftpc_bench.evaluation.metric_catalog import Metric, metrics, ordered
from hftpc_bench.reporting.cells import fmt_value

#: tolerances of the deterministic gates (stored in the baseline, printed with the results)
TRAJ_RTOL = 1e-6
TRAJ_ATOL = 1e-8
METRIC_RTOL = 1e-6
METRIC_ATOL = 1e-9


def gated_metrics() -> list[Metric]:
    """The metrics the gate compares with the baseline: those with a `gate` in the catalog
    (evaluation/metric_catalog.py), in its report order."""
    return ordered(m for m in metrics() if m.gate is not None)


def headline_metrics() -> tuple[str, ...]:
    """The keys of `gated_metrics`, as the baseline stores them."""
    return tuple(m.key for m in gated_metrics())


#: solvers whose iteration counts are reproducible on the same machine and build
DETERMINISTIC_ITERATIONS = deterministic_iteration_backends() | SDP_DETERMINISTIC_ITERATIONS
#: the trajectory and metric rtol when the environment differs from the baseline's (CPU
#: model, Python, platform or a library version): the solvers' floating point differs there in
#: the last digits and a closed loop carries that along. Measured: on AMD EPYC against the
#: Intel Xeon baseline, fuzzy_pendulum/hftpc's SDP solves moved x by 6.6e-5 and u by 3.1e-4 of
#: their scale and iae by 2.8e-5 relative; a change of behaviour moves them far more.
CROSS_ENV_TRAJ_RTOL = 1e-3
CROSS_ENV_METRIC_RTOL = 1e-3


@dataclass(frozen=True)
class Tolerances:
    """What the trajectory and metric gates allow: `max|a-b| <= atol + rtol * max|baseline|`
    per x and u, `|a-b| <= atol + rtol * |baseline|` per metric."""

    trajectory_rtol: float
    trajectory_atol: float
    metric_rtol: float
    metric_atol: float


#: the environment matches the baseline's
STRICT = Tolerances(TRAJ_RTOL, TRAJ_ATOL, METRIC_RTOL, METRIC_ATOL)
#: the environment differs: wider rtol, the same atol (statuses and counts stay exact)
CROSS_ENVIRONMENT = Tolerances(CROSS_ENV_TRAJ_RTOL, TRAJ_ATOL, CROSS_ENV_METRIC_RTOL,
                               METRIC_ATOL)


def tolerances_for(env_same: bool) -> Tolerances:
    """STRICT on the baseline's environment; elsewhere floating point moves the last digits."""
    return STRICT if env_same else CROSS_ENVIRONMENT


@dataclass
class Check:
    """One deterministic comparison of one (scenario, controller) pair."""

    scenario: str
    controller: str
    check: str
    baseline: str
    current: str
    passed: bool
    detail: str = ""
    warn_only: bool = False  # a difference that is reported but never fails the gate


def fmt_number(v: Any) -> str:
    """A count or metric as the tables print it (6 significant digits)."""
    return fmt_value(v, 6)


def fmt_counts(d: Mapping[str, int]) -> str:
    """Status counts in a stable order, so equal counts read the same."""
    return ", ".join(f"{k}={v}" for k, v in sorted(d.items())) or "none"


def trajectory_check(name: str, ctrl: str, group: str, base: Mapping[str, list],
                     cur: Mapping[str, np.ndarray], tol: Tolerances) -> Check:
    """max_k |a_k - b_k|_inf <= atol + rtol * max_k |b_k|_inf over the group's channels."""
    chans = sorted(c for c in base if c.startswith(group + "_"))
    if sorted(c for c in cur) != chans:
        return Check(name, ctrl, f"{group} trajectory", f"channels {chans}",
                     f"channels {sorted(cur)}", False, "different channels")
    if not chans:
        return Check(name, ctrl, f"{group} trajectory", "none", "none", True)
    b = np.array([[np.nan if v is None else v for v in base[c]] for c in chans], float)
    a = np.array([cur[c] for c in chans], float)
    if a.shape != b.shape:
        return Check(name, ctrl, f"{group} trajectory", f"{b.shape[1]} steps",
                     f"{a.shape[1]} steps", False, "different lengths")
    nan_a, nan_b = ~np.isfinite(a), ~np.isfinite(b)
    if np.any(nan_a != nan_b):
        return Check(name, ctrl, f"{group} trajectory", "finite pattern", "changed", False,
                     "non-finite values differ")
    fin = ~nan_b
    scale = float(np.max(np.abs(b[fin]))) if fin.any() else 0.0
    dev = float(np.max(np.abs(a[fin] - b[fin]))) if fin.any() else 0.0
    allowed = tol.trajectory_atol + tol.trajectory_rtol * scale
    ok = dev <= allowed
    k = int(np.argmax(np.max(np.where(fin, np.abs(a - b), 0.0), axis=0))) if not ok else -1
    rel = dev / scale if scale > 0 else dev
    detail = "" if ok else f"worst at step {k}: max |d{group}| = {dev:.3g} (rel {rel:.3g})"
    return Check(name, ctrl, f"{group} trajectory", f"scale {scale:.4g}",
                 f"max dev {dev:.3g} (tol {allowed:.3g})", ok, detail)


def _metric_close(a: Any, b: Any, tol: Tolerances, gate: str = "tolerance") -> bool:
    if a is None or b is None:
        return a is None and b is None
    if gate == "exact":
        return a == b
    return abs(float(a) - float(b)) <= tol.metric_atol + tol.metric_rtol * abs(float(b))


def compare_pair(name: str, ctrl: str, base: dict, cur: dict, env_same: bool,
                 env_note: str) -> list[Check]:
    """Every deterministic check of one pair: statuses and counts exactly, iterations exactly
    when `env_same` (else a warning naming `env_note`), trajectories and metrics within the
    tolerances for `env_same` (`tolerances_for`)."""
    tol = tolerances_for(env_same)
    same_run = (base["run_status"] == cur["run_status"]
                and base["steps_run"] == cur["steps_run"])
    checks = [Check(name, ctrl, "run status", f"{base['run_status']} ({base['steps_run']} steps)",
                    f"{cur['run_status']} ({cur['steps_run']} steps)", same_run,
                    "" if same_run else cur.get("message", "")),
              Check(name, ctrl, "status counts", fmt_counts(base["status_counts"]),
                    fmt_counts(cur["status_counts"]),
                    dict(base["status_counts"]) == dict(cur["status_counts"]))]
    for key in ("certified_steps", "uncertified_steps", "failed_steps"):
        checks.append(Check(name, ctrl, key.replace("_", " "), fmt_number(base.get(key)),
                            fmt_number(cur[key]), base.get(key) == cur[key]))
    solver = cur["solver"]
    same_iters = list(base["iterations"]) == list(cur["iterations"])
    unreported = all(v == -1 for v in base["iterations"]) and all(v == -1
                                                                 for v in cur["iterations"])
    if unreported:  # e.g. daqp through qpsolvers passes no count on
        checks.append(Check(name, ctrl, "iterations", "not reported", "not reported", True,
                            f"{solver}: the backend reports no iteration counts"))
    elif solver not in DETERMINISTIC_ITERATIONS:
        note = f"{solver}: iteration counts not gated (not deterministic)"
        checks.append(Check(name, ctrl, "iterations", f"sum {sum(base['iterations'])}",
                            f"sum {sum(cur['iterations'])}", same_iters, note, warn_only=True))
    else:
        checks.append(Check(name, ctrl, "iterations", f"sum {sum(base['iterations'])}",
                            f"sum {sum(cur['iterations'])}", same_iters,
                            "" if env_same or same_iters else f"not gated: {env_note}",
                            warn_only=not env_same))
    traj = base["trajectory"]
    checks.append(trajectory_check(name, ctrl, "x", {c: v for c, v in traj.items()
                                                     if c.startswith("x_")}, cur["x"], tol))
    checks.append(trajectory_check(name, ctrl, "u", {c: v for c, v in traj.items()
                                                     if c.startswith("u_")}, cur["u"], tol))
    for m in gated_metrics():
        b, a = base["metrics"].get(m.key), cur["metrics"].get(m.key)
        ok = _metric_close(a, b, tol, m.gate or "tolerance")
        detail = ""
        if not ok and a is not None and b is not None:
            detail = f"change {float(a) - float(b):+.3g}"
        elif not ok and m.key not in base["metrics"]:
            detail = "not in the baseline"
        checks.append(Check(name, ctrl, m.key, fmt_number(b), fmt_number(a), ok, detail))
    agree = cur["repeats_agree"]
    checks.append(Check(name, ctrl, "repeats agree", "yes",
                        "n/a (1 repeat)" if agree is None else ("yes" if agree else "no"),
                        agree is not False,
                        "" if agree is not False else "the closed loop is not deterministic"))
    return checks

"""The per-step status words and their groups, shared by the controllers and the metrics."""

from __future__ import annotations

#: Every per-step status word, grouped like cvxpy's statuses (docs/methods.md, "Status
#: words"): "solution" (a fresh solution the solver called optimal, or a certified one from
#: the fallback solver or the offline table), "inaccurate" (the solver said
#: optimal_inaccurate and the numpy certificate passed), "skipped" (no solve needed: at the
#: target, the previous certified gain is kept), "infeasible" (no input satisfies the
#: constraints, or the state is outside the certified region), "failed" (no usable fresh
#: solution, or the loop diverged).
STATUS_GROUPS: dict[str, str] = {
    "optimal": "solution", "solved": "solution", "interpolated": "solution",
    "analytic": "solution", "fallback": "solution",
    "inaccurate_certified": "inaccurate",
    "at_target": "skipped",
    "infeasible": "infeasible", "target_infeasible": "infeasible",
    "outside_table": "infeasible",
    "failed": "failed", "failed_no_gain": "failed", "failed_kept_previous": "failed",
    "uncertified_kept_previous": "failed", "diverged": "failed",
}


def status_group(word: str) -> str:
    """The group of a status word; an unknown word is "failed" (never read as a success)."""
    return STATUS_GROUPS.get(str(word), "failed")



#: a controller more than this share of whose steps failed reads "failed", not "ok" (11 of 12
#: failed steps are no working controller; the count is in failed_steps either way)
FAILED_SHARE_LIMIT = 0.5


def mostly_failed(failed_steps: int, steps_run: int) -> bool:
    """More than FAILED_SHARE_LIMIT of the steps run failed (no usable fresh solution)."""
    return steps_run > 0 and failed_steps > FAILED_SHARE_LIMIT * steps_run

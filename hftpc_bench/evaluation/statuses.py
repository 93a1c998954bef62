"""The per-step status words and their groups, shared by the controllers and the metrics."""

from __future__ import annotations

#: Every per-step status word, grouped like cvxpy's statuses (docs/methods.md, "Status
#: words"): "solution" (a fresh solution the solver called optimal, or a certified one from
#: the fallback solver or the offline table), "inaccurate" (the solver said
#: optimal_inaccurate and the numpy certificate passed), "skipped" (no solve needed: at the
#: target, the previous certified gain is kept; reused_certified: `resolve: when_needed` and
#: the last certified solve still holds, controllers/hftpc/reuse.py), "infeasible" (no input
#: satisfies the constraints, or the state is outside the certified region), "failed" (no
#: usable fresh solution, or the loop diverged).
STATUS_GROUPS: dict[str, str] = {
    "optimal": "solution", "solved": "solution", "interpolated": "solution",
    "analytic": "solution", "fallback": "solution",
    "inaccurate_certified": "inaccurate",
    "at_target": "skipped", "reused_certified": "skipped",
    "infeasible": "infeasible", "target_infeasible": "infeasible",
    "outside_table": "infeasible",
    "failed": "failed", "failed_no_gain": "failed", "failed_kept_previous": "failed",
    "uncertified_kept_previous": "failed", "diverged": "failed",
}


def status_group(word: str) -> str:
    """The group of a status word; an unknown word is "failed" (never read as a success)."""
    return STATUS_GROUPS.get(str(word), "failed")


#: The run statuses of a controller's summary (summary.json `status`): "ok" only when no step
#: was left without a certified solution; "uncertified" when the run completed but some steps
#: kept the previous gain because their LMI solution was not certified (the count is
#: `uncertified_steps`; `run_status_text` prints it).
RUN_STATUSES = ("ok", "uncertified", "growing", "diverged", "failed")


def run_status_text(status: str, uncertified_steps: object) -> str:
    """The status as printed: "uncertified" carries its count ("uncertified: 7 steps")."""
    if status == "uncertified":
        try:
            n = int(uncertified_steps)  # type: ignore[call-overload]
        except (TypeError, ValueError):
            return "uncertified"
        return f"uncertified: {n} step{'s' if n != 1 else ''}"
    return str(status)

#: a controller more than this share of whose steps failed reads "failed", not "ok" (11 of 12
#: failed steps are no working controller; the count is in failed_steps either way)
FAILED_SHARE_LIMIT = 0.5


def mostly_failed(failed_steps: int, steps_run: int) -> bool:
    """More than FAILED_SHARE_LIMIT of the steps run failed (no usable fresh solution)."""
    return steps_run > 0 and failed_steps > FAILED_SHARE_LIMIT * steps_run

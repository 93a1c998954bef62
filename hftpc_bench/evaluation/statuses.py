"""The per-step status words and their groups, shared by the controllers and the metrics."""

from __future__ import annotations

import sys
from enum import Enum

from hftpc_bench.errors import UnknownStatusError

if sys.version_info >= (3, 11):
    from enum import StrEnum
else:  # pragma: no cover - Python 3.10: the same behaviour (str() and format() the value)
    class StrEnum(str, Enum):
        """enum.StrEnum of Python 3.11: members are their value, printed as it."""

        __str__ = str.__str__
        __format__ = str.__format__


class StatusGroup(StrEnum):
    """The groups of the step status words, like cvxpy's statuses (docs/methods.md,
    "Status words"): "solution" (a fresh solution the solver called optimal, or a certified
    one from the fallback solver or the offline table), "inaccurate" (the solver said
    optimal_inaccurate and the numpy certificate passed), "skipped" (no solve needed: at
    the target, the previous certified gain is kept; reused_certified: `resolve:
    when_needed` and the last certified solve still holds, controllers/hftpc/reuse.py),
    "infeasible" (no input satisfies the constraints, or the state is outside the certified
    region), "failed" (no usable fresh solution, or the loop diverged)."""

    SOLUTION = "solution"
    INACCURATE = "inaccurate"
    SKIPPED = "skipped"
    INFEASIBLE = "infeasible"
    FAILED = "failed"

    @property
    def usable(self) -> bool:
        """The step applied a solution it could use (a fresh, certified or kept-valid one):
        solution, inaccurate or skipped; infeasible and failed steps are `failed` steps."""
        return self in _USABLE


_USABLE = frozenset({StatusGroup.SOLUTION, StatusGroup.INACCURATE, StatusGroup.SKIPPED})


class StepStatus(StrEnum):
    """Every per-step status word (ControlResult.status, steps.parquet's `status` column);
    its `group` and whether the step `failed` (no usable solution) follow from it."""

    OPTIMAL = "optimal"
    SOLVED = "solved"
    INTERPOLATED = "interpolated"
    ANALYTIC = "analytic"
    FALLBACK = "fallback"
    INACCURATE_CERTIFIED = "inaccurate_certified"
    AT_TARGET = "at_target"
    REUSED_CERTIFIED = "reused_certified"
    INFEASIBLE = "infeasible"
    TARGET_INFEASIBLE = "target_infeasible"
    OUTSIDE_TABLE = "outside_table"
    FAILED = "failed"
    FAILED_NO_GAIN = "failed_no_gain"
    FAILED_KEPT_PREVIOUS = "failed_kept_previous"
    UNCERTIFIED_KEPT_PREVIOUS = "uncertified_kept_previous"
    DIVERGED = "diverged"

    @classmethod
    def of(cls, word: object) -> StepStatus:
        """The member for a status word; an unknown word raises UnknownStatusError (it is
        never read as a success, nor silently as a failure)."""
        if type(word) is cls:
            return word  # type: ignore[return-value]
        try:
            return cls(str(word))
        except ValueError:
            raise UnknownStatusError(
                f"unknown step status {word!r}; the status words are "
                f"{', '.join(s.value for s in cls)} (docs/methods.md, \"Status words\")") \
                from None

    @property
    def group(self) -> StatusGroup:
        return _GROUP_OF[self]

    @property
    def failed(self) -> bool:
        """The step could not use a fresh solution: its group is infeasible or failed."""
        return self in _FAILED


_S, _G = StepStatus, StatusGroup
_GROUP_OF: dict[StepStatus, StatusGroup] = {
    _S.OPTIMAL: _G.SOLUTION, _S.SOLVED: _G.SOLUTION, _S.INTERPOLATED: _G.SOLUTION,
    _S.ANALYTIC: _G.SOLUTION, _S.FALLBACK: _G.SOLUTION,
    _S.INACCURATE_CERTIFIED: _G.INACCURATE,
    _S.AT_TARGET: _G.SKIPPED, _S.REUSED_CERTIFIED: _G.SKIPPED,
    _S.INFEASIBLE: _G.INFEASIBLE, _S.TARGET_INFEASIBLE: _G.INFEASIBLE,
    _S.OUTSIDE_TABLE: _G.INFEASIBLE,
    _S.FAILED: _G.FAILED, _S.FAILED_NO_GAIN: _G.FAILED, _S.FAILED_KEPT_PREVIOUS: _G.FAILED,
    _S.UNCERTIFIED_KEPT_PREVIOUS: _G.FAILED, _S.DIVERGED: _G.FAILED,
}
_FAILED = frozenset(s for s, g in _GROUP_OF.items() if not g.usable)

#: every status word and its group, as plain strings (summary.json's `status_groups` keys)
STATUS_GROUPS: dict[str, str] = {s.value: g.value for s, g in _GROUP_OF.items()}


def status_group(word: object) -> str:
    """The group of a status word; an unknown word raises UnknownStatusError."""
    return StepStatus.of(word).group.value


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

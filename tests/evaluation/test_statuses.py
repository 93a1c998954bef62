"""The step status words (evaluation/statuses.py): one enum, its groups, no silent words."""

from __future__ import annotations

import json

import pytest

from hftpc_bench.errors import UnknownStatusError
from hftpc_bench.evaluation.statuses import (
    STATUS_GROUPS,
    StatusGroup,
    StepStatus,
    status_group,
)


def test_every_word_has_a_group_and_the_plain_table_agrees() -> None:
    assert set(STATUS_GROUPS) == {s.value for s in StepStatus}
    for s in StepStatus:
        assert STATUS_GROUPS[s.value] == s.group.value == status_group(s.value)
        assert isinstance(s.group, StatusGroup)


def test_failed_is_exactly_the_infeasible_and_failed_groups() -> None:
    failed = {s.value for s in StepStatus if s.failed}
    assert failed == {"infeasible", "target_infeasible", "outside_table", "failed",
                      "failed_no_gain", "failed_kept_previous", "uncertified_kept_previous",
                      "diverged"}
    assert not StepStatus.AT_TARGET.failed and not StepStatus.INACCURATE_CERTIFIED.failed


def test_a_status_is_its_word_when_printed_or_serialised() -> None:
    s = StepStatus.of("reused_certified")
    assert s is StepStatus.REUSED_CERTIFIED and s == "reused_certified"
    assert str(s) == f"{s}" == "reused_certified"
    assert json.dumps({s: [s]}) == '{"reused_certified": ["reused_certified"]}'


@pytest.mark.parametrize("word", ["no such word", "certified", "", None, "OPTIMAL"])
def test_an_unknown_word_raises_and_names_the_known_ones(word) -> None:
    with pytest.raises(UnknownStatusError, match="optimal, solved"):
        StepStatus.of(word)
    with pytest.raises(UnknownStatusError):
        status_group(word)

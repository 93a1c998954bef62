"""ControlResult (controllers/base.py): the status is typed and `failed` follows from it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hftpc_bench.controllers.base import ControlResult
from hftpc_bench.errors import UnknownStatusError
from hftpc_bench.evaluation.statuses import StepStatus


@pytest.mark.parametrize("word", [s.value for s in StepStatus])
def test_failed_is_derived_from_the_status(word: str) -> None:
    res = ControlResult(np.zeros(1), word)
    assert res.status is StepStatus(word)
    assert res.failed is StepStatus(word).failed


def test_replacing_the_status_changes_failed_too() -> None:
    res = ControlResult(np.zeros(1), "optimal")
    assert not res.failed
    bad = dataclasses.replace(res, status="failed")
    assert bad.failed and bad.status is StepStatus.FAILED
    with pytest.raises(TypeError):
        dataclasses.replace(res, failed=True)  # no second field that could disagree


def test_an_unknown_status_raises_in_the_step() -> None:
    with pytest.raises(UnknownStatusError, match="'succeeded'"):
        ControlResult(np.zeros(1), "succeeded")

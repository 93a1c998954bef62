"""controllers/base.py: ControlResult's status is typed and `failed` follows from it; a
controller's design facts are a read-only record."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hftpc_bench.controllers.base import ControlResult, DesignFacts
from hftpc_bench.errors import UnknownStatusError
from hftpc_bench.evaluation.json_values import json_safe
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


def test_design_facts_are_a_read_only_copy_written_unchanged() -> None:
    described = {"name": "x", "settings": {"horizon": 5}, "counts": {"solves": 2}}
    d = DesignFacts.of(described)
    described["name"] = "changed later"
    assert d["name"] == "x" and list(d) == ["name", "settings", "counts"] and len(d) == 3
    assert d.to_dict() == {"name": "x", "settings": {"horizon": 5}, "counts": {"solves": 2}}
    assert json_safe(d) == d.to_dict()  # summary.json's `design`, as the dict was written
    with pytest.raises(TypeError):
        d["name"] = "y"  # type: ignore[index]
    assert not DesignFacts() and DesignFacts().to_dict() == {}


def test_design_facts_refuse_a_describe_that_is_no_mapping() -> None:
    with pytest.raises(TypeError, match="list, not a mapping"):
        DesignFacts.of([("name", "x")])  # type: ignore[arg-type]

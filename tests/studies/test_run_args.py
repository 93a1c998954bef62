"""Issue 27: api.run's arguments go through the run's one check: InputError naming each."""

from __future__ import annotations

import dataclasses
import math

import pytest

from benchmarks import hostile
from hftpc_bench import api
from hftpc_bench.errors import InputError
from hftpc_bench.spec.scenario import load_scenario_text


@pytest.fixture(scope="module")
def sc():
    return load_scenario_text(hostile.tiny())


@pytest.mark.parametrize("kw, key", [
    (dict(scenario=None), "scenario"), (dict(scenario={}), "scenario"),
    (dict(scenario=b"s.yaml"), "scenario"), (dict(seed="x"), "seed"),
    (dict(steps=math.nan), "steps"), (dict(steps=2.5), "steps"), (dict(steps=True), "steps"),
    (dict(steps="5"), "steps"), (dict(steps=10**9), "steps"), (dict(steps=0), "steps"),
    (dict(controllers="qp-mpc"), "controllers"), (dict(controllers=[]), "controllers"),
    (dict(controllers=[1]), "controllers[0]"), (dict(controllers=["nosuch"]), "controllers[0]"),
    (dict(out=""), "out"),
])
def test_wrong_arguments_raise_input_error_naming_them(sc, kw, key):
    kw.setdefault("scenario", sc)
    with pytest.raises(InputError) as info:
        api.run(**kw)
    assert info.value.key == key


@pytest.mark.parametrize("change, key", [
    (dict(Ts=-1.0), "scenario.Ts"), (dict(Ts=5e-324), "scenario.Ts"),
    (dict(steps=2.5), "scenario.steps"), (dict(seed=-3), "scenario.seed"),
    (dict(name="../x"), "scenario.name"),
])
def test_a_replaced_scenario_is_checked_again(sc, change, key):
    with pytest.raises(InputError) as info:
        api.run(dataclasses.replace(sc, **change))
    assert info.value.key == key


def test_the_api_applies_the_memory_guard(sc, monkeypatch):
    monkeypatch.setenv("HFTPC_BENCH_MAX_MEMORY_GB", "0.001")
    with pytest.raises(InputError, match="memory"):
        api.run(sc, steps=10**6, controllers=["qp-mpc"])

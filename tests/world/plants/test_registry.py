"""The plant registry: `plant.kind` names one registered plant; a new plant is one file."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.errors import InputError, ScenarioError
from hftpc_bench.spec.scenario import load_scenario_text
from hftpc_bench.world.plants.cart_pendulum import CartPendulumPlant
from hftpc_bench.world.plants.registry import (
    entries,
    make_plant,
    named_plant_parameters,
    plant_entry,
    register,
)
from tests.spec.test_scenario import MINIMAL


def test_the_shipped_kinds() -> None:
    assert list(entries()) == ["cart_pendulum", "hybrid_actuator_arm", "linear"]
    assert plant_entry("linear").takes_modes
    assert plant_entry("cart_pendulum").dims == (4, 1)
    assert plant_entry("hybrid_actuator_arm").output_unit == "rad"


def test_an_unknown_kind_names_the_key_and_the_known_kinds() -> None:
    with pytest.raises(ScenarioError) as err:
        load_scenario_text(MINIMAL + "plant: {kind: pendulum}\n")
    assert err.value.key == "plant.kind"
    assert "unknown plant kind 'pendulum'; known: cart_pendulum, hybrid_actuator_arm, linear" in (
        str(err.value))


def test_named_parameters_and_sizes_are_checked_by_the_entry() -> None:
    with pytest.raises(InputError, match="unknown parameter\\(s\\) mass for plant"):
        named_plant_parameters("cart_pendulum", {"mass": 1.0}, 4, 1)
    with pytest.raises(InputError, match="has 4 states and 1 inputs but the model has 2 and 1"):
        named_plant_parameters("cart_pendulum", {}, 2, 1)
    assert named_plant_parameters("cart_pendulum", {"l": 0.6}, 4, 1)["l"] == 0.6


def test_registration_rules() -> None:
    with pytest.raises(InputError, match="registered already"):
        register("cart_pendulum", factory=CartPendulumPlant)
    with pytest.raises(InputError, match="both `defaults` and `dims`"):
        register("half_named", factory=CartPendulumPlant, defaults={"g": 9.8})


def test_make_plant_dispatches_through_the_registry() -> None:
    sc = load_scenario_text(MINIMAL)
    plant = make_plant(sc, np.random.default_rng(0))
    assert type(plant).__name__ == "LinearPlant"

"""Simulated truth. Every plant has `reset(x0)` and `step(x, u, k) -> x_next`.

`u` here is the input *as it reaches the plant* (actuator faults already applied by
`faults.FaultInjector`); the plant applies its own delay sequence and parameter draws.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.errors import InputError
from hftpc_bench.model.records import Scenario
from hftpc_bench.world.plants.base import Plant
from hftpc_bench.world.plants.cart_pendulum import CART_PENDULUM_DEFAULTS, CartPendulumPlant
from hftpc_bench.world.plants.hybrid_arm import ARM_DEFAULTS, HybridActuatorArmPlant
from hftpc_bench.world.plants.linear import LinearPlant

_DEFAULTS = {"cart_pendulum": (CART_PENDULUM_DEFAULTS, 4, 1),
             "hybrid_actuator_arm": (ARM_DEFAULTS, 3, 2)}


def named_plant_parameters(kind: str, given: dict, n: int, m: int) -> dict:
    """Defaults merged with the given parameters; unknown names and wrong sizes rejected."""
    defaults, n_need, m_need = _DEFAULTS[kind]
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise InputError(f"unknown parameter(s) {', '.join(unknown)} for plant '{kind}'; known: "
                         f"{', '.join(sorted(defaults))}")
    if (n, m) != (n_need, m_need):
        raise InputError(f"plant '{kind}' has {n_need} states and {m_need} inputs but the model "
                         f"has {n} and {m}")
    params = dict(defaults)
    params.update({k: float(v) for k, v in given.items()})
    for k, v in params.items():
        if not np.isfinite(v):
            raise InputError(f"parameter '{k}' must be finite")
    return params


def make_plant(scenario: Scenario, rng: np.random.Generator) -> Plant:
    """The plant of a scenario, with its own random stream for delays and parameter draws."""
    spec = scenario.plant
    if spec.kind == "linear" and spec.uncertainty is not None:
        from hftpc_bench.world.plants.polytopic import PolytopicPlant

        return PolytopicPlant(scenario, rng)
    if spec.kind == "linear":
        return LinearPlant(scenario, rng)
    if spec.kind == "cart_pendulum":
        return CartPendulumPlant(scenario, rng)
    return HybridActuatorArmPlant(scenario, rng)


__all__ = ["Plant", "make_plant", "named_plant_parameters", "LinearPlant", "CartPendulumPlant",
           "HybridActuatorArmPlant"]

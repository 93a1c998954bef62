"""Simulated truth. Every plant has `reset(x0)` and `step(x, u, k) -> x_next`.

`u` here is the input *as it reaches the plant* (actuator faults already applied by
`faults.FaultInjector`); the plant applies its own delay sequence and parameter draws.
The kinds are registered in registry.py (one file per plant).
"""

from hftpc_bench.world.plants.base import Plant
from hftpc_bench.world.plants.registry import make_plant, named_plant_parameters, plant_entry

__all__ = ["Plant", "make_plant", "named_plant_parameters", "plant_entry"]

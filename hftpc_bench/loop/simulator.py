"""The simulated world of one closed loop: the plant (its delays and parameter draws), the
injected faults and the measurement noise, from the scenario and the run's seed. Controllers
never see it; the closed loop hands them the estimates (loop/fault_estimation.py).

Per step: `measure(k)` (the true output, sensor faults, noise, the plant's true mode), then,
with the controller's input, `step(u, k)` (actuator faults, the plant step) advances the
state `x`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hftpc_bench.model.records import Scenario
from hftpc_bench.world.faults import FaultInjector
from hftpc_bench.world.plants import make_plant


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the world shows at step k (`x` and `mode_weights` are the truth, for the record)."""

    x: np.ndarray  # (n,) the true state at k
    y_true: np.ndarray  # (p,) the true output, before sensor faults
    y_faulty: np.ndarray  # (p,) after the sensor faults
    y_meas: np.ndarray  # (p,) after the sensor faults and the measurement noise
    mode_weights: np.ndarray  # the plant's true mode weights at k


class Simulator:
    """The plant, its fault injector and the measurement noise of `steps` steps.

    The random streams: SeedSequence(seed) spawns the plant's (delays, parameter draws,
    process noise) and the measurement noise's, so a controller's loop sees the same world
    as every other controller's. A run longer than the scenario (`steps > sc.steps`) draws
    its plant's sequences for `steps` steps, as the scenario with `steps: <steps>` would."""

    def __init__(self, sc: Scenario, steps: int, seed: int) -> None:
        model = sc.model
        plant_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
        plant_rng = np.random.default_rng(plant_ss)
        self.meas_noise = (np.random.default_rng(noise_ss).normal(size=(steps, model.p))
                           * sc.noise.measurement_std)
        self.plant = make_plant(sc if steps <= sc.steps else replace(sc, steps=steps),
                                plant_rng)
        self.plant.reset(np.asarray(sc.x0))
        self.injector = FaultInjector(sc.faults, model.m, model.p)
        self.delays = self.plant.delays
        self.Ts = sc.Ts
        self.x = np.array(sc.x0, float)

    def measure(self, k: int) -> Measurement:
        """The measurement at step k of the current state."""
        x, plant = self.x, self.plant
        y_true = plant.output(x, k)
        y_faulty = self.injector.sense(y_true, k * self.Ts)
        return Measurement(x, y_true, y_faulty, y_faulty + self.meas_noise[k],
                           plant.mode_weights(x, k))

    def step(self, u: np.ndarray, k: int) -> np.ndarray:
        """Apply the controller's input `u` at step k (through the actuator faults) and
        advance the state; returns the input as it reached the plant."""
        u_eff = self.injector.actuate(u, k * self.Ts)
        self.x = self.plant.step(self.x, u_eff, k)
        return u_eff

    def delay(self, k: int) -> int:
        """The state delay the plant applies at step k."""
        return self.delays[k]

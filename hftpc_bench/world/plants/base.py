"""Shared machinery of the plants: the delay sequence actually applied and the state history."""

from __future__ import annotations

from collections import deque

import numpy as np

from hftpc_bench.model.records import DelaySequence, Scenario
from hftpc_bench.model.switching import ModeSelector


def draw_delays(seq: DelaySequence, steps: int, rng: np.random.Generator) -> np.ndarray:
    """The whole delay sequence d_0..d_{steps-1}, drawn up front so it is reproducible."""
    if seq.kind == "constant":
        return np.full(steps, seq.value, dtype=int)
    if seq.kind == "periodic":
        return np.resize(np.array(seq.sequence, dtype=int), steps)
    return rng.integers(seq.low, seq.high + 1, size=steps)


class Plant:
    """Base: keeps x(k-d) history, the drawn delays and the true mode rule."""

    n: int
    m: int
    p: int

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.Ts = scenario.Ts
        self.rng = rng
        self.d_max = scenario.model.delay.d_max
        self.delays = draw_delays(scenario.delay, scenario.steps, rng)
        self.selector = ModeSelector(scenario.model.switching, len(scenario.model.modes))
        self.process_std = np.asarray(scenario.noise.process_std)
        self.history: deque[np.ndarray] = deque(maxlen=self.d_max + 1)

    def reset(self, x0: np.ndarray) -> None:
        self.history.clear()
        for _ in range(self.d_max + 1):
            self.history.appendleft(np.array(x0, float))

    def delayed_state(self, k: int) -> tuple[np.ndarray, int]:
        d = int(self.delays[min(k, len(self.delays) - 1)])
        return self.history[d], d

    def record(self, x_next: np.ndarray) -> None:
        self.history.appendleft(x_next)

    def process_noise(self) -> np.ndarray:
        if not np.any(self.process_std):
            return 0.0
        return self.rng.normal(0.0, 1.0, size=self.process_std.shape) * self.process_std

    def output(self, x: np.ndarray, k: int) -> np.ndarray:  # true output, before sensor faults
        raise NotImplementedError

    def mode_weights(self, x: np.ndarray, k: int) -> np.ndarray:
        return self.selector.weights(k * self.Ts, x, self.output(x, k))

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        raise NotImplementedError

"""Linear switched, delayed, parameter-varying plant (the truth for linear scenarios)."""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import Scenario
from hftpc_bench.world.plants.base import Plant


class LinearPlant(Plant):
    """x+ = A_s(p) x + Ad_s x(k-d_k) + B_s(p) u + c_s + w, with the true mode s and parameter p."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().__init__(scenario, rng)
        self.modes = scenario.plant.modes
        self.n, self.m, self.p = self.modes[0].n, self.modes[0].m, self.modes[0].p
        par = scenario.plant.parameter
        self.parameter = par
        if par is None:
            self.param_values = np.zeros(scenario.steps)
        elif par.draw == "fixed":
            self.param_values = np.full(scenario.steps, par.value)
        else:
            self.param_values = rng.uniform(par.low, par.high, size=scenario.steps)
        self.last_mode = 0

    def output(self, x: np.ndarray, k: int) -> np.ndarray:
        w = self.mode_weights_raw(x, k)
        return sum(w[i] * (self.modes[i].C @ x) for i in np.flatnonzero(w))

    def mode_weights_raw(self, x: np.ndarray, k: int) -> np.ndarray:
        # the output rule needs an output; for region rules on y use mode 0's C (shared C in
        # every shipped example) to avoid a circular definition
        sw = self.selector.sw
        y0 = self.modes[0].C @ x if sw.kind == "regions" and sw.signal == "y" else None
        return self.selector.weights(k * self.Ts, x, y0)

    def mode_weights(self, x: np.ndarray, k: int) -> np.ndarray:
        return self.mode_weights_raw(x, k)

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        w = self.mode_weights_raw(x, k)
        xd, _ = self.delayed_state(k)
        pval = self.param_values[min(k, len(self.param_values) - 1)]
        x_next = np.zeros(self.n)
        for i in np.flatnonzero(w):
            md = self.modes[i]
            A, B = md.A, md.B
            if self.parameter is not None:
                A = A + pval * self.parameter.A_coeff
                B = B + pval * self.parameter.B_coeff
            x_next += w[i] * (A @ x + md.Ad @ xd + B @ u + md.c)
        x_next = x_next + self.process_noise()
        self.record(x_next)
        return x_next

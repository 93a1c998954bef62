"""Inverted pendulum on a cart with a hybrid actuator: dissertation eq. (4.1)-(4.3).

States [theta, theta_dot, x, x_dot]; input the cart force u (pneumatic + electric, one
channel). u_r = u + rho * eta with eta = eps * x4(t - d) cos(theta): the delayed state
coupling of (4.2), with x4 taken d_k samples back and held over the sample.
Sign of the force in the cart equation follows the printed B1 (+0.9635): see the scenario.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import Scenario
from hftpc_bench.world.plants.base import Plant
from hftpc_bench.world.plants.ode import integrate_sample
from hftpc_bench.world.plants.registry import register

CART_PENDULUM_DEFAULTS = {
    "g": 9.8,  # derived (docs/scenario-sources.md section 3)
    "l": 0.5,  # derived
    "m": 0.35,  # derived
    "M": 0.95,  # derived
    "rho": 0.05,  # stand-in; rho*eps = 0.0035 is derived from the printed A1d
    "eps": 0.07,  # stand-in
    "friction": 1.0,  # 1 keeps f_c = rho sin(x4) of the dissertation, 0 removes it
}


class CartPendulumPlant(Plant):
    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().__init__(scenario, rng)
        self.params = scenario.plant.parameters
        self.C = np.asarray(scenario.model.modes[0].C)
        self.n, self.m, self.p = 4, 1, self.C.shape[0]

    def output(self, x: np.ndarray, k: int) -> np.ndarray:
        return self.C @ x

    def rhs_factory(self, u: float, x4_delayed: float):
        P = self.params
        g, l, m, M = P["g"], P["l"], P["m"], P["M"]
        rho, eps, fr = P["rho"], P["eps"], P["friction"]
        a = 1.0 / (m + M)

        def rhs(_t, s):
            th, om, _pos, v = s
            fc = fr * rho * np.sin(v)
            ur = u + rho * eps * x4_delayed * np.cos(th)
            c, sn = np.cos(th), np.sin(th)
            dom = (g * sn - a * m * l * om**2 * np.sin(2 * th) / 2 + a * c * (fc - ur)) / (
                4 * l / 3 - a * m * l * c**2)
            dv = (-a * m * g * np.sin(2 * th) / 2 + 4 * a * m * l * om**2 * sn / 3
                  + 4 * a * (ur - fc) / 3) / (4 / 3 - a * m * c**2)
            return np.array([om, dom, v, dv])

        return rhs

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        xd, _ = self.delayed_state(k)
        x_next = integrate_sample(self.rhs_factory(float(u[0]), float(xd[3])), x, self.Ts)
        x_next = x_next + self.process_noise()
        self.record(x_next)
        return x_next


register("cart_pendulum", factory=CartPendulumPlant, defaults=CART_PENDULUM_DEFAULTS, dims=(4, 1),
         output_unit="rad")

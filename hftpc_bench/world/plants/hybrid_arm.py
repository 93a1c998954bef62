"""One-link robot arm driven by a pneumatic muscle (PAM) and an electric motor: eq. (4.6).

    I theta'' + b theta' + b_d theta'(t - d) + m g l_c cos(theta) = P + tau_m
    tau_P P' = -P + u_p          (pressure expressed as the torque it produces)

States [theta, theta_dot, P]; inputs [u_p (pneumatic torque command), tau_m (motor torque)].
The dissertation's Table 4.2 is lost: every default below is a documented stand-in.
The delayed term b_d theta'(t - d) stands for dry friction in the joint (Remark 1 of IV.5):
the velocity d_k samples back, held over the sample.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import Scenario
from hftpc_bench.world.plants.base import Plant
from hftpc_bench.world.plants.ode import integrate_sample
from hftpc_bench.world.plants.registry import register

ARM_DEFAULTS = {
    "m": 1.5,  # stand-in, kg
    "l": 0.30,  # stand-in, m (link length)
    "l_c": 0.15,  # stand-in, m (centre of mass)
    "I": 0.05,  # stand-in, kg m^2
    "b": 0.1,  # stand-in, N m s/rad viscous friction
    "b_d": 0.05,  # stand-in, N m s/rad delayed (dry-friction) coupling
    "tau_p": 0.1,  # stand-in, s pressure time constant
    "g": 9.81,
    "mass_scale": 1.0,  # true mass / nominal (the model covers +-10 %)
    "length_scale": 1.0,  # true length / nominal
}


class HybridActuatorArmPlant(Plant):
    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().__init__(scenario, rng)
        self.params = scenario.plant.parameters
        self.C = np.asarray(scenario.model.modes[0].C)
        self.n, self.m, self.p = 3, 2, self.C.shape[0]

    def output(self, x: np.ndarray, k: int) -> np.ndarray:
        return self.C @ x

    def physical(self) -> tuple[float, float, float]:
        """(inertia, gravity torque coefficient m g l_c) of the true arm."""
        P = self.params
        ms, ls = P["mass_scale"], P["length_scale"]
        inertia = P["I"] * ms * ls**2
        return inertia, P["m"] * ms * P["g"] * P["l_c"] * ls, P["tau_p"]

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        xd, _ = self.delayed_state(k)
        inertia, mgl, tau_p = self.physical()
        b, b_d = self.params["b"], self.params["b_d"]
        up, tm, om_d = float(u[0]), float(u[1]), float(xd[1])

        def rhs(_t, s):
            th, om, pr = s
            dom = (pr + tm - b * om - b_d * om_d - mgl * np.cos(th)) / inertia
            return np.array([om, dom, (-pr + up) / tau_p])

        x_next = integrate_sample(rhs, x, self.Ts) + self.process_noise()
        self.record(x_next)
        return x_next


register("hybrid_actuator_arm", factory=HybridActuatorArmPlant, defaults=ARM_DEFAULTS, dims=(3, 2),
         output_unit="rad")

"""The true linear plant anywhere in its polytope (plant.uncertainty, models.PolytopeDraw).

Kothare's robust MPC guarantees stability for *any* time-varying [A(k) B(k)] in the
polytope; a scalar parameter A + p A_coeff only walks one edge of it. This draws the
convex weights lam(k) over all L vertices: fixed, random per step (Dirichlet, seeded from
the plant's stream), switching between vertices with a dwell time, or adversarial (the
vertex whose next state costs most, x+' Q0 x+, under the input actually applied).
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import PolytopeDraw, Scenario
from hftpc_bench.world.plants.linear import LinearPlant
from hftpc_bench.world.plants.registry import register


def draw_weights(u: PolytopeDraw, L: int, steps: int, rng: np.random.Generator) -> np.ndarray:
    """(steps, L) convex weights drawn up front (reproducible); adversarial: zeros (chosen
    at each step from the state)."""
    if u.kind == "fixed":
        return np.tile(np.asarray(u.weights, float), (steps, 1))
    if u.kind == "random":
        return rng.dirichlet(np.full(L, u.concentration), size=steps)
    if u.kind == "switching":
        n_seg = -(-steps // u.dwell)
        if u.order == "cyclic":
            idx = np.arange(n_seg) % L
        else:
            idx = rng.integers(0, L, size=n_seg)
        return np.eye(L)[np.repeat(idx, u.dwell)[:steps]]
    return np.zeros((steps, L))


class PolytopicPlant(LinearPlant):
    """x+ = sum_i w_i(mode) sum_j lam_j (A_ij x + Ad_ij x(k-d) + B_ij u + c_i) + noise."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        super().__init__(scenario, rng)
        u = scenario.plant.uncertainty
        self.uncertainty = u
        self.L = len(u.vertices[0])
        self.A = np.array([[v.A for v in vs] for vs in u.vertices])  # (modes, L, n, n)
        self.Ad = np.array([[v.Ad for v in vs] for vs in u.vertices])
        self.B = np.array([[v.B for v in vs] for vs in u.vertices])
        self.lam = draw_weights(u, self.L, scenario.steps, rng)
        self.Q0 = np.asarray(scenario.model.Q0, float)
        self.applied: list[np.ndarray] = []  # the weights actually used, step by step

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        w = self.mode_weights_raw(x, k)
        xd, _ = self.delayed_state(k)
        x_next = np.zeros(self.n)
        for i in np.flatnonzero(w):
            # every vertex's next state: (L, n)
            nxt = self.A[i] @ x + self.Ad[i] @ xd + self.B[i] @ u + self.modes[i].c
            if self.uncertainty.kind == "adversarial":
                cost = np.einsum("ln,nm,lm->l", nxt, self.Q0, nxt)
                lam = np.eye(self.L)[int(np.argmax(cost))]
            else:
                lam = self.lam[min(k, len(self.lam) - 1)]
            x_next += w[i] * (lam @ nxt)
        self.applied.append(lam)
        x_next = x_next + self.process_noise()
        self.record(x_next)
        return x_next


def linear_plant(scenario: Scenario, rng: np.random.Generator) -> LinearPlant:
    """kind `linear`: the switched, delayed, parameter-varying plant of plant.modes, or with
    plant.uncertainty the one drawn over the polytope's vertices."""
    if scenario.plant.uncertainty is not None:
        return PolytopicPlant(scenario, rng)
    return LinearPlant(scenario, rng)


register("linear", factory=linear_plant)

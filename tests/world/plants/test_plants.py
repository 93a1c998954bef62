"""Plants integrate known cases correctly; the pendulum's numbers match the dissertation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from hftpc_bench.model.records import DelaySequence
from hftpc_bench.model.systems import delay_augment, zoh
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.world.plants import make_plant
from hftpc_bench.world.plants.base import draw_delays
from tests.conftest import SCENARIOS

G, L, M_PEND, M_CART = 9.8, 0.5, 0.35, 0.95


def test_pendulum_derived_parameters_reproduce_printed_continuous_A1_B1():
    """g, l, m, M (docs/scenario-sources.md) give the printed A1, B1 (to their rounding)."""
    a = 1.0 / (M_PEND + M_CART)
    a21 = G / (4 * L / 3 - a * M_PEND * L)
    a41 = -a * M_PEND * G / (4 / 3 - a * M_PEND)
    b2 = -a / (4 * L / 3 - a * M_PEND * L)
    b4 = (4 * a / 3) / (4 / 3 - a * M_PEND)
    printed = [18.4210, -2.4787, -1.4454, 0.9635]
    np.testing.assert_allclose([a21, a41, b2, b4], printed, rtol=5e-4)
    assert abs(a - 0.769) < 5e-4  # the printed a
    # and the scenario file carries exactly these derived values
    sc_text = (SCENARIOS / "fuzzy_pendulum.yaml").read_text()
    for v in (a21, a41, b2, b4):
        assert f"{v:.6f}" in sc_text


def test_pendulum_rule1_zoh_reproduces_surviving_discrete_entries():
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    A1, B1 = sc.model.modes[0].A, sc.model.modes[0].B
    assert round(A1[0, 0], 4) == 1.0083
    assert round(A1[1, 0], 3) == 0.554  # expm gives 0.5541; Euler would give 0.5526
    assert round(A1[3, 0], 4) == -0.0746
    np.testing.assert_allclose(B1.ravel(), [-0.00065, -0.0435, 0.00043, 0.0289], atol=6e-5)


def test_zoh_matches_matrix_exponential_with_offset():
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    c = np.array([0.0, 0.5])
    Ad, Bd, cd = zoh(A, B, 0.1, c)
    big = np.zeros((4, 4))
    big[:2, :2], big[:2, 2:3], big[:2, 3] = A, B, c
    E = expm(big * 0.1)
    np.testing.assert_allclose(Ad, E[:2, :2], atol=1e-12)
    np.testing.assert_allclose(Bd, E[:2, 2:3], atol=1e-12)
    np.testing.assert_allclose(cd, E[:2, 3], atol=1e-12)


def test_linear_plant_equals_exact_recursion_with_delay_and_parameter():
    sc = load_scenario(SCENARIOS / "validation" / "kothare1996_constrained.yaml")
    rng = np.random.default_rng(3)
    plant = make_plant(sc, rng)
    plant.reset(np.array([1.0, 0.0]))
    alphas = plant.param_values
    x = np.array([1.0, 0.0])
    for k in range(20):
        u = np.array([0.3 * np.sin(k)])
        x_next = plant.step(x, u, k)
        A = np.array([[1.0, 0.1], [0.0, 1.0 - 0.1 * alphas[k]]])
        np.testing.assert_allclose(x_next, A @ x + np.array([0.0, 0.0787]) * u[0], atol=1e-14)
        x = x_next
    assert alphas.min() >= 0.1 and alphas.max() <= 10.0 and alphas.std() > 1.0


def test_delayed_linear_plant_matches_augmented_model():
    sc = load_scenario(SCENARIOS / "hybrid_arm.yaml")
    A, Ad, B = sc.model.modes[0].A, sc.model.modes[0].Ad, sc.model.modes[0].B
    d = 2
    Abar, Bbar = delay_augment(A, Ad, B, d, 2)
    xs = [np.array([0.1, 0.0, 2.0])] * 3
    z = np.concatenate(xs)
    for _ in range(10):
        u = np.array([0.5, -0.1])
        hist = xs[::-1]  # hist[0] = x(k)
        x_next = A @ hist[0] + Ad @ hist[d] + B @ u
        z = Abar @ z + Bbar @ u
        xs.append(x_next)
        np.testing.assert_allclose(z[:3], x_next, atol=1e-12)


@pytest.mark.slow
def test_cart_pendulum_linearises_to_rule1_near_upright():
    """Small-angle free response of the nonlinear ODE matches ZOH of rule 1 (friction off)."""
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    sc = replace(sc, plant=replace(sc.plant, parameters={**sc.plant.parameters, "rho": 0.0}),
                 delay=DelaySequence("constant", 1))
    plant = make_plant(sc, np.random.default_rng(0))
    x0 = np.array([1e-4, 0.0, 0.0, 0.0])
    plant.reset(x0)
    u = np.array([0.01])
    x1 = plant.step(x0, u, 0)
    md = sc.model.modes[0]
    np.testing.assert_allclose(x1, md.A @ x0 + md.B @ u, rtol=2e-3, atol=1e-9)


def test_cart_pendulum_conserves_energy_without_input_and_friction():
    """With no force or friction, the pendulum-on-cart's mechanical energy is conserved.

    The dissertation's model (4.1) is the standard Lagrangian model with a massless-rod
    approximation; its energy E = (M+m)/2 v^2 + m l v w cos(th) + 2/3 m l^2 w^2 + m g l cos(th)
    is invariant (checked numerically over 1 s of a large swing).
    """
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    sc = replace(sc, plant=replace(sc.plant, parameters={**sc.plant.parameters, "rho": 0.0}),
                 delay=DelaySequence("constant", 1))
    plant = make_plant(sc, np.random.default_rng(0))
    P = plant.params
    m, Mc, l, g = P["m"], P["M"], P["l"], P["g"]

    def energy(s):
        th, w, _x, v = s
        # cart + uniform rod of half-length l, theta from upright (Lagrangian of the model)
        return ((Mc + m) / 2 * v**2 + m * l * v * w * np.cos(th) + 2 / 3 * m * l**2 * w**2
                + m * g * l * np.cos(th))

    x = np.array([0.5, 0.0, 0.0, 0.0])
    plant.reset(x)
    e0 = energy(x)
    for k in range(33):
        x = plant.step(x, np.zeros(1), k)
    assert abs(energy(x) - e0) < 1e-6 * abs(e0)
    assert abs(x[0]) > 0.5  # it really fell


def test_arm_at_rest_equilibrium_and_pressure_time_constant():
    sc = load_scenario(SCENARIOS / "hybrid_arm.yaml")
    sc = replace(sc, delay=DelaySequence("constant", 1))
    plant = make_plant(sc, np.random.default_rng(0))
    _, mgl, tau_p = plant.physical()
    x = np.array([0.0, 0.0, mgl])  # pressure torque balances gravity at theta = 0
    plant.reset(x)
    x1 = plant.step(x, np.array([mgl, 0.0]), 0)
    np.testing.assert_allclose(x1, x, atol=1e-9)
    # pressure alone: first-order lag with time constant tau_p (closed form), arm clamped by
    # the motor torque that cancels gravity and the pressure exactly is not needed: check P only
    x = np.array([0.0, 0.0, 0.0])
    plant.reset(x)
    x1 = plant.step(x, np.array([1.0, 0.0]), 0)
    assert abs(x1[2] - (1 - np.exp(-sc.Ts / tau_p))) < 1e-7


def test_random_delays_are_seeded_and_within_range():
    seq = DelaySequence("random", 0, (), 1, 3)
    a = draw_delays(seq, 500, np.random.default_rng(7))
    b = draw_delays(seq, 500, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert set(np.unique(a)) == {1, 2, 3}
    per = draw_delays(DelaySequence("periodic", 0, (1, 2)), 5, np.random.default_rng(0))
    assert per.tolist() == [1, 2, 1, 2, 1]

"""The reference trajectory (controllers/trajectory.py): exact model dynamics with delay,
offset and fault, tracking a sinusoid, affinity in (r, f), and the `auto` target setting."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.controllers.trajectory import resolve_target, trajectory_map
from hftpc_bench.model.records import ReferenceSpec
from hftpc_bench.spec.scenario import load_scenario

from ..conftest import scenario_path
from .qp_mpc.qp_problems import make_mode, make_model

TS = 0.02
OMEGA = 2 * np.pi * 0.5


def double_integrator():
    """x = [position, velocity], Ts = 0.02: a position sequence can be followed exactly."""
    A = [[1.0, TS], [0.0, 1.0]]
    B = [[TS ** 2 / 2], [TS]]
    return make_model(make_mode(A, B, [[1.0, 0.0]]), np.eye(2), [[1e-2]])


def sine(k0: int, L: int, amp: float = 0.4) -> np.ndarray:
    return amp * np.sin(OMEGA * TS * (k0 + np.arange(L)))[:, None]


def test_trajectory_satisfies_the_model_dynamics_exactly_with_delay_offset_and_fault() -> None:
    sc = load_scenario(scenario_path("hybrid_arm"))
    model, mode = sc.model, sc.model.modes[0]
    tm = trajectory_map(model, mode, 21, with_fault=True)
    f = np.array([-0.7, 0.2])
    r = 0.3 * (1 - np.cos(2 * np.pi * 0.25 * TS * (40 + np.arange(21))))[:, None]
    tr = tm.at(r, f)
    n, d = mode.n, tm.d_nom
    assert d == 2 and tm.nz == 3 * n  # nominal delay (1 + 2 + 1) // 2, d_max = 2
    x = {i - j: tr.z[i, j * n:(j + 1) * n] for i in range(22) for j in range(3)}
    for i in range(21):  # x(i+1) = A x(i) + Ad x(i-d) + B u(i) + c + E f, the model's own
        rhs = mode.A @ x[i] + mode.Ad @ x[i - d] + mode.B @ tr.u[i] + mode.c + mode.E @ f
        assert np.abs(tr.x[i + 1] - rhs).max() <= 1e-12 * (1 + np.abs(rhs).max())
        assert np.array_equal(tr.z[i + 1, n:2 * n], tr.z[i, :n])  # the delayed copies shift
    assert np.abs(tr.x[:21, 0] - r[:, 0]).max() < 1e-3  # and the angle follows r


def test_trajectory_tracks_a_sinusoid_on_a_double_integrator() -> None:
    model = double_integrator()
    tm = trajectory_map(model, model.modes[0], 41, with_fault=False)
    r = sine(7, 41)
    tr = tm.at(r)
    assert np.abs(tr.x[:41, 0] - r[:, 0]).max() < 1e-4
    # velocity from the positions: (r(i+1) - r(i)) / Ts - Ts u(i) / 2, exact for this model
    t = TS * (7 + np.arange(40))
    v_exact = 0.4 * OMEGA * np.cos(OMEGA * t)
    assert np.abs(tr.x[:40, 1] - v_exact).max() < 0.02 * 0.4 * OMEGA
    # and the input is the acceleration -omega^2 r (a static target would say u = 0)
    assert np.abs(tr.u[5:35, 0] + OMEGA ** 2 * r[5:35, 0]).max() < 0.05 * 0.4 * OMEGA ** 2


def test_trajectory_map_is_affine_and_the_fault_counts_only_when_asked() -> None:
    model = double_integrator()
    mode = model.modes[0]
    r1, r2, f = sine(0, 10), sine(3, 10, 0.2), np.array([0.3])
    with_f = trajectory_map(model, mode, 10, with_fault=True)
    a, b = with_f.at(r1, f), with_f.at(r2, f)
    ab = with_f.at(0.5 * (r1 + r2), f)
    assert np.allclose(ab.z, 0.5 * (a.z + b.z), atol=1e-12)
    assert not np.allclose(with_f.at(r1, f).u, with_f.at(r1, 0 * f).u)
    # u_r absorbs a known additive fault (E = B): u + f is what the fault-free one applies
    assert np.allclose(with_f.at(r1, f).u + f, with_f.at(r1, 0 * f).u, atol=1e-9)
    without = trajectory_map(model, mode, 10, with_fault=False)
    assert np.array_equal(without.at(r1, f).u, without.at(r1, None).u)


def test_resolve_target() -> None:
    smooth = (ReferenceSpec("raised_cosine", amplitude=0.3, frequency=0.25),)
    steps = (ReferenceSpec("step", value=0.0, final=1.0, time=1.0),)
    assert resolve_target("auto", smooth) == "trajectory"
    assert resolve_target("auto", steps) == "static"
    assert resolve_target("auto", smooth + steps) == "static"
    assert resolve_target("static", smooth) == "static"
    assert resolve_target("trajectory", steps) == "trajectory"
    with pytest.raises(ValueError):
        resolve_target("moving", smooth)


def test_the_past_of_the_initial_history_is_held_at_x0() -> None:
    """The initial history z(0) = [x(0); x(-1); x(-2)] of a delayed model: its past is held
    at x(0) (the last least-squares term), with and without the fault, to 1e-8 of |x(0)|;
    left free (or pulled to 0), the delayed term would shape the first samples with a past
    no real motion had (measured then: |x(-j) - x(0)| = |x(0)| = 1.18)."""
    sc = load_scenario(scenario_path("hybrid_arm"))
    model, mode = sc.model, sc.model.modes[0]
    tm = trajectory_map(model, mode, 21, with_fault=True)
    assert model.delay.d_max == 2
    r = 0.3 * (1 - np.cos(2 * np.pi * 0.25 * TS * (40 + np.arange(21))))[:, None]
    n = mode.n
    for f in (np.zeros(2), np.array([-0.7, 0.2])):
        z0 = tm.at(r, f).z[0]
        x0 = z0[:n]
        assert np.abs(x0).max() > 0.5  # a real initial state, not the trivial one
        for j in (1, 2):
            assert np.abs(z0[j * n:(j + 1) * n] - x0).max() <= 1e-8 * np.abs(x0).max(), j

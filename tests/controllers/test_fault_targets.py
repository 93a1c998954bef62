"""Fault-aware, bounded targets (controllers/fault_targets.py, docs/formulations.md §7c): the
loss estimate from the additive-equivalent fault, and a 2-input system with a known answer,
one actuator at 95 % loss, the other taking the load within its bounds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hftpc_bench.controllers.fault_targets import (
    ALPHA_CAP,
    TARGET_MARGIN,
    FaultTargets,
    LOEEstimate,
)
from hftpc_bench.controllers.trajectory import static_target

from .qp_mpc.qp_problems import make_mode, make_model

# x+ = 0.5 x + u1 + u2 + c: at rest at x = r the inputs must supply (1 - 0.5) r - c
A, C_OFF = 0.5, -0.2  # a constant load: the equilibrium at r = 1 needs u1 + u2 = 0.7


def two_input(u_max=(20.0, 20.0), loe=(0.95, 0.0)):
    mode = make_mode([[A]], [[1.0, 1.0]], [[1.0]], c=[C_OFF])
    model = make_model(mode, [[1.0]], np.eye(2), u_min=[-v for v in u_max], u_max=u_max)
    return dataclasses.replace(model, loe_max=np.array(loe, float)), mode


def estimate(ft: FaultTargets | LOEEstimate, alpha: float, u: np.ndarray, steps: int = 20):
    """Feed the additive equivalent f = -alpha u of a loss on actuator 1."""
    out = None
    for _ in range(steps):
        f = np.array([-alpha * u[0], 0.0])
        out = ft.update(f, u)
    return out


def test_loss_is_estimated_from_the_additive_equivalent_and_held_when_u_is_near_zero():
    model, _ = two_input()
    est = LOEEstimate(model)
    estimate(est, 0.95, np.array([3.0, 1.0]))
    assert est.alpha[0] == pytest.approx(0.95, abs=1e-9)
    assert est.alpha[1] == 0.0  # loe_max = 0: the channel is not read as a loss
    # u ~ 0 on the faulty channel: -f/u says nothing, the estimate is held
    est.update(np.array([0.4, 0.0]), np.array([1e-4, 1.0]))
    assert est.alpha[0] == pytest.approx(0.95, abs=1e-9)
    # an apparent total loss is capped (an actuator estimated dead would never be used,
    # so never measured, again)
    estimate(est, 1.3, np.array([3.0, 1.0]))
    assert est.alpha[0] == ALPHA_CAP


def test_no_loss_keeps_alpha_zero_and_a_loss_beyond_the_design_is_an_event():
    model, _ = two_input(loe=(0.5, 0.0))
    est = LOEEstimate(model)
    assert estimate(est, 0.01, np.array([2.0, 1.0])) == (False, None)
    assert not est.active  # below the tolerance: no loss
    events = [est.update(np.array([-0.9 * 2.0, 0.0]), np.array([2.0, 1.0]))[1]
              for _ in range(10)]
    said = [e for e in events if e]
    assert len(said) == 1 and "loe_beyond_design" in said[0] and "0.50" in said[0]


def test_static_target_moves_the_load_to_the_healthy_actuator():
    model, mode = two_input()
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([3.0, 1.0]))
    assert ft.active
    x, u = ft.static(mode, np.array([1.0]))
    # known answer: 0.05 u1 + u2 = 0.7 with the least effort u'u: u = 0.7 [0.05, 1] / 1.0025
    assert x == pytest.approx([1.0], abs=1e-9)
    assert u == pytest.approx(0.7 * np.array([0.05, 1.0]) / 1.0025, abs=1e-9)
    # the fault-free target with u_comp (the old law) splits the load equally and asks the
    # failed actuator for more: u1 = 0.35 + 0.95 * u1 ... far from where the load can go
    _, u_free = static_target(model, mode, np.array([1.0]))
    assert u_free == pytest.approx([0.35, 0.35], abs=1e-9)


def test_static_target_stays_inside_the_bounds_when_the_healthy_actuator_is_short():
    # the healthy actuator can give 0.4 (0.38 inside the target's margin): the rest, 0.32,
    # has to come from the 5 % left of the other, u1 = 0.32 / 0.05 = 6.4
    model, mode = two_input(u_max=(20.0, 0.4))
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([3.0, 0.3]))
    x, u = ft.static(mode, np.array([1.0]))
    hi2 = 0.4 - TARGET_MARGIN * 0.4
    assert u[1] == pytest.approx(hi2, abs=1e-7)
    # (the tracking weight is finite: x misses r by ~3e-5, u1 by ~1e-4 relative)
    assert u[0] == pytest.approx((0.7 - hi2) / 0.05, rel=1e-3)
    assert x == pytest.approx([1.0], abs=1e-4)
    assert ft.qp_solves == 1


def test_trajectory_is_the_bounded_target_from_a_state_at_rest():
    model, mode = two_input(u_max=(20.0, 0.4))
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([3.0, 0.3]))
    preview = np.ones((15, 1))
    tr = ft.trajectory(mode, preview, np.array([1.0]))  # starts at rest at r
    lo, hi = -0.4 + TARGET_MARGIN * 0.4, 0.4 - TARGET_MARGIN * 0.4
    assert tr.u[:, 1].max() <= hi + 1e-7 and tr.u[:, 1].min() >= lo - 1e-7
    assert np.abs(tr.x[:15, 0] - 1.0).max() < 1e-3  # the bounded target still tracks r
    assert tr.u[0] == pytest.approx([(0.7 - hi) / 0.05, hi], rel=1e-3)
    # the trajectory obeys the faulty model: x+ = 0.5 x + 0.05 u1 + u2 + c
    for i in range(15):
        nxt = A * tr.x[i, 0] + 0.05 * tr.u[i, 0] + tr.u[i, 1] + C_OFF
        assert tr.x[i + 1, 0] == pytest.approx(nxt, abs=1e-9)
    # the next step starts from this trajectory's x(1), not from a state chosen freely
    tr2 = ft.trajectory(mode, preview, np.array([5.0]))
    assert tr2.x[0, 0] == pytest.approx(tr.x[1, 0], abs=1e-12)


def test_without_a_loss_nothing_is_active():
    model, mode = two_input()
    ft = FaultTargets(model)
    assert ft.update(np.array([0.3, -0.2]), np.array([1.0, 1.0])) is None
    assert not ft.active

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


def test_static_target_keeps_the_delivered_split_while_the_faulty_actuator_can_give_it():
    model, mode = two_input()  # |u| <= 20: 5 % of the first still delivers up to 0.95
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([3.0, 1.0]))
    assert ft.active
    x, u = ft.static(mode, np.array([1.0]))
    # the fault-free target splits the load 0.7 equally (least effort); the delivered
    # torque keeps that split, so the failed actuator is commanded 0.35 / 0.05 = 7
    _, u_free = static_target(model, mode, np.array([1.0]))
    assert u_free == pytest.approx([0.35, 0.35], abs=1e-9)
    assert x == pytest.approx([1.0], abs=1e-9)
    assert u == pytest.approx([0.35 / 0.05, 0.35], abs=1e-9)
    assert ft.qp_solves == 0


def test_static_target_moves_the_load_to_the_healthy_actuator_within_the_bounds():
    # known answer: |u| <= 2, so the failed actuator can deliver at most 5 % of 1.9 (its
    # bound less the target's margin) = 0.095; the healthy one carries the rest, 0.605
    model, mode = two_input(u_max=(2.0, 2.0))
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([1.5, 0.5]))
    x, u = ft.static(mode, np.array([1.0]))
    hi = 2.0 - TARGET_MARGIN * 2.0
    # (the tracking weight is finite: x misses r by ~1e-7)
    assert u[0] == pytest.approx(hi, abs=1e-6)
    assert u[1] == pytest.approx(0.7 - 0.05 * hi, abs=1e-5)
    assert abs(u[1]) <= hi and x == pytest.approx([1.0], abs=1e-5)
    assert ft.qp_solves == 1


def test_trajectory_moves_the_load_from_a_state_at_rest_and_obeys_the_faulty_model():
    model, mode = two_input(u_max=(2.0, 2.0))
    ft = FaultTargets(model)
    estimate(ft, 0.95, np.array([1.5, 0.5]))
    preview = np.ones((15, 1))
    tr = ft.trajectory(mode, preview, np.array([1.0]))  # starts at rest at r
    hi = 2.0 - TARGET_MARGIN * 2.0
    assert np.abs(tr.u).max() <= hi + 1e-7
    assert np.abs(tr.x[:15, 0] - 1.0).max() < 1e-3  # the bounded target still tracks r
    assert tr.u[0] == pytest.approx([hi, 0.7 - 0.05 * hi], abs=1e-3)
    assert ft.pinned == 1 and ft.qp_solves == 1
    # the trajectory obeys the faulty model: x+ = 0.5 x + 0.05 u1 + u2 + c
    for i in range(15):
        nxt = A * tr.x[i, 0] + 0.05 * tr.u[i, 0] + tr.u[i, 1] + C_OFF
        assert tr.x[i + 1, 0] == pytest.approx(nxt, abs=1e-9)
    # while the bounds bind, the next step starts from this trajectory's x(1), not from a
    # state chosen freely (nor from the estimate)
    tr2 = ft.trajectory(mode, preview, np.array([5.0]))
    assert tr2.x[0, 0] == pytest.approx(tr.x[1, 0], abs=1e-12)


def test_without_a_loss_nothing_is_active():
    model, mode = two_input()
    ft = FaultTargets(model)
    assert ft.update(np.array([0.3, -0.2]), np.array([1.0, 1.0])) is None
    assert not ft.active


def test_the_qp_targets_have_no_margin_and_start_at_the_estimate_where_the_bounds_bind():
    model, mode = two_input(u_max=(2.0, 2.0))
    ft = FaultTargets.for_qp(model)
    estimate(ft, 0.95, np.array([1.5, 0.5]))
    preview = np.ones((15, 1))
    tr = ft.trajectory(mode, preview, np.array([1.0]))
    assert tr.u[0] == pytest.approx([2.0, 0.6], abs=1e-3)  # the full box: 5 % of 2 = 0.1
    # the next bounded trajectory starts at the estimate, not at this one's x(1)
    tr2 = ft.trajectory(mode, preview, np.array([0.8]))
    assert tr2.x[0, 0] == pytest.approx(0.8, abs=1e-12)
    assert ft.describe()["bounded_start"] == "estimate"

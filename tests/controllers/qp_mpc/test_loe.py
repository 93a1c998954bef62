"""qp-mpc under an estimated loss of effectiveness (controllers/qp_mpc/loe.py, docs/formulations.md
§7c): a 2-input system with a known answer, one actuator at 95 % loss, the other taking the
load; the target trajectory solves the faulty prediction (the fault counted once); without a
loss nothing changes."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.controllers.fault_targets import FaultTargets
from hftpc_bench.controllers.qp_mpc.controller import QPMPC
from hftpc_bench.controllers.qp_mpc.loe import LOEPredictions, loe_stage_targets
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings

from ..test_fault_targets import C_OFF, A, estimate, two_input
from .qp_problems import context, scenario_with


def closed_loop(model, alpha: float, steps: int, **settings):
    """qp-mpc on the true plant x+ = A x + (1 - alpha) u1 + u2 + c from rest at r = 1 (the
    fault-free equilibrium), handed the exact additive equivalent f = -alpha u1(k-1)."""
    ctl = QPMPC(scenario_with(model, horizon=10, **settings))
    x, u = 1.0, np.array([0.35, 0.35])
    out = []
    for k in range(steps):
        ctx = context(model, [[x]], u_prev=u, preview=np.ones((11, 1)),
                      fa_hat=np.array([-alpha * u[0], 0.0]), k=k)
        res = ctl.step(ctx)
        assert not res.failed
        u = np.asarray(res.u, float)
        x = A * x + (1.0 - alpha) * u[0] + u[1] + C_OFF
        out.append((x, u.copy(), res))
    return ctl, out


@pytest.mark.parametrize("target", ["static", "trajectory"])
def test_at_a_95_percent_loss_qp_mpc_puts_the_load_on_the_healthy_actuator(target):
    # known answer (as hftpc's target in test_fault_targets.py, without its margin: the
    # QP holds the bounds): |u| <= 2, so the failed actuator delivers at most 5 % of 2 =
    # 0.1; the healthy one carries the rest of the 0.7 the equilibrium at r = 1 needs, 0.6
    # (without §7c qp-mpc splits the commands equally, 0.667 each, the failed one
    # delivering 0.033)
    model, _ = two_input(u_max=(2.0, 2.0))
    ctl, out = closed_loop(model, 0.95, 40, target=target)
    x, u, res = out[-1]
    hi = 2.0
    assert u[0] == pytest.approx(hi, abs=1e-4)
    assert u[1] == pytest.approx(0.7 - 0.05 * hi, abs=1e-4)
    assert x == pytest.approx(1.0, abs=1e-4)
    assert res.info["alpha_hat"][0] == pytest.approx(0.95, abs=1e-9)
    # the faulty prediction was made once (alpha_hat did not move) and is described
    d = ctl.describe()["loe_target"]
    assert d["loe_predictions_built"] == 1 and d["loe_channels"] == [1]


def test_the_fault_is_counted_once_the_target_trajectory_solves_the_faulty_prediction():
    model, mode = two_input(u_max=(2.0, 2.0))
    ft = FaultTargets.for_qp(model)
    u_prev = np.array([1.5, 0.5])
    estimate(ft, 0.95, u_prev)
    # an additive rest on top of the loss: f = -alpha u1 + 0.03 on actuator 1
    ft.update(np.array([-0.95 * u_prev[0] + 0.03, 0.0]), u_prev)
    assert ft.f_add == pytest.approx([0.03, 0.0], abs=1e-9)
    settings = QPMPCSettings(horizon=8)
    pred = LOEPredictions(model, settings).get(mode, ft.alpha)
    assert pred.Bbar[0] == pytest.approx([0.05, 1.0], abs=1e-12)  # B (I - diag(alpha_hat))
    Zs, Us, Zr = loe_stage_targets(ft, model, mode, np.ones((9, 1)), np.array([0.3]),
                                   pred.N, pred.nz, trajectory=True)
    # z_r(1..N) = the prediction from z_r(0) under u_r with e = E f_add + c: the additive
    # part the loss explains is not added again
    e = pred.E @ ft.f_add + pred.c
    assert pred.predict(Zr[0], Us, e).ravel() == pytest.approx(Zs, abs=1e-9)
    assert np.abs(Us).max() <= 2.0 + 1e-7
    assert ft.pinned > 0  # the bounds bind: the bounded target, started at the estimate
    assert Zr[0, 0] == pytest.approx(0.3, abs=1e-12)


def test_the_prediction_is_remade_only_when_alpha_hat_moves():
    model, mode = two_input()
    preds = LOEPredictions(model, QPMPCSettings(horizon=5))
    p1 = preds.get(mode, np.array([0.5, 0.0]))
    assert preds.get(mode, np.array([0.5, 0.0])) is p1 and preds.built == 1
    assert preds.get(mode, np.array([0.6, 0.0])) is not p1 and preds.built == 2


@pytest.mark.parametrize("fa", [[0.0, 0.0], [0.0, 0.4], [0.01, -0.2]])
def test_without_an_estimated_loss_qp_mpc_is_unchanged(fa):
    # fa on the channel that cannot lose effectiveness (loe_max = 0), or a loss below the
    # tolerance: alpha_hat = 0 and the plan is bit for bit the one without loe_target
    model, _ = two_input(u_max=(2.0, 2.0))
    plans = []
    for loe_target in (True, False):
        ctl = QPMPC(scenario_with(model, horizon=10, loe_target=loe_target))
        ctx = context(model, [[0.4]], u_prev=np.array([1.0, 1.0]), preview=np.ones((11, 1)),
                      fa_hat=np.asarray(fa, float))
        res = [ctl.step(ctx) for _ in range(3)]
        plans.append(np.concatenate([r.u for r in res]))
        assert "alpha_hat" not in res[-1].info
    assert np.array_equal(plans[0], plans[1])

"""robust-qp-mpc (scenario-tree MPC over the vertices) and the plant drawn over the polytope."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.spec.scenario import load_scenario_text

# one vertex (the nominal model), state delay, input and output bounds, a step reference
ONE_VERTEX = textwrap.dedent("""\
    name: one_vertex
    Ts: 0.1
    steps: 40
    seed: 2
    model:
      modes:
        - A: [[1.0, 0.1], [0.0, 0.95]]
          B: [[0.0], [0.1]]
          C: [[1.0, 0.0], [0.0, 1.0]]
          Ad: [[0.0, 0.0], [0.0, 0.05]]
      delay: {min: 0, max: 2}
      weights: {Q0: [[1.0, 0.0], [0.0, 0.1]], R0: 0.01}
      bounds: {u_max: [1.5], y_max: [1.2, 2.0]}
    plant:
      kind: linear
    delay: {kind: random, range: [0, 2]}
    reference: {kind: step, value: 0.0, final: 1.0, time: 0.5}
    initial: {x0: [0.3, 0.0], x0_hat: [0.3, 0.0]}
    observer: {design: measured_state, estimate: none}
    controllers:
      qp-mpc: {horizon: 12, du_weight: 0.05}
      robust-qp-mpc: {horizon: 12, du_weight: 0.05, robust_horizon: 2}
    """)

# x+ = 1.5 x + b u with b in [0.5, 2]; the nominal model is the weak vertex b = 0.5
TWO_VERTEX = textwrap.dedent("""\
    name: two_vertex
    Ts: 0.1
    steps: 60
    seed: 1
    model:
      modes:
        - A: [[1.5]]
          B: [[0.5]]
          C: [[1.0]]
          vertices:
            - {B: [[0.5]]}
            - {B: [[2.0]]}
      weights: {Q0: 1.0, R0: 0.001}
    plant:
      kind: linear
      uncertainty: {kind: random}
    initial: {x0: [1.0], x0_hat: [1.0]}
    observer: {design: measured_state, estimate: none}
    controllers:
      qp-mpc: {horizon: 10}
      robust-qp-mpc: {horizon: 10}
    """)


@pytest.mark.slow
def test_single_vertex_reduces_to_qp_mpc():
    sc = load_scenario_text(ONE_VERTEX)
    a = simulate_controller(sc, "qp-mpc")
    b = simulate_controller(sc, "robust-qp-mpc")
    assert a.status == b.status == "ok"
    ua, ub = a.frame()["u_0"].to_numpy(), b.frame()["u_0"].to_numpy()
    assert np.abs(ua).max() > 0.5  # the bounds and the step are exercised
    np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-6 * np.abs(ua).max())


@pytest.mark.slow
def test_single_vertex_with_a_reference_trajectory_reduces_to_qp_mpc():
    """A smooth reference: both follow the same reference trajectory (target auto ->
    trajectory), so with one vertex the inputs agree as with static targets."""
    text = ONE_VERTEX.replace(
        "reference: {kind: step, value: 0.0, final: 1.0, time: 0.5}",
        "reference: {kind: sine, offset: 0.0, amplitude: 0.8, frequency: 0.2}")
    sc = load_scenario_text(text)
    a = simulate_controller(sc, "qp-mpc")
    b = simulate_controller(sc, "robust-qp-mpc")
    assert a.status == b.status == "ok"
    assert a.describe["target"] == b.describe["target"] == "trajectory"
    ua, ub = a.frame()["u_0"].to_numpy(), b.frame()["u_0"].to_numpy()
    assert np.abs(ua).max() > 0.5
    np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-6 * np.abs(ua).max())


def test_robust_keeps_two_vertex_system_stable_where_nominal_qp_mpc_diverges():
    sc = load_scenario_text(TWO_VERTEX)
    nominal = simulate_controller(sc, "qp-mpc")
    robust = simulate_controller(sc, "robust-qp-mpc")
    assert nominal.status == "diverged"
    assert robust.status == "ok"
    x = robust.frame()["x_0"].to_numpy()
    assert abs(x[-1]) < 1e-6 and np.abs(x).max() < 1.1
    assert robust.describe["scenarios_per_tree"] == [2]


def test_tree_size_and_non_anticipativity():
    from hftpc_bench.controllers.qp_mpc.robust import branches_of, build_tree

    sc = load_scenario_text(TWO_VERTEX)
    s = sc.settings_of("robust-qp-mpc").__class__(horizon=5, robust_horizon=2)
    tree = build_tree(sc.model, branches_of(sc.model, sc.model.modes, s), s)
    # nodes: stage 0 shared (1), stage 1 per first vertex (2), stages 2..4 per scenario (4 x 3)
    assert tree.S == 4 and tree.n_theta == 1 + 2 + 4 * 3
    assert tree.scen_branch.tolist()[1] == [0, 1, 1, 1, 1]


POLY4 = textwrap.dedent("""\
    name: poly4
    Ts: 0.1
    steps: 30
    seed: 3
    model:
      modes:
        - A: [[1.0, 0.1], [0.0, 0.9]]
          B: [[0.0], [0.0787]]
          C: [[1.0, 0.0], [0.0, 1.0]]
          vertices:
            - {A: [[1.0, 0.1], [0.0, 0.99]]}
            - {A: [[1.0, 0.1], [0.0, 0.0]]}
            - {A: [[1.0, 0.1], [0.0, 0.99]], B: [[0.0], [0.05]]}
            - {A: [[1.0, 0.1], [0.0, 0.0]], B: [[0.0], [0.05]]}
      weights: {Q0: [[1.0, 0.0], [0.0, 0.0]], R0: 2.0e-5}
      bounds: {u_max: [2.0]}
    plant:
      kind: linear
      uncertainty: UNC
    initial: {x0: [1.0, 0.0], x0_hat: [1.0, 0.0]}
    observer: {design: measured_state, estimate: none}
    """)


def _plant(unc: str):
    from hftpc_bench.world.plants import make_plant

    sc = load_scenario_text(POLY4.replace("UNC", unc))
    plant = make_plant(sc, np.random.default_rng(0))
    plant.reset(sc.x0)
    return sc, plant


@pytest.mark.parametrize("unc", ["{kind: random}", "{kind: random, concentration: 0.3}",
                                 "{kind: switching, dwell: 4}", "{kind: adversarial}",
                                 "{kind: fixed, weights: [0.1, 0.2, 0.3, 0.4]}"])
def test_four_vertex_plant_runs_and_stays_in_the_polytope(unc):
    sc, plant = _plant(unc)
    x, u = np.array(sc.x0), np.array([0.5])
    verts = sc.plant.uncertainty.vertices[0]
    for k in range(12):
        x_next = plant.step(x, u, k)
        lam = plant.applied[-1]
        assert lam.min() >= 0 and abs(lam.sum() - 1) < 1e-12
        want = sum(lam_j * (v.A @ x + v.B @ u) for lam_j, v in zip(lam, verts, strict=True))
        np.testing.assert_allclose(x_next, want, atol=1e-12)
        if "adversarial" in unc:
            costs = [float((v.A @ x + v.B @ u) @ sc.model.Q0 @ (v.A @ x + v.B @ u))
                     for v in verts]
            assert int(np.argmax(lam)) == int(np.argmax(costs))
        if "dwell" in unc and k % 4:
            assert np.array_equal(lam, plant.applied[-2])
        x = x_next
    run = simulate_controller(sc, "qp-mpc")
    assert run.steps_run == sc.steps


@pytest.mark.parametrize(("unc", "key"), [
    ("{kind: random, dwell: 3}", "plant.uncertainty.dwell"),
    ("{kind: fixed, weights: [0.5, 0.5]}", "plant.uncertainty.weights"),
    ("{kind: fixed, weights: [0.5, 0.5, 0.5, -0.5]}", "plant.uncertainty.weights"),
    ("{kind: switching, concentration: 2}", "plant.uncertainty.concentration"),
    ("{kind: random, spread: 2}", "plant.uncertainty.spread"),
])
def test_bad_uncertainty_is_refused_with_its_line(unc, key):
    with pytest.raises(InputError) as info:
        load_scenario_text(POLY4.replace("UNC", unc), file="p.yaml")
    assert info.value.file == "p.yaml" and info.value.line == 19 and key in str(info.value)


def test_plant_vertices_without_uncertainty_are_refused():
    own = textwrap.dedent("""\
          kind: linear
          modes:
            - A: [[1.0, 0.1], [0.0, 0.9]]
              B: [[0.0], [0.0787]]
              C: [[1.0, 0.0], [0.0, 1.0]]
              vertices:
                - {A: [[1.0, 0.1], [0.0, 0.5]]}
        """)
    text = POLY4.replace("  kind: linear\n  uncertainty: UNC\n", textwrap.indent(own, "  "))
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="p.yaml")
    assert "plant.modes[0].vertices" in str(info.value) and info.value.line == 23
    ok = load_scenario_text(text.replace("plant:\n", "plant:\n  uncertainty: {kind: random}\n"))
    assert ok.plant.uncertainty.source == "plant"
    assert len(ok.plant.uncertainty.vertices[0]) == 1


def _simulate(A_seq, B_seq, z0, U, offsets=None):
    """z(1..N) of one scenario's prediction, stage by stage."""
    z, out = z0, []
    for i in range(A_seq.shape[0]):
        z = A_seq[i] @ z + B_seq[i] @ U[i] + (0.0 if offsets is None else offsets[i])
        out.append(z)
    return np.concatenate(out)


def test_nominal_reference_trajectory_satisfies_every_scenarios_prediction():
    """With the deviation offsets (Abar - A_s) z_r + (Bbar - B_s) u_r, the nominal model's
    reference trajectory solves the prediction of every vertex scenario (docs/methods.md,
    robust-qp-mpc): a vertex only changes how deviations from it grow. Without them it
    solves none but the nominal one (the issue-23 drift)."""
    from hftpc_bench.controllers.qp_mpc.robust import RobustQPMPC, deviation_offsets
    from hftpc_bench.spec.scenario import load_scenario

    from ...conftest import scenario_path

    sc = load_scenario(scenario_path("hybrid_arm"))
    ctl = RobustQPMPC(sc)
    tree, mode = ctl._trees[0], sc.model.modes[0]
    N, nz, m = tree.N, tree.nz, tree.m
    fa = np.array([-0.6, 0.1])
    t = 0.02 * (37 + np.arange(N + 1))
    preview = (0.3 * (1 - np.cos(2 * np.pi * 0.25 * t)))[:, None]
    Z, Us, Zr = ctl._trajectory_targets(mode, preview, fa, N, nz)
    Ur = Us.reshape(N, m)
    Abar, Bbar = ctl._nominal(mode)
    dev = deviation_offsets(tree, Abar, Bbar, Zr, Ur)
    e = tree.E[0] @ fa + tree.c[0]
    ebar = np.zeros(nz)
    ebar[:sc.model.n] = e
    assert tree.S > 1
    missed = []
    for s in range(tree.S):
        free = tree.Phi[s] @ Zr[0] + tree.Go[s] @ e + dev[s]
        forced = _simulate(tree.A_seq[s], tree.B_seq[s], np.zeros(nz), Ur)
        pred = free + forced
        scale = 1.0 + np.abs(Z).max()
        assert np.abs(pred - Z.ravel()).max() <= 1e-9 * scale, s
        # and the same scenario without the offsets misses the trajectory (except nominal)
        plain = _simulate(tree.A_seq[s], tree.B_seq[s], Zr[0], Ur, [ebar] * N)
        missed.append(float(np.abs(plain - Z.ravel()).max()))
    assert max(missed) > 1e-3

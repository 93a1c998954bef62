"""The certificate's one-stack eigenvalue check against the textbook blocks, one by one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hftpc_bench.backends.sdp import CLARABEL_FIRST
from hftpc_bench.controllers.hftpc.certificate import SCALED_TOL, certify
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMISolution
from hftpc_bench.controllers.hftpc.online import build
from hftpc_bench.controllers.hftpc.step_data import lmi_structure, scaled_data
from hftpc_bench.controllers.hftpc.textbook_blocks import lmi_blocks
from hftpc_bench.spec.scenario import load_scenario

from .lmi_cases import VALIDATION, pendulum_step_data


def reference_check(struct, sol: LMISolution, data: LMIData) -> tuple[float, str, float]:
    """(min relative eigenvalue, worst block, min eigenvalue of Q), one eigvalsh per block."""
    rel = {}
    for name, M, scale in lmi_blocks(struct, sol, data):
        ev = np.linalg.eigvalsh(0.5 * (M + M.T))
        sc = float(np.max(np.abs(ev))) if scale is None else scale
        rel[name] = ev[0] / sc if sc > 0 else 0.0
    worst = min(rel, key=rel.get)
    return rel[worst], worst, float(np.linalg.eigvalsh(sol.Q)[0])


def _perturbed(sol: LMISolution, rng: np.random.Generator, size: float) -> LMISolution:
    def sym(M):
        if M is None:
            return None
        E = rng.normal(size=M.shape) * size * max(1.0, float(np.abs(M).max()))
        return M + 0.5 * (E + E.T)

    return dataclasses.replace(sol, Q=sym(sol.Q), Y=sol.Y + size * rng.normal(size=sol.Y.shape),
                               X=sym(sol.X), Z=sym(sol.Z), W=sym(sol.W), T=sym(sol.T),
                               gamma=sol.gamma * (1 + size * rng.normal()))


def _cases():
    for method in ("lk", "augmented"):  # input and output bounds, 4 vertices
        struct, data, _ = pendulum_step_data(method)
        yield method, struct, data
    ctrl = build(load_scenario(VALIDATION / "kothare1996_constrained.yaml"))
    struct = ctrl.problem(False, None).struct
    data = LMIData(np.array([1.0, 0.0]), u_inv=np.array([0.5]))
    yield "none", struct, data
    # the offline tables' nested problem: Q <= Q_prev (a difference block)
    q_prev = KothareProblem(struct).solve(data, "clarabel").solution.Q * 1.05
    yield ("nested", lmi_structure(ctrl.model, struct.vset, nested=True),
           dataclasses.replace(data, x=0.9 * data.x, Q_prev=q_prev))


@pytest.mark.slow
@pytest.mark.parametrize("case", list(_cases()), ids=lambda c: c[0])
def test_stacked_check_equals_the_block_by_block_reference(case) -> None:
    _, struct, data = case
    prob = KothareProblem(struct)
    prob.gamma_hint = 170.0
    out = prob.solve(data, "clarabel", options=CLARABEL_FIRST)
    assert out.solution is not None
    rng = np.random.default_rng(3)
    seen = set()
    for size in (0.0, 1e-6, 1e-3, 1e-2, 0.1):
        sol = _perturbed(out.solution, rng, size)
        cert = certify(struct, sol, data, radii=False)
        ref_rel, ref_worst, ref_q = reference_check(struct, sol, data)
        assert cert.min_eig_rel == pytest.approx(ref_rel, rel=1e-9, abs=1e-12)
        assert cert.q_min_eig == pytest.approx(ref_q, rel=1e-9, abs=1e-12)
        if abs(ref_rel) > 1e-9:  # ties of ~0 eigenvalues may name another active block
            assert cert.worst_block == ref_worst
        seen.add(cert.certified)
    assert seen == {True, False}  # both outcomes exercised


@pytest.mark.slow
def test_certificate_checks_every_block() -> None:
    ctrl = build(load_scenario(VALIDATION / "kothare1996_constrained.yaml"))
    prob = ctrl.problem(False, None)
    data = LMIData(np.array([1.0, 0.0]), u_inv=np.array([0.5]))
    out = prob.solve(data, "clarabel")
    good = certify(prob.struct, out.solution, data)
    assert good.certified and good.bounds_ok and good.q_min_eig > 0
    assert len(good.spectral_radius) == 2 and good.spectral_radius_max < 1
    bad = dataclasses.replace(out.solution, X=out.solution.X * 1.5)
    worse = certify(prob.struct, bad, data)
    assert not worse.certified and not worse.bounds_ok


@pytest.mark.slow
def test_non_finite_and_missing_values_are_not_certified() -> None:
    struct, data, _ = pendulum_step_data("lk")
    prob = KothareProblem(struct)
    prob.gamma_hint = 170.0
    sol = prob.solve(data, "clarabel", options=CLARABEL_FIRST).solution
    bad = sol.Q.copy()
    bad[0, 1] = np.nan
    cert = certify(struct, dataclasses.replace(sol, Q=bad), data)
    assert not cert.certified and cert.reason == "non-finite values"
    cert = certify(struct, dataclasses.replace(sol, W=None), data)
    assert not cert.certified and cert.worst_block == "structure"


# --------------------------------------------------------------------------- issue 14
# certificates in the scale of the unknowns (the Cuzzola 2002 coupled spring-mass case)

CUZZOLA = VALIDATION / "cuzzola2002_spring_mass.yaml"
GAMMA_BOUNDARY = 279.65  # reference-results: strict feasibility starts here (margin LMI)


def _scaled_reference(struct, sol: LMISolution, data: LMIData) -> dict[str, float]:
    """lambda_min of every block after the congruence by Q^-1/2, W^-1/2, gamma^-1/2, written
    out block by block from the textbook layout (`lmi_blocks`), for comparison."""
    r, m = struct.Wh.shape[0], struct.Rh.shape[0]
    iq = np.linalg.inv(np.linalg.cholesky(sol.Q))
    gi = np.eye(1) / np.sqrt(sol.gamma)
    lk = struct.lk
    iw = np.linalg.inv(np.linalg.cholesky(sol.W)) if lk else None

    def blk(*parts):
        k = sum(p.shape[0] for p in parts)
        D = np.zeros((k, k))
        at = 0
        for p in parts:
            D[at:at + p.shape[0], at:at + p.shape[0]] = p
            at += p.shape[0]
        return D

    I = np.eye
    out = {}
    for name, M, _ in lmi_blocks(struct, sol, data):
        if name == "initial":
            D = blk(I(1), iq)
        elif name.startswith("vertex"):
            D = (blk(iq, iw, iq, I(r) * gi, I(m) * gi, np.sqrt(struct.vset.dbar) * iw) if lk
                 else blk(iq, iq, I(r) * gi, I(m) * gi))
        elif name == "input":
            D = blk(I(sol.X.shape[0]), iq)
        elif name.startswith("output"):
            D = blk(I(sol.Z.shape[0]), iq, iw) if lk else blk(I(sol.Z.shape[0]), iq)
        elif name == "history":
            D = blk(I(sol.T.shape[0]), iw)
        else:  # lk_cap, nested: differences in Q's scale
            D = iq
        N = D @ M @ D.T
        out[name] = float(np.linalg.eigvalsh(0.5 * (N + N.T))[0])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("case", list(_cases()), ids=lambda c: c[0])
def test_scaled_check_equals_the_block_by_block_congruence(case) -> None:
    _, struct, data = case
    sol = KothareProblem(struct).solve(data, "clarabel", options=CLARABEL_FIRST).solution
    rng = np.random.default_rng(1)
    for s in (sol, _perturbed(sol, rng, 1e-6), _perturbed(sol, rng, 1e-3)):
        if np.linalg.eigvalsh(s.Q)[0] <= 0 or (s.W is not None and
                                                np.linalg.eigvalsh(s.W)[0] <= 0):
            continue
        ref = _scaled_reference(struct, s, data)
        cert = certify(struct, s, data)
        assert cert.min_eig_scaled == pytest.approx(min(ref.values()), rel=1e-6, abs=1e-12)


def _cuzzola_problem():
    ctrl = build(load_scenario(CUZZOLA))
    struct = ctrl.problem(False, None).struct
    hist, v, w = ctrl.design_history(struct)
    data, s = scaled_data(struct, hist, v, w)
    return ctrl, struct, data, s


@pytest.mark.slow
def test_cuzzola_cold_inaccurate_point_is_rejected_in_the_scale_of_q() -> None:
    """A point that passes the check relative to each block's norm (the gamma-sized vertex
    blocks) but violates a Q-sized part of them: rejected in the scale of Q and gamma.

    The design's cold solve (gamma ~275.4) was such a point on the CPU it was measured on;
    the exact inaccurate point Clarabel returns differs from CPU to CPU, so the point is
    built here: the certified solve on the boundary with the gain Y shrunk by 2 %. The
    closed loop A_j Q + B_j Y of a vertex then leaves the invariant ellipsoid by ~1e-2 in
    Q's scale, which is ~4e-7 of the block's norm (~gamma)."""
    ctrl, struct, data, s = _cuzzola_problem()  # the design leaves gamma's scale as the hint
    res = ctrl.solve_certified(ctrl.problem(False, None), data)
    assert res.accepted
    sol = res.outcome.solution
    assert sol.gamma * s ** 2 == pytest.approx(GAMMA_BOUNDARY, rel=5e-3)  # on the boundary
    assert certify(struct, sol, data).certified
    bad = dataclasses.replace(sol, Y=0.98 * sol.Y)
    cert = certify(struct, bad, data)
    assert not cert.certified
    assert cert.min_eig_rel > -1e-6  # what the norm-relative figure alone lets through
    assert cert.bounds_ok and cert.q_min_eig > 0  # nothing else is wrong with it
    assert cert.min_eig_scaled < -1e-3 and cert.worst_block.startswith("vertex")
    assert "in the scale of Q and gamma" in cert.reason
    # without the scaled check the certified bound still rejects it: with Y shrunk, a
    # vertex closed loop no longer keeps the ellipsoid invariant, so no gamma certifies it
    loose = certify(struct, bad, data, scaled_tol=np.inf)
    assert not loose.certified and loose.gamma_certified == np.inf


@pytest.mark.slow
def test_cuzzola_point_outside_the_ellipsoid_is_rejected() -> None:
    """x'Q^-1 x = 1.0087 (the reference's optimal_inaccurate point), every other block kept
    feasible by scaling (Q, Y, gamma) together: rejected by the initial block."""
    ctrl, struct, data, _ = _cuzzola_problem()
    sol = ctrl.problem(False, None).solve(data, "clarabel", options=CLARABEL_FIRST).solution
    x = data.x
    c = float(x @ np.linalg.solve(sol.Q, x)) / 1.0087
    bad = dataclasses.replace(sol, Q=c * sol.Q, Y=c * sol.Y, gamma=c * sol.gamma)
    assert float(x @ np.linalg.solve(bad.Q, x)) == pytest.approx(1.0087)
    cert = certify(struct, bad, data)
    assert not cert.certified and cert.worst_block == "initial"


def test_violation_relative_to_q_is_rejected_at_1e_9() -> None:
    """x'Q^-1 x = 1 + 4e-9 on a strictly feasible point otherwise (Kothare ex. 1, where Q's
    scale is ~1e-3 of the initial block's norm): in Q's scale its eigenvalue is -2e-9,
    rejected at tolerance 1e-9; the norm-relative figure alone reads ~1e-12 and passes."""
    ctrl = build(load_scenario(VALIDATION / "kothare1996_angular.yaml"))
    struct = ctrl.problem(False, None).struct
    data = LMIData(np.array([1.0, 0.0]))
    sol = ctrl.problem(False, None).solve(data, "clarabel", options=CLARABEL_FIRST).solution
    # strictly feasible: gamma x 10 gives the vertex blocks room, (Q, Y, gamma) x 1.01 the
    # initial block
    good = dataclasses.replace(sol, Q=1.01 * sol.Q, Y=1.01 * sol.Y, gamma=10.1 * sol.gamma)
    assert certify(struct, good, data, tol=1e-9, scaled_tol=1e-9).certified
    x = data.x
    c = float(x @ np.linalg.solve(good.Q, x)) / (1 + 4e-9)
    bad = dataclasses.replace(good, Q=c * good.Q, Y=c * good.Y, gamma=c * good.gamma)
    cert = certify(struct, bad, data, tol=1e-9, scaled_tol=1e-9)
    assert not cert.certified and cert.worst_block == "initial"
    assert cert.min_eig_scaled == pytest.approx(-2e-9, rel=0.05)
    assert cert.min_eig_rel > -1e-9  # the norm-relative figure would have let it through


@pytest.mark.slow
def test_cuzzola_design_and_first_step_land_on_the_boundary_certified(tmp_path) -> None:
    from typer.testing import CliRunner

    from hftpc_bench.cli import app

    out = tmp_path / "cuz"
    res = CliRunner().invoke(app, ["run", str(CUZZOLA), "--controller", "hftpc", "--steps",
                                   "3", "--out", str(out), "--quiet", "--no-plots"])
    assert res.exit_code == 0, res.output
    import json

    import pandas as pd

    c = json.loads((out / "summary.json").read_text())["controllers"]["hftpc"]
    assert c["design"]["design_certified"] is True
    assert c["design"]["design_gamma"] >= 279.3
    assert c["design"]["design_gamma"] == pytest.approx(GAMMA_BOUNDARY, rel=5e-3)
    row0 = pd.read_parquet(out / "steps.parquet").iloc[0]
    assert row0["certified"] == 1.0
    assert row0["gamma"] == pytest.approx(GAMMA_BOUNDARY, rel=5e-3)


# --------------------------------------------------------------------------- issue 24
# the certificate bounds the reported numbers: the certified gamma and the closed loop


def _scalar_structure(a: float = 1.2, b: float = 1.0):
    from hftpc_bench.controllers.hftpc.lmi_records import LMIStructure
    from hftpc_bench.controllers.hftpc.polytope import VertexSet

    vs = VertexSet("scalar", (np.array([[a]]),), (np.array([[b]]),), (np.zeros((1, 1)),),
                   "none", 1, C=(np.eye(1),), mode_index=(0,), modes=(0,), n=1)
    return LMIStructure(vs, np.eye(1), np.eye(1))


def test_unstable_gain_is_rejected_whatever_gamma() -> None:
    """A = 1.2, B = 1, F = -0.19991: A + BF = 1.00009, an unstable closed loop. With
    gamma / Q = 3e5 the vertex block's violation is ~1e-4 in Q's scale, which the scaled
    tolerance alone let through; the certified bound finds that no gamma certifies the gain
    (the closed loop does not keep the ellipsoid invariant), and the spectral radius check
    rejects it on its own."""
    struct = _scalar_structure()
    Q = np.array([[4.0]])
    F = 1.00009 - 1.2
    data = LMIData(np.array([1.0]))  # x'Q^-1 x = 0.25
    sol = LMISolution(Q, F * Q, 3e5 * 4.0)
    cert = certify(struct, sol, data)
    assert cert.spectral_radius_max == pytest.approx(1.00009)
    assert not cert.certified
    assert cert.min_eig_scaled > -SCALED_TOL  # what the scaled check alone let through
    assert cert.gamma_certified == np.inf
    assert "spectral radius 1.00009 >= 1" in cert.reason
    assert "no gamma certifies the gain" in cert.reason
    # the same gain with a stable closed loop (A + BF = 0.9) is certified, and its gamma
    # is the smallest one the matrices certify, not the solver's variable
    ok = certify(struct, LMISolution(Q, (0.9 - 1.2) * Q, 1e3), data)
    assert ok.certified and ok.spectral_radius_max == pytest.approx(0.9)
    # vertex block [Q - (Q^2 + Y^2)/g, aQ; aQ, Q] >= 0 iff g >= (Q^2 + Y^2) / (Q (1 - a^2))
    g_min = (16.0 + (0.3 * 4.0) ** 2) / (4.0 * (1 - 0.81))
    assert ok.gamma_certified == pytest.approx(0.25 * g_min, rel=1e-12)  # times x'Q^-1 x


def test_spectral_radius_at_one_is_rejected_even_if_blocks_pass() -> None:
    """The stability check itself: a gain the eigenvalue checks accept (tolerances relaxed
    to infinity) is still rejected when a vertex closed loop has spectral radius >= 1."""
    struct = _scalar_structure()
    data = LMIData(np.array([1.0]))
    sol = LMISolution(np.array([[4.0]]), np.array([[(1.0 - 1.2) * 4.0]]), 1e6)
    cert = certify(struct, sol, data, tol=np.inf, scaled_tol=np.inf)
    assert not cert.certified and cert.spectral_radius_max == pytest.approx(1.0)
    assert "spectral radius 1 >= 1" in cert.reason


def test_certified_gamma_is_what_q_and_y_certify() -> None:
    """Any accepted point reports the gamma its (Q, Y) certify: lowering the solver's gamma
    variable changes nothing in the reported bound, and that bound makes every vertex block
    positive semidefinite (smallest eigenvalue >= 0 to rounding), 1 % below it does not."""
    ctrl, struct, data, s = _cuzzola_problem()
    res = ctrl.solve_certified(ctrl.problem(False, None), data)
    assert res.accepted
    sol, cert = res.outcome.solution, res.cert
    g = cert.gamma_certified
    assert g * s ** 2 >= GAMMA_BOUNDARY  # never below the true optimum
    lowered = certify(struct, dataclasses.replace(sol, gamma=0.98 * sol.gamma), data,
                      scaled_tol=np.inf, tol=np.inf)
    assert lowered.gamma_certified == pytest.approx(g, rel=1e-9)
    c = cert.ellipsoid
    assert c <= 1.0
    at = dataclasses.replace(sol, Q=c * sol.Q, Y=c * sol.Y, gamma=g)
    ref = _scaled_reference(struct, at, data)
    assert min(v for k, v in ref.items() if k.startswith("vertex")) > -1e-9
    below = dataclasses.replace(at, gamma=0.99 * g)
    ref = _scaled_reference(struct, below, data)
    assert min(v for k, v in ref.items() if k.startswith("vertex")) < -1e-6


@pytest.mark.slow
def test_cuzzola_gamma_never_below_the_true_optimum_over_a_run(tmp_path) -> None:
    """Every step of the Cuzzola run reports a certified gamma; at k = 0 it is >= 279.65
    (the margin bisection's lower bracket; a solver's 279.652 was certified only from
    285.45 on), and a run with uncertified steps does not read plain ok."""
    import json

    import pandas as pd
    from typer.testing import CliRunner

    from hftpc_bench.cli import app

    out = tmp_path / "cuz"
    res = CliRunner().invoke(app, ["run", str(CUZZOLA), "--controller", "hftpc", "--steps",
                                   "12", "--out", str(out), "--quiet", "--no-plots"])
    assert res.exit_code == 0, res.output
    c = json.loads((out / "summary.json").read_text())["controllers"]["hftpc"]
    steps = pd.read_parquet(out / "steps.parquet")
    assert c["design"]["design_gamma"] >= GAMMA_BOUNDARY
    assert steps["gamma"].iloc[0] >= GAMMA_BOUNDARY
    n_unc = int((steps["certified"] == 0).sum())
    assert c["uncertified_steps"] == n_unc
    assert (c["status"] == "ok") == (n_unc == 0)

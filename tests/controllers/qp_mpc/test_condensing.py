"""qp-mpc's condensed prediction (controllers/qp_mpc/condensing.py): the block-wise
construction against a plain dense one, and the augmented prediction against a direct
delayed simulation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from hftpc_bench.controllers.qp_mpc.condensing import Prediction, prediction_matrices
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.model.systems import augment_cols, blend_modes, delay_augment
from hftpc_bench.spec.scenario import load_scenario

from ...conftest import SCENARIOS
from .qp_problems import make_mode, make_model


def reference_prediction(model, mode, settings: QPMPCSettings) -> dict[str, np.ndarray]:
    """docs/formulations.md section 7 written out densely: powers, block_diag, kron, row loops."""
    N, n, m = settings.horizon, mode.n, mode.m
    d_max = model.delay.d_max
    d = model.delay.nominal if d_max else 0
    Abar, Bbar = delay_augment(np.asarray(mode.A), np.asarray(mode.Ad), np.asarray(mode.B),
                               d, d_max)
    nz = Abar.shape[0]
    power = [np.linalg.matrix_power(Abar, i) for i in range(N + 1)]
    Phi = np.vstack(power[1:])
    Gamma = np.zeros((nz * N, m * N))
    for i in range(N):  # z_{i+1}
        for j in range(i + 1):  # u_j
            Gamma[i * nz:(i + 1) * nz, j * m:(j + 1) * m] = power[i - j] @ Bbar
    Gamma_o = np.vstack([sum(power[:i + 1])[:, :n] for i in range(N)])
    Qt = np.zeros((nz, nz))
    Qt[:n, :n] = model.Q0
    R0 = np.asarray(model.R0, float)
    P = sla.solve_discrete_are(Abar, Bbar, Qt, R0)
    P = 0.5 * (P + P.T)
    Qbar = sla.block_diag(*([Qt] * (N - 1) + [P]))
    Rbar = np.kron(np.eye(N), R0)
    H = Gamma.T @ Qbar @ Gamma + Rbar
    if settings.du_weight > 0:
        D = np.eye(m * N) - np.eye(m * N, k=-m)
        H = H + settings.du_weight * D.T @ D
    H = 0.5 * (H + H.T)
    # constraint rows: finite entries of mixed input bounds, then y <= y_max, then y >= y_min
    b = model.bounds
    E, c = np.asarray(mode.E), np.asarray(mode.c)
    rows, hw, h0 = [], [], []
    for bound, sign in ((np.tile(b.u_min, N), -1.0), (np.tile(b.u_max, N), 1.0)):
        if not np.all(np.isfinite(bound)):
            for j in np.flatnonzero(np.isfinite(bound)):
                rows.append(sign * np.eye(m * N)[j])
                hw.append(np.zeros(nz + m))
                h0.append(sign * bound[j])
    Cbig = np.kron(np.eye(N), augment_cols(np.asarray(mode.C), d_max))
    CG, CP, CO = Cbig @ Gamma, Cbig @ Phi, Cbig @ Gamma_o
    for bound, sign in ((np.tile(b.y_max, N), 1.0), (np.tile(b.y_min, N), -1.0)):
        for i in np.flatnonzero(np.isfinite(bound)):
            g = sign * CG[i]
            norm = np.linalg.norm(g)
            assert norm > 1e-9, "the reference does not handle output rows no input moves"
            rows.append(g / norm)
            hw.append(-sign * np.concatenate([CP[i], CO[i] @ E]) / norm)
            h0.append(sign * (bound[i] - CO[i] @ c) / norm)
    return {"Phi": Phi, "Gamma": Gamma, "Gamma_o": Gamma_o, "Qbar": Qbar, "Rbar": Rbar,
            "H": H, "GQ": Gamma.T @ Qbar, "G": np.array(rows), "Hw": np.array(hw),
            "h0": np.array(h0)}


def assert_prediction_matches(pred: Prediction, ref: dict[str, np.ndarray]) -> None:
    got = {"Phi": pred.Phi, "Gamma": pred.Gamma, "Gamma_o": pred.Gamma_o, "Qbar": pred.Qbar,
           "Rbar": pred.Rbar, "H": pred.H / pred.scale, "GQ": pred.GQ / pred.scale,
           "G": pred.G, "Hw": pred.Hw, "h0": pred.h0}
    for name, want in ref.items():
        assert got[name].shape == want.shape, name
        tol = 1e-10 * max(1.0, float(np.abs(want).max()))
        assert np.abs(got[name] - want).max() <= tol, name
    assert pred.terminal == "dare"
    assert pred.scale == pytest.approx(1.0 / np.max(np.diag(ref["H"])), rel=1e-12)


def delayed_case():
    rng = np.random.default_rng(7)
    n, m = 3, 2
    A = 0.6 * rng.standard_normal((n, n))
    Ad = 0.2 * rng.standard_normal((n, n))
    mode = make_mode(A, rng.standard_normal((n, m)), [[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]],
                     Ad=Ad, E=rng.standard_normal((n, m)), c=rng.standard_normal(n))
    model = make_model(mode, np.diag([1.0, 0.5, 2.0]), np.diag([0.3, 0.1]),
                       u_min=[-1.0, -np.inf], u_max=[1.0, 2.0], y_min=[-3.0, -np.inf],
                       y_max=[3.0, 1.5], delay=(1, 3))
    return model, mode


def test_fast_prediction_matrices_equal_the_dense_construction_with_delay() -> None:
    model, mode = delayed_case()
    assert model.delay.nominal == 2 and model.delay.d_max == 3  # nz = 12, Ad at x(k-2)
    for settings in (QPMPCSettings(horizon=7), QPMPCSettings(horizon=5, du_weight=0.3)):
        pred = prediction_matrices(model, mode, settings)
        assert pred.nz == 12 and pred.lb is None and pred.ub is not None
        assert_prediction_matches(pred, reference_prediction(model, mode, settings))
        # the block-wise Qbar product is the dense one
        M = np.random.default_rng(1).standard_normal((pred.nz * pred.N, 3))
        assert np.allclose(pred.qbar_times(M), pred.Qbar @ M, rtol=1e-13, atol=1e-13)


@pytest.mark.slow
def test_fast_prediction_matrices_equal_the_dense_construction_blended_pendulum() -> None:
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    mode = blend_modes(sc.model.modes, np.array([0.37, 0.63]))
    assert mode.name == "blend"
    pred = prediction_matrices(sc.model, mode, sc.settings_of("qp-mpc"), probe_target=False)
    assert pred.nz == 16 and pred.N == 20
    assert_prediction_matches(pred, reference_prediction(sc.model, mode, sc.settings_of("qp-mpc")))


def test_augmented_prediction_matches_direct_delayed_simulation() -> None:
    rng = np.random.default_rng(3)
    n, m, N, d = 3, 2, 9, 2
    A = 0.5 * rng.standard_normal((n, n))
    Ad = 0.3 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    E = rng.standard_normal((n, m))
    c = rng.standard_normal(n)
    mode = make_mode(A, B, np.eye(n), Ad=Ad, E=E, c=c)
    model = make_model(mode, np.eye(n), np.eye(m), delay=(d, d))
    assert model.delay.nominal == d
    pred = prediction_matrices(model, mode, QPMPCSettings(horizon=N))
    x_hist = rng.standard_normal((d + 1, n))  # x(k), x(k-1), x(k-2)
    U = rng.standard_normal(N * m)
    fa = rng.standard_normal(m)
    Z = pred.predict(x_hist.ravel(), U, E @ fa + c)
    traj = list(x_hist[::-1])  # oldest first: x(k-2), x(k-1), x(k)
    for i in range(N):
        x, x_del = traj[-1], traj[-1 - d]
        traj.append(A @ x + Ad @ x_del + B @ U[i * m:(i + 1) * m] + E @ fa + c)
    direct = np.array(traj[d + 1:])  # x(k+1) .. x(k+N)
    assert np.allclose(Z[:, :n], direct, rtol=1e-10, atol=1e-10)
    for j in range(1, d + 1):  # the delayed copies are the shifted states
        assert np.allclose(Z[:, j * n:(j + 1) * n], np.array(traj[d + 1 - j:d + 1 - j + N]))

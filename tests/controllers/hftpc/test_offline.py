"""hftpc-offline (Wan & Kothare 2003): the nested ellipsoid table, condition (14), the disk
cache, and the interpolated online law on Kothare's constrained example."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hftpc_bench.controllers.base import ControlContext
from hftpc_bench.controllers.hftpc import offline as lmi_offline
from hftpc_bench.controllers.hftpc.offline import HFTPCOffline, build, cache_path
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text

from .lmi_cases import VALIDATION

CONSTRAINED = VALIDATION / "kothare1996_constrained.yaml"


def ctx(x, k: int = 0) -> ControlContext:
    x = np.asarray(x, float)
    return ControlContext(k, 0.1 * k, x, x[None], np.zeros(1), np.zeros(2), np.array([1.0]),
                          np.array([0.0]), np.array([[0.0]]), False, np.zeros(1))


@pytest.fixture()
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("HFTPC_BENCH_CACHE", str(tmp_path))
    return tmp_path


@pytest.mark.slow
def test_table_condition14_and_cache_reuse(cache: Path) -> None:
    sc = load_scenario(CONSTRAINED)
    before = lmi_offline.TABLE_BUILDS["count"]
    ctrl = build(sc)
    assert lmi_offline.TABLE_BUILDS["count"] == before + 1
    d = ctrl.describe()
    assert d["table_source"] == "built"
    assert d["n_ellipsoids"] == sc.settings_of("hftpc-offline").n_ellipsoids
    assert d["gamma_0"] == pytest.approx(33.887, rel=1e-3)  # the first point is Kothare's
    assert d["condition14_holds"] is True and d["condition14_failing"] == []
    assert ctrl.cond14.shape == (ctrl.n_table - 1, 2)
    # nested: E_i contains E_{i+1}, i.e. Q_i - Q_{i+1} >= 0
    for i in range(ctrl.n_table - 1):
        assert np.linalg.eigvalsh(ctrl.Q[i] - ctrl.Q[i + 1]).min() >= -1e-9 * np.abs(
            ctrl.Q[i]).max()
    path = cache_path(sc)
    assert path.exists() and path.parent == cache / "offline"
    assert path.name.startswith(sc.content_hash + "-")
    assert not list(path.parent.glob("*.tmp"))  # written atomically, nothing left over
    mtime = path.stat().st_mtime_ns
    again = HFTPCOffline(sc)
    assert again.table_source == "cache"
    assert lmi_offline.TABLE_BUILDS["count"] == before + 1  # not solved again
    assert path.stat().st_mtime_ns == mtime
    assert np.allclose(again.F, ctrl.F) and np.allclose(again.Qinv, ctrl.Qinv)


@pytest.mark.slow
def test_corrupt_cache_is_rebuilt(cache: Path) -> None:
    sc = load_scenario(CONSTRAINED)
    path = cache_path(sc)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an npz")
    ctrl = HFTPCOffline(sc)
    assert ctrl.table_source == "built"
    assert HFTPCOffline(sc).table_source == "cache"


@pytest.mark.slow
def test_interpolation_puts_x_on_the_boundary_of_the_mixed_ellipsoid(cache: Path) -> None:
    ctrl = build(load_scenario(CONSTRAINED))
    z = np.array([0.5, 0.1])
    F, i, alpha, steps = ctrl.lookup(z)
    assert 0 <= i < ctrl.n_table - 1 and 0.0 <= alpha <= 1.0 and steps >= 1
    a, b = z @ ctrl.Qinv[i] @ z, z @ ctrl.Qinv[i + 1] @ z
    assert a <= 1.0 < b
    assert alpha * a + (1 - alpha) * b == pytest.approx(1.0)
    assert F == pytest.approx(alpha * ctrl.F[i] + (1 - alpha) * ctrl.F[i + 1])
    # outside the largest ellipsoid: outermost gain, not certified
    res = ctrl.step(ctx([50.0, 0.0]))
    assert res.status == "outside_table" and res.certified is False


@pytest.mark.slow
def test_online_law_respects_bounds_and_settles(cache: Path) -> None:
    sc = load_scenario(CONSTRAINED)
    ctrl = build(sc)
    alphas = np.random.default_rng(0).uniform(0.1, 10.0, size=80)
    x = np.array([1.0, 0.0])
    theta, u_all = [x[0]], []
    for k in range(80):
        res = ctrl.step(ctx(x, k))
        assert res.status == "interpolated" and res.certified is True
        assert res.solve_time_s >= 0
        u_all.append(res.u[0])
        A = np.array([[1.0, 0.1], [0.0, 1.0 - 0.1 * alphas[k]]])
        x = A @ x + np.array([0.0, 0.0787]) * res.u[0]
        theta.append(x[0])
    assert np.max(np.abs(u_all)) <= 2.0 + 1e-9
    outside = np.flatnonzero(np.abs(np.array(theta)) >= 0.05)
    settle = (outside.max() + 1) * sc.Ts
    assert 3.8 - sc.Ts - 1e-9 <= settle <= 4.5 + 1e-9


TWO_INPUT_LOE = """
name: two_input_loe
Ts: 0.1
steps: 20
model:
  modes:
    - name: m
      A: [[0.5]]
      B: [[1.0, 1.0]]
      C: [[1.0]]
      c: [-0.2]
  faults: {loe_max: [0.95, 0.0]}
  weights: {Q0: 1.0, R0: [[1.0, 0.0], [0.0, 1.0]]}
  bounds: {u_max: [2.0, 2.0]}
reference: {kind: constant, value: 1.0}
initial: {x0: [0.5], x0_hat: [0.5]}
observer: {design: kalman, estimate: actuator}
controllers: {run: [hftpc-offline], hftpc-offline: {n_ellipsoids: 6}}
"""


def two_input_ctx(x: float, u_prev, alpha: float, k: int) -> ControlContext:
    """x+ = 0.5 x + u1 + u2 - 0.2 at r = 1, handed f = -alpha u1(k-1) (a loss of u1)."""
    u_prev = np.asarray(u_prev, float)
    xa = np.array([x])
    return ControlContext(k, 0.1 * k, xa, xa[None], np.array([-alpha * u_prev[0], 0.0]),
                          np.zeros(1), np.array([1.0]), np.array([1.0]), np.array([[1.0]]),
                          alpha > 0, u_prev)


@pytest.mark.slow
def test_a_95_percent_loss_moves_the_static_target_to_the_healthy_input(cache: Path) -> None:
    # known answer (test_fault_targets.py, §7c): the failed input delivers at most 5 % of
    # 1.9 (its bound less the target's margin); the healthy one carries the rest of the
    # 0.7 the equilibrium at r = 1 needs; at the target the law is the target, u_comp 0
    sc = load_scenario_text(TWO_INPUT_LOE)
    ctrl = build(sc)
    u = np.array([0.35, 0.35])  # the fault-free target: the load split equally
    for k in range(10):
        res = ctrl.step(two_input_ctx(1.0, u, 0.95, k))
        u = np.asarray(res.u, float)
    assert res.info["alpha_hat"][0] == pytest.approx(0.95, abs=1e-9)
    assert res.info["u_comp"] == pytest.approx([0.0, 0.0])
    assert u == pytest.approx([1.9, 0.7 - 0.05 * 1.9], abs=1e-5)
    assert ctrl.describe()["loe_target"]["loe_channels"] == [1]
    # without loe_target: the fault-free target plus u_comp = -B^+ E f (E = B)
    off = build(with_settings(sc, "hftpc-offline", loe_target=False))
    res = off.step(two_input_ctx(1.0, [1.9, 0.605], 0.95, 0))
    assert "alpha_hat" not in res.info
    assert res.info["u_comp"] == pytest.approx([0.95 * 1.9 / 2] * 2, abs=1e-9)

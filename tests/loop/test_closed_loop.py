"""The closed loop's bookkeeping: recorded columns vs. known relationships of the plant,
faults and controller, the wall-time partition, and the throttled progress callback.

No timing assertions: only that the partition is consistent (parts >= 0, sum <= wall)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import hftpc_bench.loop.closed_loop as simulate
from hftpc_bench.loop.closed_loop import StopFlag, simulate_controller
from hftpc_bench.model.records import FaultEvent
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.studies.run import ThrottledProgress, run_scenario, wall_partition
from hftpc_bench.world.faults import FaultInjector
from tests.conftest import SCENARIOS


def _channels(cols, prefix: str, k: int) -> np.ndarray:
    out = []
    i = 0
    while f"{prefix}_{i}" in cols:
        out.append(cols[f"{prefix}_{i}"][:k])
        i += 1
    return np.column_stack(out)


class _Recording:
    """A controller wrapper that keeps every context it got and every result it gave."""

    def __init__(self, real) -> None:
        self.real = real
        self.ctxs: list = []
        self.results: list = []

    def step(self, ctx):
        self.ctxs.append(ctx)
        res = self.real.step(ctx)
        self.results.append(res)
        return res

    def reset(self) -> None:
        self.real.reset()

    def info(self):
        return self.real.info()

    def describe(self) -> dict:
        return self.real.describe()


@pytest.fixture
def recording(monkeypatch):
    made: list[_Recording] = []
    real_make = simulate.make_controller

    def make(name, sc):
        rec = _Recording(real_make(name, sc))
        made.append(rec)
        return rec

    monkeypatch.setattr(simulate, "make_controller", make)
    return made


def _linear_faulty_noiseless():
    """switched_process (linear, no delay, no parameter) without noise, with an actuator
    bias and drift on top of its sensor faults."""
    sc = load_scenario(SCENARIOS / "switched_process.yaml")
    extra = (FaultEvent("actuator", 0, "bias", 2.0, 0.05),
             FaultEvent("actuator", 1, "drift", 4.0, 0.02))
    noise = replace(sc.noise, measurement_std=np.zeros_like(sc.noise.measurement_std),
                    process_std=np.zeros_like(sc.noise.process_std))
    sc = replace(sc, faults=sc.faults + extra, noise=noise, steps=140)
    assert sc.plant.parameter is None and sc.model.delay.d_max == 0
    return sc


@pytest.mark.slow
def test_recorded_columns_obey_the_plant_and_fault_equations():
    sc = _linear_faulty_noiseless()
    run = simulate_controller(sc, "qp-mpc")
    assert run.status == "ok" and run.steps_run == sc.steps
    K = run.steps_run
    c = run.columns
    x, u = _channels(c, "x", K), _channels(c, "u", K)
    fa_true, fs_true = _channels(c, "fa_true", K), _channels(c, "fs_true", K)
    y, ytrue = _channels(c, "y", K), _channels(c, "ytrue", K)
    np.testing.assert_array_equal(c["k"][:K], np.arange(K))
    np.testing.assert_array_equal(c["t"][:K], np.arange(K) * sc.Ts)
    assert c["warmup"][:K].tolist() == [True] + [False] * (K - 1)
    np.testing.assert_array_equal(x[0], sc.x0)
    # the faults, replayed on a fresh injector from the recorded u and y_true, exactly
    inj = FaultInjector(sc.faults, sc.model.m, sc.model.p)
    for k in range(K):
        t = k * sc.Ts
        y_faulty = inj.sense(ytrue[k], t)
        np.testing.assert_array_equal(fs_true[k], y_faulty - ytrue[k])
        np.testing.assert_array_equal(y[k], y_faulty)  # no measurement noise
        np.testing.assert_array_equal(fa_true[k], inj.actuate(u[k], t) - u[k])
    assert np.any(fa_true[:, 0] != 0) and np.any(fa_true[:, 1] != 0)
    assert np.any(fs_true != 0)
    # the linear plant: y_true = C x, x(k+1) = (A + Ad) x(k) + B u_eff(k) + c in the true mode
    modes = sc.plant.modes
    mode = c["mode"][:K]
    u_eff = u + fa_true
    for k in range(K):
        md = modes[mode[k]]
        np.testing.assert_array_equal(ytrue[k], md.C @ x[k])
        if k + 1 < K:
            expect = md.A @ x[k] + md.Ad @ x[k] + md.B @ u_eff[k] + md.c
            np.testing.assert_allclose(x[k + 1], expect, rtol=1e-12, atol=1e-12)
    assert set(mode.tolist()) == {0, 1}  # both modes of the schedule were visited


@pytest.mark.slow
def test_columns_are_what_the_controller_saw_and_returned(recording):
    # hybrid_arm: d_max = 2, so the context's state history has 3 rows
    sc = replace(load_scenario(SCENARIOS / "hybrid_arm.yaml"), steps=12)
    run = simulate_controller(sc, "qp-mpc")
    (rec,) = recording
    K = run.steps_run
    assert K == 12 and len(rec.ctxs) == K
    c = run.columns
    xhat, u = _channels(c, "xhat", K), _channels(c, "u", K)
    fa_hat, r = _channels(c, "fa_hat", K), _channels(c, "r", K)
    d = sc.model.delay.d_max
    past = np.vstack([np.repeat(np.asarray(sc.x0_hat, float)[None], d, axis=0), xhat])
    for k, (ctx, res) in enumerate(zip(rec.ctxs, rec.results, strict=True)):
        assert ctx.k == k and ctx.t == c["t"][k]
        np.testing.assert_array_equal(ctx.x_hat, xhat[k])
        # newest first: [x(k), x(k-1), ..., x(k-d)], x_hat(0) before the start
        np.testing.assert_array_equal(ctx.x_hist, past[k:k + d + 1][::-1])
        assert ctx.x_hist.shape == (d + 1, sc.model.n)
        np.testing.assert_array_equal(ctx.fa_hat, fa_hat[k])
        np.testing.assert_array_equal(ctx.reference, r[k])
        np.testing.assert_array_equal(u[k], np.asarray(res.u, float))
        assert c["status"][k] == res.status and c["vertex_set"][k] == res.vertex_set
        assert c["iterations"][k] == res.iterations and bool(c["failed"][k]) == res.failed
        assert c["mode_ctrl"][k] == int(np.argmax(ctx.mode_weights))
    # every context owns its history (a recorder may keep contexts across steps)
    for a, b in zip(rec.ctxs, rec.ctxs[1:], strict=False):
        assert not np.shares_memory(a.x_hist, b.x_hist)


@pytest.mark.slow
def test_gain_column_holds_python_float_lists(recording):
    sc = replace(load_scenario(SCENARIOS / "switched_process.yaml"), steps=20)
    run = simulate_controller(sc, "hftpc-offline")
    assert run.status == "ok", run.message
    (rec,) = recording
    gains = run.log.gain
    for g, res in zip(gains, rec.results, strict=True):
        F = res.gain
        if F is None:
            assert g is None
        else:
            assert type(g) is list and all(type(v) is float for v in g)
            assert g == [float(v) for v in np.ravel(F)]
    assert any(g is not None for g in gains)


@pytest.mark.slow
def test_frame_columns_dtypes_of_an_interrupted_run():
    sc = replace(load_scenario(SCENARIOS / "switched_process.yaml"), steps=30)
    stop = StopFlag()
    seen = []

    def progress(n):
        seen.append(n)
        if len(seen) == 7:
            stop.set("test stop")

    run = simulate_controller(sc, "qp-mpc", stop=stop, progress=progress)
    assert run.status == "interrupted" and run.steps_run == 7 and seen == [1] * 7
    cols = run.columns
    full = simulate_controller(sc, "qp-mpc", steps=9).columns
    assert list(cols) == list(full)  # same names, same order
    for name, col in cols.items():  # only the recorded rows, with the full run's dtypes
        assert col.dtype == full[name].dtype and col.shape == (7,), name
    df = run.frame()
    assert list(df.columns) == ["controller", *cols] and len(df) == 7
    for prefix in ("x", "xhat", "y", "ytrue", "u", "fa_true", "fa_hat", "fs_true", "fs_hat",
                   "r"):
        assert np.isfinite(df[f"{prefix}_0"]).all(), prefix


@pytest.mark.slow
@pytest.mark.parametrize("name", ["qp-mpc", "hftpc-offline"])
def test_wall_time_partition_is_consistent(name):
    sc = replace(load_scenario(SCENARIOS / "hybrid_arm.yaml"), steps=20)
    run = simulate_controller(sc, name)
    assert run.steps_run == 20
    parts = (run.design_s, run.observer_s, run.plant_s, run.controller_s)
    assert all(p > 0 for p in parts) and run.flush_s == 0.0  # no flush callback given
    # the parts are disjoint pieces of the wall time: what is left (the harness: contexts,
    # recording) is positive before harness_s clips it at 0, so the clip hides nothing
    rest = run.wall_s - run.design_s - run.controller_s - run.observer_s - run.plant_s
    assert rest > 0 and run.harness_s == rest
    # plant_s includes sensing and the mode weights, so it is above the plant steps alone
    assert run.plant_s >= np.nansum(run.log.plant_ms) / 1e3
    assert run.controller_s == pytest.approx(np.nansum(run.log.step_ms) / 1e3)
    w = wall_partition(run)
    loop = run.wall_s - run.design_s
    assert (w["total_s"], w["design_s"], w["harness_s"]) == (run.wall_s, run.design_s, rest)
    assert w["harness_ms_per_step"] == pytest.approx(1e3 * rest / 20)
    assert w["harness_share"] == pytest.approx(rest / loop) and 0 < w["harness_share"] < 1
    assert w["observer_share"] == pytest.approx(run.observer_s / loop) and w["observer_share"] < 1
    assert w["harness_share_of_total"] == pytest.approx(rest / run.wall_s)
    assert w["harness_share_of_total"] < w["harness_share"]


@pytest.mark.slow
def test_design_failure_reports_design_time():
    sc = load_scenario(SCENARIOS / "servo_network.yaml")  # mode 2 not stabilizable
    run = simulate_controller(sc, "hftpc-offline")
    assert run.status == "design_failed", (run.status, run.message)
    assert "hftpc-offline" in run.message and "no certified solution" in run.message
    assert run.steps_run == 0 and len(run.frame()) == 0
    assert 0 < run.design_s <= run.wall_s


def test_throttled_progress_keeps_the_count():
    got = []
    t = ThrottledProgress(got.append, interval=3600.0)
    for _ in range(50):
        t(1)
    assert got == []  # nothing forwarded within the interval
    t.flush()
    assert got == [50]
    t.flush()
    assert got == [50]
    every = ThrottledProgress(got.append, interval=0.0)
    every(1)
    every(2)
    assert got == [50, 1, 2]


def test_runner_progress_bar_gets_every_step_and_summary_partition(tmp_path):
    sc = load_scenario(SCENARIOS / "switched_process.yaml")
    bars = {}

    class Bar:
        def __init__(self) -> None:
            self.count, self.calls, self.closed = 0, 0, False

        def advance(self, n: int = 1) -> None:
            self.count += n
            self.calls += 1

        def close(self) -> None:
            self.closed = True

    def factory(name, total):
        bars[name] = Bar()
        return bars[name]

    out = run_scenario(sc, ["qp-mpc"], out=tmp_path / "r", steps=40, plots=False,
                       progress_factory=factory)
    bar = bars["qp-mpc"]
    assert bar.closed and bar.count == 40 and bar.calls <= 40
    w = out.summary["controllers"]["qp-mpc"]["wall"]
    assert {"total_s", "design_s", "controller_s", "observer_s", "plant_s", "harness_s",
            "harness_share", "observer_share"} <= set(w)
    total = (w["design_s"] + w["controller_s"] + w["observer_s"] + w["plant_s"] + w["flush_s"]
             + w["harness_s"])
    assert total == pytest.approx(w["total_s"])


def test_a_step_with_an_unknown_status_word_fails_the_run_named():
    """A plugin's own status word is no StepStatus: its ControlResult raises in the step,
    and the loop records a failed run that names the word, keeping the steps before."""
    import dataclasses

    from benchmarks import hostile
    from hftpc_bench.controllers.registry import make_controller
    from hftpc_bench.evaluation.run_events import RunEvent
    from hftpc_bench.spec.scenario import load_scenario_text

    sc = load_scenario_text(hostile.tiny())
    ctrl = make_controller("qp-mpc", sc)
    real = ctrl.step
    ctrl.step = lambda ctx: (dataclasses.replace(real(ctx), status="succeeded") if ctx.k >= 2
                             else real(ctx))
    run = simulate_controller(sc, "qp-mpc", controller=ctrl)
    assert run.status == "failed" and run.steps_run == 2
    assert "unknown step status 'succeeded'" in run.message
    assert run.events == [RunEvent("controller_error", 2, 2 * sc.Ts)]
    assert [str(s) for s in run.log.status] == ["optimal", "optimal"]

"""Event-triggered hftpc (`resolve: when_needed`, controllers/hftpc/reuse.py): a certified
solve is reused only inside its invariant ellipsoid, for the same problem and target."""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.hftpc.reuse import FA_TOL, CertifiedGain
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.build import load_scenario
from hftpc_bench.spec.shipped import resolve_shipped

MODE = object()  # a stand-in mode: compared by identity


def _gain(W: np.ndarray | None = None) -> CertifiedGain:
    # Q_scaled = diag(1, 4) at scale s = 2: Q = diag(4, 16), the ellipsoid x^2/4 + y^2/16 <= 1
    got = CertifiedGain.of(("healthy", None), MODE, np.diag([1.0, 4.0]), W, 2.0,
                           np.array([[1.0, 2.0]]), 3.0, np.zeros(2), np.zeros(1),
                           np.zeros(1), np.array([0.5]), np.zeros(0))
    assert got is not None
    return got


def _holds(c: CertifiedGain, z, G=None, **kw) -> bool:
    args = dict(key=("healthy", None), mode=MODE, x_ss=np.zeros(2), u_ss=np.zeros(1),
                fa_hat=np.zeros(1), v=np.array([0.5]), w=np.zeros(0))
    args.update(kw)
    return c.holds(args.pop("key"), args.pop("mode"), np.asarray(z, float), G, **args)


def test_reused_inside_the_ellipsoid_only() -> None:
    c = _gain()
    assert c.region_value(np.array([2.0, 0.0])) == 1.0
    assert _holds(c, [1.9, 0.0]) and _holds(c, [0.0, 3.9]) and _holds(c, [2.0, 0.0])
    assert not _holds(c, [2.01, 0.0]) and not _holds(c, [1.5, 3.0])
    assert not _holds(c, [np.nan, 0.0])


def test_not_reused_when_the_problem_target_fault_or_bounds_change() -> None:
    c = _gain()
    z = [0.1, 0.1]
    assert not _holds(c, z, key=("faulty", None))
    assert not _holds(c, z, mode=object())
    assert not _holds(c, z, x_ss=np.array([1e-9, 0.0]))  # the target moved
    assert not _holds(c, z, u_ss=np.array([1e-9]))
    assert _holds(c, z, fa_hat=np.array([0.5 * FA_TOL]))
    assert not _holds(c, z, fa_hat=np.array([2 * FA_TOL]))
    assert not _holds(c, z, v=np.array([0.49]))  # less room for the input than certified
    assert _holds(c, z, v=np.array([0.6]))  # more room keeps every certified bound


def test_the_lk_region_adds_the_history_term() -> None:
    c = _gain(W=np.eye(2))  # W = 4 I in absolute units
    z = np.array([1.0, 0.0])  # z'Q^-1 z = 0.25
    assert _holds(c, z, G=np.array([[1.0], [0.0]]))  # + 1/4 = 0.5
    assert not _holds(c, z, G=np.array([[1.8], [0.0]]))  # + 0.81 = 1.06
    assert not _holds(c, z, G=None)  # an LK record needs the history


def test_a_closed_loop_reuses_certified_gains_and_the_default_solves_every_step() -> None:
    sc = load_scenario(resolve_shipped("switched_process"))
    every = simulate_controller(sc, "hftpc", steps=60).frame()
    lazy = simulate_controller(with_settings(sc, "hftpc", resolve="when_needed"), "hftpc",
                               steps=60).frame()
    assert "reused_certified" not in set(every["status"])
    reused = lazy["status"] == "reused_certified"
    solved = np.isfinite(lazy["solve_ms"].to_numpy(float))
    assert reused.sum() > 0 and solved.sum() < np.isfinite(every["solve_ms"]).sum()
    assert (lazy.loc[reused, "certified"] == 1.0).all()
    assert not (reused & solved).any()  # a reused step calls no solver
    # each reused step applies the gain of the last solved step before it
    last = None
    for k in range(len(lazy)):
        if lazy["status"].iloc[k] in ("optimal", "inaccurate_certified", "fallback"):
            last = lazy["gain"].iloc[k]
        elif reused.iloc[k]:
            assert last is not None and np.array_equal(np.asarray(lazy["gain"].iloc[k]),
                                                       np.asarray(last))
    # up to the first reuse the two runs are the same run
    first = int(np.flatnonzero(reused.to_numpy())[0])
    u = [c for c in lazy.columns if c.startswith("u_")]
    assert np.array_equal(lazy[u].to_numpy()[:first], every[u].to_numpy()[:first])

"""The target cache: a T-S blend is kept within the tolerance, its target and pinv(B)."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.controllers.common import current_mode, tracking_target
from hftpc_bench.controllers.hftpc.targets import TargetCache
from hftpc_bench.spec.scenario import load_scenario

from .lmi_cases import PENDULUM


@pytest.mark.slow
def test_target_cache_keeps_the_blend_within_the_tolerance() -> None:
    model = load_scenario(PENDULUM).model
    r = np.array([0.0])
    exact = TargetCache(model, 0.0)
    kept = TargetCache(model, 1e-2)
    ws = [np.array([0.30, 0.70]), np.array([0.305, 0.695]), np.array([0.309, 0.691]),
          np.array([0.32, 0.68]), np.array([1.0, 0.0])]
    modes = [kept.mode_for(w) for w in ws]
    assert modes[1] is modes[0] and modes[2] is modes[0]  # moved <= 0.01 from the blend
    assert modes[3] is not modes[0] and modes[4] is model.modes[0]  # a rule is the rule
    assert kept.blends == 2
    for w, md in zip(ws, modes, strict=True):
        e = exact.mode_for(w)
        ref = current_mode(model, w)
        assert np.array_equal(e.A, ref.A) and np.array_equal(e.B, ref.B)  # 0: exact blend
        x_ss, u_ss = kept(md, r)
        xr, ur = tracking_target(model, md, r, None)
        assert np.array_equal(x_ss, xr) and np.array_equal(u_ss, ur)
        assert np.array_equal(kept.pinv_B(md), np.linalg.pinv(md.B))
    assert exact.blends == 4
    sc = load_scenario(PENDULUM)
    offline = sc.settings_of("hftpc-offline")
    assert sc.settings_of("hftpc").reblend_tolerance == offline.reblend_tolerance == 1e-2

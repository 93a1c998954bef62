"""Test plugin: qp-mpc with a CPU busy-wait inside its step (a real slowdown, as the timing
gates see one), replacing the shipped qp-mpc. The wait, in seconds, is read each step from
SLOW_QP_MPC_S (0 when unset), so fresh processes started by regress or sweep see it too."""

from __future__ import annotations

import os
import time

from hftpc_bench.controllers.qp_mpc.controller import QPMPC
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.registry import register

SECONDS_ENV = "SLOW_QP_MPC_S"


class SlowQPMPC(QPMPC):
    def step(self, ctx):
        res = super().step(ctx)
        seconds = float(os.environ.get(SECONDS_ENV, "0") or 0)
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            pass
        return res


@register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",), replace=True)
def build(scenario) -> SlowQPMPC:
    return SlowQPMPC(scenario)

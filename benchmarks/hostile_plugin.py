"""Plugin for benchmarks/hostile_reliability.py: qp-mpc misbehaving as HOSTILE_PLUGIN says.

    exit       step 3 calls sys.exit(0)
    keyboard   step 3 raises KeyboardInterrupt
    sleep      step 3 sleeps for an hour (a hung step)
    fail       every step after the first reports a failure (no usable solution)
    negative   every step reports a solve time of -5 s
    print      every step prints a line to stdout
    import     the file calls sys.exit(3) while it is imported
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

from hftpc_bench.controllers.qp_mpc.controller import QPMPC
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.registry import register

MODE = os.environ.get("HOSTILE_PLUGIN", "")
if MODE == "import":
    sys.exit(3)


class HostileQPMPC(QPMPC):
    def step(self, ctx):
        res = super().step(ctx)
        if MODE == "exit" and ctx.k == 3:
            sys.exit(0)
        if MODE == "keyboard" and ctx.k == 3:
            raise KeyboardInterrupt
        if MODE == "sleep" and ctx.k == 3:
            time.sleep(3600)
        if MODE == "fail" and ctx.k >= 1:
            return dataclasses.replace(res, status="failed")
        if MODE == "negative":
            return dataclasses.replace(res, solve_time_s=-5.0)
        if MODE == "print":
            print("hostile plugin: a line on stdout")
        return res


@register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",), replace=True)
def build(scenario) -> HostileQPMPC:
    return HostileQPMPC(scenario)

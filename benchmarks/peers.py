"""do-mpc's multi-stage MPC as a measured peer of robust-qp-mpc, in the project's own loop.

    pip install -e '.[peers]'        # do-mpc (casadi, IPOPT)
    python -m benchmarks.peers       # Kothare 1996 example 1, |u| <= 2, N = 20, robust horizon 1

The problem is scenarios/validation/kothare1996_constrained.yaml (2 vertices alpha = 0.1 and
10, |u| <= 2, the true alpha drawn per step); robust-qp-mpc runs it with horizon 20 and
robust horizon 1, and do-mpc's `MPC` (Lucia, Finkler, Engell 2013) states the same problem:
a discrete model x+ = A(alpha) x + B u with alpha an uncertain parameter taking the two vertex
values (n_robust = 1: the tree branches at the first stage and is held), stage cost
x'Q0x + u'R0u, terminal cost x'P(alpha)x with P the DARE of each vertex as robust-qp-mpc uses
(condensing.terminal_weight; exact at the two values), |u| <= 2, IPOPT at tol 1e-10. do-mpc
sums the scenario costs, robust-qp-mpc takes their mean: the same minimiser. Both run in
simulate_controller on the same plant, noise and seed; printed: the median step time (thread
CPU time and wall) over the solver steps, do-mpc / robust-qp-mpc, per pair of interleaved runs,
and the closed-loop cost sum x'Q0x + u'R0u of both (studies/suite.py's), their difference and
the largest input difference. Without do-mpc it says so and exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings
from typing import Any

import numpy as np

SCENARIO = "scenarios/validation/kothare1996_constrained.yaml"


class DoMPCPeer:
    """do-mpc's multi-stage MPC behind the project's Controller interface (base.Controller)."""

    name = "do-mpc"

    def __init__(self, sc: Any, horizon: int = 20, robust_horizon: int = 1) -> None:
        import casadi as ca
        import do_mpc

        from hftpc_bench.controllers.qp_mpc.condensing import terminal_weight

        model = sc.model
        mode = model.modes[0]
        verts = mode.vertices
        A0, A1 = (np.asarray(v.A, float) for v in verts)
        B = np.asarray(verts[0].B, float)
        if len(verts) != 2 or not np.allclose(np.asarray(verts[1].B, float), B):
            raise ValueError("the peer states Kothare example 1: two vertices, one B")
        Q0, R0 = np.asarray(model.Q0, float), np.asarray(model.R0, float)
        P0, P1 = (terminal_weight(A, B, Q0, R0, "dare")[0] for A in (A0, A1))
        n, m = B.shape
        dm = do_mpc.model.Model("discrete")
        x = dm.set_variable("_x", "x", (n, 1))
        u = dm.set_variable("_u", "u", (m, 1))
        lam = dm.set_variable("_p", "lam")  # 0 at the first vertex, 1 at the second
        dm.set_rhs("x", ca.DM(A0) @ x + lam * ca.DM(A1 - A0) @ x + ca.DM(B) @ u)
        dm.setup()
        mpc = do_mpc.controller.MPC(dm)
        mpc.settings.n_horizon = int(horizon)
        mpc.settings.n_robust = int(robust_horizon)
        mpc.settings.t_step = float(sc.Ts)
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes",
                                    "print_time": 0, "ipopt.tol": 1e-10}
        P = ca.DM(P0) + lam * ca.DM(P1 - P0)
        mpc.set_objective(mterm=x.T @ P @ x, lterm=x.T @ ca.DM(Q0) @ x + u.T @ ca.DM(R0) @ u)
        mpc.set_rterm(u=0.0)
        b = model.bounds
        mpc.bounds["lower", "_u", "u"] = np.asarray(b.u_min, float).reshape(m, 1)
        mpc.bounds["upper", "_u", "u"] = np.asarray(b.u_max, float).reshape(m, 1)
        mpc.set_uncertainty_values(lam=np.array([0.0, 1.0]))
        mpc.setup()
        self._mpc, self._x0 = mpc, np.asarray(sc.x0_hat, float)
        self.reset()

    def reset(self) -> None:
        self._mpc.reset_history()
        self._mpc.x0 = self._x0.reshape(-1, 1)
        self._mpc.set_initial_guess()

    def step(self, ctx: Any) -> Any:
        from hftpc_bench.controllers.base import ControlResult

        t0 = time.perf_counter()
        u = np.asarray(self._mpc.make_step(np.asarray(ctx.x_hat, float).reshape(-1, 1)),
                       float).ravel()
        dt = time.perf_counter() - t0
        ok = bool(self._mpc.solver_stats.get("success", True))
        return ControlResult(u, "optimal" if ok else "failed", dt,
                             vertex_set="both vertices")

    def info(self) -> Any:
        from hftpc_bench.controllers.base import ControllerInfo

        return ControllerInfo(solver="ipopt", route="do-mpc")

    def describe(self) -> dict:
        return {"controller": "do-mpc multi-stage MPC", "n_robust": self._mpc.settings.n_robust,
                "n_horizon": self._mpc.settings.n_horizon}


def _cpu_wall(df) -> tuple[float, float]:
    called = np.isfinite(df["solve_ms"].to_numpy(float)) & ~df["warmup"].to_numpy(bool)
    return (float(np.median(df["step_cpu_ms"].to_numpy(float)[called])),
            float(np.median(df["step_ms"].to_numpy(float)[called])))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=3, help="interleaved runs of each")
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # do-mpc warns about its optional features on import
    try:
        import do_mpc  # noqa: F401
    except ImportError:
        print("do-mpc is not installed: `pip install -e '.[peers]'` (or `pip install do-mpc`) "
              "to run this peer benchmark; skipped.")
        return 0
    from dataclasses import replace
    from pathlib import Path

    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.model.records import with_settings
    from hftpc_bench.spec.build import load_scenario
    from hftpc_bench.studies.run import single_threaded_blas
    from hftpc_bench.studies.suite import _closed_loop_cost

    sc = load_scenario(Path(__file__).resolve().parent.parent / SCENARIO)
    if args.steps:
        sc = replace(sc, steps=min(int(args.steps), sc.steps))
    sc = with_settings(sc, "robust-qp-mpc", horizon=20, robust_horizon=1, target="static")
    peer = DoMPCPeer(sc, 20, 1)
    print(f"{sc.name}: {sc.steps} steps, load average {os.getloadavg()[0]:.2f} (1 min) on "
          f"{os.cpu_count()} cores")
    ratios_cpu, ratios_wall, last = [], [], {}
    for i in range(args.pairs):
        with single_threaded_blas():
            q = simulate_controller(sc, "robust-qp-mpc")
            d = simulate_controller(sc, "robust-qp-mpc", controller=peer)
        (qc, qw), (dc, dw) = _cpu_wall(q.frame()), _cpu_wall(d.frame())
        ratios_cpu.append(dc / qc)
        ratios_wall.append(dw / qw)
        print(f"pair {i + 1}: robust-qp-mpc {qc:.3f} ms CPU ({qw:.3f} wall), do-mpc {dc:.3f} ms "
              f"CPU ({dw:.3f} wall): do-mpc / robust-qp-mpc {dc / qc:.1f} by CPU time "
              f"({dw / qw:.1f} wall)", flush=True)
        last = {"robust-qp-mpc": q, "do-mpc": d}
    costs = {k: _closed_loop_cost(sc, r.log)[0] for k, r in last.items()}
    du = float(np.max(np.abs(np.asarray(last["do-mpc"].log.u, float)
                             - np.asarray(last["robust-qp-mpc"].log.u, float))))
    med = float(np.median(ratios_cpu))
    print(f"median over {args.pairs} pairs: do-mpc / robust-qp-mpc = {med:.1f} by CPU time "
          f"({min(ratios_cpu):.1f}-{max(ratios_cpu):.1f}), {np.median(ratios_wall):.1f} by wall "
          "time (median step times over the solver steps)")
    cq, cd = costs["robust-qp-mpc"], costs["do-mpc"]
    rel = abs(cd - cq) / abs(cq) if cq and math.isfinite(cq) else float("nan")
    print(f"closed-loop cost sum x'Q0x + u'R0u: robust-qp-mpc {cq:.9g}, do-mpc {cd:.9g} "
          f"(relative difference {rel:.2g}); largest input difference {du:.2g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

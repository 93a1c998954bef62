"""Settings of qp-mpc and robust-qp-mpc (the YAML's `controllers.qp-mpc` and
`controllers.robust-qp-mpc`; docs/scenario-format.md)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, FiniteFloat

from hftpc_bench.controllers.settings import ControllerSettings, Count, ReblendSettings


class QPMPCSettings(ReblendSettings):
    horizon: Count = Field(20, ge=1, le=500)
    qp_solver: str = "daqp"
    du_weight: FiniteFloat = Field(0.0, ge=0)
    terminal: Literal["dare", "none"] = "dare"
    warm_start: bool = True
    time_limit_s: FiniteFloat | None = Field(None, gt=0)
    # auto: DAQP called directly on the prepared QP (backends/qp_direct.py), every other
    # backend through qpsolvers; qpsolvers: every backend through qpsolvers
    qp_route: Literal["auto", "qpsolvers"] = "auto"
    # stage targets: "trajectory" (trajectory.py), "static" (x_ss, u_ss per preview row) or
    # "auto" (trajectory for smooth references: sine, raised cosine)
    target: Literal["trajectory", "static", "auto"] = "auto"
    # a loss of effectiveness: predict with B (I - diag(alpha_hat)) and track the bounded
    # targets of fault_targets.py (docs/formulations.md §7c)
    loe_target: bool = True

    def preview_steps(self) -> int:
        """r(k..k+N): the N stages x_1..x_N and the trajectory's last sample."""
        return max(self.horizon, 1)

    def memory_estimate(self, sc: Any, name: str) -> tuple[str, float, tuple]:
        """48 bytes x (n_z + m) N x m N: the condensed prediction and cost matrices."""
        model = sc.model
        d, m, N = model.n * (1 + model.delay.d_max), model.m, self.horizon
        return (f"{name}'s condensed QP (n_z = {d}, horizon {N})", 48.0 * (d + m) * N * m * N,
                ("controllers", name, "horizon"))


class RobustQPSettings(ControllerSettings):
    """robust-qp-mpc: multi-stage (scenario-tree) MPC over the current mode's vertices."""

    horizon: int = Field(20, ge=1, le=500)
    robust_horizon: int = Field(1, ge=1, le=20)  # stages that branch per vertex
    qp_solver: str = "daqp"
    du_weight: FiniteFloat = Field(0.0, ge=0)
    terminal: Literal["dare", "none"] = "dare"
    warm_start: bool = True
    max_scenarios: int = Field(512, ge=1, le=100_000)  # L**robust_horizon above: refused
    fault_corners: bool = True  # branch on B diag(1 - loe_max) too (where loe_max > 0)
    qp_route: Literal["auto", "qpsolvers"] = "auto"  # as qp-mpc's
    # a loss of effectiveness: stage targets of B (I - diag(alpha_hat)) inside the input
    # bounds (docs/formulations.md §7c), carried by every scenario's deviation offsets
    loe_target: bool = True
    # the stage targets: qp-mpc's reference trajectory (trajectory.py) or static targets
    target: Literal["trajectory", "static", "auto"] = "auto"
    # T-S models: keep the blended model within this membership change (was read from
    # qp-mpc's setting of the same name, with the same default)
    reblend_tolerance: FiniteFloat = Field(1e-2, ge=0)

    def preview_steps(self) -> int:
        return max(self.horizon, 1)

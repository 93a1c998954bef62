"""Settings of hftpc and hftpc-offline (the YAML's `controllers.hftpc` and
`controllers.hftpc-offline`; docs/scenario-format.md)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, FiniteFloat

from hftpc_bench.controllers.settings import Count, ReblendSettings

LMI_BYTES_PER_NZ4 = 700.0  # measured: loop/guards.py


def lmi_size(sc: Any, settings: Any) -> tuple[int, int]:
    """(n_z, L): the LMI state dimension and the vertex count of the largest vertex set,
    counted as polytope.build_vertex_set builds them (before duplicates are removed)."""
    import numpy as np

    from hftpc_bench.controllers.hftpc.polytope import delayed_components

    model = sc.model
    n, d_min, d_max = model.n, model.delay.d_min, model.delay.d_max
    method = getattr(settings, "delay_method", "augmented") if d_max else "none"
    if method == "augmented":
        keep = len(delayed_components(model)) if getattr(settings, "delay_reduce", True) else n
        nz = n + keep * d_max
        realizations = d_max - d_min + 1
    else:
        nz, realizations = n, 1
    corners = 2 ** int(np.count_nonzero(np.asarray(model.loe_max) > 0))
    L = sum(len(md.vertices) for md in model.modes) * corners * realizations
    return nz, L


def lmi_estimate(sc: Any, settings: Any, name: str) -> tuple[str, float, tuple]:
    """700 bytes x L x n_z^4 (the LMI's dense symmetric-basis maps)."""
    nz, L = lmi_size(sc, settings)
    return (f"{name}'s LMI (n_z = {nz} states, {L} vertices)",
            LMI_BYTES_PER_NZ4 * L * float(nz) ** 4, ("model", "modes", 0, "A"))


class HFTPCSettings(ReblendSettings):
    sdp_solver: str = "clarabel"
    fallback_solver: str | None = None
    delay_method: Literal["augmented", "lk"] = "augmented"
    delay_reduce: bool = True  # augmented: store only the delayed components Ad reads (exact)
    # apply an "optimal_inaccurate" solution when the numpy certificate holds (the certificate,
    # not the solver's word, is the guarantee; Kothare's proof needs feasibility only)
    accept_certified_inaccurate: bool = True
    fault_corners: bool = True  # add LOE corners once a fault is detected (Algorithm 3.2)
    compensate: bool = True  # add u_comp from the fault estimate
    # a loss of effectiveness: the target of B (I - diag(alpha_hat)) inside the input bounds,
    # u_comp dropped (docs/formulations.md §7c); false: the fault-free target and u_comp
    loe_target: bool = True
    certificate_tol: FiniteFloat = Field(1e-6, gt=0)  # relative smallest eigenvalue accepted
    per_mode_remedy: bool = True  # if the all-modes set is infeasible, solve per active mode
    time_limit_s: FiniteFloat | None = Field(None, gt=0)  # the step's solve budget
    # auto: direct where the solver's record has it (backends/sdp.py: Clarabel), else cvxpy
    backend: Literal["auto", "direct", "cvxpy"] = "auto"
    # regulate to the reference trajectory or the static target (as qp-mpc's `target`)
    target: Literal["trajectory", "static", "auto"] = "auto"
    # the reference samples beyond k the trajectory target is computed over (20: the value
    # it had when the preview was sized from qp-mpc's horizon)
    trajectory_window: Count = Field(20, ge=1, le=500)
    # every_step: the dissertation's per-step solve; when_needed: reuse the last certified
    # (Q, Y, gamma) while Kothare's invariance keeps it valid (reuse.py)
    resolve: Literal["every_step", "when_needed"] = "every_step"

    def preview_steps(self) -> int:
        return self.trajectory_window

    def memory_estimate(self, sc: Any, name: str) -> tuple[str, float, tuple]:
        return lmi_estimate(sc, self, name)


class OfflineSettings(ReblendSettings):
    n_ellipsoids: Count = Field(40, ge=2, le=500)
    ratio: float = Field(0.9, gt=0, lt=1)  # x_i = ratio**i x_0 along the initial state
    sdp_solver: str = "clarabel"
    # were read from hftpc's settings of the same names (same defaults)
    compensate: bool = True  # add u_comp from the fault estimate
    accept_certified_inaccurate: bool = True  # an inaccurate solve with a holding certificate
    # a loss of effectiveness: the static target of B (I - diag(alpha_hat)) inside the input
    # bounds, u_comp dropped (docs/formulations.md §7c), as hftpc's `loe_target`
    loe_target: bool = True

    def memory_estimate(self, sc: Any, name: str) -> tuple[str, float, tuple]:
        return lmi_estimate(sc, self, name)

"""The SDP solvers of the LMI controllers: cvxpy's names, installed ones, clear errors."""

from __future__ import annotations

from functools import lru_cache

from hftpc_bench.errors import UnknownNameError

__all__ = ["SDP_CAPABLE", "SDP_DETERMINISTIC_ITERATIONS", "check_sdp_solver",
           "installed_sdp_solvers"]

# cvxpy solver names able to take the semidefinite cones of the LMI controllers
SDP_CAPABLE = ("CLARABEL", "SCS", "MOSEK", "CVXOPT", "COPT", "SDPA")
# solvers whose iteration counts are reproducible on the same machine and build (regress)
SDP_DETERMINISTIC_ITERATIONS = frozenset({"clarabel"})


@lru_cache(maxsize=1)
def installed_sdp_solvers() -> tuple[str, ...]:
    import cvxpy as cp

    have = set(cp.installed_solvers())
    return tuple(s.lower() for s in SDP_CAPABLE if s in have)


def check_sdp_solver(name: str) -> str:
    installed = installed_sdp_solvers()
    if name.lower() not in installed:
        kind = "not installed" if name.upper() in SDP_CAPABLE else "unknown or not SDP-capable"
        raise UnknownNameError(f"SDP solver '{name}' is {kind}; installed: "
                               f"{', '.join(installed)}", key="sdp_solver")
    return name.lower()

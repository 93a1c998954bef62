"""Names of the QP and SDP solvers installed here, and clear errors for the others."""

from __future__ import annotations

from functools import lru_cache

from hftpc_bench.errors import UnknownNameError

# cvxpy solver names able to take the semidefinite cones of the LMI controllers
SDP_CAPABLE = ("CLARABEL", "SCS", "MOSEK", "CVXOPT", "COPT", "SDPA")
QP_KNOWN = ("daqp", "quadprog", "osqp", "piqp", "proxqp", "clarabel", "highs", "scs", "ecos",
            "cvxopt", "gurobi", "mosek", "qpoases", "qpalm", "hpipm", "qpswift", "sip", "kvxopt",
            "jaxopt_osqp", "pdhcg", "qtqp")
# backends whose qpsolvers interface accepts an initial guess that the solver really uses
QP_WARM_START = frozenset({"daqp", "osqp", "proxqp", "cvxopt", "kvxopt", "hpipm", "sip", "pdhcg"})


@lru_cache(maxsize=1)
def installed_qp_solvers() -> tuple[str, ...]:
    import qpsolvers

    return tuple(sorted(qpsolvers.available_solvers))


@lru_cache(maxsize=1)
def installed_sdp_solvers() -> tuple[str, ...]:
    import cvxpy as cp

    have = set(cp.installed_solvers())
    return tuple(s.lower() for s in SDP_CAPABLE if s in have)


def check_qp_solver(name: str) -> str:
    installed = installed_qp_solvers()
    if name not in installed:
        kind = "not installed" if name in QP_KNOWN else "unknown"
        raise UnknownNameError(f"QP solver '{name}' is {kind}; installed: {', '.join(installed)}",
                               key="qp_solver")
    return name


def check_sdp_solver(name: str) -> str:
    installed = installed_sdp_solvers()
    if name.lower() not in installed:
        kind = "not installed" if name.upper() in SDP_CAPABLE else "unknown or not SDP-capable"
        raise UnknownNameError(f"SDP solver '{name}' is {kind}; installed: "
                               f"{', '.join(installed)}", key="sdp_solver")
    return name.lower()

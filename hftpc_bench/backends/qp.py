"""The QP backends: one record per qpsolvers solver, holding everything the code knows about it.

Every place that treats backends differently (accurate default options, the time-limit
option, warm start, sparse matrices, the reported objective, reading iteration counts and
status from qpsolvers' extras, which iteration counts the regress gate compares exactly)
looks the backend up here; a new backend is one `QPBackend` entry in `BACKENDS`
(docs/extending.md, "A QP backend").

Warm start, checked with qpsolvers 4.13 by iteration counts with and without `initvals`:
daqp (primal_start), osqp and proxqp use it; piqp, clarabel and quadprog drop it; highs
drops it with a warning; scs receives x without y, s and runs the same iterations.
qpsolvers does not pass on the iteration counts of daqp, clarabel or highs (-1).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import numpy as np

from hftpc_bench.errors import UnknownNameError

__all__ = ["BACKENDS", "QPBackend", "backend_packages", "check_qp_solver",
           "deterministic_iteration_backends", "installed_qp_solvers", "qp_backend",
           "silence_highs_banner"]


def status_from_extras(extras: Mapping) -> str | None:
    """The backend's own status word: extras["status"], else extras["info"].status."""
    if "status" in extras:
        return str(extras["status"])
    info = extras.get("info")
    return None if info is None or not hasattr(info, "status") else str(info.status)


def iterations_from_info(extras: Mapping) -> int:
    """extras["info"].iter (osqp, piqp, proxqp, ...); -1 where there is none."""
    info = extras.get("info")
    if info is not None and hasattr(info, "iter"):
        return int(info.iter)
    return -1


def quadprog_iterations(extras: Mapping) -> int:
    """quadprog: extras["iterations"] is an array whose first element counts iterations."""
    return int(np.ravel(extras["iterations"])[0])


def scs_iterations(extras: Mapping) -> int:
    """scs: extras["iter"]."""
    return int(extras["iter"])


@dataclass(frozen=True)
class QPBackend:
    """What the code knows about one qpsolvers solver (defaults: a plain qpsolvers call).

    `options` are passed to every call unless the caller gives its own; `time_limit_option`
    is the option taking a wall-clock limit in seconds (None: the backend has none);
    `warm_start`: the backend really uses `initvals` (others get None, e.g. HiGHS warns);
    `sparse`: its qpsolvers wrapper converts dense matrices to CSC anyway, so they are
    handed over as CSC; `objective_reported`: Solution.obj is 1/2 x'Px + q'x at x (saves a
    product per step); `deterministic_iterations`: the same QP takes the same iterations on
    the same machine and build (the regress gate compares them exactly); `iterations`
    reads the count from qpsolvers' extras; `prepare` runs when a qp-mpc controller is built;
    `package` is the distribution whose version run directories record.
    """

    name: str  # the qpsolvers solver name (the `qp_solver:` key, checked as installed)
    package: str | None = None  # the distribution providing it (its version is recorded)
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    time_limit_option: str | None = None
    warm_start: bool = False
    sparse: bool = False
    objective_reported: bool = False
    deterministic_iterations: bool = False
    iterations: Callable[[Mapping], int] = iterations_from_info
    status: Callable[[Mapping], str | None] = status_from_extras
    prepare: Callable[[], None] | None = None

    def read_iterations(self, extras: Mapping) -> int:
        """Iteration count where qpsolvers passes it on, else -1 (never raises)."""
        try:
            return self.iterations(extras)
        except (KeyError, TypeError, ValueError, IndexError):
            return -1


@lru_cache(maxsize=1)
def silence_highs_banner() -> None:
    """HiGHS prints its banner from C++ on the process's first Highs(), past any Python-level
    redirect; create that first instance with file descriptor 1 pointed at /dev/null, so
    `run --json` and the benchmarks keep stdout for their own output."""
    import os
    import sys

    try:
        import highspy
    except ImportError:  # pragma: no cover - highs is not installed
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _options(**opts: Any) -> Mapping[str, Any]:
    """A read-only mapping: records are frozen, and callers copy the options they change."""
    return MappingProxyType(opts)


# Accurate defaults: a comparison between controllers is meaningless if one backend stops at
# 1e-3 (OSQP's default gives first inputs off by ~1e-3 on kothare1996, HiGHS' default
# Hessian regularisation 1e-7 shifts the optimum by ~3e-3 there).
BACKENDS: tuple[QPBackend, ...] = (
    QPBackend("daqp", package="daqp", time_limit_option="time_limit", warm_start=True,
              objective_reported=True, deterministic_iterations=True),
    QPBackend("quadprog", package="quadprog", objective_reported=True,
              deterministic_iterations=True, iterations=quadprog_iterations),
    # no polishing: OSQP 1.1 prints "Polishing not needed" even when not verbose; 1e-9
    # without it keeps first inputs within 2e-7 (relative) of DAQP on the shipped scenarios
    QPBackend("osqp", package="osqp",
              options=_options(eps_abs=1e-9, eps_rel=1e-9, polishing=False, max_iter=100000,
                               raise_error=False),
              time_limit_option="time_limit", warm_start=True, sparse=True),
    QPBackend("piqp", package="piqp", options=_options(eps_abs=1e-9, eps_rel=1e-9)),
    # proxqp: with its own (Ruiz) preconditioner it reports feasible kothare1996 QPs with
    # output bounds as primal infeasible; our scaling (unit diag H, unit rows of G) stands
    # in. Without the duality-gap test it stops with gaps ~1e-3 (first inputs off by 1e-4).
    QPBackend("proxqp", package="proxsuite",
              options=_options(eps_abs=1e-9, eps_rel=0.0, compute_preconditioner=False,
                               check_duality_gap=True, eps_duality_gap_abs=1e-10,
                               eps_duality_gap_rel=0.0),
              warm_start=True),
    QPBackend("clarabel", package="clarabel",
              options=_options(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10),
              time_limit_option="time_limit", sparse=True, deterministic_iterations=True),
    QPBackend("highs", package="highspy", options=_options(qp_regularization_value=1e-12),
              time_limit_option="time_limit", sparse=True, prepare=silence_highs_banner),
    QPBackend("scs", package="scs", options=_options(eps_abs=1e-8, eps_rel=1e-8),
              time_limit_option="time_limit_secs", sparse=True, iterations=scs_iterations),
    # known to qpsolvers, not installed here: plain qpsolvers calls
    QPBackend("ecos"),
    QPBackend("cvxopt", warm_start=True),
    QPBackend("gurobi"),
    QPBackend("mosek"),
    QPBackend("qpoases"),
    QPBackend("qpalm", sparse=True),
    QPBackend("hpipm", warm_start=True),
    QPBackend("qpswift"),
    QPBackend("sip", warm_start=True),
    QPBackend("kvxopt", warm_start=True),
    QPBackend("jaxopt_osqp"),
    QPBackend("pdhcg", warm_start=True),
    QPBackend("qtqp", sparse=True),
)
_BY_NAME: dict[str, QPBackend] = {b.name: b for b in BACKENDS}


def qp_backend(name: str) -> QPBackend:
    """The record of backend `name`; a solver qpsolvers has but this table lacks gets the
    defaults (a plain qpsolvers call, no warm start, no time limit)."""
    got = _BY_NAME.get(name)
    return got if got is not None else QPBackend(name)


def backend_packages() -> tuple[str, ...]:
    """The distributions of the backends, in table order (run directories record their
    versions)."""
    return tuple(b.package for b in BACKENDS if b.package is not None)


def deterministic_iteration_backends() -> frozenset[str]:
    """The backends whose iteration counts the regress gate compares exactly."""
    return frozenset(b.name for b in BACKENDS if b.deterministic_iterations)


@lru_cache(maxsize=1)
def installed_qp_solvers() -> tuple[str, ...]:
    import qpsolvers

    return tuple(sorted(qpsolvers.available_solvers))


def check_qp_solver(name: str) -> str:
    installed = installed_qp_solvers()
    if name not in installed:
        kind = "not installed" if name in _BY_NAME else "unknown"
        raise UnknownNameError(f"QP solver '{name}' is {kind}; installed: {', '.join(installed)}",
                               key="qp_solver")
    return name

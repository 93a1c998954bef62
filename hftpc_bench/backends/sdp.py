"""The SDP solvers of the LMI controllers: one record per solver, holding everything the code
knows about it.

Every place that treats SDP solvers differently (cvxpy's name for it, the option taking the
step's time limit, which solve routes exist, the option sets tried in turn, cvxpy's warm
start, the tolerance of the certificate's scaled check, whether the regress gate compares
iteration counts exactly) reads the solver's `SDPBackend` record here (`sdp_backend(name)`);
a new solver is one record: an entry in `BACKENDS`, or `register_sdp_backend(record)` from
a plugin file (docs/extending.md, "Adding an SDP solver").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Any

from hftpc_bench import plugins
from hftpc_bench.errors import InputError, UnknownNameError

__all__ = ["BACKENDS", "CLARABEL_FIRST", "ROUTES", "SDP_CAPABLE",
           "SDP_DETERMINISTIC_ITERATIONS", "CLARABEL_SCALED_TOL", "SDPBackend",
           "check_sdp_solver", "deterministic_iteration_sdp_backends",
           "installed_sdp_solvers", "register_sdp_backend", "sdp_backend",
           "sdp_backend_names", "sdp_backend_packages"]

#: the ways an LMI problem reaches its solver (controllers/hftpc/lmi_problem.py): "direct"
#: hands the prebuilt cone program to Clarabel's own API (route_direct.py, Clarabel only),
#: "cvxpy" calls `problem.solve` (route_cvxpy.py, any solver cvxpy has)
ROUTES = ("direct", "cvxpy")

#: tolerance of the certificate's check in the scale of the unknowns
#: (controllers/hftpc/certificate.py, `_scaled_min_eigs`), calibrated on Clarabel: a solve that
#: lands on the strict-feasibility boundary carries the solver's feasibility residual
#: (Clarabel 1e-8 in its own scaling), which reads up to 6e-5 after the congruence by a Q
#: whose smallest eigenvalue is 5e-4 (Cuzzola spring-mass, pendulum); the infeasible points
#: the check must reject read -4e-3 (x'Q^-1 x = 1.0087) and -5e-2 (the spring-mass vertex
#: blocks at gamma 275.39). It screens for solver trouble; it is NOT a bound on the reported
#: gamma (certified_bound.py computes that exactly). A solver without a calibration of its
#: own gets this figure (the record's default).
CLARABEL_SCALED_TOL = 1e-4


def _options(**opts: Any) -> Mapping[str, Any]:
    """A read-only mapping: records are frozen, and callers copy the options they change."""
    return MappingProxyType(opts)


@dataclass(frozen=True)
class SDPBackend:
    """What the code knows about one SDP solver of the LMI controllers.

    `name` is the `sdp_solver:` key (lower case); `cvxpy_name` the solver's name in cvxpy
    (the route "cvxpy" calls `problem.solve(solver=cvxpy_name)`; the solver is available
    when cvxpy lists it as installed); `package` the distribution whose version run
    directories record; `time_limit_option` the solver option taking the step's
    `time_limit_s` in seconds (None: the solver has none, the budget is then only checked
    between attempts); `routes` the solve routes it has (ROUTES; "direct" only with
    cvxpy_name CLARABEL); `attempts` the option sets tried in turn before the fallback
    solver (the first one holds the default tolerances; controllers/hftpc/solve_attempts.py);
    `cvxpy_warm_start` whether the route "cvxpy" asks cvxpy for a warm start on the first
    attempt; `certificate_scaled_tol` the tolerance of the certificate's scaled check
    (default CLARABEL_SCALED_TOL, the figure measured on Clarabel); `deterministic_iterations`:
    the same problem takes the same iterations on the same machine and build (the regress
    gate compares them exactly).
    """

    name: str
    cvxpy_name: str
    package: str | None = None
    time_limit_option: str | None = None
    routes: tuple[str, ...] = ("cvxpy",)
    attempts: tuple[Mapping[str, Any], ...] = (MappingProxyType({}),)
    cvxpy_warm_start: bool = True
    certificate_scaled_tol: float = CLARABEL_SCALED_TOL
    deterministic_iterations: bool = False

    def __post_init__(self) -> None:
        bad = [r for r in self.routes if r not in ROUTES]
        if self.name != self.name.lower() or not self.name or bad or not self.routes:
            raise InputError(f"SDP solver record '{self.name}': the name must be lower case "
                             f"and the routes among {', '.join(ROUTES)} (got {self.routes})")
        if "direct" in self.routes and self.cvxpy_name != "CLARABEL":
            raise InputError(f"SDP solver record '{self.name}': the direct route speaks "
                             "Clarabel's own API (route_direct.py); other solvers take 'cvxpy'")
        if not self.attempts:
            raise InputError(f"SDP solver record '{self.name}': at least one attempt")
        if not self.certificate_scaled_tol > 0:
            raise InputError(f"SDP solver record '{self.name}': certificate_scaled_tol must "
                             "be > 0")

    def available(self) -> bool:
        """cvxpy has the solver installed here."""
        return self.cvxpy_name in _cvxpy_installed()

    def route(self, backend: str = "auto") -> str:
        """The route a solve asking for `backend` ("auto", "direct" or "cvxpy") takes:
        "direct" when asked for (or auto) and the solver has it, else "cvxpy"."""
        if backend not in ("auto", *ROUTES):
            raise ValueError(f"unknown backend '{backend}'; known: auto, {', '.join(ROUTES)}")
        return "direct" if backend in ("auto", "direct") and "direct" in self.routes \
            else "cvxpy"


# Clarabel's first attempt: no chordal decomposition (these small dense LMIs do not
# decompose; it only costs) and no Ruiz equilibration: a PSD cone can only be scaled as a
# whole, which undoes the scaling lmi_problem applies inside the cones (measured on the
# pendulum's L-K problem: with equilibration NumericalError after 11-13 iterations, without
# it solved in ~20). The data are then updated in place from step to step. The duality gap is
# asked to 1e-7 (relative and absolute; Clarabel's default 1e-8): gamma is then within 1e-7
# of its optimum and the pendulum's solves take 23 instead of 25 iterations (median, 25
# captured steps); feasibility keeps Clarabel's 1e-8. No iterative refinement of the KKT
# solves: same iteration counts, gammas and certificates on every shipped problem, 15-45 %
# less time per solve (its accuracy is what the numpy certificate checks). If that attempt
# fails, once more with Clarabel's defaults (equilibration, refinement, chordal
# decomposition) from a fresh object.
CLARABEL_FIRST = _options(chordal_decomposition_enable=False, equilibrate_enable=False,
                          tol_gap_rel=1e-7, tol_gap_abs=1e-7,
                          iterative_refinement_enable=False)

BACKENDS: tuple[SDPBackend, ...] = (
    # Clarabel is an interior-point method: cvxpy's warm start only re-uses the solver
    # object through update(), and Clarabel then reports the *earlier* setup time again in
    # every solve_time; a fresh object makes its reported time the call's own
    SDPBackend("clarabel", "CLARABEL", package="clarabel", time_limit_option="time_limit",
               routes=("direct", "cvxpy"), attempts=(CLARABEL_FIRST, _options()),
               cvxpy_warm_start=False, certificate_scaled_tol=CLARABEL_SCALED_TOL,
               deterministic_iterations=True),
    # SCS at its own defaults; its certificate tolerance is Clarabel's figure (not measured
    # on SCS)
    SDPBackend("scs", "SCS", package="scs", time_limit_option="time_limit_secs"),
    # able to take the semidefinite cones, not installed here: cvxpy calls at their defaults
    SDPBackend("mosek", "MOSEK"),
    SDPBackend("cvxopt", "CVXOPT"),
    SDPBackend("copt", "COPT"),
    SDPBackend("sdpa", "SDPA"),
)
_BY_NAME: dict[str, SDPBackend] = {b.name: b for b in BACKENDS}

# the shipped records' cvxpy names (kept for callers that list them)
SDP_CAPABLE = tuple(b.cvxpy_name for b in BACKENDS)
# the shipped solvers whose iteration counts are reproducible on the same machine and build
SDP_DETERMINISTIC_ITERATIONS = frozenset(b.name for b in BACKENDS if b.deterministic_iterations)


def register_sdp_backend(record: SDPBackend, replace: bool = False) -> SDPBackend:
    """Add `record` to the registry (a plugin file's one call); a name registered already is
    refused unless `replace=True`."""
    if not isinstance(record, SDPBackend):
        raise InputError("register_sdp_backend takes an SDPBackend record "
                         "(hftpc_bench.backends.sdp)")
    if record.name in _BY_NAME and not replace:
        raise InputError(f"SDP solver '{record.name}' is registered already; pass "
                         "replace=True to substitute it")
    _BY_NAME[record.name] = record
    plugins.note_registration()
    return record


def sdp_backend(name: str) -> SDPBackend:
    """The record of solver `name` (any case); UnknownNameError if none is registered."""
    got = _BY_NAME.get(name.lower())
    if got is None:
        raise UnknownNameError(f"SDP solver '{name}' is unknown or not SDP-capable; "
                               f"installed: {', '.join(installed_sdp_solvers())}",
                               key="sdp_solver")
    return got


def sdp_backend_names() -> tuple[str, ...]:
    """Every registered solver, installed or not, in registration order."""
    return tuple(_BY_NAME)


def sdp_backend_packages() -> tuple[str, ...]:
    """The distributions of the shipped solvers (run directories record their versions)."""
    return tuple(b.package for b in BACKENDS if b.package is not None)


def deterministic_iteration_sdp_backends() -> frozenset[str]:
    """The registered solvers whose iteration counts the regress gate may compare exactly."""
    return frozenset(b.name for b in _BY_NAME.values() if b.deterministic_iterations)


@lru_cache(maxsize=1)
def _cvxpy_installed() -> frozenset[str]:
    import cvxpy as cp

    return frozenset(cp.installed_solvers())


def installed_sdp_solvers() -> tuple[str, ...]:
    """The registered solvers cvxpy has installed, in registration order."""
    return tuple(b.name for b in _BY_NAME.values() if b.available())


def check_sdp_solver(name: str) -> str:
    """`name` lower-cased if it is a registered, installed solver; UnknownNameError (exit 2)
    saying "not installed" or "unknown or not SDP-capable" otherwise. The plugin files are
    loaded first (a plugin may register the solver)."""
    plugins.load_plugins()
    rec = _BY_NAME.get(name.lower())
    if rec is None or not rec.available():
        kind = "not installed" if rec is not None else "unknown or not SDP-capable"
        raise UnknownNameError(f"SDP solver '{name}' is {kind}; installed: "
                               f"{', '.join(installed_sdp_solvers())}", key="sdp_solver")
    return rec.name

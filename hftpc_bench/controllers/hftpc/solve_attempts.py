"""One certified solve: the solver attempts tried in turn until one is certified.

docs/formulations.md section 2 and docs/methods.md. A solve counts only when the solver's
status is "optimal" (or, if allowed, "optimal_inaccurate") AND the numpy certificate
(certificate.py) holds; otherwise the next attempt (other options, then the fallback
solver) is tried, within the step's one time budget. The option sets of a solver and the
tolerance of the certificate's scaled check are its record's (backends/sdp.py: `attempts`,
`certificate_scaled_tol`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from hftpc_bench.backends.sdp import sdp_backend
from hftpc_bench.controllers.hftpc.certificate import Certificate, certify
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, SolveOutcome


def solver_attempts(solver: str, fallback: str | None = None,
                    extra: dict[str, dict] | None = None) -> list[tuple[str, dict, bool, bool]]:
    """(solver, options, warm start, is the fallback) in the order they are tried: each
    solver's record's option sets (`attempts`), with `extra[solver]` on top of each."""
    names = [solver] + ([fallback] if fallback and fallback != solver else [])
    out = []
    for k, name in enumerate(names):
        for i, opts in enumerate(sdp_backend(name).attempts):
            out.append((name, {**opts, **(extra or {}).get(name, {})}, i == 0, k > 0))
    return out


@dataclass
class CertifiedSolve:
    """The result of `certified_solve`: the outcome used, its certificate, and how."""

    outcome: SolveOutcome
    cert: Certificate | None
    accepted: bool  # a certified solve that may be applied
    fell_back: bool  # it came from the fallback solver
    tried: list[str]  # "solver:status" of every attempt
    certify_s: float = 0.0  # time spent in the numpy certificate (all attempts)

    @property
    def inaccurate(self) -> bool:
        """Accepted although the solver said "optimal_inaccurate" (the certificate holds)."""
        return self.accepted and self.outcome.status != "optimal"


def acceptable(out: SolveOutcome, cert: Certificate | None, accept_inaccurate: bool) -> bool:
    """Status "optimal" (or, if allowed, "optimal_inaccurate") AND the certificate holds."""
    ok_status = out.status == "optimal" or (accept_inaccurate and
                                            out.status == "optimal_inaccurate")
    return bool(ok_status and out.solution is not None and cert is not None and cert.certified)


def certified_solve(prob: KothareProblem, data: LMIData,
                    attempts: list[tuple[str, dict, bool, bool]], tol: float,
                    time_limit_s: float | None = None, accept_inaccurate: bool = False,
                    backend: str = "auto") -> CertifiedSolve:
    """Try each attempt until one is acceptable (solver status AND numpy certificate).

    The outcome's times and iterations add up every attempt. Without an acceptable solve,
    the first attempt's outcome is returned (the configured solver's own answer).
    `time_limit_s` is the budget of the whole step: each attempt gets what is left of it,
    and none is started once it is spent (a real-time step has one deadline, not one per
    attempt).
    """
    first: tuple[SolveOutcome, Certificate | None] | None = None
    spent = [0.0, 0.0, 0]
    tried: list[str] = []
    chosen, fell_back = None, False
    t_start = time.perf_counter()
    certify_s = 0.0
    for name, opts, warm, is_fallback in attempts:
        budget = None
        if time_limit_s is not None:
            budget = time_limit_s - (time.perf_counter() - t_start)
            if budget <= 0 and first is not None:
                tried.append(f"{name}:skipped_no_time_left")
                break
            budget = max(budget, 1e-4)
        out = prob.solve(data, name, budget, opts, warm_start=warm, backend=backend)
        t_cert = time.perf_counter()
        cert = certify(prob.struct, out.solution, data, tol, radii="rejected",
                       scaled_tol=sdp_backend(name).certificate_scaled_tol) \
            if out.solution else None
        certify_s += time.perf_counter() - t_cert
        spent[0] += out.solve_time_s
        spent[1] += out.wall_s
        spent[2] += max(out.iterations, 0)
        tried.append(f"{name}:{out.status}")
        if first is None:
            first = (out, cert)
        if acceptable(out, cert, accept_inaccurate):
            chosen, fell_back = (out, cert), is_fallback
            break
    out, cert = chosen or first  # type: ignore[misc]
    out.solve_time_s, out.wall_s, out.iterations = spent[0], spent[1], spent[2]
    return CertifiedSolve(out, cert, chosen is not None, fell_back, tried, certify_s)



__all__ = ["CertifiedSolve", "acceptable",
           "certified_solve", "solver_attempts"]

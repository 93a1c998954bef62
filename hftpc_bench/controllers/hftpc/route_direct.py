"""The direct Clarabel route of the LMI problem: its cone program taken from cvxpy once.

docs/formulations.md section 2. The cone program is taken from cvxpy once
(`get_problem_data`), and each step only applies the parameters to its parameter-affine map
(one sparse mat-vec), then hands the numbers to the Clarabel solver object kept from the
previous step (`update`, same sparsity; no re-canonicalization, no symbolic re-analysis).
The solve still goes through `problem.solve`, as a registered cvxpy solve method, so that
both routes have one entry point to observe or replace.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import cvxpy as cp
import numpy as np
import scipy.sparse as spa

from hftpc_bench.backends.sdp import SDPBackend, sdp_backend
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMISolution, SolveOutcome
from hftpc_bench.errors import DesignError

DIRECT_METHOD = "hftpc_clarabel_direct"  # name of the registered cvxpy solve method
# Clarabel settings of the direct backend unless overridden: one thread (the harness pins
# BLAS to one thread; Clarabel's faer factorization would otherwise start its own pool on a
# machine whose cores are shared) and no presolve (it only drops infinite bounds, of which
# these problems have none, and it would forbid data updates)
DIRECT_DEFAULTS: dict[str, Any] = {"max_threads": 1, "presolve_enable": False}
# Clarabel's own time-limit setting, from its record (backends/sdp.py)
TIME_LIMIT_SETTING = sdp_backend("clarabel").time_limit_option
# Clarabel solver objects kept per problem (one per option set: its record has two attempts)
MAX_SOLVER_OBJECTS = 4
DENSE_MAP_MAX = 200_000  # entries of the parameter -> (A, b) map kept dense
# cvxpy's word for each Clarabel status (as cvxpy's own Clarabel interface maps them)
CLARABEL_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate",
                   "PrimalInfeasible": "infeasible", "DualInfeasible": "unbounded",
                   "AlmostPrimalInfeasible": "infeasible_inaccurate",
                   "AlmostDualInfeasible": "unbounded_inaccurate",
                   "MaxIterations": "user_limit", "MaxTime": "user_limit",
                   "NumericalError": "solver_error", "InsufficientProgress": "solver_error"}


class DirectProgram(Protocol):
    """What the direct route needs of an LMI problem (lmi_problem.KothareProblem)."""

    problem: cp.Problem
    # name -> (vector variable, shape of the matrix, E with vec(matrix) = E v, or None)
    variables: dict[str, tuple[cp.Variable, tuple[int, ...], np.ndarray | None]]

    def param_values(self, data: LMIData) -> dict[str, Any]: ...

    def direct(self) -> ClarabelDirect: ...

    def to_solution(self, get: Callable[[str], np.ndarray | None]) -> LMISolution | None: ...


def solve_direct(kp: DirectProgram, data: LMIData, opts: dict, t0: float,
                 rec: SDPBackend | None = None) -> SolveOutcome:
    """One solve by the direct route; failure is an outcome (status 'solver_error'). The
    outcome names the solver of `rec` (a record with the direct route: Clarabel under its
    own or another name; default the shipped Clarabel record)."""
    solver = (rec or sdp_backend("clarabel")).name
    _register_direct()
    try:
        direct = kp.direct()
        res: DirectResult = kp.problem.solve(method=DIRECT_METHOD, solver="CLARABEL",
                                             direct=direct, data=data, **opts)
        err = ""
    except Exception as exc:  # a crash inside Clarabel or in the data preparation
        res, err = None, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    if res is None:
        return SolveOutcome(solver, "solver_error", None, wall, -1, float("nan"),
                            float("nan"), wall, err, "direct")
    sol = kp.to_solution(res.value) if res.has_solution else None
    return SolveOutcome(solver, res.status, sol, res.solver_s, res.iterations,
                        float("nan"), res.setup_s, wall, "", "direct", res.reported_s)


@dataclass
class DirectResult:
    status: str
    x: np.ndarray | None
    iterations: int
    solver_s: float  # perf_counter around the Clarabel calls of this solve
    setup_s: float  # the part spent building a new solver object (0 after an update)
    reported_s: float  # Clarabel's solve_time (includes the object's original setup)
    gather: dict = field(default_factory=dict)  # variable name -> index array into x

    @property
    def has_solution(self) -> bool:
        return self.x is not None and self.status in ("optimal", "optimal_inaccurate")

    def value(self, name: str) -> np.ndarray | None:
        if self.x is None or name not in self.gather:
            return None
        return self.x[self.gather[name]]


class ClarabelDirect:
    """Clarabel fed with the cone program of a KothareProblem, parameters applied by hand.

    Built once from `problem.get_problem_data(cp.CLARABEL)`: the map from the parameter vector
    (values in Fortran order at cvxpy's column offsets, then a 1) to the nonzeros of [A b] is
    a fixed sparse matrix (cvxpy's reduced tensor), the sparsity pattern of A is fixed, and
    the objective does not depend on the parameters. A step fills the parameter vector,
    multiplies, and either updates the solver object of the same settings (`update(A=, b=)`)
    or, when Clarabel does not allow updates for those settings (chordal decomposition,
    presolve), builds a new one.
    """

    def __init__(self, kp: DirectProgram) -> None:
        import clarabel

        self._clarabel = clarabel
        self.kp = kp
        prob = kp.problem
        for p in prob.parameters():  # get_problem_data needs values; any will do
            if p.value is None:
                p.value = np.ones(p.shape)
        data, _chain, _inv = prob.get_problem_data(cp.CLARABEL)
        pp = data["param_prob"]
        pp.reduced_A.cache()
        tensor = spa.csr_matrix(pp.reduced_A.reduced_mat)
        indices, indptr, shape = pp.reduced_A.problem_data_index
        self.m, self.n = int(shape[0]), int(shape[1]) - 1
        self.a_nnz = int(indptr[self.n])
        # the map as Clarabel wants it (A x + s = b: cvxpy's tensor holds -A), dense when
        # small: a dense product of a few thousand entries beats a scipy.sparse call
        sign = np.ones(tensor.shape[0])
        sign[:self.a_nnz] = -1.0
        signed = spa.diags(sign) @ tensor
        small = signed.shape[0] * signed.shape[1] <= DENSE_MAP_MAX
        self._map = signed.toarray() if small else spa.csr_matrix(signed)
        self.A_indices = np.asarray(indices[:self.a_nnz], np.int64)
        self.A_indptr = np.asarray(indptr[:self.n + 1], np.int64)
        self.b_rows = np.asarray(indices[self.a_nnz:], np.int64)
        self.c = np.asarray(data["c"], float)
        q_tensor = spa.csc_matrix(pp.q)
        if q_tensor.shape[1] > 1 and q_tensor[:, :-1].nnz:
            raise DesignError("the LMI objective depends on parameters; the direct backend "
                              "assumes it does not")
        self.cones = self._cones(data["dims"])
        self.P = spa.csc_matrix((self.n, self.n))
        # parameter vector layout: (parameter, column offset, size)
        self.theta = np.zeros(pp.total_param_size + 1)
        self.layout = []
        for p in pp.parameters:
            col = pp.param_id_to_col[p.id]
            self.layout.append((p, col, int(np.prod(p.shape)) if p.shape else 1))
        self.theta[pp.param_id_to_col[-1] if -1 in pp.param_id_to_col else -1] = 1.0
        # each variable's entries in Clarabel's x, as an index array of the variable's shape:
        # cvxpy stacks a matrix column by column (Fortran order), a symmetric one as its
        # triangle (E has exactly one 1 per row), so one fancy index reads it
        self.gather = {}
        for name, (v, vshape, E) in kp.variables.items():
            col, size = int(pp.var_id_to_col[v.id]), int(v.size)
            flat = col + (np.argmax(E, axis=1) if E is not None else np.arange(size))
            self.gather[name] = np.asarray(flat, np.intp).reshape(vshape, order="F")
        # options without the time limit -> (object, its time limit in effect, its build time)
        self._solvers: dict[tuple, tuple[Any, float | None, float]] = {}
        self._check_against_cvxpy(data)

    @property
    def kept_solvers(self) -> list[tuple[Any, float | None, float]]:
        """(Clarabel solver object, its time limit in effect, its build time), oldest first."""
        return list(self._solvers.values())

    def _cones(self, dims) -> list:
        cl = self._clarabel
        if dims.soc or dims.exp or dims.p3d or getattr(dims, "pnd", None):
            raise DesignError("unexpected cone types in the LMI problem")
        cones = []
        if dims.zero:
            cones.append(cl.ZeroConeT(dims.zero))
        if dims.nonneg:
            cones.append(cl.NonnegativeConeT(dims.nonneg))
        cones += [cl.PSDTriangleConeT(k) for k in dims.psd]
        return cones

    def _check_against_cvxpy(self, data: dict) -> None:
        """The hand-applied parameters give cvxpy's own A and b (once, at build)."""
        A, b = self.apply(None)
        ref_A = spa.csc_matrix(data["A"])
        if A.shape != ref_A.shape or abs(A - ref_A).max() > 1e-12 * max(1.0, abs(ref_A).max()) \
                or np.max(np.abs(b - data["b"]), initial=0.0) > 1e-12 * max(
                    1.0, np.max(np.abs(data["b"]), initial=0.0)):
            raise DesignError("the direct Clarabel data disagree with cvxpy's; use backend "
                              "'cvxpy'")

    def fill(self, data: LMIData | None) -> None:
        """The parameter vector from `data` (None: the cvxpy Parameters' current values)."""
        th = self.theta
        if data is None:
            vals = {p.name(): p.value for p, _, _ in self.layout}
        else:
            vals = self.kp.param_values(data)
        for p, col, size in self.layout:
            val = vals[p.name()]
            if size == 1:
                th[col] = float(np.asarray(val).reshape(-1)[0])
            else:
                th[col:col + size] = np.asarray(val, float).reshape(-1, order="F")

    def values(self, data: LMIData | None) -> tuple[np.ndarray, np.ndarray]:
        """(nonzeros of A in CSC order, b) at `data`, as Clarabel wants them: A x + s = b (cvxpy's
        tensor holds -A and b)."""
        self.fill(data)
        flat = self._map @ self.theta
        b = np.zeros(self.m)
        b[self.b_rows] = flat[self.a_nnz:]
        return flat[:self.a_nnz], b

    def apply(self, data: LMIData | None) -> tuple[spa.csc_matrix, np.ndarray]:
        a, b = self.values(data)
        return spa.csc_matrix((a, self.A_indices, self.A_indptr), shape=(self.m, self.n)), b

    def settings(self, opts: dict):
        st = self._clarabel.DefaultSettings()
        st.verbose = False
        for k, v in {**DIRECT_DEFAULTS, **opts}.items():
            try:
                setattr(st, k, v)
            except (AttributeError, TypeError) as exc:
                raise ValueError(f"Clarabel: bad setting '{k}' = {v!r} ({exc})") from None
        return st

    def solve(self, data: LMIData, opts: dict) -> DirectResult:
        """One solve; the solver object of these options is reused (data updated in place).

        The object is keyed by the options *without* the time limit: the limit is what is
        left of the step's budget, a new float every step, and an object per value would be a
        new Clarabel solver (its KKT system: ~0.4 GB on an n = 8, L = 8 state-delay problem)
        built, kept and never used again at every step. The limit is set on the kept object
        through `update(settings=...)` instead; at most MAX_SOLVER_OBJECTS objects are kept.
        Clarabel counts the time that built an object against the limit of every later solve
        with it (measured: a 0.3 s limit returned after 0.297 s of solving, 0.343 s with the
        object's 0.046 s setup), so a kept object gets the limit plus its own build time.
        """
        a, b = self.values(data)
        limit = opts.get(TIME_LIMIT_SETTING)
        base = {k: v for k, v in opts.items() if k != TIME_LIMIT_SETTING}
        try:  # one solver object per option set (hashable values: no repr per step)
            key = tuple(sorted(base.items()))
        except TypeError:
            key = tuple(sorted((k, repr(v)) for k, v in base.items()))
        t0 = time.perf_counter()
        got = self._solvers.get(key)
        setup = 0.0
        if got is not None:
            solver, in_effect, build_s = got
            want = None if limit is None else float(limit) + build_s
            if want == in_effect:
                solver.update(A=a, b=b)
            else:  # these options with this step's limit (or none)
                st = self.settings(base if want is None else {**base, TIME_LIMIT_SETTING: want})
                solver.update(A=a, b=b, settings=st)
                self._solvers[key] = (solver, want, build_s)
        else:
            A = spa.csc_matrix((a, self.A_indices, self.A_indptr), shape=(self.m, self.n))
            st = self.settings(opts)
            t_build = time.perf_counter()
            solver = self._clarabel.DefaultSolver(self.P, self.c, A, b, self.cones, st)
            build_s = time.perf_counter() - t_build
            setup = time.perf_counter() - t0
            if solver.is_data_update_allowed():
                if len(self._solvers) >= MAX_SOLVER_OBJECTS:  # drop the oldest
                    del self._solvers[next(iter(self._solvers))]
                self._solvers[key] = (solver, limit, build_s)
        res = solver.solve()
        spent = time.perf_counter() - t0
        status = CLARABEL_STATUS.get(str(res.status), "solver_error")
        x = np.asarray(res.x, float) if status in ("optimal", "optimal_inaccurate") else None
        return DirectResult(status, x, int(res.iterations), spent, setup,
                            float(res.solve_time), self.gather)


def _direct_solve_method(problem: cp.Problem, *, direct: ClarabelDirect, data: LMIData,
                         solver: str = "CLARABEL", **opts) -> DirectResult:
    """cvxpy solve method "hftpc_clarabel_direct" (cp.Problem.register_solve)."""
    if solver.upper() != "CLARABEL":
        raise ValueError("the direct backend solves with Clarabel only")
    return direct.solve(data, opts)


def _register_direct() -> None:
    if DIRECT_METHOD not in cp.Problem.REGISTERED_SOLVE_METHODS:
        cp.Problem.register_solve(DIRECT_METHOD, _direct_solve_method)


__all__ = ["DIRECT_DEFAULTS", "DIRECT_METHOD", "MAX_SOLVER_OBJECTS", "TIME_LIMIT_SETTING",
           "ClarabelDirect", "DirectProgram", "DirectResult", "solve_direct"]

"""`regress`: the CI regression gate.

A fixed, short benchmark set (the four seed scenarios and the two validation scenarios, both
controllers, a bounded number of steps, a fixed seed) is run and compared with a committed
baseline (results/baseline.json).

* Hard gates on deterministic signals, per (scenario, controller): run status and steps run,
  status counts, certified / uncertified / failed step counts, iteration counts (exactly,
  only for solvers whose counts are deterministic and only when the environment matches the
  baseline's; otherwise a warning), the x and u trajectories and the headline metrics within
  stated tolerances, and agreement between repeats of the same run (determinism).
* A timing gate on ratios measured in the same process, never on absolute seconds from
  another machine: two signals per pair, the whole controller step and the solver call
  inside it (`timing_samples`), each step's fastest of R repeats (noise only adds time)
  divided by the median of a fixed calibration kernel timed in blocks interleaved with the
  controller runs. The statistics live in timing_gate.py: a signal is flagged when the
  median over steps of current/baseline exceeds the pair's own threshold (from the spread of
  the unchanged passes `--update` records) AND a Mann-Whitney U test says the samples differ
  (asv-style); a flagged or starved ("busy") pair is re-measured in a fresh process, and a
  flag counts only when the next judged pass confirms it. Confirmed slowdowns fail the gate
  when asked (`fail_on_timing`, as CI does). BLAS and OpenMP run single-threaded.
* The baseline records a digest of its deterministic part and an update history (kind,
  reason); a timing-only update (accepting an intended slowdown) must keep the digest, and
  the gate checks both. See docs/regress.md.

Import direction: regress -> runner/simulate -> ... (nothing below imports this module).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hftpc_bench.errors import HftpcError, InputError, NoBaselineError, RunFailedError
from hftpc_bench.evaluation.metrics import json_safe, timing_stats
from hftpc_bench.reporting.cells import fmt_value
from hftpc_bench.storage.environment import environment
from hftpc_bench.storage.run_dir import read_json, utc_now, write_atomic
from hftpc_bench.studies.regress import timing_gate as tg

SCHEMA = "hftpc-bench/regress-baseline"
SCHEMA_VERSION = 2
#: versions this one reads (1: step timing only, no digest or update history)
READABLE_VERSIONS = (1, 2)
DEFAULT_BASELINE = Path("results/baseline.json")
CONTROLLERS: tuple[str, ...] = ("hftpc", "qp-mpc")

#: the benchmark set: name -> (file relative to the checkout, default steps). Short runs, but
#: long enough that switched_process and hybrid_arm cross a fault onset after the start.
BENCHMARK_SET: dict[str, tuple[str, int]] = {
    "servo_network": ("scenarios/servo_network.yaml", 60),
    "switched_process": ("scenarios/switched_process.yaml", 70),
    "fuzzy_pendulum": ("scenarios/fuzzy_pendulum.yaml", 30),
    "hybrid_arm": ("scenarios/hybrid_arm.yaml", 90),
    "kothare1996_angular": ("scenarios/validation/kothare1996_angular.yaml", 40),
    "kothare1996_constrained": ("scenarios/validation/kothare1996_constrained.yaml", 60),
}
SEED = 0
DEFAULT_REPEATS = 3
#: wall-clock budget (s) for the extra repeats of one (scenario, controller) pair: a slow
#: pair (fuzzy_pendulum's hftpc) is repeated only as often as fits, so the gate stays short
REPEAT_BUDGET_S = 12.0

#: tolerances of the deterministic gates (stored in the baseline, printed with the results)
TRAJ_RTOL = 1e-6
TRAJ_ATOL = 1e-8
METRIC_RTOL = 1e-6
METRIC_ATOL = 1e-9
HEADLINE_METRICS: tuple[str, ...] = ("iae", "ise", "convergence_time_s",
                                     "convergence_time_faulty_s", "max_violation",
                                     "detection_delay_s")
#: solvers whose iteration counts are reproducible on the same machine and build
DETERMINISTIC_ITERATIONS = frozenset({"clarabel", "daqp", "quadprog"})

#: timing gate defaults
DEFAULT_TIMING_THRESHOLD = tg.DEFAULT_FLOOR  # the floor of every pair's threshold
DEFAULT_ALPHA = tg.DEFAULT_ALPHA
#: passes of the timing gate at most: the first, then fresh-process re-measurements of
#: flagged or busy pairs (a flag must be confirmed by the next judged pass)
DEFAULT_MAX_PASSES = 3
#: unchanged passes recorded by --update, whose spread sets each pair's threshold
DEFAULT_NOISE_PASSES = 5
#: a step sample counts only when the thread had the CPU for this share of the step's wall time
STEP_CPU_SHARE = 0.9
#: a pass whose unpreempted samples (in at least one repeat) cover less than this share of a
#: pair's steps was starved by other processes: "busy", re-measured, not judged
DEFAULT_MIN_CPU_SHARE = 0.8
CALIB_BLOCK = 40  # kernel timings per interleaved calibration block
CALIB_N = 120
CALIB_PY_LOOP = 1500
CALIB_DESCRIPTION = (f"scipy cho_factor/cho_solve + numpy solve of a fixed {CALIB_N}x{CALIB_N} "
                     f"SPD matrix plus a {CALIB_PY_LOOP}-iteration Python loop")
SIG_DIGITS = 12  # trajectories and metrics in the baseline
TIMING_DIGITS = 5


# --------------------------------------------------------------------------- records


@dataclass
class Check:
    """One deterministic comparison of one (scenario, controller) pair."""

    scenario: str
    controller: str
    check: str
    baseline: str
    current: str
    passed: bool
    detail: str = ""
    warn_only: bool = False  # a difference that is reported but never fails the gate


@dataclass
class TimingCheck:
    """One timing comparison: a signal of a controller (or the hftpc/qp-mpc step ratio),
    judged in up to `max_passes` passes; `verdict` is the confirmed (final) one."""

    scenario: str
    subject: str  # a controller name or "hftpc/qp-mpc"
    signal: str  # "step" (the whole controller step) or "solve" (the solver's own time)
    baseline: float | None  # normalized median
    current: float | None  # normalized median, first pass
    change: float | None  # relative change (median of per-step ratios), first pass
    p_value: float | None  # first pass
    verdict: str  # same | slower | faster | busy | unconfirmed | moved | n/a
    threshold: float | None = None  # the smallest change flagged (this pair's noise)
    passes: list[str] = field(default_factory=list)  # per-pass verdicts
    changes: list[float | None] = field(default_factory=list)  # per-pass changes
    note: str = ""


@dataclass
class RegressReport:
    """What the gate checked and found; `exit_code` is the CLI's (0 ok, 1 regression)."""

    baseline_path: Path
    updated: bool
    settings: dict
    checks: list[Check] = field(default_factory=list)
    timing: list[TimingCheck] = field(default_factory=list)
    integrity: list[str] = field(default_factory=list)  # baseline edited outside --update
    warnings: list[str] = field(default_factory=list)
    calibration_ms: float = float("nan")
    baseline_calibration_ms: float | None = None
    current: dict = field(default_factory=dict)  # the run as a baseline document
    elapsed_s: float = 0.0
    passes_run: int = 1

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed and not c.warn_only]

    @property
    def timing_slower(self) -> list[TimingCheck]:
        """Confirmed slowdowns: slower in two judged passes."""
        return [t for t in self.timing if t.verdict == "slower" and t.subject in CONTROLLERS]

    @property
    def timing_unjudged(self) -> list[tuple[str, str]]:
        """(scenario, controller) pairs with a signal busy in every pass, or flagged once
        and never judged again."""
        out = []
        for t in self.timing:
            if t.subject in CONTROLLERS and t.verdict in tg.UNJUDGED:
                if (t.scenario, t.subject) not in out:
                    out.append((t.scenario, t.subject))
        return out

    @property
    def regressed(self) -> bool:
        return (bool(self.failures) or bool(self.integrity)
                or (self.settings.get("fail_on_timing", False) and bool(self.timing_slower)))

    @property
    def exit_code(self) -> int:
        return 1 if self.regressed else 0

    def slower_summary(self) -> str:
        """Which controller is slower on which scenarios, and where (in the solver or not)."""
        by: dict[tuple[str, str], list[str]] = {}
        sigs: dict[tuple[str, str], set[str]] = {}
        for t in self.timing_slower:
            sigs.setdefault((t.scenario, t.subject), set()).add(t.signal)
        solve = {(t.scenario, t.subject): t.verdict for t in self.timing if t.signal == "solve"}
        for (name, ctrl), ss in sigs.items():
            if "solve" in ss:
                where = "in the solver call"
            elif solve.get((name, ctrl)) in ("same", "faster"):
                where = "outside the solver call"
            else:  # the solver's own time was not judged (busy, n/a): no attribution
                where = "whole step; the solver call not judged"
            by.setdefault((ctrl, where), []).append(name)
        return "; ".join(f"{ctrl} on {', '.join(names)} ({where})"
                         for (ctrl, where), names in by.items())

    def verdict_line(self) -> str:
        if self.updated:
            return f"baseline written to {self.baseline_path}"
        if self.integrity:
            det = f"baseline integrity: {len(self.integrity)} problem(s); "
        else:
            det = ""
        det += (f"deterministic: {len(self.failures)} regression(s) in {len(self.checks)} checks"
                if self.failures else f"deterministic: ok ({len(self.checks)} checks)")
        slow = self.timing_slower
        unj = self.timing_unjudged
        unj_txt = (f"; {len(unj)} pair(s) not judged (busy machine in every pass, or flagged "
                   f"once and not re-judged): "
                   + ", ".join(f"{c} on {n}" for n, c in unj)) if unj else ""
        passes = f" [{self.passes_run} pass(es)]"
        if not slow:
            tim = "timing: ok (no confirmed slowdown)" + unj_txt + passes
        else:
            tail = ("failing: --fail-on-timing" if self.settings.get("fail_on_timing")
                    else "not failing: pass --fail-on-timing")
            npairs = len({(t.scenario, t.subject) for t in slow})
            tim = (f"timing: {npairs} pair(s) confirmed slower ({tail}): "
                   f"{self.slower_summary()}"
                   + unj_txt + passes)
        return f"{det}; {tim}"

    def render(self, verbose: bool = False) -> str:
        """The plain-text tables CI logs show (`verbose`: with the gates' full definitions)."""
        return render_report(self, verbose=verbose)


# --------------------------------------------------------------------------- calibration


class Calibration:
    """A fixed dense-linear-algebra + interpreter workload whose cost tracks machine speed.

    Timed in blocks between controller runs, so the normalizer sees the same machine state
    (frequency scaling, noisy neighbours) as the controllers it normalizes.
    """

    def __init__(self) -> None:
        import scipy.linalg as sla

        self._sla = sla
        rng = np.random.default_rng(20240601)
        M = rng.standard_normal((CALIB_N, CALIB_N))
        self.A = M @ M.T + CALIB_N * np.eye(CALIB_N)
        self.b = rng.standard_normal(CALIB_N)
        self.samples_ms: list[float] = []
        self.block_medians_ms: list[float] = []
        self.cpu_s = 0.0
        self.wall_s = 0.0
        self._kernel()  # first call pays for imports and allocations

    def _kernel(self) -> float:
        c = self._sla.cho_factor(self.A, check_finite=False)
        x = self._sla.cho_solve(c, self.b, check_finite=False)
        y = np.linalg.solve(self.A, self.b)
        s = 0.0
        for i in range(CALIB_PY_LOOP):
            s += i * 0.5
        return float(x[0] + y[0]) + s

    def block(self, n: int = CALIB_BLOCK) -> None:
        out = []
        c0, w0 = time.thread_time(), time.perf_counter()
        for _ in range(n):
            t0 = time.perf_counter()
            self._kernel()
            out.append((time.perf_counter() - t0) * 1e3)
        self.cpu_s += time.thread_time() - c0
        self.wall_s += time.perf_counter() - w0
        self.samples_ms.extend(out)
        self.block_medians_ms.append(float(np.median(out)))

    @property
    def cpu_share(self) -> float:
        """CPU time / wall time of this pure-CPU kernel: < 1 when neighbours took the CPU."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def median_ms(self) -> float:
        return float(np.median(self.samples_ms)) if self.samples_ms else float("nan")


# --------------------------------------------------------------------------- running


@contextmanager
def single_threaded_blas() -> Iterator[str]:
    """One BLAS thread while the gate runs, as asv does for micro-benchmarks: a 2-core CI
    runner with busy neighbours makes spinning BLAS threads dominate small-matrix timings, and
    a fixed thread count keeps floating-point reductions the same on every machine."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl ships with scipy's stack
        yield "unchanged (threadpoolctl not installed)"
        return
    with threadpool_limits(limits=1):  # BLAS and OpenMP (libgomp spins otherwise)
        yield "1"


def _checkout_root() -> Path:
    """The checkout holding scenarios/: the package's parent, else the working directory."""
    for root in (Path(__file__).resolve().parents[3], Path.cwd()):
        if (root / "scenarios").is_dir():
            return root
    return Path.cwd()


def _round(v: float, digits: int) -> float | None:
    f = float(v)
    if not math.isfinite(f):
        return None
    return float(f"{f:.{digits}g}")


def _rounded_list(a: np.ndarray, digits: int) -> list[float | None]:
    return [_round(v, digits) for v in np.asarray(a, float).ravel()]


def _channels(cols: Mapping[str, np.ndarray], prefix: str, n: int) -> dict[str, np.ndarray]:
    out = {}
    i = 0
    while f"{prefix}_{i}" in cols:
        out[f"{prefix}_{i}"] = np.asarray(cols[f"{prefix}_{i}"][:n], float)
        i += 1
    return out


def _solver_of(sc: Any, controller: str) -> str:
    if controller == "qp-mpc":
        return str(sc.qp_mpc.qp_solver)
    return str(sc.hftpc.sdp_solver)


def _record(sc: Any, run: Any, steps: int) -> dict:
    """The deterministic signals and timing samples of one closed loop."""
    from hftpc_bench.studies.run import scenario_meta, summarize_run

    n = int(run.steps_run)
    cols = run.columns
    status = [str(s) for s in cols["status"][:n]]
    uniq, counts = np.unique(np.array(status, dtype=object).astype(str), return_counts=True)
    status_counts = {str(k): int(v) for k, v in zip(uniq.tolist(), counts.tolist(), strict=True)}
    cert = np.asarray(cols["certified"][:n], float)
    summary = summarize_run(sc, run, scenario_meta(sc, list(CONTROLLERS)), steps)
    metrics = summary.get("metrics") or {}
    return {
        "run_status": str(run.status),
        "steps_run": n,
        "message": run.message,
        "status_counts": status_counts,
        "certified_steps": int(np.count_nonzero(cert == 1.0)),
        "uncertified_steps": int(np.count_nonzero(cert == 0.0)),
        "failed_steps": int(np.count_nonzero(np.asarray(cols["failed"][:n], bool))),
        "solver": _solver_of(sc, run.controller),
        "iterations": [int(v) for v in np.asarray(cols["iterations"][:n]).tolist()],
        "metrics": {k: metrics.get(k) for k in HEADLINE_METRICS},
        "x": _channels(cols, "x", n),
        "u": _channels(cols, "u", n),
        "samples": _clean_samples(cols, n),
        "raw_samples": timing_samples(cols, n),
        "status_seq": status,
    }


def unpreempted(cols: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    """Per sample of `timing_samples` (steps 1..n-1): whether the step had the CPU for at
    least STEP_CPU_SHARE of its wall time. A preempted step measures the neighbours, so its
    time is not a sample; the other repeats usually hold a clean one."""
    wall = np.asarray(cols["step_ms"][1:n], float)
    cpu = np.asarray(cols["step_cpu_ms"][1:n], float) if "step_cpu_ms" in cols else wall
    with np.errstate(invalid="ignore"):
        return np.isfinite(wall) & (cpu >= STEP_CPU_SHARE * wall)


def timing_samples(cols: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """The per-step times (ms) the timing gate compares, per signal (timing_gate.SIGNALS):
    the whole controller step (this thread's CPU time in it, which preemption by other
    processes does not inflate) and the solver's own time inside it (wall time, as the
    controllers report it); steps 1..n-1 (row 0 is the warm-up row). NaN where a step has no
    such time (no solve: NaN solve_ms)."""
    step = cols["step_cpu_ms"] if "step_cpu_ms" in cols else cols["step_ms"]
    solve = np.asarray(cols["solve_ms"][1:n], float)
    # the solver steps (metrics.solver_steps: a finite solve_ms), the step set of every
    # headline time: a step that skipped its solve (at_target) is not a sample of either
    return {"step": np.where(np.isfinite(solve), np.asarray(step[1:n], float), np.nan),
            "solve": solve}


#: signals measured in wall time: a preempted step's value measures the neighbours
WALL_SIGNALS = frozenset({"solve"})


def _clean_samples(cols: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """`timing_samples` with the wall-time signals of preempted steps dropped (NaN)."""
    ok = unpreempted(cols, n)
    return {sig: np.where(ok, v, np.nan) if sig in WALL_SIGNALS else v
            for sig, v in timing_samples(cols, n).items()}


def _same_signals(a: dict, b: dict) -> list[str]:
    """What differs bit-for-bit between two repeats of the same closed loop."""
    diffs = []
    for key in ("run_status", "steps_run", "status_seq", "iterations"):
        if a[key] != b[key]:
            diffs.append(key)
    for group in ("x", "u"):
        if a[group].keys() != b[group].keys() or any(
                not np.array_equal(a[group][c], b[group][c], equal_nan=True) for c in a[group]):
            diffs.append(group)
    return diffs


def per_step_min(per_repeat: np.ndarray) -> np.ndarray:
    """Each step's fastest repeat: noise (preemption, neighbours) only ever adds time."""
    a = np.where(np.isfinite(per_repeat), per_repeat, np.inf)
    m = a.min(axis=0) if a.size else np.zeros(0)
    return np.where(np.isfinite(m), m, np.nan)


def _run_set(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int,
             progress: Callable[[str], None] | None,
             pairs: Sequence[tuple[str, str]] | None = None
             ) -> tuple[dict, Calibration, list[str]]:
    """Run every (scenario, controller) `repeats` times, calibration blocks in between
    (only `pairs`, if given: a confirmation pass re-measures the flagged ones)."""
    from hftpc_bench.controllers import controller_names
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.spec.scenario import load_scenario

    controller_names()  # import every controller (cvxpy, solvers) before anything is timed
    root = _checkout_root()
    calib = Calibration()
    scen: dict[str, Any] = {}
    for name in names:
        path = root / BENCHMARK_SET[name][0]
        sc = load_scenario(path)
        scen[name] = replace(sc, steps=int(steps[name]), seed=int(seed))
    wanted = {(n, c) for n in names for c in CONTROLLERS} if pairs is None else set(pairs)
    ctrls_of = {n: [c for c in CONTROLLERS if (n, c) in wanted] for n in names}
    records: dict[str, dict[str, list[dict]]] = {n: {c: [] for c in ctrls_of[n]} for n in names}
    planned = {(n, c): repeats for n in names for c in CONTROLLERS}
    calib.block()
    for r in range(repeats):
        for name in names:
            sc = scen[name]
            for ctrl in ctrls_of[name]:
                if r >= planned[(name, ctrl)]:
                    continue
                calib.block()
                local_ms = calib.block_medians_ms[-1]
                c0, t0 = time.thread_time(), time.perf_counter()
                try:
                    run = simulate_controller(sc, ctrl, steps=sc.steps, seed=sc.seed)
                    rec = _record(sc, run, sc.steps)
                except HftpcError as exc:
                    raise RunFailedError(f"regress: {name} / {ctrl} could not run: {exc}") from exc
                except Exception as exc:  # a bug in a controller: the run itself failed
                    raise RunFailedError(f"regress: {name} / {ctrl} crashed: "
                                         f"{type(exc).__name__}: {exc}") from exc
                wall = time.perf_counter() - t0
                rec["cpu_share"] = (time.thread_time() - c0) / wall if wall > 0 else 1.0
                rec["calib_local_ms"] = local_ms
                records[name][ctrl].append(rec)
                if r == 0:  # slow pairs get only the extra repeats that fit the budget
                    extra = int(REPEAT_BUDGET_S // wall) if wall > 0 else repeats
                    planned[(name, ctrl)] = 1 + min(repeats - 1, extra)
                if progress is not None:
                    progress(f"regress: {name} / {ctrl} repeat {r + 1}/"
                             f"{planned[(name, ctrl)]}: "
                             f"{rec['steps_run']} steps, {rec['run_status']}, "
                             f"{wall:.1f} s, CPU share {rec['cpu_share']:.2f}")
    calib.block()
    nondet: list[str] = []
    bad_pairs: set[tuple[str, str]] = set()
    for name in names:
        for ctrl in ctrls_of[name]:
            first = records[name][ctrl][0]
            for other in records[name][ctrl][1:]:
                d = _same_signals(first, other)
                if d:
                    nondet.append(f"{name} / {ctrl}: repeats differ in {', '.join(d)}")
                    bad_pairs.add((name, ctrl))
                    break
    doc = {}
    for name in names:
        sc = scen[name]
        ctrl_docs = {}
        for ctrl in ctrls_of[name]:
            recs = records[name][ctrl]
            first = recs[0]
            ctrl_docs[ctrl] = {**first, "samples_repeats": _per_repeat(recs, "samples"),
                               "raw_repeats": _per_repeat(recs, "raw_samples"),
                               "calib_local_ms": [rc["calib_local_ms"] for rc in recs],
                               "cpu_share": max(rc["cpu_share"] for rc in recs),
                               "repeats_agree": None if len(recs) < 2
                               else (name, ctrl) not in bad_pairs}
        doc[name] = {"file": BENCHMARK_SET[name][0], "content_hash": sc.content_hash,
                     "steps": int(sc.steps), "seed": int(sc.seed), "Ts": float(sc.Ts),
                     "controllers": ctrl_docs}
    return doc, calib, nondet


def _per_repeat(recs: Sequence[dict], key: str) -> dict[str, np.ndarray]:
    """(repeats, steps) arrays per signal from the records' `key` samples."""
    out = {}
    for sig in recs[0][key]:
        width = max(rc[key][sig].size for rc in recs)
        out[sig] = np.full((len(recs), width), np.nan)
        for i, rc in enumerate(recs):
            out[sig][i, :rc[key][sig].size] = rc[key][sig]
    return out


def _pass_timing(runs: Mapping, calib_ms: float) -> dict[tuple[str, str], dict]:
    """One pass's timing per pair: each step's fastest usable repeat / the calibration
    median. `coverage`, per signal: the share of the steps having that time at all that
    have a usable (unpreempted) sample; `cpu_share`, its minimum (low: a busy machine)."""
    out = {}
    for name, sd in runs.items():
        for ctrl, rec in sd["controllers"].items():
            ms = {sig: per_step_min(a) for sig, a in rec["samples_repeats"].items()}
            cov = {}
            for sig, a in rec["raw_repeats"].items():
                have = int(np.count_nonzero(np.isfinite(a).any(axis=0)))
                cov[sig] = (np.count_nonzero(np.isfinite(ms[sig])) / have) if have else 1.0
            out[(name, ctrl)] = {
                "samples": {sig: v / calib_ms for sig, v in ms.items()}, "ms": ms,
                "coverage": cov, "cpu_share": float(min(cov.values())),
                "loop_cpu_share": float(rec["cpu_share"]), "calibration_ms": calib_ms}
    return out


def _measure_pass(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int,
                  pairs: Sequence[tuple[str, str]] | None) -> dict | str:
    """The body of a fresh-process pass: timing of `pairs` only (or an error text)."""
    try:
        with single_threaded_blas():
            runs, calib, _ = _run_set(names, steps, seed, repeats, None, pairs)
    except HftpcError as exc:
        return str(exc)
    return _pass_timing(runs, calib.median_ms)


def pass_entry(args_json: str, out_path: str) -> None:
    """Entry point of the child process of `fresh_pass` (arguments as JSON, result pickled)."""
    import pickle

    a = json.loads(args_json)
    pairs = None if a["pairs"] is None else [tuple(p) for p in a["pairs"]]
    out = _measure_pass(a["names"], a["steps"], a["seed"], a["repeats"], pairs)
    Path(out_path).write_bytes(pickle.dumps(out))


def fresh_pass(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int,
               pairs: Sequence[tuple[str, str]] | None = None) -> dict:
    """One timing pass in a new interpreter (no state, caches or heap layout carried over
    from the pass that flagged), calibration interleaved as in the first."""
    import pickle
    import subprocess
    import tempfile

    args = json.dumps({"names": list(names), "steps": dict(steps), "seed": int(seed),
                       "repeats": int(repeats),
                       "pairs": None if pairs is None else [list(p) for p in pairs]})
    code = ("import sys; from hftpc_bench.studies.regress.gate import pass_entry; "
            "pass_entry(*sys.argv[1:3])")
    with tempfile.TemporaryDirectory(prefix="hftpc-regress-") as tmp:
        out = Path(tmp) / "pass.pickle"
        proc = subprocess.run([sys.executable, "-c", code, args, str(out)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stderr or "").strip().splitlines()[-3:]
            raise RunFailedError(f"regress: a fresh-process timing pass exited with "
                                 f"{proc.returncode}: {' | '.join(tail)}")
        res = pickle.loads(out.read_bytes())  # written just now by our own child
    if isinstance(res, str):
        raise RunFailedError(f"regress: a timing pass could not run: {res}")
    return res


# --------------------------------------------------------------------------- the baseline


def _signal_doc(passes: Sequence[dict], key: tuple[str, str], sig: str, floor: float) -> dict:
    """One signal of one pair in the baseline: the pooled samples of the unchanged passes,
    their leave-one-out changes and the threshold those imply."""
    per_pass = [p[key]["samples"][sig] for p in passes]
    norm = tg.pooled(per_pass)
    fin = norm[np.isfinite(norm)]
    changes = tg.pass_changes(per_pass)
    return {"ms": json_safe(timing_stats(tg.pooled([p[key]["ms"][sig] for p in passes]))),
            "coverage": _round(min(_coverage(p[key])[sig] for p in passes), 3),
            "normalized_median": _round(float(np.median(fin)), TIMING_DIGITS)
            if fin.size else None,
            "normalized_samples": _rounded_list(norm, TIMING_DIGITS),
            "n_samples": int(fin.size),
            "pass_changes": [_round(c, 4) for c in changes],
            "threshold": _round(tg.noise_threshold(changes, floor), 4) if changes else None}


def _baseline_document(runs: dict, calib: Calibration, settings: dict,
                       passes: Sequence[dict]) -> dict:
    """The compact JSON form of a run: rounded trajectories, per-step timings pooled over
    the unchanged timing `passes` (the first is `runs` itself)."""
    cal = calib.median_ms
    floor = float(settings["timing"]["threshold"])
    scenarios = {}
    for name, s in runs.items():
        ctrls = {}
        for ctrl, rec in s["controllers"].items():
            best = tg.pooled([p[(name, ctrl)]["ms"]["step"] for p in passes])
            sigs = {sig: _signal_doc(passes, (name, ctrl), sig, floor)
                    for sig in rec["samples_repeats"]}
            ctrls[ctrl] = {
                "run_status": rec["run_status"],
                "steps_run": rec["steps_run"],
                "status_counts": rec["status_counts"],
                "certified_steps": rec["certified_steps"],
                "uncertified_steps": rec["uncertified_steps"],
                "failed_steps": rec["failed_steps"],
                "solver": rec["solver"],
                "iterations": rec["iterations"],
                "metrics": {k: (None if v is None else _round(v, SIG_DIGITS))
                            for k, v in rec["metrics"].items()},
                "trajectory": {c: _rounded_list(v, SIG_DIGITS)
                               for g in ("x", "u") for c, v in rec[g].items()},
                "timing": {
                    "step_ms": json_safe(timing_stats(best)),
                    "repeats": int(rec["samples_repeats"]["step"].shape[0]),
                    "cpu_share": _round(min(p[(name, ctrl)]["cpu_share"] for p in passes), 3),
                    "loop_cpu_share": _round(min(p[(name, ctrl)].get(
                        "loop_cpu_share", p[(name, ctrl)]["cpu_share"]) for p in passes), 3),
                    "passes": len(passes),
                    **sigs,
                },
            }
        scenarios[name] = {k: s[k] for k in ("file", "content_hash", "steps", "seed", "Ts")}
        scenarios[name]["controllers"] = ctrls
    return json_safe({
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "created": utc_now(),
        "manifest": {"environment": environment(), "command_line": list(sys.argv),
                     "settings": settings},
        "calibration": {"description": CALIB_DESCRIPTION, "median_ms": _round(cal, 6),
                        "cpu_share": _round(calib.cpu_share, 3),
                        "n": len(calib.samples_ms),
                        "block_medians_ms": [_round(v, 4) for v in calib.block_medians_ms]},
        "scenarios": scenarios,
    })


def _dumps(obj: Any, indent: int = 0) -> str:
    """JSON with nesting indented but every list of numbers on one line (small, diffable)."""
    pad, inner = " " * indent, " " * (indent + 2)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {_dumps(v, indent + 2)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list)) for v in obj):
        return "[\n" + ",\n".join(inner + _dumps(v, indent + 2) for v in obj) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def deterministic_part(doc: Mapping) -> dict:
    """Everything of a baseline but its timings: what a timing-only update must keep."""
    out = {}
    for name, sd in (doc.get("scenarios") or {}).items():
        out[name] = {k: v for k, v in sd.items() if k != "controllers"}
        out[name]["controllers"] = {c: {k: v for k, v in e.items() if k != "timing"}
                                    for c, e in (sd.get("controllers") or {}).items()}
    return out


def deterministic_digest(doc: Mapping) -> str:
    """sha256 of the deterministic part, canonical JSON (sorted keys)."""
    import hashlib

    text = json.dumps(deterministic_part(doc), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def integrity_problems(doc: Mapping) -> list[str]:
    """Whether the deterministic part is the one the last update recorded, and whether no
    timing-only update changed it (each such update keeps its predecessor's digest)."""
    man = doc.get("manifest") or {}
    recorded = man.get("deterministic_sha256")
    if recorded is None:
        return []  # a version-1 baseline: nothing recorded to check against
    out = []
    now = deterministic_digest(doc)
    if now != recorded:
        out.append(f"the deterministic part differs from the one recorded by the last update "
                   f"(sha256 {now[:12]} != {str(recorded)[:12]}): edited outside `regress "
                   f"--update`; re-record it with --update")
    history = man.get("history") or []
    for prev, h in zip(history, history[1:], strict=False):
        if h.get("kind") == "timing" and h.get("deterministic_sha256") != prev.get(
                "deterministic_sha256"):
            out.append(f"the timing-only update of {h.get('created')} "
                       f"({h.get('reason')!r}) changed the deterministic part")
    if history and history[-1].get("deterministic_sha256") != recorded:
        out.append("the update history's last digest is not the baseline's")
    return out


def write_baseline(path: Path | str, doc: dict) -> Path:
    """Atomically; world-readable like any checked-in file (mkstemp creates 0600)."""
    out = write_atomic(path, _dumps(doc) + "\n")
    out.chmod(0o644)
    return out


def load_baseline(path: Path | str) -> dict:
    """The baseline, or NoBaselineError (exit 2) saying what is wrong with it."""
    path = Path(path)
    if not path.exists():
        raise NoBaselineError("no baseline; record one with `hftpc-bench regress --update`",
                              file=str(path))
    try:
        doc = read_json(path)
    except InputError as exc:
        raise NoBaselineError(exc.detail, file=str(path), line=exc.line) from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise NoBaselineError(f"not a regress baseline (expected schema '{SCHEMA}')",
                              file=str(path))
    if doc.get("schema_version") not in READABLE_VERSIONS:
        raise NoBaselineError(f"baseline schema version {doc.get('schema_version')!r}, this "
                              f"version reads {SCHEMA_VERSION}; re-record it with --update",
                              file=str(path), key="schema_version")
    scen = doc.get("scenarios")
    if not isinstance(scen, dict) or not scen:
        raise NoBaselineError("the baseline holds no scenarios", file=str(path), key="scenarios")
    for name, s in scen.items():
        ok = (isinstance(s, dict) and _count(s.get("steps"))
              and isinstance(s.get("controllers"), dict)
              and all(isinstance(s["controllers"].get(c), dict) for c in CONTROLLERS))
        if not ok:
            raise NoBaselineError("malformed entry (needs steps >= 1 and both controllers)",
                                  file=str(path), key=f"scenarios.{name}")
        for c in CONTROLLERS:
            e = s["controllers"][c]
            missing = [k for k in ("run_status", "steps_run", "status_counts", "trajectory",
                                   "metrics", "iterations", "timing") if k not in e]
            if missing:
                raise NoBaselineError(f"missing {', '.join(missing)}", file=str(path),
                                      key=f"scenarios.{name}.controllers.{c}")
            for key, kind in _ENTRY_TYPES.items():  # the comparison reads them as these
                if not isinstance(e[key], kind) or isinstance(e[key], bool):
                    raise NoBaselineError(f"must be a {_ENTRY_WORDS[key]} (got "
                                          f"{type(e[key]).__name__})", file=str(path),
                                          key=f"scenarios.{name}.controllers.{c}.{key}")
            if not all(isinstance(v, list) for v in e["trajectory"].values()):
                raise NoBaselineError("every trajectory signal must be a list", file=str(path),
                                      key=f"scenarios.{name}.controllers.{c}.trajectory")
    return doc


_ENTRY_TYPES = {"run_status": str, "steps_run": int, "status_counts": dict, "trajectory": dict,
                "metrics": dict, "iterations": list, "timing": dict}
_ENTRY_WORDS = {"run_status": "string", "steps_run": "integer", "status_counts": "mapping",
                "trajectory": "mapping", "metrics": "mapping", "iterations": "list",
                "timing": "mapping"}


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def writable_target(path: Path) -> None:
    """--update writes `path` at the end of a long run: refuse up front (exit 2) what cannot
    be written, rather than fail after the run."""
    if path.is_dir():
        raise NoBaselineError("is a directory; name the baseline file", file=str(path))
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise NoBaselineError(f"the directory {parent} does not exist", file=str(path))
    import tempfile

    try:  # a real probe: os.access says yes to root on a read-only mount
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise NoBaselineError(f"cannot be written ({exc.strerror or exc})", file=str(path)) \
            from None


# --------------------------------------------------------------------------- comparing


def _fmt(v: Any) -> str:
    return fmt_value(v, 6)


def _fmt_threshold(sig: Mapping | None) -> str:
    thr = None if sig is None else sig.get("threshold")
    return "—" if thr is None else f"+{float(thr):.0%}"


def _fmt_counts(d: Mapping[str, int]) -> str:
    return ", ".join(f"{k}={v}" for k, v in sorted(d.items())) or "none"


def _env_key(env: Mapping) -> dict:
    """What must match for iteration counts to be compared exactly."""
    return {"versions": env.get("versions"), "python": env.get("python"),
            "cpu_model": env.get("cpu_model"), "platform": env.get("platform")}


def _env_diff(a: Mapping, b: Mapping) -> list[str]:
    ka, kb = _env_key(a), _env_key(b)
    out = []
    va, vb = ka.pop("versions") or {}, kb.pop("versions") or {}
    for pkg in sorted(set(va) | set(vb)):
        if va.get(pkg) != vb.get(pkg):
            out.append(f"{pkg} {va.get(pkg)} -> {vb.get(pkg)}")
    for k in ka:
        if ka[k] != kb[k]:
            out.append(f"{k} {ka[k]!r} -> {kb[k]!r}")
    return out


def _traj_check(name: str, ctrl: str, group: str, base: Mapping[str, list],
                cur: Mapping[str, np.ndarray]) -> Check:
    """max_k |a_k - b_k|_inf <= atol + rtol * max_k |b_k|_inf over the group's channels."""
    chans = sorted(c for c in base if c.startswith(group + "_"))
    if sorted(c for c in cur) != chans:
        return Check(name, ctrl, f"{group} trajectory", f"channels {chans}",
                     f"channels {sorted(cur)}", False, "different channels")
    if not chans:
        return Check(name, ctrl, f"{group} trajectory", "none", "none", True)
    b = np.array([[np.nan if v is None else v for v in base[c]] for c in chans], float)
    a = np.array([cur[c] for c in chans], float)
    if a.shape != b.shape:
        return Check(name, ctrl, f"{group} trajectory", f"{b.shape[1]} steps",
                     f"{a.shape[1]} steps", False, "different lengths")
    nan_a, nan_b = ~np.isfinite(a), ~np.isfinite(b)
    if np.any(nan_a != nan_b):
        return Check(name, ctrl, f"{group} trajectory", "finite pattern", "changed", False,
                     "non-finite values differ")
    fin = ~nan_b
    scale = float(np.max(np.abs(b[fin]))) if fin.any() else 0.0
    dev = float(np.max(np.abs(a[fin] - b[fin]))) if fin.any() else 0.0
    tol = TRAJ_ATOL + TRAJ_RTOL * scale
    ok = dev <= tol
    k = int(np.argmax(np.max(np.where(fin, np.abs(a - b), 0.0), axis=0))) if not ok else -1
    rel = dev / scale if scale > 0 else dev
    detail = "" if ok else f"worst at step {k}: max |d{group}| = {dev:.3g} (rel {rel:.3g})"
    return Check(name, ctrl, f"{group} trajectory", f"scale {scale:.4g}",
                 f"max dev {dev:.3g} (tol {tol:.3g})", ok, detail)


def _metric_close(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(float(a) - float(b)) <= METRIC_ATOL + METRIC_RTOL * abs(float(b))


def _compare_pair(name: str, ctrl: str, base: dict, cur: dict, env_same: bool,
                  env_note: str) -> list[Check]:
    same_run = (base["run_status"] == cur["run_status"]
                and base["steps_run"] == cur["steps_run"])
    checks = [Check(name, ctrl, "run status", f"{base['run_status']} ({base['steps_run']} steps)",
                    f"{cur['run_status']} ({cur['steps_run']} steps)", same_run,
                    "" if same_run else cur.get("message", "")),
              Check(name, ctrl, "status counts", _fmt_counts(base["status_counts"]),
                    _fmt_counts(cur["status_counts"]),
                    dict(base["status_counts"]) == dict(cur["status_counts"]))]
    for key in ("certified_steps", "uncertified_steps", "failed_steps"):
        checks.append(Check(name, ctrl, key.replace("_", " "), _fmt(base.get(key)),
                            _fmt(cur[key]), base.get(key) == cur[key]))
    solver = cur["solver"]
    same_iters = list(base["iterations"]) == list(cur["iterations"])
    unreported = all(v == -1 for v in base["iterations"]) and all(v == -1
                                                                 for v in cur["iterations"])
    if unreported:  # e.g. daqp through qpsolvers passes no count on
        checks.append(Check(name, ctrl, "iterations", "not reported", "not reported", True,
                            f"{solver}: the backend reports no iteration counts"))
    elif solver not in DETERMINISTIC_ITERATIONS:
        note = f"{solver}: iteration counts not gated (not deterministic)"
        checks.append(Check(name, ctrl, "iterations", f"sum {sum(base['iterations'])}",
                            f"sum {sum(cur['iterations'])}", same_iters, note, warn_only=True))
    else:
        checks.append(Check(name, ctrl, "iterations", f"sum {sum(base['iterations'])}",
                            f"sum {sum(cur['iterations'])}", same_iters,
                            "" if env_same or same_iters else f"not gated: {env_note}",
                            warn_only=not env_same))
    traj = base["trajectory"]
    checks.append(_traj_check(name, ctrl, "x", {c: v for c, v in traj.items()
                                                if c.startswith("x_")}, cur["x"]))
    checks.append(_traj_check(name, ctrl, "u", {c: v for c, v in traj.items()
                                                if c.startswith("u_")}, cur["u"]))
    for m in HEADLINE_METRICS:
        b, a = base["metrics"].get(m), cur["metrics"].get(m)
        ok = _metric_close(a, b)
        detail = ""
        if not ok and a is not None and b is not None:
            detail = f"change {float(a) - float(b):+.3g}"
        checks.append(Check(name, ctrl, m, _fmt(b), _fmt(a), ok, detail))
    agree = cur["repeats_agree"]
    checks.append(Check(name, ctrl, "repeats agree", "yes",
                        "n/a (1 repeat)" if agree is None else ("yes" if agree else "no"),
                        agree is not False,
                        "" if agree is not False else "the closed loop is not deterministic"))
    return checks


def base_signal(timing: Mapping, sig: str) -> dict | None:
    """A signal's baseline record; a version-1 baseline holds the step signal only, at the
    top of `timing` (no threshold of its own: the floor applies)."""
    if isinstance(timing.get(sig), dict):
        return timing[sig]
    if sig == "step" and "normalized_samples" in timing:
        return {"normalized_samples": timing["normalized_samples"], "threshold": None}
    return None


def _as_array(values: Sequence | None) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values or []], float)


def _coverage(pass_pair: Mapping) -> dict[str, float]:
    """Per signal, the share of steps with a usable sample in one pass."""
    cov = pass_pair.get("coverage") or {}
    return {sig: float(cov.get(sig, pass_pair["cpu_share"])) for sig in tg.SIGNALS}


def judge_pass(base_sd: Mapping, pass_t: Mapping[tuple[str, str], dict], name: str,
               floor: float, alpha: float, min_share: float,
               judged: dict[tuple[str, str, str], list[tg.Judgement]]) -> None:
    """Judge every signal of `name`'s pairs measured in one pass; append to `judged`."""
    for ctrl in CONTROLLERS:
        if (name, ctrl) not in pass_t:
            continue
        cur = pass_t[(name, ctrl)]
        bt = base_sd["controllers"][ctrl].get("timing") or {}
        for sig in tg.SIGNALS:
            starved = _coverage(cur)[sig] < min_share
            bsig = base_signal(bt, sig)
            if bsig is None or sig not in cur["samples"]:
                j = tg.Judgement("n/a", None, None)
            else:
                thr = max(floor, float(bsig.get("threshold") or 0.0))
                j = tg.judge(_as_array(bsig.get("normalized_samples")), cur["samples"][sig],
                             thr, alpha, starved=starved)
            judged.setdefault((name, ctrl, sig), []).append(j)


def timing_rows(name: str, base_sd: Mapping, judged: Mapping[tuple[str, str, str], list],
                first: Mapping[tuple[str, str], dict], shares: Mapping[tuple[str, str], list],
                floor: float, alpha: float, min_share: float) -> list[TimingCheck]:
    """The report rows of one scenario: each (controller, signal) with its confirmed verdict,
    and the hftpc/qp-mpc step ratio of the first pass (reported, never failing)."""
    out = []
    medians: dict[str, tuple[float, float]] = {}
    for ctrl in CONTROLLERS:
        bt = base_sd["controllers"][ctrl].get("timing") or {}
        for sig in tg.SIGNALS:
            js = judged.get((name, ctrl, sig), [])
            bsig = base_signal(bt, sig)
            if not js or bsig is None:
                out.append(TimingCheck(name, ctrl, sig, None, None, None, None, "n/a"))
                continue
            bs = _as_array(bsig.get("normalized_samples"))
            cs = first[(name, ctrl)]["samples"][sig]
            bf, cf = bs[np.isfinite(bs)], cs[np.isfinite(cs)]
            bm = float(np.median(bf)) if bf.size else None
            cm = float(np.median(cf)) if cf.size else None
            if sig == "step" and bm is not None and cm is not None:
                medians[ctrl] = (bm, cm)
            verdicts = [j.verdict for j in js]
            final = tg.confirm(verdicts)
            notes = []
            if verdicts[0] == "slower" and final == "same":
                notes.append("flagged once, not confirmed")
            low = [f"{c[sig]:.0%}" for c in shares[(name, ctrl)] if c[sig] < min_share]
            if low:
                notes.append(f"busy pass(es): {', '.join(low)} of steps unpreempted")
            share_b = bsig.get("coverage", bt.get("cpu_share") if sig == "step" else None)
            if share_b is not None and float(share_b) < min_share:
                notes.append(f"baseline recorded busy ({float(share_b):.0%} of steps "
                             "unpreempted)")
            thr = max(floor, float(bsig.get("threshold") or 0.0))
            out.append(TimingCheck(name, ctrl, sig, bm, cm, js[0].change, js[0].p_value, final,
                                   thr, verdicts, [j.change for j in js], "; ".join(notes)))
    if len(medians) == 2 and all(b > 0 and c > 0 for b, c in medians.values()):
        rb = medians["hftpc"][0] / medians["qp-mpc"][0]
        rc = medians["hftpc"][1] / medians["qp-mpc"][1]
        rows = {t.subject: t for t in out if t.signal == "step"}
        if any(rows[c].passes[0] == "busy" for c in CONTROLLERS):
            out.append(TimingCheck(name, "hftpc/qp-mpc", "step", rb, rc, None, None, "busy",
                                   note="a controller's timing was not judged"))
        else:
            ch = [rows[c].change for c in CONTROLLERS]
            change = None if None in ch else (1.0 + ch[0]) / (1.0 + ch[1]) - 1.0
            ps = [rows[c].p_value for c in CONTROLLERS if rows[c].p_value is not None]
            p = min(ps) if ps else None
            moved = (change is not None and abs(change) > floor and p is not None
                     and p < alpha)
            out.append(TimingCheck(name, "hftpc/qp-mpc", "step", rb, rc, change, p,
                                   "moved" if moved else "same", floor))
    return out


# --------------------------------------------------------------------------- output


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return out


def render_report(rep: RegressReport, verbose: bool = False) -> str:
    """The report: the two tables and the verdict; `verbose` adds the gates' definitions
    (also in docs/regress.md)."""
    s = rep.settings
    lines = [f"hftpc-bench regress: baseline {rep.baseline_path}"
             + (" (written now)" if rep.updated else "")
             + f"; calibration median {rep.calibration_ms:.4g} ms this run"
             + ("" if rep.baseline_calibration_ms is None
                else f", baseline {rep.baseline_calibration_ms:.4g} ms")]
    if not verbose:
        lines.append("definitions of the gates: --verbose, or docs/regress.md")
        return _render_tables(rep, lines)
    steps = ", ".join(f"{k}={v}" for k, v in s["steps"].items())
    lines.append(f"benchmark set: {len(s['steps'])} scenario(s) x {len(CONTROLLERS)} controllers "
                 f"({', '.join(CONTROLLERS)}), seed {s['seed']}, repeats {s['repeats']}, "
                 f"BLAS threads {s.get('blas_threads', '?')}; "
                 f"steps: {steps}")
    tol = s["tolerances"]
    lines.append(f"deterministic gates: statuses, status counts, certified/uncertified/failed "
                 f"counts exact; trajectories max|a-b| <= atol + rtol*max|baseline| per x and u "
                 f"(rtol {tol['trajectory_rtol']:g}, atol {tol['trajectory_atol']:g}); metrics "
                 f"{', '.join(HEADLINE_METRICS)} within rtol {tol['metric_rtol']:g}, "
                 f"atol {tol['metric_atol']:g}; iterations exact for "
                 f"{', '.join(sorted(DETERMINISTIC_ITERATIONS))} when the environment matches")
    t = s["timing"]
    base_cal = ("" if rep.baseline_calibration_ms is None
                else f", baseline {rep.baseline_calibration_ms:.4g} ms")
    lines.append(f"timing gate: per-step time of the whole step and of the solver call, over "
                 f"the solver steps (fastest of up to {s['repeats']} repeats; extra "
                 f"repeats of a pair within {s.get('repeat_budget_s', REPEAT_BUDGET_S):g} s) / "
                 f"calibration "
                 f"median ({CALIB_DESCRIPTION}): {rep.calibration_ms:.4g} ms this run{base_cal}; "
                 f"flagged when the normalized time moves beyond the pair's threshold (median of "
                 f"per-step ratios; threshold = max({t['threshold']:.0%}, "
                 f"{t.get('noise_factor', tg.NOISE_FACTOR):g} x the largest change between the "
                 f"baseline's {t.get('noise_passes', '?')} unchanged passes)) and Mann-Whitney "
                 f"U p < {t['alpha']:g}; a flag is re-measured in a fresh process and fails "
                 f"only when confirmed (up to {t.get('max_passes', '?')} passes); a step's time "
                 f"counts only if the step had the CPU >= {STEP_CPU_SHARE:.0%} of its wall "
                 f"time, and a pass with such samples for < {t['min_cpu_share']:.0%} of a "
                 f"pair's steps is busy (re-measured, not judged); fails the gate only with "
                 f"--fail-on-timing"
                 + (" (on)" if s.get("fail_on_timing") else " (off)"))
    return _render_tables(rep, lines)


def _render_tables(rep: RegressReport, lines: list[str]) -> str:
    """The deterministic and timing tables (or, after --update, the recorded baseline), the
    warnings and the verdict line, after the header `lines`."""
    if rep.updated:
        lines.append("")
        rows = []
        for name, sdoc in rep.current.get("scenarios", {}).items():
            for ctrl, e in sdoc["controllers"].items():
                med = (e["timing"].get("step_ms") or {}).get("median")
                smed = ((e["timing"].get("solve") or {}).get("ms") or {}).get("median")
                rows.append([name, ctrl, f"{e['run_status']} ({e['steps_run']} steps)",
                             _fmt_counts(e["status_counts"]),
                             "—" if med is None else f"{med:.3g}",
                             "—" if smed is None else f"{smed:.3g}",
                             *(_fmt_threshold(base_signal(e["timing"], sig))
                               for sig in tg.SIGNALS)])
        lines += _table(["scenario", "controller", "run", "statuses",
                         "step ms (median, solver steps)", "solve ms (median)",
                         "step: detects >", "solve: detects >"], rows)
        lines.append("detects >: the smallest slowdown the timing gate flags for that pair "
                     "(its threshold, from the spread of the unchanged passes recorded now)")
    else:
        lines.append("")
        lines.append("Deterministic gates")
        rows = []
        pairs: dict[tuple[str, str], list[Check]] = {}
        for c in rep.checks:
            pairs.setdefault((c.scenario, c.controller), []).append(c)
        for (name, ctrl), cs in pairs.items():
            by = {c.check: c for c in cs}
            bad = [c for c in cs if not c.passed and not c.warn_only]
            warn = [c for c in cs if not c.passed and c.warn_only]
            metrics_ok = all(by[m].passed for m in HEADLINE_METRICS if m in by)
            counts_ok = all(by[k].passed for k in ("status counts", "certified steps",
                                                   "uncertified steps", "failed steps"))
            rows.append([name, ctrl, by["run status"].current,
                         "same" if counts_ok else "CHANGED",
                         ("n/a" if by["iterations"].current == "not reported" else "same")
                         if by["iterations"].passed else
                         ("differs (not gated)" if by["iterations"].warn_only else "CHANGED"),
                         by["x trajectory"].current, by["u trajectory"].current,
                         "same" if metrics_ok else "CHANGED",
                         "REGRESSION" if bad else ("ok (warnings)" if warn else "ok")])
        lines += _table(["scenario", "controller", "run", "counts", "iterations", "x", "u",
                         "metrics", "verdict"], rows)
        moved = [c for c in rep.checks if not c.passed]
        if moved:
            lines.append("")
            lines.append("What moved")
            for c in moved:
                tag = "warning" if c.warn_only else "REGRESSION"
                more = f" ({c.detail})" if c.detail else ""
                lines.append(f"  [{tag}] {c.scenario} / {c.controller} / {c.check}: "
                             f"{c.baseline} -> {c.current}{more}")
        lines.append("")
        if rep.integrity:
            lines.append("")
            lines += [f"  [REGRESSION] baseline integrity: {p}" for p in rep.integrity]
        lines.append("")
        lines.append("Timing (signal: step = the whole controller step, solve = the solver call "
                     "inside it; baseline/now: normalized median time over the solver steps, "
                     "now = first pass; change: now / baseline - 1 (ratio of the medians); "
                     "paired: the gate's statistic, the median of per-step ratios, per pass; "
                     "detects >: the pair's threshold on it, the smallest slowdown flagged; "
                     "hftpc/qp-mpc: ratio of step times in the same run, reported only)")
        trows = []
        for t_ in rep.timing:
            paired = " / ".join("—" if c is None else f"{c:+.1%}" for c in t_.changes) or (
                "—" if t_.change is None else f"{t_.change:+.1%}")
            ratio = (t_.current / t_.baseline - 1.0
                     if t_.current is not None and t_.baseline not in (None, 0) else None)
            trows.append([t_.scenario, t_.subject, t_.signal, _fmt(t_.baseline),
                          _fmt(t_.current), "—" if ratio is None else f"{ratio:+.1%}", paired,
                          "—" if t_.p_value is None else f"{t_.p_value:.2g}",
                          "—" if t_.threshold is None else f"+{t_.threshold:.0%}",
                          ", ".join(t_.passes) or "—", t_.verdict, t_.note])
        lines += _table(["scenario", "subject", "signal", "baseline", "now", "change",
                         "paired", "p (MWU)", "detects >", "passes", "verdict", "note"], trows)
    if rep.warnings:
        lines.append("")
        lines += [f"warning: {w}" for w in rep.warnings]
    lines.append("")
    lines.append(f"{rep.verdict_line()} [{rep.elapsed_s:.1f} s]")
    return "\n".join(lines)


# --------------------------------------------------------------------------- entry point


def _select(scenarios: Sequence[str] | None) -> list[str]:
    if not scenarios:
        return list(BENCHMARK_SET)
    names: list[str] = []
    for item in scenarios:
        for n in str(item).split(","):
            n = n.strip()
            if n.endswith(".yaml"):
                n = Path(n).stem
            if not n:
                continue
            if n not in BENCHMARK_SET:
                raise InputError(f"'{n}' is not in the regression set; known: "
                                 f"{', '.join(BENCHMARK_SET)}", key="--scenarios")
            if n not in names:
                names.append(n)
    if not names:
        raise InputError("no scenario named", key="--scenarios")
    return names


def _validate(timing_threshold: float, alpha: float, steps: int | None,
              repeats: int | None) -> None:
    if not (math.isfinite(timing_threshold) and timing_threshold > 0):
        raise InputError(f"must be a positive fraction (e.g. 0.25); got {timing_threshold}",
                         key="--timing-threshold")
    if not (0 < alpha < 1):
        raise InputError(f"must be in (0, 1); got {alpha}", key="--alpha")
    if steps is not None and steps < 3:
        raise InputError(f"must be >= 3 (step 0 is excluded from timing); got {steps}",
                         key="--steps")
    if repeats is not None and repeats < 1:
        raise InputError(f"must be >= 1; got {repeats}", key="--repeats")


def _history_entry(kind: str, reason: str | None, digest: str, env: Mapping) -> dict:
    return {"created": utc_now(), "kind": kind, "reason": reason or "",
            "deterministic_sha256": digest, "git_commit": env.get("git_commit")}


def _previous_history(path: Path) -> list:
    """The update history of the baseline a full update replaces (none if unreadable)."""
    try:
        return list((load_baseline(path).get("manifest") or {}).get("history") or [])
    except NoBaselineError:
        return []


def _timing_only(doc: dict, base_doc: dict) -> dict:
    """`doc`'s timings on `base_doc`'s deterministic part, kept verbatim."""
    out = json.loads(json.dumps(base_doc))
    for name, sd in out["scenarios"].items():
        if name in doc["scenarios"]:
            for ctrl, e in sd["controllers"].items():
                e["timing"] = doc["scenarios"][name]["controllers"][ctrl]["timing"]
    man = out.setdefault("manifest", {})
    man["timing_environment"] = doc["manifest"]["environment"]
    man["settings"] = doc["manifest"]["settings"]
    man["command_line"] = doc["manifest"]["command_line"]
    out["calibration"] = doc["calibration"]
    out["schema_version"] = SCHEMA_VERSION
    out["created"] = doc["created"]
    return out


def _refuse_timing_only(baseline: Path, settings: dict, calib: Calibration, runs: dict,
                        base_doc: dict, names: Sequence[str]) -> RegressReport | None:
    """A report refusing a timing-only update whose deterministic results differ from the
    baseline's (or whose baseline fails its integrity check); None when it may proceed."""
    rep = RegressReport(baseline, False, settings, calibration_ms=calib.median_ms)
    benv = (base_doc.get("manifest") or {}).get("environment") or {}
    diff = _env_diff(benv, environment())
    note = "environment differs from the baseline's (" + "; ".join(diff[:4]) + ")"
    for name in names:
        for ctrl in CONTROLLERS:
            rep.checks += _compare_pair(name, ctrl,
                                        base_doc["scenarios"][name]["controllers"][ctrl],
                                        runs[name]["controllers"][ctrl], not diff, note)
    rep.integrity = integrity_problems(base_doc)
    if not (rep.failures or rep.integrity):
        return None
    rep.warnings.append("timing-only update refused: the deterministic results differ from "
                        "the baseline's (nothing written; record a full baseline with "
                        "--update if that is intended)")
    return rep


def run_regress(baseline: Path | str = DEFAULT_BASELINE, *,
                scenarios: Sequence[str] | None = None, update: bool = False,
                fail_on_timing: bool = False,
                timing_threshold: float = DEFAULT_TIMING_THRESHOLD,
                alpha: float = DEFAULT_ALPHA, steps: int | None = None,
                repeats: int | None = None, min_cpu_share: float = DEFAULT_MIN_CPU_SHARE,
                max_passes: int = DEFAULT_MAX_PASSES, noise_passes: int = DEFAULT_NOISE_PASSES,
                timing_only: bool = False, reason: str | None = None,
                progress: Callable[[str], None] | None = None) -> RegressReport:
    """Run the regression set and compare it with `baseline` (or, with `update`, record it).

    Without `update` the step counts and seed come from the baseline unless `steps` is given
    (which must then match it); a timing flag or a busy pair is re-measured in fresh
    processes, up to `max_passes` passes in all. With `update`, `noise_passes` unchanged
    passes are recorded (the first in this process, the rest fresh) and each pair's
    threshold derived from their spread; `timing_only` keeps the baseline's deterministic
    part (refusing if this run's differs) and needs a `reason`, stored in the manifest.
    Raises NoBaselineError / InputError (exit 2) for unusable input and RunFailedError
    (exit 3) when a closed loop cannot run at all; a regression is a result
    (`report.exit_code == 1`), not an exception.
    """
    t_start = time.perf_counter()
    _validate(timing_threshold, alpha, steps, repeats)
    if not (0 <= min_cpu_share <= 1):
        raise InputError(f"must be in [0, 1]; got {min_cpu_share}", key="--min-cpu-share")
    if max_passes < 1:
        raise InputError(f"must be >= 1; got {max_passes}", key="--max-passes")
    if noise_passes < 2:
        raise InputError(f"must be >= 2 (a spread needs two passes); got {noise_passes}",
                         key="--noise-passes")
    if timing_only and not (update and reason and reason.strip()):
        raise InputError("a timing-only update needs --update and a --reason saying why the "
                         "timings changed", key="--timing-only")
    names = _select(scenarios)
    baseline = Path(baseline)
    repeats = DEFAULT_REPEATS if repeats is None else int(repeats)
    base_doc: dict | None = None
    seed = SEED
    lock = None
    if update:
        writable_target(baseline)
        from hftpc_bench.storage.run_dir import DirLock

        lock = DirLock(baseline.with_name(baseline.name + ".lock"), "the baseline")
    if update and not timing_only:
        step_map = {n: int(steps) if steps is not None else BENCHMARK_SET[n][1] for n in names}
    else:
        base_doc = load_baseline(baseline)
        missing = [n for n in names if n not in base_doc["scenarios"]]
        if missing:
            raise NoBaselineError(f"scenario(s) {', '.join(missing)} not in the baseline; "
                                  f"re-record it with --update", file=str(baseline))
        step_map = {n: int(base_doc["scenarios"][n]["steps"]) for n in names}
        if steps is not None:
            off = [f"{n} ({step_map[n]})" for n in names if step_map[n] != int(steps)]
            if off:
                raise NoBaselineError(f"the baseline was recorded with other step counts: "
                                      f"{', '.join(off)}; drop --steps or re-record with "
                                      f"--update --steps {steps}", file=str(baseline))
        seed = int(base_doc["scenarios"][names[0]].get("seed", SEED))
    settings = {
        "seed": seed, "repeats": repeats, "repeat_budget_s": REPEAT_BUDGET_S, "steps": step_map,
        "controllers": list(CONTROLLERS),
        "tolerances": {"trajectory_rtol": TRAJ_RTOL, "trajectory_atol": TRAJ_ATOL,
                       "trajectory_rule": "max|a-b| <= atol + rtol * max|baseline| per x, u",
                       "metric_rtol": METRIC_RTOL, "metric_atol": METRIC_ATOL,
                       "metrics": list(HEADLINE_METRICS),
                       "iterations_exact_for": sorted(DETERMINISTIC_ITERATIONS)},
        "timing": {"threshold": float(timing_threshold), "alpha": float(alpha),
                   "min_cpu_share": float(min_cpu_share),
                   "noise_factor": tg.NOISE_FACTOR, "noise_passes": int(noise_passes),
                   "max_passes": int(max_passes), "signals": list(tg.SIGNALS),
                   "test": "scipy.stats.mannwhitneyu two-sided",
                   "samples": "per step (1..n-1), the fastest of the repeats, / calibration",
                   "change": "median over steps of current/baseline (paired by step)",
                   "pair_threshold": "max(threshold, noise_factor * largest leave-one-out "
                                     "change among the baseline's unchanged passes)",
                   "confirmation": "a flag fails only if the next judged pass (fresh process) "
                                   "flags it too; busy passes are re-measured",
                   "calibration": CALIB_DESCRIPTION,
                   "calibration_block": CALIB_BLOCK},
        "fail_on_timing": bool(fail_on_timing),
    }
    if base_doc is not None and not update:
        tset = ((base_doc.get("manifest") or {}).get("settings") or {}).get("timing") or {}
        settings["timing"]["noise_passes"] = tset.get("noise_passes", "?")
    with single_threaded_blas() as blas_threads:
        settings["blas_threads"] = blas_threads
        runs, calib, nondet = _run_set(names, step_map, seed, repeats, progress)
    first = _pass_timing(runs, calib.median_ms)
    if update and timing_only and base_doc is not None:
        refused = _refuse_timing_only(baseline, settings, calib, runs, base_doc, names)
        if refused is not None:
            lock.release()
            refused.elapsed_s = time.perf_counter() - t_start
            return refused
    if update:
        passes = [first]
        for k in range(1, noise_passes):
            if progress is not None:
                progress(f"regress: unchanged pass {k + 1}/{noise_passes} (fresh process)")
            passes.append(fresh_pass(names, step_map, seed, repeats))
        cur_doc = _baseline_document(runs, calib, settings, passes)
    else:
        cur_doc = _baseline_document(runs, calib, settings, [first])
    report = RegressReport(baseline, update, settings, calibration_ms=calib.median_ms,
                           current=cur_doc)
    if update:
        if nondet:
            lock.release()
            raise RunFailedError("cannot record a baseline from non-deterministic closed "
                                 "loops: " + "; ".join(nondet))
        starved = [f"{n} / {c} ({e['timing']['cpu_share']:.0%})"
                   for n, sd in cur_doc["scenarios"].items()
                   for c, e in sd["controllers"].items()
                   if (e["timing"].get("cpu_share") or 0.0) < min_cpu_share]
        if starved:
            report.warnings.append(
                "the machine was busy while recording (in the worst pass, unpreempted samples "
                f"for less than {min_cpu_share:.0%} of the steps: {', '.join(starved)}); "
                "their baselines rest on fewer steps; re-record on a quieter machine")
        env = cur_doc["manifest"]["environment"]
        if timing_only and base_doc is not None:
            benv = (base_doc.get("manifest") or {}).get("environment") or {}
            history = list((base_doc.get("manifest") or {}).get("history") or [])
            prev = deterministic_digest(base_doc)
            if not history:  # a version-1 baseline: its deterministic part starts the chain
                history.append(_history_entry("full", "", prev, benv))
            cur_doc = _timing_only(cur_doc, base_doc)
            digest = deterministic_digest(cur_doc)
            if digest != prev:  # _timing_only keeps it verbatim; checked all the same
                lock.release()
                raise RunFailedError("timing-only update would change the deterministic part")
            history.append(_history_entry("timing", reason, digest, env))
        else:
            digest = deterministic_digest(cur_doc)
            history = _previous_history(baseline)
            history.append(_history_entry("full", reason, digest, env))
        cur_doc["manifest"]["deterministic_sha256"] = digest
        cur_doc["manifest"]["history"] = history
        report.current = cur_doc
        try:
            write_baseline(baseline, cur_doc)
        except OSError as exc:
            raise RunFailedError(f"{baseline}: cannot write the baseline ({exc.strerror or exc})"
                                 ) from None
        finally:
            lock.release()
        report.elapsed_s = time.perf_counter() - t_start
        return report

    if base_doc is None:  # unreachable: loaded above whenever not updating
        raise NoBaselineError("no baseline loaded", file=str(baseline))
    report.integrity = integrity_problems(base_doc)
    if (base_doc.get("manifest") or {}).get("deterministic_sha256") is None:
        report.warnings.append("the baseline predates the deterministic digest (schema "
                               "version 1): re-record it with --update")
    benv = (base_doc.get("manifest") or {}).get("environment") or {}
    cenv = cur_doc["manifest"]["environment"]
    diff = _env_diff(benv, cenv)
    env_same = not diff
    env_note = "environment differs from the baseline's (" + "; ".join(diff[:4]) + ")"
    if diff:
        report.warnings.append(env_note + ": iteration counts are reported, not gated")
        tenv = (base_doc.get("manifest") or {}).get("timing_environment") or benv
        if tenv.get("cpu_model") != cenv.get("cpu_model"):
            report.warnings.append("baseline timings recorded on another CPU; normalized "
                                   "timings may shift")
    report.baseline_calibration_ms = (base_doc.get("calibration") or {}).get("median_ms")
    judged: dict[tuple[str, str, str], list[tg.Judgement]] = {}
    shares: dict[tuple[str, str], list[dict]] = {k: [_coverage(v)] for k, v in first.items()}
    for name in names:
        bs = base_doc["scenarios"][name]
        cur = runs[name]
        if bs.get("content_hash") != cur["content_hash"]:
            report.warnings.append(f"{name}: the scenario file changed since the baseline "
                                   "(content hash differs); expect differences")
        for ctrl in CONTROLLERS:
            report.checks += _compare_pair(name, ctrl, bs["controllers"][ctrl],
                                           cur["controllers"][ctrl], env_same, env_note)
        judge_pass(bs, first, name, timing_threshold, alpha, min_cpu_share, judged)
    for k in range(1, max_passes):
        need = sorted({(n, c) for (n, c, _), js in judged.items()
                       if tg.needs_another_pass([j.verdict for j in js])},
                      key=lambda nc: (names.index(nc[0]), nc[1]))
        if not need:
            break
        if progress is not None:
            progress(f"regress: confirmation pass {k + 1}/{max_passes} (fresh process): "
                     + ", ".join(f"{n} / {c}" for n, c in need))
        again = fresh_pass([n for n in names if any(p[0] == n for p in need)], step_map, seed,
                           repeats, need)
        report.passes_run = k + 1
        for key, v in again.items():
            shares[key].append(_coverage(v))
        for name in names:
            judge_pass(base_doc["scenarios"][name], again, name, timing_threshold, alpha,
                       min_cpu_share, judged)
    for name in names:
        report.timing += timing_rows(name, base_doc["scenarios"][name], judged, first, shares,
                                     timing_threshold, alpha, min_cpu_share)
    report.elapsed_s = time.perf_counter() - t_start
    return report

"""One measuring pass of the regression set: the closed loops, their deterministic signals
and per-step timing samples, the calibration kernel timed in between, and the entry point of
the fresh-process passes that re-measure flagged pairs.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hftpc_bench.errors import HftpcError, RunFailedError
from hftpc_bench.studies.regress.ab_worker import (  # noqa: F401 - re-exported
    CALIB_BLOCK,
    CALIB_DESCRIPTION,
    Calibration,
)
from hftpc_bench.studies.regress.benchmark_set import (
    BENCHMARK_SET,
    CONTROLLERS,
    REPEAT_BUDGET_S,
    scenario_file,
)
from hftpc_bench.studies.regress.deterministic import headline_metrics

#: a step sample counts only when the thread had the CPU for this share of the step's wall time
STEP_CPU_SHARE = 0.9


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


def _channels(signal: np.ndarray, prefix: str, n: int) -> dict[str, np.ndarray]:
    """A (T, k) signal of the step log as the baseline file's named channels (x_0, ...)."""
    return {f"{prefix}_{i}": np.asarray(signal[:n, i], float) for i in range(signal.shape[1])}


def _solver_of(sc: Any, controller: str) -> str:
    settings = sc.settings_of(controller)
    return str(getattr(settings, "qp_solver", None) or getattr(settings, "sdp_solver", ""))


def _record(sc: Any, run: Any, steps: int) -> dict:
    """The deterministic signals and timing samples of one closed loop."""
    from hftpc_bench.studies.run import scenario_meta, summarize_run

    n = int(run.steps_run)
    log = run.log
    cols = run.columns  # the timing samples read steps.parquet's timing columns by name
    status = [str(s) for s in log.status[:n]]
    uniq, counts = np.unique(np.array(status, dtype=object).astype(str), return_counts=True)
    status_counts = {str(k): int(v) for k, v in zip(uniq.tolist(), counts.tolist(), strict=True)}
    cert = np.asarray(log.certified[:n], float)
    summary = summarize_run(sc, run, scenario_meta(sc, list(CONTROLLERS)), steps)
    metrics = summary.get("metrics") or {}
    return {
        "run_status": str(run.status),
        "steps_run": n,
        "message": run.message,
        "status_counts": status_counts,
        "certified_steps": int(np.count_nonzero(cert == 1.0)),
        "uncertified_steps": int(np.count_nonzero(cert == 0.0)),
        "failed_steps": int(np.count_nonzero(np.asarray(log.failed[:n], bool))),
        "solver": _solver_of(sc, run.controller),
        "iterations": [int(v) for v in np.asarray(log.iterations[:n]).tolist()],
        "metrics": {k: metrics.get(k) for k in headline_metrics()},
        "x": _channels(log.x, "x", n),
        "u": _channels(log.u, "u", n),
        "samples": clean_samples(cols, n),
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


def clean_samples(cols: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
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


def run_set(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int,
            progress: Callable[[str], None] | None,
            pairs: Sequence[tuple[str, str]] | None = None
            ) -> tuple[dict, Calibration, list[str]]:
    """Run every (scenario, controller) `repeats` times, calibration blocks in between
    (only `pairs`, if given: a confirmation pass re-measures the flagged ones)."""
    from hftpc_bench.controllers import controller_names
    from hftpc_bench.loop.closed_loop import simulate_controller
    from hftpc_bench.spec.scenario import load_scenario

    controller_names()  # import every controller (cvxpy, solvers) before anything is timed
    calib = Calibration()
    scen: dict[str, Any] = {}
    for name in names:
        sc = load_scenario(scenario_file(name))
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
            ctrl_docs[ctrl] = {**first, "samples_repeats": per_repeat(recs, "samples"),
                               "raw_repeats": per_repeat(recs, "raw_samples"),
                               "calib_local_ms": [rc["calib_local_ms"] for rc in recs],
                               "cpu_share": max(rc["cpu_share"] for rc in recs),
                               "repeats_agree": None if len(recs) < 2
                               else (name, ctrl) not in bad_pairs}
        doc[name] = {"file": BENCHMARK_SET[name][0], "content_hash": sc.content_hash,
                     "steps": int(sc.steps), "seed": int(sc.seed), "Ts": float(sc.Ts),
                     "controllers": ctrl_docs}
    return doc, calib, nondet


def per_repeat(recs: Sequence[dict], key: str) -> dict[str, np.ndarray]:
    """(repeats, steps) arrays per signal from the records' `key` samples."""
    out = {}
    for sig in recs[0][key]:
        width = max(rc[key][sig].size for rc in recs)
        out[sig] = np.full((len(recs), width), np.nan)
        for i, rc in enumerate(recs):
            out[sig][i, :rc[key][sig].size] = rc[key][sig]
    return out


def pass_timing(runs: Mapping, calib_ms: float) -> dict[tuple[str, str], dict]:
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
            runs, calib, _ = run_set(names, steps, seed, repeats, None, pairs)
    except HftpcError as exc:
        return str(exc)
    return pass_timing(runs, calib.median_ms)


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
    code = ("import sys; from hftpc_bench.studies.regress.measure import pass_entry; "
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

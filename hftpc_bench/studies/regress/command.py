"""`run_regress`: the gate's pipeline, from the options to the report.

Run the set (measure.py), compare it with the baseline (deterministic.py, timing.py,
re-measuring flagged pairs in fresh processes) or record it (baseline.py), and return the
report (render.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from hftpc_bench.errors import InputError, NoBaselineError, RunFailedError
from hftpc_bench.storage.environment import environment
from hftpc_bench.studies.regress import timing_gate as tg
from hftpc_bench.studies.regress.ab import (
    AB_QUICK_REPEATS,
    AB_QUICK_RUN_S,
    AB_REPEAT_BUDGET_S,
    AB_THRESHOLD,
    ReferenceUnusable,
    ab_gate,
)
from hftpc_bench.studies.regress.baseline import (
    DEFAULT_BASELINE,
    baseline_document,
    deterministic_digest,
    env_diff,
    history_entry,
    integrity_problems,
    load_baseline,
    previous_history,
    timing_only_document,
    writable_target,
    write_baseline,
)
from hftpc_bench.studies.regress.benchmark_set import (
    BENCHMARK_SET,
    CONTROLLERS,
    DEFAULT_REPEATS,
    REPEAT_BUDGET_S,
    SEED,
    select_scenarios,
)
from hftpc_bench.studies.regress.deterministic import (
    CROSS_ENVIRONMENT,
    DETERMINISTIC_ITERATIONS,
    METRIC_ATOL,
    METRIC_RTOL,
    TRAJ_ATOL,
    TRAJ_RTOL,
    compare_pair,
    headline_metrics,
)
from hftpc_bench.studies.regress.measure import (
    CALIB_BLOCK,
    CALIB_DESCRIPTION,
    Calibration,
    fresh_pass,
    pass_timing,
    run_set,
    single_threaded_blas,
)
from hftpc_bench.studies.regress.reference import (
    Reference,
    checkout_dir,
    dependency_changes,
    package_state,
    recorded_reference,
    reference_code,
)
from hftpc_bench.studies.regress.render import RegressReport
from hftpc_bench.studies.regress.timing import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_PASSES,
    DEFAULT_MIN_CPU_SHARE,
    DEFAULT_NOISE_PASSES,
    DEFAULT_TIMING_THRESHOLD,
    coverage,
    judge_pass,
    timing_rows,
)


def _validate(timing_threshold: float | None, alpha: float, steps: int | None,
              repeats: int | None) -> None:
    if timing_threshold is not None and not (math.isfinite(timing_threshold)
                                             and timing_threshold > 0):
        raise InputError(f"must be a positive fraction (e.g. 0.25); got {timing_threshold}",
                         key="--timing-threshold")
    if not (0 < alpha < 1):
        raise InputError(f"must be in (0, 1); got {alpha}", key="--alpha")
    if steps is not None and steps < 3:
        raise InputError(f"must be >= 3 (step 0 is excluded from timing); got {steps}",
                         key="--steps")
    if repeats is not None and repeats < 1:
        raise InputError(f"must be >= 1; got {repeats}", key="--repeats")


def _refuse_timing_only(baseline: Path, settings: dict, calib: Calibration, runs: dict,
                        base_doc: dict, names: Sequence[str]) -> RegressReport | None:
    """A report refusing a timing-only update whose deterministic results differ from the
    baseline's (or whose baseline fails its integrity check); None when it may proceed."""
    rep = RegressReport(baseline, False, settings, calibration_ms=calib.median_ms)
    benv = (base_doc.get("manifest") or {}).get("environment") or {}
    diff = env_diff(benv, environment())
    note = "environment differs from the baseline's (" + "; ".join(diff[:4]) + ")"
    for name in names:
        for ctrl in CONTROLLERS:
            rep.checks += compare_pair(name, ctrl,
                                       base_doc["scenarios"][name]["controllers"][ctrl],
                                       runs[name]["controllers"][ctrl], not diff, note)
    rep.widened_by = diff
    rep.integrity = integrity_problems(base_doc)
    if not (rep.failures or rep.integrity):
        return None
    rep.warnings.append("timing-only update refused: the deterministic results differ from "
                        "the baseline's (nothing written; record a full baseline with "
                        "--update if that is intended)")
    return rep


def _reference_state(report: RegressReport) -> dict:
    """HEAD as the reference commit `--update` records (the code whose timing is accepted
    now), with a clear warning when hftpc_bench/ has uncommitted changes or no commit."""
    state = package_state()
    if state["commit"] is None:
        report.warnings.append(state["note"])
    elif state["dirty"]:
        report.warnings.append(
            f"hftpc_bench/ has uncommitted changes: the reference commit recorded, HEAD "
            f"{state['commit'][:12]}, is not the code measured now, and the A/B gate will time "
            "that commit; commit first and re-record for a faithful reference")
    return state


def run_regress(baseline: Path | str = DEFAULT_BASELINE, *,
                scenarios: Sequence[str] | None = None, update: bool = False,
                fail_on_timing: bool = False,
                timing_threshold: float | None = None,
                alpha: float = DEFAULT_ALPHA, steps: int | None = None,
                repeats: int | None = None, min_cpu_share: float = DEFAULT_MIN_CPU_SHARE,
                max_passes: int = DEFAULT_MAX_PASSES, noise_passes: int = DEFAULT_NOISE_PASSES,
                timing_only: bool = False, reason: str | None = None,
                reference: Path | str | None = None,
                progress: Callable[[str], None] | None = None) -> RegressReport:
    """Run the regression set and compare it with `baseline` (or, with `update`, record it).

    Without `update` the step counts and seed come from the baseline unless `steps` is given
    (which must then match it). The timing is judged A/B against the reference code (the
    baseline's recorded commit in a temporary git worktree, or the checkout `reference`
    names) timed in this job (ab.py); without a reference, against the baseline's timings
    (same CPU model only), saying so. A timing flag or a busy pair is re-measured in fresh
    processes, up to `max_passes` passes in all. `timing_threshold`: the smallest relative
    slowdown flagged (default AB_THRESHOLD A/B, else the floor of the baseline's per-pair
    thresholds, DEFAULT_TIMING_THRESHOLD). With `update`, `noise_passes` unchanged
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
    names = select_scenarios(scenarios)
    if reference is not None:
        checkout_dir(Path(reference))  # exit 2 now, not after the run
    baseline = Path(baseline)
    user_repeats = repeats
    repeats = DEFAULT_REPEATS if repeats is None else int(repeats)
    floor = DEFAULT_TIMING_THRESHOLD if timing_threshold is None else float(timing_threshold)
    base_doc: dict | None = None
    seed = SEED
    lock = None
    if update:
        writable_target(baseline)
        from hftpc_bench.storage.run_dir import DirLock

        lock = DirLock(baseline.with_name(baseline.name + ".lock"), "the baseline",
                       owner=str(baseline))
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
                       "metrics": list(headline_metrics()),
                       "iterations_exact_for": sorted(DETERMINISTIC_ITERATIONS)},
        "timing": {"threshold": floor, "alpha": float(alpha),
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
    # with a reference to time A/B, this in-process pass only needs two repeats (the
    # deterministic gates and their agreement); the timing comes from the A/B workers
    expect_ab = base_doc is not None and not update and (
        reference is not None or bool(recorded_reference(base_doc).get("commit")))
    with single_threaded_blas() as blas_threads:
        settings["blas_threads"] = blas_threads
        runs, calib, nondet = run_set(names, step_map, seed,
                                      min(repeats, 2) if expect_ab else repeats, progress)
    first = pass_timing(runs, calib.median_ms)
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
        cur_doc = baseline_document(runs, calib, settings, passes)
    else:
        cur_doc = baseline_document(runs, calib, settings, [first])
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
                history.append(history_entry("full", "", prev, benv))
            cur_doc = timing_only_document(cur_doc, base_doc)
            digest = deterministic_digest(cur_doc)
            if digest != prev:  # timing_only_document keeps it verbatim; checked all the same
                lock.release()
                raise RunFailedError("timing-only update would change the deterministic part")
            history.append(history_entry("timing", reason, digest, env))
        else:
            digest = deterministic_digest(cur_doc)
            history = previous_history(baseline)
            history.append(history_entry("full", reason, digest, env))
        cur_doc["manifest"]["deterministic_sha256"] = digest
        cur_doc["manifest"]["history"] = history
        cur_doc["manifest"]["reference"] = _reference_state(report)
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
    diff = env_diff(benv, cenv)
    env_same = not diff
    env_note = "environment differs from the baseline's (" + "; ".join(diff[:4]) + ")"
    if diff:
        report.widened_by = diff
        report.warnings.append(env_note + ": iteration counts are reported, not gated; "
                               "trajectories and metrics within rtol "
                               f"{CROSS_ENVIRONMENT.trajectory_rtol:g} / "
                               f"{CROSS_ENVIRONMENT.metric_rtol:g}")
    report.baseline_calibration_ms = (base_doc.get("calibration") or {}).get("median_ms")
    for name in names:
        bs = base_doc["scenarios"][name]
        cur = runs[name]
        if bs.get("content_hash") != cur["content_hash"]:
            report.warnings.append(f"{name}: the scenario file changed since the baseline "
                                   "(content hash differs); expect differences")
        for ctrl in CONTROLLERS:
            report.checks += compare_pair(name, ctrl, bs["controllers"][ctrl],
                                          cur["controllers"][ctrl], env_same, env_note)
    gate = dict(names=names, steps=step_map, seed=seed, alpha=alpha, min_share=min_cpu_share,
                max_passes=max_passes, progress=progress)
    with reference_code(base_doc, reference) as ref:
        if ref.root is not None:
            try:
                _ab_timing(report, ref, base_doc, repeats=user_repeats,
                           threshold=AB_THRESHOLD if timing_threshold is None
                           else timing_threshold, **gate)
                report.elapsed_s = time.perf_counter() - t_start
                return report
            except ReferenceUnusable as exc:
                note = f"the reference {ref.label} could not be timed: {exc}"
        else:
            note = ref.note
    report.reference_note = note
    report.warnings.append(f"timing not judged A/B against a reference: {note}; judged "
                           "against the baseline's timings instead (same CPU model only)")
    tenv = (base_doc.get("manifest") or {}).get("timing_environment") or benv
    if tenv.get("cpu_model") != cenv.get("cpu_model"):
        report.timing_other_cpu = str(tenv.get("cpu_model"))
        report.warnings.append(
            f"baseline timings recorded on another CPU ({tenv.get('cpu_model')}; here "
            f"{cenv.get('cpu_model')}): the calibration does not carry timings across CPU "
            "models, so timing verdicts are reported but never fail the gate; the A/B gate "
            "needs the reference commit (a git checkout that has or can fetch it, or "
            "--reference DIR)")
    _baseline_timing(report, base_doc, first, repeats=repeats,
                     floor=DEFAULT_TIMING_THRESHOLD if timing_threshold is None
                     else timing_threshold, **gate)
    report.elapsed_s = time.perf_counter() - t_start
    return report


def _current_root() -> Path:
    """The directory holding the running hftpc_bench/ (what the A/B gate's current side
    imports through PYTHONPATH)."""
    import hftpc_bench

    return Path(hftpc_bench.__file__).resolve().parents[1]


def _ab_timing(report: RegressReport, ref: Reference, base_doc: dict, *, names: list[str],
               steps: dict, seed: int, repeats: int | None, threshold: float, alpha: float,
               min_share: float, max_passes: int,
               progress: Callable[[str], None] | None) -> None:
    """The timing verdicts A/B against the reference code, into `report` (ReferenceUnusable
    when the reference cannot be timed: the caller falls back)."""
    cur_root = _current_root()
    report.dependency_changes = dependency_changes(ref.root, cur_root)
    if report.dependency_changes:
        report.warnings.append(
            "the reference's dependencies (pyproject.toml) differ from the current code's: "
            + "; ".join(report.dependency_changes[:6])
            + "; both sides ran in this venv, with the current code's dependencies")
    recorded = recorded_reference(base_doc)
    if ref.commit and recorded.get("dirty") and recorded.get("commit") == ref.commit:
        report.warnings.append(f"the reference commit {ref.label} was recorded with "
                               "uncommitted changes in hftpc_bench/: the code whose timing "
                               "was accepted is not exactly that commit")
    if progress is not None:
        progress(f"regress: A/B timing against {ref.note}")
    rows, passes = ab_gate(names, steps, seed, repeats, ref.root, cur_root, threshold, alpha,
                           min_share, max_passes, progress)
    report.timing, report.passes_run = rows, passes
    fetched = ", fetched from origin" if "fetched from origin" in ref.note else ""
    report.reference, report.reference_note = ref.label + fetched, ref.note
    report.settings["timing"]["ab"] = {
        "reference": ref.commit or str(ref.root), "how": ref.note, "threshold": threshold,
        "statistic": "median(current) / median(reference) - 1 over the steps both timed, "
                     "each step's fastest repeat, same calibration",
        "repeats": repeats if repeats is not None
        else f"{DEFAULT_REPEATS} ({AB_QUICK_REPEATS} for a pair whose loop runs < "
             f"{AB_QUICK_RUN_S:g} s), within {AB_REPEAT_BUDGET_S:g} s per pair and side",
        "order": "per pair A B, B A, A B, ... (A: reference, B: current), fresh processes"}


def _baseline_timing(report: RegressReport, base_doc: dict, first: dict, *, names: list[str],
                     steps: dict, seed: int, repeats: int, floor: float, alpha: float,
                     min_share: float, max_passes: int,
                     progress: Callable[[str], None] | None) -> None:
    """The fallback: the timing verdicts against the baseline's timings, into `report`."""
    judged: dict[tuple[str, str, str], list[tg.Judgement]] = {}
    shares: dict[tuple[str, str], list[dict]] = {k: [coverage(v)] for k, v in first.items()}
    for name in names:
        judge_pass(base_doc["scenarios"][name], first, name, floor, alpha, min_share, judged)
    for k in range(1, max_passes):
        need = sorted({(n, c) for (n, c, _), js in judged.items()
                       if tg.needs_another_pass([j.verdict for j in js])},
                      key=lambda nc: (names.index(nc[0]), nc[1]))
        if not need:
            break
        if progress is not None:
            progress(f"regress: confirmation pass {k + 1}/{max_passes} (fresh process): "
                     + ", ".join(f"{n} / {c}" for n, c in need))
        again = fresh_pass([n for n in names if any(p[0] == n for p in need)], steps, seed,
                           repeats, need)
        report.passes_run = k + 1
        for key, v in again.items():
            shares[key].append(coverage(v))
        for name in names:
            judge_pass(base_doc["scenarios"][name], again, name, floor, alpha, min_share,
                       judged)
    for name in names:
        report.timing += timing_rows(name, base_doc["scenarios"][name], judged, first, shares,
                                     floor, alpha, min_share)

"""The A/B timing gate: the reference code (A) and the current code (B) timed in the same
job, on the same machine, in two fresh worker processes (ab_worker.py; the reference
imported from its checkout through PYTHONPATH, both in this venv, one BLAS/OpenMP thread,
the same calibration kernel), interleaved per (scenario, controller) pair: A B, B A, A B, ...

Each side's per-step sample is the fastest of its repeats; both sides are divided by the
same calibration median (both workers' blocks pooled), so the judged statistic is the ratio
of the two sides' median step times, measured minutes apart at most on this machine. No
timing recorded elsewhere enters it. A flagged or busy pair is re-measured in two new
workers, and a flag counts only when the next judged pass repeats it (timing_gate.confirm).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from hftpc_bench.errors import RunFailedError
from hftpc_bench.studies.regress import timing_gate as tg
from hftpc_bench.studies.regress.benchmark_set import (
    CONTROLLERS,
    DEFAULT_REPEATS,
    PAIR,
    PAIR_LABEL,
    scenario_file,
)
from hftpc_bench.studies.regress.measure import clean_samples, pass_timing, per_repeat
from hftpc_bench.studies.regress.timing import TimingCheck, coverage

#: the default threshold on the A/B ratio: both sides are measured here and now, so the
#: floor is far below the 25 % needed against timings recorded at another time
AB_THRESHOLD = 0.15
#: repeats per side of a pair whose closed loop is quick (< AB_QUICK_RUN_S): more repeats
#: cost little there and steady the per-step minimum of the 0.05 ms qp-mpc steps
AB_QUICK_REPEATS = 5
AB_QUICK_RUN_S = 1.0
#: wall-clock budget (s) per pair and side for the repeats after the first: a slow pair
#: (fuzzy_pendulum's and hybrid_arm's hftpc, seconds per loop) runs fewer, so the gate's
#: cost stays within minutes on a 2-core machine
AB_REPEAT_BUDGET_S = 8.0
WORKER = Path(__file__).with_name("ab_worker.py")
#: the worker runs by path without its own folder (or the working directory) on sys.path,
#: so that PYTHONPATH alone decides which hftpc_bench it imports
BOOT = ("import runpy, sys; sys.path[:] = [p for p in sys.path if p not in ('', '.')]; "
        "runpy.run_path(sys.argv[1], run_name='__main__')")
#: the same thread settings on both sides (the worker also limits BLAS with threadpoolctl)
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "PYTHONHASHSEED": "0"}


class ReferenceUnusable(Exception):  # noqa: N818 - a reason to fall back, not an error
    """The reference code cannot be timed by this driver (its API, an import error, ...)."""


class _Side:
    """One worker process: the code under `root` (PYTHONPATH), answering JSON lines."""

    def __init__(self, label: str, root: Path, cwd: str) -> None:
        self.label = label
        self.root = root
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        env.update(THREAD_ENV)
        env["PYTHONPATH"] = str(root)
        self._err = tempfile.TemporaryFile(mode="w+", dir=cwd)
        self.proc = subprocess.Popen([sys.executable, "-c", BOOT, str(WORKER)], cwd=cwd,
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._err, text=True)

    def call(self, **msg) -> dict:
        try:
            self.proc.stdin.write(json.dumps(msg) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except (BrokenPipeError, OSError):
            line = ""
        if not line:
            self.proc.wait(timeout=30)
            self._err.seek(0)
            tail = " | ".join(self._err.read().strip().splitlines()[-3:])
            self._fail(f"the {self.label} worker exited ({self.proc.returncode}): {tail}")
        res = json.loads(line)
        if "error" in res:
            what = msg.get("op")
            if "scenario" in msg:
                what = f"{msg['scenario']} / {msg['controller']}"
            self._fail(f"the {self.label} code failed ({what}): {res['error']}")
        return res

    def _fail(self, text: str) -> None:
        """The reference failing is a reason to fall back; the current code failing here,
        after it ran in-process, is a failed run (exit 3)."""
        if self.label == "reference":
            raise ReferenceUnusable(text)
        raise RunFailedError(f"regress: {text}")

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
        except (OSError, subprocess.SubprocessError, ValueError):
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._err.close()


def _record(ans: dict) -> dict:
    """A worker's run answer as measure's per-repeat record (samples, raw samples)."""
    n = int(ans["steps_run"])
    cols = {c: np.array([np.nan if v is None else v for v in vals], float)
            for c, vals in ans["columns"].items()}
    for c in ("step_ms", "solve_ms"):
        cols.setdefault(c, np.full(n, np.nan))
    from hftpc_bench.studies.regress.measure import timing_samples

    return {"samples": clean_samples(cols, n), "raw_samples": timing_samples(cols, n),
            "cpu_share": float(ans["cpu_share"]), "status_seq": ans["status_seq"]}


def _side_timing(name: str, ctrl: str, answers: Sequence[dict], calib_ms: float) -> dict:
    recs = [_record(a) for a in answers]
    rec = {"samples_repeats": per_repeat(recs, "samples"),
           "raw_repeats": per_repeat(recs, "raw_samples"),
           "cpu_share": max(r["cpu_share"] for r in recs)}
    return pass_timing({name: {"controllers": {ctrl: rec}}}, calib_ms)[(name, ctrl)]


def _package_dir(root: Path) -> str:
    return str((root / "hftpc_bench").resolve())


def measure_ab(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int,
               reference: Path, current: Path,
               pairs: Sequence[tuple[str, str]] | None = None,
               progress: Callable[[str], None] | None = None,
               quick_more: bool = True) -> dict[tuple[str, str], dict]:
    """One A/B pass over `pairs` (default: the whole set) in two new worker processes:
    per pair {"ref": ..., "cur": ... (pass_timing's record of each side), "same_steps"}.
    `repeats` per side (up to AB_QUICK_REPEATS for a quick pair when `quick_more`), fewer
    where they do not fit AB_REPEAT_BUDGET_S. Raises ReferenceUnusable when the reference cannot
    be imported or run."""
    wanted = [(n, c) for n in names for c in CONTROLLERS
              if pairs is None or (n, c) in set(pairs)]
    used = sorted({n for n, _ in wanted}, key=list(names).index)
    with tempfile.TemporaryDirectory(prefix="hftpc-regress-ab-") as tmp:
        sides = [_Side("reference", reference, tmp), _Side("current", current, tmp)]
        try:
            for side in sides:
                got = side.call(op="hello")["package"]
                if os.path.realpath(got) != os.path.realpath(_package_dir(side.root)):
                    raise ReferenceUnusable(f"the {side.label} worker imported hftpc_bench "
                                            f"from {got}, not from {side.root}")
            sides[0].call(op="load", scenarios={n: [str(scenario_file(n, reference)),
                                                    int(steps[n]), int(seed)] for n in used})
            sides[1].call(op="load", scenarios={n: [str(scenario_file(n)), int(steps[n]),
                                                    int(seed)] for n in used})
            answers = {p: ([], []) for p in wanted}
            for name, ctrl in wanted:
                planned, r = repeats, 0
                while r < planned:
                    order = (0, 1) if r % 2 == 0 else (1, 0)  # A B, B A, A B, ...
                    for i in order:
                        answers[(name, ctrl)][i].append(
                            sides[i].call(op="run", scenario=name, controller=ctrl))
                    if r == 0:  # a slow pair gets only the extra repeats that fit the budget
                        wall = max(a[-1]["wall_s"] for a in answers[(name, ctrl)])
                        extra = int(AB_REPEAT_BUDGET_S // wall) if wall > 0 else repeats
                        most = max(repeats, AB_QUICK_REPEATS) if quick_more and \
                            wall < AB_QUICK_RUN_S else repeats
                        planned = 1 + min(most - 1, extra)
                    r += 1
                if progress is not None:
                    progress(f"regress: A/B {name} / {ctrl}: {planned} repeat(s) per side")
        finally:
            for side in sides:
                side.close()
    calib = float(np.median([a["calib_ms"] for ab in answers.values() for side in ab
                             for a in side]))
    out = {}
    for (name, ctrl), (ref_a, cur_a) in answers.items():
        out[(name, ctrl)] = {
            "ref": _side_timing(name, ctrl, ref_a, calib),
            "cur": _side_timing(name, ctrl, cur_a, calib),
            "same_steps": ref_a[0]["status_seq"] == cur_a[0]["status_seq"],
            "calibration_ms": calib}
    return out


def judge_ab_pass(ab_pass: Mapping[tuple[str, str], dict], threshold: float, alpha: float,
                  min_share: float, judged: dict[tuple[str, str, str], list[tg.Judgement]]
                  ) -> None:
    """Judge every signal of the pairs measured in one A/B pass; append to `judged`."""
    for (name, ctrl), p in ab_pass.items():
        for sig in tg.SIGNALS:
            share = min(coverage(p["ref"])[sig], coverage(p["cur"])[sig])
            j = tg.judge(p["ref"]["samples"][sig], p["cur"]["samples"][sig], threshold, alpha,
                         starved=share < min_share,
                         statistic=tg.ratio_of_medians if p["same_steps"]
                         else tg.unpaired_ratio_of_medians)
            judged.setdefault((name, ctrl, sig), []).append(j)


def _median(a: np.ndarray) -> float | None:
    f = a[np.isfinite(a)]
    return float(np.median(f)) if f.size else None


def ab_rows(names: Sequence[str], first: Mapping[tuple[str, str], dict],
            judged: Mapping[tuple[str, str, str], list[tg.Judgement]],
            shares: Mapping[tuple[str, str], list[float]], threshold: float,
            min_share: float) -> list[TimingCheck]:
    """The report rows: per (scenario, controller, signal) the reference's and the current
    normalized medians of the first pass, the per-pass ratios and the confirmed verdict; per
    scenario the subject/reference step ratio (benchmark_set.PAIR) now against the
    reference's (reported only)."""
    out = []
    for name in names:
        steps = {}
        for ctrl in CONTROLLERS:
            p = first.get((name, ctrl))
            if p is None:
                continue
            for sig in tg.SIGNALS:
                js = judged[(name, ctrl, sig)]
                verdicts = [j.verdict for j in js]
                final = tg.confirm(verdicts)
                rm, cm = _median(p["ref"]["samples"][sig]), _median(p["cur"]["samples"][sig])
                notes = []
                if verdicts[0] == "slower" and final == "same":
                    notes.append("flagged once, not confirmed")
                low = [f"{s:.0%}" for s in shares[(name, ctrl, sig)] if s < min_share]
                if low:
                    notes.append(f"busy pass(es): {', '.join(low)} of steps unpreempted")
                if not p["same_steps"]:
                    notes.append("the step sequences differ: medians not paired by step")
                if sig == "step" and rm and cm:
                    steps[ctrl] = (rm, cm, js[0].change)
                out.append(TimingCheck(name, ctrl, sig, rm, cm, js[0].change, js[0].p_value,
                                       final, threshold, verdicts, [j.change for j in js],
                                       "; ".join(notes)))
        if len(steps) == 2 and all(s[2] is not None for s in steps.values()):
            (rh, ch, dh), (rq, cq, dq) = steps[PAIR.subject], steps[PAIR.reference]
            change = (1.0 + dh) / (1.0 + dq) - 1.0
            out.append(TimingCheck(name, PAIR_LABEL, "step", rh / rq, ch / cq, change, None,
                                   "moved" if abs(change) > threshold else "same", threshold))
    return out


def ab_gate(names: Sequence[str], steps: Mapping[str, int], seed: int, repeats: int | None,
            reference: Path, current: Path, threshold: float, alpha: float,
            min_share: float, max_passes: int,
            progress: Callable[[str], None] | None = None) -> tuple[list[TimingCheck], int]:
    """The A/B timing verdicts (report rows) and the number of passes run (`repeats` None:
    the default, DEFAULT_REPEATS and more for quick pairs). Raises ReferenceUnusable when
    the reference cannot be timed at all (the caller falls back)."""
    quick_more = repeats is None
    repeats = DEFAULT_REPEATS if repeats is None else int(repeats)
    first = measure_ab(names, steps, seed, repeats, reference, current, progress=progress,
                       quick_more=quick_more)
    judged: dict[tuple[str, str, str], list[tg.Judgement]] = {}
    shares: dict[tuple[str, str, str], list[float]] = {}

    def record(ab_pass: Mapping) -> None:
        judge_ab_pass(ab_pass, threshold, alpha, min_share, judged)
        for (n, c), p in ab_pass.items():
            for sig in tg.SIGNALS:
                shares.setdefault((n, c, sig), []).append(
                    min(coverage(p["ref"])[sig], coverage(p["cur"])[sig]))

    record(first)
    passes = 1
    for k in range(1, max_passes):
        need = [(n, c) for n in names for c in CONTROLLERS if (n, c) in first
                and tg.pair_needs_another_pass({s: [j.verdict for j in judged[(n, c, s)]]
                                                for s in tg.SIGNALS})]
        if not need:
            break
        if progress is not None:
            progress(f"regress: A/B confirmation pass {k + 1}/{max_passes} (two fresh "
                     "processes): " + ", ".join(f"{n} / {c}" for n, c in need))
        try:
            again = measure_ab(names, steps, seed, repeats, reference, current, need, progress,
                               quick_more)
        except ReferenceUnusable as exc:
            raise RunFailedError(f"regress: an A/B confirmation pass failed: {exc}") from exc
        passes += 1
        record(again)
    return ab_rows(names, first, judged, shares, threshold, min_share), passes

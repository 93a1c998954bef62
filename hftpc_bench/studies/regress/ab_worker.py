"""The worker process of regress's A/B timing, and the calibration kernel every timing uses.

`ab.py` starts this file as a script in a fresh interpreter, with PYTHONPATH naming the code
to time: the reference checkout (A) or the current code (B). So it imports nothing of the
package it sits in: only the standard library, numpy, scipy and threadpoolctl, plus the
timed package's stable entry points, `hftpc_bench.spec.scenario.load_scenario`,
`hftpc_bench.loop.closed_loop.simulate_controller` and
`hftpc_bench.controllers.controller_names`. A reference that lacks them cannot be timed (the
gate then says so and falls back). The calibration kernel lives here so that both sides and
the in-process pass (measure.py imports it) time the very same code.

Protocol: one JSON object per line on stdin, one answer per line on the original stdout
(whatever the timed code prints goes to stderr): `hello` (where the package was imported
from), `load` (the scenarios), `run` (a calibration block, then one closed loop: its timing
columns), `quit`. An exception is answered as {"error": "..."}.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

CALIB_BLOCK = 40  # kernel timings per interleaved calibration block
CALIB_N = 120
CALIB_PY_LOOP = 1500
CALIB_DESCRIPTION = (f"scipy cho_factor/cho_solve + numpy solve of a fixed {CALIB_N}x{CALIB_N} "
                     f"SPD matrix plus a {CALIB_PY_LOOP}-iteration Python loop")
#: the timing columns a run returns (step_cpu_ms may be missing in an old reference)
TIMING_COLUMNS = ("step_ms", "step_cpu_ms", "solve_ms")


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


def _num(v: float) -> float | None:
    f = float(v)
    return f if math.isfinite(f) else None


class _Worker:
    """The state of one worker: the loaded scenarios and the calibration."""

    def __init__(self) -> None:
        self.calib: Calibration | None = None
        self.scenarios: dict = {}

    def hello(self, _msg: dict) -> dict:
        import hftpc_bench

        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(limits=1)  # BLAS and OpenMP, as the in-process pass
            threads = "1"
        except ImportError:  # pragma: no cover - threadpoolctl ships with scipy's stack
            threads = "unchanged (threadpoolctl not installed)"
        from hftpc_bench.controllers import controller_names

        controller_names()  # import every controller before anything is timed
        self.calib = Calibration()
        return {"package": os.path.dirname(os.path.abspath(hftpc_bench.__file__)),
                "python": sys.executable, "blas_threads": threads}

    def load(self, msg: dict) -> dict:
        from dataclasses import replace

        from hftpc_bench.spec.scenario import load_scenario

        hashes = {}
        for name, (path, steps, seed) in msg["scenarios"].items():
            sc = load_scenario(path)
            self.scenarios[name] = replace(sc, steps=int(steps), seed=int(seed))
            hashes[name] = getattr(sc, "content_hash", None)
        return {"content_hash": hashes}

    def run(self, msg: dict) -> dict:
        from hftpc_bench.loop.closed_loop import simulate_controller

        assert self.calib is not None, "hello first"
        sc = self.scenarios[msg["scenario"]]
        self.calib.block()
        calib_ms = self.calib.block_medians_ms[-1]
        c0, t0 = time.thread_time(), time.perf_counter()
        run = simulate_controller(sc, msg["controller"], steps=sc.steps, seed=sc.seed)
        wall = time.perf_counter() - t0
        n = int(run.steps_run)
        cols = run.columns
        out = {c: [_num(v) for v in np.asarray(cols[c][:n], float)] for c in TIMING_COLUMNS
               if c in cols}
        return {"calib_ms": calib_ms, "wall_s": wall,
                "cpu_share": (time.thread_time() - c0) / wall if wall > 0 else 1.0,
                "steps_run": n, "run_status": str(run.status),
                "status_seq": [str(s) for s in run.log.status[:n]], "columns": out}


def main() -> None:
    """Answer the parent's requests until `quit` or the end of stdin."""
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # the timed code's prints must not corrupt the answers
    sys.stdout = sys.stderr
    worker = _Worker()
    for line in sys.stdin:
        msg = json.loads(line)
        op = msg.get("op")
        if op == "quit":
            break
        try:
            res = getattr(worker, op)(msg)
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, which decides
            if isinstance(exc, KeyboardInterrupt):
                raise
            res = {"error": f"{type(exc).__name__}: {exc}"}
        answers.write(json.dumps(res, allow_nan=False) + "\n")


if __name__ == "__main__":
    main()

"""The closed loop's recorder: one typed `StepRecord` per step, appended in step order; the
recorder keeps them as preallocated columns (no per-step DataFrame or list work) and hands
the rows recorded so far out as a `StepLog` (evaluation/step_log.py), adding the signals
derived from them (the applied faults, the time, the warm-up row)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.model.records import Scenario

_SCALARS = ("solve_ms", "step_ms", "step_cpu_ms", "gamma", "certified", "residual", "plant_ms",
            "delay", "iterations", "failed", "fault_detected")
_OBJECTS = ("status", "solver_status", "error", "vertex_set", "gain")


class StepRecord(NamedTuple):
    """What one step of one closed loop recorded (a NamedTuple: built every step, cheaply)."""

    mode: int  # the plant's (true) mode: the largest of its mode weights
    mode_ctrl: int  # the mode the observer and the controller assumed
    y_true: np.ndarray  # (p,) the true output
    y_faulty: np.ndarray  # (p,) after the sensor faults
    y_meas: np.ndarray  # (p,) after the sensor faults and the measurement noise
    x: np.ndarray  # (n,) the true state at k
    x_hat: np.ndarray  # (n,) the estimate x(k|k)
    u: np.ndarray  # (m,) the controller's input
    u_eff: np.ndarray  # (m,) the input after the actuator faults
    fa_hat: np.ndarray  # (m,) the observer's actuator-fault estimate
    fs_hat: np.ndarray  # (p,) its sensor-fault estimate
    delay: int  # the state delay the plant applied at k
    solve_ms: float  # the solver's own time (NaN: none, or invalid)
    step_ms: float  # the whole controller step (wall)
    step_cpu_ms: float  # this thread's CPU time in the same interval
    plant_ms: float  # actuator faults and plant step
    gamma: float
    certified: float  # 1.0 / 0.0 / NaN (no certificate applies)
    residual: float  # the observer's residual
    iterations: int  # -1: not reported
    failed: bool  # no fresh usable solution
    fault_detected: bool  # the detector's flag
    status: object  # the step's status word
    solver_status: str | None  # the backend's own word
    error: str | None  # why the step failed (at most 500 characters)
    vertex_set: str
    gain: list[float] | None  # the applied feedback gain F, row-major


def gain_row(gain) -> list[float] | None:
    """The applied gain as a row-major list of Python floats (None: no gain)."""
    if gain is None:
        return None
    if type(gain) is np.ndarray and gain.dtype == np.float64:
        return gain.ravel().tolist()  # the same Python floats as float(v) of each
    return [float(v) for v in np.ravel(gain)]


class Recorder:
    """Up to `steps` StepRecords of one loop; `refs` the reference table (the row of step k
    is the reference at k)."""

    def __init__(self, steps: int, n: int, m: int, p: int, refs: np.ndarray,
                 Ts: float) -> None:
        self.refs, self.Ts, self.count = refs, Ts, 0
        self.cols: dict[str, np.ndarray] = {"mode": np.zeros(steps, dtype=np.int64),
                                            "mode_ctrl": np.zeros(steps, dtype=np.int64)}
        for name in ("solve_ms", "step_ms", "step_cpu_ms", "gamma", "certified", "residual",
                     "plant_ms"):
            self.cols[name] = np.full(steps, np.nan)
        self.cols["delay"] = np.zeros(steps, dtype=np.int64)
        self.cols["iterations"] = np.full(steps, -1, dtype=np.int64)
        self.cols["failed"] = np.zeros(steps, dtype=bool)
        self.cols["fault_detected"] = np.zeros(steps, dtype=bool)
        for name in _OBJECTS:
            self.cols[name] = np.empty(steps, dtype=object)
        self.sig = {key: np.empty((steps, size)) for key, size in
                    (("y_true", p), ("y_faulty", p), ("y_meas", p), ("x", n), ("x_hat", n),
                     ("u", m), ("u_eff", m), ("fa_hat", m), ("fs_hat", p))}
        # the columns in the record's field order, for `append`
        self._order = tuple(self.cols[f] if f in self.cols else self.sig[f]
                            for f in StepRecord._fields)

    def append(self, rec: StepRecord) -> None:
        """Record the next step (rows are in step order: the k-th call is step k). Written
        out field by field: a loop over the fields costs a third more per step."""
        k = self.count
        (mode, mode_ctrl, y_true, y_faulty, y_meas, x, x_hat, u, u_eff, fa_hat, fs_hat, delay,
         solve_ms, step_ms, step_cpu_ms, plant_ms, gamma, certified, residual, iterations,
         failed, fault_detected, status, solver_status, error, vertex_set, gain) = self._order
        (mode[k], mode_ctrl[k], y_true[k], y_faulty[k], y_meas[k], x[k], x_hat[k], u[k],
         u_eff[k], fa_hat[k], fs_hat[k], delay[k], solve_ms[k], step_ms[k], step_cpu_ms[k],
         plant_ms[k], gamma[k], certified[k], residual[k], iterations[k], failed[k],
         fault_detected[k], status[k], solver_status[k], error[k], vertex_set[k],
         gain[k]) = rec
        self.count = k + 1

    def log(self) -> StepLog:
        """The rows recorded so far as a StepLog (views of the recorder's arrays)."""
        return _step_log(self.cols, self.sig, self.count, self.refs, self.Ts)


def empty_log(sc: Scenario) -> StepLog:
    """The log of a loop that never ran: no rows, the channels and dtypes of one that did."""
    model = sc.model
    rec = Recorder(0, model.n, model.m, model.p, np.empty((0, len(model.tracked))), sc.Ts)
    return rec.log()


def _step_log(cols: dict[str, np.ndarray], sig: dict[str, np.ndarray], s: int,
              refs: np.ndarray, Ts: float) -> StepLog:
    """Rows 0..s-1, plus the signals derived from them: the applied faults, t, warm-up."""
    ks = np.arange(0, s)
    warmup = np.zeros(s, dtype=bool)
    if s:
        warmup[0] = True
    return StepLog(
        k=ks, t=ks * Ts, mode=cols["mode"][:s], mode_ctrl=cols["mode_ctrl"][:s],
        r=refs[:s], y=sig["y_meas"][:s], y_true=sig["y_true"][:s], x=sig["x"][:s],
        x_hat=sig["x_hat"][:s], u=sig["u"][:s],
        fa_true=sig["u_eff"][:s] - sig["u"][:s], fa_hat=sig["fa_hat"][:s],
        fs_true=sig["y_faulty"][:s] - sig["y_true"][:s], fs_hat=sig["fs_hat"][:s],
        **{name: cols[name][:s] for name in _SCALARS},
        warmup=warmup,
        **{name: cols[name][:s] for name in _OBJECTS})

"""The typed per-step record of one closed loop: what the metrics read, one array per signal.

The closed loop (loop/closed_loop.py) produces a `StepLog`; the metrics (summary.py) read
its arrays directly. The per-channel named columns of steps.parquet (x_0, x_1, ..., the
user-facing file format, README.md) are produced from it only when it is written
(`columns`, `frame`) and parsed back only when a file is read (`from_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from hftpc_bench.evaluation.signals import bool_array

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

#: the vector signals (field, column prefix), in steps.parquet's column order
VECTOR_SIGNALS: tuple[tuple[str, str], ...] = (
    ("r", "r"), ("y", "y"), ("y_true", "ytrue"), ("x", "x"), ("x_hat", "xhat"), ("u", "u"),
    ("fa_true", "fa_true"), ("fa_hat", "fa_hat"), ("fs_true", "fs_true"), ("fs_hat", "fs_hat"))


@dataclass(frozen=True)
class StepLog:
    """Rows 0..T-1 of one controller's closed loop; vector signals are (T, channels).

    Field order is steps.parquet's column order (each vector signal becomes its named
    per-channel columns there)."""

    k: np.ndarray  # (T,) int64 step index
    t: np.ndarray  # (T,) time, s
    mode: np.ndarray  # (T,) int64 the plant's (true) mode
    mode_ctrl: np.ndarray  # (T,) int64 the mode the observer/controller assumed
    r: np.ndarray  # (T, q) references of the tracked outputs
    y: np.ndarray  # (T, p) the measurement (faulty, noisy)
    y_true: np.ndarray  # (T, p) the true output
    x: np.ndarray  # (T, n) the true state
    x_hat: np.ndarray  # (T, n) the observer's estimate
    u: np.ndarray  # (T, m) the controller's input
    fa_true: np.ndarray  # (T, m) actuator fault, as applied
    fa_hat: np.ndarray  # (T, m) its estimate
    fs_true: np.ndarray  # (T, p) sensor fault, as applied
    fs_hat: np.ndarray  # (T, p) its estimate
    solve_ms: np.ndarray  # (T,) the solver's own time (NaN: no solver called)
    step_ms: np.ndarray  # (T,) the whole controller step
    step_cpu_ms: np.ndarray  # (T,) this thread's CPU time in the same interval
    gamma: np.ndarray  # (T,)
    certified: np.ndarray  # (T,) 1.0 / 0.0 / NaN (no certificate applies)
    residual: np.ndarray  # (T,) the observer's residual
    plant_ms: np.ndarray  # (T,) actuator faults and plant step
    delay: np.ndarray  # (T,) int64
    iterations: np.ndarray  # (T,) int64, -1: not reported
    failed: np.ndarray  # (T,) bool: no fresh usable solution
    fault_detected: np.ndarray  # (T,) bool
    warmup: np.ndarray  # (T,) bool: the untimed first row
    status: np.ndarray  # (T,) object: the step's status word (statuses.STATUS_GROUPS)
    solver_status: np.ndarray  # (T,) object: the backend's own word, or None
    error: np.ndarray  # (T,) object: why a step failed, or None
    vertex_set: np.ndarray  # (T,) object
    gain: np.ndarray  # (T,) object: the applied feedback gain F, row-major list, or None

    def __len__(self) -> int:
        return int(self.k.shape[0])

    def rows(self, start: int, stop: int) -> StepLog:
        """Rows start..stop-1 (views of the same arrays)."""
        return StepLog(**{f.name: getattr(self, f.name)[start:stop] for f in fields(self)})

    def columns(self) -> dict[str, np.ndarray]:
        """The steps.parquet columns (without `controller`): vector signals split into
        x_0, x_1, ... at write time."""
        vector = dict(VECTOR_SIGNALS)
        out: dict[str, np.ndarray] = {}
        for f in fields(self):
            a = getattr(self, f.name)
            if f.name in vector:
                for i in range(a.shape[1]):
                    out[f"{vector[f.name]}_{i}"] = a[:, i]
            else:
                out[f.name] = a
        return out

    def frame(self, controller: str) -> pd.DataFrame:
        """The steps.parquet layout of these rows, `controller` first."""
        import pandas as pd

        df = pd.DataFrame(self.columns())
        df.insert(0, "controller", controller)
        return df

    @classmethod
    def from_frame(cls, df: pd.DataFrame) -> StepLog:
        """Read one controller's rows of a steps table back (sorted by `k`); a column that
        is missing reads as "not recorded" (NaN, False, -1, None; y_true falls back to the
        measurement y). Only the file side parses the named columns."""
        if "k" in df.columns:
            df = df.sort_values("k", kind="stable")
        if "t" not in df.columns:
            raise ValueError("the steps table needs a column t")
        n = int(len(df))
        cols = list(df.columns)

        def vector(prefix: str) -> np.ndarray:
            names = _indexed(cols, f"{prefix}_")
            return (np.asarray(df[names], dtype=float) if names
                    else np.zeros((n, 0)))

        def column(name: str, dtype: Any, fill: Any) -> np.ndarray:
            if name in cols:
                if dtype is bool:
                    return bool_array(df[name])
                return np.asarray(df[name], dtype=dtype)
            return np.full(n, fill, dtype=dtype)

        data: dict[str, np.ndarray] = {prefix_field: vector(prefix)
                                       for prefix_field, prefix in VECTOR_SIGNALS}
        if not data["y_true"].shape[1]:
            data["y_true"] = data["y"]
        k = column("k", np.int64, 0) if "k" in cols else np.arange(n, dtype=np.int64)
        return cls(
            k=k, t=np.asarray(df["t"], dtype=float), mode=column("mode", np.int64, 0),
            mode_ctrl=column("mode_ctrl", np.int64, 0), **data,
            solve_ms=column("solve_ms", float, np.nan), step_ms=column("step_ms", float, np.nan),
            step_cpu_ms=column("step_cpu_ms", float, np.nan),
            gamma=column("gamma", float, np.nan), certified=column("certified", float, np.nan),
            residual=column("residual", float, np.nan), plant_ms=column("plant_ms", float, np.nan),
            delay=column("delay", np.int64, 0), iterations=column("iterations", np.int64, -1),
            failed=column("failed", bool, False),
            fault_detected=column("fault_detected", bool, False),
            warmup=column("warmup", bool, False), status=column("status", object, ""),
            solver_status=column("solver_status", object, None),
            error=column("error", object, None), vertex_set=column("vertex_set", object, ""),
            gain=column("gain", object, None))


def _indexed(columns: list[str], prefix: str) -> list[str]:
    """Columns named prefix + integer, in integer order (x_10 after x_9)."""
    out = []
    for c in columns:
        if c.startswith(prefix):
            tail = c[len(prefix):]
            if tail.isdigit():
                out.append((int(tail), c))
    return [c for _, c in sorted(out)]

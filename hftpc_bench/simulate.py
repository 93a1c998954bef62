"""The closed loop: for each controller the same plant, delays, faults, noise and seed.

Per step: measure (sensor faults, noise) -> observer -> fault detector -> controller (timed
as a whole; the solver's own time comes back in its result) -> actuator faults -> plant.
Rows are written into preallocated arrays (no per-step DataFrame work).
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .controllers import ControlContext, make_controller
from .errors import DesignError, HftpcError
from .faults import FaultInjector
from .models import Scenario
from .observers import AugmentedFaultObserver, FaultDetector
from .plants import make_plant
from .references import reference_table
from .switching import ModeSelector

#: test-only hook: "NAME=SECONDS[,NAME=SECONDS]" adds a sleep inside that controller's step,
#: so the regression gate's timing check can be exercised (never set in normal use)
SLEEP_HOOK_ENV = "HFTPC_BENCH_TEST_SLEEP"


@dataclass
class ControllerRun:
    """The recorded closed loop of one controller."""

    controller: str
    columns: dict[str, np.ndarray]
    steps_run: int
    status: str  # ok | diverged | failed | interrupted | timeout | design_failed
    describe: dict = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    message: str = ""
    wall_s: float = 0.0
    controller_s: float = 0.0
    plant_s: float = 0.0

    def frame(self):
        import pandas as pd

        data = {k: v[: self.steps_run] for k, v in self.columns.items()}
        df = pd.DataFrame(data)
        df.insert(0, "controller", self.controller)
        return df


class StopFlag:
    """Set from a signal handler to stop every loop cleanly after the current step."""

    def __init__(self) -> None:
        self.stopped = False
        self.reason = ""

    def set(self, reason: str = "interrupted") -> None:
        self.stopped = True
        self.reason = reason


def _sleep_hook(name: str) -> float:
    spec = os.environ.get(SLEEP_HOOK_ENV, "")
    for part in spec.split(","):
        if "=" in part:
            key, val = part.split("=", 1)
            if key.strip() == name:
                return float(val)
    return 0.0


def _allocate(sc: Scenario, steps: int) -> dict[str, np.ndarray]:
    n, m, p = sc.model.n, sc.model.m, sc.model.p
    q = len(sc.model.tracked)
    cols: dict[str, np.ndarray] = {"k": np.zeros(steps, dtype=np.int64), "t": np.zeros(steps),
                                   "mode": np.zeros(steps, dtype=np.int64),
                                   "mode_ctrl": np.zeros(steps, dtype=np.int64)}
    for prefix, size in (("r", q), ("y", p), ("ytrue", p), ("x", n), ("xhat", n), ("u", m),
                         ("fa_true", m), ("fa_hat", m), ("fs_true", p), ("fs_hat", p)):
        for i in range(size):
            cols[f"{prefix}_{i}"] = np.full(steps, np.nan)
    for name in ("solve_ms", "step_ms", "gamma", "certified", "residual", "plant_ms"):
        cols[name] = np.full(steps, np.nan)
    cols["delay"] = np.zeros(steps, dtype=np.int64)
    cols["iterations"] = np.full(steps, -1, dtype=np.int64)
    cols["failed"] = np.zeros(steps, dtype=bool)
    cols["fault_detected"] = np.zeros(steps, dtype=bool)
    cols["warmup"] = np.zeros(steps, dtype=bool)
    cols["status"] = np.empty(steps, dtype=object)
    cols["solver_status"] = np.empty(steps, dtype=object)  # the backend's own word, if any
    cols["error"] = np.empty(steps, dtype=object)  # why a step failed (exception text etc.)
    cols["vertex_set"] = np.empty(steps, dtype=object)
    cols["gain"] = np.empty(steps, dtype=object)  # the applied feedback gain F, row-major
    return cols


def simulate_controller(sc: Scenario, name: str, *, steps: int | None = None,
                        seed: int | None = None, stop: StopFlag | None = None,
                        progress: Callable[[int], None] | None = None,
                        max_wall_s: float | None = None) -> ControllerRun:
    """One closed loop of controller `name` on the scenario's plant. Never raises for a
    solver or numerical problem: those are recorded in the rows and the run's status."""
    steps = sc.steps if steps is None else int(steps)
    seed = sc.seed if seed is None else int(seed)
    model = sc.model
    n, m, p = model.n, model.m, model.p
    plant_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
    plant_rng = np.random.default_rng(plant_ss)
    meas_noise = np.random.default_rng(noise_ss).normal(size=(steps, p)) * sc.noise.measurement_std
    cols = _allocate(sc, steps)
    t_start = time.perf_counter()
    try:
        controller = make_controller(name, sc)
        observer = AugmentedFaultObserver(model, sc.observer, np.asarray(sc.x0_hat))
    except DesignError as exc:
        return ControllerRun(name, cols, 0, "design_failed", {}, [], str(exc))
    except HftpcError:
        raise  # an unknown name or an invalid setting: the caller's input error
    except Exception as exc:  # noqa: BLE001 - a numerical failure at design time is a result
        return ControllerRun(name, cols, 0, "design_failed", {}, [],
                             f"design raised {type(exc).__name__}: {exc}")
    describe = controller.describe() if hasattr(controller, "describe") else {}
    plant = make_plant(sc, plant_rng)
    plant.reset(np.asarray(sc.x0))
    injector = FaultInjector(sc.faults, m, p)
    selector = ModeSelector(model.switching, len(model.modes))
    est_kind = sc.observer.estimate
    detector = FaultDetector(sc.observer.detection_threshold, sc.observer.detection_hold)
    horizon = max(sc.qp_mpc.horizon, 1)
    refs = reference_table(sc.references, model.switching, sc.Ts, steps + horizon)
    d_max = model.delay.d_max
    x = np.array(sc.x0, float)
    x_hat = np.array(sc.x0_hat, float)
    x_hist: deque[np.ndarray] = deque([x_hat] * (d_max + 1), maxlen=d_max + 1)
    u_prev = np.zeros(m)
    sleep_s = _sleep_hook(name)
    events: list[dict] = []
    status, message = "ok", ""
    ctrl_total = plant_total = 0.0
    was_detected = False
    k = 0
    for k in range(steps):
        if stop is not None and stop.stopped:
            status, message = "interrupted", stop.reason
            break
        if max_wall_s is not None and time.perf_counter() - t_start > max_wall_s:
            status, message = "timeout", f"run-level wall-clock limit of {max_wall_s:g} s reached"
            break
        t = k * sc.Ts
        y_true = plant.output(x, k)
        y_faulty = injector.sense(y_true, t)
        y_meas = y_faulty + meas_noise[k]
        w_plant = plant.mode_weights(x, k)
        w_prior = selector.weights(t, x_hat, y_meas)
        est = observer.step(y_meas, u_prev, k, w_prior)
        x_hat = est.x_hat
        w_ctrl = selector.weights(t, x_hat, y_meas)
        f_watch = est.fa_hat if est_kind == "actuator" else est.fs_hat
        detected = detector.step(f_watch, k) if est_kind != "none" else False
        if detected and not was_detected:
            events.append({"k": k, "t": t, "event": "fault_detected"})
            was_detected = True
        x_hist.appendleft(x_hat)
        ctx = ControlContext(k, t, x_hat, np.array(x_hist), est.fa_hat, est.fs_hat, w_ctrl,
                             refs[k], refs[k:k + horizon], detected, u_prev)
        t0 = time.perf_counter()
        try:
            res = controller.step(ctx)
            if sleep_s:
                time.sleep(sleep_s)
            u = np.asarray(res.u, float).reshape(m)
        except HftpcError as exc:  # a controller's own documented failure: recorded
            status, message = "failed", str(exc)
            events.append({"k": k, "t": t, "event": "controller_error"})
            break
        except Exception as exc:  # noqa: BLE001 - an unexpected one is recorded too, not lost
            status, message = "failed", f"controller step {k} raised {type(exc).__name__}: {exc}"
            events.append({"k": k, "t": t, "event": "controller_error"})
            break
        t1 = time.perf_counter()
        if res.info.get("event"):
            events.append({"k": k, "t": t, "event": res.info["event"]})
        u_eff = injector.actuate(u, t)
        x_next = plant.step(x, u_eff, k)
        t2 = time.perf_counter()
        ctrl_total += t1 - t0
        plant_total += t2 - t1
        # record step k
        cols["k"][k] = k
        cols["t"][k] = t
        cols["mode"][k] = int(np.argmax(w_plant))
        cols["mode_ctrl"][k] = int(np.argmax(w_ctrl))
        for i in range(len(refs[k])):
            cols[f"r_{i}"][k] = refs[k][i]
        for i in range(p):
            cols[f"y_{i}"][k] = y_meas[i]
            cols[f"ytrue_{i}"][k] = y_true[i]
            cols[f"fs_true_{i}"][k] = y_faulty[i] - y_true[i]
            cols[f"fs_hat_{i}"][k] = est.fs_hat[i]
        for i in range(n):
            cols[f"x_{i}"][k] = x[i]
            cols[f"xhat_{i}"][k] = x_hat[i]
        for i in range(m):
            cols[f"u_{i}"][k] = u[i]
            cols[f"fa_true_{i}"][k] = u_eff[i] - u[i]
            cols[f"fa_hat_{i}"][k] = est.fa_hat[i]
        cols["delay"][k] = int(plant.delays[k])
        cols["solve_ms"][k] = res.solve_time_s * 1e3
        cols["step_ms"][k] = (t1 - t0) * 1e3
        cols["plant_ms"][k] = (t2 - t1) * 1e3
        cols["gamma"][k] = res.gamma
        cols["certified"][k] = np.nan if res.certified is None else float(res.certified)
        cols["residual"][k] = est.residual
        cols["iterations"][k] = res.iterations
        cols["failed"][k] = res.failed
        cols["fault_detected"][k] = detected
        cols["warmup"][k] = k == 0
        cols["status"][k] = res.status
        info = res.info if isinstance(res.info, dict) else {}
        word = info.get("solver_status") or info.get("backend_status")
        cols["solver_status"][k] = None if word is None else str(word)
        cols["error"][k] = str(info["error"])[:500] if info.get("error") else None
        cols["vertex_set"][k] = res.vertex_set
        gain = res.info.get("F")
        cols["gain"][k] = None if gain is None else [float(v) for v in np.ravel(gain)]
        if progress is not None:
            progress(1)
        x = x_next
        u_prev = u
        if not np.all(np.isfinite(x)) or float(np.linalg.norm(x)) > sc.plant.x_max:
            status = "diverged"
            message = (f"state diverged at step {k + 1} (||x|| = {np.linalg.norm(x):.3g} > "
                       f"{sc.plant.x_max:g} or not finite)")
            events.append({"k": k + 1, "t": (k + 1) * sc.Ts, "event": "diverged"})
            k += 1
            break
    else:
        k = steps
    steps_run = k
    if status == "ok" and steps_run and cols["failed"][:steps_run].all():
        status = "failed"
        message = "no step had a usable solution"
    return ControllerRun(name, cols, steps_run, status, describe, events, message,
                         time.perf_counter() - t_start, ctrl_total, plant_total)

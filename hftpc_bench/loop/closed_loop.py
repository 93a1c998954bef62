"""The closed loop: for each controller the same plant, delays, faults, noise and seed.

Per step: measure (sensor faults, noise) -> observer -> fault detector -> controller (timed
as a whole; the solver's own time comes back in its result) -> actuator faults -> plant.
Rows are written into preallocated arrays (no per-step DataFrame work): the vector signals
as one row per step, split into the named columns (x_0, x_1, ...) once after the loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hftpc_bench.controllers import ControlContext
from hftpc_bench.controllers.base import Controller
from hftpc_bench.controllers.registry import make_controller, preview_steps
from hftpc_bench.errors import DesignError, HftpcError
from hftpc_bench.estimation.observer import AugmentedFaultObserver, FaultDetector
from hftpc_bench.model.records import Scenario
from hftpc_bench.model.references import reference_table
from hftpc_bench.model.switching import ModeSelector
from hftpc_bench.world.faults import FaultInjector
from hftpc_bench.world.plants import make_plant


@dataclass
class ControllerRun:
    """The recorded closed loop of one controller.

    Wall-time partition (perf_counter, seconds), summing to at most `wall_s`:

    * `design_s`: building the controller and the observer and reading the controller's
      `describe()` (its design facts), once before the loop (read again after it, for
      the run's counters, as harness time);
    * `observer_s`: the fault-estimation part of the control scheme, per step: the mode
      selection for the observer and the controller, the observer step, the fault detector;
    * `controller_s`: the controller steps (`controller.step`, as the `step_ms` column;
      `step_cpu_ms` is this thread's CPU time in the same interval, less than `step_ms`
      when the step was preempted by other processes);
    * `plant_s`: the plant side: building the plant, its fault injector and the random
      streams (delays, parameters, measurement noise), then per step the true output, sensor
      faults and measurement noise, the true mode weights, actuator faults and the plant
      step (the `plant_ms` column records the last two per step);
    * `flush_s`: handing the rows to `flush` while the loop runs (`run`'s steps.partial/);
    * the rest, `harness_s`, is the harness: setup (columns, reference table), building each
      step's context, recording, the progress callback, the divergence check.

    `wall_s` runs from the call to the return, so it includes all of these.
    """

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
    design_s: float = 0.0
    observer_s: float = 0.0
    flush_s: float = 0.0  # handing rows to `flush` while the loop runs (the run directory's)

    @property
    def harness_s(self) -> float:
        """wall - design - controller - observer - plant - flush (never below 0)."""
        return max(0.0, self.wall_s - self.design_s - self.controller_s - self.observer_s
                   - self.plant_s - self.flush_s)

    def frame(self):
        return rows_frame(self.controller, self.columns, 0, self.steps_run)


def rows_frame(controller: str, columns: dict[str, np.ndarray], start: int, stop: int):
    """Rows start..stop-1 of a closed loop's columns as a DataFrame (the steps.parquet layout)."""
    import pandas as pd

    df = pd.DataFrame({k: v[start:stop] for k, v in columns.items()})
    df.insert(0, "controller", controller)
    return df


#: a running loop hands its new rows to `flush` after FLUSH_STEPS steps or FLUSH_SECONDS
#: seconds, whichever comes first, but not again within FLUSH_MIN_SECONDS (a flush writes a
#: parquet file, ~10-40 ms: a loop of 0.1 ms steps would otherwise spend most of its time
#: flushing). A killed run keeps what was flushed.
FLUSH_STEPS = 200
FLUSH_SECONDS = 2.0
FLUSH_MIN_SECONDS = 0.5


class StopFlag:
    """Set from a signal handler to stop every loop cleanly after the current step."""

    def __init__(self) -> None:
        self.stopped = False
        self.reason = ""

    def set(self, reason: str = "interrupted") -> None:
        self.stopped = True
        self.reason = reason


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
    for name in ("solve_ms", "step_ms", "step_cpu_ms", "gamma", "certified", "residual",
                 "plant_ms"):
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
                        max_wall_s: float | None = None,
                        flush: Callable[[int, int, dict], None] | None = None,
                        controller: Controller | None = None) -> ControllerRun:
    """One closed loop of controller `name` on the scenario's plant. Never raises for a
    solver or numerical problem: those are recorded in the rows and the run's status.

    The run's wall time is partitioned (see ControllerRun): design, observer, controller,
    plant and the rest (the harness: setup, context building, recording, progress).

    `flush(start, stop, columns)`, if given, receives rows start..stop-1 every FLUSH_STEPS
    steps or FLUSH_SECONDS seconds while the loop runs (harness time); the rows are the final
    ones (the same split as after the loop).

    `controller`, if given, is used instead of building controller `name` from the registry
    (tests and studies that wrap or instrument one)."""
    perf = time.perf_counter
    t_start = perf()
    steps = sc.steps if steps is None else int(steps)
    seed = sc.seed if seed is None else int(seed)
    model = sc.model
    n, m, p = model.n, model.m, model.p
    plant_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
    plant_rng = np.random.default_rng(plant_ss)
    meas_noise = np.random.default_rng(noise_ss).normal(size=(steps, p)) * sc.noise.measurement_std
    plant_setup_s = perf() - t_start  # the simulated world's random streams: plant side
    cols = _allocate(sc, steps)
    t_design = perf()
    try:
        if controller is None:
            controller = make_controller(name, sc)
        observer = AugmentedFaultObserver(model, sc.observer, np.asarray(sc.x0_hat))
    except DesignError as exc:
        t_end = perf()
        return ControllerRun(name, cols, 0, "design_failed", {}, [], str(exc),
                             wall_s=t_end - t_start, design_s=t_end - t_design)
    except HftpcError:
        raise  # an unknown name or an invalid setting: the caller's input error
    except Exception as exc:  # noqa: BLE001 - a numerical failure at design time is a result
        t_end = perf()
        return ControllerRun(name, cols, 0, "design_failed", {}, [],
                             f"design raised {type(exc).__name__}: {exc}",
                             wall_s=t_end - t_start, design_s=t_end - t_design)
    describe = controller.describe() if hasattr(controller, "describe") else {}
    design_s = perf() - t_design
    t_plant = perf()
    plant = make_plant(sc, plant_rng)
    plant.reset(np.asarray(sc.x0))
    injector = FaultInjector(sc.faults, m, p)
    plant_setup_s += perf() - t_plant
    selector = ModeSelector(model.switching, len(model.modes))
    est_kind = sc.observer.estimate
    watch_fa = est_kind == "actuator"
    detect = est_kind != "none"
    detector = FaultDetector(sc.observer.detection_threshold, sc.observer.detection_hold)
    # the preview r(k..k+N): the N samples beyond k that this controller reads, and r(k)
    preview_len = preview_steps(sc, name) + 1
    refs = reference_table(sc.references, model.switching, sc.Ts, steps + preview_len)
    Ts = sc.Ts
    x_max = sc.plant.x_max
    inf = math.inf
    d_max = model.delay.d_max
    D = d_max + 1
    x = np.array(sc.x0, float)
    x_hat = np.array(sc.x0_hat, float)
    # x_hat of step k goes to row steps-1-k of `hist` below the d_max rows of x_hat(0|-1), so
    # rows j..j+d_max (j = steps-1-k) are [x(k), x(k-1), ..., x(k-d_max)], newest first. The
    # controller gets a fresh copy each step (a controller or a caller recording contexts
    # may keep it); `hist` itself is never handed out.
    hist = np.empty((steps + D, n))
    hist[steps:] = x_hat
    u_prev = np.zeros(m)
    # the vector signals, one row per step; split into the named columns after the loop
    sig = {key: np.empty((steps, size)) for key, size in
           (("ytrue", p), ("yfaulty", p), ("x", n), ("u", m), ("ueff", m),
            ("fa_hat", m), ("fs_hat", p))}
    YT, YF, X, U, UE, FAH, FSH = sig.values()
    mode_col, mode_ctrl_col = cols["mode"], cols["mode_ctrl"]
    delay_col, delays = cols["delay"], plant.delays
    solve_col, step_col, plant_col = cols["solve_ms"], cols["step_ms"], cols["plant_ms"]
    step_cpu_col, cpu = cols["step_cpu_ms"], time.thread_time
    gamma_col, cert_col, resid_col = cols["gamma"], cols["certified"], cols["residual"]
    iter_col, failed_col, det_col = cols["iterations"], cols["failed"], cols["fault_detected"]
    status_col, word_col, error_col = cols["status"], cols["solver_status"], cols["error"]
    vset_col, gain_col = cols["vertex_set"], cols["gain"]
    ndarray, float64 = np.ndarray, np.dtype(np.float64)
    events: list[dict] = []
    status, message = "ok", ""
    ctrl_total = obs_total = 0.0
    plant_total = plant_setup_s
    was_detected = False
    flushed, next_flush = 0, perf() + FLUSH_SECONDS
    flush_total, flush_after = 0.0, perf() + FLUSH_MIN_SECONDS
    k = 0
    for k in range(steps):
        if stop is not None and stop.stopped:
            status, message = "interrupted", stop.reason
            break
        if max_wall_s is not None and perf() - t_start > max_wall_s:
            status, message = "timeout", f"run-level wall-clock limit of {max_wall_s:g} s reached"
            break
        t = k * Ts
        ta = perf()
        y_true = plant.output(x, k)
        y_faulty = injector.sense(y_true, t)
        y_meas = y_faulty + meas_noise[k]
        w_plant = plant.mode_weights(x, k)
        tb = perf()
        w_prior = selector.weights(t, x_hat, y_meas)
        est = observer.step(y_meas, u_prev, k, w_prior)
        x_hat = est.x_hat
        w_ctrl = selector.weights(t, x_hat, y_meas)
        detected = detector.step(est.fa_hat if watch_fa else est.fs_hat, k) if detect else False
        tc = perf()
        if detected and not was_detected:
            events.append({"k": k, "t": t, "event": "fault_detected"})
            was_detected = True
        j = steps - 1 - k
        hist[j] = x_hat
        ctx = ControlContext(k, t, x_hat, hist[j:j + D].copy(), est.fa_hat, est.fs_hat, w_ctrl,
                             refs[k], refs[k:k + preview_len], detected, u_prev)
        t0, c0 = perf(), cpu()
        try:
            res = controller.step(ctx)
            u = np.asarray(res.u, float).reshape(m)
        except HftpcError as exc:  # a controller's own documented failure: recorded
            status, message = "failed", str(exc)
            events.append({"k": k, "t": t, "event": "controller_error"})
            break
        except Exception as exc:  # noqa: BLE001 - an unexpected one is recorded too, not lost
            status, message = "failed", f"controller step {k} raised {type(exc).__name__}: {exc}"
            events.append({"k": k, "t": t, "event": "controller_error"})
            break
        t1, c1 = perf(), cpu()
        info = res.info
        if info.get("event"):
            events.append({"k": k, "t": t, "event": info["event"]})
        u_eff = injector.actuate(u, t)
        x_next = plant.step(x, u_eff, k)
        t2 = perf()
        ctrl_total += t1 - t0
        plant_total += (t2 - t1) + (tb - ta)
        obs_total += tc - tb
        # record step k (the vector signals as rows; see _split)
        mode_col[k] = w_plant.argmax()
        mode_ctrl_col[k] = w_ctrl.argmax()
        YT[k] = y_true
        YF[k] = y_faulty
        FSH[k] = est.fs_hat
        X[k] = x
        U[k] = u
        UE[k] = u_eff
        FAH[k] = est.fa_hat
        delay_col[k] = delays[k]
        solve_col[k] = res.solve_time_s * 1e3
        step_col[k] = (t1 - t0) * 1e3
        step_cpu_col[k] = (c1 - c0) * 1e3  # this thread's CPU time: < step_ms if preempted
        plant_col[k] = (t2 - t1) * 1e3
        gamma_col[k] = res.gamma
        cert_col[k] = np.nan if res.certified is None else float(res.certified)
        resid_col[k] = est.residual
        iter_col[k] = res.iterations
        failed_col[k] = res.failed
        det_col[k] = detected
        status_col[k] = res.status
        if not isinstance(info, dict):
            info = {}
        word = info.get("solver_status") or info.get("backend_status")
        word_col[k] = None if word is None else str(word)
        error_col[k] = str(info["error"])[:500] if info.get("error") else None
        vset_col[k] = res.vertex_set
        gain = res.info.get("F")
        if gain is None:
            gain_col[k] = None
        elif type(gain) is ndarray and gain.dtype == float64:
            gain_col[k] = gain.ravel().tolist()  # the same Python floats as float(v) of each
        else:
            gain_col[k] = [float(v) for v in np.ravel(gain)]
        if progress is not None:
            progress(1)
        if flush is not None and (t2 >= next_flush or (
                k + 1 - flushed >= FLUSH_STEPS and t2 >= flush_after)):
            _split(cols, k + 1, sig, hist, refs, meas_noise, Ts, start=flushed)
            flush(flushed, k + 1, cols)
            flushed, t3 = k + 1, perf()
            flush_total += t3 - t2
            next_flush, flush_after = t3 + FLUSH_SECONDS, t3 + FLUSH_MIN_SECONDS
        x = x_next
        u_prev = u
        # ||x|| as np.linalg.norm computes it (sqrt of x.x); a finite norm <= x_max implies a
        # finite state, anything else is decided by the full check
        nrm = math.sqrt(x.dot(x))
        if not (nrm < inf and nrm <= x_max) and (
                not np.all(np.isfinite(x)) or float(np.linalg.norm(x)) > x_max):
            status = "diverged"
            message = (f"state diverged at step {k + 1} (||x|| = {np.linalg.norm(x):.3g} > "
                       f"{x_max:g} or not finite)")
            events.append({"k": k + 1, "t": (k + 1) * Ts, "event": "diverged"})
            k += 1
            break
    else:
        k = steps
    steps_run = k
    _split(cols, steps_run, sig, hist, refs, meas_noise, Ts)
    if status == "ok" and steps_run and cols["failed"][:steps_run].all():
        status = "failed"
        message = "no step had a usable solution"
    if hasattr(controller, "describe"):  # again: the counters of the run (rebuilds, ...)
        describe = controller.describe()
    return ControllerRun(name, cols, steps_run, status, describe, events, message,
                         perf() - t_start, ctrl_total, plant_total, design_s, obs_total,
                         flush_total)


def _split(cols: dict[str, np.ndarray], steps_run: int, sig: dict[str, np.ndarray],
           hist: np.ndarray, refs: np.ndarray, meas_noise: np.ndarray, Ts: float,
           start: int = 0) -> None:
    """The recorded rows start..steps_run-1 into the named per-channel columns (x_0, x_1,
    ...); the rows after them keep their initial values, as if written step by step."""
    a, s = start, steps_run
    if s <= a:
        return
    steps = len(cols["k"])
    ks = np.arange(a, s)
    cols["k"][a:s] = ks
    cols["t"][a:s] = ks * Ts
    if a == 0:
        cols["warmup"][0] = True
    derived = {"y": sig["yfaulty"][a:s] + meas_noise[a:s],  # as y_meas was formed in the loop
               "fs_true": sig["yfaulty"][a:s] - sig["ytrue"][a:s],
               "fa_true": sig["ueff"][a:s] - sig["u"][a:s],
               "xhat": hist[steps - s:steps - a][::-1],
               "r": refs[a:s]}
    for prefix, rows in (("r", derived["r"]), ("y", derived["y"]), ("ytrue", sig["ytrue"][a:s]),
                         ("x", sig["x"][a:s]), ("xhat", derived["xhat"]), ("u", sig["u"][a:s]),
                         ("fa_true", derived["fa_true"]), ("fa_hat", sig["fa_hat"][a:s]),
                         ("fs_true", derived["fs_true"]), ("fs_hat", sig["fs_hat"][a:s])):
        for i in range(rows.shape[1]):
            cols[f"{prefix}_{i}"][a:s] = rows[:, i]

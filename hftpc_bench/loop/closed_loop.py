"""The closed loop: for each controller the same plant, delays, faults, noise and seed.

Per step: measure (sensor faults, noise) -> observer -> fault detector -> controller (timed
as a whole; the solver's own time comes back in its result) -> actuator faults -> plant.
Rows are written into preallocated arrays (no per-step DataFrame work), one row per step,
and handed out as a typed `StepLog` (evaluation/step_log.py); the named columns of
steps.parquet (x_0, x_1, ...) are made from it only when it is written.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hftpc_bench.controllers import ControlContext
from hftpc_bench.controllers.base import Controller, ControllerInfo, DesignFacts
from hftpc_bench.controllers.registry import make_controller, preview_steps
from hftpc_bench.errors import DesignError, HftpcError, RunFailedError
from hftpc_bench.estimation.observer import AugmentedFaultObserver, FaultDetector
from hftpc_bench.evaluation.run_events import RunEvent
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.loop.watchdog import StepOverBudget, WallWatchdog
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
    log: StepLog  # the steps_run recorded rows
    steps_run: int
    status: str  # ok | diverged | failed | interrupted | timeout | design_failed
    describe: DesignFacts = field(default_factory=DesignFacts)  # the controller's describe()
    info: ControllerInfo | None = None  # None: the design failed (no controller)
    events: list[RunEvent] = field(default_factory=list)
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

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """The recorded rows as steps.parquet's named columns (x_0, x_1, ...)."""
        return self.log.columns()

    def frame(self):
        """The recorded rows as a DataFrame (the steps.parquet layout)."""
        return self.log.frame(self.controller)


def rows_frame(controller: str, log: StepLog, start: int, stop: int):
    """Rows start..stop-1 of a closed loop's log as a DataFrame (the steps.parquet layout)."""
    return log.rows(start, stop).frame(controller)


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
        """The first reason is kept: a second or third signal does not rename the stop."""
        if not self.stopped:
            self.reason = reason
        self.stopped = True


def _allocate(steps: int) -> dict[str, np.ndarray]:
    """The per-step scalar columns, preallocated (the vector signals are allocated in the
    loop; see _log)."""
    cols: dict[str, np.ndarray] = {"mode": np.zeros(steps, dtype=np.int64),
                                   "mode_ctrl": np.zeros(steps, dtype=np.int64)}
    for name in ("solve_ms", "step_ms", "step_cpu_ms", "gamma", "certified", "residual",
                 "plant_ms"):
        cols[name] = np.full(steps, np.nan)
    cols["delay"] = np.zeros(steps, dtype=np.int64)
    cols["iterations"] = np.full(steps, -1, dtype=np.int64)
    cols["failed"] = np.zeros(steps, dtype=bool)
    cols["fault_detected"] = np.zeros(steps, dtype=bool)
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
                        flush: Callable[[int, int, StepLog], None] | None = None,
                        controller: Controller | None = None) -> ControllerRun:
    """One closed loop of controller `name` on the scenario's plant. Never raises for a
    solver or numerical problem: those are recorded in the rows and the run's status.

    The run's wall time is partitioned (see ControllerRun): design, observer, controller,
    plant and the rest (the harness: setup, context building, recording, progress).

    `flush(start, stop, log)`, if given, receives the log of the rows so far every
    FLUSH_STEPS steps or FLUSH_SECONDS seconds while the loop runs (harness time), to write
    rows start..stop-1 (`rows_frame`); the rows are the final ones.

    `controller`, if given, is used instead of building controller `name` from the registry
    (tests and studies that wrap or instrument one)."""
    with WallWatchdog(max_wall_s) as dog:  # --max-wall holds inside a hung step too
        try:
            return _simulate(sc, name, steps=steps, seed=seed, stop=stop, progress=progress,
                             max_wall_s=max_wall_s, flush=flush, controller=controller,
                             dog=dog)
        except SystemExit as exc:  # a plugin plant or observer: the run fails, named
            raise RunFailedError(f"{name}: a plugin called sys.exit({exc.code!r}) outside the "
                                 "controller step (in the plant or a plugin's other code)") \
                from None


def _simulate(sc: Scenario, name: str, *, steps: int | None, seed: int | None,
              stop: StopFlag | None, progress: Callable[[int], None] | None,
              max_wall_s: float | None, flush: Callable[[int, int, StepLog], None] | None,
              controller: Controller | None, dog: WallWatchdog) -> ControllerRun:
    """simulate_controller's loop, with the wall budget's watchdog running."""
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
    cols = _allocate(steps)
    t_design = perf()
    try:
        if controller is None:
            controller = make_controller(name, sc)
        else:  # an instance may have run before: start it from its designed state
            controller.reset()
        obs = sc.observer_of(name)  # this loop's own observer and detector, of its design
        observer = AugmentedFaultObserver(model, obs, np.asarray(sc.x0_hat))
    except DesignError as exc:
        t_end = perf()
        return ControllerRun(name, _empty_log(sc), 0, "design_failed", DesignFacts(), None, [],
                             str(exc), wall_s=t_end - t_start, design_s=t_end - t_design)
    except HftpcError:
        raise  # an unknown name or an invalid setting: the caller's input error
    except (Exception, SystemExit, KeyboardInterrupt) as exc:  # noqa: BLE001 - a result
        t_end = perf()
        why = f"design raised {_raised(exc)}"
        if isinstance(exc, KeyboardInterrupt):
            if stop is not None:
                stop.set("KeyboardInterrupt while designing " + name)
            return ControllerRun(name, _empty_log(sc), 0, "interrupted", DesignFacts(), None,
                                 [], why, wall_s=t_end - t_start, design_s=t_end - t_design)
        return ControllerRun(name, _empty_log(sc), 0, "design_failed", DesignFacts(), None, [], why,
                             wall_s=t_end - t_start, design_s=t_end - t_design)
    describe = _guard(lambda: DesignFacts.of(controller.describe()), DesignFacts())
    design_s = perf() - t_design
    t_plant = perf()
    plant = make_plant(sc, plant_rng)
    plant.reset(np.asarray(sc.x0))
    injector = FaultInjector(sc.faults, m, p)
    plant_setup_s += perf() - t_plant
    selector = ModeSelector(model.switching, len(model.modes))
    est_kind = obs.estimate
    watch_fa = est_kind == "actuator"
    detect = est_kind != "none"
    detector = FaultDetector(obs.detection_threshold, obs.detection_hold)
    # fault_accommodation "none": this loop's observer and detector run as designed (the
    # rows record them), the controller is handed f_hat = 0 and no detection
    blind = accommodation_of(sc, name) == "none"
    no_fa, no_fs = np.zeros(m), np.zeros(p)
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
    events: list[RunEvent] = []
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
            events.append(RunEvent("fault_detected", k, t))
            was_detected = True
        j = steps - 1 - k
        hist[j] = x_hat
        if blind:
            ctx = ControlContext(k, t, x_hat, hist[j:j + D].copy(), no_fa.copy(), no_fs.copy(),
                                 w_ctrl, refs[k], refs[k:k + preview_len], False, u_prev)
        else:
            ctx = ControlContext(k, t, x_hat, hist[j:j + D].copy(), est.fa_hat, est.fs_hat,
                                 w_ctrl, refs[k], refs[k:k + preview_len], detected, u_prev)
        t0, c0 = perf(), cpu()
        try:
            with dog.step():
                res = controller.step(ctx)
            u = np.asarray(res.u, float).reshape(m)
        except HftpcError as exc:  # a controller's own documented failure: recorded
            status, message = "failed", str(exc)
            events.append(RunEvent("controller_error", k, t))
            break
        except StepOverBudget:  # the watchdog stopped a step that overran the budget
            status, message = "timeout", (f"run-level wall-clock limit of {max_wall_s:g} s "
                                          f"reached inside step {k} (stopped after "
                                          f"{perf() - t0:.3g} s in the controller)")
            events.append(RunEvent("step_over_budget", k, t))
            break
        except KeyboardInterrupt:  # Ctrl-C, or a plugin raising it: stop the whole run
            status, message = "interrupted", f"KeyboardInterrupt in step {k} of {name}"
            if stop is not None:
                stop.set(message)
            break
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - unexpected: recorded, not lost
            status, message = "failed", f"controller step {k} raised {_raised(exc)}"
            events.append(RunEvent("controller_error", k, t))
            break
        t1, c1 = perf(), cpu()
        if res.event:
            events.append(RunEvent(res.event, k, t))
        u_eff = injector.actuate(u, t)
        x_next = plant.step(x, u_eff, k)
        t2 = perf()
        ctrl_total += t1 - t0
        plant_total += (t2 - t1) + (tb - ta)
        obs_total += tc - tb
        # record step k (the vector signals as rows; see _log)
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
        solve_col[k] = _solve_ms(res.solve_time_s, k, events)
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
        word = res.solver_status
        word_col[k] = None if word is None else str(word)
        error_col[k] = str(res.error)[:500] if res.error else None
        vset_col[k] = res.vertex_set
        gain = res.gain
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
            flush(flushed, k + 1, _log(cols, k + 1, sig, hist, refs, meas_noise, Ts))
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
            events.append(RunEvent("diverged", k + 1, (k + 1) * Ts))
            k += 1
            break
    else:
        k = steps
    steps_run = k
    log = _log(cols, steps_run, sig, hist, refs, meas_noise, Ts)
    if status == "ok" and steps_run and log.failed.all():
        status = "failed"
        message = "no step had a usable solution"
    # again: the counters of the run (rebuilds, ...); a plugin failing here loses nothing
    describe = _guard(lambda: DesignFacts.of(controller.describe()), describe)
    return ControllerRun(name, log, steps_run, status, describe,
                         _guard(controller.info, None), events,
                         message,
                         perf() - t_start, ctrl_total, plant_total, design_s, obs_total,
                         flush_total)


def accommodation_of(sc: Scenario, name: str) -> str:
    """Controller `name`'s `fault_accommodation` ("estimate" for a controller the scenario
    has no settings of: an injected one)."""
    if name not in sc.controller_settings:
        return "estimate"
    return str(getattr(sc.settings_of(name), "fault_accommodation", "estimate"))


def _raised(exc: BaseException) -> str:
    """What a controller raised, for the run's message (sys.exit named as such)."""
    if isinstance(exc, SystemExit):
        return f"SystemExit (the controller called sys.exit({exc.code!r}))"
    return f"{type(exc).__name__}: {str(exc)[:300]}"


def _guard(fn: Callable, default):
    try:
        return fn()
    except (Exception, SystemExit):  # noqa: BLE001 - the steps matter more than a counter
        return default


def _solve_ms(solve_time_s, k: int, events: list[RunEvent]) -> float:
    """The controller's own solve time in ms; a negative, non-finite or non-numeric one is
    invalid data: recorded as NaN, with one `invalid_solve_time` event."""
    try:
        v = float(solve_time_s)
    except (TypeError, ValueError):
        v = math.nan
    if v >= 0 and v < inf_s:
        return v * 1e3
    if not any(e.kind == "invalid_solve_time" for e in events):
        events.append(RunEvent("invalid_solve_time", k,
                               detail=f"solve time {solve_time_s!r} s (recorded as NaN)"))
    return math.nan


inf_s = math.inf


def _empty_log(sc: Scenario) -> StepLog:
    """The log of a loop that never ran: no rows, the channels and dtypes of one that did."""
    model = sc.model
    n, m, p = model.n, model.m, model.p
    sig = {key: np.empty((0, size)) for key, size in
           (("ytrue", p), ("yfaulty", p), ("x", n), ("u", m), ("ueff", m),
            ("fa_hat", m), ("fs_hat", p))}
    return _log(_allocate(0), 0, sig, np.empty((0, n)), np.empty((0, len(model.tracked))),
                np.empty((0, p)), sc.Ts)


def _log(cols: dict[str, np.ndarray], steps_run: int, sig: dict[str, np.ndarray],
         hist: np.ndarray, refs: np.ndarray, meas_noise: np.ndarray, Ts: float) -> StepLog:
    """The recorded rows 0..steps_run-1 as a StepLog (views of the loop's arrays, plus the
    signals derived from them: the measurement, the applied faults, x_hat in step order)."""
    s = steps_run
    steps = len(cols["mode"])
    ks = np.arange(0, s)
    warmup = np.zeros(s, dtype=bool)
    if s:
        warmup[0] = True
    return StepLog(
        k=ks, t=ks * Ts, mode=cols["mode"][:s], mode_ctrl=cols["mode_ctrl"][:s],
        r=refs[:s],
        y=sig["yfaulty"][:s] + meas_noise[:s],  # as y_meas was formed in the loop
        y_true=sig["ytrue"][:s], x=sig["x"][:s],
        x_hat=hist[steps - s:steps][::-1],
        u=sig["u"][:s],
        fa_true=sig["ueff"][:s] - sig["u"][:s], fa_hat=sig["fa_hat"][:s],
        fs_true=sig["yfaulty"][:s] - sig["ytrue"][:s], fs_hat=sig["fs_hat"][:s],
        **{name: cols[name][:s] for name in (
            "solve_ms", "step_ms", "step_cpu_ms", "gamma", "certified", "residual", "plant_ms",
            "delay", "iterations", "failed", "fault_detected")},
        warmup=warmup,
        **{name: cols[name][:s] for name in (
            "status", "solver_status", "error", "vertex_set", "gain")})

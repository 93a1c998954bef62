"""The closed loop: for each controller the same plant, delays, faults, noise and seed.

Per step: measure (the simulator, loop/simulator.py: sensor faults, noise) -> the loop's own
estimator and fault detector (loop/fault_estimation.py) -> controller (timed as a whole; the
solver's own time comes back in its result) -> actuator faults -> plant. Each step is one
`StepRecord` appended to the loop's recorder (loop/recorder.py), which hands the rows out as
a typed `StepLog` (evaluation/step_log.py); the named columns of steps.parquet (x_0, x_1,
...) are made from it only when it is written.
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
from hftpc_bench.evaluation.run_events import RunEvent
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.loop.fault_estimation import EstimateHistory, FaultEstimation
from hftpc_bench.loop.recorder import Recorder, StepRecord, empty_log, gain_row
from hftpc_bench.loop.simulator import Simulator
from hftpc_bench.loop.watchdog import StepOverBudget, WallWatchdog
from hftpc_bench.model.records import Scenario
from hftpc_bench.model.references import reference_table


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
    m = model.m
    t_design = perf()
    try:
        if controller is None:
            controller = make_controller(name, sc)
        else:  # an instance may have run before: start it from its designed state
            controller.reset()
        estimation = FaultEstimation(sc, name)  # this loop's own estimator and detector
    except DesignError as exc:
        t_end = perf()
        return ControllerRun(name, empty_log(sc), 0, "design_failed", DesignFacts(), None, [],
                             str(exc),
                             wall_s=t_end - t_start, design_s=t_end - t_design)
    except HftpcError:
        raise  # an unknown name or an invalid setting: the caller's input error
    except (Exception, SystemExit, KeyboardInterrupt) as exc:  # noqa: BLE001 - a result
        t_end = perf()
        why = f"design raised {_raised(exc)}"
        if isinstance(exc, KeyboardInterrupt):
            if stop is not None:
                stop.set("KeyboardInterrupt while designing " + name)
            return ControllerRun(name, empty_log(sc), 0, "interrupted", DesignFacts(), None,
                                 [], why,
                                 wall_s=t_end - t_start, design_s=t_end - t_design)
        return ControllerRun(name, empty_log(sc), 0, "design_failed", DesignFacts(), None, [],
                             why,
                             wall_s=t_end - t_start, design_s=t_end - t_design)
    describe = _guard(lambda: DesignFacts.of(controller.describe()), DesignFacts())
    design_s = perf() - t_design
    t_plant = perf()
    world = Simulator(sc, steps, seed)  # plant, faults, delays, noise: the same for all
    plant_setup_s = perf() - t_plant
    # the preview r(k..k+N): the N samples beyond k that this controller reads, and r(k)
    preview_len = preview_steps(sc, name) + 1
    refs = reference_table(sc.references, model.switching, sc.Ts, steps + preview_len)
    Ts = sc.Ts
    x_max = sc.plant.x_max
    inf = math.inf
    history = EstimateHistory(steps, np.array(sc.x0_hat, float), model.delay.d_max)
    recorder = Recorder(steps, model.n, m, model.p, refs, Ts)
    u_prev = np.zeros(m)
    cpu = time.thread_time
    events: list[RunEvent] = []
    status, message = "ok", ""
    ctrl_total = obs_total = 0.0
    plant_total = plant_setup_s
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
        meas = world.measure(k)
        tb = perf()
        e = estimation.step(t, k, meas.y_meas, u_prev)
        tc = perf()
        if e.first_detection:
            events.append(RunEvent("fault_detected", k, t))
        est = e.estimate
        fa, fs, detected = estimation.handed(e)
        ctx = ControlContext(k, t, est.x_hat, history.push(k, est.x_hat), fa, fs, e.weights,
                             refs[k], refs[k:k + preview_len], detected, u_prev)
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
        u_eff = world.step(u, k)
        t2 = perf()
        ctrl_total += t1 - t0
        plant_total += (t2 - t1) + (tb - ta)
        obs_total += tc - tb
        word = res.solver_status
        recorder.append(StepRecord(
            meas.mode_weights.argmax(), e.weights.argmax(), meas.y_true, meas.y_faulty,
            meas.y_meas, meas.x, est.x_hat, u, u_eff, est.fa_hat, est.fs_hat, world.delay(k),
            _solve_ms(res.solve_time_s, k, events), (t1 - t0) * 1e3,
            (c1 - c0) * 1e3,  # this thread's CPU time: < step_ms if preempted
            (t2 - t1) * 1e3, res.gamma,
            np.nan if res.certified is None else float(res.certified), est.residual,
            res.iterations, res.failed, e.detected, res.status,
            None if word is None else str(word), str(res.error)[:500] if res.error else None,
            res.vertex_set, gain_row(res.gain)))
        if progress is not None:
            progress(1)
        if flush is not None and (t2 >= next_flush or (
                k + 1 - flushed >= FLUSH_STEPS and t2 >= flush_after)):
            flush(flushed, k + 1, recorder.log())
            flushed, t3 = k + 1, perf()
            flush_total += t3 - t2
            next_flush, flush_after = t3 + FLUSH_SECONDS, t3 + FLUSH_MIN_SECONDS
        u_prev = u
        x = world.x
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
    log = recorder.log()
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

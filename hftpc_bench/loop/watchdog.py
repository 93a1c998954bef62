"""The wall budget's watchdog: `--max-wall` holds even while a controller step hangs.

The closed loop checks its wall budget between steps; a step that never returns (a plugin
that sleeps, a solver that ignores its time limit but returns to Python) would keep it
waiting forever. A SIGALRM timer at the budget's end raises `StepOverBudget` inside the step
that overran it, so the loop records that step as over budget and stops cleanly. The timer
works in the main thread of a POSIX process (the CLI, pool workers); elsewhere (a thread of a
dask worker, Windows) the budget is checked between steps only (docs/bad-inputs.md).
"""

from __future__ import annotations

import signal
import threading
from types import TracebackType


class StepOverBudget(BaseException):  # noqa: N818 - not an error of the caller: a stop
    """Raised inside a controller step that ran past the run's wall budget (a BaseException,
    so a plugin's `except Exception` does not swallow it)."""


class WallWatchdog:
    """`with WallWatchdog(seconds) as dog:` ... `with dog.step():` around each controller call.

    The alarm raises only inside `step()`; outside it (the plant, the observer) it re-arms
    itself shortly, so the step that starts after the deadline is stopped too, while the
    loop's own check between steps normally catches that case first."""

    RETRY_S = 0.05

    def __init__(self, seconds: float | None) -> None:
        self.seconds = seconds
        self.active = False
        self.in_step = False
        self._previous = None

    def __enter__(self) -> WallWatchdog:
        if (self.seconds is None or not hasattr(signal, "setitimer")
                or threading.current_thread() is not threading.main_thread()):
            return self
        try:
            self._previous = signal.signal(signal.SIGALRM, self._alarm)
        except (ValueError, OSError):  # pragma: no cover - not the main interpreter thread
            return self
        self.active = True
        signal.setitimer(signal.ITIMER_REAL, max(float(self.seconds), 1e-3))
        return self

    def _alarm(self, _signum, _frame) -> None:
        if self.in_step:
            self.in_step = False
            raise StepOverBudget
        signal.setitimer(signal.ITIMER_REAL, self.RETRY_S)

    def step(self) -> _InStep:
        return _InStep(self)

    def __exit__(self, *exc: object) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous or signal.SIG_DFL)
            self.active = False


class _InStep:
    def __init__(self, dog: WallWatchdog) -> None:
        self.dog = dog

    def __enter__(self) -> None:
        self.dog.in_step = self.dog.active

    def __exit__(self, exc_type: type | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.dog.in_step = False

"""Pool workers exit with their parent: a SIGKILL of `sweep` or `suite` leaves no orphans.

On Linux the kernel sends the worker SIGKILL when its parent dies (prctl PR_SET_PDEATHSIG);
the parent of a forkserver worker is the forkserver, which itself exits when the process
that started it dies. A watcher thread covers the rest (another OS, a forkserver that
lingers): once a second it checks that the process that started the pool is alive and
otherwise ends the worker with os._exit.
"""

from __future__ import annotations

import os
import sys
import threading
import time

PR_SET_PDEATHSIG = 1
POLL_S = 1.0


def _pdeathsig() -> None:
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - exists, owned by another user (reused)
        return False
    return True


def exit_with_parent(parent: int | None) -> None:
    """Arrange for this worker to end when `parent` (the pool's owner) or its own parent
    dies."""
    _pdeathsig()
    own_parent = os.getppid()
    watched = parent if parent is not None else own_parent

    def watch() -> None:
        while True:
            time.sleep(POLL_S)
            if os.getppid() != own_parent or not _alive(watched):
                os._exit(1)

    threading.Thread(target=watch, name="hftpc-parent-watch", daemon=True).start()

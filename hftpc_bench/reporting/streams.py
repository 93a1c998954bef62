"""`--json` keeps stdout for the JSON document: while the run works, whatever a controller,
a plugin or a native solver prints goes to stderr (Python's sys.stdout and file descriptor 1
both), so `hftpc-bench run --json | jq` never sees a stray line."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send stdout (the Python object and fd 1) to stderr for the duration."""
    sys.stdout.flush()
    try:
        saved_fd = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no file descriptors (an embedded interpreter): Python's level only
        saved_fd = None
    saved = sys.stdout
    sys.stdout = sys.stderr
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stdout = saved
        if saved_fd is not None:
            os.dup2(saved_fd, 1)
            os.close(saved_fd)

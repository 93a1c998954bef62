"""Atomic file writes (temp file in the same directory, fsync, rename) with the mode a plain
open() would give: one implementation for run directories, suites, sweeps and the ownership
record (storage/ownership.py), so no writer leaves a 0600 file or a half-written one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def _umask() -> int:
    """The process umask: from /proc on Linux (no side effect, safe beside threads), else
    read by setting and restoring it (there is no portable getter)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split(":", 1)[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def readable_fd(fd: int) -> None:
    """mkstemp creates 0600; give the file the mode a plain open() would (0666 & ~umask),
    so results are readable by others exactly as the user's umask allows."""
    os.fchmod(fd, 0o666 & ~_umask())


def write_atomic(path: Path | str, data: bytes | str | Callable[[Path], object]) -> Path:
    """Temp file in the same directory, fsync, rename: readers see old or new, never half.
    The file gets the mode open() would give it (0644 under umask 022). `data` is the
    content, or a function that writes the file at the (temporary) path it is given: a
    writer that opens files by name, like pandas' to_parquet."""
    path = Path(path)
    content = data if callable(data) else (
        data.encode("utf-8") if isinstance(data, str) else data)
    try:
        _write_atomic(path, content)
    except OSError as exc:  # a full disk, a read-only file system: name the file
        if exc.filename is None or str(exc.filename).startswith(str(path.parent / ".")):
            raise OSError(exc.errno, f"cannot write the file ({exc.strerror or exc})",
                          str(path)) from exc
        raise
    return path


def _write_atomic(path: Path, content: bytes | Callable[[Path], object]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        readable_fd(fd)
        with os.fdopen(fd, "wb") as fh:
            if callable(content):
                content(Path(tmp))  # the same file, by its name; fsync below covers it
            else:
                fh.write(content)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

"""Run directories: manifest, steps.parquet, summary.json — each file written atomically."""

from __future__ import annotations

import json
import os
import platform
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.storage.atomic import write_atomic


def write_json(path: Path | str, obj: Any) -> Path:
    return write_atomic(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def write_parquet(path: Path | str, df) -> Path:
    """The frame as a parquet file, through the one atomic writer (storage/atomic.py)."""
    return write_atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


def read_json(path: Path | str) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no such file", file=str(path)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", file=str(path), line=exc.lineno) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})",
                         file=str(path)) from None
    except OSError as exc:  # a directory, permissions, ...
        raise InputError(f"cannot read the file ({exc.strerror or exc})", file=str(path)) from None


def read_json_object(path: Path | str, *keys: str) -> dict:
    """read_json for a file that must hold a JSON object whose `keys` are objects too."""
    obj = read_json(path)
    if not isinstance(obj, dict):
        raise InputError(f"must hold a JSON object, found {type(obj).__name__}", file=str(path))
    for key in keys:
        if not isinstance(obj.get(key), dict):
            raise InputError(f"key '{key}' must be a JSON object", file=str(path))
    return obj


def read_run_json(path: Path, *, required: bool) -> Any:
    """A JSON file of a run directory: a missing required file is an input error naming the
    directory, a missing optional one (a run's manifest.json) is None."""
    if not path.exists():
        if required:
            raise InputError(f"{path.name} not found in the run directory", file=str(path.parent))
        return None
    return read_json(path)


def read_parquet(path: Path | str):
    """A parquet file as a DataFrame; a truncated, empty or foreign file is an input error
    naming it."""
    import pandas as pd

    try:
        return pd.read_parquet(path)
    except FileNotFoundError:
        raise InputError("no such file", file=str(path)) from None
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several kinds for a bad file
        raise InputError(f"not a readable parquet file ({type(exc).__name__}: {exc})",
                         file=str(path)) from None


LOCK_NAME = "writer.lock"
#: what a run writes into its directory; `--force` removes exactly these first (never the
#: whole directory: `--out .` must not delete the user's files)
RUN_OUTPUTS = ("manifest.json", "steps.parquet", "summary.json", "table.md", "report.html",
               "figures", "steps.partial")


class DirLock:
    """One writer per directory: an exclusive `flock` on a lock file that holds the writer's
    pid. The kernel drops the lock when the process dies, so a reader tells a running writer
    (lock held) from a crashed one (the file is there, the lock is free); the writer removes
    the file when it is done."""

    def __init__(self, path: Path, what: str, owner: str | None = None) -> None:
        """`owner`: the file or directory the lock guards, as messages name it (default: the
        lock file's directory)."""
        import fcntl

        self.path = path
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        except OSError as exc:
            raise InputError(f"cannot create the lock file {path.name} ({exc.strerror or exc})",
                             file=owner or str(path.parent)) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read_pid(fd)
            os.close(fd)
            raise InputError(f"{what} is being written by another process (pid {holder}, lock "
                             f"file {path.name}); wait for it or choose another output",
                             file=owner or str(path.parent)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {platform.node()} {utc_now()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


def _read_pid(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return (os.read(fd, 200).decode("utf-8", "replace").split() or ["unknown"])[0]
    except OSError:
        return "unknown"


def writer_state(directory: Path | str) -> tuple[str, str | None]:
    """('none', None) if no writer left a lock file, ('running', pid) while the writer holds
    it, ('crashed', pid) if the file is there and nobody holds the lock (the writer died)."""
    import fcntl

    path = Path(directory) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return "none", None
    try:
        pid = _read_pid(fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return "running", pid
        return "crashed", pid
    finally:
        os.close(fd)


def refuse_symlink(path: Path) -> None:
    """Writing goes through no symbolic link inside an output directory (it could point
    anywhere): a linked `figures/` or file is refused, naming it."""
    if path.is_symlink():
        raise InputError("is a symbolic link; hftpc-bench does not write through links inside "
                         "an output directory (remove it)", file=str(path))


def out_path(out: Path | str, key: str = "--out") -> Path:
    """The output directory a user named, probed once: an empty name, a path too long for the
    file system, a symbolic-link loop or a file in the way is an input error naming it."""
    import errno

    if str(out).strip() == "":
        raise InputError("the output directory name is empty; name a directory (e.g. "
                         "--out results/run1)", key=key)
    path = Path(out)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return path
    except OSError as exc:
        why = {errno.ELOOP: "is a symbolic link that loops (or a chain of too many links)",
               errno.ENAMETOOLONG: "is too long for the file system (a name is at most 255 "
                                   "bytes, a path 4096)",
               errno.ENOTDIR: "has a part that is a file, not a directory",
               errno.EACCES: "cannot be reached (permission denied)"}.get(
            exc.errno, f"cannot be used ({exc.strerror or exc})")
        raise InputError(f"the output path {why}; choose another {key}",
                         file=_short(path)) from None
    import stat

    if not stat.S_ISDIR(st.st_mode):
        raise InputError(f"the output path exists and is not a directory; choose another "
                         f"{key}", file=_short(path))
    return path


def _short(path: Path | str, limit: int = 160) -> str:
    """A path for a message: at most `limit` characters (a 5000-character --out is not
    echoed whole)."""
    text = str(path)
    return text if len(text) <= limit else text[:limit - 20] + "..." + text[-17:]


def make_dir(path: Path, what: str) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:  # permissions, a file in the way, a NUL in the path
        import errno

        if getattr(exc, "errno", None) == errno.ENAMETOOLONG:
            raise InputError(f"cannot create {what}: a name in the path is too long for the "
                             "file system (at most 255 bytes)", file=_short(path)) from None
        raise InputError(f"cannot create {what} ({exc})", file=_short(path)) from None


#: a run directory of an older version (no .hftpc-run record) has these
RUN_MARKERS = ("manifest.json",)


def new_run_dir(base: Path | str, scenario_name: str, *, out: Path | str | None = None,
                force: bool = False) -> tuple[Path, DirLock]:
    """`out` if given, else results/<scenario>-<UTC timestamp>/; never reuses a directory
    that holds a run unless `force` (then the files the old run wrote are removed first),
    and never writes into a non-empty folder that is not a run directory (its files are the
    user's, storage/ownership.py). Returns the directory and its writer lock, taken before
    the check, so two runs into one directory cannot both pass it."""
    from hftpc_bench.storage.ownership import claim, record_files, remove_recorded

    if out is not None:
        run_dir = out_path(out)
    else:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
        run_dir = Path(base) / f"{scenario_name}-{stamp}"
        i = 1
        while run_dir.exists():
            run_dir = Path(base) / f"{scenario_name}-{stamp}-{i}"
            i += 1

    def check() -> None:
        claim(run_dir, "run", RUN_MARKERS, "run directory")
        if (run_dir / "manifest.json").exists() and not force:
            raise InputError("the run directory already holds a run; choose another --out or "
                             "pass --force to overwrite it", file=str(run_dir))

    if run_dir.exists():
        check()
    make_dir(run_dir, "the run directory")
    if not os.access(run_dir, os.W_OK | os.X_OK):
        raise InputError("the run directory is not writable", file=str(run_dir))
    lock = DirLock(run_dir / LOCK_NAME, "the run directory")
    try:
        check()  # again, now under the lock
        if force:
            remove_recorded(run_dir, RUN_OUTPUTS)
        for name in RUN_OUTPUTS:
            refuse_symlink(run_dir / name)
        record_files(run_dir, "run", [n + "/" if n == PARTIAL else n for n in RUN_OUTPUTS
                                      if n != "figures"] + [LOCK_NAME])
    except BaseException:
        lock.release()
        raise
    return run_dir, lock


PARTIAL = "steps.partial"


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")

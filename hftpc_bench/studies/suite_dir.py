"""A suite's output directory: one suite writes it at a time (the run directory's writer
lock), a folder of the user's files is refused, links are not written through, and the
files written are recorded (storage/ownership.py), as for a run."""

from __future__ import annotations

from pathlib import Path

from hftpc_bench.storage.ownership import claim, record_files
from hftpc_bench.storage.run_dir import LOCK_NAME, DirLock, make_dir, refuse_symlink

#: what a suite writes at the top of its directory (figures/ holds its profiles)
SUITE_FILES = ("tasks.json", "report.json", "report.md")
#: a suite directory of an older version (no record) has these
SUITE_MARKERS = ("report.json", "tasks.json")


def lock_suite_dir(out_dir: Path) -> DirLock:
    """The suite directory, checked, created and locked (InputError, exit 2, otherwise)."""
    if out_dir.exists():
        for name in (*SUITE_FILES, "figures"):
            refuse_symlink(out_dir / name)
        claim(out_dir, "suite", SUITE_MARKERS, "suite directory")
    make_dir(out_dir, "the suite directory")
    lock = DirLock(out_dir / LOCK_NAME, "the suite directory")
    try:
        claim(out_dir, "suite", SUITE_MARKERS, "suite directory")  # again, under the lock
        for name in (*SUITE_FILES, "figures"):
            refuse_symlink(out_dir / name)
        record_files(out_dir, "suite", [*SUITE_FILES, LOCK_NAME])
    except BaseException:
        lock.release()
        raise
    return lock


def record_suite_files(out_dir: Path, figures: list[str]) -> None:
    """Add the figures written (relative paths) to the directory's record."""
    record_files(out_dir, "suite", list(figures))

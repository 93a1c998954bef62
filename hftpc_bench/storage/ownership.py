"""Which files of an output directory hftpc-bench wrote: the `.hftpc-run` record.

A run, a suite or a sweep writes into a folder the user names (`--out .` included), so it
must never overwrite or delete a file it did not write. Each output directory keeps the list
of the files written there (relative paths; a trailing '/' marks a folder that is wholly
ours, such as steps.partial/); `--force` removes exactly those, and a non-empty folder with
no record (and none of the files an older version wrote) is refused. See docs/bad-inputs.md.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hftpc_bench.errors import InputError
from hftpc_bench.storage.atomic import write_atomic

RECORD = ".hftpc-run"
#: entries a fresh or crashed writer leaves that do not make a folder "the user's"
_IGNORED = frozenset({RECORD, "writer.lock"})


def read_record(directory: Path) -> dict | None:
    """The directory's record ({'kind': ..., 'files': [...]}), None if it has none."""
    path = Path(directory) / RECORD
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), list):
        return None
    return doc


def record_files(directory: Path, kind: str, names: list[str] | tuple[str, ...], *,
                 create: bool = True) -> None:
    """Add `names` (paths relative to `directory`) to its record, written atomically. With
    `create=False` a directory without a record (an older run) is left without one."""
    directory = Path(directory)
    doc = read_record(directory)
    if doc is None:
        if not create:
            return
        doc = {"kind": kind, "files": []}
    files = list(doc["files"])
    for name in names:
        name = str(name)
        if name not in files:
            files.append(name)
    doc["files"] = files
    _replace(directory / RECORD, json.dumps(doc, indent=1) + "\n")


def _replace(path: Path, text: str) -> None:
    """The record written atomically, readable as the umask allows (storage/atomic.py)."""
    write_atomic(path, text)


def _legacy(directory: Path, markers: tuple[str, ...]) -> bool:
    """An output directory of an older version (no record): all its marker files exist."""
    return bool(markers) and all((directory / m).exists() for m in markers)


def foreign_entries(directory: Path) -> list[str]:
    """What the folder holds besides a writer's own bookkeeping (sorted names)."""
    try:
        return sorted(e for e in os.listdir(directory) if e not in _IGNORED)
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise InputError(f"cannot list the output directory ({exc.strerror or exc})",
                         file=str(directory)) from None


def claim(directory: Path, kind: str, markers: tuple[str, ...], what: str) -> None:
    """Refuse a non-empty folder that is not an output directory of `kind` (a record of that
    kind, or the `markers` of an older one): its files are the user's."""
    directory = Path(directory)
    doc = read_record(directory)
    if doc is not None and doc.get("kind") == kind:
        return
    if doc is None and _legacy(directory, markers):
        return
    found = foreign_entries(directory)
    if not found:
        return
    if doc is not None:
        raise InputError(f"the folder holds a {doc.get('kind')} directory, not a {what}; "
                         "choose another --out", file=str(directory))
    shown = ", ".join(repr(f) for f in found[:3]) + (f" and {len(found) - 3} more"
                                                       if len(found) > 3 else "")
    raise InputError(f"the folder is not empty and is not a {what} (it holds {shown}); "
                     "hftpc-bench writes only into a new or empty folder or into its own "
                     "output (--force replaces only the files hftpc-bench wrote there); "
                     "choose another --out", file=str(directory))


def remove_recorded(directory: Path, legacy: tuple[str, ...]) -> None:
    """`--force`: remove the files the record lists (an older run without a record: its
    fixed `legacy` outputs), then the folders this left empty; links are removed, never
    followed, and nothing else is touched."""
    import shutil

    directory = Path(directory)
    doc = read_record(directory)
    names = list(doc["files"]) if doc is not None else [n + "/" if n in ("figures",
                                                                          "steps.partial")
                                                        else n for n in legacy]
    parents: set[Path] = set()
    for name in names:
        rel = Path(name.rstrip("/"))
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            continue  # a record edited by hand cannot make --force leave the directory
        p = directory / rel
        try:
            if p.is_symlink() or p.is_file():
                p.unlink()
            elif p.is_dir() and name.endswith("/"):
                shutil.rmtree(p)
            if len(rel.parts) > 1:
                parents.add(directory / rel.parts[0])
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise InputError(f"cannot remove the old run's {name} ({exc.strerror or exc})",
                             file=str(directory)) from None
    for folder in parents:
        try:
            folder.rmdir()  # only if empty: the user's files in it stay
        except OSError:
            pass
    (directory / RECORD).unlink(missing_ok=True)

"""The reference code of the A/B timing gate: the commit whose performance was last
accepted (recorded in the baseline by `regress --update`), checked out with `git worktree add
--detach` into a temporary directory for the duration of the gate, or a checkout named by
`--reference DIR`.

When it cannot be had (no git, an installed wheel, a shallow clone without that commit
after a `git fetch` of it from origin failed, a baseline that records no commit), the
`Reference` says why, and the gate falls back to the baseline's timings and says so.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import tempfile
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from hftpc_bench.errors import InputError
from hftpc_bench.storage.run_dir import utc_now

#: seconds allowed for `git fetch` of the reference commit (a CI runner's network)
FETCH_TIMEOUT_S = 120.0
GIT_TIMEOUT_S = 60.0
TMP_PREFIX = "hftpc-regress-ref-"


@dataclass(frozen=True)
class Reference:
    """Where the reference code is (`root`, the directory holding its hftpc_bench/), or, with
    `root` None, why there is none (`note`)."""

    root: Path | None
    commit: str | None
    note: str  # how it was obtained, or why it is not available

    @property
    def label(self) -> str:
        return self.commit[:12] if self.commit else str(self.root)


def _git(repo: Path, *args: str, timeout: float = GIT_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _ok(repo: Path, *args: str) -> str | None:
    """git's stdout (stripped), or None when git failed or is missing."""
    try:
        out = _git(repo, *args)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def package_checkout() -> Path | None:
    """The git work tree whose hftpc_bench/ is the package running now (a source or editable
    install), else None (an installed wheel, or no git). A wheel installed in a venv that
    lies inside some checkout is not that checkout: the package must be its tracked
    hftpc_bench/."""
    import hftpc_bench

    root = Path(hftpc_bench.__file__).resolve().parents[1]
    top = _ok(root, "rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != root:
        return None
    if _ok(root, "ls-files", "--error-unmatch", "hftpc_bench/__init__.py") is None:
        return None
    return root


def package_state() -> dict:
    """What `regress --update` records as the reference: HEAD of the package's checkout and
    whether hftpc_bench/ has uncommitted changes (then HEAD is not the code measured)."""
    repo = package_checkout()
    if repo is None:
        how = "git is not installed" if shutil.which("git") is None else \
            "hftpc_bench is not running from a git checkout (an installed wheel?)"
        return {"commit": None, "dirty": False, "recorded": utc_now(),
                "note": f"no reference commit: {how}; the timing gate falls back to the "
                        "baseline's timings"}
    head = _ok(repo, "rev-parse", "HEAD")
    status = _ok(repo, "status", "--porcelain", "--untracked-files=no", "--", "hftpc_bench")
    return {"commit": head, "dirty": bool(status), "recorded": utc_now(),
            "note": "HEAD when the baseline was recorded"
                    + (" (hftpc_bench/ had uncommitted changes)" if status else "")}


def recorded_reference(doc: Mapping) -> dict:
    """The baseline's reference record ({} when it records none)."""
    ref = (doc.get("manifest") or {}).get("reference")
    return ref if isinstance(ref, dict) else {}


def is_shallow(repo: Path) -> bool:
    return _ok(repo, "rev-parse", "--is-shallow-repository") == "true"


def resolves(repo: Path, commit: str) -> bool:
    return _ok(repo, "cat-file", "-e", f"{commit}^{{commit}}") is not None


def fetch_commit(repo: Path, commit: str) -> str | None:
    """`git fetch origin <commit>` (one commit deep: only its tree is needed); None on
    success, else what went wrong."""
    try:
        out = _git(repo, "fetch", "--quiet", "--depth=1", "origin", commit,
                   timeout=FETCH_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"timed out after {FETCH_TIMEOUT_S:g} s"
    except (OSError, subprocess.SubprocessError) as exc:
        return str(exc)
    if out.returncode != 0:
        tail = (out.stderr or "").strip().splitlines()
        return tail[-1] if tail else f"exit {out.returncode}"
    return None if resolves(repo, commit) else "fetched, but the commit still does not resolve"


def checkout_dir(path: Path) -> Reference:
    """`--reference DIR`: a directory holding the reference's hftpc_bench/ (exit 2 if not)."""
    path = path.expanduser().resolve()
    if not (path / "hftpc_bench" / "__init__.py").is_file():
        raise InputError("not a checkout: no hftpc_bench/__init__.py under it",
                         key="--reference", file=str(path))
    commit = _ok(path, "rev-parse", "HEAD") if (path / ".git").exists() else None
    return Reference(path, commit, f"--reference {path}")


@contextmanager
def _terminate_as_exit() -> Iterator[None]:
    """SIGTERM (a CI job cancelled) raises SystemExit here, so the worktree is removed; only
    in the main thread, where Python runs signal handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _add_worktree(repo: Path, commit: str, path: Path) -> str | None:
    """`git worktree add --detach path commit`; None on success, else git's complaint."""
    _ok(repo, "worktree", "prune")  # entries of a killed run whose directory is gone
    try:
        out = _git(repo, "worktree", "add", "--detach", "--quiet", str(path), commit)
    except (OSError, subprocess.SubprocessError) as exc:
        return str(exc)
    if out.returncode != 0:
        tail = (out.stderr or "").strip().splitlines()
        return tail[-1] if tail else f"exit {out.returncode}"
    return None


@contextmanager
def worktree(repo: Path, commit: str) -> Iterator[tuple[Path | None, str | None]]:
    """`commit` checked out (detached) in a temporary directory: (its path, None), or (None,
    why not). Removed afterwards, also on an error or an interrupt (Ctrl-C, SIGTERM)."""
    tmp = Path(tempfile.mkdtemp(prefix=TMP_PREFIX))
    path = tmp / "reference"
    try:
        with _terminate_as_exit():
            err = _add_worktree(repo, commit, path)
            yield (None, err) if err is not None else (path, None)
    finally:
        try:
            _git(repo, "worktree", "remove", "--force", str(path))
        except (OSError, subprocess.SubprocessError):
            pass
        shutil.rmtree(tmp, ignore_errors=True)
        _ok(repo, "worktree", "prune")


@contextmanager
def reference_code(doc: Mapping, directory: Path | str | None = None) -> Iterator[Reference]:
    """The reference for this gate run: `directory` (`--reference DIR`) when given, else the
    baseline's recorded commit in a temporary worktree (fetched from origin if this clone
    lacks it). Yields a Reference whose `root` is None, with the reason, when there is none."""
    if directory is not None:
        yield checkout_dir(Path(directory))
        return
    recorded = recorded_reference(doc)
    commit = recorded.get("commit")
    if not commit:
        why = ("it was recorded outside a git checkout (an installed wheel?)" if recorded
               else "it was recorded before the A/B gate")
        yield Reference(None, None, f"the baseline records no reference commit: {why}; "
                                    "`regress --update` in a git checkout records one")
        return
    short = str(commit)[:12]
    if shutil.which("git") is None:
        yield Reference(None, commit, f"reference commit {short} not available: git is not "
                                      "installed")
        return
    repo = package_checkout()
    if repo is None:
        yield Reference(None, commit, f"reference commit {short} not available: hftpc_bench "
                                      "is not running from a git checkout (an installed "
                                      "wheel?); --reference DIR names a checkout of it")
        return
    how = "in this clone"
    if not resolves(repo, commit):
        shallow = " (a shallow clone)" if is_shallow(repo) else ""
        err = fetch_commit(repo, commit)
        if err is not None:
            yield Reference(None, commit, f"reference commit {short} is not in this "
                                          f"clone{shallow} and `git fetch origin {short}` "
                                          f"failed: {err}")
            return
        how = f"fetched from origin{shallow}"
    with worktree(repo, commit) as (path, err):
        if path is None:
            yield Reference(None, commit, f"reference commit {short}: git worktree add "
                                          f"failed: {err}")
        else:
            yield Reference(path, commit, f"commit {short} ({how}) in a temporary worktree")


def dependency_changes(reference: Path, current: Path | None) -> list[str]:
    """How the reference's pyproject.toml dependencies differ from the current code's
    (each side's [project] dependencies and optional-dependencies); [] when the same or
    when either file is missing or unreadable."""
    ref, cur = _dependencies(reference), _dependencies(current)
    if ref is None or cur is None:
        return []
    out = []
    for group in sorted(set(ref) | set(cur)):
        a, b = ref.get(group, {}), cur.get(group, {})
        for name in sorted(set(a) | set(b)):
            if a.get(name) != b.get(name):
                out.append(f"{group}: {a.get(name) or '(none)'} -> {b.get(name) or '(none)'}")
    return out


def _dependencies(root: Path | None) -> dict[str, dict[str, str]] | None:
    """{group: {distribution name: requirement}} of root/pyproject.toml ("dependencies" and
    each optional group), None when it cannot be read."""
    if root is None or not (root / "pyproject.toml").is_file():
        return None
    try:
        import tomllib
    except ImportError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ImportError:
            return None
    try:
        proj = tomllib.loads((root / "pyproject.toml").read_text()).get("project") or {}
    except (OSError, ValueError):
        return None
    import re

    def by_name(reqs) -> dict[str, str]:
        out = {}
        for r in reqs or []:
            m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", str(r))
            if m:
                out[m.group(1).lower().replace("_", "-")] = str(r).strip()
        return out

    groups = {"dependencies": by_name(proj.get("dependencies"))}
    for g, reqs in (proj.get("optional-dependencies") or {}).items():
        groups[f"[{g}]"] = by_name(reqs)
    return groups

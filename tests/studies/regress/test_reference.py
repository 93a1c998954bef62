"""Getting the reference code: a temporary git worktree of the recorded commit (removed
afterwards, also on an error), a `git fetch` of it into a shallow clone, the reasons given
when there is none, HEAD and uncommitted changes as `--update` records them, and the
dependency comparison (regress/reference.py). On small temporary git repositories."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hftpc_bench.errors import InputError
from hftpc_bench.studies.regress import reference as R

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


@pytest.fixture
def repo(tmp_path: Path) -> tuple[Path, str, str]:
    """A repository holding hftpc_bench/__init__.py, two commits: (path, first, second)."""
    root = tmp_path / "origin"
    (root / "hftpc_bench").mkdir(parents=True)
    _git(tmp_path, "init", "-q", str(root))
    for k in ("user.email", "user.name"):
        _git(root, "config", k, "t@example.org")
    init = root / "hftpc_bench" / "__init__.py"
    init.write_text("VERSION = 1\n")
    (root / "pyproject.toml").write_text('[project]\nname = "x"\ndependencies = ["numpy>=1"]\n')
    _git(root, "add", "-A")
    _git(root, "commit", "-qm", "one")
    first = _git(root, "rev-parse", "HEAD")
    init.write_text("VERSION = 2\n")
    _git(root, "commit", "-qam", "two")
    return root, first, _git(root, "rev-parse", "HEAD")


def _doc(commit: str | None) -> dict:
    return {"manifest": {"reference": {"commit": commit}}}


def test_worktree_of_the_commit_is_removed_afterwards_even_on_error(repo, monkeypatch) -> None:
    root, first, _ = repo
    monkeypatch.setattr(R, "package_checkout", lambda: root)
    with R.reference_code(_doc(first)) as ref:
        assert ref.commit == first and ref.root is not None
        assert (ref.root / "hftpc_bench" / "__init__.py").read_text() == "VERSION = 1\n"
        assert "in this clone" in ref.note
        kept = ref.root
    assert not kept.exists() and str(kept) not in _git(root, "worktree", "list")
    with pytest.raises(KeyboardInterrupt):
        with R.reference_code(_doc(first)) as ref:
            kept = ref.root
            raise KeyboardInterrupt
    assert not kept.exists() and str(kept) not in _git(root, "worktree", "list")


def test_a_shallow_clone_fetches_the_commit_from_origin(repo, tmp_path, monkeypatch) -> None:
    root, first, _ = repo
    clone = tmp_path / "clone"
    _git(tmp_path, "clone", "-q", "--depth", "1", f"file://{root}", str(clone))
    assert R.is_shallow(clone) and not R.resolves(clone, first)
    monkeypatch.setattr(R, "package_checkout", lambda: clone)
    with R.reference_code(_doc(first)) as ref:
        assert ref.root is not None and "fetched from origin (a shallow clone)" in ref.note
    missing = "f" * 40
    with R.reference_code(_doc(missing)) as ref:
        assert ref.root is None
        assert "is not in this clone (a shallow clone)" in ref.note
        assert f"git fetch origin {missing[:12]}" in ref.note


def test_no_reference_says_why(monkeypatch, tmp_path) -> None:
    with R.reference_code({"manifest": {}}) as ref:
        assert ref.root is None and "records no reference commit" in ref.note
    monkeypatch.setattr(R, "package_checkout", lambda: None)
    with R.reference_code(_doc("a" * 40)) as ref:
        assert ref.root is None and "not running from a git checkout" in ref.note
    with pytest.raises(InputError, match="not a checkout"):
        with R.reference_code(_doc("a" * 40), tmp_path):
            pass


def test_package_state_records_head_and_uncommitted_changes(repo, monkeypatch) -> None:
    root, _, second = repo
    monkeypatch.setattr(R, "package_checkout", lambda: root)
    state = R.package_state()
    assert state["commit"] == second and state["dirty"] is False
    (root / "hftpc_bench" / "__init__.py").write_text("VERSION = 3\n")
    state = R.package_state()
    assert state["commit"] == second and state["dirty"] is True
    assert "uncommitted" in state["note"]
    monkeypatch.setattr(R, "package_checkout", lambda: None)
    assert R.package_state()["commit"] is None


def test_package_checkout_is_this_checkout_or_none() -> None:
    root = R.package_checkout()
    assert root is None or (root / "hftpc_bench" / "__init__.py").is_file()


def test_dependency_changes(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "pyproject.toml").write_text('[project]\ndependencies = ["numpy>=1.24", "scipy"]\n'
                                      '[project.optional-dependencies]\ndev = ["pytest>=7"]\n')
    (b / "pyproject.toml").write_text('[project]\ndependencies = ["numpy>=2", "scipy"]\n'
                                      '[project.optional-dependencies]\ndev = ["pytest>=7", '
                                      '"ruff"]\n')
    assert R.dependency_changes(a, b) == ["[dev]: (none) -> ruff",
                                          "dependencies: numpy>=1.24 -> numpy>=2"]
    assert R.dependency_changes(a, a) == []
    assert R.dependency_changes(a, tmp_path / "missing") == []

"""The machine and package versions recorded with every result (as pytest-benchmark does),
so a timing can be read against the CPU, BLAS and solver versions that produced it."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from hftpc_bench.backends.qp import backend_packages
from hftpc_bench.backends.sdp import sdp_backend_packages

VERSIONED = tuple(dict.fromkeys(("numpy", "scipy", "cvxpy", "qpsolvers", *sdp_backend_packages(),
                                 *backend_packages(), "pandas", "pyarrow", "matplotlib")))


def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   cwd=here, capture_output=True, text=True, timeout=5)
            return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_info() -> dict:
    try:
        from threadpoolctl import threadpool_info

        libs = [{"api": i.get("internal_api"), "threads": i.get("num_threads"),
                 "version": i.get("version")} for i in threadpool_info()
                if i.get("user_api") == "blas"]
        return {"libraries": libs}
    except Exception:  # noqa: BLE001 - informational only
        return {"libraries": []}


def environment() -> dict:
    """Machine and versions, recorded with every result (as pytest-benchmark does)."""
    from hftpc_bench import __version__

    versions = {}
    for pkg in VERSIONED:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "hftpc_bench_version": __version__,
        "git_commit": _git_commit(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "blas": blas_info(),
        "versions": versions,
    }

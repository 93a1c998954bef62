"""The environment recorded with every result: machine, interpreter and package versions."""

from __future__ import annotations

import platform
import sys
from importlib import metadata

from hftpc_bench.storage.environment import VERSIONED, environment


def test_environment_names_the_machine_and_every_versioned_package() -> None:
    env = environment()
    assert env["python"] == sys.version.split()[0]
    assert env["platform"] == platform.platform()
    assert set(env["versions"]) == set(VERSIONED)
    assert env["versions"]["numpy"] == metadata.version("numpy")
    assert isinstance(env["blas"]["libraries"], list) and env["cpu_model"]

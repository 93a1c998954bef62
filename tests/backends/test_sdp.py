"""The SDP solver names of the LMI controllers (backends/sdp.py)."""

from __future__ import annotations

import pytest

from hftpc_bench.backends.sdp import SDP_CAPABLE, check_sdp_solver, installed_sdp_solvers
from hftpc_bench.errors import UnknownNameError


def test_installed_solvers_are_lower_case_sdp_capable_names() -> None:
    installed = installed_sdp_solvers()
    assert "clarabel" in installed
    assert all(s.upper() in SDP_CAPABLE for s in installed)
    assert check_sdp_solver("CLARABEL") == "clarabel"


def test_unknown_and_not_installed_names_are_told_apart() -> None:
    with pytest.raises(UnknownNameError, match="'osqp' is unknown or not SDP-capable; "
                                               "installed: ") as err:
        check_sdp_solver("osqp")
    assert err.value.key == "sdp_solver"
    missing = [s for s in SDP_CAPABLE if s.lower() not in installed_sdp_solvers()]
    if missing:
        with pytest.raises(UnknownNameError, match="is not installed"):
            check_sdp_solver(missing[0])

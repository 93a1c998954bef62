"""Controllers behind a small registry: `make_controller(name, scenario)`."""

from hftpc_bench.controllers.base import (
    ControlContext,
    ControlResult,
    controller_names,
    make_controller,
)

__all__ = ["ControlContext", "ControlResult", "controller_names", "make_controller"]

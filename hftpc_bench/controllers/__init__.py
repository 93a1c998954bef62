"""Controllers behind the registry (registry.py): `make_controller(name, scenario)`."""

from hftpc_bench.controllers.base import ControlContext, ControlResult
from hftpc_bench.controllers.registry import controller_names, make_controller

__all__ = ["ControlContext", "ControlResult", "controller_names", "make_controller"]

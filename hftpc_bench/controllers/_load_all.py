"""Import every controller module so that each registers itself."""

from hftpc_bench.controllers.hftpc import offline, online  # noqa: F401
from hftpc_bench.controllers.qp_mpc import controller, robust  # noqa: F401

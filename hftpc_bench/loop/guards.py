"""Resource guards: a size estimate before the large arrays and LMIs are built.

A scenario with n = 200 states asks hftpc's LMI for a dense symmetric-basis map of 40000 x 20100
entries and more (measured: killed by the kernel at 24 GB); --steps 10^9 asks for arrays of
hundreds of GB. Both are refused up front (exit 2, naming the file and key) when the estimate
passes the limit, `HFTPC_BENCH_MAX_MEMORY_GB` (default 2 GB), which a user with a bigger machine
raises. The estimates are deliberately simple and measured, not exact:

* hftpc / hftpc-offline: 700 bytes x L x n_z^4 (n_z the LMI state dimension, L the vertices of
  the largest vertex set): measured peak resident memory above the interpreter's, one vertex,
  n_z = 20: 138 MB (estimate 112 MB), n_z = 30: 520 MB (567 MB), n_z = 60: 8.2 GB (9.1 GB);
* qp-mpc: 48 bytes x (n_z + m) N x m N (the condensed prediction and cost matrices);
* the closed loop: per step the recorded columns, their DataFrame and the concatenated table.

The per-controller estimates are the controllers' own (`memory_estimate` of their Settings:
controllers/hftpc/settings.py, controllers/qp_mpc/settings.py). Because the limit bounds the
largest LMI up front, a solver call that cannot be interrupted
(a signal waits until it returns) is bounded too.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from hftpc_bench.model.records import Scenario

MEMORY_LIMIT_ENV = "HFTPC_BENCH_MAX_MEMORY_GB"
DEFAULT_LIMIT_GB = 2.0


@dataclass(frozen=True)
class Estimate:
    what: str
    bytes: float
    key: tuple  # the key path of the file that drives the size


def memory_limit_bytes() -> float:
    """The limit from the environment (GB), else the default; a bad value is an input error."""
    from hftpc_bench.errors import InputError

    raw = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if not raw:
        return DEFAULT_LIMIT_GB * 1e9
    try:
        gb = float(raw)
    except ValueError:
        gb = math.nan
    if not gb > 0 or not math.isfinite(gb):
        raise InputError(f"{MEMORY_LIMIT_ENV} must be a positive number of GB; got {raw!r}",
                         key=MEMORY_LIMIT_ENV)
    return gb * 1e9


def estimates(sc: Scenario, controllers: tuple[str, ...] | list[str], steps: int) -> list[Estimate]:
    model = sc.model
    n, m, p, q = model.n, model.m, model.p, len(model.tracked)
    out = []
    cols = 2 * (q + 4 * p + 2 * n + 3 * m) + 4 * p + 3 * n + 2 * m + 20
    per_step = 8 * cols + 40 * m * n + 200  # + the applied gain as a list of Python floats
    out.append(Estimate(f"the closed loop's recorded steps ({steps} steps, {cols} columns)",
                        3.0 * steps * per_step * max(len(controllers), 1), ("steps",)))
    for name in controllers:  # each controller's own estimate (its Settings)
        if name in sc.controller_settings:
            own = sc.settings_of(name).memory_estimate(sc, name)
            if own is not None:
                out.append(Estimate(*own))
    return out


def too_large(sc: Scenario, controllers: tuple[str, ...] | list[str],
              steps: int) -> tuple[Estimate, float] | None:
    """The first estimate beyond the limit, with the limit; None if everything fits."""
    limit = memory_limit_bytes()
    for est in estimates(sc, controllers, steps):
        if est.bytes > limit:
            return est, limit
    return None


def message(est: Estimate, limit: float) -> str:
    return (f"{est.what} needs an estimated {est.bytes / 1e9:.3g} GB of memory, beyond the "
            f"limit of {limit / 1e9:g} GB (set {MEMORY_LIMIT_ENV} to raise it; see "
            "docs/bad-inputs.md)")

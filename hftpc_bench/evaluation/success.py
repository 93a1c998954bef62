"""One meaning of "success" for a closed loop, shared by `suite`, `sweep` and the API.

docs/benchmark-sets.md "Outcome, success, and the report": a run is a success when it
completed (no divergence, no error, no wall-clock stop), the tracked output converged into
the scenario's band, no input or output bound was violated beyond VIOLATION_TOL x
max(1, |bound|), and every step applied a fresh solution (no failed and no uncertified step).
A sweep once called hftpc 100 % successful at fault magnitude 0.95 with IAE 2.5 and 66
failed steps, because it only read the run status: every caller now reads these reasons.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

VIOLATION_TOL = 1e-6  # of max(1, |bound|): what counts as a constraint violation


def bound_scale(sc) -> float:
    """max(1, largest finite |bound|) of the scenario's model (the violation's scale)."""
    b = sc.model.bounds
    finite = np.concatenate([np.asarray(v, float).ravel() for v in
                             (b.u_min, b.u_max, b.y_min, b.y_max)])
    finite = finite[np.isfinite(finite)]
    return max(1.0, float(np.abs(finite).max())) if finite.size else 1.0


def failure_reasons(summary: Mapping, scale: float = 1.0) -> list[str]:
    """Why a controller's summary (summary.json's entry) is not a success; [] = success."""
    why = []
    rs = summary.get("run_status", "failed")
    if rs not in ("ok", None) or summary.get("status") in ("diverged", "failed"):
        why.append(f"run {rs if rs not in ('ok', None) else summary.get('status')}" +
                   (f": {summary.get('message')}" if summary.get("message") else ""))
    met = summary.get("metrics") or {}
    # a fault during the initial transient ends its phase: converging after it counts
    if (not why and met.get("convergence_time_s") is None
            and met.get("convergence_time_faulty_s") is None):
        why.append("not converged into the band")
    viol = met.get("max_violation")
    if viol is not None and viol > VIOLATION_TOL * scale:
        why.append(f"constraint violation {viol:.3g}")
    if int(summary.get("failed_steps") or 0):
        why.append(f"{summary['failed_steps']} failed step(s) (fallback applied)")
    if int(summary.get("uncertified_steps") or 0):
        why.append(f"{summary['uncertified_steps']} uncertified step(s)")
    return why


__all__ = ["VIOLATION_TOL", "bound_scale", "failure_reasons"]

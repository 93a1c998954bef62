"""The scenario facts only the figures need, stored in summary.json's meta["figures"] so
`hftpc-bench report` redraws them from the run directory alone: the T–S memberships of a
fuzzy scenario (to draw its rule weights, not a hard switch) and the fault detector's
threshold and hold (to draw ||f_hat|| against them)."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any


def figure_meta(sc: Any) -> dict[str, Any]:
    sw = sc.model.switching
    ob = sc.observer
    out: dict[str, Any] = {"detector": {"threshold": float(ob.detection_threshold),
                                        "hold": int(ob.detection_hold),
                                        "estimate": str(ob.estimate)}}
    if sw.kind == "fuzzy":
        out["fuzzy"] = {"premise_index": int(sw.premise_index),
                        "memberships": [asdict(m) for m in sw.memberships]}
    return out

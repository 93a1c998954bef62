"""The stability verdict of a closed loop (performance.closed_loop_growth), typed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Stability:
    """performance.closed_loop_growth's verdict, and rho(A + BF) where that is the loop
    (None otherwise; studies/run.py's true_closed_loop_radius)."""

    growth_rate: float
    verdict: str  # growing | converging | bounded | undefined
    window_steps: int
    spectral_radius: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"growth_rate": self.growth_rate, "verdict": self.verdict,
                "window_steps": self.window_steps, "spectral_radius": self.spectral_radius}

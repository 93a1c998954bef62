"""The base of every controller's settings: one frozen pydantic model per controller.

The same model validates the YAML's `controllers.<name>` section (spec/build_world.py) and is
what the controller reads at run time, so a setting is defined once, next to its controller.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, FiniteFloat, field_validator


def not_bool(v: Any) -> Any:
    """YAML's true/false are not counts (pydantic would read `steps: true` as 1)."""
    if isinstance(v, bool):
        raise ValueError("expected an integer, not true/false")
    return v


Count = Annotated[int, BeforeValidator(not_bool)]


class ControllerSettings(BaseModel):
    """Frozen, unknown keys refused; `preview_steps` says how many reference samples beyond
    step k the controller reads (the closed loop sizes its reference preview from it)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    # what the controller is handed of the observer's fault estimate (closed_loop.py):
    # "estimate" f_hat and the detector's flag; "none" f_hat = 0 and no detection (the
    # dissertation's "MPC approach"; docs/methods.md "Fault accommodation")
    fault_accommodation: Literal["estimate", "none"] = "estimate"
    # this controller's own observer: the keys of the scenario's `observer:` that differ
    # (spec/build_observer.py validates them); None: the scenario's observer
    observer: dict[str, Any] | None = None

    def preview_steps(self) -> int:
        return 0

    def memory_estimate(self, sc: Any, name: str) -> tuple[str, float, tuple] | None:
        """(what, bytes, the file's key that drives the size) of this controller's largest
        design-time array, checked up front against the memory limit (loop/guards.py);
        None: nothing large."""
        return None


class ReblendSettings(ControllerSettings):
    """T-S models: the largest membership change for which a controller keeps what it
    computed from the blended model (qp-mpc: the prediction; hftpc: the target)."""

    # reuse the blended model while max_i |h_i - h_i(last rebuild)| is at most this; 0
    # rebuilds it every step (exact). 1e-2: fuzzy_pendulum IAE within 0.07 % of the exact
    # one, inputs within 0.05 % of the bound (docs/scenario-format.md)
    reblend_tolerance: FiniteFloat = 1e-2

    @field_validator("reblend_tolerance")
    @classmethod
    def _non_negative_tolerance(cls, v: float) -> float:
        if v < 0:
            raise ValueError("reblend_tolerance must be >= 0 (the largest membership change "
                             "for which what was computed from the blended T-S model is "
                             "reused; 0 recomputes it every step)")
        return v

"""The measured-state estimator (`observer.design: measured_state`): the whole state is
measured, x_hat(k) = C^+ y(k) of the current mode; no fault estimate, no filter dynamics."""

from __future__ import annotations

import numpy as np

from hftpc_bench.errors import DesignError
from hftpc_bench.estimation.base import Estimate
from hftpc_bench.estimation.registry import SettingsProblem, register
from hftpc_bench.model.records import ControllerModel, ObserverSettings


def _problems(settings: ObserverSettings, model: ControllerModel) -> list[SettingsProblem]:
    """No fault to estimate, and C of every mode of full column rank."""
    if settings.estimate != "none":
        return [SettingsProblem("observer design 'measured_state' estimates no faults; set "
                                "observer.estimate: none", ("estimate",))]
    for i, md in enumerate(model.modes):
        rank = np.linalg.matrix_rank(md.C)
        if rank < model.n:
            return [SettingsProblem(f"observer design 'measured_state' needs the whole state "
                                    f"measured, but C has rank {rank} < {model.n}",
                                    ("model", "modes", i, "C"), from_top=True)]
    return []


class MeasuredState:
    """`step(y, u_prev, k, weights) -> Estimate`: the least-squares state of y."""

    def __init__(self, model: ControllerModel, settings: ObserverSettings,
                 x0_hat: np.ndarray) -> None:
        self.model = model
        self.m, self.p = model.m, model.p
        for md in model.modes:
            if np.linalg.matrix_rank(md.C) < model.n:
                raise DesignError(f"observer design 'measured_state' needs the whole state "
                                  f"measured, but C of mode '{md.name}' has rank "
                                  f"{np.linalg.matrix_rank(md.C)} < {model.n}")
        if settings.estimate != "none":
            raise DesignError("observer design 'measured_state' estimates no faults; set "
                              "observer.estimate: none")

    def step(self, y: np.ndarray, u_prev: np.ndarray, k: int, weights: np.ndarray) -> Estimate:
        md = self.model.modes[int(np.argmax(weights))]
        x_hat = np.linalg.lstsq(md.C, y, rcond=None)[0]
        return Estimate(x_hat, np.zeros(self.m), np.zeros(self.p), 0.0)


register("measured_state", check=_problems)(MeasuredState)

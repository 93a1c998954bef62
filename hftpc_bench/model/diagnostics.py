"""Design-time facts about a scenario, in plain words (used by `validate` and manifests)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hftpc_bench.estimation.registry import estimator_entry
from hftpc_bench.model.records import Scenario
from hftpc_bench.model.systems import ctrb_rank, obsv_rank, spectral_radius, uncontrollable_modes


@dataclass
class Diagnosis:
    facts: list[str] = field(default_factory=list)  # neutral information
    warnings: list[str] = field(default_factory=list)  # things a user must know
    radii: list[float] = field(default_factory=list)  # open-loop spectral radius per mode

    def radius_text(self) -> str:
        worst = max(self.radii, default=0.0)
        tag = (" (open-loop unstable)" if worst > 1 + 1e-9 else
               " (marginally stable)" if worst > 1 - 1e-9 else "")
        return "spectral radius " + "/".join(f"{r:.4g}" for r in self.radii) + tag


def diagnose(sc: Scenario) -> Diagnosis:
    d = Diagnosis()
    model = sc.model
    for md in model.modes:
        rho = spectral_radius(md.A + md.Ad)
        label = f"mode '{md.name}'"
        d.radii.append(rho)
        n = md.n
        rc = ctrb_rank(md.A, md.B)
        if rc < n:
            bad = uncontrollable_modes(md.A, md.B)
            worst = [lam for lam in bad if abs(lam) >= 1 - 1e-9]
            eigs = ", ".join(f"{lam.real:.4g}" for lam in bad)
            if worst:
                d.warnings.append(
                    f"{label} is not controllable (rank {rc} of {n}) and not stabilizable: "
                    f"eigenvalue(s) {eigs} cannot be moved by the input")
            else:
                d.warnings.append(f"{label} is not controllable (rank {rc} of {n}); stabilizable "
                                  f"(uncontrollable eigenvalue(s) {eigs} are stable)")
        ro = obsv_rank(md.A, md.C)
        if ro < n:
            d.warnings.append(f"{label} is not observable from y (rank {ro} of {n})")
    # what the estimator design says of the model (the augmented observer: detectability)
    d.warnings.extend(estimator_entry(sc.observer.design).warnings(model, sc.observer))
    if model.delay.delayed:
        d.facts.append(f"state delay in [{model.delay.d_min}, {model.delay.d_max}] samples")
    if np.any(model.loe_max > 0):
        d.facts.append(f"actuator loss-of-effectiveness bounds {model.loe_max.tolist()}")
    return d

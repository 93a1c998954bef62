"""Augmented-state fault observer (docs/formulations.md section 5), registered as the
observer designs `kalman`, `poles` and `lmi` (estimation/registry.py): one estimator, three
ways of computing its gain.

z = [x; f] with f the additive actuator fault (through E) or the additive sensor fault,
modelled as a random walk. Filter form: the controller at step k gets x(k|k), f(k|k).
Delayed states enter as known inputs Ad x_hat(k-d_nom) (d_nom = the delay bounds' midpoint).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import place_poles

from hftpc_bench.errors import DesignError
from hftpc_bench.estimation.base import Estimate
from hftpc_bench.estimation.registry import SettingsProblem, register
from hftpc_bench.model.records import ControllerModel, Mode, ObserverSettings
from hftpc_bench.model.systems import unobservable_modes

#: the gain designs of the augmented observer (the `observer.design` names it registers)
DESIGNS = ("kalman", "poles", "lmi")


def augmented_pair(mode: Mode, estimate: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_bar, B_bar, C_bar) of the fault-augmented model of one mode."""
    n, m, p = mode.n, mode.m, mode.p
    if estimate == "actuator":
        q = m
        Abar = np.block([[mode.A, mode.E], [np.zeros((q, n)), np.eye(q)]])
        Cbar = np.hstack([mode.C, np.zeros((p, q))])
    elif estimate == "sensor":
        q = p
        Abar = np.block([[mode.A, np.zeros((n, q))], [np.zeros((q, n)), np.eye(q)]])
        Cbar = np.hstack([mode.C, np.eye(p)])
    else:
        q = 0
        Abar, Cbar = np.array(mode.A), np.array(mode.C)
    Bbar = np.vstack([mode.B, np.zeros((q, m))])
    return Abar, Bbar, Cbar


def detectability_report(model: ControllerModel, estimate: str) -> list[str]:
    """Plain-words problems: modes whose augmented pair (A_bar, C_bar) is not detectable."""
    problems = []
    for md in model.modes:
        Abar, _, Cbar = augmented_pair(md, estimate)
        bad = [lam for lam in unobservable_modes(Abar, Cbar) if abs(lam) >= 1 - 1e-9]
        if bad:
            what = {"actuator": "with actuator-fault estimation",
                    "sensor": "with sensor-fault estimation", "none": ""}[estimate]
            problems.append(
                f"mode '{md.name}' is not detectable {what}: unobservable eigenvalue(s) "
                f"{', '.join(f'{lam.real:.3g}' for lam in bad)} on or outside the unit circle")
    return problems


def _filter_gain(Abar, Cbar, settings: ObserverSettings, n: int, mode_name: str) -> np.ndarray:
    N, p = Abar.shape[0], Cbar.shape[0]
    if settings.design == "kalman":
        W = np.diag([settings.process_cov_state] * n + [settings.process_cov_fault] * (N - n))
        V = np.diag(np.broadcast_to(np.asarray(settings.measurement_cov, float), (p,)))
        try:
            P = solve_discrete_are(Abar.T, Cbar.T, W, V)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(f"observer gain for mode '{mode_name}': the Riccati equation has no "
                              f"stabilising solution ({exc}); the pair is not detectable") from None
        return P @ Cbar.T @ np.linalg.inv(Cbar @ P @ Cbar.T + V)
    if settings.design == "poles":
        poles = np.array(settings.poles) if settings.poles else np.linspace(0.5, 0.7, N)
        if len(poles) != N:
            raise DesignError(f"observer design 'poles' needs {N} poles (augmented state), got "
                              f"{len(poles)}")
        L = place_poles(Abar.T, Cbar.T, poles).gain_matrix.T
    elif settings.design == "lmi":
        L = _lmi_predictor_gain(Abar, Cbar, settings.decay_rate)
    else:
        raise DesignError(f"the augmented fault observer has no design '{settings.design}' "
                          f"(its designs: {', '.join(DESIGNS)})")
    try:
        return np.linalg.solve(Abar, L)
    except np.linalg.LinAlgError:
        raise DesignError(f"observer mode '{mode_name}': A_bar is singular, use design 'kalman'"
                          ) from None


def _lmi_predictor_gain(Abar: np.ndarray, Cbar: np.ndarray, decay: float) -> np.ndarray:
    """L = P^-1 W from [decay^2 P, (P A - W C)'; *, P] > 0: the error contracts at least by
    `decay` per step in the P-norm (without a rate, min ||W|| gives a barely stable gain)."""
    import cvxpy as cp

    N, p = Abar.shape[0], Cbar.shape[0]
    P = cp.Variable((N, N), symmetric=True)
    W = cp.Variable((N, p))
    M = P @ Abar - W @ Cbar
    blk = cp.bmat([[decay**2 * P, M.T], [M, P]])
    eps = 1e-6
    prob = cp.Problem(cp.Minimize(cp.norm(W, "fro")),
                      [0.5 * (blk + blk.T) >> eps * np.eye(2 * N), P >> np.eye(N)])
    prob.solve(solver="CLARABEL")
    if P.value is None:
        raise DesignError("observer LMI is infeasible: the augmented pair is not detectable")
    return np.linalg.solve(P.value, W.value)


class AugmentedFaultObserver:
    """`step(y, u_prev, k, weights) -> Estimate`; one gain per mode, blended for T-S models."""

    def __init__(self, model: ControllerModel, settings: ObserverSettings,
                 x0_hat: np.ndarray) -> None:
        self.model = model
        self.settings = settings
        self.estimate_kind = settings.estimate
        self.n, self.m, self.p = model.n, model.m, model.p
        self.d_nom = model.delay.nominal
        self.hist: deque[np.ndarray] = deque([np.array(x0_hat, float)] * (self.d_nom + 1),
                                             maxlen=self.d_nom + 1)
        problems = detectability_report(model, settings.estimate)
        if problems:
            raise DesignError("; ".join(problems) + ". Choose observer.estimate: none (or a "
                              "different fault to estimate) or measure more outputs.")
        self.pairs = [augmented_pair(md, settings.estimate) for md in model.modes]
        self.gains = [_filter_gain(Ab, Cb, settings, self.n, md.name)
                      for (Ab, _, Cb), md in zip(self.pairs, model.modes, strict=True)]
        self.N = self.pairs[0][0].shape[0]
        self.z = np.zeros(self.N)
        self.z[: self.n] = x0_hat
        self.started = False

    def _blend(self, weights: np.ndarray):
        idx = np.flatnonzero(weights > 1e-12)
        if len(idx) == 1:
            i = int(idx[0])
            md = self.model.modes[i]
            return self.pairs[i] + (self.gains[i], md.Ad, md.c)
        parts = [sum(weights[i] * self.pairs[i][j] for i in idx) for j in range(3)]
        M = sum(weights[i] * self.gains[i] for i in idx)
        Ad = sum(weights[i] * self.model.modes[i].Ad for i in idx)
        c = sum(weights[i] * self.model.modes[i].c for i in idx)
        return (*parts, M, Ad, c)

    def step(self, y: np.ndarray, u_prev: np.ndarray, k: int, weights: np.ndarray) -> Estimate:
        Abar, Bbar, Cbar, M, Ad, c = self._blend(weights)
        if self.started:
            known = np.zeros(self.N)
            # hist[0] is x_hat(k-1), hist[d] is x_hat(k-1-d)
            known[: self.n] = Ad @ self.hist[self.d_nom] + c
            z_pred = Abar @ self.z + Bbar @ u_prev + known
        else:
            z_pred = self.z
            self.started = True
        innovation = y - Cbar @ z_pred
        self.z = z_pred + M @ innovation
        x_hat = self.z[: self.n].copy()
        self.hist.appendleft(x_hat)
        fa = self.z[self.n:] if self.estimate_kind == "actuator" else np.zeros(self.m)
        fs = self.z[self.n:] if self.estimate_kind == "sensor" else np.zeros(self.p)
        return Estimate(x_hat, np.array(fa), np.array(fs), float(np.linalg.norm(innovation)))


def _pole_problems(settings: ObserverSettings, model: ControllerModel) -> list[SettingsProblem]:
    """Design `poles` with poles given: one per augmented state, none repeated more often
    than there are outputs (place_poles cannot place it)."""
    poles = settings.poles
    if settings.design != "poles" or not poles:
        return []
    n_aug = model.n + {"actuator": model.m, "sensor": model.p}.get(settings.estimate, 0)
    if len(poles) != n_aug:
        return [SettingsProblem(f"observer design 'poles' needs {n_aug} poles (the augmented "
                                f"state with estimate '{settings.estimate}'), found "
                                f"{len(poles)}", ("poles",), dimension=True)]
    worst = max(poles.count(v) for v in poles)
    if worst > model.p:
        return [SettingsProblem(f"a pole repeated {worst} times cannot be placed with "
                                f"{model.p} output(s)", ("poles",))]
    return []


def _detectability(model: ControllerModel, settings: ObserverSettings) -> list[str]:
    return detectability_report(model, settings.estimate)


def _augmented(model: ControllerModel, settings: ObserverSettings,
               x0_hat: np.ndarray) -> AugmentedFaultObserver:
    return AugmentedFaultObserver(model, settings, x0_hat)


for _design in DESIGNS:
    register(_design, check=_pole_problems, warnings=_detectability)(_augmented)

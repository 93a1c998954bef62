"""The vertex set a min-max LMI is taken over: modes x actuator-effectiveness corners x delays.

docs/formulations.md sections 3 and 4. The "healthy" set holds the parametric corners of the
chosen modes; the "faulty" set adds the loss-of-effectiveness corners B diag(1 - rho),
rho_i in {0, loe_max_i}, used once a fault is detected (Algorithm 3.2). Delays enter either
exactly, as augmented-state realizations for every d in [d_min, d_max] ("augmented"), or
through the Lyapunov-Krasovskii LMI, which keeps (A_j, Ad_j, B_j) as they are ("lk").
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import ControllerModel
from hftpc_bench.model.systems import augment_cols, delay_augment

Method = Literal["none", "augmented", "lk"]


@dataclass(frozen=True)
class VertexSet:
    """Vertices (A_j, B_j, Ad_j) of one min-max problem; all tuples have `size` entries.

    method: "none" (no delay, plain Kothare on x), "augmented" (A_j, B_j act on
    z = [x_k; ...; x_{k-d_max}], Ad_j is zero), "lk" (A_j, Ad_j, B_j on x, the delay is
    handled by the Lyapunov-Krasovskii LMI). `C` holds each vertex's output matrix in the
    same coordinates as A_j; `mode_index` the mode each vertex came from.

    `delay_keep` (augmented only): the components of x that any Ad reads. The delayed copies
    store only those, z = [x_k; S x_{k-1}; ...; S x_{k-d_max}] with S the selection; this is
    exact (the other delayed components never act on the future) and much smaller when Ad
    is sparse (the pendulum's Ad reads one of four states: nz = 7 instead of 16).
    None means all components (z = [x_k; ...; x_{k-d_max}], docs/formulations.md 4(a)).
    """

    name: str
    A: tuple[np.ndarray, ...]
    B: tuple[np.ndarray, ...]
    Ad: tuple[np.ndarray, ...]
    method: Method
    size: int
    C: tuple[np.ndarray, ...] = ()
    mode_index: tuple[int, ...] = ()
    modes: tuple[int, ...] = ()
    faulty: bool = False
    d_min: int = 0
    d_max: int = 0
    n: int = 0  # dimension of x
    delay_keep: tuple[int, ...] | None = None  # augmented: stored delayed components

    @property
    def nz(self) -> int:
        """Dimension of the state the LMI's Q acts on."""
        return int(self.A[0].shape[0])

    @property
    def m(self) -> int:
        return int(self.B[0].shape[1])

    @cached_property
    def keep_index(self) -> np.ndarray:
        """delay_keep as an index array (what a step indexes the history with)."""
        return np.array(self.delay_keep if self.delay_keep is not None else (), dtype=np.intp)

    @property
    def dbar(self) -> int:
        """Number of delay values d_max - d_min + 1 (the LK functional's weight)."""
        return self.d_max - self.d_min + 1


def delay_augment_reduced(A: np.ndarray, Ad: np.ndarray, B: np.ndarray, d: int, d_max: int,
                          keep: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Exact augmented model on z = [x_k; S x_{k-1}; ...; S x_{k-d_max}], S = I[keep].

    Requires Ad[:, j] = 0 for every j not in `keep`. With keep = all it equals
    systems.delay_augment.
    """
    n = A.shape[0]
    keep = list(keep)
    q = len(keep)
    N = n + q * d_max
    Abar = np.zeros((N, N))
    Abar[:n, :n] = A
    if d == 0:
        Abar[:n, :n] += Ad
    elif q:
        Abar[:n, n + (d - 1) * q:n + d * q] += Ad[:, keep]
    if d_max >= 1 and q:
        Abar[n:n + q, :n] = np.eye(n)[keep]
        for i in range(2, d_max + 1):
            Abar[n + (i - 1) * q:n + i * q, n + (i - 2) * q:n + (i - 1) * q] = np.eye(q)
    Bbar = np.zeros((N, B.shape[1]))
    Bbar[:n] = B
    return Abar, Bbar


def delayed_components(model: ControllerModel, tol: float = 0.0) -> tuple[int, ...]:
    """Indices j with a nonzero column Ad[:, j] in any mode or vertex."""
    n = model.n
    used = np.zeros(n, bool)
    for md in model.modes:
        for v in md.vertices:
            used |= np.any(np.abs(np.asarray(v.Ad)) > tol, axis=0)
        used |= np.any(np.abs(np.asarray(md.Ad)) > tol, axis=0)
    return tuple(int(j) for j in np.flatnonzero(used))


def lmi_state(vs: VertexSet, dev_hist: np.ndarray) -> np.ndarray:
    """The LMI's state from the deviation history (rows x(k), x(k-1), ..., x(k-d_max)).

    "none" and "lk": x(k); "augmented": the stacked history (only `delay_keep` components
    of the delayed rows when reduced).
    """
    hist = np.asarray(dev_hist, float)
    if vs.method != "augmented":
        return hist[0].copy()
    past = hist[1:vs.d_max + 1]
    if vs.delay_keep is not None:
        past = past[:, vs.keep_index]
    return np.concatenate([hist[0], past.ravel()])


def loe_corners(loe_max: np.ndarray) -> list[np.ndarray]:
    """Effectiveness factors diag(1 - rho) at every corner rho_i in {0, loe_max_i}.

    Actuators with loe_max_i = 0 contribute no corner, so a fault-free model yields [I].
    """
    loe = np.asarray(loe_max, float).ravel()
    choices = [(0.0, float(r)) if r > 0 else (0.0,) for r in loe]
    return [np.diag(1.0 - np.array(rho)) for rho in itertools.product(*choices)]


def _same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return all(x.shape == y.shape and np.allclose(x, y, rtol=1e-12, atol=1e-12 * max(
        1.0, float(np.abs(x).max(initial=0.0)))) for x, y in zip(a, b, strict=True))


def resolve_method(model: ControllerModel, method: str) -> Method:
    """The delay method actually used: "none" when the model has no delay."""
    if model.delay.d_max == 0:
        return "none"
    if method not in ("augmented", "lk"):
        raise DesignError(f"unknown delay method '{method}'; known: augmented, lk")
    return method  # type: ignore[return-value]


def build_vertex_set(model: ControllerModel, modes: Sequence[int] | None = None,
                     faulty: bool = False, method: str = "augmented",
                     name: str | None = None, reduce_delay: bool = False) -> VertexSet:
    """The vertex set over `modes` (default: all), with LOE corners if `faulty`.

    Duplicates (e.g. a mode given twice, or an actuator whose corner equals the healthy one)
    are removed, since every extra vertex costs one LMI block per solve. `reduce_delay`
    (augmented only) stores only the delayed components some Ad reads (see VertexSet).
    """
    all_modes = tuple(range(len(model.modes)))
    chosen = all_modes if modes is None else tuple(int(i) for i in modes)
    if not chosen or any(i < 0 or i >= len(model.modes) for i in chosen):
        raise DesignError(f"vertex set over modes {list(chosen)}: the model has modes "
                          f"0..{len(model.modes) - 1}")
    meth = resolve_method(model, method)
    d_min, d_max = model.delay.d_min, model.delay.d_max
    corners = loe_corners(model.loe_max) if faulty else [np.eye(model.m)]
    keep = delayed_components(model) if (meth == "augmented" and reduce_delay) else None
    if keep is not None and len(keep) == model.n:
        keep = None
    entries: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = []
    for i in chosen:
        md = model.modes[i]
        for v in md.vertices:
            for lam in corners:
                B = np.asarray(v.B) @ lam
                A, Ad, C = np.asarray(v.A), np.asarray(v.Ad), np.asarray(md.C)
                if meth == "lk":
                    entries.append((A.copy(), B, Ad.copy(), C.copy(), i))
                    continue
                if meth != "augmented":
                    Cbar = C.copy()
                elif keep is None:
                    Cbar = augment_cols(C, d_max)
                else:
                    Cbar = np.hstack([C, np.zeros((C.shape[0], len(keep) * d_max))])
                for d in range(d_min, d_max + 1):
                    if keep is None:
                        Abar, Bbar = delay_augment(A, Ad, B, d, d_max)
                    else:
                        Abar, Bbar = delay_augment_reduced(A, Ad, B, d, d_max, keep)
                    entries.append((Abar, Bbar, np.zeros_like(Abar), Cbar, i))
    unique: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = []
    for e in entries:
        if not any(_same(e[:4], u[:4]) for u in unique):
            unique.append(e)
    for e in unique:
        for arr in e[:4]:
            arr.setflags(write=False)
    kind = "faulty" if faulty else "healthy"
    if name is None:
        name = kind if chosen == all_modes else kind + ":" + "+".join(
            model.modes[i].name for i in chosen)
    return VertexSet(name=name, A=tuple(e[0] for e in unique), B=tuple(e[1] for e in unique),
                     Ad=tuple(e[2] for e in unique), method=meth, size=len(unique),
                     C=tuple(e[3] for e in unique), mode_index=tuple(e[4] for e in unique),
                     modes=chosen, faulty=faulty, d_min=d_min, d_max=d_max, n=model.n,
                     delay_keep=keep)


def has_fault_corners(model: ControllerModel) -> bool:
    return bool(np.any(np.asarray(model.loe_max) > 0))


__all__ = ["VertexSet", "build_vertex_set", "delay_augment_reduced", "delayed_components",
           "has_fault_corners", "lmi_state", "loe_corners", "resolve_method"]

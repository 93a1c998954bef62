"""Scenarios and step data shared by the tests of the hftpc modules."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hftpc_bench.controllers.base import ControlContext
from hftpc_bench.controllers.hftpc.online import HFTPC
from hftpc_bench.controllers.hftpc.polytope import build_vertex_set
from hftpc_bench.controllers.hftpc.step_data import deviation_bounds, lmi_structure, scaled_data
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]
VALIDATION = ROOT / "scenarios" / "validation"
PENDULUM = ROOT / "scenarios" / "fuzzy_pendulum.yaml"


def ctx(x, k: int = 0, *, hist=None, weights=(1.0,), fault: bool = False, fa=None, m: int = 1,
        p: int = 2, r: float = 0.0) -> ControlContext:
    x = np.asarray(x, float)
    return ControlContext(
        k=k, t=0.1 * k, x_hat=x, x_hist=x[None] if hist is None else np.asarray(hist, float),
        fa_hat=np.zeros(m) if fa is None else np.asarray(fa, float), fs_hat=np.zeros(p),
        mode_weights=np.asarray(weights, float), reference=np.array([r]),
        reference_preview=np.array([[r]]), fault_detected=fault, u_prev=np.zeros(m))


SERVO_LIKE = """
name: servo_like
Ts: 0.1
steps: 20
model:
  modes:
    - name: servo1
      A: [[1.120, 0.213, -0.335], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
      B: [[1.0], [0.0], [0.0]]
      C: [[0.0541, 0.1150, 0.0001]]
    - name: servo2
      A: [[-0.5, -0.053, 0.1], [0.8, 0.1, 0.0], [0.0, 0.0, 1.0]]
      B: [[1.0], [0.0], [0.0]]
      C: [[0.0541, 0.1150, 0.0001]]
  weights: {Q0: 1.0, R0: 0.5}
  bounds: {u_max: [5.0]}
  switching:
    kind: regions
    regions: [{mode: 0, index: 0, op: ">=", value: 0.0}]
    default_mode: 1
reference: {kind: constant, value: 0.0}
initial: {x0: [1.0, -0.5, 0.5], x0_hat: [1.0, -0.5, 0.5]}
observer: {design: kalman, estimate: none}
controllers: {run: [hftpc], hftpc: {per_mode_remedy: REMEDY}}
"""


def pendulum_step_data(method: str = "lk"):
    """The pendulum's faulty vertex set and its data at x(0) (what step 0 would solve)."""
    sc = load_scenario(PENDULUM)
    sc = with_settings(sc, "hftpc", delay_method=method)
    ctrl = HFTPC(sc, design=False)
    vs = build_vertex_set(ctrl.model, None, faulty=True, method=ctrl.method, reduce_delay=True)
    struct = lmi_structure(ctrl.model, vs)
    x0 = np.asarray(sc.x0_hat, float)
    hist = np.tile(x0, (ctrl.model.delay.d_max + 1, 1))
    v, w = deviation_bounds(ctrl.model, struct, ctrl.model.modes[0], np.zeros(1), np.zeros(4))
    data, s = scaled_data(struct, hist, v, w)
    return struct, data, s

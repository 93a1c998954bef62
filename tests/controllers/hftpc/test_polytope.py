"""The min-max vertex set: counts, augmented matrices, duplicates, the reduced delay state."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.controllers.hftpc.polytope import (
    build_vertex_set,
    delay_augment_reduced,
    delayed_components,
    lmi_state,
    loe_corners,
)
from hftpc_bench.errors import DesignError
from hftpc_bench.model.systems import delay_augment
from hftpc_bench.spec.scenario import load_scenario_text

TWO_MODES = """
name: polytope_counts
Ts: 0.1
steps: 10
model:
  modes:
    - name: m1
      A: [[1.0, 0.1], [0.0, 0.9]]
      B: [[0.0, 0.1], [0.1, 0.0]]
      C: [[1.0, 0.0]]
      Ad: [[0.0, 0.0], [0.05, 0.02]]
      vertices:
        - {}
        - A: [[1.0, 0.1], [0.0, 0.5]]
    - name: m2
      A: [[0.8, 0.0], [0.1, 0.7]]
      B: [[0.1, 0.0], [0.0, 0.2]]
      C: [[1.0, 0.0]]
      Ad: [[0.0, 0.0], [0.03, 0.01]]
      vertices:
        - {}
        - A: [[0.8, 0.0], [0.1, 0.4]]
  delay: {min: DMIN, max: DMAX}
  faults: {loe_max: [0.3, 0.0]}
  weights: {Q0: 1.0, R0: 1.0}
  switching:
    kind: regions
    regions: [{mode: 0, index: 0, op: ">=", value: 0.0}]
    default_mode: 1
reference: {kind: constant, value: 0.0}
delay: {kind: constant, value: DMIN}
observer: {design: kalman, estimate: none}
"""


def healthy_set(model, **kw):
    """The pre-fault set (Omega_1): the parametric corners x delay realizations."""
    return build_vertex_set(model, faulty=False, **kw)


def faulty_set(model, **kw):
    """The post-detection set (Omega_1 u Omega_2): the healthy set x the LOE corners."""
    return build_vertex_set(model, faulty=True, **kw)


def _model(d_min: int = 1, d_max: int = 3, text: str = TWO_MODES):
    return load_scenario_text(text.replace("DMIN", str(d_min)).replace("DMAX", str(d_max))).model


def test_loe_corners_only_for_actuators_that_can_fail() -> None:
    corners = loe_corners(np.array([0.3, 0.0]))
    assert len(corners) == 2
    assert np.allclose(corners[0], np.eye(2))
    assert np.allclose(corners[1], np.diag([0.7, 1.0]))
    assert len(loe_corners(np.array([0.2, 0.4]))) == 4
    assert len(loe_corners(np.zeros(3))) == 1


def test_vertex_counts_are_modes_times_corners_times_delays() -> None:
    model = _model(1, 3)
    # 2 modes x 2 parametric corners x 3 delays (d = 1, 2, 3); LOE doubles it
    h = healthy_set(model)
    f = faulty_set(model)
    assert (h.size, f.size) == (12, 24)
    assert h.method == f.method == "augmented"
    assert h.nz == 2 * 4 and h.name == "healthy" and f.name == "faulty"
    assert len(h.A) == len(h.B) == len(h.Ad) == len(h.C) == h.size
    # LK keeps the delay out of the vertex list
    lk = faulty_set(model, method="lk")
    assert lk.size == 8 and lk.nz == 2 and lk.dbar == 3
    # a subset of modes
    one = healthy_set(model, modes=(1,))
    assert one.size == 6 and set(one.mode_index) == {1} and one.name == "healthy:m2"
    # no delay: method "none", delays do not multiply
    nodelay = faulty_set(_model(0, 0))
    assert nodelay.method == "none" and nodelay.size == 8 and nodelay.nz == 2


def test_augmented_matrices_of_a_known_case() -> None:
    model = _model(2, 2)
    vs = healthy_set(model, modes=(0,))
    assert vs.size == 2  # one delay value
    A = np.array([[1.0, 0.1], [0.0, 0.9]])
    Ad = np.array([[0.0, 0.0], [0.05, 0.02]])
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    expected = np.block([[A, Z2, Ad], [I2, Z2, Z2], [Z2, I2, Z2]])
    assert np.allclose(vs.A[0], expected)
    assert np.allclose(vs.B[0], np.vstack([model.modes[0].B, np.zeros((4, 2))]))
    assert np.allclose(vs.C[0], np.hstack([model.modes[0].C, np.zeros((1, 4))]))
    assert np.allclose(vs.Ad[0], 0.0)
    # d = 0 adds Ad to A directly
    A0, _ = delay_augment(A, Ad, np.zeros((2, 1)), 0, 2)
    assert np.allclose(A0[:2, :2], A + Ad)
    # the LOE corner scales the input column of actuator 0 only
    fv = faulty_set(model, modes=(0,))
    scales = sorted({round(float(b[1, 0] / model.modes[0].B[1, 0]), 6) for b in fv.B})
    assert scales == [0.7, 1.0]


def test_duplicates_are_removed() -> None:
    # both modes identical and the second parametric corner equal to the nominal one
    text = """
name: dup
Ts: 0.1
steps: 5
model:
  modes:
    - {A: [[0.9]], B: [[1.0]], C: [[1.0]], vertices: [{}, {A: [[0.9]]}, {A: [[0.5]]}]}
    - {A: [[0.9]], B: [[1.0]], C: [[1.0]], vertices: [{}, {A: [[0.5]]}]}
  faults: {loe_max: [0.0]}
  weights: {Q0: 1.0, R0: 1.0}
  switching: {kind: schedule, schedule: [{mode: 0, duration: 1.0}, {mode: 1, duration: 1.0}]}
reference: {kind: constant, value: 0.0}
observer: {design: measured_state, estimate: none}
"""
    model = load_scenario_text(text).model
    assert healthy_set(model).size == 2  # {0.9, 0.5}
    assert faulty_set(model).size == 2  # loe_max = 0 adds no corner


def test_reduced_delay_state_keeps_the_components_ad_reads() -> None:
    A = np.array([[1.0, 0.1, 0.0], [0.2, 0.9, 0.0], [0.0, 0.1, 0.8]])
    Ad = np.zeros((3, 3))
    Ad[:, 2] = [0.0, -0.05, -0.02]  # only x3 is read with delay (like the pendulum)
    B = np.array([[0.0], [1.0], [0.5]])
    rng = np.random.default_rng(3)
    d_max = 3
    hist = [rng.normal(size=3) for _ in range(d_max + 1)]  # oldest first
    for d in range(0, d_max + 1):
        Af, Bf = delay_augment(A, Ad, B, d, d_max)
        Ar, Br = delay_augment_reduced(A, Ad, B, d, d_max, [2])
        assert Ar.shape == (3 + d_max, 3 + d_max)
        zf = np.concatenate(hist[::-1])
        zr = np.concatenate([hist[-1]] + [h[[2]] for h in hist[-2::-1]])
        u = np.array([0.3])
        # same next x(k+1), and the reduced state is the selection of the full one
        assert np.allclose((Af @ zf + Bf @ u)[:3], (Ar @ zr + Br @ u)[:3])
        assert np.allclose((Ar @ zr)[3:], np.concatenate([(Af @ zf)[3 + 2::3]]))
    # with every component read, the reduction is the full augmentation
    Adf = np.full((3, 3), 0.01)
    assert np.allclose(delay_augment_reduced(A, Adf, B, 2, 2, [0, 1, 2])[0],
                       delay_augment(A, Adf, B, 2, 2)[0])


def test_reduced_vertex_set_and_lmi_state() -> None:
    text = TWO_MODES.replace("Ad: [[0.0, 0.0], [0.05, 0.02]]", "Ad: [[0.0, 0.0], [0.05, 0.0]]")
    text = text.replace("Ad: [[0.0, 0.0], [0.03, 0.01]]", "Ad: [[0.0, 0.0], [0.03, 0.0]]")
    model = _model(1, 3, text)
    assert delayed_components(model) == (0,)
    full = healthy_set(model)
    red = healthy_set(model, reduce_delay=True)
    assert full.delay_keep is None and red.delay_keep == (0,)
    assert (full.nz, red.nz) == (8, 5) and red.size == full.size
    hist = np.arange(8.0).reshape(4, 2)  # rows x(k), x(k-1), x(k-2), x(k-3)
    assert np.allclose(lmi_state(full, hist), hist.ravel())
    assert np.allclose(lmi_state(red, hist), [0, 1, 2, 4, 6])
    assert np.allclose(lmi_state(healthy_set(model, method="lk"), hist), [0, 1])


def test_bad_mode_subset_is_a_design_error() -> None:
    with pytest.raises(DesignError, match="modes 0..1"):
        build_vertex_set(_model(), modes=(5,))

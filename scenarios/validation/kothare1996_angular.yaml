# Kothare, Balakrishnan & Morari (1996), Automatica 32(10), Example 1: angular positioning.
# Robust, unconstrained case. Every number is from the paper ("kothare1996") unless marked.
name: kothare1996_angular
description: >
  Angular positioning system with uncertain viscous friction alpha in [0.1, 10]; the true
  plant has alpha = 9. Robust min-max MPC over the two vertices, no input constraint.
Ts: 0.1                      # kothare1996
steps: 40                    # stand-in: 4 s, long enough to settle
seed: 0
model:
  time: discrete
  modes:
    - name: angular
      # nominal model alpha = 1 (kothare1996): A(alpha) = [1 0.1; 0 1-0.1 alpha]
      A: [[1.0, 0.1], [0.0, 0.9]]
      B: [[0.0], [0.0787]]   # kothare1996
      C: [[1.0, 0.0], [0.0, 1.0]]  # derived: the paper uses state feedback (both states known)
      vertices:
        - A: [[1.0, 0.1], [0.0, 0.99]]   # alpha = 0.1 (kothare1996)
        - A: [[1.0, 0.1], [0.0, 0.0]]    # alpha = 10 (kothare1996)
  weights:
    Q0: [[1.0, 0.0], [0.0, 0.0]]  # Wx = C'C with C = [1 0] (kothare1996)
    R0: 2.0e-5                    # kothare1996
  tracked: [0]                    # the angle
plant:
  kind: linear
  modes:
    - A: [[1.0, 0.1], [0.0, 1.0]]   # A(alpha) = this + alpha * A_coeff
      B: [[0.0], [0.0787]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  parameter:
    name: alpha
    draw: fixed
    value: 9.0                      # kothare1996: true alpha = 9
    A_coeff: [[0.0, 0.0], [0.0, -0.1]]
reference: {kind: constant, value: 0.0}
initial:
  x0: [0.05, 0.0]                   # kothare1996
  x0_hat: [0.05, 0.0]
observer:
  design: measured_state            # state feedback as in the paper
  estimate: none
controllers:
  run: [hftpc, qp-mpc]
  hftpc: {fault_corners: false, compensate: false}
metrics: {band_abs: 0.0025, band_rel: 0.05}   # stand-in: 5 % of the initial 0.05 rad
sources:
  all: "Kothare, Balakrishnan, Morari (1996), Example 1"

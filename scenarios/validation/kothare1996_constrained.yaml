# Kothare, Balakrishnan & Morari (1996), Example 1, constrained case: |u| <= 2,
# alpha(k) time-varying, drawn uniformly in [0.1, 10] at every step (seeded).
name: kothare1996_constrained
description: >
  Angular positioning with |u| <= 2 and a time-varying alpha(k) in [0.1, 10];
  robust min-max MPC over the two vertices.
Ts: 0.1                      # kothare1996
steps: 80                    # stand-in: 8 s
seed: 0
model:
  time: discrete
  modes:
    - name: angular
      A: [[1.0, 0.1], [0.0, 0.9]]        # nominal alpha = 1 (kothare1996)
      B: [[0.0], [0.0787]]
      C: [[1.0, 0.0], [0.0, 1.0]]        # derived: state feedback as in the paper
      vertices:
        - A: [[1.0, 0.1], [0.0, 0.99]]   # alpha = 0.1
        - A: [[1.0, 0.1], [0.0, 0.0]]    # alpha = 10
  weights:
    Q0: [[1.0, 0.0], [0.0, 0.0]]          # kothare1996
    R0: 2.0e-5                            # kothare1996
  bounds:
    u_max: [2.0]                          # kothare1996
  tracked: [0]
plant:
  kind: linear
  modes:
    - A: [[1.0, 0.1], [0.0, 1.0]]
      B: [[0.0], [0.0787]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  parameter:
    name: alpha
    draw: per_step
    range: [0.1, 10.0]                    # kothare1996
    A_coeff: [[0.0, 0.0], [0.0, -0.1]]
reference: {kind: constant, value: 0.0}
initial:
  x0: [1.0, 0.0]                          # kothare1996
  x0_hat: [1.0, 0.0]
observer:
  design: measured_state
  estimate: none
controllers:
  run: [hftpc, qp-mpc]
  hftpc: {fault_corners: false, compensate: false}
  # hftpc-offline read hftpc's `compensate` before each controller had its own settings
  hftpc-offline: {compensate: false}
metrics: {band_abs: 0.05, band_rel: 0.0}  # |theta| < 0.05 as in docs/formulations.md section 9
sources:
  all: "Kothare, Balakrishnan, Morari (1996), Example 1"

# Fault test set (docs/benchmark-sets.md), problem process_actuator_bias: scenarios/switched_process.yaml with
# a +2 bias on input 1 at t = 1.0 s; the observer estimates sensor faults only: an
# actuator fault its model does not match.
# Source of the fault: stand-in.
name: process_actuator_bias
description: >
  switched_process.yaml with one fault:
  a +2 bias on input 1 at t = 1.0 s; the observer estimates sensor faults only: an
  actuator fault its model does not match.
Ts: 0.1                      # stand-in (not given)
steps: 180                   # stand-in: 18 s = 3 batches of 6 s
seed: 0
model:
  time: discrete
  modes:
    - name: phase1_injection
      A: [[0.675, 0.38], [0.002, 0.067]]     # dissertation
      B: [[0.01, 0.0], [0.001, 0.352]]       # dissertation
      C: [[1.0, 0.5]]                        # dissertation
    - name: phase2_holding
      A: [[0.054, 0.012], [0.0, 0.067]]      # dissertation
      B: [[0.01, 0.1], [0.01, 0.812]]        # dissertation
      C: [[1.0, 0.5]]                        # dissertation
  weights:
    Q0: 3.0                  # dissertation: Q0 = 3 I2
    R0: 1.0                  # dissertation: one weight for both inputs
  bounds:
    u_max: [10.0, 10.0]      # stand-in
  tracked: [0]
  switching:
    kind: schedule           # dissertation: mode 1 then mode 2 in each batch
    schedule:
      - {mode: 0, duration: 3.0}     # stand-in phase length
      - {mode: 1, duration: 3.0}     # stand-in phase length
    repeat: true
plant:
  kind: linear
reference:
  kind: phases
  phase_values: [1.0, 0.6]   # stand-in set-points per phase
initial:
  x0: [0.0, 0.0]
  x0_hat: [0.0, 0.0]         # dissertation
faults:                       # stand-in; unknown to the controllers
  - {target: actuator, index: 0, kind: bias, onset: 1.0, magnitude: 2.0}
noise:
  measurement_std: [0.002]   # stand-in
observer:
  design: kalman
  estimate: sensor           # additive sensor fault in the augmented state
  process_cov_state: 1.0e-4  # stand-in
  process_cov_fault: 1.0e-2  # stand-in: the sensor fault as a random walk
  measurement_cov: 4.0e-6    # derived: the measurement noise's variance, 0.002^2
  detection_threshold: 0.1
  detection_hold: 3
controllers:
  run: [hftpc, qp-mpc]
  # the dissertation's "MPC approach": qp-mpc without fault accommodation (a labelled
  # variant, docs/scenario-format.md); the suite's rows compare it with both controllers
  qp-mpc-plain: {base: qp-mpc, fault_accommodation: none}
  hftpc: {compensate: true}
metrics: {band_abs: 0.02, band_rel: 0.02}

# Robustness of both controllers to the third pneumatic fault of the hybrid arm (case C):
# its size x its onset, 4 x 3 = 12 points, each run by hftpc and qp-mpc on the same plant,
# delays and noise (one seed per point). Magnitudes above the model's loe_max (0.55) lie
# beyond what the controllers were designed for. Onset 3.0 overlaps the second fault (it
# lasts until 3.8 s, so the losses compound); onset 4.6 leaves the arm healthy from 3.8 s.
#   hftpc-bench sweep sweeps/arm_fault_grid.yaml --workers 2      # about 1.5 min on 2 cores
name: arm_fault_grid
description: third fault's magnitude x onset on the hybrid-actuator arm, both controllers
base: ../scenarios/hybrid_arm.yaml
# tasks run in this order, point by point: list the slowest controller first so the fast
# tasks fill the workers' idle time at the end
controllers: [hftpc, qp-mpc]
steps: 300                  # 6 s: every onset, then at least 1.4 s of the faulty phase
seed: 2024                  # master seed; point i runs with SeedSequence(2024).spawn(12)[i]
set:
  # the Lyapunov-Krasovskii delay treatment: ~40 ms per hftpc step on this arm instead of
  # ~1.7 s with the augmented state, so the sweep takes minutes, not hours
  controllers.hftpc.delay_method: lk
axes:
  - key: faults[2].magnitude
    values: [0.35, 0.55, 0.75, 0.95]
  - key: faults[2].onset
    values: [3.0, 3.8, 4.6]

# Robustness of both controllers to the third pneumatic fault of the hybrid arm (case C):
# its size x its onset, 4 x 2 = 8 points, each run by hftpc and qp-mpc on the same plant,
# delays and noise (one seed per point). Magnitudes above the model's loe_max (0.55) lie
# beyond what the controllers were designed for. Onset 3.0 overlaps the second fault (it
# lasts until 3.8 s, so the losses compound); at 3.8 the third fault replaces the second.
#   hftpc-bench sweep sweeps/arm_fault_grid.yaml --workers 2      # about 2 min on 2 cores
name: arm_fault_grid
description: third fault's magnitude x onset on the hybrid-actuator arm, both controllers
base: ../scenarios/hybrid_arm.yaml
# tasks run in this order, point by point: list the slowest controller first so the fast
# tasks fill the workers' idle time at the end
controllers: [hftpc, qp-mpc]
steps: 250                  # 5 s: both onsets, then at least 1.2 s of the last fault
seed: 2024                  # master seed; point i runs with SeedSequence(2024).spawn(8)[i]
# fixed overrides of every point would go under `set:`, e.g.
#   set: {controllers.hftpc.delay_method: lk, controllers.qp-mpc.horizon: 10}
axes:
  - key: faults[2].magnitude
    values: [0.35, 0.55, 0.75, 0.95]
  - key: faults[2].onset
    values: [3.0, 3.8]

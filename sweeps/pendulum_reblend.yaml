# The reblend_tolerance study of docs/scenario-format.md, reproducible: qp-mpc on the T-S
# pendulum (blended prediction), the tolerance swept over 4 points with the same seed at
# every point (the `seed` axis), so the points differ by the tolerance alone.
#   hftpc-bench sweep sweeps/pendulum_reblend.yaml --workers 2     # about 20 s on 2 cores
# Per task: iae and the timing in tasks.parquet;
# the rebuild count in each task's summary.
name: pendulum_reblend
description: reblend_tolerance of qp-mpc on the T-S pendulum
base: ../scenarios/fuzzy_pendulum.yaml
controllers: [qp-mpc]
seed: 0
axes:
  - key: seed
    values: [0]
  - key: controllers.qp-mpc.reblend_tolerance
    values: [0.0, 1.0e-4, 1.0e-3, 1.0e-2]

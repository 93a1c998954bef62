# The ablation of fault accommodation on hybrid_arm (issue 23): scenarios/hybrid_arm.yaml
# unchanged (plant, faults of case C, observer, settings) except `controllers:`, which runs
# each controller with and without the observer's fault estimate, in one run.
# The dissertation's "MPC approach" (Table 4.4) has no fault accommodation: that is
# `qp-mpc-plain` here. hftpc-no-comp is the same ablation of hftpc.
#
# Industrial robot arm with hybrid actuators (pneumatic muscle + electric motor),
# dissertation section IV.5, eq. (4.6); Table 4.4's fault case C with the 0.25 Hz reference.
# Table 4.2 (the arm's parameters) is lost: the physical parameters are stand-ins.
name: hybrid_arm_ablation
description: >
  One-link arm, state [theta, theta_dot, P], inputs [pneumatic torque command, motor torque],
  Ts = 20 ms, +-10 % mass/length variation, dry-friction delay of 1..2 samples, and the
  pneumatic faults of case C: 45 % loss at start-up, 35 % at 1.6 s, 55 % at 3.8 s.
  Tracking theta_ref = 0.3 (1 - cos(2 pi 0.25 t)).
Ts: 0.02                     # dissertation
steps: 400                   # stand-in: 8 s, two reference periods
seed: 0
model:
  time: continuous
  # derived: linearisation of the stand-in arm (plants/hybrid_arm.py defaults: m = 1.5 kg,
  # l_c = 0.15 m, I = 0.05 kg m^2, b = 0.1, tau_p = 0.1 s) about theta0 = 0.3 rad:
  # A = [[0,1,0],[m g l_c sin(theta0)/I, -b/I, 1/I],[0,0,-1/tau_p]],
  # B = [[0,0],[0,1/I],[1/tau_p,0]], c = gravity offset; vertices: mass and length x0.9 / x1.1
  modes:
    - name: arm
      A: [[0.0, 1.0, 0.0], [13.045740, -2.0, 20.0], [0.0, 0.0, -10.0]]
      B: [[0.0, 0.0], [0.0, 20.0], [10.0, 0.0]]
      C: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]      # stand-in: angle and pressure measured
      c: [0.0, -46.087051, 0.0]
      # derived: delayed dry-friction coupling -b_d theta_dot(t - d Ts) / I (continuous,
      # discretised by ZOH as a held input)
      Ad: [[0.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0]]
      vertices:
        - A: [[0.0, 1.0, 0.0], [14.495266, -2.743484, 27.434842], [0.0, 0.0, -10.0]]   # x0.9
          B: [[0.0, 0.0], [0.0, 27.434842], [10.0, 0.0]]
        - A: [[0.0, 1.0, 0.0], [11.859763, -1.502630, 15.026296], [0.0, 0.0, -10.0]]   # x1.1
          B: [[0.0, 0.0], [0.0, 15.026296], [10.0, 0.0]]
  delay: {min: 1, max: 2}    # stand-in: dry-friction delay, 1..2 samples
  faults:
    loe_max: [0.55, 0.0]     # dissertation: up to 55 % loss of the pneumatic actuator (case C)
  weights:
    Q0: 3.0                  # dissertation: Q0 = 3 I
    R0: 0.5                  # dissertation
  bounds:
    u_max: [8.0, 2.0]        # stand-in: PAM pair up to 8 N m, motor 2 N m
  tracked: [0]
  # labels for figures and tables (stand-in wording): the third state is the muscles' torque
  names: {states: [angle, angular rate, PAM torque], inputs: [PAM command, motor torque],
          outputs: [angle, PAM torque]}
  units: {states: [rad, rad/s, N m], inputs: [N m, N m], outputs: [rad, N m]}
plant:
  kind: hybrid_actuator_arm
  parameters:
    m: 1.5                   # stand-in
    l: 0.30                  # stand-in
    l_c: 0.15                # stand-in
    I: 0.05                  # stand-in
    b: 0.1                   # stand-in
    b_d: 0.05                # stand-in
    tau_p: 0.1               # stand-in
    mass_scale: 1.0          # the true arm at nominal mass (sweeps vary this within +-10 %)
    length_scale: 1.0
delay: {kind: random, range: [1, 2]}   # stand-in
faults:                       # dissertation, case C (instants unknown to the controllers)
  - {target: actuator, index: 0, kind: loe, onset: 0.0, end: 1.6, magnitude: 0.45}
  - {target: actuator, index: 0, kind: loe, onset: 1.6, end: 3.8, magnitude: 0.35}
  - {target: actuator, index: 0, kind: loe, onset: 3.8, magnitude: 0.55}
reference: {kind: raised_cosine, offset: 0.0, amplitude: 0.3, frequency: 0.25}  # stand-in shape; dissertation: 0.25 Hz
initial:
  # stand-in (issue 23), as scenarios/hybrid_arm.yaml: the arm starts at rest 0.1 rad (five
  # band widths) above its reference, the pressure holding its weight there, so that the
  # convergence row measures a transient; not chosen from the dissertation's figures.
  x0: [0.1, 0.0, 2.2]
  x0_hat: [0.1, 0.0, 2.2]    # stand-in: the initial angle is measured, so known
noise:
  measurement_std: [0.0005, 0.005]     # stand-in
observer:
  design: kalman
  estimate: actuator
  # stand-in: small, the state moves by the model (its mismatch is left to the fault estimate)
  process_cov_state: 1.0e-6
  # stand-in: the fault as a random walk fast enough for the LOE steps of case C
  process_cov_fault: 1.0e-1
  # derived: the measurement noise's variances (noise.measurement_std squared: 0.0005^2 for
  # the angle, 0.005^2 for the pressure); it was 1e-6 for both, which trusted the pressure
  # 25x too much. Measured on hybrid_arm (trajectory targets): IAE hftpc 0.0095 -> 0.0083,
  # qp-mpc 0.0116 -> 0.0110; fault-estimation RMS (LOE channel) qp-mpc 0.083 -> 0.110
  measurement_cov: [2.5e-7, 2.5e-5]
  detection_threshold: 0.3   # stand-in, N m
  detection_hold: 3
controllers:
  # labelled variants (docs/scenario-format.md "Labelled variants"): a variant is its base
  # with the base's settings below and its own keys on top
  run: [hftpc, qp-mpc, qp-mpc-plain, hftpc-no-comp]
  qp-mpc-plain: {base: qp-mpc, fault_accommodation: none}     # the dissertation's "MPC approach"
  hftpc-no-comp: {base: hftpc, fault_accommodation: none}
  # Controller-design choice, not plant tuning: the dry-friction delay (1..2 samples) enters
  # through the Lyapunov-Krasovskii LMI (docs/formulations.md 4(b)) instead of the augmented state
  # (4(a)). Measured on hybrid_arm (clarabel 0.11, 1 thread): step median 7.7 ms (L-K) vs
  # 48 ms (augmented) at Ts = 20 ms; gamma at the design point 7.097 vs 6.882 (+3 %), IAE
  # 1.22 vs 1.30 rad s (with the static target, before the reference trajectory).
  # `delay_method: augmented` is still available and exact.
  hftpc: {sdp_solver: clarabel, delay_method: lk}
  qp-mpc: {horizon: 20, qp_solver: daqp}
metrics: {band_abs: 0.02, band_rel: 0.0}   # stand-in: 0.02 rad
dissertation_table:
  "Chattering interval of position (rad)": {"MPC approach": "-0.1 ~ 1.8", "HFTPC": "0 ~ 0.6"}
  "Convergence time (s)": {"MPC approach": "0.8", "HFTPC": "0.2"}
  "Chattering interval, faulty case (rad)": {"MPC approach": "-0.9 ~ 1.8", "HFTPC": "0 ~ 0.6"}
  "Convergence time, faulty case (s)": {"MPC approach": "0.7 ~ 1.0", "HFTPC": "0.2"}
  "Error dynamics (rad)": {"MPC approach": "-1.5 ~ 0.6", "HFTPC": "-0.2 ~ 0.35"}

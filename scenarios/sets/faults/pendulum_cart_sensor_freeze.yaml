# Fault test set (docs/benchmark-sets.md), problem pendulum_cart_sensor_freeze: scenarios/fuzzy_pendulum.yaml with
# the cart-position sensor freezes at t = 1.0 s, during the swing (the observer estimates
# actuator faults: a sensor fault its model does not match).
# Source of the fault: stand-in.
name: pendulum_cart_sensor_freeze
description: >
  fuzzy_pendulum.yaml with one fault:
  the cart-position sensor freezes at t = 1.0 s, during the swing (the observer estimates
  actuator faults: a sensor fault its model does not match).
Ts: 0.03                     # dissertation
steps: 800                   # stand-in: 24 s, the swing-up (12-16 s into the band) and the recovery
seed: 0
model:
  time: continuous           # dissertation gives continuous A_i, B_i; ZOH at Ts (derived check in tests)
  modes:
    - name: rule1_theta_near_0
      # derived from g = 9.8, l = 0.5, m = 0.35, M = 0.95 (a = 1/(m+M)) with the printed
      # formulas; the printed values are 18.4210, -2.4787, -1.4454, 0.9635 (a rounded to 0.769)
      A: [[0.0, 1.0, 0.0, 0.0],
          [18.419277, 0.0, 0.0, 0.0],
          [0.0, 0.0, 0.0, 1.0],           # derived: x3' = x4 belongs in both rules (printed rows drop it)
          [-2.479518, 0.0, 0.0, 0.0]]
      B: [[0.0], [-1.445783], [0.0], [0.963855]]
      C: [[1.0, 0.0, 0.0, 0.0],          # stand-in: theta and cart position measured
          [0.0, 0.0, 1.0, 0.0]]          # (the printed C = [1 1 1 1] is garbled)
      # dissertation: A1d = -a rho eps / (4l/3 - a m l) etc., a continuous-time coefficient of
      # the delayed x4 (eq. 4.2); discretised by ZOH as a held input like A and B. (The
      # dissertation copies the same numbers unchanged into its discrete model, which would
      # make the delayed coupling 1/Ts = 33 times stronger than the plant's.)
      Ad: [[0.0, 0.0, 0.0, 0.0],
           [0.0, 0.0, 0.0, -0.005056],
           [0.0, 0.0, 0.0, 0.0],
           [0.0, 0.0, 0.0, -0.002527]]
    - name: rule2_theta_near_pi_over_4
      # derived with the printed formulas (2 sqrt2/pi, cos^2(pi/4) = 1/2): A2[1,0] = 14.72
      # (printed 14.7296); A2[3,0] = -1.4012 (printed -1.4015). B2 from its formula: the
      # printed B2[1] = -3.6292 disagrees with the formula (-0.9075), the formula is used.
      A: [[0.0, 1.0, 0.0, 0.0],
          [14.720894, 0.0, 0.0, 0.0],
          [0.0, 0.0, 0.0, 1.0],
          [-1.401244, 0.0, 0.0, 0.0]]
      B: [[0.0], [-0.907517], [0.0], [0.605011]]
      C: [[1.0, 0.0, 0.0, 0.0],
          [0.0, 0.0, 1.0, 0.0]]
      Ad: [[0.0, 0.0, 0.0, 0.0],          # dissertation: A2d
           [0.0, 0.0, 0.0, -0.003170],
           [0.0, 0.0, 0.0, 0.0],
           [0.0, 0.0, 0.0, -0.002244]]
  delay: {min: 1, max: 3}                  # stand-in: "time delay present (amount not given)"
  faults:
    loe_max: [0.4]                         # dissertation: 40 % loss of effectiveness
  weights:
    Q0: 0.1                                # dissertation: Q0 = 0.1 I4
    R0: 1.0                                # dissertation
  bounds:
    u_max: [50.0]                          # stand-in: |F| <= F_max = 50 N (20 N is infeasible at theta0 = 0.73)
    y_max: [1.0471975511965976, .inf]      # dissertation: |theta| < pi/3
  tracked: [0]
  names: {states: [pole angle, pole rate, cart position, cart velocity], inputs: [force],
          outputs: [pole angle, cart position]}
  units: {states: [rad, rad/s, m, m/s], inputs: [N], outputs: [rad, m]}
  switching:
    kind: fuzzy
    premise_index: 0                       # theta
    memberships:
      # dissertation: M1 = (1 - 1/(1+exp(-14(theta - pi/8)))) * 1/(1+exp(-14(theta + pi/8)))
      - {shape: sigmoid_band, center: 0.39269908169872414, slope: 14.0}
      - {shape: complement}                # dissertation: M2 = 1 - M1
plant:
  kind: cart_pendulum
  parameters:
    g: 9.8                                 # derived
    l: 0.5                                 # derived
    m: 0.35                                # derived
    M: 0.95                                # derived
    rho: 0.05                              # stand-in; rho*eps = 0.0035 derived from A1d[1,3]
    eps: 0.07                              # stand-in
delay: {kind: random, range: [1, 3]}       # stand-in
faults:                       # stand-in; unknown to the controllers
  - {target: sensor, index: 1, kind: freeze, onset: 1.0}
reference: {kind: constant, value: 0.0}    # dissertation: balance theta at 0
initial:
  x0: [0.73, 0.0, 0.0, 0.0]                # dissertation: theta(0) = 0.73 rad
  x0_hat: [0.73, 0.0, 0.0, 0.0]            # stand-in: the initial angle is known
noise:
  measurement_std: [0.0005, 0.0005]        # stand-in
observer:
  design: kalman
  estimate: actuator
  process_cov_state: 1.0e-6                # stand-in
  process_cov_fault: 1.0                   # stand-in
  measurement_cov: 2.5e-7                  # derived: the measurement noise's variance, 0.0005^2
  detection_threshold: 1.0                 # stand-in: 1 N equivalent force
  detection_hold: 5
controllers:
  run: [hftpc, qp-mpc]
  # the dissertation's "MPC approach": qp-mpc without fault accommodation (a labelled
  # variant, docs/scenario-format.md); the suite's rows compare it with both controllers
  qp-mpc-plain: {base: qp-mpc, fault_accommodation: none}
  # Controller-design choice, not plant tuning: the delay d_k in 1..3 enters through the
  # Lyapunov-Krasovskii LMI (docs/formulations.md 4(b)) rather than the exact augmented state
  # (4(a)). Measured here (clarabel 0.11, 1 thread, full run): step median 19.7 ms (L-K) vs
  # 211 ms (augmented: 12 vertex cones of order 14 with the LOE corners) at Ts = 30 ms; the
  # bound is more conservative (gamma at x(0) 5901 vs 4052, healthy set) but the closed loop
  # is not worse: convergence 12.8 s vs 19.1 s, IAE 0.84 vs 1.01 rad s.
  # `delay_method: augmented` is still available and exact.
  hftpc: {sdp_solver: clarabel, delay_method: lk}
  qp-mpc: {horizon: 20, qp_solver: daqp}
metrics: {band_abs: 0.01, band_rel: 0.0}   # stand-in: |theta| < 0.01 rad

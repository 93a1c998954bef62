# Fault test set (docs/benchmark-sets.md): each problem is one fault on the arm, the
# pendulum (during its swing) or the switched process, with what it tests and where the
# fault comes from (`stand-in`: chosen here, not from a source). The problems are
# standalone copies of the shipped scenarios with their own `faults:` block.
name: faults
description: >
  Faults that a fault-tolerant controller must survive: losses of effectiveness that
  saturate the faulty actuator, faults during fast transients, intermittent losses,
  actuator bias, a stuck actuator, sensor drift and freeze, faults beyond the designed
  loe_max and faults the observer's model does not match. No known answers: the suite
  reports each controller's success and metrics.
controllers: [hftpc, qp-mpc, robust-qp-mpc, qp-mpc-plain]
problems:
  - id: arm_loe_saturating
    file: arm_loe_saturating.yaml
    provenance: "stand-in"
    note: "a 70 % loss of the pneumatic muscle at t = 3.0 s, near the bottom of the swing where the load is largest: the faulty actuator saturates, the motor must take the rest."
  - id: arm_loe95_motor_takes_load
    file: arm_loe95_motor_takes_load.yaml
    provenance: "stand-in (issue 23)"
    note: "a 95 % loss of the muscle at t = 2.5 s (the issue-23 case of scenarios/hybrid_arm_muscle_loss.yaml at another instant): the 2 N m motor must carry it."
  - id: arm_loe_fast_transient
    file: arm_loe_fast_transient.yaml
    provenance: "stand-in"
    note: "a 50 % loss of the muscle at t = 1.25 s, at the fastest point of the 1 Hz swing (peak angular rate): a fault during a fast transient."
  - id: arm_intermittent_loss
    file: arm_intermittent_loss.yaml
    provenance: "stand-in"
    note: "an intermittent 50 % loss of the muscle from 1 s to 6 s (pulses of 0.25 s every 0.5 s): the estimate must follow a loss that comes and goes."
  - id: arm_motor_bias
    file: arm_motor_bias.yaml
    provenance: "stand-in"
    note: "a -0.3 N m bias of the motor at t = 2.0 s (an additive actuator fault)."
  - id: arm_stuck_muscle
    file: arm_stuck_muscle.yaml
    provenance: "stand-in"
    note: "the muscle sticks at t = 2.0 s (at the top of the swing): its torque stays at what it delivered then, whatever is commanded; the observer models only additive faults."
  - id: arm_pressure_sensor_drift
    file: arm_pressure_sensor_drift.yaml
    provenance: "stand-in"
    note: "the pressure (muscle torque) sensor drifts by 0.2 N m/s from t = 2.0 s; the observer estimates actuator faults only, so the drift is a fault its model does not match."
  - id: arm_loe_beyond_design
    file: arm_loe_beyond_design.yaml
    provenance: "stand-in"
    note: "an 85 % loss of the muscle at t = 2.0 s with the design's loe_max at 0.55: a fault beyond the designed bound (hftpc says so as an event)."
  - id: pendulum_loe_swing
    file: pendulum_loe_swing.yaml
    provenance: "dissertation magnitude, stand-in instant"
    note: "the dissertation's 40 % loss, at t = 1.0 s while the pole swings up from 0.73 rad (the dissertation's 21 s hits at rest, where u = 0 and a loss has nothing to act on)."
  - id: pendulum_loe_beyond_design
    file: pendulum_loe_beyond_design.yaml
    provenance: "stand-in"
    note: "a 65 % loss at t = 1.0 s during the swing, beyond the designed loe_max of 0.4."
  - id: pendulum_intermittent_loss
    file: pendulum_intermittent_loss.yaml
    provenance: "stand-in"
    note: "an intermittent 40 % loss from t = 0.5 s (pulses of 0.3 s every 0.6 s) during the swing."
  - id: pendulum_force_bias
    file: pendulum_force_bias.yaml
    provenance: "stand-in"
    note: "a -3 N bias of the actuator force at t = 1.5 s, during the swing."
  - id: pendulum_cart_sensor_freeze
    file: pendulum_cart_sensor_freeze.yaml
    provenance: "stand-in"
    note: "the cart-position sensor freezes at t = 1.0 s, during the swing (the observer estimates actuator faults: a sensor fault its model does not match)."
  - id: process_sensor_drift
    file: process_sensor_drift.yaml
    provenance: "stand-in"
    note: "the sensor drifts by 0.05 per second from t = 3.0 s (phase change) on; the observer models the sensor fault as a random walk."
  - id: process_sensor_freeze_transient
    file: process_sensor_freeze_transient.yaml
    provenance: "dissertation kind (freeze), stand-in instant"
    note: "the sensor freezes at t = 6.05 s, just after the set-point change of the second batch: the freeze hits during the transient, not at rest."
  - id: process_actuator_bias
    file: process_actuator_bias.yaml
    provenance: "stand-in"
    note: "a +2 bias on input 1 at t = 1.0 s; the observer estimates sensor faults only: an actuator fault its model does not match."
  - id: process_stuck_actuator
    file: process_stuck_actuator.yaml
    provenance: "stand-in"
    note: "input 2 sticks at t = 4.0 s (in the holding phase) until t = 10 s."

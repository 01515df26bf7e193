# Controller gains of the H-configuration quadrotor (seed 4.4.1, 4.5.2).
#
# Every number is {value, unit, source}.  The feedback and adaptation gains are
# the seed's (4.5.2); they were tuned on the seed's vehicle, whose inertia the
# seed does not give, and are used unchanged on hquad (params/vehicles/hquad.yaml).
# Initial estimates are not stored here: theta_hat_L starts at the vehicle
# file's inertia with zero disturbance, theta_hat_H at 1/mass with zero d_F/m;
# load_gains checks that they lie inside the bounds below.
# Gains whose unit mixes dimensions per entry, or whose SI unit the loader does
# not list, are written with unit "1" and their SI dimension in the source.
schema: arcflight.gains/1
vehicle: hquad

attitude:   # low-level attitude ARC, (4.13)-(4.18); disturbance_only = the ARC of 5.4.1
  variant: full
  k_eta1: {value: [10, 10, 10], unit: 1/s, source: "seed 4.5.2 (diagonal: e_eta decays as exp(-k_eta1 t))"}
  k_eta2:
    value: [0.55, 0.42, 0.85]
    unit: N*m*s/rad
    source: >-
      retuned for hquad (seed 4.5.2 has 0.8, 1.3, 4 for its own, heavier vehicle): k_eta2 / I is
      about 30 rad/s on each axis, three times the k_eta1 loop and below the rotors' 1/T_m = 50
      rad/s; the seed's values give 96 rad/s in pitch, where motor lag and sensor delay make the
      loop oscillate in SITL
  gamma_L:
    value: [0.0002, 0.001, 0.001, 0.0002, 0.0002, 0.0002, 5, 5, 5]
    unit: "1"
    source: >-
      seed 4.5.2 is [0.1, 0.5, 0.5, 0.1, 0.1, 0.1, 5, 5, 5] (the printed '01' read as 0.1);
      order of (4.8); SI kg*m^2*s^2 (inertia), N*m (d_tau). The inertia gains are scaled by
      2e-3 for hquad (I ~ 0.02 kg m^2): with the seed's values the estimates cross their
      +-50% box within milliseconds of a 60 deg roll manoeuvre and the loop diverges in SITL;
      the disturbance gains are the seed's
  eps_eta:
    value: 20.0
    unit: W
    source: >-
      design choice (s_eta^T tau of (4.17) is a power). With the column-weighted bound
      h_eta (firmware/control/attitude_arc.py) the robust gain h_eta^2/(4 eps_eta) is 0.12
      N*m*s/rad at hover (the d_tau ranges dominate h_eta there) and about 0.2 in a fast
      manoeuvre: a quarter of k_eta2, and well below the 300 Hz sampling limit
      2 I_min / dt ~ 8 N*m*s/rad
  k_ps2_max:
    value: [0.55, 0.42, 0.85]
    unit: N*m*s/rad
    source: >-
      design choice: the robust gain h_eta^2/(4 eps_eta) of (4.18) is capped at k_eta2 per axis,
      so the total feedback stays within twice the nominal; uncapped, h_eta follows the
      reference's angular accelerations and the 300 Hz loop went unstable in a 60 deg roll in SITL
  torque_lag:
    value: 5
    unit: ms
    source: >-
      design choice (firmware/control/rotor_lag.py): the time constant the torque is asked to
      follow instead of the rotors' 20 ms lag; at the loop's 40 rad/s crossover that lag cost
      38 deg of phase and left the pitch loop 7 deg of margin, a 6.5 Hz resonance of +18 dB and a
      3 ms delay margin (tools/attitude_margins.py, docs/smoothness.md)
  ahrs_crossover:
    value: 5
    unit: rad/s
    source: >-
      design choice (firmware/attitude_filter.py): below it the controller's attitude is the
      Pixhawk's angles, above it their rates integrated; the 0.05 deg of white angle noise
      (params/sensors/default.yaml) drops to 0.005 deg, a 0.05 deg/s rate bias costs 0.01 deg
  delta_tau: {value: 0.05, unit: N*m, source: "assumption: bound of the time-varying torque uncertainty (4.9)"}
  theta_L_bounds:   # [min, max] of each entry of Theta_L (4.8)
    Ixx: {value: [0.0090, 0.0270], unit: kg*m^2, source: "vehicle file Ixx 0.018 +-50%"}
    Iyy: {value: [0.00675, 0.02025], unit: kg*m^2, source: "vehicle file Iyy 0.0135 +-50%"}
    Izz: {value: [0.01425, 0.04275], unit: kg*m^2, source: "vehicle file Izz 0.0285 +-50%"}
    Ixy: {value: [-0.003, 0.003], unit: kg*m^2, source: "assumption: payload/layout products of inertia up to ~20% of Iyy"}
    Iyz: {value: [-0.003, 0.003], unit: kg*m^2, source: "assumption: payload/layout products of inertia up to ~20% of Iyy"}
    Ixz: {value: [-0.003, 0.003], unit: kg*m^2, source: "assumption: payload/layout products of inertia up to ~20% of Iyy"}
    d_tau_x: {value: [-0.5, 0.5], unit: N*m, source: "assumption: CoM offset, manipulator and contact torques (~15% of roll authority)"}
    d_tau_y: {value: [-0.5, 0.5], unit: N*m, source: "assumption: CoM offset, manipulator and contact torques"}
    d_tau_z: {value: [-0.5, 0.5], unit: N*m, source: "assumption: drag-torque mismatch and contact torques"}

position:   # high-level position ARC, (4.19)-(4.26)
  k_lambda1: {value: [1.5, 1.5, 1.5], unit: 1/s, source: "seed 4.5.2 (diagonal)"}
  k_lambda2: {value: [0.5, 0.5, 0.5], unit: 1/s, source: "seed 4.5.2 (diagonal; 1/s as mu_s1 = -k_lambda2 s_lambda / Theta_H1min is a force)"}
  gamma_H:
    value: [0.03, 1, 1, 1]
    unit: "1"
    source: >-
      seed 4.5.2 is [0.1, 5, 5, 5]; order of (4.8); SI s/kg^2 (1/m), 1/s (d_F/m). Retuned for hquad
      in SITL: with the seed's 1/m gain the mass adaptation oscillated (z by +-4 cm, 1 s period)
      after the pick-up; with the seed's disturbance gains the body-frame disturbance took the
      payload's weight instead of the mass. With these, the estimate is within 5 % 0.3 s after
      the box leaves the shelf
  eps_lambda:
    value: 20000
    unit: "1"
    source: >-
      design choice, SI unit m^2/s^3 (s_lambda^T times an acceleration, (4.24)); with the
      bounds below and h_lambda as ground/control/position_arc.py evaluates it, mu_s2 of (4.26)
      is about 0.8 times mu_s1 at hover
  gamma_lambda: {value: 0.1, unit: "1", source: "design choice: the small positive constant of (4.25)"}
  delta_F: {value: 0.8, unit: N, source: "assumption: bound of the time-varying force uncertainty |F_tilde_Delta^b| of (4.9), 0.5 m/s^2 at 1.6 kg"}
  theta_H_bounds:   # [min, max]; Theta_H1 = 1/m is bounded through the mass
    mass: {value: [0.8, 3.5], unit: kg, source: "assumption: vehicle 1.6 kg down to half, up to a 1.9 kg payload"}
    d_Fx_over_m: {value: [-3, 3], unit: m/s^2, source: "assumption: wind, contact and CoM-shift forces per unit mass"}
    d_Fy_over_m: {value: [-3, 3], unit: m/s^2, source: "assumption: wind, contact and CoM-shift forces per unit mass"}
    d_Fz_over_m: {value: [-3, 3], unit: m/s^2, source: "assumption: thrust-curve mismatch and payload forces per unit mass"}

pitch_filter:   # the 2nd-order reference filter of (4.28)
  zeta: {value: 0.707, unit: "1", source: "seed 4.4.1 (4.28)"}
  omega_n: {value: 60, unit: rad/s, source: "design choice (issue 16, docs/smoothness.md): the seed's 100 rad/s (4.5.2) passes the mocap jitter that survives the velocity estimate into theta_d's derivatives times omega_n^2; on the SITL circle 100 / 60 / 50 rad/s gave thrust HF 0.12 / 0.081 / 0.07 N and position RMS 4.8 / 4.8 / 5.0 mm (with the estimator's shipped values)"}

velocity_estimator:   # the ground's Kalman filter on the mocap stream (ground/control/velocity_estimator.py)
  position_noise: {value: 0.2, unit: mm, source: "the OptiTrack rigid-body jitter, 1 sigma per axis (params/sensors/default.yaml's assumption)"}
  accel_noise:
    value: 0.001
    unit: m/s^1.5
    source: >-
      design choice, (m/s^2)/sqrt(Hz): the white part of the input model's error. With 0.2 mm at
      120 Hz the velocity bandwidth (q_a/(r dt))^(1/4) is 8 rad/s; in the SITL circle the velocity
      error's HF std is 0.3 mm/s against the alpha-beta filter's 5.8 (tools/smoothness.py analyse,
      docs/smoothness.md)
  bias_walk:
    value: 0.01
    unit: m/s^2.5
    source: >-
      design choice, (m/s^2)/sqrt(s): how fast the unmodelled acceleration (drag, contact, mass
      error) may change; smaller gives less noise and a slower bias: on the circle 0.01 ->
      0.005 (omega_n 50, accel_noise 0.001) took thrust HF 0.10 -> 0.074 N and position RMS 4.8 -> 5.0 mm
      (docs/smoothness.md)
  input_delay: {value: 23, unit: ms, source: "SITL's mocap-to-actuator latency p50 (sitl.json mocap_to_actuator_ms; issue 16): the force sent for a sample reaches the rotors that much after its capture"}
  input_lag: {value: 20, unit: ms, source: "the rotors' first-order time constant (params/vehicles/hquad.yaml rotors.time_constant)"}
  innovation_window: {value: 12, unit: "1", source: "design choice (ground/control/velocity_estimator.py): the innovation test's mean over 0.1 s of mocap samples"}
  innovation_gate:
    value: 6.0
    unit: "1"
    source: >-
      design choice: the mean normalised innovation squared over the window above which b is
      re-opened. A consistent filter's mean is chi-square(12)/12, whose 1e-9 tail is 5.6. Replayed on
      the suite's circle (seed 1) the largest window mean is 4.7 (lift-off, z), the filter's mean
      1.0-1.2; the pick-up's catch reaches 840 (docs/smoothness.md)
  bias_reopen:
    value: 0.3
    unit: m/s^2
    source: >-
      design choice: the std a re-opened b gets. On the pick-up (seed 3) 0.1 / 0.3 / 1.0 m/s^2 all
      track the catch's velocity within 0.01 m/s after 0.1 s (before: 0.08 m/s behind); at 2 m/s^2
      b follows the mocap's noise (+-7 m/s^2) and the flight is lost; 0.3 took the mass estimate's
      settling from 1.74 s to 0.34 s (docs/smoothness.md)

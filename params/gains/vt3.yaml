# Gains of the single-level ARC (2.19)-(2.28) for the vector-thrust tricopter (params/vehicles/vt3.yaml).
# The seed gives no gains for chapter 2: these are design choices, each with its reason.
# Order of the 6-vectors: x, y, z (translation), phi, theta, psi (rotation).
# Theta = [m, m r_gx, m r_gy, m r_gz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (kg, kg m, kg m^2).
schema: arcflight.gains.vector_thrust/1
vehicle: vt3

arc:
  k1: {value: [4, 4, 4, 12, 12, 12], unit: 1/s, source: "design choice: e decays as exp(-k1 t) once s = 0; the attitude four times slower than the 50 rad/s motor lag allows"}
  k2:
    value: [3.0, 3.0, 3.0, 0.25, 0.25, 0.45]
    unit: "1"
    source: "design choice, SI N*s/m (translation), N*m*s/rad (rotation): k2/m ~ 6 rad/s and k2/I ~ 30 rad/s, the hquad attitude loop's ratio"
  gamma:
    value: [0.1, 0.005, 0.005, 0.005, 1.0e-4, 5.0e-5, 5.0e-5, 1.0e-4, 5.0e-5, 1.0e-4]
    unit: "1"
    source: "design choice, SI of Theta^2 / (W s): tuned on the full 40 s spiral from the seed's start (python -m tests.vt_spiral_harness): m within 0.4 % and r_g within 0.2 mm; the mass gain then lowered from 0.5 to 0.1 for the stack (make sitl VEHICLE=vt3 SCENARIO=spiral), where the mocap state is 20-30 ms old and its velocity filtered: at 0.5 the estimate oscillated by +-10 % at ~1.5 Hz, at 0.1 it settles within 0.2 % in 1 s of take-off and of the seed's step; the inertia gains are kept low because the spiral excites the inertia weakly and larger ones (up to 0.1) let the estimates drift to 45-55 % off, even on the ideal plant without noise (docs/vector_thrust.md); with arc.composite below it is the composite law's initial gain P(0), the inertia then found by the torque prediction error"
  eps: {value: 5.0, unit: "1", source: "design choice, SI W: s^T B_s2 bound of (2.25)"}
  k_s2_max:
    value: [1.5, 1.5, 1.5, 0.12, 0.12, 0.2]
    unit: "1"
    source: "design choice: the robust gain capped at half of k2 per axis (the sampled loop, as the attitude ARC's cap)"
  e_max:
    value: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    unit: "1"
    source: "design choice, m (translation) and rad (rotation): sat(e) in s bounds the approach speed to k1 e_max (0.6 m/s, 2.4 rad/s) so the wrench asked for from the seed's start (0.7 m, 0.5 rad off) stays near the rotors' reach"
  delta: {value: 0.2, unit: "1", source: "assumption, SI N: bound of the lumped uncertainty Delta (drag, lags)"}
  theta0:
    value: [0.45, 0.0, 0.0, 0.0, 0.0070, 0.0, 0.0, 0.0070, 0.0, 0.0140]
    unit: "1"
    source: "initial estimates: the mass 12 % low, the CoM at O, the inertia 15 % low without products (not the truth: the estimator must find it)"
  theta_min:
    value: [0.3, -0.05, -0.05, -0.05, 0.004, -0.003, -0.003, 0.004, -0.003, 0.008]
    unit: "1"
    source: "Omega_Theta of (2.15): mass 0.3..0.8 kg, CoM within 0.1 m per axis at 0.5 kg, moments half to 1.6x the file's"
  theta_max:
    value: [0.8, 0.05, 0.05, 0.05, 0.013, 0.003, 0.003, 0.013, 0.003, 0.026]
    unit: "1"
    source: "Omega_Theta of (2.15), as theta_min"
  composite:   # Slotine-Li composite adaptation on the filtered torque prediction error (firmware/control/vt_composite.py)
    filter_rate: {value: 1.0, unit: 1/s, source: "design choice: lambda_f of H = lambda_f/(s + lambda_f), twice the spiral's 0.5 rad/s; higher lets the rate noise bias the inertia low (errors in variables: 20 % at 10 rad/s)"}
    weight: {value: 1.0e+6, unit: "1", source: "design choice, SI 1/(N^2 m^2 s): rho = 1/sigma^2 with sigma 1e-3 N m, the torque the regressor leaves unexplained on the plant (tests/test_vt_composite.py)"}
    drag_gain: {value: 1.0e-4, unit: "1", source: "design choice, SI (N s)^2/(W s): initial gain of d = c r_g, the drag torque's parameter (c ~ 0.08 N s/m, r_g ~ 0.05 m)"}

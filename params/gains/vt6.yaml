# Gains of the single-level ARC (2.19)-(2.28) for the vector-thrust hexacopter (params/vehicles/vt6.yaml).
# The seed flies only the tricopter: these are vt3's design choices scaled to this vehicle (mass 1.0 kg
# against 0.51, moments about 1.5x), each with its reason.
# Order of the 6-vectors: x, y, z (translation), phi, theta, psi (rotation).
# Theta = [m, m r_gx, m r_gy, m r_gz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (kg, kg m, kg m^2).
schema: arcflight.gains.vector_thrust/1
vehicle: vt6

arc:
  k1: {value: [4, 4, 4, 12, 12, 12], unit: 1/s, source: "design choice, as vt3: e decays as exp(-k1 t) once s = 0"}
  k2:
    value: [6.0, 6.0, 6.0, 0.36, 0.36, 0.6]
    unit: "1"
    source: "design choice, SI N*s/m (translation), N*m*s/rad (rotation): vt3's k2/m ~ 6 rad/s and k2/I ~ 30 rad/s kept for this vehicle's m and I"
  gamma:
    value: [0.4, 0.01, 0.01, 0.01, 2.0e-4, 1.0e-4, 1.0e-4, 2.0e-4, 1.0e-4, 2.0e-4]
    unit: "1"
    source: "design choice, SI of Theta^2 / (W s): vt3's scaled by the mass ratio squared (Theta and its regressor both scale with the vehicle); the mass gain then 1.0 -> 0.4 for the stack, as vt3's was lowered (its state is 20-30 ms old there): at 1.0 the 4 s stack spiral ended 9.7 % heavy with position RMS 16.8 mm, at 0.4 within 0.02 % and 2.7 mm (harness: 0.13 %, 2.1 mm); with arc.composite below it is the composite law's initial gain P(0), the inertia then found by the torque prediction error"
  eps: {value: 10.0, unit: "1", source: "design choice, SI W: s^T B_s2 bound of (2.25) (twice vt3's, for twice the mass)"}
  k_s2_max:
    value: [3.0, 3.0, 3.0, 0.18, 0.18, 0.3]
    unit: "1"
    source: "design choice: the robust gain capped at half of k2 per axis, as vt3"
  e_max:
    value: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    unit: "1"
    source: "design choice, m and rad, as vt3: sat(e) bounds the approach speed to k1 e_max so a far start stays within the rotors' reach"
  delta: {value: 0.4, unit: "1", source: "assumption, SI N: bound of the lumped uncertainty Delta (drag, lags), twice vt3's"}
  theta0:
    value: [0.88, 0.0, 0.0, 0.0, 0.0104, 0.0, 0.0, 0.0106, 0.0, 0.0191]
    unit: "1"
    source: "initial estimates: the mass 12 % low, the CoM at O, the moments 15 % low without products (not the truth: the estimator must find it)"
  theta_min:
    value: [0.5, -0.1, -0.1, -0.1, 0.006, -0.005, -0.005, 0.006, -0.005, 0.011]
    unit: "1"
    source: "Omega_Theta of (2.15): mass 0.5..1.6 kg, CoM within 0.1 m per axis at 1 kg, moments half to 1.6x the file's"
  theta_max:
    value: [1.6, 0.1, 0.1, 0.1, 0.02, 0.005, 0.005, 0.02, 0.005, 0.036]
    unit: "1"
    source: "Omega_Theta of (2.15), as theta_min"
  composite:   # Slotine-Li composite adaptation on the filtered torque prediction error (firmware/control/vt_composite.py)
    filter_rate: {value: 1.0, unit: 1/s, source: "design choice: lambda_f of H = lambda_f/(s + lambda_f), twice the spiral's 0.5 rad/s; higher lets the rate noise bias the inertia low (errors in variables: 20 % at 10 rad/s)"}
    weight: {value: 1.0e+6, unit: "1", source: "design choice, SI 1/(N^2 m^2 s): rho = 1/sigma^2 with sigma 1e-3 N m, the torque the regressor leaves unexplained on the plant (tests/test_vt_composite.py)"}
    drag_gain: {value: 1.0e-4, unit: "1", source: "design choice, SI (N s)^2/(W s): initial gain of d = c r_g, the drag torque's parameter (c ~ 0.08 N s/m, r_g ~ 0.05 m)"}

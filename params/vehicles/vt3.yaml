# The vector-thrust tricopter of seed 2.5 (chapter 2, Figures 2.4-2.6): three arms at
# gamma_i = 0, 120, 240 deg, each rotor tilted by R = Rz(gamma_i) Rx(alpha_i) Ry(beta_i)
# (alpha: fork about the arm, beta: rotor about the fork).  Geometry and frames are in
# params/vt_schema.py.  Mass, arm length, CoM offset, inertia, D_i and k are the seed's
# (2.5); the seed gives no K_F, no limits, no actuator dynamics and no part masses: those
# are stated assumptions for a 0.5 kg tricopter with 5-inch propellers.
schema: arcflight.vehicle/1
family: vector_thrust
name: vt3

mass: {value: 0.51, unit: kg, source: "seed 2.5: m = 0.51 kg"}
com: {value: [0.03676, 0.03676, 0.0], unit: m, source: "seed 2.5: r_gx = r_gy = 0.03676 m, r_gz = 0 (CoM in {b}, from the geometric centre O)"}
inertia_origin:   # about O, in {b}: the I^b of (2.11) and of Theta (matrix entries, Ixy = Iyx)
  xx: {value: 0.0083, unit: kg*m^2, source: "seed 2.5"}
  yy: {value: 0.0083, unit: kg*m^2, source: "seed 2.5"}
  zz: {value: 0.0166, unit: kg*m^2, source: "seed 2.5"}
  xy: {value: -0.00093, unit: kg*m^2, source: "seed 2.5: Ixy = Iyx = -0.00093"}
  xz: {value: 0.0, unit: kg*m^2, source: "seed 2.5"}
  yz: {value: 0.0, unit: kg*m^2, source: "seed 2.5"}

geometry:
  arms: 3                      # n of seed 2.2; gamma_i = 2 pi (i - 1)/n
  arm_length: {value: 0.33, unit: m, source: "seed 2.5: l = 0.33 m, actuation point to the centre"}
  body_size: {value: [0.12, 0.12, 0.05], unit: m, source: "assumption: central plate and battery box"}
  arm_radius: {value: 0.006, unit: m, source: "assumption: 12 mm carbon tube"}

rotors:
  spin_dirs: [1, -1, 1]        # D_i of (2.6): +1 clockwise; seed 2.5 D = (1, -1, 1)
  k: {value: 0.016, unit: m, source: "seed 2.5: k = K_M / K_F = 0.016"}
  thrust_min: {value: 0.0, unit: N, source: "family rule: the allocation (2.31) is convex only with F_min = 0 (params/vt_schema.py)"}
  thrust_max: {value: 4.0, unit: N, source: "assumption: 5-inch prop on a 2204 motor, 3S; 2.4 times the weight in total, so that the 73 deg body tilt of the spiral (roll = pitch = 1 rad) leaves torque authority"}
  speed_max: {value: 2600, unit: rad/s, source: "assumption: ~25000 rpm at full throttle for that motor and prop; K_F = thrust_max / speed_max^2 = 5.9e-7 N s^2"}
  time_constant: {value: 0.020, unit: s, source: "assumption: first-order motor+ESC response, as hquad's"}
  prop_radius: {value: 2.5, unit: inch, source: "assumption: 5-inch propeller"}
  mass: {value: 0.020, unit: kg, source: "assumption: motor and prop (the beta servo counts with the fork), lumped at the rotor centre; light enough that the rotors alone stay below the seed's Ixx (3 x 28 g at 0.33 m give 0.0046 of its 0.0076 kg m^2 about the CoM)"}
  esc:
    pwm_min: {value: 1000, unit: us, source: "standard ESC pulse range"}
    pwm_max: {value: 2000, unit: us, source: "standard ESC pulse range"}
    curve_linear_fraction: {value: 0.15, unit: "1", source: "assumption: fitted static thrust curve shape, as hquad's"}

tilt:
  cone: {value: 80, unit: deg, source: "assumption: tilt limit of each thrust vector from Z^b (a cone on U_i); the spiral's roll = pitch = 1 rad needs the thrust 73 deg from Z^b, and 10 deg are kept from the servo stops"}
  fork_mass: {value: 0.008, unit: kg, source: "assumption: printed fork and the beta micro servo, lumped at the rotor centre"}
  servo:
    alpha_min: {value: -90, unit: deg, source: "assumption: 180 deg servo about the arm (seed 2.2 axis1)"}
    alpha_max: {value: 90, unit: deg, source: "assumption: 180 deg servo about the arm (seed 2.2 axis1)"}
    beta_min: {value: -90, unit: deg, source: "assumption: 180 deg servo about the fork (seed 2.2 axis2)"}
    beta_max: {value: 90, unit: deg, source: "assumption: 180 deg servo about the fork (seed 2.2 axis2)"}
    slew_rate: {value: 300, unit: deg/s, source: "assumption: digital micro servo, 0.2 s / 60 deg, as hquad's"}
    time_constant: {value: 0.020, unit: s, source: "assumption: servo position loop lag, as hquad's"}
    pwm_min: {value: 500, unit: us, source: "assumption: pulse at the min stop"}
    pwm_max: {value: 2500, unit: us, source: "assumption: pulse at the max stop"}

aero:
  drag_linear: {value: 0.05, unit: N*s/m, source: "assumption: body drag, linear part (smaller body than hquad)"}
  drag_quadratic: {value: 0.06, unit: N*s^2/m^2, source: "assumption: 0.5 rho Cd A with Cd A ~ 0.01 m^2"}

flight_controller:
  position: {value: [0.0, 0.0, 0.03], unit: m, source: "assumption: flight controller on top of the body"}

mocap_markers:
  positions:
    value: [[0.05, 0.03, 0.03], [-0.04, 0.04, 0.03], [-0.04, -0.05, 0.03], [0.06, -0.02, 0.03]]
    unit: m
    source: "assumption: four asymmetric markers on the body top"

actuators:   # the Mini Maestro 12's UART: a 21-byte frame at 300 Hz = 63 000 baud
  baud: {value: 115200, unit: baud, source: "as hquad's (params/links/default.yaml): 55 % of the UART"}

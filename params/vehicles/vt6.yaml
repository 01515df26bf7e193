# A vector-thrust hexacopter: the family of seed chapter 2 with n = 6 (arms at 0, 60, ..., 300
# deg, rotor i tilted by Rz(gamma_i) Rx(alpha_i) Ry(beta_i); params/vt_schema.py).  The seed
# flies only the tricopter: every number here is a stated assumption for a 1 kg hexa with
# 5-inch propellers, with an off-centre CoM (r_gz too) and products of inertia so that the
# 10-parameter estimation has all of Theta to find.
schema: arcflight.vehicle/1
family: vector_thrust
name: vt6

mass: {value: 1.0, unit: kg, source: "assumption: 1 kg hexa, 5-inch props, 4S"}
com: {value: [0.02, -0.01, -0.01], unit: m, source: "assumption: battery off-centre and low"}
inertia_origin:   # about O, in {b}: I_com = [[0.012, 0.0002, 0], [0.0002, 0.012, 0], [0, 0, 0.022]] moved by m (|r_g|^2 I - r_g r_g^T)
  xx: {value: 0.0122, unit: kg*m^2, source: "assumption: point-mass estimate of rotors, arms and body, about O"}
  yy: {value: 0.0125, unit: kg*m^2, source: "assumption: point-mass estimate, about O"}
  zz: {value: 0.0225, unit: kg*m^2, source: "assumption: point-mass estimate, about O"}
  xy: {value: 0.0004, unit: kg*m^2, source: "assumption: asymmetric layout, about O"}
  xz: {value: 0.0002, unit: kg*m^2, source: "assumption: asymmetric layout, about O"}
  yz: {value: -0.0001, unit: kg*m^2, source: "assumption: asymmetric layout, about O"}

geometry:
  arms: 6
  arm_length: {value: 0.30, unit: m, source: "assumption: 0.6 m rotor circle, neighbouring 5-inch props 0.3 m apart"}
  body_size: {value: [0.14, 0.14, 0.06], unit: m, source: "assumption: central plate and battery box"}
  arm_radius: {value: 0.006, unit: m, source: "assumption: 12 mm carbon tube"}

rotors:
  spin_dirs: [1, -1, 1, -1, 1, -1]   # D_i of (2.6), alternating
  k: {value: 0.016, unit: m, source: "assumption: the seed's 2.5 value (same propeller class)"}
  thrust_min: {value: 0.0, unit: N, source: "family rule: the allocation (2.31) is convex only with F_min = 0 (params/vt_schema.py)"}
  thrust_max: {value: 4.0, unit: N, source: "assumption: 5-inch prop on a 2204 motor; 2.4 times the weight in total"}
  speed_max: {value: 2600, unit: rad/s, source: "assumption: ~25000 rpm at full throttle; K_F = thrust_max / speed_max^2"}
  time_constant: {value: 0.020, unit: s, source: "assumption: first-order motor+ESC response, as hquad's"}
  prop_radius: {value: 2.5, unit: inch, source: "assumption: 5-inch propeller"}
  mass: {value: 0.020, unit: kg, source: "assumption: motor and prop (the beta servo counts with the fork), lumped at the rotor centre; light enough that the rotors alone stay below the seed's Ixx (3 x 28 g at 0.33 m give 0.0046 of its 0.0076 kg m^2 about the CoM)"}
  esc:
    pwm_min: {value: 1000, unit: us, source: "standard ESC pulse range"}
    pwm_max: {value: 2000, unit: us, source: "standard ESC pulse range"}
    curve_linear_fraction: {value: 0.15, unit: "1", source: "assumption: as hquad's"}

tilt:
  cone: {value: 80, unit: deg, source: "assumption: as vt3 (10 deg from the servo stops)"}
  fork_mass: {value: 0.008, unit: kg, source: "assumption: printed fork and the beta micro servo, lumped at the rotor centre"}
  servo:
    alpha_min: {value: -90, unit: deg, source: "assumption: 180 deg servo"}
    alpha_max: {value: 90, unit: deg, source: "assumption: 180 deg servo"}
    beta_min: {value: -90, unit: deg, source: "assumption: 180 deg servo"}
    beta_max: {value: 90, unit: deg, source: "assumption: 180 deg servo"}
    slew_rate: {value: 300, unit: deg/s, source: "assumption: as hquad's"}
    time_constant: {value: 0.020, unit: s, source: "assumption: as hquad's"}
    pwm_min: {value: 500, unit: us, source: "assumption: pulse at the min stop"}
    pwm_max: {value: 2500, unit: us, source: "assumption: pulse at the max stop"}

aero:
  drag_linear: {value: 0.08, unit: N*s/m, source: "assumption: body drag, linear part"}
  drag_quadratic: {value: 0.08, unit: N*s^2/m^2, source: "assumption: Cd A ~ 0.013 m^2"}

flight_controller:
  position: {value: [0.0, 0.0, 0.035], unit: m, source: "assumption: on top of the body"}

mocap_markers:
  positions:
    value: [[0.06, 0.03, 0.035], [-0.05, 0.05, 0.035], [-0.05, -0.06, 0.035], [0.07, -0.02, 0.035]]
    unit: m
    source: "assumption: four asymmetric markers on the body top"

actuators:   # the Mini Maestro 18's UART: 18 channels, a 39-byte frame at 300 Hz = 117 000 baud
  baud: {value: 200000, unit: baud, source: "Pololu Maestro user's guide: fixed TTL serial baud rates up to 200 000 bps; 115200 cannot carry vt6's frame (58 % of 200 000)"}

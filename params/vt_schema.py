"""Schema of the vector-thrust family (seed chapter 2): n >= 3 arms, each rotor tilted about two axes.

Geometry (2.2 of the seed, re-derived): arm i points at gamma_i = 2 pi (i - 1) / n from X^b,
its rotor centre is r_i = l [cos gamma_i, sin gamma_i, 0] in {b}, and the rotor frame is
R_{l_i}^b = Rz(gamma_i) Rx(alpha_i) Ry(beta_i), so rotor i thrusts along

    d_i = [C_g S_b + S_g S_a C_b,  S_g S_b - C_g S_a C_b,  C_a C_b]

(the third column of R; the printed (2.2) is not it).  alpha_i turns the fork about the arm,
beta_i the rotor about the fork.

The vehicle file's inertia is about the body origin O (the geometric centre), in {b}: the
I^b of (2.11), whose torque balance is written about O, and the entries of Theta in (2.19)
ff.  It is stored as ``inertia_origin`` so that no code written for hquad's CoM inertia reads
it by mistake.  Matrix entries as in (2.11): I = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]].

Limits the allocation respects (each a convex set of the rotor's thrust vector U_i in {b}):
||U_i|| <= thrust_max and the tilt cone ||(U_ix, U_iy)|| <= tan(tilt.cone) U_iz.  The cone
must fit inside the servo ranges (then every direction in it has |alpha| <= cone and
|beta| <= cone), and thrust_min must be 0: ||U_i|| >= F_min > 0 is not a convex set.

:func:`load_vector_thrust` refuses at load, saying why, a file whose arm count, geometry or
limits cannot work: n < 3, spin directions not one per arm, an inertia that is not a body's,
a cone beyond the servo stops, and above all limits with which the rotors cannot make the
level hover wrench (m g up, and the torque r_g x m g of the CoM offset about O): a linear
program over an inner polyhedral approximation of the limit sets certifies that they can.
"""
from __future__ import annotations

import math

import numpy as np

from .link_schema import DEFAULT_ACTUATOR_BAUD
from .loader import ListOf, Num, Optional_, ParamError, Qty, Str, Tree, load, resolve
from .schema import FAMILY_LOADERS

GRAVITY = 9.81
_INERTIA = Qty("kg*m^2", -10.0, 10.0)
FAMILY = "vector_thrust"
MAX_ARMS = 12
MAESTRO_BAUD_MAX = 200_000.0
ACTUATOR_FRAME_HZ = 300        # one Set Multiple Targets frame per firmware cycle (firmware/params_store.LOOP_HZ)
HOVER_MARGIN = 1.0   # the hover wrench must be reachable at this fraction (1 = exactly) of the limits

VT_VEHICLE = {
    "schema": Str(choices=("arcflight.vehicle/1",)),
    "family": Str(choices=(FAMILY,)),
    "name": Str(),
    "mass": Qty("kg", 0.05, 50.0),
    "com": Qty("m", -0.5, 0.5, shape=(3,)),
    "inertia_origin": {k: _INERTIA for k in ("xx", "yy", "zz", "xy", "xz", "yz")},
    "geometry": {
        "arms": Num(lo=1, hi=MAX_ARMS, integer=True),
        "arm_length": Qty("m", 0.02, 2.0),
        "body_size": Qty("m", 0.01, 2.0, shape=(3,)),
        "arm_radius": Qty("m", 0.001, 0.1),
    },
    "rotors": {
        "spin_dirs": ListOf(Num(choices=(1, -1), integer=True), 1, MAX_ARMS),
        "k": Qty("m", 0.0, 0.2),
        "thrust_min": Qty("N", 0.0, 1000.0),
        "thrust_max": Qty("N", 0.01, 1000.0),
        "speed_max": Qty("rad/s", 1.0, 1e5),
        "time_constant": Qty("s", 0.0, 1.0),
        "prop_radius": Qty("m", 0.01, 1.0),
        "mass": Qty("kg", 0.0, 5.0),
        "esc": {
            "pwm_min": Qty("s", 500e-6, 2500e-6),
            "pwm_max": Qty("s", 500e-6, 2500e-6),
            "curve_linear_fraction": Qty("1", 0.0, 1.0),
        },
    },
    "tilt": {
        "cone": Qty("rad", 0.0, math.pi / 2 - 1e-3),
        "fork_mass": Qty("kg", 0.0, 5.0),
        "servo": {
            "alpha_min": Qty("rad", -math.pi / 2 - 1e-9, 0.0),
            "alpha_max": Qty("rad", 0.0, math.pi / 2 + 1e-9),
            "beta_min": Qty("rad", -math.pi / 2 - 1e-9, 0.0),
            "beta_max": Qty("rad", 0.0, math.pi / 2 + 1e-9),
            "slew_rate": Qty("rad/s", 0.1, 100.0),
            "time_constant": Qty("s", 0.0, 1.0),
            "pwm_min": Qty("s", 400e-6, 2600e-6),
            "pwm_max": Qty("s", 400e-6, 2600e-6),
        },
    },
    "aero": {
        "drag_linear": Qty("N*s/m", 0.0, 100.0),
        "drag_quadratic": Qty("N*s^2/m^2", 0.0, 100.0),
    },
    "flight_controller": {"position": Qty("m", -1.0, 1.0, shape=(3,))},
    "mocap_markers": {"positions": Qty("m", -1.0, 1.0, shape=(4, 3))},
    # the Maestro's UART (fixed baud rate; Pololu Maestro user's guide: 300 to 200 000 bps); absent: the
    # links file's (115200)
    "actuators": Optional_({"baud": Qty("baud", 300.0, MAESTRO_BAUD_MAX, integer=True)}),
}


# --------------------------------------------------------------------------- geometry
def arm_angles(n: int) -> np.ndarray:
    """gamma_i = 2 pi (i - 1) / n, i = 1..n (rad)."""
    return 2.0 * math.pi * np.arange(n) / n


def rotor_positions(n: int, arm_length: float) -> np.ndarray:
    """r_i^b of (2.5): rotor centres l [cos gamma_i, sin gamma_i, 0] (rows), m."""
    g = arm_angles(n)
    return arm_length * np.column_stack([np.cos(g), np.sin(g), np.zeros(n)])


def skew(a) -> np.ndarray:
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def allocation_matrix(positions: np.ndarray, spin_dirs, k: float) -> np.ndarray:
    """A of (2.12), 6 x 3n: B = A U with B = [F; tau about O] in {b} and U the stacked thrust
    vectors.  Block i is [I3; S(r_i) + D_i k I3] (r_i x U_i + D_i k U_i, (2.5) and (2.7)); the
    printed A lacks the row [1 0 0 1 0 0 ...]."""
    blocks = [np.vstack([np.eye(3), skew(r) + d * k * np.eye(3)]) for r, d in zip(positions, spin_dirs)]
    return np.hstack(blocks)


def inertia_origin_matrix(v: Tree) -> np.ndarray:
    """I^b about O of (2.11), 3x3."""
    i = v.inertia_origin
    return np.array([[i.xx, i.xy, i.xz], [i.xy, i.yy, i.yz], [i.xz, i.yz, i.zz]])


def inertia_com_matrix(v: Tree) -> np.ndarray:
    """The inertia about the centre of mass: I_O - m (|r_g|^2 I3 - r_g r_g^T) (parallel axes)."""
    c = np.asarray(v.com, dtype=float)
    return inertia_origin_matrix(v) - v.mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def thrust_constant(v: Tree) -> float:
    """K_F of (2.1), N s^2/rad^2: thrust_max = K_F speed_max^2 (a datasheet's full-throttle point)."""
    return v.rotors.thrust_max / v.rotors.speed_max ** 2


def hover_wrench(v: Tree) -> np.ndarray:
    """The wrench B that holds the vehicle level and still: [0, 0, m g] and the torque about O
    that cancels gravity's, r_g x [0, 0, m g] ((2.3) and (2.8) at phi = theta = 0)."""
    f = np.array([0.0, 0.0, v.mass * GRAVITY])
    return np.concatenate([f, np.cross(np.asarray(v.com, dtype=float), f)])


# --------------------------------------------------------------------------- checks
def _cone_directions(cone: float, rings: int = 3, per_ring: int = 16) -> np.ndarray:
    """Unit vectors inside the tilt cone: the axis and rings up to the cone's edge."""
    dirs = [np.array([0.0, 0.0, 1.0])]
    for j in range(1, rings + 1):
        a = cone * j / rings
        for p in np.linspace(0.0, 2 * math.pi, per_ring, endpoint=False):
            dirs.append(np.array([math.sin(a) * math.cos(p), math.sin(a) * math.sin(p), math.cos(a)]))
    return np.array(dirs)


def reachable_fraction(A: np.ndarray, wrench: np.ndarray, thrust_max: float, cone: float) -> float:
    """A lower bound on the largest s <= 2 with s * wrench producible within the limits.

    Each rotor's thrust is a convex combination of 0 and thrust_max d_k over directions d_k
    inside the cone (an inner approximation of its limit set), so a feasible linear program is
    a certificate.  Returns 0.0 where even that fails."""
    n = A.shape[1] // 3
    dirs = _cone_directions(cone)
    k = len(dirs)
    # variables: lambda_{i,j} (n k), s; U_i = thrust_max sum_j lambda_ij d_j
    gen = np.zeros((3 * n, n * k))
    for i in range(n):
        gen[3 * i:3 * i + 3, i * k:(i + 1) * k] = thrust_max * dirs.T
    a_eq = np.hstack([A @ gen, -wrench[:, None]])
    a_ub = np.zeros((n, n * k + 1))
    for i in range(n):
        a_ub[i, i * k:(i + 1) * k] = 1.0
    c = np.zeros(n * k + 1)
    c[-1] = -1.0
    from scipy.optimize import linprog   # here, not at import: the hquad firmware never needs scipy
    res = linprog(c, A_ub=a_ub, b_ub=np.ones(n), A_eq=a_eq, b_eq=np.zeros(6),
                  bounds=[(0, None)] * (n * k) + [(0, 2.0)], method="highs")
    return float(res.x[-1]) if res.status == 0 else 0.0


def _checks(v: Tree, file: str) -> None:
    def fail(key: str, msg: str) -> ParamError:
        return ParamError(f"{file}: {key}: {msg}")

    n = v.geometry.arms
    if n < 3:
        raise fail("geometry.arms", f"{n} arm(s): a fully actuated vector-thrust vehicle needs n >= 3 "
                                    f"(3n >= 9 inputs for the 6-DOF wrench; with two rotors the torque about "
                                    f"the line through them needs drag torque alone, see seed 2.2)")
    r = v.rotors
    if len(r.spin_dirs) != n:
        raise fail("rotors.spin_dirs", f"{len(r.spin_dirs)} entries for {n} arms (one D_i per rotor)")
    if r.thrust_min != 0.0:
        raise fail("rotors.thrust_min", f"{r.thrust_min} N: must be 0 for this family: the minimum-power "
                                        f"allocation (2.31) is convex only without a lower thrust bound "
                                        f"(||U_i|| >= F_min > 0 is not a convex set)")
    for name, mat in (("inertia_origin", inertia_origin_matrix(v)), ("inertia_origin (about the CoM)",
                                                                      inertia_com_matrix(v))):
        eig = np.linalg.eigvalsh(mat)
        if eig.min() <= 0:
            raise fail(name, f"tensor is not positive definite (eigenvalues {np.round(eig, 6).tolist()})")
        a, b, c = sorted(eig)
        if c > (a + b) * (1 + 1e-9):
            raise fail(name, "principal moments violate the triangle inequality (no physical body has them)")
    s, t = v.tilt.servo, v.tilt
    for key in ("alpha_min", "alpha_max", "beta_min", "beta_max"):
        if abs(s[key]) < t.cone - 1e-12:
            raise fail(f"tilt.servo.{key}", f"{math.degrees(s[key]):.1f} deg: the tilt cone of "
                                            f"{math.degrees(t.cone):.1f} deg would command angles beyond the stop "
                                            f"(every servo range must contain [-cone, cone])")
    baud = DEFAULT_ACTUATOR_BAUD if v.get("actuators") is None else v.actuators.baud
    frame = 3 + 2 * 3 * n           # Set Multiple Targets of 3n channels (firmware/hal/maestro.frame_length)
    if frame * 10 * ACTUATOR_FRAME_HZ > baud:
        raise fail("actuators.baud", f"{baud:g} baud cannot carry the {frame}-byte frame of {3 * n} channels at "
                                     f"{ACTUATOR_FRAME_HZ} Hz ({frame * 10 * ACTUATOR_FRAME_HZ} baud: 10 bits a byte); "
                                     f"state a faster UART, up to the Maestro's {MAESTRO_BAUD_MAX:g}")
    if r.esc.pwm_min >= r.esc.pwm_max:
        raise fail("rotors.esc.pwm_min", "must be below pwm_max")
    if s.pwm_min >= s.pwm_max:
        raise fail("tilt.servo.pwm_min", "must be below pwm_max")
    l = v.geometry.arm_length
    gap = 2 * l * math.sin(math.pi / n)
    if gap < 2 * r.prop_radius:
        raise fail("geometry.arm_length", f"{l} m: neighbouring propellers would overlap ({gap:.3f} m apart, "
                                          f"diameter {2 * r.prop_radius:.3f} m)")
    movable = n * (r.mass + t.fork_mass)
    if movable >= v.mass:
        raise fail("mass", f"{v.mass} kg is not more than the rotors and forks ({movable} kg)")
    A = allocation_matrix(rotor_positions(n, l), r.spin_dirs, r.k)
    frac = reachable_fraction(A, hover_wrench(v), r.thrust_max, t.cone)
    if frac < HOVER_MARGIN:
        raise fail("rotors.thrust_max", f"the rotors cannot hold the vehicle level: within thrust_max "
                                        f"{r.thrust_max} N and a tilt cone of {math.degrees(t.cone):.1f} deg they "
                                        f"reach {frac * 100:.0f} % of the hover wrench (m g = {v.mass * GRAVITY:.2f} N "
                                        f"and the CoM-offset torque r_g x m g); raise thrust_max or the tilt "
                                        f"cone, or move the CoM toward the centre")


def load_vector_thrust(path) -> Tree:
    """Load and validate a vector-thrust vehicle file (a path, or a name under params/vehicles/)."""
    path = resolve(path, "vehicles")
    v = load(path, VT_VEHICLE)
    _checks(v, str(path))
    return v


FAMILY_LOADERS[FAMILY] = load_vector_thrust

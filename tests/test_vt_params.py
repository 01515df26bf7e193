"""The vector-thrust vehicle family in params: vt3/vt6 load, hquad is unchanged, and files
that cannot fly are refused at load with the reason."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

import params
from params.vt_schema import (allocation_matrix, hover_wrench, inertia_com_matrix, inertia_origin_matrix,
                              rotor_positions, thrust_constant)

VT3 = params.resolve("vt3", "vehicles")


def test_vt3_is_the_seeds_tricopter():
    v = params.load_vehicle("vt3")
    assert v.family == "vector_thrust" and v.geometry.arms == 3
    assert v.mass == 0.51 and v.geometry.arm_length == 0.33 and v.rotors.k == 0.016
    np.testing.assert_allclose(v.com, [0.03676, 0.03676, 0.0])
    np.testing.assert_allclose(inertia_origin_matrix(v), [[0.0083, -0.00093, 0], [-0.00093, 0.0083, 0],
                                                          [0, 0, 0.0166]])
    assert list(v.rotors.spin_dirs) == [1, -1, 1]
    assert thrust_constant(v) == pytest.approx(4.0 / 2600 ** 2)
    # the CoM inertia is the origin's moved by the parallel-axis theorem
    c = np.asarray(v.com)
    back = inertia_com_matrix(v) + v.mass * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(back, inertia_origin_matrix(v), atol=1e-15)


def test_hexa_and_hquad_load_with_their_families():
    assert params.load_vehicle("vt6").geometry.arms == 6
    assert params.load_vehicle("hquad").family == "hquad"


def test_allocation_matrix_is_the_cross_product_model():
    """A U = [sum U_i; sum r_i x U_i + D_i k U_i] for random U (the printed A lacks a row)."""
    rng = np.random.default_rng(3)
    pos = rotor_positions(5, 0.3)
    dirs = [1, -1, 1, -1, 1]
    A = allocation_matrix(pos, dirs, 0.02)
    assert A.shape == (6, 15)
    u = rng.normal(size=(5, 3))
    want = np.concatenate([u.sum(0), sum(np.cross(r, f) + d * 0.02 * f for r, f, d in zip(pos, u, dirs))])
    np.testing.assert_allclose(A @ u.ravel(), want, atol=1e-14)
    np.testing.assert_allclose(pos[1], [0.3 * math.cos(2 * math.pi / 5), 0.3 * math.sin(2 * math.pi / 5), 0])


def test_hover_wrench_cancels_gravity_about_the_origin():
    v = params.load_vehicle("vt3")
    b = hover_wrench(v)
    g = np.array([0, 0, -v.mass * 9.81])
    np.testing.assert_allclose(b[:3] + g, 0, atol=1e-12)
    np.testing.assert_allclose(b[3:] + np.cross(v.com, g), 0, atol=1e-12)


def _write(tmp_path, edit):
    data = yaml.safe_load(VT3.read_text())
    edit(data)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("edit, reason", [
    (lambda d: (d["geometry"].__setitem__("arms", 2), d["rotors"].__setitem__("spin_dirs", [1, -1])),
     "needs n >= 3"),
    (lambda d: d["rotors"].__setitem__("spin_dirs", [1, -1]), "one D_i per rotor"),
    (lambda d: d["rotors"]["thrust_min"].__setitem__("value", 0.5), "convex only"),
    (lambda d: d["tilt"]["servo"]["beta_max"].__setitem__("value", 60), "beyond the stop"),
    (lambda d: d["tilt"]["cone"].__setitem__("value", 0), "cannot hold the vehicle level"),
    (lambda d: d["rotors"]["thrust_max"].__setitem__("value", 1.5), "cannot hold the vehicle level"),
    (lambda d: d["inertia_origin"]["zz"].__setitem__("value", 0.03), "triangle inequality"),
    (lambda d: d["geometry"]["arm_length"].__setitem__("value", 0.05), "overlap"),
])
def test_a_vehicle_that_cannot_fly_is_refused_saying_why(tmp_path, edit, reason):
    with pytest.raises(params.ParamError, match=reason):
        params.load_vehicle(_write(tmp_path, edit))


def test_the_actuator_uart_is_the_vehicles_and_must_carry_its_frame(tmp_path):
    """vt6's 39-byte Maestro frame at 300 Hz needs 117 000 baud: its file states 200 000 (the Maestro's
    maximum), SITL's actuator link is timed at it, and the same hexa on 115200 is refused at load."""
    from params.link_schema import actuator_baud, load_links
    vt6, hquad = params.load_vehicle("vt6"), params.load_vehicle("hquad")
    assert actuator_baud(vt6) == 200_000 and load_links("default", vt6).actuators.baud == 200_000
    assert actuator_baud(hquad) is None and load_links("default", hquad).actuators.baud == 115_200
    data = yaml.safe_load((VT3.parent / "vt6.yaml").read_text())
    for baud, reason in ((115200, "cannot carry the 39-byte frame of 18 channels"),
                         (250000, r"outside the allowed range \[300, 200000\]")):
        data["actuators"]["baud"]["value"] = baud
        p = tmp_path / "vt6_slow.yaml"
        p.write_text(yaml.safe_dump(data))
        with pytest.raises(params.ParamError, match=reason):
            params.load_vehicle(p)

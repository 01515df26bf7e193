"""SITL scenes (params/scenes/*.yaml, sitl/scene.py) and contact reporting (sitl/contacts.py).

Geometry of the seed 4.5.3 tunnel pass: a vehicle of width W = 0.6 m and thickness
H = 0.1 m rolled by phi spans W cos(phi) + H sin(phi) along Y^e: 0.387 m at 60 deg,
which leaves (0.45 - 0.387) / 2 = 31.7 mm to each wall of the 0.45 m tunnel; level it
needs 0.6 m, 75 mm into each wall.  Clearances from PyBullet must match such numbers
to 1 mm (box collision margins are 1 mm in PyBullet).
"""
from __future__ import annotations

import json
import math
import re
import statistics
import time
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
import yaml

from params import GRAVITY, ParamError, load_vehicle
from params.scene_schema import load_scene
from sitl.contacts import ContactMonitor, clearance
from sitl.scene import build_scene

ROOT = Path(__file__).resolve().parents[1]
DT = 1.0 / 1200.0                      # physics step, DESIGN.md (>= 1200 Hz)
G = GRAVITY
GEOMETRY_TOL = 1e-3                    # m: clearance against hand geometry
VEHICLE_SIZE = (0.45, 0.60, 0.10)      # m: stand-in box, X^b (length) x Y^b (width, seed 4.5.3) x Z^b

SCENE_BODIES = {
    "open": {"ground"},
    "tunnel": {"ground", "tunnel_wall_left", "tunnel_wall_right", "tunnel_roof"},
    "shelf": {"ground", "payload_box", "shelf_board_low", "shelf_board_mid", "shelf_board_top",
              "shelf_bar_front", "shelf_bar_back", "clutter_left", "clutter_right",
              *(f"shelf_post_{a}_{b}" for a in ("front", "back") for b in ("left", "right"))},
    "board": {"ground", "board", "board_leg_left", "board_leg_right"},
}


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -G, physicsClientId=cid)
    pb.setTimeStep(DT, physicsClientId=cid)
    yield cid
    pb.disconnect(cid)


def box_body(cid, size, position, rpy=(0.0, 0.0, 0.0), mass=0.0) -> int:
    half = [s / 2.0 for s in size]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    body = pb.createMultiBody(mass, col, basePosition=list(position),
                              baseOrientation=pb.getQuaternionFromEuler(rpy), physicsClientId=cid)
    pb.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
    return body


def rot_x(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def span_y(phi: float) -> float:
    """Y^e extent of the rolled stand-in vehicle (its X^b is along X^e)."""
    _, w, h = VEHICLE_SIZE
    return w * abs(math.cos(phi)) + h * abs(math.sin(phi))


def span_z(phi: float) -> float:
    _, w, h = VEHICLE_SIZE
    return w * abs(math.sin(phi)) + h * abs(math.cos(phi))


# --------------------------------------------------------------------------- loading
@pytest.mark.parametrize("name", sorted(SCENE_BODIES))
def test_scene_builds_its_named_bodies(client, name):
    scene = build_scene(client, load_scene(name))
    assert set(scene.bodies) == SCENE_BODIES[name]
    assert pb.getNumBodies(physicsClientId=client) == len(SCENE_BODIES[name])
    for body_name, body_id in scene.bodies.items():
        assert scene.name_of(body_id) == body_name
        mass = pb.getDynamicsInfo(body_id, -1, physicsClientId=client)[0]
        assert mass == (pytest.approx(0.15) if body_name == "payload_box" else 0.0), body_name


def test_bare_name_resolves_under_params_scenes():
    assert load_scene("tunnel") == load_scene(ROOT / "params" / "scenes" / "tunnel.yaml")
    with pytest.raises(ParamError, match=r"params/scenes/hangar\.yaml: no such parameter file"):
        load_scene("hangar")


def _shelf_data() -> dict:
    return yaml.safe_load((ROOT / "params" / "scenes" / "shelf.yaml").read_text())


def _q(value, unit="m"):
    return {"value": value, "unit": unit, "source": "test"}


def _set(data, path, value):
    *parents, last = path
    for key in parents:
        data = data[key]
    data[last] = value


BAD_FILES = [
    # (what is wrong, key path to change, new value, key path the error must name)
    ("unit of the wrong kind", ("payload", "mass"), _q(0.15, "m"), "payload.mass"),
    ("number out of range", ("payload", "mass"), _q(-1.0, "kg"), "payload.mass"),
    ("quantity without source", ("boxes", 2, "size"), {"value": [1, 1, 1], "unit": "m"}, "boxes[2].size"),
    ("unknown key", ("payload", "weight"), _q(1.0, "kg"), "payload.weight"),
    ("unknown colour", ("boxes", 0, "colour"), "pink", "boxes[0].colour"),
    ("support is not a box", ("payload", "rests_on"), "shelf_board_attic", "payload.rests_on"),
    ("payload over the edge", ("payload", "position_xy"), _q([0.0, 0.79]), "payload.position_xy"),
    ("magnet inside the box", ("payload", "magnet"), _q([0.0, -0.01, 0.0]), "payload.magnet"),
    ("duplicate body name", ("boxes", 1, "name"), "shelf_post_front_left", "boxes[1].name"),
    ("reserved body name", ("boxes", 3, "name"), "ground", "boxes[3].name"),
]


@pytest.mark.parametrize("what,path,value,key", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_scene_file_names_the_key_path(tmp_path, what, path, value, key):
    data = _shelf_data()
    _set(data, path, value)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ParamError) as err:
        load_scene(f)
    assert re.match(rf"{re.escape(str(f))}:\d+: {re.escape(key)}: ", str(err.value)), str(err.value)


def test_tunnel_and_board_cross_checks(tmp_path):
    tunnel = yaml.safe_load((ROOT / "params" / "scenes" / "tunnel.yaml").read_text())
    tunnel["tunnel"]["centre_height"] = _q(1.7)
    board = yaml.safe_load((ROOT / "params" / "scenes" / "board.yaml").read_text())
    board["board"]["target"] = _q([0.0, 0.31])
    for data, key in ((tunnel, "tunnel.centre_height"), (board, "board.target")):
        f = tmp_path / f"{data['name']}.yaml"
        f.write_text(yaml.safe_dump(data, sort_keys=False))
        with pytest.raises(ParamError, match=rf":\d+: {re.escape(key)}: "):
            load_scene(f)


# --------------------------------------------------------------------------- tunnel
@pytest.mark.parametrize("roll_deg", [0.0, 45.0, 60.0, 75.0])
def test_tunnel_passes_60_deg_roll_and_blocks_level(client, roll_deg):
    scene = build_scene(client, load_scene("tunnel"))
    t = scene.tunnel
    assert t.inner_y() == pytest.approx((-0.225, 0.225))
    phi = math.radians(roll_deg)
    centre = ((t.entry_x + t.exit_x) / 2.0, t.centre_y, t.centre_height)
    vehicle = box_body(client, VEHICLE_SIZE, centre, (phi, 0.0, 0.0))
    side = (t.inner_width - span_y(phi)) / 2.0        # < 0: into the walls
    for wall in ("tunnel_wall_left", "tunnel_wall_right"):
        d = clearance(client, vehicle, scene.body(wall), 0.5)
        assert d == pytest.approx(side, abs=GEOMETRY_TOL), wall
    roof = t.roof_height - t.centre_height - span_z(phi) / 2.0
    assert clearance(client, vehicle, scene.body("tunnel_roof"), 1.0) == pytest.approx(roof, abs=GEOMETRY_TOL)
    passes = side > 0.0
    assert passes == (roll_deg >= 60.0)   # 45 deg still needs 0.495 m
    if roll_deg == 60.0:
        assert side == pytest.approx(0.0317, abs=1e-4)


def test_tunnel_clearance_along_a_pass(client):
    """The monitor's clearance to the whole tunnel at 60 deg roll: 0.2 m before the entry it is the
    diagonal to the walls' end edges, inside 31.7 mm to the walls, inf beyond the search radius."""
    scene = build_scene(client, load_scene("tunnel"))
    t = scene.tunnel
    roll = math.radians(60.0)
    vehicle = box_body(client, VEHICLE_SIZE, (0.0, 0.0, t.centre_height), (roll, 0.0, 0.0))
    monitor = ContactMonitor(client, vehicle, scene)
    side = (t.inner_width - span_y(roll)) / 2.0
    before = t.entry_x - VEHICLE_SIZE[0] / 2.0 - 0.2
    for x, expected in ((before, math.hypot(0.2, side)), (t.entry_x + 0.5, side), (-2.0, math.inf)):
        pb.resetBasePositionAndOrientation(vehicle, (x, 0.0, t.centre_height), pb.getQuaternionFromEuler((roll, 0, 0)),
                                           physicsClientId=client)
        assert monitor.clearance(t.body_names, 0.5) == pytest.approx(expected, abs=GEOMETRY_TOL), x


# --------------------------------------------------------------------------- shelf
def _reach_pose(vehicle, roll: float, arm: float, tip: np.ndarray):
    """Body centre and arm-link centre that put the manipulator tip at ``tip``.

    The arm (sitl/urdf.py) hangs along -Z^b from its mount and turns about X^b by ``arm``:
    its direction in {b} is [0, sin(arm), -cos(arm)].
    """
    m = vehicle.manipulator
    r = rot_x(roll)
    direction = r @ np.array([0.0, math.sin(arm), -math.cos(arm)])
    centre = tip - r @ m.mount - m.length * direction
    arm_centre = centre + r @ m.mount + m.length / 2.0 * direction
    return centre, arm_centre


@pytest.mark.parametrize("roll_deg,arm_deg,reachable", [(50.0, 40.0, True)])
def test_shelf_box_reachable_rolled_50_deg_not_level(client, roll_deg, arm_deg, reachable):
    """Rolled 50 deg with the arm horizontal, the stand-in body and arm clear every shelf body by
    > 20 mm while the 10 mm magnet sphere at the tip touches the box's magnet point (the 0.40 m
    arm also reaches level; the seed's pick-up rolls, and so does ground/experiments.py)."""
    vehicle = load_vehicle("hquad")
    scene = build_scene(client, load_scene("shelf"))
    magnet = scene.magnet_point()
    assert magnet == pytest.approx([0.0, 0.805, 0.83])
    roll, arm = math.radians(roll_deg), math.radians(arm_deg)
    tip = magnet + np.array([0.0, -0.01, 0.0])        # magnet sphere (radius 10 mm) touching the face
    centre, arm_centre = _reach_pose(vehicle, roll, arm, tip)
    body = box_body(client, VEHICLE_SIZE, centre, (roll, 0.0, 0.0))
    rod = box_body(client, (0.012, 0.012, vehicle.manipulator.length), arm_centre, (roll + arm, 0.0, 0.0))
    sphere = pb.createMultiBody(0.0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.01, physicsClientId=client),
                                basePosition=tip.tolist(), physicsClientId=client)
    assert clearance(client, sphere, scene.payload.body_id, 0.1) == pytest.approx(0.0, abs=GEOMETRY_TOL)
    static = [b for n, b in scene.bodies.items() if n not in ("ground", "payload_box")]
    worst = min(clearance(client, part, b, 1.0) for part in (body, rod) for b in static)
    worst = min(worst, clearance(client, body, scene.payload.body_id, 1.0))
    if reachable:
        assert worst > 0.02
        assert clearance(client, rod, scene.payload.body_id, 0.1) > 0.0
        assert clearance(client, body, scene.body("shelf_bar_front"), 0.5) > 0.05
    else:
        assert worst < 0.0


def test_payload_rests_on_the_shelf(client):
    scene = build_scene(client, load_scene("shelf"))
    start = scene.magnet_point()
    for _ in range(600):                      # 0.5 s
        pb.stepSimulation(physicsClientId=client)
    assert np.linalg.norm(scene.magnet_point() - start) < 1e-3
    contacts = pb.getContactPoints(bodyA=scene.payload.body_id, physicsClientId=client)
    assert {scene.name_of(c[2]) for c in contacts} == {"shelf_board_mid"}
    assert sum(c[9] for c in contacts) == pytest.approx(0.15 * G, rel=0.02)   # carries its weight


# --------------------------------------------------------------------------- board
def test_board_target_is_on_its_face(client):
    scene = build_scene(client, load_scene("board"))
    b = scene.board
    assert b.target == pytest.approx([0.05, 1.0, 0.95])
    assert b.normal == pytest.approx([0.0, -1.0, 0.0])
    assert b.thickness == pytest.approx(0.012)
    hit = pb.rayTest((b.target + 0.2 * b.normal).tolist(), (b.target - 0.2 * b.normal).tolist(),
                     physicsClientId=client)[0]
    assert scene.name_of(hit[0]) == "board"
    assert np.asarray(hit[3]) == pytest.approx(b.target, abs=GEOMETRY_TOL)
    assert np.asarray(hit[4]) == pytest.approx(b.normal, abs=1e-6)
    # a 0.1 m cube 0.1 m in front of the target
    cube = box_body(client, (0.1, 0.1, 0.1), b.target + 0.15 * b.normal)
    monitor = ContactMonitor(client, cube, scene)
    assert monitor.clearance("board") == pytest.approx(0.1, abs=GEOMETRY_TOL)


# --------------------------------------------------------------------------- contact events
def falling_vehicle(cid, bottom_z: float, xy=(0.0, 0.0)) -> tuple[int, str]:
    """A 0.2 kg cube with a 20 mm foot plate under it; returns (body, the foot's link name)."""
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.05, 0.05, 0.05], physicsClientId=cid)
    foot = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.05, 0.05, 0.01], physicsClientId=cid)
    body = pb.createMultiBody(
        0.2, col, basePosition=[xy[0], xy[1], bottom_z + 0.07], linkMasses=[0.02],
        linkCollisionShapeIndices=[foot], linkVisualShapeIndices=[-1], linkPositions=[[0, 0, -0.06]],
        linkOrientations=[[0, 0, 0, 1]], linkInertialFramePositions=[[0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]], linkParentIndices=[0],
        linkJointTypes=[pb.JOINT_FIXED], linkJointAxis=[[0, 0, 1]], physicsClientId=cid)
    for link in (-1, 0):
        pb.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
    return body, pb.getJointInfo(body, 0, physicsClientId=cid)[12].decode()


def run(cid, monitor, seconds: float, t0: float = 0.0) -> float:
    """Step ``seconds`` of physics from sim time ``t0``, updating the monitor; returns the end time."""
    steps = round(seconds / DT)
    for k in range(1, steps + 1):
        pb.stepSimulation(physicsClientId=cid)
        monitor.update(t0 + k * DT)
    return t0 + steps * DT


@pytest.mark.parametrize("drop", [0.05, 0.3, 0.77])
def test_falling_box_on_shelf_is_one_unplanned_event(client, drop):
    scene = build_scene(client, load_scene("shelf"))
    top = 1.22                                          # shelf_board_top's upper face
    vehicle, foot = falling_vehicle(client, top + drop, xy=(0.0, 0.95))
    monitor = ContactMonitor(client, vehicle, scene, expected={"ground"})
    run(client, monitor, math.sqrt(2 * drop / G) + 0.4)
    s = monitor.summary()
    json.dumps(s)
    assert (s["events"], s["planned_events"], s["unplanned_events"]) == (1, 0, 1)
    assert list(s["bodies"]) == ["shelf_board_top"]
    event = s["event_log"][0]
    assert event["body"] == "shelf_board_top" and event["links"] == [foot] and not event["planned"]
    assert abs(s["first_unplanned_s"] - math.sqrt(2 * drop / G)) <= DT       # within one physics step
    assert s["first_contact_s"] == s["first_unplanned_s"] and s["first_planned_s"] is None
    body = s["bodies"]["shelf_board_top"]
    assert 0.0 < body["max_penetration_m"] < 0.005
    assert body["max_normal_force_N"] > 0.22 * G            # at least the weight it comes to rest on
    assert monitor.in_contact() == ["shelf_board_top"]


@pytest.mark.parametrize("expected,planned,unplanned", [({"ground"}, 1, 0), ((), 0, 1)])
def test_ground_contact_counted_as_expected(client, expected, planned, unplanned):
    scene = build_scene(client, load_scene("open"))
    vehicle, _ = falling_vehicle(client, 0.2)
    monitor = ContactMonitor(client, vehicle, scene, expected=expected)
    run(client, monitor, 0.6)
    s = monitor.summary()
    assert (s["planned_events"], s["unplanned_events"]) == (planned, unplanned)
    first = s["first_planned_s"] if planned else s["first_unplanned_s"]
    assert abs(first - math.sqrt(2 * 0.2 / G)) <= DT


def test_lift_off_and_touch_again_is_a_second_event(client):
    """Contact ends the step the bodies separate (PyBullet keeps force-free points a few mm on)."""
    scene = build_scene(client, load_scene("open"))
    vehicle, _ = falling_vehicle(client, 0.0)
    monitor = ContactMonitor(client, vehicle, scene, expected="ground")
    t_lift = run(client, monitor, 0.2)
    assert monitor.in_contact() == ["ground"]
    pb.resetBaseVelocity(vehicle, [0, 0, 0.5], [0, 0, 0], physicsClientId=client)
    t = run(client, monitor, 2 * DT, t_lift)
    assert monitor.in_contact() == []
    run(client, monitor, 0.5, t)                       # up 12.7 mm and back down after 2 v / g
    s = monitor.summary()
    assert s["planned_events"] == 2 and s["unplanned_events"] == 0
    assert s["event_log"][1]["t"] - t_lift == pytest.approx(2 * 0.5 / G, abs=DT)


def test_expected_names_must_be_scene_bodies(client):
    scene = build_scene(client, load_scene("open"))
    vehicle, _ = falling_vehicle(client, 1.0)
    with pytest.raises(ValueError, match="'runway'"):
        ContactMonitor(client, vehicle, scene, expected={"runway"})


# --------------------------------------------------------------------------- benchmark
def bench_contact_monitor(steps: int = 2000) -> None:
    """Median cost of ContactMonitor.update in the air and resting on the ground (print)."""
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -G, physicsClientId=cid)
        pb.setTimeStep(DT, physicsClientId=cid)
        scene = build_scene(cid, load_scene("shelf"))
        for label, bottom in (("in the air", 50.0), ("resting on the ground", 0.0)):
            vehicle, _ = falling_vehicle(cid, bottom, xy=(-2.0, 0.0))
            monitor = ContactMonitor(cid, vehicle, scene, expected={"ground"})
            costs = []
            for k in range(steps):
                pb.stepSimulation(physicsClientId=cid)
                t0 = time.perf_counter()
                monitor.update(k * DT)
                costs.append(time.perf_counter() - t0)
            print(f"ContactMonitor.update {label}: median {statistics.median(costs) * 1e6:.1f} us")
            pb.removeBody(vehicle, physicsClientId=cid)
    finally:
        pb.disconnect(cid)


if __name__ == "__main__":
    bench_contact_monitor()


@pytest.mark.parametrize("drop", [0.005, 0.6])
def test_a_contact_event_carries_the_impact_velocity(client, drop):
    """The vertical velocity the vehicle hit with (sqrt(2 g h) from a drop h), not the one after the
    contact was resolved: the scorer tells a landing from a crash by it (ground/summary.py)."""
    scene = build_scene(client, load_scene("open"))
    vehicle, _ = falling_vehicle(client, drop)
    monitor = ContactMonitor(client, vehicle, scene, expected={"ground"})
    run(client, monitor, math.sqrt(2 * drop / G) + 0.2)
    event = monitor.summary()["event_log"][0]
    assert event["vz"] == pytest.approx(-math.sqrt(2 * G * drop), abs=G * 2 * DT)
    assert event["speed"] == pytest.approx(-event["vz"], abs=1e-3)


def test_the_impact_velocity_is_the_one_the_caller_read_when_it_gives_one(client):
    """The world hands the monitor the plant's snapshot velocity (read once a step for the plant's
    next step) instead of a second PyBullet query: the event's vz and speed are then that one."""
    scene = build_scene(client, load_scene("open"))
    vehicle, _ = falling_vehicle(client, 0.2)
    monitor = ContactMonitor(client, vehicle, scene, expected="ground")
    for k in range(1, round(0.6 / DT) + 1):
        pb.stepSimulation(physicsClientId=client)
        monitor.update(k * DT, (0.0, 3.0, -4.0))
    event = monitor.summary()["event_log"][0]
    assert (event["vz"], event["speed"]) == (-4.0, 5.0)
    assert abs(event["t"] - math.sqrt(2 * 0.2 / G)) <= DT

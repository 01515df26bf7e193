"""The ground vision process (python -m ground.vision) as a program on a real Zenoh bus: frames,
mocap poses and the arm angle in, vision/target out; bad frames refused and counted; a NO_FRAMES
heartbeat when the camera stops; SIGTERM and Ctrl-C end it cleanly with its record written."""
from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest

from ground import topics
from params import bus, camera_wire as wire, load_vehicle
from params.camera_mount import camera_pose_from_body
from sitl.sensors.mocap import encode_pose
from sitl.vision_data import board_world
from tests.netutil import bus_pair, wait_until

pytestmark = pytest.mark.timeout(120)
VEHICLE = "hquad_drill"
Q = np.pi / 2                       # the arm along +Y^b, level toward the board (its face looks along -Y^e)


def _work(q: float) -> bytes:
    values = {f.name: (np.zeros(f.count) if f.count > 1 else 0) for f in topics.WORK.fields}
    values.update(t_ns=0, manipulator=q)
    return topics.WORK.pack(values)


def _body_for(world, camera_cfg, manipulator, distance: float):
    """A level body pose whose camera is ``distance`` in front of mark_2 (index 1), looking at the board."""
    r_c0, p_c0 = camera_pose_from_body(camera_cfg, manipulator, Q, np.eye(3), np.zeros(3))
    p_b = world.truth(1) - distance * r_c0[:, 2] - p_c0
    return np.eye(3), p_b


def _next(got: queue.Queue, wanted, timeout: float = 20.0):
    """The next target received that ``wanted`` accepts (the heartbeats of the wait before frames skipped)."""
    def one():
        while not got.empty():
            r = got.get_nowait()
            if wanted(r):
                return r
        return None
    return wait_until(one, timeout, what="a vision/target")


def _start(endpoint, out):
    return subprocess.Popen([sys.executable, "-m", "ground.vision", "--vehicle", VEHICLE, "--bus", endpoint,
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_frames_in_targets_out_and_a_clean_stop(tmp_path, stop_signal):
    world = board_world(seed=5)
    v = load_vehicle(VEHICLE)
    r_b, p_b = _body_for(world, world.cfg, v.manipulator, 0.22)
    r_c, p_c = camera_pose_from_body(world.cfg, v.manipulator, Q, r_b, p_b)
    with bus_pair() as (hub, client, endpoint):
        got: queue.Queue = queue.Queue()
        sub = client.declare_subscriber(bus.key_expr(VEHICLE, bus.VISION_TARGET),
                                        lambda s: got.put(wire.decode_target(bytes(s.payload))))
        proc = _start(endpoint, tmp_path / "vision.json")
        try:
            wait_until(lambda: list(client.liveliness().get(bus.key_expr(VEHICLE, f"{bus.RECORDER_READY}/vision"), timeout=0.2)),
                       30.0, what="the vision process's liveliness token")
            pub = {t: bus.declare_publisher(client, VEHICLE, t)
                   for t in (bus.CAMERA_FRAME, bus.MOCAP_POSE, topics.WORK.topic)}
            pub[bus.CAMERA_FRAME].put(b"\x01" * 10)                         # refused: too short
            results = []
            for k in range(4):
                t_ns = 1_000_000_000 + k * 100_000_000
                pub[topics.WORK.topic].put(_work(Q))                         # the ground's, every cycle
                for dt in (-8_000_000, 0, 8_000_000):                        # mocap around the exposure
                    pub[bus.MOCAP_POSE].put(encode_pose(3 * k + 1, t_ns + dt, p_b, (1.0, 0.0, 0.0, 0.0)))
                frame = world.cam.capture(r_c, p_c, t_ns)
                grey = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY)
                pub[bus.CAMERA_FRAME].put(wire.encode_frame(k, frame.t_exposure_ns, frame.exposure_s, grey))
                results.append(_next(got, lambda r: r.status != wire.NO_FRAMES))
            assert [r.seq for r in results] == [0, 1, 2, 3]
            ok = [r for r in results if r.valid]
            assert len(ok) >= 3, [(r.status, r.seq) for r in results]
            for r in ok:
                assert np.linalg.norm(r.target - world.truth(1)) < 1e-3, r.target
                assert r.t_ns >= r.t_exposure_ns and r.track_id == ok[0].track_id
            _next(got, lambda r: r.status == wire.NO_FRAMES)               # the camera stopped: a heartbeat
        finally:
            proc.send_signal(stop_signal)
            code = proc.wait(15.0)
            sub.undeclare()
            world.close()
    assert code == 0, proc.stdout.read().decode()
    record = json.loads((tmp_path / "vision.json").read_text())
    assert record["refused"] == {"short": 1} and record["frames"] == 4 and record["ok"] >= 3
    assert record["latency_ms_median"] > 0.0

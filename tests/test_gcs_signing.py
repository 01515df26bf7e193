"""The GCS endpoint with MAVLink 2 signing required (as on a link beyond loopback; here on 127.0.0.1
with ``LinkConfig(signing=True)``, since tests listen on loopback only): standard clients' own
signing code paths against a real GcsEndpoint over a FakeBackend.

* pymavlink with ``setup_signing`` (what MAVProxy and scripts use): its signed ARM is taken; the same
  ARM unsigned, or signed with another key, is dropped and counted (GCS_REJECT) and the vehicle stays
  disarmed; everything the endpoint sends is signed with the endpoint's key.
* MAVProxy: unsigned (no key) it sees the vehicle but its ``arm throttle`` gets no answer; after
  ``signing key PASSPHRASE`` it arms, with the key `arcflight signing passphrase` writes.
* The options: a listener beyond loopback without a key is refused with one line (ground.flight exits
  2 before it opens anything).
"""
from __future__ import annotations

import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from ground.endpoint_signing import key_from_passphrase
from ground.flight import main as ground_main
from ground.gcs import GcsListen
from params.signing_key import load_key
from tests.fakes.gcs_backend import fake_vehicle
from tests.netutil import wait_for
from tests.test_gcs_mavproxy import MavProxy

PASS = "correct-horse-battery-staple"     # MAVProxy's `signing key` takes one word
KEY = key_from_passphrase(PASS)
pytestmark = pytest.mark.timeout(90)


def _client(port: int, key: bytes | None, sysid: int, mode: str = "udpin"):
    """A pymavlink client on ``port`` (udpin: listening, as MAVProxy; udpout: sending to the endpoint's
    bound port), MAVLink 2, signing with ``key``."""
    saved = mavutil.mavlink, mavutil.current_dialect
    try:
        mavutil.mavlink = None
        conn = mavutil.mavlink_connection(f"{mode}:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                          dialect="common")
    finally:
        mavutil.mavlink, mavutil.current_dialect = saved
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def _arm(conn) -> None:
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def test_only_signed_clients_command_and_every_frame_out_is_signed(monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")
    with fake_vehicle(signing_key=KEY) as (fake, endpoint, gcs_port, api_port):
        plain, good = _client(api_port, None, 246), None
        wrong = _client(endpoint.ports["gcs"], key_from_passphrase("guess"), 247, mode="udpout")
        try:
            hb = plain.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0)
            assert hb is not None and hb.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED   # signed out
            for conn in (plain, wrong):
                for _ in range(3):
                    _arm(conn)
            time.sleep(0.5)
            assert not fake.status().armed
            rejected = sum(sum(lk.signing.rejected.values()) for lk in endpoint.links)
            assert rejected >= 6 and endpoint.persona.counters.rejected >= 6, (rejected, endpoint.persona.counters)
            kinds = set().union(*(lk.signing.rejected for lk in endpoint.links))
            assert {"unsigned", "bad_signature"} <= kinds, kinds
            assert plain.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3) is None

            good = _client(gcs_port, KEY, 245)
            assert good.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0) is not None
            _arm(good)
            ack = good.recv_match(type="COMMAND_ACK", blocking=True, timeout=5.0)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_signed()
            wait_for(lambda: fake.status().armed, 3.0, "the signed ARM")
            assert good.mav.signing.badsig_count == 0 and good.mav.signing.goodsig_count > 0
        finally:
            for conn in (plain, wrong, good):
                if conn is not None:
                    conn.close()


def test_mavproxy_arms_only_once_it_signs(tmp_path, monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")                        # MAVProxy signs MAVLink 2 only
    with fake_vehicle(signing_key=KEY) as (fake, endpoint, gcs_port, _):
        mp = MavProxy(gcs_port, tmp_path, modules="arm,cmdlong,misc,signing")
        try:
            mp.expect(r"Detected vehicle 1:1", 20.0)
            mp.send("arm throttle")
            time.sleep(2.0)
            assert not fake.status().armed                       # unsigned: dropped, no answer
            assert not any("ACCEPTED" in line for line in mp.seen)
            mp.send(f"signing key {PASS}")
            mp.send("arm throttle")
            mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 10.0)
            wait_for(lambda: fake.status().armed, 3.0, "MAVProxy's signed ARM")
        finally:
            mp.stop()
    assert sum(lk.signing.rejected["unsigned"] for lk in endpoint.links) >= 1


def test_passphrase_key_file_is_mavproxys_key(tmp_path):
    path = tmp_path / "gcs.key"
    r = subprocess.run([sys.executable, "-m", "ground.cli", "signing", "passphrase", "--key-file", str(path)],
                       input=PASS + "\n", capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert load_key(path) == KEY and path.stat().st_mode & 0o077 == 0
    again = subprocess.run([sys.executable, "-m", "ground.cli", "signing", "passphrase", "--key-file", str(path)],
                           input="other\n", capture_output=True, text=True, timeout=30)
    assert again.returncode == 2 and "exists" in again.stderr and load_key(path) == KEY


def test_beyond_loopback_needs_a_key(capsys):
    with pytest.raises(ValueError, match="beyond loopback"):
        GcsListen(host="0.0.0.0")
    listen = GcsListen((14550, 14540), "0.0.0.0", KEY)
    assert [(c.host, c.remote_host, c.signing) for c in listen.links()] == [("0.0.0.0", "127.0.0.1", None)] * 2
    with pytest.raises(ValueError, match="two UDP ports"):
        GcsListen((14550,))
    code = ground_main(["--scenario", "idle", "--radio", "/nonexistent/radio", "--gcs-host", "192.0.2.7",
                        "--unsigned"])
    err = capsys.readouterr().err
    assert code == 2 and "192.0.2.7" in err and "signing" in err and "/nonexistent" not in err, err

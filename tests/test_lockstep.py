"""SITL lockstep clock: schedule, byte-count round trip, failures, both codecs, pacing.

Participants run as real subprocesses using the firmware client (this file's
``__main__`` is that participant program); everything binds 127.0.0.1 or a Unix
socket in tmp_path.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time

import pytest

from params import lockstep_wire as wire
from firmware.hal.clock import (Clock, LockstepClock, LockstepRefused, MonotonicClock,
                                SimulationEnded)
from sitl import lockstep as sl
from sitl import lockstep_codec as sc
from sitl.carrier import Carriage, CarriedEndpoint
from sitl.pacer import RealTimePacer

ONE_S = 1_000_000_000


def echo_counts(seq: int, reads: dict, writes: list) -> dict:
    """What the test participant claims to have written: a function of the tick."""
    return {dev: 7 * sum(reads.values()) + seq + j for j, dev in enumerate(writes)}


def in_counts_for(seq: int, reads) -> dict:
    return {dev: (seq * 31 + 5 * j) % 1000 for j, dev in enumerate(reads)}


# --- the participant program (run as a subprocess) -----------------------------------

def participant_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--rate", type=int, required=True)
    ap.add_argument("--reads", default="")
    ap.add_argument("--writes", default="")
    ap.add_argument("--work-ms", type=float, default=0.0)
    ap.add_argument("--hang-at", type=int, default=-1)
    ap.add_argument("--exit-at", type=int, default=-1)
    ap.add_argument("--log")
    a = ap.parse_args(argv)
    reads = [d for d in a.reads.split(",") if d]
    writes = [d for d in a.writes.split(",") if d]
    try:
        clock: Clock = LockstepClock(a.address, a.name, a.rate, reads, writes, timeout_s=20.0)
    except LockstepRefused as exc:
        print(exc, file=sys.stderr)
        return 3
    log = []
    try:
        while True:
            cycle = clock.next_cycle(1.0 / a.rate)
            received = time.monotonic_ns()
            if cycle.index == a.hang_at:
                time.sleep(3600)
            if cycle.index == a.exit_at:
                os._exit(0)
            if a.work_ms:
                time.sleep(a.work_ms * 1e-3)
            written = echo_counts(cycle.index, dict(cycle.reads), writes)
            log.append({"seq": cycle.index, "t_ns": round(cycle.t * 1e9), "now": clock.now(),
                        "reads": dict(cycle.reads), "recv": received, "done": time.monotonic_ns()})
            clock.end_cycle(written)
    except SimulationEnded as exc:
        if a.log:
            with open(a.log, "w") as f:
                json.dump(log, f)
        print(exc)
        return 0
    finally:
        clock.close()


# --- fixtures -------------------------------------------------------------------------

@pytest.fixture
def server():
    srv = sl.LockstepServer(0, timeout_s=5.0)
    srv.start()
    yield srv
    srv.close()


@pytest.fixture
def spawn():
    procs = []

    def _spawn(address, name, rate, reads=(), writes=(), **opts):
        addr = address if isinstance(address, str) else f"{address[0]}:{address[1]}"
        cmd = [sys.executable, __file__, "--address", addr, "--name", name, "--rate", str(rate),
               "--reads", ",".join(reads), "--writes", ",".join(writes)]
        for key, value in opts.items():
            cmd += [f"--{key.replace('_', '-')}", str(value)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        return proc

    yield _spawn
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def run_until(srv: sl.LockstepServer, end_ns: int, record: list | None = None) -> None:
    """The SITL loop without physics: tick whoever is due, check the echoed counts."""
    t = 0
    while t < end_ns:
        due = srv.due(t)
        counts = {n: in_counts_for(srv.participants[n].next_seq, srv.participants[n].reads) for n in due}
        seqs = {n: srv.participants[n].next_seq for n in due}
        written = srv.tick_all(t, counts)
        assert sorted(written) == due
        for n in due:
            assert written[n] == echo_counts(seqs[n], counts[n], list(srv.participants[n].writes))
        if record is not None:
            record.append((t, due))
        t = srv.next_due_ns()


# --- tests ----------------------------------------------------------------------------

def test_tick_times_are_exact_and_coincide_across_rates():
    assert [sl.tick_time_ns(k, 300) for k in range(3001)] == [round(k * 1e9 / 300) for k in range(3001)]
    fw = {sl.tick_time_ns(k, 300) for k in range(300)}
    gnd = {sl.tick_time_ns(k, 120) for k in range(120)}
    physics = {sl.tick_time_ns(k, 1200) for k in range(1200)}
    assert fw | gnd <= physics                            # every tick lands on a physics step
    assert fw & gnd == {sl.tick_time_ns(k, 60) for k in range(60)}  # they meet at 60 Hz


def test_the_two_codecs_agree_byte_for_byte():
    hello = wire.encode_hello("fw", 300, ["ahrs"], ["esc", "radio"])
    assert hello.hex() == "200001" "4152434c" "0200" "026677" "2c010000" "01" "0461687273" \
                          "02" "03657363" "05726164696f" "00"   # the example in docs/lockstep.md
    kind, body, end = sc.split_frame(bytearray(hello))
    assert (kind, end) == (wire.HELLO, len(hello))
    assert sc.decode_hello(body) == sc.Hello(2, "fw", 300, ("ahrs",), ("esc", "radio"), ())

    done = wire.encode_done(370, 1_233_333_333, [4, 20])
    assert done.hex() == "160011" "72010000" "552c834900000000" "02" "04000000" "14000000"
    kind, body, _ = sc.split_frame(bytearray(done))
    assert kind == wire.DONE and sc.decode_done(body) == (370, 1_233_333_333, (4, 20), b"")

    tick = sc.tick_struct(1)
    assert tick.pack(tick.size - 2, 0x10, 370, 1_233_333_333, 1, 17).hex() == \
        "120010" "72010000" "552c834900000000" "01" "11000000"
    tick = sc.tick_struct(2)
    frames = [tick.pack(tick.size - 2, 0x10, 370, 1_233_333_333, 2, 17, 0), sc.encode_welcome(),
              sc.encode_refuse("nope ✈"), sc.encode_shutdown("end")]
    stream = b"".join(frames)
    decoded, at = [], 0
    while at < len(stream):
        frame, at = wire.decode_frame(stream, at)
        decoded.append(frame)
    assert decoded == [wire.TickFrame(370, 1_233_333_333, (17, 0)), wire.WelcomeFrame(2),
                       wire.RefuseFrame(2, "nope ✈"), wire.ShutdownFrame("end")]
    for cut in range(len(frames[0])):                      # a partial frame is not a frame
        assert wire.decode_frame(frames[0][:cut]) == (None, 0)
    with pytest.raises(wire.WireError):
        wire.decode_frame(frames[0][:2] + b"\x77" + frames[0][3:])  # unknown type
    with pytest.raises(wire.WireError):
        wire.encode_hello("fw", 300, ["ahrs", "ahrs"], [])


def test_the_two_codecs_agree_on_carried_bytes_byte_for_byte():
    """The carried-devices examples of docs/lockstep.md: ``fw`` reads ``ahrs``, writes ``esc``, both carried."""
    hello = wire.encode_hello("fw", 300, ["ahrs"], ["esc"], carried=["ahrs", "esc"])
    assert hello.hex() == "230001" "4152434c" "0200" "026677" "2c010000" "01" "0461687273" \
                          "01" "03657363" "02" "0461687273" "03657363"
    kind, body, _ = sc.split_frame(bytearray(hello))
    assert sc.decode_hello(body) == sc.Hello(2, "fw", 300, ("ahrs",), ("esc",), ("ahrs", "esc"))
    with pytest.raises(wire.WireError):
        wire.encode_hello("fw", 300, ["ahrs"], [], carried=["esc"])    # carried, but neither read nor written

    ahrs, esc = CarriedEndpoint("ahrs"), CarriedEndpoint("esc")
    carriage = Carriage({"ahrs": ahrs, "esc": esc}, ("ahrs",), ("esc",))
    assert ahrs.write(b"abc") == 3
    data = carriage.tick_data({"ahrs": 3})
    tick = sc.tick_struct(1)
    frame = tick.pack(tick.size - 2 + len(data), 0x10, 370, 1_233_333_333, 1, 3) + data
    assert frame.hex() == "150010" "72010000" "552c834900000000" "01" "03000000" "616263"
    assert wire.decode_frame(frame) == (wire.TickFrame(370, 1_233_333_333, (3,), b"abc"), len(frame))
    with pytest.raises(ValueError):
        carriage.tick_data({"ahrs": 1})                                 # a count that is not its bytes

    done = wire.encode_done(370, 1_233_333_333, [2], b"\x84\x00")
    assert done.hex() == "140011" "72010000" "552c834900000000" "01" "02000000" "8400"
    kind, body, _ = sc.split_frame(bytearray(done))
    seq, t_ns, counts, carried = sc.decode_done(body)
    assert (seq, t_ns, counts, carried) == (370, 1_233_333_333, (2,), b"\x84\x00")
    carriage.done_data(counts, carried)
    assert esc.read_exact(2) == b"\x84\x00"
    with pytest.raises(ValueError):
        carriage.done_data((3,), carried)                               # fewer bytes than counted


def test_one_participant_gets_exactly_300_ticks_in_one_second(server, spawn, tmp_path):
    log = tmp_path / "fw.json"
    proc = spawn(server.address, "firmware", 300, ["ahrs", "radio"], ["esc"], log=log)
    server.wait_for_participants(["firmware"])
    assert server.participants["firmware"].reads == ("ahrs", "radio")
    record = []
    run_until(server, ONE_S, record)
    server.close("test over")
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "SITL ended the simulation: test over" in out       # SHUTDOWN -> clean exit

    expected = [round(k * 1e9 / 300) for k in range(300)]
    assert [t for t, _ in record] == expected
    ticks = json.loads(log.read_text())
    assert [e["seq"] for e in ticks] == list(range(300))
    assert [e["t_ns"] for e in ticks] == expected
    assert all(e["now"] == e["t_ns"] * 1e-9 for e in ticks)
    assert [e["reads"] for e in ticks] == [in_counts_for(k, ["ahrs", "radio"]) for k in range(300)]


def test_300hz_and_120hz_interleave_under_the_barrier(server, spawn, tmp_path):
    logs = {"firmware": tmp_path / "fw.json", "ground": tmp_path / "gnd.json"}
    procs = [spawn(server.address, "firmware", 300, ["ahrs"], ["esc"], work_ms=1, log=logs["firmware"]),
             spawn(server.address, "ground", 120, ["mocap"], ["radio"], work_ms=2, log=logs["ground"])]
    server.wait_for_participants(["firmware", "ground"])
    record = []
    run_until(server, ONE_S, record)
    server.close()
    for proc in procs:
        assert proc.wait(timeout=10) == 0

    fw_times = [sl.tick_time_ns(k, 300) for k in range(300)]
    gnd_times = [sl.tick_time_ns(k, 120) for k in range(120)]
    assert [t for t, _ in record] == sorted(set(fw_times) | set(gnd_times))
    for t, due in record:   # a tick due to both at the same instant goes to both
        assert due == [n for n, times in (("firmware", fw_times), ("ground", gnd_times)) if t in times]
    both = [t for t, due in record if len(due) == 2]
    assert both == [sl.tick_time_ns(k, 60) for k in range(60)]

    events = {n: json.loads(p.read_text()) for n, p in logs.items()}
    assert [e["t_ns"] for e in events["firmware"]] == fw_times
    assert [e["t_ns"] for e in events["ground"]] == gnd_times
    # Barrier: no participant receives a tick at t before every tick before t is DONE.
    every = sorted((e["t_ns"], e["recv"], e["done"]) for n in events for e in events[n])
    latest_done = 0
    for t in sorted({e[0] for e in every}):
        at_t = [e for e in every if e[0] == t]
        assert min(e[1] for e in at_t) >= latest_done, f"tick at {t} ns sent before earlier DONEs"
        latest_done = max(latest_done, *(e[2] for e in at_t))
    # Parallel: at shared instants both TICKs are out before either cycle (1-2 ms) ends.
    by_t = {}
    for n in events:
        for e in events[n]:
            by_t.setdefault(e["t_ns"], []).append(e)
    overlapped = sum(max(e["recv"] for e in by_t[t]) < min(e["done"] for e in by_t[t]) for t in both)
    assert overlapped >= 0.9 * len(both)


def test_ticks_begun_and_collected_later_are_the_ticks_of_tick_all(server, spawn, tmp_path):
    """begin_ticks moves the schedule on at once; collect, later and in either order, gives each
    participant's echo of its own tick; the participants see the TICKs tick_all would send."""
    logs = {"firmware": tmp_path / "fw.json", "ground": tmp_path / "gnd.json"}
    procs = [spawn(server.address, "firmware", 300, ["ahrs"], ["esc", "radio"], log=logs["firmware"]),
             spawn(server.address, "ground", 120, ["mocap"], ["radio"], work_ms=2, log=logs["ground"])]
    server.wait_for_participants(["firmware", "ground"])
    t, record = 0, []
    while t < ONE_S // 10:
        if server.awaiting() == ["ground"] and "ground" in server.due(t):
            server.collect(["ground"])       # a participant is collected before its next TICK
        due = server.due(t)
        counts = {n: in_counts_for(server.participants[n].next_seq, server.participants[n].reads) for n in due}
        seqs = {n: server.participants[n].next_seq for n in due}
        assert server.begin_ticks(t, counts) == due
        assert server.awaiting() == sorted(set(due) | set(server.awaiting()))
        assert all(server.participants[n].next_seq == seqs[n] + 1 for n in due)
        if "firmware" in due:     # the firmware at once, the ground (2 ms of work) at its next tick
            written = server.collect(["firmware"])
            assert written == {"firmware": echo_counts(seqs["firmware"], counts["firmware"], ["esc", "radio"])}
        record += [(n, seqs[n], t) for n in due]
        t = server.next_due_ns()
    assert server.awaiting() in ([], ["ground"])
    server.collect()
    assert server.awaiting() == []
    server.close()
    for proc in procs:
        assert proc.wait(timeout=10) == 0
    events = {n: json.loads(p.read_text()) for n, p in logs.items()}
    for name in logs:
        assert [(e["seq"], e["t_ns"]) for e in events[name]] == [(k, t) for n, k, t in record if n == name]


def test_a_tick_before_the_last_done_is_collected_is_refused(server, spawn):
    spawn(server.address, "firmware", 300, ["ahrs"], ["esc"])
    server.wait_for_participants(["firmware"])
    assert server.begin_ticks(0) == ["firmware"]
    with pytest.raises(sl.LockstepError, match="DONE for seq 0 was not collected before its TICK seq 1"):
        server.begin_ticks(server.next_due_ns())
    assert server.collect(["firmware"]) == {"firmware": echo_counts(0, {"ahrs": 0}, ["esc"])}
    with pytest.raises(sl.LockstepError, match="has no TICK to answer"):
        server.collect(["firmware"])


def test_a_hung_participant_collected_late_is_named_at_its_tick(spawn):
    """The timeout runs from the TICK, and the loss names the tick the DONE answers."""
    with sl.LockstepServer(0, timeout_s=0.5) as srv:
        spawn(srv.address, "firmware", 300, ["ahrs"], ["esc"], hang_at=3)
        srv.wait_for_participants(["firmware"])
        for _ in range(3):
            srv.tick_all(srv.next_due_ns())
        srv.begin_ticks(srv.next_due_ns())
        time.sleep(0.6)                  # the world works on past the timeout
        start = time.monotonic()
        with pytest.raises(sl.ParticipantLost) as info:
            srv.collect()
        assert time.monotonic() - start < 0.2
    assert (info.value.name, info.value.seq, info.value.t_ns) == ("firmware", 3, 10_000_000)


def test_a_hung_participant_is_reported_by_name_within_the_timeout(spawn):
    with sl.LockstepServer(0, timeout_s=0.5) as srv:
        spawn(srv.address, "firmware", 300, ["ahrs"], ["esc"], hang_at=10)
        srv.wait_for_participants(["firmware"])
        start = None
        with pytest.raises(sl.ParticipantLost) as info:
            t = 0
            while True:
                start = time.monotonic()
                srv.tick_all(t)
                t = srv.next_due_ns()
        waited = time.monotonic() - start
    assert (info.value.name, info.value.seq, info.value.t_ns) == ("firmware", 10, 33_333_333)
    assert str(info.value) == ("participant 'firmware' stopped answering at sim t=0.0333 s "
                               "(no DONE for seq 10 within 0.5 s)")
    assert 0.5 <= waited < 1.0


def test_an_exiting_participant_is_reported_at_once(server, spawn):
    spawn(server.address, "ground", 120, [], ["radio"], exit_at=5)
    server.wait_for_participants(["ground"])
    start = time.monotonic()
    with pytest.raises(sl.ParticipantLost, match=r"participant 'ground' disconnected at sim t=0\.0417 s") as info:
        run_until(server, ONE_S)
    assert info.value.seq == 5
    assert time.monotonic() - start < 2.0  # the 5 s timeout is not what caught it


@pytest.mark.parametrize("how", ["exit_at", "hang_at"])
def test_an_expendable_participant_is_dropped_and_time_goes_on_with_the_others(spawn, how):
    """A fault injection's kill or hang (sitl/fault_injection.py): the lost participant is forgotten, the
    others keep their exact schedule."""
    with sl.LockstepServer(0, timeout_s=0.5) as srv:
        srv.expendable = {"firmware"}
        spawn(srv.address, "firmware", 300, ["ahrs"], ["esc"], **{how: 10})
        spawn(srv.address, "ground", 120, ["radio"], ["radio"])
        srv.wait_for_participants(["firmware", "ground"])
        answered, t = [], 0
        while t < ONE_S:
            answered += [(t, name) for name in srv.tick_all(t)]
            t = srv.next_due_ns()
    assert sorted(srv.dropped) == ["firmware"] and "at sim t=0.0333 s" in srv.dropped["firmware"]
    assert [t for t, n in answered if n == "ground"] == [sl.tick_time_ns(k, 120) for k in range(120)]  # on time
    assert [t for t, n in answered if n == "firmware"] == [sl.tick_time_ns(k, 300) for k in range(10)]


def test_a_version_mismatch_is_refused_with_both_versions(server):
    with socket.create_connection(server.address, timeout=5) as raw:
        raw.sendall(wire.encode_hello("firmware", 300, [], [], version=wire.PROTOCOL_VERSION + 1))
        with pytest.raises(sl.ParticipantRefused,
                           match=r"'firmware': it speaks lockstep protocol v3, this SITL speaks v2"):
            server.wait_for_participants(["firmware"], timeout_s=5)
        frame, _ = wire.decode_frame(raw.recv(4096))
    assert frame == wire.RefuseFrame(2, "it speaks lockstep protocol v3, this SITL speaks v2")


def test_the_client_reports_a_refusal_and_exits(server, spawn):
    proc = spawn(server.address, "firmwre", 300)
    with pytest.raises(sl.ParticipantRefused, match="'firmwre': not an expected participant"):
        server.wait_for_participants(["firmware"], timeout_s=10)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 3
    assert "refused participant 'firmwre': not an expected participant" in err


def test_unix_socket_and_stepping_past_a_tick(tmp_path):
    path = str(tmp_path / "lockstep.sock")
    srv = sl.LockstepServer(path, timeout_s=5.0)
    srv.start()
    seen = []

    def participant():
        with LockstepClock(path, "ground", 120, reads=["mocap"]) as clock:
            try:
                while True:
                    seen.append(clock.wait_tick())
                    clock.done()
            except SimulationEnded:
                pass

    thread = threading.Thread(target=participant)
    thread.start()
    try:
        srv.wait_for_participants(["ground"])
        assert srv.tick_all(0, {"ground": {"mocap": 36}}) == {"ground": {}}
        assert srv.next_due_ns() == 8_333_333
        assert srv.tick_all(4_000_000) == {}                      # nobody due: nothing sent
        with pytest.raises(sl.LockstepError, match="not due"):
            srv.tick_all(4_000_000, {"ground": {"mocap": 1}})
        with pytest.raises(sl.LockstepError, match="does not read"):
            srv.tick("ground", 8_333_333, {"camera": 1})
        with pytest.raises(sl.LockstepError, match="past participant 'ground'"):
            srv.tick_all(9_000_000)
        assert srv.tick("ground", 8_333_333, {"mocap": 36}) == {}
    finally:
        srv.close()
        thread.join(timeout=10)
    assert [(k.seq, k.t_ns, dict(k.reads)) for k in seen] == [(0, 0, {"mocap": 36}),
                                                              (1, 8_333_333, {"mocap": 36})]
    assert not os.path.exists(path)


def test_monotonic_clock_keeps_absolute_deadlines():
    clock = MonotonicClock()
    period = 0.01
    first = clock.next_cycle(period)
    cycles = [clock.next_cycle(period) for _ in range(20)]
    # No drift: cycle k starts at t0 + k*period however late the previous one woke.
    assert all(c.t == first.t + c.index * period for c in cycles)
    assert [c.index for c in cycles] == list(range(1, 21))
    assert all(c.late >= 0.0 for c in cycles)                  # never starts early
    assert statistics.median(c.late for c in cycles) < period  # wakes within its own period
    time.sleep(3.5 * period)                                   # a stalled cycle
    late = clock.next_cycle(period)
    assert late.skipped >= 2 and late.t == first.t + late.index * period
    with pytest.raises(ValueError):
        clock.next_cycle(0.0)


def test_pacer_holds_the_real_time_factor():
    """On a wall clock the test controls: the pacer sleeps exactly until the wall has caught up with
    the sim at the factor, measures that factor, sleeps not at all at factor 0, and re-anchors a sim
    that fell behind instead of sprinting (each step also costs 0.2 ms of work)."""
    from tests.fakes.clock import FakeWallClock    # (this file also runs as the participant script)
    step = 1_000_000  # 1 ms of sim per step
    for factor, sim_s in ((1.0, 0.3), (4.0, 0.4)):
        wall = FakeWallClock()
        pacer = RealTimePacer(factor, window_s=0.1, monotonic_ns=wall.monotonic_ns, sleep=wall.sleep)
        start = wall.t_ns
        for k in range(round(sim_s * 1e3) + 1):
            pacer.pace(k * step)
            wall.advance(0.2e-3 / factor)                     # the step's own work
        assert wall.t_ns - start == round(sim_s / factor * 1e9) + round(0.2e-3 / factor * 1e9)
        assert pacer.achieved == pytest.approx(factor, rel=1e-9) and pacer.overall == pytest.approx(factor, rel=1e-9)
        assert pacer.slips == 0 and all(s == pytest.approx(0.8e-3 / factor) for s in wall.sleeps)

    wall = FakeWallClock()
    fast = RealTimePacer(0.0, monotonic_ns=wall.monotonic_ns, sleep=wall.sleep)
    for k in range(1000):
        fast.pace(k * step)
        wall.advance(10e-6)
    assert wall.sleeps == [] and fast.achieved == pytest.approx(100.0, rel=1e-9)

    wall = FakeWallClock()
    stalled = RealTimePacer(1.0, max_lag_s=0.05, monotonic_ns=wall.monotonic_ns, sleep=wall.sleep)
    stalled.pace(0)
    wall.advance(0.2)                     # the sim falls 0.2 s behind: re-anchor, do not sprint
    stalled.pace(step)
    assert stalled.slips == 1 and wall.sleeps == []
    stalled.pace(101 * step)              # 100 ms of sim after the new anchor: 100 ms of wall
    assert wall.sleeps == [pytest.approx(0.1)]
    wall.advance(0.04)
    stalled.pace(102 * step)              # 39 ms behind, within max_lag: no second slip, no sleep
    assert stalled.slips == 1 and len(wall.sleeps) == 1

if __name__ == "__main__":
    sys.exit(participant_main(sys.argv[1:]))

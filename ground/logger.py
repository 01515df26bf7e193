"""The run's logger: every ground-bus topic of one vehicle into ULog files (PX4's format).

    python -m ground.logger --vehicle hquad --bus tcp/127.0.0.1:7447 --out run/log.ulg \\
        [--timing-out run/timing.ulg] [--scenario circle] [--seed 1]

A Zenoh client of the hub subscribes to ``arcflight/<vehicle>/**`` and decodes the
layouts of docs/bus.md and ground/topics.py into ULog topics (every field SI, arrays
as ``double[n]``, the timestamp the payload's own time in microseconds of sim time):

=================  ===================  =======================================================================
bus topic          ULog topic           note
=================  ===================  =======================================================================
mocap/pose         mocap_pose           t = capture time; ``reserved`` dropped
sim/truth          vehicle_truth        n_arm, n_rotor from the vehicle file
ground/setpoint    ground_setpoint      t = the mocap capture it answers
ground/estimate    ground_estimate
ground/timing      ground_timing        ``mocap_age_ms`` -> ``mocap_age_s``; timing file: ground_cycle
                                        (``cycle_us`` -> ``cycle_s``)
telemetry          firmware_telemetry   ``servo_us`` -> ``servo_pulse_s``; timing file: firmware_cycle
                                        (``cycle_p50_us`` -> ``cycle_p50_s`` ..., ``overruns``)
ground/work        ground_work          chapter 5's mode, per cycle of a work scenario (tip in {t}, F_d, z_d, ...)
board/wrench       board_wrench         the board's F/T sensor (params/wrench_wire.py); t = the sample instant
ground/events      ULog logging text    level info; t = the text's leading "<seconds> " (else the newest t seen)
sim/clock          (not logged)         a real-time world's pacing anchor on the wall clock (params/clock_wire.py)
=================  ===================  =======================================================================

Two files: the log holds what follows from the seed (same seed, same bytes); the
loop cycle times and overruns, measured on the wall clock, go to the timing file
(``timing.ulg`` beside the log unless ``--timing-out``), same timestamps.

Determinism: Zenoh may deliver different topics interleaved differently from run to
run, so samples wait in a reorder buffer keyed by (timestamp, topic index, arrival
index within the topic) and are written only once they are older than the newest
timestamp seen minus ``hold_s`` (0.5 s of log time), the rest on exit.  The same
payloads therefore give the same bytes.  A sample older than one already written
(it arrived more than the hold window late) is written at once and counted ``late``.

Readiness: once subscribed it declares the liveliness token ``arcflight/<vehicle>/recorder/logger``
(``--ready-name``); the world started with ``--recorders logger`` publishes nothing before it sees
it (Zenoh drops a sample nobody subscribes to yet: a log's first second went missing under load).

Unknown keys and undecodable payloads are counted, never fatal.  On exit (SIGTERM,
SIGINT) the buffer is written, then one ``logger_stats`` sample with the counts and
an info ``logger_unknown_keys``; a killed logger leaves a readable file up to the
writer's last timed flush (every 1 s of log time).
"""
from __future__ import annotations

import argparse
import heapq
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Callable

import zenoh

from params import ParamError, bus, load_vehicle
from params.wrench_wire import decode_wrench

from . import topics
from .ulog import MAX_MSG_SIZE, ULogWriter

HOLD_S = 0.5
TIMING_FILE = "timing.ulg"
EVENTS = topics.EVENTS
INBOX_SAMPLES = 1 << 16     # Zenoh-side queue; when full it holds the hub back (nothing is dropped here)
IDLE_S = 0.002              # poll period while the queue is empty
UNKNOWN_KEYS_KEPT = 20        # names of unknown keys kept for the info message

_ULOG_TYPE = {"d": "double", "q": "int64_t", "I": "uint32_t", "H": "uint16_t", "B": "uint8_t"}
_NOT_LOGGED = {"t_ns", "reserved"}                  # t_ns is the ULog timestamp
_SI_SUFFIX = (("_us", 1e-6), ("_ms", 1e-3))         # -> "_s"
_RENAME = {"servo_us": "servo_pulse_s"}             # a pulse width, not a time stamp
#: measured on a wall clock (loop cycle times, overruns): written to the timing file, not the log
WALL_CLOCK = frozenset({"cycle_us", "cycle_p50_us", "cycle_p99_us", "cycle_max_us", "overruns"})
_EVENT_TIME = re.compile(r"\s*([0-9]+(?:\.[0-9]*)?)\s")
_LOG_TEXT_MAX = MAX_MSG_SIZE - 9                    # level byte + uint64 timestamp


@dataclass(frozen=True)
class Column:
    """One ULog field of a topic: taken from the decoded dict's ``source``, times ``scale``."""
    decl: str
    name: str
    source: str
    scale: float = 1.0


def _values(d: dict, columns: tuple[Column, ...]) -> tuple:
    return tuple(d[c.source] * c.scale if c.scale != 1.0 else d[c.source] for c in columns)


@dataclass(frozen=True)
class LoggedTopic:
    """A bus topic, its ULog name and columns, and its payload decoder (bytes -> dict with t_ns).

    ``timing_columns`` are the wall-clock fields (:data:`WALL_CLOCK`), logged as topic
    ``timing_name`` in the timing file.
    """
    bus_topic: str
    ulog_name: str
    columns: tuple[Column, ...]
    decode: Callable[[bytes], dict]
    timing_name: str | None = None
    timing_columns: tuple[Column, ...] = ()

    @property
    def fields(self) -> list[tuple[str, str]]:
        return [(c.decl, c.name) for c in self.columns]

    @property
    def timing_fields(self) -> list[tuple[str, str]]:
        return [(c.decl, c.name) for c in self.timing_columns]

    def row(self, payload: bytes) -> tuple[int, tuple, tuple]:
        """(t_ns, log values, timing values), one per column; ValueError for a payload its decoder rejects."""
        d = self.decode(payload)
        return d["t_ns"], _values(d, self.columns), _values(d, self.timing_columns)


def _layout_columns(layout: topics.Layout) -> list[Column]:
    """The ULog columns of a ground layout: same names and order, times in seconds (SI)."""
    cols = []
    for f in layout.fields:
        if f.name in _NOT_LOGGED:
            continue
        name, scale = f.name, 1.0
        if f.kind == "d":
            for suffix, factor in _SI_SUFFIX:
                if name.endswith(suffix):
                    name, scale = name[:-len(suffix)] + "_s", factor
        name = _RENAME.get(f.name, name)
        base = _ULOG_TYPE[f.kind]
        cols.append(Column(f"{base}[{f.count}]" if f.count > 1 else base, name, f.name, scale))
    return cols


def _from_layout(layout: topics.Layout, ulog_name: str, timing_name: str | None = None) -> LoggedTopic:
    cols = _layout_columns(layout)
    timing = tuple(c for c in cols if c.source in WALL_CLOCK)
    if bool(timing) != (timing_name is not None):
        raise ValueError(f"{layout.topic}: wall-clock fields {[c.source for c in timing]} need a timing topic name")
    return LoggedTopic(layout.topic, ulog_name, tuple(c for c in cols if c.source not in WALL_CLOCK),
                       layout.unpack, timing_name, timing)


def _truth_decoder(n_arm: int, n_rotor: int) -> Callable[[bytes], dict]:
    def decode(payload: bytes) -> dict:
        d = topics.decode_truth(payload)
        if len(d["arm_angles"]) != n_arm or len(d["thrusts"]) != n_rotor:
            raise ValueError(f"sim/truth with {len(d['arm_angles'])} arms and {len(d['thrusts'])} rotors; "
                             f"this log has {n_arm} and {n_rotor}")
        return d
    return decode


def _wrench(payload: bytes) -> dict:
    s = decode_wrench(payload)
    return {"t_ns": s.t_sample_ns, "seq": s.seq, "flags": s.flags, "force": s.force, "torque": s.torque}


WRENCH_COLUMNS = (Column("uint32_t", "seq", "seq"), Column("uint8_t", "flags", "flags"),
                  Column("double[3]", "force", "force"), Column("double[3]", "torque", "torque"))


def logged_topics(n_arm: int, n_rotor: int, vector_thrust: bool = False) -> tuple[LoggedTopic, ...]:
    """The decoded topics in their fixed order (the order is the tie-break of equal timestamps); a
    vector-thrust vehicle's log has its onboard ARC's estimates (vt/estimate -> vt_estimate) last."""
    truth = (Column("uint32_t", "seq", "seq"), Column("double[3]", "position", "position"),
             Column("double[4]", "quat", "quat"), Column("double[3]", "velocity", "velocity"),
             Column("double[3]", "body_rates", "body_rates"),
             Column("double", "manipulator_angle", "manipulator_angle"),
             Column(f"double[{n_arm}]", "arm_angles", "arm_angles"),
             Column(f"double[{n_rotor}]", "thrusts", "thrusts"))
    return (
        _from_layout(topics.MOCAP_POSE, "mocap_pose"),
        LoggedTopic(bus.SIM_TRUTH, "vehicle_truth", truth, _truth_decoder(n_arm, n_rotor)),
        _from_layout(topics.SETPOINT, "ground_setpoint"),
        _from_layout(topics.ESTIMATE, "ground_estimate"),
        _from_layout(topics.TIMING, "ground_timing", "ground_cycle"),
        _from_layout(topics.TELEMETRY, "firmware_telemetry", "firmware_cycle"),
        _from_layout(topics.WORK, "ground_work"),
        LoggedTopic(bus.BOARD_WRENCH, "board_wrench", WRENCH_COLUMNS, _wrench),
    ) + ((_from_layout(topics.VT_ESTIMATE, "vt_estimate"),) if vector_thrust else ())


def stats_fields(logged: tuple[LoggedTopic, ...]) -> list[str]:
    """Fields of ``logger_stats``: n_<topic> written and bad_<topic> undecodable, per topic
    (events included), then unknown_keys and late."""
    names = [t.ulog_name for t in logged] + ["events"]
    return [f"n_{n}" for n in names] + [f"bad_{n}" for n in names] + ["unknown_keys", "late"]


class RunLogger:
    """Decodes bus samples, reorders them by log time and writes the two ULog files (no Zenoh here).

    ``path`` gets everything that is a function of the run's seed; ``timing_path`` the
    wall-clock fields (:data:`WALL_CLOCK`) as ``ground_cycle`` and ``firmware_cycle``, in the
    same order and with the same timestamps.  Feed it with :meth:`receive` (key expression,
    payload); :meth:`close` writes what is still held, the ``logger_stats`` sample (in the
    log) and closes both files.
    """

    def __init__(self, path: str | PathLike, timing_path: str | PathLike, vehicle: str, n_arm: int,
                 n_rotor: int, *, scenario: str = "", seed: int = 0, hold_s: float = HOLD_S,
                 vector_thrust: bool = False):
        self.prefix = f"arcflight/{vehicle}/"
        self.logged = logged_topics(n_arm, n_rotor, vector_thrust)
        self.hold_us = round(hold_s * 1e6)
        self._index = {t.bus_topic: i for i, t in enumerate(self.logged)}
        self._events = len(self.logged)
        self.writer = ULogWriter(path)
        self.timing_writer = ULogWriter(timing_path)
        self._ulog = [self.writer.define(t.ulog_name, t.fields) for t in self.logged]
        self._timing = [self.timing_writer.define(t.timing_name, t.timing_fields) if t.timing_name else None
                        for t in self.logged]
        self._stats_names = stats_fields(self.logged)
        self._stats_topic = self.writer.define("logger_stats", [("uint32_t", n) for n in self._stats_names])
        for w, contents in ((self.writer, "run log"), (self.timing_writer, "wall-clock loop timing")):
            for key, value in (("sys_name", "arcflight"), ("vehicle", vehicle), ("scenario", scenario),
                               ("contents", contents)):
                w.add_info(key, value)
            w.add_info("seed", int(seed))
            w.add_info("logger_hold_s", float(hold_s))
            w.flush()                            # readable (if empty) files from the start
        n = self._events + 1
        self.written = [0] * n
        self.bad = [0] * n
        self.unknown_keys = 0
        self.unknown_names: set[str] = set()
        self.late = 0
        self._arrivals = [0] * n
        self._heap: list[tuple] = []
        self._newest_us = 0
        self._last_key: tuple | None = None
        self._closed = False

    # ------------------------------------------------------------------ input
    def receive(self, key: str, payload: bytes) -> None:
        """One bus sample; never raises for a bad key or payload (they are counted)."""
        topic = key[len(self.prefix):] if key.startswith(self.prefix) else None
        if topic == EVENTS:
            self._receive_event(payload)
            return
        if topic == bus.SIM_CLOCK:      # a real-time world's pacing anchor: wall clock, not the run's record
            return
        index = self._index.get(topic)
        if index is None:
            self.unknown_keys += 1
            if len(self.unknown_names) < UNKNOWN_KEYS_KEPT:
                self.unknown_names.add(key)
            return
        try:
            t_ns, row, timing = self.logged[index].row(payload)
            if t_ns < 0:
                raise ValueError("negative time")
        except (ValueError, TypeError):
            self.bad[index] += 1
            return
        self._push(t_ns // 1000, index, (row, timing))

    def _receive_event(self, payload: bytes) -> None:
        try:
            text = bytes(payload).decode("utf-8")
        except UnicodeDecodeError:
            text = None
        if text is None or len(text.encode()) > _LOG_TEXT_MAX:
            self.bad[self._events] += 1
            return
        m = _EVENT_TIME.match(text)
        t_us = round(float(m.group(1)) * 1e6) if m else self._newest_us
        self._push(t_us, self._events, text)

    # ------------------------------------------------------------------ reorder buffer
    def _push(self, t_us: int, index: int, item) -> None:
        seq = self._arrivals[index]
        self._arrivals[index] += 1
        entry = (t_us, index, seq, item)
        if self._last_key is not None and entry[:3] < self._last_key:
            self.late += 1
            self._write(entry, advance=False)
            return
        heapq.heappush(self._heap, entry)
        if t_us > self._newest_us:
            self._newest_us = t_us
        horizon = self._newest_us - self.hold_us
        heap = self._heap
        while heap and heap[0][0] < horizon:
            self._write(heapq.heappop(heap))

    def _write(self, entry: tuple, advance: bool = True) -> None:
        t_us, index, _, item = entry
        if index == self._events:
            self.writer.log("info", item, t_us)
        else:
            self._ulog[index].write_tuple(t_us, item[0])
            if self._timing[index] is not None:
                self._timing[index].write_tuple(t_us, item[1])
        self.written[index] += 1
        if advance:
            self._last_key = entry[:3]

    # ------------------------------------------------------------------ output
    def stats(self) -> dict[str, int]:
        values = self.written + self.bad + [self.unknown_keys, self.late]
        return dict(zip(self._stats_names, values))

    def close(self) -> None:
        """Write everything still held, then ``logger_stats``; close the files."""
        if self._closed:
            return
        while self._heap:
            self._write(heapq.heappop(self._heap))
        t_end = max(self._newest_us, self._last_key[0] if self._last_key else 0)
        self._stats_topic.write_tuple(t_end, tuple(min(v, 2**32 - 1) for v in self.stats().values()))
        self.writer.add_info("logger_unknown_keys", " ".join(sorted(self.unknown_names)))
        self.writer.close()
        self.timing_writer.close()
        self._closed = True


def truth_shape(vehicle) -> tuple[int, int]:
    """(n_arm, n_rotor) of the vehicle's sim/truth: its rotors, two on each tilting arm (H configuration);
    a vector-thrust vehicle's 2n tilt angles (alpha_i, beta_i) and n rotors."""
    n_rotor = len(vehicle.rotors.spin_dirs)
    if is_vector_thrust(vehicle):
        return 2 * n_rotor, n_rotor
    return n_rotor // 2, n_rotor


def is_vector_thrust(vehicle) -> bool:
    return vehicle.get("family") == "vector_thrust"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ground.logger", description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle", default="hquad", help="vehicle file name (its name is the key chunk)")
    ap.add_argument("--bus", default=bus.DEFAULT_ENDPOINT, help="the hub's Zenoh endpoint")
    ap.add_argument("--out", required=True, type=Path, help="the run's ULog file")
    ap.add_argument("--timing-out", type=Path,
                    help="ULog file of the wall-clock loop timing (default: timing.ulg beside --out)")
    ap.add_argument("--scenario", default="")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hold", type=float, default=HOLD_S, help="reorder window, s of log time")
    ap.add_argument("--ready-name", default="logger",
                    help="its liveliness token arcflight/<vehicle>/recorder/<name>, declared once it listens")
    args = ap.parse_args(argv)
    timing_out = args.timing_out or args.out.with_name(TIMING_FILE)
    if args.hold < 0 or timing_out.resolve() == args.out.resolve():
        print("logger: error: --hold must be >= 0 and the timing file must not be the log", file=sys.stderr)
        return 2
    try:
        vehicle = load_vehicle(args.vehicle)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        session = bus.open_session(connect=[args.bus])
    except (ParamError, bus.BusError, OSError) as exc:
        print(f"logger: error: {exc}", file=sys.stderr)
        return 2

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        log = RunLogger(args.out, timing_out, vehicle.name, *truth_shape(vehicle), scenario=args.scenario,
                        seed=args.seed, hold_s=args.hold, vector_thrust=is_vector_thrust(vehicle))
    except OSError as exc:
        session.close()
        print(f"logger: error: {exc}", file=sys.stderr)
        return 2
    key = f"{log.prefix}**"
    # A channel, not a Python callback: Zenoh's threads queue samples without the GIL, and
    # only this thread runs Python (a callback thread could stall the main loop and signals).
    sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(INBOX_SAMPLES))
    # after the subscriber, on the same link: the world publishes nothing before it sees this token
    ready = session.liveliness().declare_token(bus.key_expr(vehicle.name, f"{bus.RECORDER_READY}/{args.ready_name}"))
    print(f"logger: subscribed to {key}, writing {args.out} and {timing_out}", flush=True)
    try:
        while not stop.is_set():
            sample = sub.try_recv()
            if sample is None:
                time.sleep(IDLE_S)
                continue
            log.receive(str(sample.key_expr), bytes(sample.payload))
    finally:
        while (sample := sub.try_recv()) is not None:
            log.receive(str(sample.key_expr), bytes(sample.payload))
        ready.undeclare()
        sub.undeclare()
        log.close()
        session.close()
        counts = " ".join(f"{k}={v}" for k, v in log.stats().items() if v)
        print(f"logger: closed {args.out}: {counts or 'nothing received'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Start a SITL run: the world, the firmware, the ground loop and the logger, each its own process.

    python -m ground.launcher --scenario circle [--seed 1] [--duration S] [--out DIR] [--gui] [--realtime F]
        [--signing-key FILE] [--vehicle hquad]      # e.g. --vehicle vt3 --scenario spiral (seed 2.5)

The three programs only meet through their devices (ptys), the lockstep
socket and the ground bus, exactly as on the bench.  The radio between the
firmware and the ground is MAVLink 2 signed with a key made for the run
(``<run>/signing.key``, mode 0600) unless one is given (``--signing-key``, or
``$ARCFLIGHT_SIGNING_KEY``); each program's signing state stays in the run folder.  When the world's run
ends it shuts the participants down; the launcher then stops the logger,
scores the run from its log (:mod:`ground.summary`), draws the figures and
prints the summary.  Every process is stopped and every port closed on exit,
whatever happened: SIGTERM (systemd, CI, ``kill``) is handled as Ctrl-C, and each
child is also asked by the kernel to stop if the launcher itself dies (Linux's
PR_SET_PDEATHSIG).  A reused ``--out`` folder is cleared of the files a run writes
and reads (:data:`RUN_OUTPUTS`) before anything starts; a second ``--scenario idle``
world on the GCS ports of one that runs is refused (:func:`claim_gcs_ports`, exit 2).
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from params.faults import add_fault_options, check_faults, check_radio_loss, write_radio_loss_links
from params.loopback import free_tcp_port
from params.signing_key import SigningKeyError, create_key, load_key

from .experiments import scenario_vehicle
from .scenarios import SCENARIOS, build, ground_program, is_rig_scenario

PY = sys.executable
SIGNING_KEY_ENV = "ARCFLIGHT_SIGNING_KEY"
EXIT_RUN_FAILED = 4     # the run did not fly its scenario (unscored): summary.json's failure says why


#: what a run writes into its folder and the launcher or the scorer reads back: cleared before a run
RUN_OUTPUTS = ("sitl-devices.json", "sitl.json", "summary.json", "log.ulg", "timing.ulg", "firmware-params.json",
               "pids.json", "vision.json")
EXIT_USAGE = 2


class InstanceError(RuntimeError):
    """Another arcflight world already uses these GCS ports."""


def prepare_run_dir(out: Path) -> None:
    """Create ``out`` and remove what an earlier run left there (RUN_OUTPUTS and its figures)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_OUTPUTS:
        (out / name).unlink(missing_ok=True)
    for figure in out.glob("fig_*.png"):
        figure.unlink()


def claim_gcs_ports(ports: tuple[int, int]) -> list[socket.socket]:
    """Hold one abstract Unix socket per GCS port for as long as the returned sockets live (the
    kernel frees them with the process): a second world that would send to the same port -- two
    vehicles of one system id on one GCS -- finds it taken.  InstanceError then."""
    held = []
    try:
        for port in ports:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            try:
                s.bind(f"\0arcflight-sitl-gcs-udp-{port}")
            except OSError:
                s.close()
                raise InstanceError(f"another arcflight sitl already sends MAVLink to udp 127.0.0.1:{port}: "
                                    f"stop it first, or give this one other --gcs-ports") from None
            held.append(s)
    except InstanceError:
        for s in held:
            s.close()
        raise
    return held


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt in the main thread, so that it stops the run as Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the launcher dies, whatever kills it (Linux)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)    # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def default_run_dir(scenario: str) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{stamp}-{scenario}"


def radio_signing_args(out: Path, key_file: str | os.PathLike | None) -> tuple[list[str], list[str]]:
    """The firmware's and the ground's signing options for a run in ``out``: the given key (or
    $ARCFLIGHT_SIGNING_KEY's), checked now, else a new one made for the run in ``out``."""
    key_file = key_file or os.environ.get(SIGNING_KEY_ENV) or None
    if key_file is None:
        key_file = out / "signing.key"
        create_key(key_file, force=True)
    else:
        load_key(key_file)                       # one clear error here, not two in the programs' logs
    return ([f"--signing-key={key_file}", f"--signing-state={out / 'firmware-signing.json'}"],
            [f"--signing-key={key_file}", f"--signing-state={out / 'ground-signing.json'}"])


class Run:
    """The processes of one run; :meth:`stop` ends them all."""

    def __init__(self, out: Path):
        self.out = out
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.out / f"{name}.log", "w")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        p = subprocess.Popen([PY, *args], stdout=log, stderr=subprocess.STDOUT, env=env,
                             preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        self.procs[name] = p
        tmp = self.out / "pids.json.tmp"      # for the world's process faults (sitl/fault_injection.py)
        tmp.write_text(json.dumps({n: q.pid for n, q in self.procs.items()}))
        tmp.replace(self.out / "pids.json")
        return p

    def fly(self, label: str, wall0: float, quiet: bool, programs: tuple[str, ...]) -> None:
        """Wait for the world (``sitl``) to end its run, saying every 2 s that it runs unless ``quiet``;
        then give each of ``programs`` 10 s to end by itself."""
        sim, last = self.procs["sitl"], time.monotonic()
        while sim.poll() is None:
            time.sleep(0.2)
            if not quiet and time.monotonic() - last > 2.0:
                last = time.monotonic()
                print(f"  {label}: running ({time.perf_counter() - wall0:.0f} s wall)", flush=True)
        for name in programs:
            try:
                self.procs[name].wait(10.0)
            except subprocess.TimeoutExpired:
                pass

    def wait_file(self, path: Path, timeout: float, watch: str) -> dict:
        deadline = time.monotonic() + timeout
        while not path.exists():
            if self.procs[watch].poll() is not None:
                raise RuntimeError(f"{watch} exited early (code {self.procs[watch].returncode}); "
                                   f"see {self.out / (watch + '.log')}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{watch} did not start within {timeout} s")
            time.sleep(0.02)
        return json.loads(path.read_text())

    def stop(self, timeout: float = 5.0) -> None:
        """Terminate every child (SIGKILL after ``timeout``); a second Ctrl-C or SIGTERM meanwhile
        does not cut this short."""
        main = threading.current_thread() is threading.main_thread()
        previous = [(sig, signal.signal(sig, signal.SIG_IGN)) for sig in (signal.SIGINT, signal.SIGTERM)] if main else []
        try:
            self._stop(timeout)
        finally:
            for sig, handler in previous:
                signal.signal(sig, handler)

    def _stop(self, timeout: float) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
                p.send_signal(signal.SIGCONT)      # a hung (stopped) program takes its SIGTERM too
        deadline = time.monotonic() + timeout
        for p in self.procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def launch(scenario: str, seed: int = 1, duration: float | None = None, out: Path | None = None,
           gui: bool = False, realtime: float = 0.0, vehicle: str | None = None, quiet: bool = False,
           devices_hook=None, firmware: bool = True, signing_key: str | os.PathLike | None = None,
           links: str | Path = "default", sensors: str | None = None, gains: str | None = None,
           faults=(), radio_loss: float | None = None, carry: bool = True,
           firmware_rt: tuple[int, int] | None = None) -> dict:
    """Fly ``scenario`` in SITL; returns the summary (also written to <out>/summary.json; its
    ``failure`` is not None for a run that did not fly its scenario).  ``links``: the emulated
    links' file (params/links/, e.g. a radio with more loss); ``sensors`` (the world's) and
    ``gains`` (the firmware's and the ground's): a params file or name instead of the default
    (experiments that change one parameter a run).

    ``devices_hook(paths) -> paths`` may put something between a program and its device (the
    hardware-in-the-loop run's tap, tools/hil.py); ``firmware`` False: it runs elsewhere (a bench's
    companion computer on serial adapters) and is not started here.  ``signing_key``: the radio's
    key file (default: $ARCFLIGHT_SIGNING_KEY, else one made for the run; a firmware that runs
    elsewhere must be given the same key).  ``faults``: ``NAME@T[,key=value]`` texts (params/faults.py) the
    world injects, judged by ground/fault_criteria.py into the summary's ``faults`` (``failure`` then
    says which criterion failed); ``radio_loss``: the radio's packet loss, over the links file's.
    ``carry``: in lockstep with both programs here, the devices' bytes ride in the lockstep frames
    (sitl/carrier.py: no ptys, the same bytes at the same ticks, faster); False keeps the ptys
    (a test that puts a second transmitter on the radio's pty).  ``firmware_rt`` = (priority, cpu): the
    firmware as deployed on the vehicle (tools/deploy's unit: SCHED_FIFO at that priority, pinned to that
    CPU; needs CAP_SYS_NICE), in a real-time run only: in lockstep the clock is the world's, not the
    scheduler's."""
    if is_rig_scenario(scenario):                       # seed 3.4: the vehicle on the robot arm
        raise ValueError(f"{scenario} is a rig scenario: arcflight sitl (make sitl SCENARIO={scenario}) flies it "
                         f"(ground/rig_launch.py)")
    vehicle = vehicle or scenario_vehicle(scenario)     # chapter 5's scenarios fly a tool vehicle
    exp = build(scenario, duration, vehicle)
    faults, radio_loss = check_faults(faults, exp.duration), check_radio_loss(radio_loss)   # before anything starts
    if firmware_rt is not None and not realtime > 0:
        raise ValueError("firmware_rt (SCHED_FIFO, a pinned CPU) is for real-time runs (realtime > 0)")
    out = out or default_run_dir(scenario)
    prepare_run_dir(out)
    if radio_loss is not None:
        links = write_radio_loss_links(links, radio_loss, out / "links.yaml")
    fw_signing, ground_signing = radio_signing_args(out, signing_key)
    bus_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    start = exp.setpoint(0.0).pos
    run = Run(out)
    wall0 = time.perf_counter()
    exit_codes: dict = {}
    try:
        sitl_args = ["-m", "sitl", "--vehicle", vehicle, "--scene", exp.scene, "--run", str(out),
                     "--duration", f"{exp.duration:.6f}", "--seed", str(seed), f"--start={start[0]},{start[1]}",
                     "--planned", *exp.planned_contacts,
                     "--bus", bus_ep, "--realtime", str(realtime), "--links", str(links), "--recorders", "logger",
                     *[f"--fault={f.text()}" for f in faults]]
        sitl_args += ["--sensors", str(sensors)] if sensors else []
        gains_args = ["--gains", str(gains)] if gains else []
        if exp.with_manipulator:
            sitl_args.append("--manipulator")
        vision = getattr(exp, "vision", False)       # drill-vision: the camera's frames, the vision process
        if vision:
            sitl_args += ["--camera", "camera", "--camera-rate", str(exp.notes["camera_rate_hz"]),
                          "--mark-spread", str(exp.notes["mark_spread_m"]), "--recorders", "logger", "vision"]
        if gui:
            sitl_args.append("--gui")
        if realtime > 0:
            sitl_args += ["--wait"]
        elif carry and devices_hook is None and firmware:   # lockstep, both programs here: no ptys
            sitl_args += ["--carry"]
        run.start("sitl", sitl_args)
        info = run.wait_file(out / "sitl-devices.json", 60.0, "sitl")
        dev = devices_hook(info["devices"]) if devices_hook is not None else info["devices"]
        lock = [] if realtime > 0 else ["--lockstep", f"{info['lockstep'][0]}:{info['lockstep'][1]}"]
        run.start("logger", ["-m", "ground.logger", "--vehicle", vehicle, "--bus", bus_ep,
                             "--out", str(out / "log.ulg"), "--scenario", scenario, "--seed", str(seed)])
        fw = ["-m", "firmware", "--vehicle", vehicle, "--fc", dev["fc"], "--radio", dev["radio-firmware"],
              "--actuators", dev["actuators"], "--params-file", str(out / "firmware-params.json"), *lock,
              *fw_signing, *gains_args]
        if firmware_rt is not None:
            fw += ["--rt-priority", str(firmware_rt[0]), "--cpu", str(firmware_rt[1])]
        if exp.with_manipulator:
            fw.append("--manipulator")
        if firmware:
            run.start("firmware", fw)
        if vision:
            run.start("vision", ["-m", "ground.vision", "--vehicle", vehicle, "--bus", bus_ep, "--scene", exp.scene,
                                 "--out", str(out / "vision.json")])
        run.start("ground", ["-m", ground_program(vehicle), "--vehicle", vehicle, "--scenario", scenario,
                             "--radio", dev["radio-ground"], "--links", str(links), "--bus", bus_ep, *lock,
                             *ground_signing, *gains_args, *(["--duration", str(duration)] if duration is not None else [])])
        run.fly(scenario, wall0, quiet, ("firmware", "ground")[0 if firmware else 1:])
        time.sleep(0.3)   # the logger drains what is still in flight
        exit_codes = {name: p.poll() for name, p in run.procs.items()}
    finally:
        run.stop()
    from .plots import plot_run
    from .summary import SummaryError, failed_summary, summarise
    wall_s = time.perf_counter() - wall0
    try:
        summary = summarise(out, exp, seed, wall_s=wall_s)
    except SummaryError as exc:           # no log, no sitl.json: a failed run, said so (not a traceback)
        summary = failed_summary(exp, seed, wall_s, str(exc))
    if faults:
        from .fault_criteria import judge_run
        judge_run(summary, out, exp, faults, vehicle, exit_codes)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    if summary["scored_samples"]:
        plot_run(out, exp)
    return summary


def launch_idle(seed: int = 1, out: Path | None = None, gui: bool = False, realtime: float = 1.0,
                duration: float | None = None, gcs_ports: tuple[int, int] = (14550, 14540),
                scene: str | None = None, manipulator: bool = False,
                signing_key: str | os.PathLike | None = None, vehicle: str = "hquad") -> int:
    """A world where the vehicle sits on the ground, disarmed, waiting for a GCS or API client.

    Real time (standard tools keep wall-clock timeouts); the ground's PX4-persona endpoint
    sends to 127.0.0.1 ``gcs_ports`` (QGroundControl/MAVProxy, MAVSDK).  ``scene`` (default
    open) is the world around the origin; ``manipulator``: the vehicle carries its arm, which
    the client commands with DO_SET_ACTUATOR; ``vehicle`` the vehicle file (any family the programs
    fly; e.g. hquad_drill, whose drill then works on the board scene's targets:
    MAV_CMD_ARCFLIGHT_WORK_TARGET, `arcflight work`).  Runs for ``duration`` s (default an hour) or
    until Ctrl-C; every process is stopped on exit.  The radio is signed as in :func:`launch`.
    """
    scene = scene or "open"
    arm = ["--manipulator"] if manipulator else []
    try:
        claim = claim_gcs_ports(gcs_ports)     # held until this function returns
    except InstanceError as exc:
        print(f"arcflight sitl: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = out or default_run_dir("idle")
    prepare_run_dir(out)
    fw_signing, ground_signing = radio_signing_args(out, signing_key)
    bus_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    run = Run(out)
    dur = 3600.0 if duration is None else duration
    try:
        car = ["--vehicle", vehicle]
        run.start("sitl", ["-m", "sitl", *car, "--scene", scene, "--run", str(out), "--duration", str(dur),
                           "--seed", str(seed), "--bus", bus_ep, "--realtime", str(realtime), "--wait",
                           "--recorders", "logger", *arm, *(["--gui"] if gui else [])])
        dev = run.wait_file(out / "sitl-devices.json", 60.0, "sitl")["devices"]
        run.start("logger", ["-m", "ground.logger", *car, "--bus", bus_ep,
                             "--out", str(out / "log.ulg"), "--scenario", "idle", "--seed", str(seed)])
        run.start("firmware", ["-m", "firmware", *car, "--fc", dev["fc"], "--radio", dev["radio-firmware"],
                               "--actuators", dev["actuators"], "--params-file", str(out / "firmware-params.json"),
                               *fw_signing, *arm])
        run.start("ground", ["-m", ground_program(vehicle), *car, "--scenario", "idle", "--radio", dev["radio-ground"],
                             "--scene", scene, "--bus", bus_ep, "--duration", str(dur),
                             "--gcs-ports", f"{gcs_ports[0]},{gcs_ports[1]}", *ground_signing, *arm])
        print(f"arcflight SITL (idle): {vehicle} on the ground, disarmed; MAVLink to udp 127.0.0.1:{gcs_ports[0]} "
              f"(GCS) and :{gcs_ports[1]} (MAVSDK udpin://127.0.0.1:{gcs_ports[1]}); run folder {out}; Ctrl-C stops",
              flush=True)
        while run.procs["sitl"].poll() is None:
            if (out / "sitl.json").exists():
                break               # the world has finished and is closing its devices
            for name, p in run.procs.items():
                if p.poll() not in (None, 0):
                    raise RuntimeError(f"{name} exited (code {p.returncode}); see {out / (name + '.log')}")
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 130
    finally:
        run.stop()
        for held in claim:
            held.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ground.launcher", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="circle", choices=sorted(SCENARIOS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--realtime", type=float, default=0.0)
    ap.add_argument("--signing-key", help="the radio's MAVLink 2 signing key (default: $ARCFLIGHT_SIGNING_KEY, "
                                          "else a new key in the run folder)")
    ap.add_argument("--vehicle", help="vehicle file or name (params/vehicles/; default: the scenario's, hquad but "
                                      "chapter 5's hquad_drill, hquad_screw)")
    add_fault_options(ap)
    args = ap.parse_args(argv)
    try:
        with sigterm_as_interrupt():
            summary = launch(args.scenario, args.seed, args.duration, args.out, args.gui, args.realtime,
                             args.vehicle, signing_key=args.signing_key, faults=args.fault, radio_loss=args.radio_loss)
    except (RuntimeError, ValueError, SigningKeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(json.dumps(summary, indent=2, sort_keys=True))
    if summary.get("failure"):
        print(f"error: {args.scenario} failed: {summary['failure']}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())

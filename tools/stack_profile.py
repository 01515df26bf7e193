"""Where the lockstep stack's CPU goes: CPU seconds per simulated second, per process and thread.

    python -m tools.stack_profile [--scenario circle] [--duration 6] [--seed 1] [--out DIR] [--minus 2]

Flies one run with :func:`ground.launcher.launch` in this process (so the programs are its
children) while a sampler reads every child's per-thread CPU time from
``/proc/<pid>/task/<tid>/schedstat`` (the kernel's nanoseconds on a CPU) every 50 ms,
keeping each thread's last reading.  At the end each thread's CPU time is divided by the
run's simulated seconds (sitl.json): the figure that caps the real-time factor (the whole
stack cannot run faster than ``cores / total`` x real time, nor faster than ``1 / x`` for
any one thread ``x`` on the critical path).  Threads are named by their ``comm`` (Zenoh's
runtime threads, Python's main thread by the program's name).  Linux only.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

from ground.launcher import launch

PERIOD_S = 0.05


def _children(parent: int) -> dict[int, str]:
    """{pid: program} of ``parent``'s children (the program: the ``-m`` module, else argv[0])."""
    kids = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != parent:
                continue
            argv = Path(entry.path, "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        args = [a.decode(errors="replace") for a in argv if a]
        prog = args[args.index("-m") + 1] if "-m" in args[:-1] else (args[0] if args else "?")
        kids[int(entry.name)] = prog
    return kids


def sample(parent: int, cpu: dict, programs: dict) -> None:
    """Read each child thread's schedstat into ``cpu[(pid, tid)] = (comm, ns)``; ``programs[pid]``
    keeps the program's name from its first reading (an exiting process's cmdline is empty)."""
    for pid, prog in _children(parent).items():
        if prog == "?" and pid not in programs:
            continue
        programs.setdefault(pid, prog)
        try:
            tids = os.listdir(f"/proc/{pid}/task")
        except OSError:
            continue
        for tid in tids:
            try:
                ns = int(Path(f"/proc/{pid}/task/{tid}/schedstat").read_text().split()[0])
                comm = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
            except (OSError, ValueError, IndexError):
                continue
            cpu[(pid, int(tid))] = (comm, ns)


def profile(scenario: str = "circle", duration: float = 6.0, seed: int = 1, out: Path | None = None) -> dict:
    """Fly one run, return {"sim_s", "wall_s", "rtf", "cpu": {program: {thread: CPU-s per sim-s}}}."""
    cpu: dict = {}
    programs: dict = {}
    done = threading.Event()

    def sampler() -> None:
        me = os.getpid()
        while not done.is_set():
            sample(me, cpu, programs)
            time.sleep(PERIOD_S)

    with tempfile.TemporaryDirectory(prefix="arcflight-profile-") as tmp:
        out = out or Path(tmp) / scenario
        thread = threading.Thread(target=sampler, daemon=True)
        thread.start()
        try:
            launch(scenario, seed=seed, duration=duration, out=out, quiet=True)
        finally:
            done.set()
            thread.join()
        sitl = json.loads((out / "sitl.json").read_text())
    sim_s = sitl["sim_s"]
    table: dict = defaultdict(lambda: defaultdict(float))
    for (pid, tid), (comm, ns) in cpu.items():
        name = "main" if tid == pid else comm
        table[programs[pid]][name] += ns * 1e-9 / sim_s
    return {"sim_s": sim_s, "wall_s": sitl["wall_s"], "rtf": sitl["real_time_factor"],
            "cpu": {p: dict(sorted(t.items(), key=lambda kv: -kv[1])) for p, t in table.items()}}


def difference(long: dict, short: dict) -> dict:
    """Steady state: the CPU of the longer run less the shorter one's, per sim-s of the difference
    (start-up -- imports, PyBullet's load, the handshakes -- and teardown cancel out)."""
    d_sim = long["sim_s"] - short["sim_s"]
    if d_sim <= 0.5:
        raise ValueError(f"the two runs flew {long['sim_s']:.1f} and {short['sim_s']:.1f} sim-s: a scenario's own "
                         "phases (take-off, landing) set a floor on its length; give --duration more than --minus")
    cpu = {p: {n: (v * long["sim_s"] - short["cpu"].get(p, {}).get(n, 0.0) * short["sim_s"]) / d_sim
               for n, v in threads.items()} for p, threads in long["cpu"].items()}
    return {"sim_s": d_sim, "wall_s": long["wall_s"] - short["wall_s"],
            "rtf": d_sim / (long["wall_s"] - short["wall_s"]),
            "cpu": {p: dict(sorted(t.items(), key=lambda kv: -kv[1])) for p, t in cpu.items()}}


def report(result: dict, top: int = 6) -> str:
    lines = [f"sim {result['sim_s']:.1f} s, world wall {result['wall_s']:.2f} s, rtf {result['rtf']:.2f}; "
             f"CPU-s per sim-s (load average {os.getloadavg()[0]:.2f}):"]
    total = 0.0
    for prog, threads in sorted(result["cpu"].items(), key=lambda kv: -sum(kv[1].values())):
        s = sum(threads.values())
        total += s
        rest = sum(list(threads.values())[top:])
        parts = ", ".join(f"{n} {v:.3f}" for n, v in list(threads.items())[:top])
        lines.append(f"  {prog:16s} {s:.3f}  ({parts}{f', others {rest:.3f}' if rest else ''})")
    lines.append(f"  {'total':16s} {total:.3f}  (2 cores cap the stack at {2 / total:.1f}x)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.stack_profile", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="circle")
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="keep the run folder here")
    ap.add_argument("--minus", type=float, default=None, metavar="DURATION",
                    help="also fly a run this long and report the difference (the steady state)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    result = profile(args.scenario, args.duration, args.seed, args.out)
    if args.minus is not None:
        try:
            result = difference(result, profile(args.scenario, args.minus, args.seed))
        except ValueError as exc:
            print(f"stack_profile: error: {exc}", file=sys.stderr)
            return 2
    print(json.dumps(result, indent=2) if args.json else report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

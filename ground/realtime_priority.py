"""The scheduling of a real-time SITL run's programs, so that the rest of the machine cannot hold them back.

In real-time SITL the world is the vehicle's physics and devices, the firmware its flight computer,
and the ground a computer of its own.  When they share a machine with other work at normal priority,
the scheduler hands them the CPU late.  Measured on the 2-core machine at a load of 4-9 (other
engineers' training and tests), vt3 hovering, the ground killed at 8 s (`arcflight sitl --vehicle vt3
--scenario hover --fault ground-kill@8 --realtime 1`), three seeds for each set-up:

| scheduling | firmware cycle p99 / max | flights |
| --- | --- | --- |
| all at normal priority | 5-18 ms / 59-270 ms | 0 of 5 take off cleanly (spins, KILLs, no climb) |
| world, ground, firmware, logger at SCHED_RR 10 | 1.3-2.2 ms / 5-166 ms | 3 of 3 pass the fault's checks |
| firmware SCHED_FIFO 20 (the deployed unit's), the rest RR 10 | -- | 0 of 2: no answer to the arm |
| world, ground, firmware at RR 10, the logger normal | 2.5-3.4 ms / 52-73 ms | 0 of 2: tipped over |

So every program of the run's loop runs at SCHED_RR ``PROGRAM_RR``, set in the child before it execs, so
that every thread it starts inherits it.  The vision process stays at normal priority: its pipeline is
the run's heaviest CPU user, and it queues frames.  (On the vehicle the firmware runs at SCHED_FIFO on a
core of its own, tools/deploy.  This module does not explain why FIFO broke the arm's round trip here.)

Without the right to a real-time policy (no CAP_SYS_NICE, RLIMIT_RTPRIO 0) the programs run at normal
priority, and :func:`say_unless_granted` says so.  The kernel keeps 5 % of each second for normal tasks
(sched_rt_runtime_us), so a program that spins cannot lock the machine.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys

PROGRAM_RR = 10             # SCHED_RR of the world, the firmware, the ground and the logger in real time


def child_setup(rr_priority: int | None, die_with_parent: bool = True):
    """A ``preexec_fn`` for subprocess.Popen: SIGTERM when the parent dies (Linux), and SCHED_RR at
    ``rr_priority`` if given and allowed (silently not otherwise: see :func:`granted`)."""
    def setup() -> None:
        if die_with_parent:
            try:
                ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)    # PR_SET_PDEATHSIG
            except (OSError, AttributeError):
                pass
        if rr_priority is not None:
            try:
                os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(rr_priority))
            except (OSError, AttributeError):
                pass
    return setup


def granted(pid: int) -> bool:
    """True if process ``pid`` runs at a real-time policy."""
    try:
        return os.sched_getscheduler(pid) in (os.SCHED_RR, os.SCHED_FIFO)
    except (OSError, AttributeError):
        return False


def say_unless_granted(pid: int) -> None:
    """One line on stderr if the world (``pid``) did not get its real-time policy."""
    if not granted(pid):
        print("arcflight sitl: no real-time scheduling allowed here (CAP_SYS_NICE or RLIMIT_RTPRIO): the world, "
              "the firmware, the ground and the logger run at normal priority and fall behind on a loaded machine",
              file=sys.stderr, flush=True)

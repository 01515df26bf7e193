"""The real-time SITL programs' scheduling (ground/realtime_priority.py): a child started with it, and every
thread that child starts, runs at SCHED_RR; without the right to it, it runs at normal priority and the
launcher says so."""
from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from ground.launcher import Run
from ground.realtime_priority import PROGRAM_RR, child_setup, granted, say_unless_granted

PROBE = ("import os, threading\n"
         "out = []\n"
         "t = threading.Thread(target=lambda: out.append(os.sched_getscheduler(0)))\n"
         "t.start(); t.join()\n"
         "print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, out[0])\n")


def allowed() -> bool:
    return os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= PROGRAM_RR


def test_the_child_and_its_threads_run_at_sched_rr():
    out = subprocess.run([sys.executable, "-c", PROBE], preexec_fn=child_setup(PROGRAM_RR, die_with_parent=False),
                         capture_output=True, text=True, timeout=30, check=True).stdout.split()
    policy, priority, thread_policy = map(int, out)
    if allowed():
        assert (policy, priority, thread_policy) == (os.SCHED_RR, PROGRAM_RR, os.SCHED_RR)
    else:
        assert policy == thread_policy == os.SCHED_OTHER


def test_no_priority_asked_leaves_the_child_at_normal_priority():
    out = subprocess.run([sys.executable, "-c", PROBE], preexec_fn=child_setup(None, die_with_parent=False),
                         capture_output=True, text=True, timeout=30, check=True).stdout.split()
    assert int(out[0]) == os.SCHED_OTHER


def test_the_launchers_run_starts_a_program_at_its_priority(tmp_path):
    run = Run(tmp_path)
    try:
        p = run.start("probe", ["-c", "import time; time.sleep(5)"], PROGRAM_RR)
        q = run.start("plain", ["-c", "import time; time.sleep(5)"])
        assert granted(p.pid) == allowed()
        assert not granted(q.pid)
    finally:
        run.stop()


def test_a_program_without_the_right_is_said_on_stderr(capsys):
    say_unless_granted(os.getpid())                # this test process runs at normal priority
    assert "no real-time scheduling allowed here" in capsys.readouterr().err


@pytest.mark.skipif(not allowed(), reason="needs the right to SCHED_RR to show that nothing is said then")
def test_nothing_is_said_when_granted(capsys):
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"],
                         preexec_fn=child_setup(PROGRAM_RR, die_with_parent=False))
    try:
        say_unless_granted(p.pid)
        assert capsys.readouterr().err == ""
    finally:
        p.kill()
        p.wait()

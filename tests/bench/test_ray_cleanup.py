"""A local Ray (``--ray auto``) lives in a private 0700 temp dir, and nothing
of it outlives the driver: not after a normal end, not after ``kill -9``
(Ray alone leaves its dashboard and runtime-env agents, one listening, for a
minute, in world-writable session folders)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.bench.conftest import ROOT
from tests.bench.test_bench_runs import _descendants, _listening_of_descendants

pytest.importorskip("ray")
pytestmark = pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc (Linux)")

DRIVER = r"""
import os, sys, time
from egrasp_drake.apps.bench import runner
ray = runner.ray_init("auto", 1, lambda s: None)
print("READY", runner._LOCAL_RAY["temp_dir"], flush=True)
if sys.argv[1] == "shutdown":
    runner.ray_shutdown(ray)
    print("DONE", flush=True)
else:
    time.sleep(300)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start(how: str):
    proc = subprocess.Popen(
        [sys.executable, "-c", DRIVER, how],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    assert line.startswith("READY "), proc.stderr.read() if proc.poll() is not None else line
    private = Path(line.split()[1])
    assert stat.S_IMODE(private.stat().st_mode) == 0o700
    assert list((private / "ray").glob("session_*")), "Ray's session is not in the private dir"
    ray_pids = _descendants(proc.pid)
    assert len(ray_pids) >= 4, ray_pids  # GCS, raylet, agents, ... (and the watchdog)
    return proc, private, ray_pids


def _wait_gone(pids, private: Path, timeout=20.0):  # (Ray alone: agents linger ~60 s)
    t0 = time.time()
    while time.time() - t0 < timeout and ([p for p in pids if _alive(p)] or private.exists()):
        time.sleep(0.2)
    assert not [p for p in pids if _alive(p)], "Ray processes outlived the driver"
    assert not private.exists(), f"{private} was left behind"


def test_kill_9_of_the_driver_leaves_no_ray_process_nor_folder():
    proc, private, pids = _start("sleep")
    assert _listening_of_descendants(proc.pid), (
        "found no listening socket of Ray: the check is blind"
    )
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _wait_gone(pids, private)


def test_a_normal_end_leaves_no_ray_process_nor_folder():
    proc, private, pids = _start("shutdown")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and "DONE" in out, err
    _wait_gone(pids, private)

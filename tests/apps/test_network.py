"""A simulation never touches a real network unless asked: a default
``egrasp demo`` has no socket but Meshcat's on loopback (the recording needs
a Meshcat), and no LCM multicast (Drake's default DrakeLcm would send the
visualizer's messages to 239.255.76.67:7667, on a robot its own bus)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Runs a default demo; lists this process's sockets while the pick's diagram
#: is alive (when the pictures are drawn), from /proc/self/net.
DEMO_SOCKETS = r"""
import json, os, sys
import egrasp_drake.apps.demo as demo

def my_sockets():
    links = [f"/proc/self/fd/{fd}" for fd in os.listdir("/proc/self/fd")]
    inodes = {os.readlink(link)[8:-1] for link in links
              if os.path.exists(link) and os.readlink(link).startswith("socket:[")}
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        with open(f"/proc/self/net/{proto}") as f:
            for line in f.read().splitlines()[1:]:
                cols = line.split()
                if cols[9] in inodes:
                    found.append(
                        {"proto": proto, "local": cols[1], "remote": cols[2], "state": cols[3]}
                    )
    return found

seen = []
draw = demo.write_images

def write_images(*args):
    seen.extend(my_sockets())
    draw(*args)

demo.write_images = write_images
result = demo.run_demo(out=sys.argv[1])
print("SOCKETS " + json.dumps(seen))
"""

LOOPBACK = ("0100007F:", "00000000000000000000000001000000:", "0000000000000000FFFF00000100007F:")


def test_a_default_demo_opens_only_a_loopback_meshcat(tmp_path):
    env = {
        k: v for k, v in os.environ.items() if k != "LCM_DEFAULT_URL"
    }  # (LCM's own default: multicast)
    r = subprocess.run(
        [sys.executable, "-c", DEMO_SOCKETS, str(tmp_path / "out")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if ln.startswith("SOCKETS ")]
    sockets = json.loads(line[len("SOCKETS ") :])
    assert [s for s in sockets if s["proto"].startswith("tcp")], (
        "no Meshcat socket found: the check is blind"
    )
    assert not [s for s in sockets if s["proto"].startswith("udp")], f"UDP (LCM) sockets: {sockets}"
    assert all(s["local"].startswith(LOOPBACK) for s in sockets), sockets
    listening = [s for s in sockets if s["state"] == "0A"]
    assert all(int(s["local"].split(":")[1], 16) not in range(7000, 8000) for s in listening), (
        "a headless demo took a live-view port (7000+)"
    )
    assert (tmp_path / "out" / "recording.html").stat().st_size > 0

"""``benchmarks/profile_trial.py`` accounts for a trial's whole CPU time: its
items (set-up, the controller's computations, the simulated phases, the
rest) share out 100 % of it, and the simulated phases cover the pick."""

from __future__ import annotations

import re
import subprocess
import sys

from tests.bench.conftest import ROOT


def test_the_profile_shares_out_the_whole_trial():
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "profile_trial.py"),
            "--grid",
            "quick",
            "--trials",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    rows = {
        m.group(1): (float(m.group(2)), float(m.group(3)), m.group(4))
        for m in re.finditer(r"^(\w+)\s+([\d.]+)\s+([\d.]+)%(.*)$", r.stdout, flags=re.M)
    }
    items = {
        "init",
        "render",
        "extraction",
        "look_ik",
        "estimation",
        "validation",
        "wait",
        "look",
        "approach",
        "descend",
        "close",
        "lift",
        "hold",
        "after",
        "judge",
    }
    assert set(rows) == items, r.stdout
    assert abs(sum(share for _, share, _ in rows.values()) - 100.0) < 1.0, r.stdout
    total = float(re.search(r"CPU per trial: median ([\d.]+) s", r.stdout).group(1))
    assert 0.05 < total < 30
    assert rows["render"][0] > 0 and rows["wait"][0] > 0  # every trial renders and settles
    sim = {k: float(v[2].split()[0]) for k, v in rows.items() if v[2].strip()}
    assert set(sim) == {"wait", "look", "approach", "descend", "close", "lift", "hold", "after"}
    assert "2 trials (adaptive, grid quick" in r.stdout

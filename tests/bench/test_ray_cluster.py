"""``egrasp bench --ray ADDRESS`` on a Ray cluster of two nodes on this machine
(a head and a second node, both on 127.0.0.1 with their own ports, token
authentication, files in a private 0700 dir; :mod:`.two_node_cluster`):
trials run on both nodes, every row names its node, the results equal the
process pool's, nothing of Ray listens beyond the loopback interface, and a
driver killed with ``kill -9`` leaves none of its worker processes behind (the
cluster's own nodes stay up, as a cluster's should) and resumes with no trial
lost or run twice.  Tearing the cluster down by ``kill -9`` leaves no process
nor file of it."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from egrasp_drake.apps.bench._ray_watchdog import _cmdline
from tests.bench.conftest import QUICK, ROOT, db_rows
from tests.bench.test_bench_runs import _descendants, _listening_of_descendants
from tests.bench.test_ray_cleanup import _alive, _wait_gone

pytest.importorskip("ray")
pytestmark = pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc (Linux)")

LOOPBACK = ("127.0.0.1:", "[::ffff:127.0.0.1]:", "[::1]:")


@pytest.fixture(scope="module")
def cluster():
    proc = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("two_node_cluster.py"))],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        pytest.fail(f"the two-node cluster did not start: {proc.stderr.read()[-3000:]}")
    info = json.loads(line)
    info["proc"] = proc
    private = Path(info["temp_dir"])
    assert stat.S_IMODE(private.stat().st_mode) == 0o700
    assert stat.S_IMODE(Path(info["token_path"]).stat().st_mode) == 0o600
    assert list((private / "ray").glob("session_*")), "Ray's session is not in the private dir"
    assert len(set(info["nodes"])) == 2
    yield info
    # torn down by kill -9: the watchdog must leave nothing of Ray behind
    pids = _descendants(proc.pid)
    assert len(pids) >= 6, pids  # two raylets, GCS, agents, workers, the watchdog
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _wait_gone(pids, private)


def _driver(cluster, db, *extra) -> subprocess.Popen:
    env = dict(os.environ, RAY_AUTH_TOKEN_PATH=cluster["token_path"], RAY_AUTH_MODE="token")
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "egrasp_drake.apps.cli",
            "bench",
            "--grid",
            str(QUICK),
            "--trials",
            "1",
            "--ray",
            cluster["address"],
            "--db",
            str(db),
            "--quiet",
            *extra,
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _ray_workers(cluster) -> set[int]:
    """The cluster's worker processes (``ray::IDLE``, ``ray::run_trial_on_ray``, ...)."""
    return {p for p in _descendants(cluster["proc"].pid) if _cmdline(p).startswith("ray::")}


def _count(db) -> int:
    try:
        return len(db_rows(db))
    except Exception:  # (not created yet)
        return 0


def _same_results(rows, pool_rows):
    got = {(r["method"], r["cell"], r["idx"]): r for r in rows}
    want = {(r["method"], r["cell"], r["idx"]): r for r in pool_rows}
    assert got.keys() == want.keys() and len(got) == 8
    for k, a in want.items():
        b = got[k]
        assert (a["outcome"], a["placement_seed"], a["noise_seed"]) == (
            b["outcome"],
            b["placement_seed"],
            b["noise_seed"],
        ), k
        for f in ("lifted_height", "width"):
            assert (a[f] is None) == (b[f] is None), (k, f)
            if a[f] is not None:
                assert abs(a[f] - b[f]) < 1e-9, (k, f)


def test_a_grid_runs_on_both_nodes_and_matches_the_pool(cluster, quick_pool_db, tmp_path):
    db = tmp_path / "cluster.sqlite"
    proc = _driver(cluster, db)
    listening = set()
    while (
        proc.poll() is None
    ):  # while it runs: every socket of the cluster and the driver is on loopback
        listening |= _listening_of_descendants(cluster["proc"].pid) | _listening_of_descendants(
            proc.pid
        )
        time.sleep(0.5)
    out, err = proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    assert f"connected to the Ray cluster at {cluster['address']}: 2 nodes, 2 CPUs" in err
    assert (
        "checked 2 Ray nodes" in err and "warning" not in err
    )  # (the nodes' files are in the 0700 dir)
    assert listening and all(a.startswith(LOOPBACK) for a in listening), listening
    rows = db_rows(db)
    per_node = Counter(r["node"] for r in rows)
    assert set(per_node) == set(cluster["nodes"]), (
        per_node
    )  # both nodes ran trials, every row names its node
    _same_results(rows, db_rows(quick_pool_db))


def test_a_killed_driver_leaves_no_worker_and_resumes(cluster, quick_pool_db, tmp_path):
    db = tmp_path / "killed.sqlite"
    before = _ray_workers(cluster)
    proc = _driver(cluster, db)
    # (how long the first two trials take is the machine's load: 120 s were not enough in a
    # pre-CI run at a load of 6; the test is that the run is still going when it is killed)
    t0 = time.time()
    while _count(db) < 2 and proc.poll() is None and time.time() - t0 < 600:
        time.sleep(0.2)
    assert proc.poll() is None and _count(db) >= 2, "the run ended before it could be killed"
    assert not _descendants(proc.pid), (
        "the driver of an existing cluster started processes of its own"
    )
    workers = _ray_workers(cluster) - before
    assert workers, "found no Ray worker of the run"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    t0 = time.time()
    while [p for p in workers if _alive(p)] and time.time() - t0 < 30:
        time.sleep(0.2)
    assert not [p for p in workers if _alive(p)], "the killed driver's Ray workers outlived it"
    assert cluster["proc"].poll() is None  # the cluster itself stays up
    again = _driver(cluster, db)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err[-3000:]
    rows = db_rows(db)
    assert len(rows) == 8 and len({(r["method"], r["cell"], r["idx"]) for r in rows}) == 8
    assert all(r["node"] in cluster["nodes"] for r in rows)
    _same_results(rows, db_rows(quick_pool_db))


def test_a_node_with_another_version_or_scenario_is_named():
    from egrasp_drake.apps.bench.runner import TrialSettings, node_problems

    settings = TrialSettings("/x/sim/tabletop.yaml", 0.2, 0.22, 4.0, 1.0, False, "0.1.0+abc")
    good = {"node": "a" * 56, "host": "h1", "code_version": "0.1.0+abc", "scenario_sha": "s"}
    assert node_problems([good], settings, "s") == []
    bad = [good, {"node": "b" * 56, "host": "h2", "code_version": "0.1.0+def", "scenario_sha": "t"}]
    problems = node_problems(bad, settings, "s")
    assert len(problems) == 2 and all("Ray node bbbbbbbbbbbb on h2" in p for p in problems)
    assert "runs egrasp 0.1.0+def, the driver 0.1.0+abc" in problems[0]
    assert "/x/sim/tabletop.yaml" in problems[1]


def test_a_folder_others_can_reach_is_told_apart(tmp_path):
    from egrasp_drake.apps.bench.runner import owner_only

    private = tmp_path / "private"
    (private / "ray" / "session").mkdir(parents=True)
    private.chmod(0o700)
    (private / "ray").chmod(0o777)
    assert owner_only(str(private / "ray" / "session"))
    # Ray's default, /tmp/ray: /tmp (1777) and / (0755) let others in
    if all(os.stat(p).st_mode & 0o007 for p in ("/", "/tmp")):
        assert not owner_only("/tmp/ray/session_x")


def test_loopback_addresses_are_told_apart():
    from egrasp_drake.apps.bench.runner import is_loopback_address

    for a in (
        "127.0.0.1:6379",
        "localhost:6379",
        "127.0.1.1",
        "[::1]:6379",
        "ray://127.0.0.1:10001",
    ):
        assert is_loopback_address(a), a
    for a in ("10.0.0.5:6379", "192.0.2.2", "[2001:db8::1]:6379", "head.cluster:6379", "auto"):
        assert not is_loopback_address(a), a

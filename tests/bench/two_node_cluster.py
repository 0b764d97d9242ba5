"""A two-node Ray cluster on this machine, for the tests (run as a script).

Usage: ``python two_node_cluster.py``.  Starts a Ray head and a second Ray
node (``ray.cluster_utils.Cluster``, one CPU each, every node on 127.0.0.1,
each with its own ports, no dashboard), with token authentication (a fresh
token in a 0600 file) and Ray's files in a private 0700 temp dir; prints one
JSON line (``address``, ``nodes``: the node ids, head first, ``temp_dir``,
``token_path``, ``pid``) and keeps the cluster up until its stdin closes.

Nothing of it outlives this process: the harness's watchdog
(:func:`egrasp_drake.apps.bench.runner._start_watchdog`) kills what is left
of Ray's processes and removes the temp dir when this process ends, also by
``kill -9``, or when the test that started it dies (its stdin closes).
"""

from __future__ import annotations

import json
import os
import secrets
import sys


def main() -> None:
    # (a cluster on 127.0.0.1: without this Ray resolves 127.0.0.1 to the LAN address)
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    from egrasp_drake.apps.bench import runner

    ray_dir = runner._start_watchdog()  # <private 0700 dir>/ray
    private = os.path.dirname(ray_dir)
    os.environ["RAY_TMPDIR"] = (
        private  # (Ray's default temp dir, e.g. for its address file: not /tmp/ray)
    )
    token = os.path.join(private, "auth_token")
    fd = os.open(token, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    os.write(fd, secrets.token_hex(32).encode())
    os.close(fd)
    os.environ["RAY_AUTH_TOKEN_PATH"] = token  # (not ~/.ray/auth_token)
    os.environ["RAY_AUTH_MODE"] = "token"

    from ray.cluster_utils import Cluster

    common = dict(num_cpus=1, node_ip_address="127.0.0.1")
    cluster = Cluster(
        initialize_head=True,
        enable_token_auth=True,
        head_node_args=dict(common, include_dashboard=False, temp_dir=ray_dir),
    )
    try:
        worker = cluster.add_node(**common)
        cluster.wait_for_nodes()
        print(
            json.dumps(
                {
                    "address": cluster.address,
                    "nodes": [cluster.head_node.node_id, worker.node_id],
                    "temp_dir": private,
                    "token_path": token,
                    "pid": os.getpid(),
                }
            ),
            flush=True,
        )
        sys.stdin.read()  # until the test closes it (or dies)
    finally:
        cluster.shutdown()
        runner.ray_shutdown(_NoRay())


class _NoRay:
    """ray_shutdown's ``ray`` argument: this process is no driver, there is nothing to shut down."""

    @staticmethod
    def shutdown() -> None:
        pass


if __name__ == "__main__":
    main()

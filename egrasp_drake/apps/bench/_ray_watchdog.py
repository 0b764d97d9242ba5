"""The watchdog of a local Ray started by ``egrasp bench --ray auto`` (run as
a script, in its own session, by :func:`egrasp_drake.apps.bench.runner.ray_init`).

Usage: ``python _ray_watchdog.py DRIVER_PID TEMP_DIR``.  While the driver
lives, it keeps a list of Ray's processes (the driver's children whose
command line names TEMP_DIR: GCS, raylet, dashboard, monitors; and all their
descendants: agents, workers), read from /proc twice a second.  When its stdin closes
(the driver called ``ray_shutdown``, or died, even by ``kill -9``) it kills
those still alive (the same pid with the same start time: never a reused
pid) and removes Ray's private temp dir.  Ray alone leaves its dashboard and
runtime-env agents running (one listening) for a minute after the driver dies.

Standard library only, and no import of the package (it starts in milliseconds).
"""

import os
import select
import shutil
import signal
import sys


def _stat(pid: int):
    """(parent pid, start time) of a live process, or None."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()  # (the name in parentheses may hold spaces)
    if fields[0] == "Z":
        return None
    return int(fields[1]), fields[19]


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _ray_processes(driver: int, temp_dir: str, known: dict[int, str]) -> dict[int, str]:
    """{pid: start time} of Ray's processes: the driver's children whose
    command line names ``temp_dir`` (GCS, raylet, dashboard, monitors), every
    descendant of those (agents, workers), and of the ``known`` ones."""
    children: dict[int, list[int]] = {}
    started: dict[int, str] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                children.setdefault(st[0], []).append(int(name))
                started[int(name)] = st[1]
    roots = [k for k in children.get(driver, []) if k != os.getpid() and temp_dir in _cmdline(k)]
    roots += [pid for pid, t in known.items() if started.get(pid) == t]
    out = {pid: started[pid] for pid in roots}
    todo = list(roots)
    while todo:
        for kid in children.get(todo.pop(), []):
            if kid not in out:
                out[kid] = started[kid]
                todo.append(kid)
    return out


def main(driver: int, temp_dir: str) -> None:
    seen: dict[int, str] = {}
    while True:
        ready, _, _ = select.select([sys.stdin], [], [], 0.5)
        if ready and not os.read(sys.stdin.fileno(), 1024):
            break  # EOF: the driver is done or dead
        seen.update(_ray_processes(driver, temp_dir, seen))
    seen.update(_ray_processes(driver, temp_dir, seen))  # (and what they started since)
    for pid, started in seen.items():
        st = _stat(pid)
        if st is not None and st[1] == started:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    shutil.rmtree(temp_dir, ignore_errors=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2])

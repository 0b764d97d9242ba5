"""The ``egrasp`` command line: ``main`` builds the parser from one module per
command (:data:`COMMANDS`)::

    egrasp estimate --example can --environment-example    (apps/cli/estimate.py)
    egrasp demo --out demo_out                             (apps/cli/demo.py)
    egrasp bench --grid quick --db quick.sqlite            (apps/cli/bench.py)
    egrasp report quick.sqlite --out report                (apps/cli/report.py)
    egrasp train-pointnet --trials 480                     (apps/cli/train_pointnet.py)

Each command module has ``add_parser(subparsers)`` (its flags), ``Options``
(a dataclass, one field per flag, made from argparse's namespace once here
by :func:`~egrasp_drake.apps.cli.common.options_from`) and ``run(options) -> int``
(the exit status).  Commands import what they need when they run, so
``egrasp estimate`` loads layer 1 only (numpy/scipy; open3d only for .ply and
.pcd files; never pydrake).

Clouds are (N, 3) points in the world frame W, metres.  Every problem with
the input (a missing or unreadable file, a cloud of the wrong shape, an empty
or all-NaN cloud, a cloud that looks like millimetres, a triangle mesh given
as a cloud, an unknown gripper or a bad gripper file) and every
:class:`~egrasp_drake.GraspEstimationError` ("no feasible grasp", with the
reason) prints ``error: <message>`` on stderr and exits with status 2.  When
the reader of stdout goes away (``egrasp estimate ... | head``) the command
stops quietly with status 141, as one killed by SIGPIPE would.

The default gripper of ``egrasp estimate`` is the AG-95 (the paper's); the
simulated ``egrasp demo`` uses its scenario's gripper (``tabletop``: the
Robotiq 2F-85).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from egrasp_drake.apps.cli.common import (
    InputError,
    Parser,
    UsageError,
    options_from,
    parse_base_pose,
)
from egrasp_drake.apps.cli.estimate import GRASPNET_COLUMNS
from egrasp_drake.apps.cli.inputs import (
    MAX_EXTENT,
    check_units,
    load_cloud,
    load_gripper_spec,
    refuse_mesh,
)
from egrasp_drake.estimation.errors import EgraspError

__all__ = [
    "COMMANDS",
    "GRASPNET_COLUMNS",
    "MAX_EXTENT",
    "InputError",
    "build_parser",
    "check_units",
    "load_cloud",
    "load_gripper_spec",
    "main",
    "parse_base_pose",
    "refuse_mesh",
]

#: the commands, in ``egrasp --help``'s order: each a module egrasp_drake.apps.cli.<name>
COMMANDS = ("estimate", "demo", "bench", "report", "train_pointnet")
#: Exit status when stdout's reader has gone away (128 + SIGPIPE, what a shell reports).
STATUS_BROKEN_PIPE = 141


def build_parser() -> argparse.ArgumentParser:
    """The ``egrasp`` parser: one subparser per command module, each with
    ``command_module`` set to the module that runs it."""
    from egrasp_drake import __version__

    parser = Parser(
        prog="egrasp",
        description="Training-free ellipsoid grasp estimation for parallel grippers.",
    )
    parser.add_argument("--version", action="version", version=f"egrasp_drake {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=Parser
    )
    for name in COMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        module.add_parser(sub).set_defaults(command_module=module)
    return parser


def main(argv=None) -> int:
    """Run ``egrasp`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        exc.parser.print_usage(sys.stderr)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    module = args.command_module
    try:
        status = int(module.run(options_from(module.Options, args)))
        sys.stdout.flush()  # a reader that went away shows here, not in Python's exit
        return status
    except BrokenPipeError:
        return _stdout_gone()
    except (EgraspError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _stdout_gone() -> int:
    """stdout's reader went away (``egrasp estimate ... | head``): stop quietly with
    :data:`STATUS_BROKEN_PIPE`, as a command killed by SIGPIPE would, and point
    stdout at /dev/null so that Python's final flush does not complain."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file descriptor (captured in-process)
        pass
    return STATUS_BROKEN_PIPE

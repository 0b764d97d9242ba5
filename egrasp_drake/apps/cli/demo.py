"""``egrasp demo``: one full simulated pick, headless, with pictures of it
(:func:`egrasp_drake.apps.demo.run_demo`); or, with ``--replay DB TRIAL_ID``,
one stored benchmark trial re-run exactly.  Exit status 0 on success, 1 when
the pick failed, 2 on bad input.  Imports pydrake."""

from __future__ import annotations

import argparse
import contextlib
import logging
from dataclasses import dataclass
from pathlib import Path

from egrasp_drake.apps.cli.common import InputError, nonnegative_float

__all__ = ["DemoOptions", "add_parser", "run"]


@dataclass(frozen=True)
class DemoOptions:
    """``egrasp demo``'s options: one field per flag (``egrasp demo --help``; its
    parser holds the defaults)."""

    scenario: str
    object: str | None
    noise: float
    seed: int
    method: str
    out: str
    look_at: bool
    meshcat: bool
    gripper_spec: Path | None
    replay: list[str] | None  # [DB, TRIAL_ID]


Options = DemoOptions


@contextlib.contextmanager
def _drake_info_hidden(hidden: bool):
    """Hide Drake's INFO log lines (e.g. "Meshcat listening for connections at
    ...") while the block runs, when ``hidden``: a headless run serves no view."""
    import pydrake.common  # noqa: F401  (importing it sets up the "drake" logger: first, so as not to undo ours)

    logger = logging.getLogger("drake")
    level = logger.level
    if hidden:
        logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


def run(options: DemoOptions) -> int:
    """One full simulated pick (imports pydrake); 0 when it succeeded, else 1."""
    if options.gripper_spec is not None:
        raise InputError(
            f"--gripper-spec {options.gripper_spec}: the simulated demo needs a Drake model of "
            "the gripper "
            "(its links, joints and collision geometry), and models/ has them for ag95 and "
            "robotiq_2f85 only "
            "(a scenario's gripper.model); a custom GripperSpec works with egrasp estimate "
            "--gripper-spec and "
            "with GraspEstimator in Python"
        )
    with _drake_info_hidden(not options.meshcat):
        if options.replay is not None:
            return _replay(options)
        from egrasp_drake.apps.demo import run_demo
        from egrasp_drake.apps.pick import PickOptions, TrialSetup

        result = run_demo(
            options.scenario,
            options.object,
            TrialSetup(options.noise, options.seed),
            PickOptions(method=options.method, look_at=options.look_at),
            out=options.out,
            serve_meshcat=options.meshcat,
        )
        return 0 if result.success else 1


def _replay(options: DemoOptions) -> int:
    """One stored benchmark trial, exactly as it ran; says whether the outcome repeated."""
    from egrasp_drake.apps.bench.replay import replay_arguments
    from egrasp_drake.apps.bench.store import trial_key
    from egrasp_drake.apps.demo import run_demo

    db, trial_id = options.replay
    kwargs, row = replay_arguments(db, trial_id)
    result = run_demo(out=options.out, serve_meshcat=options.meshcat, **kwargs)
    stored_lift = row["lifted_height"] if row["lifted_height"] is not None else float("nan")
    same = result.outcome == row["outcome"] and abs(result.lifted_height - stored_lift) < 1e-6
    print(
        f"stored trial {row['id']} ({trial_key(row)}, code {row['code_version']}): "
        f"{row['outcome']}, lifted {stored_lift:.4f} m; the replay "
        + (
            "reproduced it"
            if same
            else f"differs: {result.outcome}, lifted {result.lifted_height:.4f} m"
        )
    )
    return 0 if result.success else 1


def add_parser(sub) -> argparse.ArgumentParser:
    from egrasp_drake.apps.success import describe
    from egrasp_drake.methods.registry import method_names

    p = sub.add_parser(
        "demo",
        help="run one full simulated pick and write pictures of it",
        description="Run one full simulated pick headless (observe, estimate, validate, approach, "
        "close, lift, "
        "hold) and write summary.json, recording.html, camera.png, grasp.png and frame.npz.  "
        "Success: "
        f"{describe()}.  Exit status 0 on success, 1 when the pick failed, 2 on bad input.  "
        "The gripper is the scenario's (tabletop: Robotiq 2F-85; egrasp estimate's default is the "
        "AG-95).",
    )
    p.add_argument(
        "--scenario",
        default="tabletop",
        metavar="FILE",
        help="scenario YAML, or the name of one in sim/ (default tabletop: a UR10-class arm with a "
        "Robotiq 2F-85 and a wrist D455)",
    )
    p.add_argument(
        "--object",
        default=None,
        metavar="NAME",
        help="object to pick in place of the scenario's first (e.g. can, box, apple, pen)",
    )
    p.add_argument(
        "--noise",
        type=nonnegative_float,
        default=0.005,
        metavar="SIGMA",
        help="the paper's Gaussian noise on each target point, metres (default 0.005)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the placement and the noise (default 0)"
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        default="adaptive",
        help="grasp method (default adaptive)",
    )
    p.add_argument(
        "--out", default="demo_out", metavar="DIR", help="output folder (default demo_out)"
    )
    p.add_argument(
        "--look-at",
        action="store_true",
        help="aim the wrist camera at the middle of the target's placement region instead of "
        "the scenario's own observation pose",
    )
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="serve the live Meshcat view on localhost and print its URL",
    )
    p.add_argument(
        "--gripper-spec",
        type=Path,
        metavar="FILE.yaml",
        help="refused: the simulated demo has Drake models of ag95 and robotiq_2f85 only (choose "
        "one with "
        "a scenario's gripper.model); custom grippers are for egrasp estimate",
    )
    p.add_argument(
        "--replay",
        nargs=2,
        metavar=("DB", "TRIAL_ID"),
        help="re-run one trial of an egrasp bench database (its row id, or "
        "METHOD/OBJECT/BIN/NOISE/INDEX "
        "such as adaptive/can/d2/5mm/0: egrasp report DB --trials lists them) with its scene, "
        "seeds "
        "and method; the other options are ignored",
    )
    return p

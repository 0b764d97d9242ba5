"""Re-run a grid's stored trials of one object with a grasp given in the object's own frame.

``python benchmarks/grasp_in_object_frame.py DB --object scissors --at=-78.5,0,17.2
--closing 0,1,0 [--method adaptive] [--cell scissors/reach/5mm] [--indices 0,1,2]
[--opening 95]``

Each trial is run again exactly as stored (its scene, placement, noise draw, pick and
judge), but the grasp method is replaced by one that ignores the clouds and returns a
grasp fixed to the object's *true* pose at the trial's start: centre ``--at`` (mm, in the
object's frame O), straight down in W, closing along ``--closing`` (in O, made level), the
pads opened to ``--opening`` (mm; default the gripper's stroke).  The validator, the arm and
the physics are the pick's own.  So it tells what the estimator could not have done better:
a grasp that fails here fails for the arm's reach or the physics, not for the perception;
a grasp that succeeds where the estimator's failed points at the estimator.

It prints each trial's outcome beside the stored one, then the success rate with its
Wilson 95 % interval.  A diagnostic, not a method: no cloud is read.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from pydrake.math import RigidTransform

from egrasp_drake.apps.bench.replay import stored_trial
from egrasp_drake.apps.bench.report import wilson
from egrasp_drake.apps.bench.runner import limit_threads, trial_pick, trial_scenario
from egrasp_drake.apps.bench.store import ResultStore
from egrasp_drake.estimation.ellipsoid import Ellipsoid
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.estimation.gripper import GripperSpec

#: the name the fixed grasp is registered under for the re-runs
METHOD = "object_frame_grasp"


def object_frame_grasp(
    X_WO: RigidTransform,
    p_O: np.ndarray,
    closing_O: np.ndarray,
    opening: float,
    gripper: GripperSpec,
) -> Grasp:
    """The grasp straight down in W at ``X_WO * p_O`` (m), closing along ``R_WO closing_O``
    made normal to the approach, the pads ``opening`` apart (m)."""
    p_O, closing_O = np.asarray(p_O, float), np.asarray(closing_O, float)
    z = np.array([0.0, 0.0, -1.0])
    x = X_WO.rotation().matrix() @ closing_O
    x = x - (x @ z) * z
    if np.linalg.norm(x) < 1e-6:
        raise ValueError(
            f"closing {closing_O.tolist()} (in O) is vertical in W at this pose: a grasp "
            "straight down cannot close along it"
        )
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = X_WO.multiply(p_O)
    # (the validator and the pick do not read the ellipsoid; a small one about the centre)
    ell = Ellipsoid(T[:3, 3], np.full(3, 0.01), np.eye(3), "pca")
    return Grasp(T, float(opening), ell, np.pi / 2, 0.0, 0.0, mode=METHOD, gripper=gripper)


class _FixedGrasp:
    """The method the re-runs use: the grasp of :func:`object_frame_grasp` at the pose in
    ``pose["X_WO"]`` (set before each trial)."""

    name = METHOD

    def __init__(self, gripper: GripperSpec, *, pose: dict, p_O, closing_O, opening=None):
        self.gripper, self.pose = gripper, pose
        self.p_O, self.closing_O = p_O, closing_O
        self.opening = gripper.max_opening if opening is None else opening

    def estimate(self, target, environment=None, X_WB=None) -> Grasp:
        return object_frame_grasp(
            self.pose["X_WO"], self.p_O, self.closing_O, self.opening, self.gripper
        )


def _vector(text: str, name: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in text.split(",")])
    except ValueError:
        raise SystemExit(f"{name} {text!r}: expected three numbers separated by commas") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SystemExit(f"{name} {text!r}: expected three finite numbers")
    return v


def main(argv=None) -> int:
    from egrasp_drake.apps.pick import run_pick
    from egrasp_drake.methods.registry import register_method
    from egrasp_drake.systems.scenario import sample_placements

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("db")
    ap.add_argument("--object", required=True, help="the stored trials' object, e.g. scissors")
    ap.add_argument("--at", required=True, help="grasp centre in the object's frame, mm: x,y,z")
    ap.add_argument("--closing", required=True, help="closing direction in the object's frame")
    ap.add_argument("--method", default="adaptive", help="whose stored trials (default adaptive)")
    ap.add_argument("--cell", help="only this cell, e.g. can/d2/5mm (default: every cell)")
    ap.add_argument("--indices", help="comma-separated trial indices (default: all)")
    ap.add_argument("--opening", type=float, help="pad opening, mm (default: the stroke)")
    a = ap.parse_args(argv)
    p_O = 1e-3 * _vector(a.at, "--at")
    closing_O = _vector(a.closing, "--closing")
    if np.linalg.norm(closing_O) == 0:
        raise SystemExit("--closing must not be zero")
    limit_threads()
    with ResultStore(a.db, readonly=True) as s:
        rows = [
            r
            for r in s.rows()
            if r["method"] == a.method and r["object"] == a.object and r["outcome"] != "error"
        ]
    if a.cell:
        rows = [r for r in rows if r["cell"] == a.cell]
    if a.indices:
        want = {int(i) for i in a.indices.split(",")}
        rows = [r for r in rows if r["idx"] in want]
    if not rows:
        raise SystemExit(f"{a.db}: no stored {a.method} trials of {a.object!r}")
    pose: dict = {}
    register_method(
        METHOD,
        lambda gripper, **_: _FixedGrasp(
            gripper,
            pose=pose,
            p_O=p_O,
            closing_O=closing_O,
            opening=None if a.opening is None else 1e-3 * a.opening,
        ),
    )
    wins = 0
    for k, r in enumerate(rows, 1):
        trial, settings, _ = stored_trial(a.db, str(r["id"]))
        if settings.clearing or settings.vgn:
            raise SystemExit(f"{a.db}: trial {r['id']} is a clearing run; one pick a trial only")
        scenario = trial_scenario(settings, trial)
        setup, options = trial_pick(trial, settings)
        pose["X_WO"] = sample_placements(scenario, setup.placement)[scenario.objects[0].name]
        result = run_pick(scenario, None, setup, dataclasses.replace(options, method=METHOD))
        wins += result.success
        print(
            f"[{k}/{len(rows)}] {r['cell']}/{r['idx']}: stored {r['outcome']}, "
            f"with the grasp in O {result.outcome} {result.reason[:100]}",
            flush=True,
        )
    lo, hi = wilson(wins, len(rows))
    print(
        f"{wins}/{len(rows)} = {100 * wins / len(rows):.0f} % [{100 * lo:.0f}-{100 * hi:.0f}] "
        f"with the grasp at {a.at} mm closing {a.closing} in the {a.object}'s frame "
        f"(stored: {sum(r['success'] for r in rows)}/{len(rows)})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

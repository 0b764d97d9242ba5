"""Sequential clearing of a dense arrangement (the paper's Table 3): every
object of a scene grasped one after another, up to ``attempts`` tries each,
on one table whose state carries over from attempt to attempt.

One clearing run (:func:`run_clearing`):

- the objects are placed once, seeded (``TrialSetup.placement``), by the
  scenario's random placements (or by ``placement_scenario``'s: the same
  arrangement seen from another arm base);
- before each attempt the arm starts at an observation pose with the wrist
  camera aimed at the target (at the point of the table under its true
  position: the operator shows the robot which object is next; 20 objects
  spread over a metre of table do not fit one view), the scene settles for
  the pick's ``settle_time`` and the camera observes it again: each attempt is
  one :func:`~egrasp_drake.apps.pick.simulate_pick` on one diagram, from a
  fresh context holding the objects where the previous attempt left them (at
  rest; the arm's return to the observation pose is not simulated, as with
  ``free_space: kinematic``);
- **the target of an attempt** is, among the remaining objects with the
  fewest failed attempts so far, the one nearest to the arm base (horizontal
  distance of its true pose): the one an operator clearing the table from
  this side would name first.  So the table is first swept once, nearest
  first, and a target that failed is tried again (re-observed) once the
  others have had their turn and its neighbours may be gone, up to
  ``attempts`` times; then it is given up and stays on the table as an
  obstacle;
- an attempt succeeds on the simulated truth (the plant), by the pick's own
  criterion (lifted over the success height, still between the fingers);
  the grasped object is then taken out of the scene (parked far below the
  table, out of every view), and the next attempt's settling lets the rest
  come to rest;
- a dropped or displaced object stays where it lies; an object that left
  the table (fell off it) is out of the workspace: it is parked too, and if
  it was not cleared it counts as a failed target.

The run's outcome: the attempts (target, attempt number, outcome, failure
stage, ...), the cleared targets, and their counts: the paper's "attempts"
and success rate (successes / targets).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from egrasp_drake.apps.pick import (
    PickOptions,
    TrialSetup,
    cached_pick,
    object_pose,
    simulate_pick,
)
from egrasp_drake.systems.scenario import Scenario, sample_placements, support_surface_pose

__all__ = [
    "Attempt",
    "ClearingResult",
    "run_clearing",
    "park_pose",
    "pick_on_table",
    "make_attempt",
    "moved_objects",
    "PARK_DEPTH",
    "OFF_TABLE_DROP",
]

#: Removed objects are parked this far below the table top (m), 0.5 m apart.
PARK_DEPTH = 5.0
#: An object whose origin is this far below the support's top (m) has fallen off it.
OFF_TABLE_DROP = 0.05


@dataclass
class Attempt:
    """One grasp attempt of a clearing run (JSON-friendly: ``dataclasses.asdict``)."""

    number: int  # 1-based, in the run
    target: str  # the object's instance name
    model: str
    attempt: int  # 1-based, for this target
    outcome: str  # "success" or the failed stage (apps.pick)
    failure_stage: str  # "" on success
    reason: str
    lifted_height: float
    distance: float  # of the target from the arm base (m), at the attempt's start
    noise_seed: int
    t_cpu: float
    t_wall: float
    timings: dict = field(default_factory=dict)
    displaced: list[str] = field(default_factory=list)  # others moved > 1 cm by this attempt
    fell_off: list[str] = field(default_factory=list)  # objects that left the table


@dataclass
class ClearingResult:
    """A clearing run: its attempts, the targets, which were cleared and which fell off."""

    targets: list[str]
    attempts: list[Attempt]
    cleared: list[str]
    fell_off: list[str]
    max_attempts: int
    t_cpu: float
    t_wall: float

    @property
    def successes(self) -> int:
        return len(self.cleared)

    @property
    def success(self) -> bool:
        """Every target cleared."""
        return len(self.cleared) == len(self.targets)

    def stages(self) -> dict[str, int]:
        """Attempts per outcome."""
        out: dict[str, int] = {}
        for a in self.attempts:
            out[a.outcome] = out.get(a.outcome, 0) + 1
        return out

    def to_dict(self) -> dict:
        return {
            "targets": list(self.targets),
            "cleared": list(self.cleared),
            "fell_off": list(self.fell_off),
            "max_attempts": self.max_attempts,
            "n_targets": len(self.targets),
            "n_cleared": self.successes,
            "n_attempts": len(self.attempts),
            "stages": self.stages(),
            "t_cpu": self.t_cpu,
            "t_wall": self.t_wall,
            "attempts": [dataclasses.asdict(a) for a in self.attempts],
        }


def park_pose(scenario: Scenario, i: int) -> RigidTransform:
    """Where the ``i``-th object of ``scenario`` is parked once removed: ``PARK_DEPTH`` below
    the table top, 0.5 m from the others, out of every view."""
    top = support_surface_pose(scenario).translation()[2]
    return RigidTransform([-2.0 - 0.5 * i, 0.0, top - PARK_DEPTH])


def pick_on_table(
    pick, scenario, noise, seed, options, poses, target, parked, *, aim=None, observe=False
):
    """One attempt on the table as ``poses`` (name -> pose, every object) leave it: the pick
    of ``target`` with noise ``noise`` and ``seed``; returns (its result, with details, and
    the poses after it, the ``parked`` objects kept where they were)."""
    r = simulate_pick(
        pick,
        scenario,
        TrialSetup(noise, seed),
        options,
        poses=poses,
        target=target,
        aim=aim,
        details=True,
        observe=observe,
    )
    after = {n: object_pose(pick, r.details.context, n) for n in poses}
    for n in parked:  # (they fell on through the attempt: back to rest)
        after[n] = poses[n]
    return r, after


def moved_objects(names, before: dict, after: dict, skip=()) -> list[str]:
    """The objects of ``names`` (not in ``skip``) that moved more than 1 cm."""
    return [
        n
        for n in names
        if n not in skip and np.linalg.norm(after[n].translation() - before[n].translation()) > 0.01
    ]


def make_attempt(number, target, model, attempt, r, seed, c1, w1, displaced, fell_off) -> Attempt:
    """The :class:`Attempt` of the pick result ``r`` started at CPU time ``c1``, wall ``w1``."""
    return Attempt(
        number=number,
        target=target,
        model=model,
        attempt=attempt,
        outcome=r.outcome,
        failure_stage="" if r.success else r.outcome,
        reason=r.reason,
        lifted_height=r.lifted_height,
        distance=r.distance,
        noise_seed=seed,
        t_cpu=time.process_time() - c1,
        t_wall=time.perf_counter() - w1,
        timings={k: float(v) for k, v in r.timings.items()},
        displaced=displaced,
        fell_off=fell_off,
    )


def run_clearing(
    scenario: Scenario,
    setup: TrialSetup,
    options: PickOptions,
    *,
    attempts: int = 3,
    targets: int | None = None,
    placement_scenario: Scenario | None = None,
    cache: dict | None = None,
    on_attempt=None,
) -> ClearingResult:
    """Clear the table of ``scenario`` (module docstring): its first ``targets``
    objects (default all) placed by ``setup.placement`` in
    ``placement_scenario`` (default ``scenario``: another arm base sees the same
    arrangement), each tried up to ``attempts`` times.  Attempt ``n`` draws its
    noise from a seed derived from ``setup.seed`` and ``n``.  ``cache``: as
    :func:`~egrasp_drake.apps.pick.run_pick`'s.  ``on_attempt(attempt,
    result)`` is called after each attempt (for pictures: ``result`` is the
    pick's :class:`~egrasp_drake.apps.pick.TrialResult`, its details with the
    observation)."""
    from egrasp_drake.apps.bench.grid import derive_seed

    if not isinstance(attempts, int) or attempts < 1:
        raise ValueError(f"attempts must be an integer >= 1, got {attempts!r}")
    n_all = len(scenario.objects)
    if targets is None:
        targets = n_all
    if not isinstance(targets, int) or not 1 <= targets <= n_all:
        raise ValueError(
            f"targets must be an integer in 1..{n_all} (the objects of {scenario.source}), "
            f"got {targets!r}"
        )
    if placement_scenario is not None and [o.name for o in placement_scenario.objects] != [
        o.name for o in scenario.objects
    ]:
        raise ValueError(
            f"placement_scenario {placement_scenario.source} holds other objects than "
            f"{scenario.source}"
        )
    w0, c0 = time.perf_counter(), time.process_time()
    scenario = dataclasses.replace(scenario, objects=list(scenario.objects[:targets]))
    place_in = scenario
    if placement_scenario is not None:
        place_in = dataclasses.replace(
            placement_scenario, objects=list(placement_scenario.objects[:targets])
        )
    o = options.resolved()
    pick = cached_pick(scenario, o, cache)
    names = [x.name for x in scenario.objects]
    models = {x.name: x.model for x in scenario.objects}
    poses = dict(sample_placements(place_in, setup.placement))
    top = support_surface_pose(scenario).translation()[2]
    p_B = scenario.arm.base_pose.GetDeterministicValue().translation()
    parked: set[str] = set()
    cleared: list[str] = []
    fell: list[str] = []
    tries = dict.fromkeys(names, 0)
    done: list[Attempt] = []

    def park(name):
        parked.add(name)
        poses[name] = park_pose(scenario, names.index(name))

    while True:
        left = [n for n in names if n not in parked and tries[n] < attempts]
        if not left:
            break
        target = min(
            left,
            key=lambda n: (
                tries[n],
                np.hypot(*(poses[n].translation()[:2] - p_B[:2])),
                names.index(n),
            ),
        )
        tries[target] += 1
        number = len(done) + 1
        seed = derive_seed(setup.seed, "attempt", number)
        w1, c1 = time.perf_counter(), time.process_time()
        before = poses
        r, poses = pick_on_table(
            pick,
            scenario,
            setup.noise,
            seed,
            o,
            poses,
            target,
            parked,
            aim=[*poses[target].translation()[:2], top],
            observe=on_attempt is not None,
        )
        if r.success:
            cleared.append(target)
            park(target)
        displaced = moved_objects(names, before, poses, skip={target, *parked})
        fell_now = [
            n for n in names if n not in parked and poses[n].translation()[2] < top - OFF_TABLE_DROP
        ]
        for n in fell_now:
            fell.append(n)
            park(n)
        a = make_attempt(
            number, target, models[target], tries[target], r, seed, c1, w1, displaced, fell_now
        )
        done.append(a)
        if on_attempt is not None:
            on_attempt(a, r)
    return ClearingResult(
        targets=names,
        attempts=done,
        cleared=cleared,
        fell_off=fell,
        max_attempts=attempts,
        t_cpu=time.process_time() - c0,
        t_wall=time.perf_counter() - w0,
    )

"""The success criterion of a simulated pick, defined once for the demo, the
tests, the benchmark grids and the training labels.

The paper's: the target "is lifted over 20 cm with an acceleration of
4 m/s^2" and stays in the gripper.  Here the arm lifts the grasp
:data:`LIFT_HEIGHT` (2 cm more than needed, so that an object that sinks a
little between the pads on the way up still counts), its acceleration
peaking at :data:`LIFT_PEAK_ACCELERATION`, holds it :data:`HOLD_TIME`, and the
pick succeeds when the object then stands at least :data:`SUCCESS_HEIGHT`
above where it started, still between the fingers.

A benchmark grid may set other values (``sim/benchmarks/*.yaml``); these are
the defaults of the grids, of ``run_pick`` and so of ``egrasp demo``.
"""

#: how far up the object must end (m): the paper's "lifted over 20 cm"
SUCCESS_HEIGHT = 0.20
#: how far the arm lifts the grasp (m)
LIFT_HEIGHT = 0.22
#: peak acceleration of the lift (m/s^2), the paper's
LIFT_PEAK_ACCELERATION = 4.0
#: time held at the top before the outcome is judged (s)
HOLD_TIME = 1.0


def describe(
    success_height: float = SUCCESS_HEIGHT,
    lift_height: float = LIFT_HEIGHT,
    acceleration: float = LIFT_PEAK_ACCELERATION,
    hold_time: float = HOLD_TIME,
) -> str:
    """The criterion in words, e.g. for help texts and reports."""
    return (
        f"the object ends at least {success_height:.2f} m up after a {lift_height:.2f} m lift "
        f"(peak {acceleration:g} m/s^2) and a {hold_time:g} s hold, still between the fingers"
    )

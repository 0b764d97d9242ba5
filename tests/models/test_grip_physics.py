"""The grip against the physics it stands for (docs/simulation.md): the
fingers squeeze with the set grip force whatever the object's width, move
together (one motor, a symmetric linkage), and a held object slides exactly
when the Coulomb bound says it must: 2 mu F against m (g + a)."""

from __future__ import annotations

import numpy as np
import pytest
from drake_model_helpers import build, combined_mu, connect_gripper_controller, hold_box
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import ConstantVectorSource

from egrasp_drake.systems import models

#: friction of the test box: with the pads' 1.0, Drake's combined coefficient is 0.5
MU_BOX = 1.0 / 3.0


def test_the_test_box_and_the_pads_combine_to_mu_one_half():
    assert combined_mu(models.CONTACT["pad_mu"], MU_BOX) == pytest.approx(0.5)


SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    "g, width",
    [(models.ROBOTIQ_2F85, w) for w in (0.003, 0.011, 0.030, 0.066)]
    + [(models.AG95, 0.003), pytest.param(models.AG95, 0.066, marks=SLOW)],
)
def test_the_grip_force_is_the_set_force_at_any_width(g, width):
    # a scissors blade, the pen, a banana, the can: each pad presses with the
    # grip force (the old position servo squeezed 4000 N/m x width / 2: 6 N on 3 mm)
    r = hold_box(g, size=(width, 0.03, 0.03), gravity=False, height=1e-4)
    assert r["n_contacts"] == 2
    assert r["normal"] == pytest.approx(g.default_force, rel=0.02)
    assert r["opening"] == pytest.approx(
        width, abs=3e-3
    )  # the pads meet the box and sink 0.5-1 mm each


@pytest.mark.parametrize("force", [20.0, pytest.param(120.0, marks=SLOW), 235.0])
def test_the_grip_force_follows_its_setting_over_the_2f85_range(force):
    r = hold_box(
        models.ROBOTIQ_2F85, size=(0.02, 0.03, 0.03), gravity=False, height=1e-4, grip_force=force
    )
    assert r["normal"] == pytest.approx(force, rel=0.02)


@pytest.mark.parametrize("time_step", [models.CONTACT["time_step"], pytest.param(0.01, marks=SLOW)])
def test_the_issues_example_does_not_slide(time_step):
    # 0.2 kg, mu 0.5, 60 N, lifted 0.2 m at 4 m/s^2 and held: 2 mu F = 60 N against a load of 2.8 N
    r = hold_box(models.ROBOTIQ_2F85, mass=0.2, mu=MU_BOX, time_step=time_step)
    assert 2 * 0.5 * r["normal"] > 20 * r["load"]
    assert r["slide_max"] < 0.2e-3  # measured < 0.05 mm


@pytest.mark.parametrize("time_step", [models.CONTACT["time_step"], 0.01])
@pytest.mark.parametrize("ratio, slides", [(1.25, False), (0.8, True)])
def test_a_held_box_slides_only_beyond_the_coulomb_bound(ratio, slides, time_step):
    # 3 kg: F* = m (g + a) / (2 mu) = 41.4 N.  At 0.8 F* (33 N) it is held at rest
    # (2 mu F = 33 N > m g = 29 N) and lost during the lift's acceleration; at 1.25 F* it stays.
    m, a = 3.0, 4.0
    bound = m * (9.81 + a) / (2 * 0.5)
    force = ratio * bound
    assert 2 * 0.5 * force > m * 9.81
    r = hold_box(
        models.ROBOTIQ_2F85, mass=m, mu=MU_BOX, grip_force=force, accel=a, time_step=time_step
    )
    if slides:
        assert r["slide"] > 0.05  # it slid out of the pads (measured: it falls)
    else:
        assert r["slide_max"] < 0.5e-3  # measured < 0.1 mm


@pytest.mark.parametrize("time_step", [models.CONTACT["time_step"], pytest.param(0.01, marks=SLOW)])
def test_a_closing_axis_along_gravity_holds_the_box_where_it_was_grasped(time_step):
    # the hand on its side: the box's 2 kg (20 N) pull along the closing axis, on the lower finger
    r = hold_box(models.ROBOTIQ_2F85, mass=2.0, mu=1.0, tilt_deg=90, time_step=time_step)
    assert r["slide_max"] < 0.3e-3  # measured < 0.1 mm (the uncoupled fingers: 2.2 mm)


@pytest.mark.parametrize(
    "g", [models.ROBOTIQ_2F85, pytest.param(models.AG95, marks=SLOW)], ids=["robotiq_2f85", "ag95"]
)
def test_the_fingers_move_together(g):
    # a box fixed 8 mm off the centre: the fingers are one mechanism, so the first pad
    # to touch stops both (independent fingers would both close on it, asymmetrically)
    builder, plant, sg, parser = build()
    (hand,) = parser.AddModelsFromUrl(g.url)
    X_WG = RigidTransform(RollPitchYaw(np.pi, 0, 0), [0, 0, 0.5])
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(g.mount_frame, hand),
        X_WG @ RigidTransform([0, 0, -g.grasp_depth]),
    )
    width, offset = 0.03, 0.008
    from pydrake.geometry import AddCompliantHydroelasticProperties, ProximityProperties

    props = ProximityProperties()
    AddCompliantHydroelasticProperties(0.01, models.CONTACT["object_modulus"], props)
    plant.RegisterCollisionGeometry(
        plant.world_body(),
        X_WG @ RigidTransform([offset, 0, 0]),
        Box(width, 0.03, 0.03),
        "fixed_box",
        props,
    )
    plant.Finalize()
    closed = builder.AddSystem(ConstantVectorSource([0.0]))
    connect_gripper_controller(builder, plant, hand, g, closed.get_output_port())
    sim = Simulator(builder.Build())
    pc = plant.GetMyContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(pc, hand, [0.5 * g.max_opening] * 2)
    sim.AdvanceTo(1.0)
    q_left, q_right = plant.GetPositions(pc, hand)
    assert q_left == pytest.approx(q_right, abs=1e-4)
    # both stopped where the right pad (on +x) met the box's +x face, at offset + width / 2 in G
    assert q_right == pytest.approx(offset + 0.5 * width, abs=2e-3)


@pytest.mark.parametrize(
    "mass, time_step",
    [
        (0.02, 0.01),
        (0.2, models.CONTACT["time_step"]),
        pytest.param(0.02, models.CONTACT["time_step"], marks=SLOW),
    ],
)
def test_the_squeeze_is_the_models_compliance_whatever_the_mass_and_step(mass, time_step):
    # an 11 mm box (the pen's width) at 60 N sinks ~0.5 mm into each pad, as the hydroelastic
    # models say; with SAP's default near-rigid threshold (1.0) a 20 g one sank 3 mm at 10 ms
    r = hold_box(
        models.ROBOTIQ_2F85,
        size=(0.011, 0.011, 0.03),
        mass=mass,
        gravity=False,
        height=1e-4,
        time_step=time_step,
    )
    assert r["normal"] == pytest.approx(60.0, rel=0.02)
    assert 0.011 - r["opening"] < 1.5e-3  # measured 1.1-1.2 mm in all; 6.1 mm before

"""Grasp methods by name."""

import pytest

from egrasp_drake import AG95, GraspEstimationError
from egrasp_drake.methods.registry import make_method, method_names, register_method
from tests.estimation.scenes import tabletop


def test_builtin_modes_are_the_ellipsoid_estimator():
    scene = tabletop("can", seed=0)
    for name in ("adaptive", "paper"):
        m = make_method(name, AG95)
        assert m.name == name and m.params.mode == name and m.params.gripper is AG95
        g = m.estimate(scene.target, scene.environment)
        assert g.mode == name and g.width <= AG95.max_opening


def test_unknown_method_names_the_known_ones():
    with pytest.raises(
        GraspEstimationError, match="unknown grasp method 'gpd'; known: adaptive, paper"
    ):
        make_method("gpd", AG95)


def test_registered_method_is_found_and_listed():
    class Fixed:
        name = "fixed"

        def __init__(self, gripper):
            self.gripper = gripper

        def estimate(self, target, environment=None, X_WB=None):
            raise GraspEstimationError("fixed finds nothing")

    register_method("fixed", Fixed)
    try:
        assert "fixed" in method_names()
        with pytest.raises(GraspEstimationError, match="fixed finds nothing"):
            make_method("fixed", AG95).estimate(None)
    finally:
        from egrasp_drake.methods import registry

        registry._REGISTRY.pop("fixed")

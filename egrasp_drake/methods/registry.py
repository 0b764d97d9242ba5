"""Grasp methods by name: the ellipsoid estimator's two modes and the baselines.

A *grasp method* is any object with ``name`` and
``estimate(target, environment=None, X_WB=None) -> Grasp`` (ranked
alternatives in ``Grasp.candidates``), raising ``GraspEstimationError`` when
it finds nothing.  The Drake grasp system, the pick, the CLI and the
benchmark harness take methods by name from here, so a new method is one
``register_method`` call.

Built in: ``adaptive`` and ``paper`` (:class:`GraspEstimator`).  Registered
lazily (imported on first use, so their dependencies stay optional):
``antipodal`` (GPD-style sampler) and ``pointnet`` (PointNetGPD-style
learned scorer, needs the ``learning`` extra).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Protocol

from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.grasp import GraspEstimator
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.params import GraspEstimatorParams


class GraspMethod(Protocol):
    name: str

    def estimate(self, target, environment=None, X_WB=None) -> Grasp: ...


def _ellipsoid(mode: str) -> Callable[..., GraspMethod]:
    def make(gripper: GripperSpec, **params) -> GraspMethod:
        est = GraspEstimator(GraspEstimatorParams(gripper=gripper, mode=mode, **params))
        est.name = mode
        return est

    return make


#: name -> factory(gripper, **params), or "module:function" imported on first use
_REGISTRY: dict[str, Callable[..., GraspMethod] | str] = {
    "adaptive": _ellipsoid("adaptive"),
    "paper": _ellipsoid("paper"),
    "antipodal": "egrasp_drake.methods.antipodal:make_antipodal",
    "pointnet": "egrasp_drake.methods.pointnet:make_pointnet",
}

_EXTRA_HINT = {
    "pointnet": "it needs the learning extra: pip install -e '.[learning]' (torch==2.13.0)"
}


def register_method(name: str, factory: Callable[..., GraspMethod] | str) -> None:
    """Add (or replace) a method: ``factory(gripper, **params)`` returns it."""
    _REGISTRY[name] = factory


def method_names() -> list[str]:
    """Every registered method name (some may need optional dependencies)."""
    return list(_REGISTRY)


def make_method(name: str, gripper: GripperSpec, **params) -> GraspMethod:
    """The method called ``name`` for ``gripper``; clear errors for unknown or unavailable ones."""
    if name not in _REGISTRY:
        raise GraspEstimationError(f"unknown grasp method {name!r}; known: {', '.join(_REGISTRY)}")
    factory = _REGISTRY[name]
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            hint = _EXTRA_HINT.get(name, f"{module} is not available")
            raise GraspEstimationError(
                f"grasp method {name!r} cannot be loaded: {hint} ({exc})"
            ) from None
        _REGISTRY[name] = factory
    return factory(gripper, **params)

"""Grasp methods by name: the ellipsoid estimator's two modes and the baselines.

A *grasp method* is any object with ``name`` and
``estimate(target, environment=None, X_WB=None) -> Grasp`` (ranked
alternatives in ``Grasp.candidates``), raising ``GraspEstimationError`` when
it finds nothing.  The Drake grasp system, the pick, the CLI and the
benchmark harness take methods by name from here, so a new method is one
``register_method`` call.

Built in: ``adaptive`` and ``paper`` (:class:`GraspEstimator`); imported on first use (so
their dependencies stay optional): ``antipodal`` (GPD-style sampler) and ``pointnet``
(PointNetGPD-style learned scorer, needs the ``learning`` extra).  Another package adds a
method as an entry point of the group :data:`~egrasp_drake.estimation.plugins.GRASP_METHODS`
(:mod:`~egrasp_drake.estimation.plugins`), looked up after these.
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
from egrasp_drake.estimation.plugins import GRASP_METHODS, load_plugin, plugin_names


class GraspMethod(Protocol):
    name: str

    def estimate(self, target, environment=None, X_WB=None) -> Grasp: ...


def _ellipsoid(mode: str) -> Callable[..., GraspMethod]:
    def make(gripper: GripperSpec, **params) -> GraspMethod:
        est = GraspEstimator(GraspEstimatorParams(gripper=gripper, mode=mode, **params))
        est.name = mode
        return est

    return make


#: name -> factory(gripper, **params), or "module:function" imported on first use; the
#: entry points of GRASP_METHODS (other packages' methods) are looked up after these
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
    return list(_REGISTRY) + [n for n in plugin_names(GRASP_METHODS) if n not in _REGISTRY]


def make_method(name: str, gripper: GripperSpec, **params) -> GraspMethod:
    """The method called ``name`` for ``gripper``; clear errors for unknown or unavailable ones."""
    # the own registry first: reading the installed entry points costs milliseconds, and the
    # pick asks for its method on every trial
    if name not in _REGISTRY and name not in plugin_names(GRASP_METHODS):
        known = ", ".join(method_names())
        raise GraspEstimationError(f"unknown grasp method {name!r}; known: {known}")
    factory = _REGISTRY.get(name)
    if factory is None or isinstance(factory, str):
        try:
            if factory is None:
                factory = load_plugin(GRASP_METHODS, name)
            else:
                module, _, attr = factory.partition(":")
                factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            hint = _EXTRA_HINT.get(name, f"{factory} is not available")
            raise GraspEstimationError(
                f"grasp method {name!r} cannot be loaded: {hint} ({exc})"
            ) from None
        _REGISTRY[name] = factory
    return factory(gripper, **params)

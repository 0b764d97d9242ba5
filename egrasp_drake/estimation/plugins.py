"""Backends above layer 1, found by name: the package's entry points.

Layer 1 never imports the layers above it, not even inside a function
(docs/design.md).  The backends that need them -- the PointNet grasp scorer
and the MobileSAM segmenter, both torch, in :mod:`egrasp_drake.learning` --
are named in ``pyproject.toml`` under the entry-point groups
:data:`GRASP_METHODS` and :data:`SEGMENTERS`; the registries of
:mod:`~egrasp_drake.estimation.methods` and
:mod:`~egrasp_drake.estimation.segmentation` load them from there on first
use, so the dependency points from the learning layer (which registers) to
this one (which looks up), and another package can add a backend the same way.
"""

from __future__ import annotations

from importlib.metadata import entry_points

#: entry-point group of grasp methods: ``name = "module:factory"``, ``factory(gripper, **params)``
GRASP_METHODS = "egrasp_drake.grasp_methods"
#: entry-point group of segmenters: ``name = "module:factory"``, ``factory(**params)``
SEGMENTERS = "egrasp_drake.segmenters"


def plugin_names(group: str) -> list[str]:
    """The names registered in the entry-point ``group`` (in the order installed)."""
    return [ep.name for ep in entry_points(group=group)]


def load_plugin(group: str, name: str):
    """The object the entry point ``name`` of ``group`` names (importing its module), or None
    when no entry point has that name.  Import errors of the module (a missing optional
    dependency) propagate to the caller, which knows what to tell the user."""
    for ep in entry_points(group=group, name=name):
        return ep.load()
    return None

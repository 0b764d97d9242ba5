"""Backends above layer 1, found by name: the package's entry points.

Layer 1 never imports the layers above it, not even inside a function
(docs/design.md).  The backend that needs one -- the MobileSAM segmenter (torch, in
:mod:`egrasp_drake.methods.mobilesam`) -- is named in ``pyproject.toml`` under the
entry-point group :data:`SEGMENTERS`; :mod:`~egrasp_drake.estimation.segmentation`'s
registry loads it from there on first use, so the dependency points from the methods layer
(which registers) to this one (which looks up).  Another package can add a segmenter the
same way, or a grasp method under :data:`GRASP_METHODS` (which
:mod:`~egrasp_drake.methods.registry` looks up after its own).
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

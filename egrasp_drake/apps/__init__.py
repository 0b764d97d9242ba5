"""Layer 3: applications built on the estimator and the Drake systems.

* :mod:`egrasp_drake.apps.cli` -- the ``egrasp`` command line
  (``egrasp estimate --example can --environment-example``).

Application modules import heavy dependencies (pydrake, open3d) inside the
commands that need them, so that importing this package stays cheap.
"""

"""Layer 3: applications built on the estimator and the Drake systems.

* :mod:`egrasp_drake.apps.cli` -- the ``egrasp`` command line, one module per
  command (``egrasp estimate --example can --environment-example``);
* :mod:`egrasp_drake.apps.pick` -- the simulated pick trial (``run_pick``);
  :mod:`egrasp_drake.apps.demo` -- one pick with pictures;
* :mod:`egrasp_drake.apps.bench` -- the benchmark harness (grids, store, runner, reports);
* :mod:`egrasp_drake.apps.pointnet_labels` -- labelled candidates for the PointNet scorer.

Application modules import heavy dependencies (pydrake, open3d) inside the
commands that need them, so that importing this package stays cheap.
"""

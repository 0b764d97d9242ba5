"""Grasp methods beside the paper's: the registry every system takes methods from
(:mod:`~egrasp_drake.methods.registry`), the GPD-style antipodal sampler
(:mod:`~egrasp_drake.methods.antipodal`), and the learned components (torch, the ``learning``
extra): a PointNetGPD-style grasp scorer (:mod:`~egrasp_drake.methods.pointnet`) and a MobileSAM
segmentation backend (:mod:`~egrasp_drake.methods.mobilesam`).  The paper's method itself lives
in :mod:`egrasp_drake.estimation`; nothing here is imported by it, and the torch modules are
imported only when such a method is asked for by name."""

"""Layer 1: camera geometry, cloud processing, ellipsoid fitting, grippers and
the grasp estimator.  Pure numpy/scipy/open3d: nothing here imports pydrake
at import time (only ``to_rigid_transform`` does, lazily)."""

"""Layer 1 must not import pydrake (docs/design.md: imports point downwards only)."""

import subprocess
import sys


def test_estimation_layer_does_not_import_pydrake():
    code = (
        "import sys, numpy as np\nimport egrasp_drake\nfrom egrasp_drake.estimation import "
        "camera, cloud, noise, ellipsoid, grasp, gripper, synthetic\nfrom egrasp_drake import "
        "GraspEstimator\nfrom egrasp_drake.estimation.synthetic import ellipsoid_surface\ng = "
        "GraspEstimator().estimate(ellipsoid_surface([0.04, 0.02, 0.015], 500, 0).points)\nassert "
        "'pydrake' not in sys.modules, 'layer 1 pulled in pydrake'\ng.X_WG\nassert 'pydrake' in "
        "sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

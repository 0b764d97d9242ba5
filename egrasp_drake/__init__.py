"""egrasp_drake: training-free ellipsoid grasp estimation with a Drake stack."""

"""Learned components (torch, the ``learning`` extra): a PointNetGPD-style
grasp scorer and a MobileSAM segmentation backend.  Nothing here is imported
by the rest of the package unless such a method is asked for by name."""

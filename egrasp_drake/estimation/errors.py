"""Exceptions of the estimation layer.

Every error is a ``ValueError`` so callers that already guard numeric input
with ``except ValueError`` keep working; the message always names the problem
and the offending value.
"""


class EgraspError(ValueError):
    """Base class of the errors this package raises for bad input."""


class PointCloudError(EgraspError):
    """A point cloud or depth image cannot be used (shape, dtype, NaN, size)."""


class GraspEstimationError(EgraspError):
    """Bad input to the grasp estimator, or no feasible grasp (the message says why)."""

"""Sensor noise models: the paper's per-point Gaussian noise and a stereo
depth-camera model.

Layer 1: numpy only, no pydrake.  Every random function takes ``seed``: an
int, a ``numpy.random.Generator`` (used as is, so a caller can thread one
generator through a trial) or None (fresh OS entropy).  The same int seed
always gives the same output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.camera import D455_BASELINE, depth_to_metres
from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.estimation.validation import as_points

__all__ = ["add_gaussian_noise", "stereo_depth_sigma", "StereoDepthNoise"]

SeedLike = int | np.random.Generator | None


def _rng(seed: SeedLike) -> np.random.Generator:
    if isinstance(seed, (bool, float)):
        # default_rng(True) or default_rng(1.5) would be accepted or fail obscurely.
        raise EgraspError(f"seed = {seed!r} must be an int, a numpy Generator or None")
    return np.random.default_rng(seed)


def _nonneg(value, name: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise EgraspError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(f) or f < 0.0:
        raise EgraspError(f"{name} = {value!r} must be finite and >= 0")
    return f


def _positive(value, name: str) -> float:
    f = _nonneg(value, name)
    if f == 0.0:
        raise EgraspError(f"{name} = {value!r} must be positive")
    return f


def add_gaussian_noise(points, sigma: float, seed: SeedLike = None) -> np.ndarray:
    """Add zero-mean Gaussian noise of std ``sigma`` (metres) to every coordinate.

    The paper's noise model (Section 3.1): ``p_i' = p_i + n_i`` with
    ``n_i ~ N(0, sigma^2 I_3)``, independent per point and per axis; the paper
    uses sigma = 0.005, 0.010 and 0.015 m.  The noise is isotropic, so the
    frame of ``points`` does not matter.

    ``points`` (N, 3) in metres goes through :func:`as_points` (rows with NaN
    or inf are dropped, an empty or malformed cloud raises
    :class:`PointCloudError`).  Returns a new (N, 3) float64 array; the input
    is never modified.  ``sigma = 0`` returns a copy.
    """
    pts = as_points(points)
    s = _nonneg(sigma, "sigma")
    rng = _rng(seed)
    return pts + rng.normal(0.0, 1.0, size=pts.shape) * s


def stereo_depth_sigma(z, focal_px: float, baseline: float = D455_BASELINE, subpixel: float = 0.08):
    """Axial (depth) standard deviation of an active-stereo camera, metres.

    ``sigma_z = z^2 * subpixel / (focal_px * baseline)``: depth is
    ``z = f b / disparity``, so a disparity error of ``subpixel`` pixels
    becomes ``dz = z^2 / (f b) * d(disparity)`` -- the RMS error grows with
    the square of the distance (Intel's depth-accuracy white paper for the
    D400 series; subpixel ~0.08 px is its typical value in good texture).

    ``z`` metres (scalar or array, any shape); ``focal_px`` the depth
    camera's focal length in pixels (``fx`` of the depth intrinsics);
    ``baseline`` metres (D455: 0.095).  Returns a float or an array of ``z``'s
    shape.
    """
    f = _positive(focal_px, "focal_px")
    b = _positive(baseline, "baseline")
    sp = _nonneg(subpixel, "subpixel")
    zz = np.asarray(z, dtype=float)
    out = zz * zz * (sp / (f * b))
    return float(out) if out.ndim == 0 else out


@dataclass
class StereoDepthNoise:
    """Depth-image noise of an active stereo camera (RealSense D4xx-like).

    Applied to a depth image, in this order:

    1. axial error: each valid pixel gets ``z + N(0, stereo_depth_sigma(z)^2)``
       (its error grows as z^2; lateral error, which grows only as z, is
       neglected);
    2. edge dropout: a valid pixel whose depth differs from a 4-neighbour's by
       more than ``edge_jump`` metres (an occlusion boundary, where stereo
       matching fails) is set to 0 with probability ``edge_dropout``;
    3. random dropout: exactly ``round(dropout * n_valid)`` of the ``n_valid``
       valid input pixels, chosen uniformly, are set to 0.

    Fields: ``baseline`` metres, ``subpixel`` disparity RMS in pixels,
    ``dropout`` and ``edge_dropout`` fractions in [0, 1], ``edge_jump``
    metres.  Defaults are the D455's baseline and Intel's typical subpixel
    error.
    """

    baseline: float = D455_BASELINE
    subpixel: float = 0.08
    dropout: float = 0.02
    edge_dropout: float = 0.0
    edge_jump: float = 0.05

    def __post_init__(self):
        _positive(self.baseline, "baseline")
        _nonneg(self.subpixel, "subpixel")
        _positive(self.edge_jump, "edge_jump")
        for name in ("dropout", "edge_dropout"):
            p = _nonneg(getattr(self, name), name)
            if p > 1.0:
                raise EgraspError(f"{name} = {p} must be a fraction in [0, 1]")

    def sigma(self, z, focal_px: float):
        """Axial std in metres at depth ``z`` metres (see :func:`stereo_depth_sigma`)."""
        return stereo_depth_sigma(z, focal_px, self.baseline, self.subpixel)

    def apply(
        self, depth, focal_px: float, seed: SeedLike = None, depth_scale: float | None = None
    ) -> np.ndarray:
        """Return a noisy copy of ``depth`` as a float32 image in metres.

        ``depth`` is (H, W) (or Drake's (H, W, 1)) in metres, or an integer
        image with ``depth_scale`` (metres per unit).  Invalid input pixels
        (0, NaN, inf) come out as 0, as do dropped pixels and the (practically
        impossible) ones the noise pushes to z <= 0.  Output shape (H, W);
        deterministic for an int ``seed``.
        """
        d = depth_to_metres(depth, depth_scale)
        f = _positive(focal_px, "focal_px")
        rng = _rng(seed)
        valid = np.isfinite(d) & (d > 0.0)
        out = np.zeros(d.shape, dtype=np.float64)
        z = d[valid]
        # Draw for every valid pixel even when subpixel is 0 so the random
        # stream (and hence the dropout pattern) does not depend on it.
        out[valid] = z + rng.standard_normal(z.size) * self.sigma(z, f)

        if self.edge_dropout > 0.0:
            edge = _depth_edges(np.where(valid, d, 0.0), valid, self.edge_jump)
            hit = edge & (rng.random(d.shape) < self.edge_dropout)
            out[hit] = 0.0

        n_valid = int(valid.sum())
        n_drop = int(round(self.dropout * n_valid))
        if n_drop > 0:
            flat_valid = np.flatnonzero(valid)
            drop = rng.choice(flat_valid, size=n_drop, replace=False)
            out.reshape(-1)[drop] = 0.0

        out[~(out > 0.0)] = 0.0
        return out.astype(np.float32)


def _depth_edges(d: np.ndarray, valid: np.ndarray, jump: float) -> np.ndarray:
    """Valid pixels with a 4-neighbour more than ``jump`` metres nearer or farther.

    An invalid neighbour counts as an edge too: stereo holes grow at the
    border of a region the matcher already lost.
    """
    edge = np.zeros(d.shape, dtype=bool)
    dv = np.abs(np.diff(d, axis=0)) > jump
    dh = np.abs(np.diff(d, axis=1)) > jump
    edge[:-1, :] |= dv
    edge[1:, :] |= dv
    edge[:, :-1] |= dh
    edge[:, 1:] |= dh
    return edge & valid

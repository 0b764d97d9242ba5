"""The depth-image noise of the VGN / GIGA clutter-removal protocol (the Dex-Net 2.0 model).

GIGA's ``apply_noise(img, noise_type="dex")`` (``src/vgn/perception.py`` of
UT-Austin-RPL/GIGA; Mahler et al. 2017, Dex-Net 2.0, Section 5.1): the whole
depth image is multiplied by one draw of ``Gamma(k = 1000, theta = 0.001)``
(mean 1, standard deviation 1/sqrt(1000) = 3.2 %: a per-image scale error),
and, with probability 1/2, zero-mean Gaussian noise of 5 mm drawn at a quarter
of the resolution and upsampled (cubic) is added to the valid pixels
(correlated noise, blobs of ~4 pixels).

Layer-2 helper with no pydrake: ``DexNetDepthNoise.apply`` has the signature of
``estimation.noise.StereoDepthNoise.apply``, so the target extraction
(``TargetExtractionParams.stereo_noise``) applies either to the depth image it
receives, seeded by the trial's noise draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from egrasp_drake.estimation.camera import depth_to_metres

__all__ = ["DexNetDepthNoise", "DEPTH_NOISE_MODELS", "make_depth_noise"]


@dataclass(frozen=True)
class DexNetDepthNoise:
    """Per-image Gamma scale and, with probability ``gp_probability``, a
    ``gp_sigma`` (m) Gaussian field drawn at ``1 / gp_rescale`` of the
    resolution, upsampled with a cubic spline (the module docstring)."""

    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    gp_sigma: float = 0.005
    gp_rescale: int = 4
    gp_probability: float = 0.5

    def __post_init__(self):
        for name in ("gamma_shape", "gamma_scale", "gp_rescale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"DexNetDepthNoise.{name} must be positive, got {v!r}")
        if not (np.isfinite(self.gp_sigma) and self.gp_sigma >= 0):
            raise ValueError(f"DexNetDepthNoise.gp_sigma must be >= 0 (m), got {self.gp_sigma!r}")
        if not 0.0 <= self.gp_probability <= 1.0:
            raise ValueError(
                f"DexNetDepthNoise.gp_probability must be in [0, 1], got {self.gp_probability!r}"
            )

    def draw(self, shape: tuple[int, int], rng: np.random.Generator):
        """The scale factor and the additive field (None half the time) for an image of
        ``shape``: what :meth:`apply` adds, for tests."""
        scale = float(rng.gamma(self.gamma_shape, self.gamma_scale))
        field = None
        if rng.random() < self.gp_probability:
            h, w = shape
            k = int(self.gp_rescale)
            small = rng.normal(0.0, self.gp_sigma, size=(max(1, h // k), max(1, w // k)))
            field = ndimage.zoom(small, (h / small.shape[0], w / small.shape[1]), order=3)
            field = field[:h, :w]
        return scale, field

    def apply(self, depth, focal_px: float = 0.0, seed=None, depth_scale: float | None = None):
        """A noisy float32 copy of ``depth`` (metres; invalid pixels stay 0).  ``focal_px``
        is unused (the signature of ``StereoDepthNoise.apply``); ``seed`` an int, a numpy
        Generator or None."""
        d = depth_to_metres(depth, depth_scale)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        valid = np.isfinite(d) & (d > 0.0)
        scale, field = self.draw(d.shape, rng)
        out = np.where(valid, d * scale, 0.0)
        if field is not None:
            out[valid] += field[valid]
        out[~(out > 0.0)] = 0.0
        return out.astype(np.float32)


#: ``PickOptions.depth_noise`` names: the noise models the target extraction can apply.
DEPTH_NOISE_MODELS = ("", "dexnet")


def make_depth_noise(name: str):
    """The depth-noise model called ``name`` (``""``: none)."""
    if name not in DEPTH_NOISE_MODELS:
        raise ValueError(
            f"depth noise {name!r} unknown; known: {', '.join(repr(n) for n in DEPTH_NOISE_MODELS)}"
        )
    return DexNetDepthNoise() if name == "dexnet" else None

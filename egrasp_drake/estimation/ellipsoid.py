"""Ellipsoid modelling of a target cloud (paper Section 2.3.1).

``fit_ellipsoid(points, method)`` with ``method`` one of

* ``"algebraic"`` -- the paper's linear least-squares quadric
  ``A x^2 + B y^2 + C z^2 + 2D xy + 2E xz + 2F yz + 2G x + 2H y + 2I z = 1``,
  with the centre ``c = -M^-1 v`` and semi-axes ``sqrt(k / lambda_i)``,
  ``k = 1 + c^T M c`` (docs/paper_notes.md corrects the printed formulas).  Raises
  :class:`GraspEstimationError` when the quadric is not an ellipsoid.
* ``"constrained"`` -- the same normal equations with a Tikhonov term that
  pulls the solution towards the quadric of the PCA ellipsoid; the weight
  grows from zero until the quadric is a *plausible* ellipsoid (M positive
  definite, k > 0, semi-axes no longer than ``max_radius_ratio`` times the
  cloud's own extent, centre inside the cloud's inflated bounding box).  It
  therefore never returns a hyperboloid or a huge flat ellipsoid on
  single-view or noisy clouds.  The result's ``regularization`` says how
  strong the pull was (0: the unregularised fit was already good).
* ``"pca"`` -- the covariance ellipsoid: principal axes of the points,
  centre and semi-axes from robust (2nd-98th percentile) ranges along them.
* ``"auto"`` (default) -- ``constrained``, reported as ``"algebraic"`` when
  no regularisation was needed, and ``"pca"`` when the cloud is too small
  or degenerate for a quadric.

Every fit works in normalised coordinates (points minus their mean, divided
by their RMS radius).  The paper fits raw coordinates; normalising changes
nothing in the family of quadrics but makes the fit translation- and
scale-invariant and well conditioned.

Accuracy, measured by ``tests/estimation/test_ellipsoid.py`` over random
poses (the bounds asserted there):

* full ellipsoid surfaces, sigma 0-15 mm: centre within 1.5 sigma + 1 mm,
  long axis within 3 degrees when a/b >= 1.5, radii within 1.5 sigma + 2 mm.
* single-view (half-visible) ellipsoids: centre within 0.35 c + 1.5 sigma
  + 2 mm, where c is the true short semi-axis; long axis within 6 degrees.
* boxes and cylinders (not ellipsoids): centre within 0.25 of the smallest
  box dimension + 1.5 sigma, long axis within 5 degrees, each semi-axis
  within [0.8, 1.8] times the box's half extent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import make_transform, to_rigid_transform
from egrasp_drake.estimation.validation import as_points

FIT_METHODS = ("auto", "algebraic", "constrained", "pca")

#: fewest points for which a 9-parameter quadric is attempted under "auto"
MIN_QUADRIC_POINTS = 30


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid in W.

    Attributes:
        center: (3,) centre, metres.
        radii: (3,) semi-axes a >= b >= c, metres.
        R: (3, 3) rotation whose columns are the long, middle and short axes
            (det R = +1).
        method: the fit actually used: "algebraic", "constrained" or "pca".
        rms_residual: RMS of the normalised algebraic distance
            ``|q^T diag(1/r^2) q - 1|`` of the fitted points (0 on a perfect fit; the
            algebraic fits take it from the normal equations, which resolve it down to
            about 1e-8, not to 0).
        regularization: weight of the pull towards the PCA prior (0 when none).
    """

    center: np.ndarray
    radii: np.ndarray
    R: np.ndarray
    method: str
    rms_residual: float = 0.0
    regularization: float = 0.0

    def matrix(self) -> np.ndarray:
        """X_WE as a 4x4 homogeneous matrix (E: the ellipsoid's axis frame)."""
        return make_transform(self.R, self.center)

    @property
    def X_WE(self):
        """X_WE as a pydrake ``RigidTransform``."""
        return to_rigid_transform(self.matrix())

    @property
    def axes(self) -> np.ndarray:
        """(3, 3) rows: long, middle, short unit axes."""
        return self.R.T

    def half_extent_along(self, directions: np.ndarray) -> np.ndarray:
        """Support function: half the ellipsoid's width along each unit direction.

        ``directions`` is (3,) or (K, 3); returns a scalar or (K,).
        """
        d = np.asarray(directions, dtype=float)
        local = d @ self.R
        return np.sqrt(np.sum((local * self.radii) ** 2, axis=-1))

    def algebraic_distance(self, points: np.ndarray) -> np.ndarray:
        """``q^T diag(1/r^2) q - 1`` for each point: < 0 inside, 0 on, > 0 outside."""
        q = (np.asarray(points, dtype=float) - self.center) @ self.R
        return np.sum((q / self.radii) ** 2, axis=1) - 1.0

    def contains(self, points: np.ndarray, inflate: float = 0.0) -> np.ndarray:
        """Mask of points inside the ellipsoid with every semi-axis grown by ``inflate``."""
        q = (np.asarray(points, dtype=float) - self.center) @ self.R
        return np.sum((q / (self.radii + inflate)) ** 2, axis=1) <= 1.0

    def surface_points(self, n: int = 500, seed: int = 0) -> np.ndarray:
        """``n`` points on the surface (for plots and tests)."""
        rng = np.random.default_rng(seed)
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        return (u * self.radii) @ self.R.T + self.center

    def to_dict(self) -> dict:
        """JSON-friendly description."""
        return {
            "center": self.center.tolist(),
            "radii": self.radii.tolist(),
            "R": self.R.tolist(),
            "method": self.method,
            "rms_residual": float(self.rms_residual),
            "regularization": float(self.regularization),
        }


@dataclass(frozen=True)
class _Normalised:
    """Points mapped to ``(p - mean) / scale`` with their design-matrix moments.

    Coordinates are stored transposed, (3, N): numpy's element-wise loops run
    over the long axis then, several times faster than over rows of three."""

    mean: np.ndarray
    scale: float
    qt: np.ndarray
    normal_matrix: np.ndarray  # D^T D (9 x 9)
    rhs: np.ndarray  # D^T 1 (9,)


def _design_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    return np.column_stack(
        (x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z)
    )


def design_matrix(points: np.ndarray) -> np.ndarray:
    """The paper's N x 9 design matrix of raw coordinates (the fit solves D X = 1)."""
    return _design_matrix(np.asarray(points, dtype=float))


def _normalise(points: np.ndarray) -> _Normalised:
    pt = np.ascontiguousarray(points.T)
    n = pt.shape[1]
    mean = pt.sum(axis=1) / n
    ct = pt - mean[:, None]
    scale = float(np.sqrt(np.einsum("ij,ij->", ct, ct) / n))
    if not scale > 1e-9:
        raise GraspEstimationError(
            f"points are coincident: RMS distance from their mean is {scale:.3g} m"
        )
    qt = ct
    qt *= 1.0 / scale
    x, y, z = qt
    Dt = np.empty((9, n))
    np.multiply(x, x, out=Dt[0])
    np.multiply(y, y, out=Dt[1])
    np.multiply(z, z, out=Dt[2])
    np.multiply(x, 2.0 * y, out=Dt[3])
    np.multiply(x, 2.0 * z, out=Dt[4])
    np.multiply(y, 2.0 * z, out=Dt[5])
    np.multiply(qt, 2.0, out=Dt[6:9])
    return _Normalised(mean, scale, qt, Dt @ Dt.T, Dt.sum(axis=1))


def _quadric_to_ellipsoid(theta: np.ndarray):
    """Centre, radii (unsorted), eigenvectors of the quadric ``theta`` in normalised
    coordinates, or None when it is not a real ellipsoid."""
    A, B, C, D, E, F = theta[:6]  # the quadratic terms; theta[6:9] the linear ones
    M = np.array([[A, D, E], [D, B, F], [E, F, C]])
    v = np.array(theta[6:9])
    lam, vecs = np.linalg.eigh(M)
    if not lam[0] > 1e-12 * max(abs(lam[-1]), 1e-300):
        return None
    c = -np.linalg.solve(M, v)
    k = 1.0 + c @ M @ c
    if not k > 0:
        return None
    return c, np.sqrt(k / lam), vecs


def _sorted_frame(radii: np.ndarray, vecs: np.ndarray):
    """Sort semi-axes descending, columns to match, det +1, and a deterministic sign
    (each axis' largest-magnitude component positive) so equal clouds give equal frames."""
    order = np.argsort(-radii, kind="stable")
    radii = radii[order]
    R = vecs[:, order].copy()
    idx = np.argmax(np.abs(R), axis=0)
    signs = np.sign(R[idx, np.arange(3)])
    signs[signs == 0] = 1.0
    R *= signs
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1.0
    return radii, R


def _pca_prior(nm: _Normalised, quantile: float = 0.02):
    """Centre, radii and axes (normalised coordinates) of the PCA ellipsoid."""
    n = nm.qt.shape[1]
    cov = nm.qt @ nm.qt.T / n
    _, vecs = np.linalg.eigh(cov)
    proj = vecs.T @ nm.qt
    lo_k = int(quantile * (n - 1))
    hi_k = n - 1 - lo_k
    part = np.sort(proj, axis=1)  # a two-kth np.partition is several times slower
    lo, hi = part[:, lo_k], part[:, hi_k]
    centre_local = 0.5 * (lo + hi)
    radii = np.maximum(0.5 * (hi - lo), 1e-6)
    return vecs @ centre_local, radii, vecs


def _moment_prior(nm: _Normalised):
    """Centre (the mean, 0 here) and semi-axes sqrt(3 var) of the cloud's covariance:
    exact for a full sphere's surface, and a cheap, always-valid regularisation target."""
    # the design matrix's last three columns are 2q, so D^T D holds 4 * sum q q^T
    cov = nm.normal_matrix[6:9, 6:9] / (4.0 * nm.qt.shape[1])
    lam, vecs = np.linalg.eigh(cov)
    return np.zeros(3), np.sqrt(3.0 * np.maximum(lam, 1e-12)), vecs


def _ellipsoid_quadric(centre: np.ndarray, radii: np.ndarray, axes: np.ndarray):
    """The quadric vector theta (``q^T M q + 2 v^T q = 1`` form) of an ellipsoid."""
    Mp = axes @ np.diag(1.0 / radii**2) @ axes.T
    s = 1.0 - centre @ Mp @ centre  # (q - c)^T Mp (q - c) = 1  <=>  q^T Mp q - 2 c^T Mp q = s
    if abs(s) < 1e-9:
        # the prior surface passes through the normalised origin: the "= 1"
        # normalisation cannot express it; nudge the constant.
        s = 1e-9 if s >= 0 else -1e-9
    M = Mp / s
    v = -(Mp @ centre) / s
    return np.array([M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2], v[0], v[1], v[2]])


def _residual(qt: np.ndarray, centre, radii, vecs) -> float:
    # rows of (vecs / radii)^T map a point to its coordinates in unit-sphere units
    W = (vecs / radii).T
    local = W @ qt - (W @ centre)[:, None]
    f = np.einsum("ij,ij->j", local, local) - 1.0
    return float(np.sqrt(f @ f / f.size))


def _quadric_rms(nm: _Normalised, theta: np.ndarray, centre, radii, vecs) -> float:
    """RMS of ``q^T diag(1/r^2) q - 1`` from the normal equations, without touching the points.

    The fitted quadric satisfies ``d(q) . theta - 1 = k (q^T (M/k) q - 1)``, so its
    residual is the algebraic one scaled by k, and ``|D theta - 1|^2`` is
    ``theta^T N theta - 2 theta^T D^T 1 + n``.
    """
    n = nm.qt.shape[1]
    A, B, C, D, E, F = theta[:6]
    M = np.array([[A, D, E], [D, B, F], [E, F, C]])
    k = 1.0 + centre @ M @ centre
    sq = theta @ nm.normal_matrix @ theta - 2.0 * theta @ nm.rhs + n
    return float(np.sqrt(max(sq, 0.0) / n) / k)


def _make(nm: _Normalised, centre, radii, vecs, method, regularization, theta=None) -> Ellipsoid:
    if theta is None:
        rms = _residual(nm.qt, centre, radii, vecs)
    else:
        rms = _quadric_rms(nm, theta, centre, radii, vecs)
    radii, R = _sorted_frame(np.asarray(radii, dtype=float), np.asarray(vecs, dtype=float))
    return Ellipsoid(
        center=nm.mean + nm.scale * np.asarray(centre),
        radii=nm.scale * radii,
        R=R,
        method=method,
        rms_residual=rms,
        regularization=float(regularization),
    )


def _plausible(centre, radii, prior_centre, prior_radii, max_radius_ratio: float) -> bool:
    # Bounds in normalised units: the fitted ellipsoid may complete a
    # half-visible surface (hence a generous ratio), but not balloon.
    # (the array methods and sqrt(d . d), what np.max and np.linalg.norm compute, without their
    # dispatch)
    largest_prior = prior_radii.max()
    if radii.max() > max_radius_ratio * largest_prior + 0.05:
        return False
    d = centre - prior_centre
    return bool(np.sqrt(d.dot(d)) <= 2.0 * largest_prior + 0.05)


def fit_ellipsoid(
    points,
    method: str = "auto",
    max_radius_ratio: float = 2.0,
) -> Ellipsoid:
    """Fit an ellipsoid to an (N, 3) cloud in W (see the module docstring).

    Args:
        points: (N, 3) array, metres; rows with NaN/inf are dropped.
        method: "auto", "algebraic", "constrained" or "pca".
        max_radius_ratio: largest semi-axis a constrained fit may have, as a
            multiple of the cloud's own largest half-extent.

    Raises:
        GraspEstimationError: fewer than 10 finite points, coincident or
            collinear points, an unknown method, or (``algebraic`` only) a
            quadric that is not an ellipsoid.
    """
    if method not in FIT_METHODS:
        raise GraspEstimationError(
            f"unknown ellipsoid fit method {method!r}; choose one of {FIT_METHODS}"
        )
    pts = as_points(points, "target cloud", min_points=10, error=GraspEstimationError)
    nm = _normalise(pts)
    prior_c, prior_r, prior_axes = _moment_prior(nm)
    second = prior_r[1] * nm.scale
    if prior_r[1] < 1e-4 * prior_r[2]:
        raise GraspEstimationError(
            f"points are collinear: their second principal extent is {second:.3g} m"
        )

    if method == "pca" or (method == "auto" and pts.shape[0] < MIN_QUADRIC_POINTS):
        return _make(nm, *_pca_prior(nm), "pca", 0.0)

    if method == "algebraic":
        try:
            theta = np.linalg.solve(nm.normal_matrix, nm.rhs)
        except np.linalg.LinAlgError:
            theta = np.linalg.lstsq(nm.normal_matrix, nm.rhs, rcond=None)[0]
        parts = _quadric_to_ellipsoid(theta)
        if parts is None:
            raise GraspEstimationError(
                "the algebraic least-squares quadric is not an ellipsoid "
                "(its quadratic form is not positive definite or k <= 0); "
                "use method='constrained' or 'auto' on partial or noisy clouds"
            )
        return _make(nm, *parts, "algebraic", 0.0, theta=theta)

    # constrained / auto: ridge towards the PCA quadric, weight growing by
    # decades; the 9x9 system is re-solved each time (microseconds).
    N, rhs = nm.normal_matrix, nm.rhs
    theta_prior = _ellipsoid_quadric(prior_c, prior_r, prior_axes)
    scale = np.trace(N) / 9.0
    weights = [0.0] + [scale * 10.0**e for e in range(-6, 4)]
    eye = np.eye(9)
    for w in weights:
        try:
            theta = np.linalg.solve(N + w * eye, rhs + w * theta_prior)
        except np.linalg.LinAlgError:
            continue
        parts = _quadric_to_ellipsoid(theta)
        if parts is None:
            continue
        centre, radii, vecs = parts
        if not _plausible(centre, radii, prior_c, prior_r, max_radius_ratio):
            continue
        if w == 0.0:
            name = "algebraic" if method == "auto" else "constrained"
        else:
            name = "constrained"
        return _make(nm, centre, radii, vecs, name, w / scale, theta=theta)
    return _make(nm, *_pca_prior(nm), "pca", 0.0)

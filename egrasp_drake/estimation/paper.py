"""The paper's method as printed (Sections 2.3.1-2.3.3), read as ``docs/paper_notes.md`` says.

One function a step, in the paper's order (``mode="paper"`` of
:class:`~egrasp_drake.estimation.grasp.GraspEstimator` runs them through :func:`paper_grasp`):

1. :func:`initial_frame` (2.3.1): the gripper frame from the ellipsoid frame C_t: closing
   (prismatic) axis along the short axis, approach along -y of C_t (the middle axis), tilt axis
   along the long axis (a quarter turn about x of C_t); where that ends with the fingers
   closing steeper than 45 degrees on the support, across the middle axis (our reading,
   ``paper_level_closing``);
2. :func:`pitch` (2.3.2): the rotation by theta(d, h) (the 2-D Gaussian,
   :meth:`~egrasp_drake.estimation.params.GraspEstimatorParams.pitch_angle`) about the tilt
   axis, d and h measured in the arm base frame B;
3. :func:`yaw_minimising_variance` (2.3.3): the rotation by alpha about the closing axis that
   minimises J(alpha) = Var{z_i(alpha)} of the neighbourhood cloud P_r projected on the
   approach.  J is a quadratic form in (cos alpha, sin alpha), so the minimiser is the
   eigenvector of the 2x2 covariance of P_r in the (approach, tilt) plane: solved exactly
   instead of by gradient descent.  J does not tell the two signs of the approach apart; the
   sign is chosen so the gripper comes from the empty side (P_r's centroid beyond the object).

The grasp centre is the ellipsoid centre, backed off along the approach until the project's one
hand model passes (the paper checks nothing for collision).
"""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation.ellipsoid import Ellipsoid
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import make_transform
from egrasp_drake.estimation.grasp_types import Grasp, GraspGroup
from egrasp_drake.estimation.hand import HandModel, Surroundings
from egrasp_drake.estimation.params import GraspEstimatorParams
from egrasp_drake.estimation.shape import base_geometry, pregrasp_opening, unit, widths_along


def initial_frame(ell: Ellipsoid, across: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Section 2.3.1: (closing, approach, tilt) axes in W of the initial gripper frame, G = C_t
    turned a quarter about its x axis: closing along the short axis z_t, approach along -y_t,
    tilt along the long axis x_t.  ``across=1`` (our reading, where the paper is silent, see
    :func:`paper_grasp`): the same quarter turn with the two short axes' roles exchanged,
    closing along the middle axis y_t, approach along z_t."""
    x_t, y_t, z_t = ell.R[:, 0], ell.R[:, 1], ell.R[:, 2]
    if across == 1:
        return y_t, z_t, x_t
    return z_t, -y_t, x_t


#: a closing axis within this of the support's plane is level (rad)
LEVEL_TILT = np.radians(45.0)


def pitch(
    closing: np.ndarray, approach: np.ndarray, tilt: np.ndarray, theta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Section 2.3.2: (closing, approach) turned by ``theta`` (rad) about the ``tilt`` axis."""
    c, s = np.cos(theta), np.sin(theta)
    return (
        c * closing + s * np.cross(tilt, closing),
        c * approach + s * np.cross(tilt, approach),
    )


def yaw_minimising_variance(
    nbr: np.ndarray, closing: np.ndarray, approach: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """Section 2.3.3: the approach turned about ``closing`` by the alpha that minimises
    J(alpha), the variance of the neighbourhood cloud ``nbr`` (P_r, (n, 3) in W) along it.

    Returns ``(approach, alpha, J)``; with fewer than 3 points of P_r the approach is kept
    (alpha = 0, J = 0).  Of the two signs J does not tell apart, the approach points from the
    object (``centre``) towards P_r's centroid, so that the gripper comes from the empty side.
    """
    if nbr.shape[0] < 3:
        return approach, 0.0, 0.0
    u = approach
    v = np.cross(closing, approach)  # the axis approach turns into for alpha > 0
    uv = (nbr - nbr.mean(axis=0)) @ np.column_stack((u, v))
    cov = uv.T @ uv / uv.shape[0]
    w, vecs = np.linalg.eigh(cov)
    a_u, a_v = vecs[:, 0]
    alpha = float(np.arctan2(a_v, a_u))
    turned = a_u * u + a_v * v
    if (nbr.mean(axis=0) - centre) @ turned < 0:
        turned, alpha = -turned, alpha + np.pi
    return turned, alpha, float(w[0])


def paper_grasp(
    params: GraspEstimatorParams,
    hand: HandModel,
    tgt,
    ell: Ellipsoid,
    nbr: np.ndarray,
    T_WB,
    surroundings: Surroundings,
) -> Grasp:
    """The paper's grasp of the target ``tgt`` (its ellipsoid ``ell``, P_r ``nbr``), the arm base
    at ``T_WB``: the three steps above, then backed off along the approach until ``hand`` passes
    against ``surroundings``.  Raises :class:`GraspEstimationError` when the short axis is wider
    than the stroke or no depth is free."""
    p, g = params, params.gripper
    widths, _, _ = widths_along(tgt, ell, ell.R.T)
    if widths[2] + g.width_margin > g.max_opening:
        raise GraspEstimationError(
            f"object too wide for the gripper: short-axis width {widths[2]:.3g} m "
            f"+ margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
            "(paper mode closes across the short axis only)"
        )
    d, h, up_W, _ = base_geometry(ell.center, T_WB)
    theta = p.pitch_angle(d, h)

    def steps(across: int):
        closing, approach, tilt = initial_frame(ell, across)
        closing, approach = pitch(closing, approach, tilt, theta)
        approach, yaw, J = yaw_minimising_variance(nbr, closing, approach, ell.center)
        approach = unit(approach)
        closing = unit(closing - (closing @ approach) * approach)
        return closing, approach, yaw, J

    closing, approach, yaw, J = steps(2)
    # our reading where the paper is silent: its three steps leave the closing axis where the
    # pitch turned the short axis, and its yaw (about that axis) cannot level it.  Where that
    # closing stands steeper than LEVEL_TILT on the support (a lying pen, banana or box, whose
    # short axis is near the table's normal), one finger would go under the object; the same
    # steps from the frame with the two short axes exchanged are taken when they end level
    # and the middle axis fits the gripper
    if (
        p.paper_level_closing
        and surroundings.has_plane
        and abs(closing @ surroundings.normal) > np.sin(LEVEL_TILT)
        and widths[1] + g.width_margin <= g.max_opening
    ):
        alt = steps(1)
        if abs(alt[0] @ surroundings.normal) <= np.sin(LEVEL_TILT):
            closing, approach, yaw, J = alt
    R = np.column_stack((closing, np.cross(approach, closing), approach))
    elevation = float(np.arcsin(np.clip(-approach @ up_W, -1, 1)))
    yaw = float((yaw + np.pi) % (2 * np.pi) - np.pi)
    # the pitch turned the closing axis away from the short axis: measure again
    width, extent, _ = widths_along(tgt, ell, closing[None])
    if width[0] + g.width_margin > g.max_opening:
        raise GraspEstimationError(
            f"object too wide for the gripper: width {width[0]:.3g} m along the pitched closing "
            f"axis + margin {g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name} "
            f"(paper mode: short axis {widths[2]:.3g} m, pitch {np.degrees(theta):.1f} deg)"
        )
    opening = float(pregrasp_opening(g, width, extent)[0])
    # the paper checks nothing for collision; we check its pose with the one hand model,
    # backing off along the approach (from the centre, up to the fingers' length) until free
    Rn, origin, o = R[None], ell.center[None], np.array([opening])
    lowest = np.array([-g.finger_length])
    shift = hand.free_shift(Rn, origin, o, surroundings, np.zeros(1), lowest)[0]
    if not np.isfinite(shift):
        why = (
            "it comes from the support's far side"
            if surroundings.has_plane and approach @ surroundings.normal > 0
            else "the hand meets the support or the environment at every depth up to "
            f"{1e3 * g.finger_length:.0f} mm back from the ellipsoid centre"
        )
        raise GraspEstimationError(
            f"paper mode: the paper's pose is not collision-free ({why}); "
            f"approach {np.round(approach, 3).tolist()}, opening {1e3 * opening:.1f} mm"
        )
    grasp = Grasp(
        make_transform(R, ell.center + shift * approach),
        opening,
        ell,
        elevation,
        yaw,
        J,
        closing_axis=2,
        depth_shift=float(-shift),
        mode="paper",
        gripper=g,
    )
    grasp.candidates = GraspGroup.from_grasps([grasp])
    return grasp

"""Placing the open hand on approach lines: the adaptive mode's depth, recentring and opening
search against the hand model (:class:`HandPlacer`)."""

from __future__ import annotations

import numpy as np

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.hand import HandModel, Surroundings, segment_box_shifts
from egrasp_drake.estimation.kernels import masked_kth
from egrasp_drake.estimation.params import GraspEstimatorParams


class HandPlacer:
    """Places the open hand of :class:`HandModel` on approach lines through given centres.

    For each orientation and opening:

    1. with ``recentre``, the hand moves along y_G over the part its pads
       reach (:meth:`_across`); for a ``part``, also along x_G to the middle
       of what of the target lies in the fingers' sweep (the target's points
       and the solid below them, :meth:`HandModel.sweep_extent`), whose
       width, with the margin, the opening then clears;
    2. it takes the deepest depth along z_G at which it passes the hand
       model's contract (no obstacle in its boxes, clear of the support
       plane), no deeper than where its housing meets the target, and deep
       enough that the pads cover ``min_pad_overlap`` of the target's depth in
       the closing column;
    3. at that depth the opening is checked against the sweep again (widened
       and placed again where it must be): wider than the stroke, the
       fingers would be inside the object, and the hand is rejected.

    The target (not the environment: it is what the hand will touch) is
    tested on at most ``max_target_points`` points, through robust order
    statistics; the environment on every obstacle.
    """

    max_target_points = 600
    max_part_points = 2400

    def __init__(
        self,
        hand: HandModel,
        surroundings: Surroundings,
        target: np.ndarray,
        p: GraspEstimatorParams,
        part: bool = False,
        noise: float = 0.0,
        observed: np.ndarray | None = None,
        sensor_noise: float = 0.0,
        beyond_centre: float = 0.0,
    ):
        self.hand, self.g, self.p, self.surroundings = hand, hand.gripper, p, surroundings
        self.part = part
        # the points the camera saw (not the single view's completion): how high the object
        # really stands where the pads close, above its support
        self.observed = None
        if observed is not None and surroundings.has_plane:
            # (a median of a few dozen noisy points is not enough: a denser sample)
            self.observed = observed[:: max(1, -(-observed.shape[0] // self.max_part_points))]
            self.observed_height = surroundings.height(self.observed)
        # the whole object: its points scatter about its surface by ``noise`` (its extremes lie
        # beyond it); a part: ``noise`` is the points' spacing, and the rest of the object beside
        # the part must stay out of the fingers even between the points seen of it
        self.noise = -0.5 * float(noise) if part else float(noise)
        # the sensor's noise (``noise`` also holds the ellipsoid's misfit): the outermost of the
        # whole object's points lie a few of it beyond its surface
        self.sensor_noise = 0.0 if part else min(float(noise), float(sensor_noise))
        # how far beyond the centres along the approach the hand may go (the support and the
        # housing permitting): a low object's ellipsoid centre lies high, where its top's many
        # points pull it, and pads stopped there pinch it by its upper edge
        self.beyond_centre = float(beyond_centre)
        # a part is judged against the rest of the object: on a denser sample, whose spacing
        # (not the cloud's) the sweep is widened by
        cap = self.max_part_points if part else self.max_target_points
        stride = max(1, -(-target.shape[0] // cap))
        self.grow = 0.5 * float(noise) * np.sqrt(stride) if part else 0.0
        self.target = target[::stride]
        # the target rests on the support too: it is solid below what is seen of it
        self.target_columns = (
            np.maximum(surroundings.height(self.target), 0.0)
            if surroundings.has_plane
            else np.zeros(self.target.shape[0])
        )

    def _housing_shift(self, T: np.ndarray, D: np.ndarray, widen: float = 0.0) -> np.ndarray:
        """How far back (<= 0, along z_G) the hand must stay for its housing (``widen`` wider
        either side along y_G) to clear the target (its points T (n, 3, m), local, and the
        columns below them along D (n, 3))."""
        g = self.g
        hx, hy = 0.5 * g.housing[0], 0.5 * g.housing[1] + widen
        top = g.tip_offset - g.finger_length
        c = self.p.collision_clearance
        kern = kernels.compiled()
        if kern is not None:
            lo_min = kern.housing_lo(
                T,
                D,
                self.target_columns,
                -hx - c,
                hx + c,
                -hy - c,
                hy + c,
                top - g.housing[2],
                top,
                c,
            )
            return np.minimum(self.beyond_centre, lo_min - 1e-7)
        lo, _ = segment_box_shifts(
            T.transpose(1, 0, 2),
            D.T[:, :, None],
            self.target_columns,
            (-hx, hx),
            (-hy, hy),
            (top - g.housing[2], top),
            self.p.collision_clearance,
        )
        return np.minimum(self.beyond_centre, lo.min(axis=1) - 1e-7)

    def _across(self, T: np.ndarray, shifts: np.ndarray, openings: np.ndarray) -> np.ndarray:
        """Where along y_G to move each hand so its pads sit across what they will
        grip: the middle (2nd-98th percentile) of the target between the fingers
        in the pads' depth band, within two pad widths either side; limited to a
        pad width, and 0 for moves under a tenth of it."""
        g = self.g
        y_lo, y_hi, nb = _robust_range(
            T, 1, openings, 2.5 * g.pad_width, shifts - g.tip_offset, shifts + g.tip_offset
        )
        across = np.where(nb >= 5, 0.5 * (y_lo + y_hi), 0.0)
        across = np.clip(across, -g.pad_width, g.pad_width)
        return np.where(np.abs(across) > 0.1 * g.pad_width, across, 0.0)

    def place(
        self, R: np.ndarray, openings: np.ndarray, centres: np.ndarray, recentre: bool = False
    ):
        """For rotations R (n, 3, 3), pad openings (n,) and centres (n, 3) the approach lines
        pass through: (ok (n,), origins (n, 3), reasons (n,), openings (n,)): where each
        hand's G sits, and the opening, widened where the target needs it."""
        g, p, hand, surr = self.g, self.p, self.hand, self.surroundings
        n = R.shape[0]
        rows = np.arange(n)
        tip = g.tip_offset
        half_y = 0.5 * g.pad_width
        openings = openings.copy()
        D = hand._down(R, surr)

        # 1. the hand over what it will grip, at the depth its housing allows (the housing
        # tested a pad width wider along y_G, so that the move along y_G below keeps it clear)
        T = hand.local(R, centres, self.target)
        widen = g.pad_width if recentre else 0.0
        s_hi = self._housing_shift(T, D, widen)
        offset = np.zeros((n, 3))
        if recentre:
            offset[:, 1] = self._across(T, s_hi, openings)
            T[:, 1] -= offset[:, 1:2]
        if self.part:
            # a part's centre is a summary of a slab of the cloud: centre the pads on the run of
            # the part they reach (not for the whole object, where a single view's missing far
            # side would pull the hand towards the camera)
            x_lo, x_hi = hand.sweep_run(T, D, self.target_columns, s_hi, grow=self.grow)
            mid = np.where(np.isfinite(x_lo), 0.5 * (x_lo + x_hi), 0.0)
            offset[:, 0] = np.where(np.abs(mid) > 1e-3, mid, 0.0)
            T[:, 0] -= offset[:, 0:1]
            openings = np.maximum(
                openings, np.where(np.isfinite(x_lo), x_hi - x_lo + g.width_margin, 0.0)
            )
            openings = np.minimum(openings, g.max_opening)
            s_hi = self._housing_shift(T, D, widen)
        origins = centres + (R @ offset[:, :, None])[:, :, 0]

        # the target's robust (2nd-98th percentile) depth range in the closing column
        z_lo, z_hi, cnt = _robust_range(T, 2, openings, half_y)
        seen = cnt >= 5
        z_min, z_max = np.where(seen, z_lo, 0.0), np.where(seen, z_hi, 0.0)
        bite = p.min_pad_overlap * np.minimum(g.pad_length, z_max - z_min)
        # deep enough that the pads reach ``bite`` into the target's depth range
        s_lo = np.where(seen, z_min + bite - tip, np.inf)

        # 2. the deepest free depth: the support as a half-space, then every obstacle; no
        # deeper than lets the fingertips stand clear of the target's near side at the pregrasp
        s_top = np.minimum(s_hi, hand.plane_limit(R, origins, openings, surr))
        s_pre = None
        if p.pregrasp_distance > 0:
            s_pre = np.where(seen, z_min + p.pregrasp_distance - p.pregrasp_clearance - tip, np.inf)
            s_top = np.minimum(s_top, s_pre)
        shifts = hand.free_shift(R, origins, openings, surr, s_top, s_lo, plane=False)

        # 3. what of the target lies in the fingers' sweep at that depth.  A part: the fingers
        # must find room beside it (the far side of a ring or of a handle's loop, beyond a
        # finger, is not in the way); the whole object: the opening clears all of the sweep
        # (less the noise)
        def needed(idx):
            at = np.where(np.isfinite(shifts[idx]), shifts[idx], s_hi[idx])
            if self.part:
                return hand.finger_gap(
                    T[idx], D[idx], self.target_columns, at, openings[idx], grow=self.grow
                )
            x_lo, x_hi = hand.sweep_extent(T[idx], D[idx], self.target_columns, at)
            half = np.fmax(np.abs(x_lo), np.abs(x_hi)) - max(
                self.noise, p.target_noise_sweep * self.sensor_noise
            )
            # the margin is what the opening should leave; the fingers need only the clearance
            need = np.where(np.isfinite(half), 2.0 * half + g.width_margin, 0.0)
            return np.where(
                need - g.width_margin + 2.0 * p.collision_clearance <= g.max_opening,
                np.minimum(need, g.max_opening),
                np.nan,
            )

        # the whole object: where its opening was clamped to the stroke (elsewhere the opening
        # already clears the points, see _widths_along)
        check = rows if self.part else np.flatnonzero(openings >= g.max_opening - 1e-9)
        need = np.zeros(n)
        need[check] = needed(check)
        redo = np.flatnonzero(np.isfinite(need) & (need > openings + 1e-9))
        if redo.size:
            openings[redo] = need[redo]
            s_top[redo] = np.minimum(
                s_hi[redo], hand.plane_limit(R[redo], origins[redo], openings[redo], surr)
            )
            if s_pre is not None:
                s_top[redo] = np.minimum(s_top[redo], s_pre[redo])
            shifts[redo] = hand.free_shift(
                R[redo], origins[redo], openings[redo], surr, s_top[redo], s_lo[redo], plane=False
            )
            need[redo] = needed(redo)
        too_narrow = ~np.isfinite(need) | (need > openings + 1e-9)
        placed = np.isfinite(shifts)
        shifts = np.where(placed, shifts, 0.0)
        lo, hi = shifts - tip, shifts + tip
        overlap = np.minimum(hi, z_max) - np.maximum(lo, z_min)
        reach_ok = (cnt >= 5) & (overlap >= bite - 1e-9)

        # near the support, the pads must reach up the object by min_contact_height (3 mm): a
        # scissors' 2.5 mm blade above fingertips 1.5 mm over the table gives them 1 mm to squeeze
        thin = np.zeros(n, dtype=bool)
        if self.observed is not None and p.min_contact_height > 0:
            tips = origins + (shifts + tip)[:, None] * R[:, :, 2]
            tip_h = surr.height(tips)
            near = placed & (tip_h < g.pad_length) & (R[:, :, 2] @ surr.normal < -0.5)
            if near.any():
                Q = hand.local(R[near], tips[near], self.observed)
                col = (np.abs(Q[:, 0]) < 0.5 * openings[near][:, None]) & (
                    np.abs(Q[:, 1]) <= half_y
                )
                cnt_o = col.sum(axis=1)
                # the median height of what is seen between the pads: its top, as noise is symmetric
                # (side walls seen pull it down: a low object is then judged thinner, not thicker)
                med = masked_kth(col, self.observed_height, np.maximum(cnt_o - 1, 0) // 2)
                # (and too little seen between the pads to tell is too thin too)
                thin[near] = (cnt_o < 5) | (med - tip_h[near] < p.min_contact_height)
        ok = placed & reach_ok & ~too_narrow & ~thin
        reasons = np.full(n, "", dtype=object)
        if ok.all():
            # every mask below marks hands that are not ok: none to name (the common chunk, and
            # a dozen small numpy calls saved)
            return ok, origins + shifts[:, None] * R[:, :, 2], reasons, openings
        reasons[thin] = (
            "too thin where the pads close (they would touch less than min_contact_height of it)"
        )
        reasons[too_narrow] = "object wider than the stroke in the fingers' sweep"
        reasons[~reach_ok] = "pads would miss the object"
        reasons[~placed & (s_top >= s_lo)] = (
            "environment in the hand at every depth the pads reach the object"
        )
        reasons[~placed & (s_top < s_lo)] = (
            "pads would miss the object (support or housing too close)"
        )
        if s_pre is not None:
            reasons[~placed & (s_pre < s_lo)] = (
                "the pads reach the object only from a pregrasp that touches it "
                "(pregrasp_distance too short)"
            )
        reasons[cnt < 5] = "nothing between the pads"
        return ok, origins + shifts[:, None] * R[:, :, 2], reasons, openings


def _robust_range(T, axis, openings, y_half, z_lo=None, z_hi=None):
    """The target's robust (2nd-98th percentile) range of coordinate ``axis`` in each hand's
    frame between its fingers: its points T (n, 3, m) with |x| < openings / 2, |y| <=
    ``y_half`` and, when given, z in [z_lo, z_hi] (each (n,)).  Returns (lo, hi, count), lo
    and hi +inf where no point is there."""
    kern = kernels.compiled()
    if kern is not None:
        n = T.shape[0]
        no_band = z_lo is None
        return kern.robust_range(
            T,
            axis,
            0.5 * openings,
            y_half,
            np.full(n, -np.inf) if no_band else np.asarray(z_lo, dtype=float),
            np.full(n, np.inf) if no_band else np.asarray(z_hi, dtype=float),
            no_band,
        )
    sel = (np.abs(T[:, 1]) <= y_half) & (np.abs(T[:, 0]) < 0.5 * openings[:, None])
    if z_lo is not None:
        sel &= (T[:, 2] >= z_lo[:, None]) & (T[:, 2] <= z_hi[:, None])
    count = sel.sum(axis=1)
    k_lo = (0.02 * np.maximum(count - 1, 0)).astype(int)
    k_hi = np.minimum(np.maximum(count - 1 - k_lo, 0), T.shape[2] - 1)
    lo, hi = masked_kth(sel, T[:, axis], k_lo, k_hi)
    return lo, hi, count

"""The adaptive mode (default; ``docs/algorithm.md``).

* closing directions: the ellipsoid's axes the gripper can span (width + margin <= opening),
  sweeps in the planes of two axes, and sweeps normal to the preferred approaches (the
  support's normal, a cone's axis);
* about each, approach directions over 360 degrees and the preferred ones, scored by
  ``J(alpha)`` (normalised), the pitch prior (the Gaussian theta(d, h) read as the preferred
  elevation of the approach below B's horizontal), a penalty for approaching towards the arm
  base, and the closing width; an optional approach cone is a hard constraint;
* candidates are placed in cost order by
  :class:`~egrasp_drake.estimation.placement.HandPlacer`: the deepest depth along the approach
  at which the hand model passes, the housing behind the target, the pads over what they grip;
* the best distinct candidates are returned, ranked; where the whole object gives none, grasps
  of parts of it (narrow places of its footprint on the support, slabs of its cloud) are looked
  for the same way.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from egrasp_drake.estimation.ellipsoid import Ellipsoid, fit_ellipsoid
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import make_transform
from egrasp_drake.estimation.grasp_types import SAME_ANGLE, Grasp, GraspGroup, same_grasps
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.hand import HandModel, Surroundings, _plane_frame
from egrasp_drake.estimation.params import GraspEstimatorParams
from egrasp_drake.estimation.placement import HandPlacer
from egrasp_drake.estimation.shape import (
    base_geometry,
    cross_rows,
    pregrasp_opening,
    row_norms,
    unit,
    widths_along,
)


class AdaptivePlanner:
    """The adaptive mode's search, for one set of parameters and one hand model."""

    def __init__(self, params: GraspEstimatorParams, hand: HandModel):
        self.params = params
        self.hand = hand
        # constants of the parameters alone, made on first use (see _sweeps, _yaw_basis):
        # (the parameter they were made for, the arrays)
        self._sweep_cache = None
        self._yaw_cache = None

    def preferred_directions(self, T_WB, surroundings: Surroundings) -> list[np.ndarray]:
        """Approach directions (W) the candidates always include where a closing allows:
        straight onto the support (or down B's z without one), and the cone's axis."""
        down = -surroundings.normal if surroundings.has_plane else -T_WB[:3, 2]
        dirs = [down]
        if self.params.approach_cone is not None:
            dirs.append(self.params.approach_cone.direction)
        return dirs

    def _sweeps(self):
        """What :meth:`closing_directions` sweeps that depends on ``closing_step`` alone: the
        three axes and the sweeps in the planes of two of them (local, one array), and the
        cosines and sines of a sweep from 0 (for the planes normal to the preferred approaches).
        Kept for the ``closing_step`` they were made for (remade if it changes): the same
        arrays, bit for bit, without a dozen small numpy calls an estimate."""
        key = self.params.closing_step
        if self._sweep_cache is None or self._sweep_cache[0] != key:
            steps = max(int(round(np.pi / self.params.closing_step)), 1)
            phi = np.arange(1, steps) * (np.pi / steps)
            dirs_local = [np.eye(3)]
            for i, j in ((0, 1), (0, 2), (1, 2)):
                d = np.zeros((phi.size, 3))
                d[:, i], d[:, j] = np.cos(phi), np.sin(phi)
                dirs_local.append(d)
            full = np.concatenate(([0.0], phi))
            arrays = _frozen(np.concatenate(dirs_local), np.cos(full), np.sin(full))
            self._sweep_cache = (key, arrays)
        return self._sweep_cache[1]

    def _yaw_basis(self):
        """(cos, sin) of the ``yaw_samples`` approach angles over 360 degrees, kept after the
        first call for that number (see :meth:`_sweeps`)."""
        K = int(self.params.yaw_samples)
        if self._yaw_cache is None or self._yaw_cache[0] != K:
            alpha = np.arange(K) * (2 * np.pi / K)
            self._yaw_cache = (K, _frozen(np.cos(alpha), np.sin(alpha)))
        return self._yaw_cache[1]

    def closing_directions(
        self, tgt, ell: Ellipsoid, preferred: list[np.ndarray], part: bool = False
    ):
        """Closing directions the gripper can span, with the width along each.

        The ellipsoid's axes, plus directions every ``closing_step`` in each
        plane of two axes (for a can or an apple two semi-axes are nearly equal,
        their eigenvectors are arbitrary, and the useful closing direction
        lies between them), plus the same sweep in the plane normal to each
        ``preferred`` approach (so that the approach itself is a candidate:
        straight down, or an approach cone's axis).  Returns the directions
        (W), the width and the pre-grasp opening along each (see
        :func:`~egrasp_drake.estimation.shape.widths_along`; for a ``part``,
        :meth:`part_widths`), the
        nearest ellipsoid axis, an approach basis vector u for each, and the
        smallest width seen (all arrays empty when nothing fits).
        """
        g = self.params.gripper
        axes_sweeps, cos_full, sin_full = self._sweeps()
        dirs_local = [axes_sweeps]
        for a_W in preferred:
            a = ell.R.T @ a_W
            # start the sweep from the ellipsoid axis most normal to the approach
            e = _EYE3[int(np.argmin(np.abs(a)))]
            e1 = unit(e - (e @ a) * a)
            e2 = cross_rows(a, e1)
            dirs_local.append(np.outer(cos_full, e1) + np.outer(sin_full, e2))
        dl = np.concatenate(dirs_local)
        # the sweeps share directions (an axis, a preferred plane's start): keep one of each
        # (a direction and its opposite are the same closing)
        dup = np.triu(np.abs(dl @ dl.T) > np.cos(SAME_ANGLE), 1).any(axis=0)
        dl = dl[~dup]
        if part:
            widths, extents = self.part_widths(tgt, dl @ ell.R.T)
            sigma = 0.0
            # a part's width is measured on its points: the fingers need the clearance, and
            # the opening keeps what it can of the margin
            fits = widths + 2.0 * self.params.collision_clearance <= g.max_opening
        else:
            widths, extents, sigma = widths_along(tgt, ell, dl @ ell.R.T)
            fits = widths + g.width_margin <= g.max_opening
        smallest = float(widths.min())
        dl, widths, extents = dl[fits], widths[fits], extents[fits]
        # nearest ellipsoid axis, to report which axis the fingers close across
        nearest = np.argmax(np.abs(dl), axis=1)
        # the approach basis u starts from the ellipsoid axis most nearly normal
        # to the closing direction, so that the sampled approaches turn with the
        # cloud (a world-fixed helper axis would break rotation equivariance)
        k = np.argmin(np.abs(dl) + _AXIS_TIE_BREAK, axis=1)
        u = _EYE3[k]
        u = unit(u - np.sum(u * dl, axis=1, keepdims=True) * dl)
        return (
            dl @ ell.R.T,
            widths,
            pregrasp_opening(
                g,
                widths,
                extents,
                extra=0.0 if part else np.minimum(self.params.extra_opening, 0.3 * widths),
            ),
            nearest,
            u @ ell.R.T,
            smallest,
            sigma,
        )

    def footprint_closings(
        self, pts: np.ndarray, centre: np.ndarray, closing: np.ndarray, surroundings: Surroundings
    ):
        """A footprint part's closing directions: every 15 degrees in the support's plane,
        starting across its narrow place; each one's width measured on the points of its strip
        (the pads' width about the closing line through ``centre``), and an approach basis u
        straight onto the support (so the sampled approaches start from it)."""
        g, c = self.params.gripper, self.params.collision_clearance
        n = surroundings.normal
        other = np.cross(n, closing)
        turns = np.radians(np.arange(0.0, 180.0, 15.0))
        dirs = np.outer(np.cos(turns), closing) + np.outer(np.sin(turns), other)
        rel = pts - centre
        along = rel @ dirs.T  # (m, k)
        across = rel @ np.cross(n, dirs).T
        strip = np.abs(across) <= 0.5 * g.pad_width + c
        # the width of what is joined to the centre along the strip: a gap a finger fits in
        # ends it (the hole of a ring, the loop of a handle)
        gap = g.finger_thickness + 2.0 * c
        widths = np.full(len(dirs), np.inf)
        for k in range(len(dirs)):
            a = np.sort(along[strip[:, k], k])
            if a.size < 3:
                continue
            i = int(np.clip(np.searchsorted(a, 0.0), 0, a.size - 1))
            breaks = np.flatnonzero(np.diff(a) > gap)  # a[b] | a[b + 1] is a gap
            left = breaks[breaks < i]
            right = breaks[breaks >= i]
            lo = a[left[-1] + 1] if left.size else a[0]
            hi = a[right[0]] if right.size else a[-1]
            widths[k] = hi - lo
        fits = widths + 2.0 * c <= g.max_opening
        dirs, widths = dirs[fits], widths[fits]
        u = np.broadcast_to(-n, dirs.shape)
        return (
            dirs,
            widths,
            pregrasp_opening(self.params.gripper, widths, widths),
            np.zeros(len(dirs), dtype=int),
            u,
        )

    def part_widths(self, pts: np.ndarray, dirs: np.ndarray):
        """(width, extent) of a part along ``dirs``: its points' 1st-99th percentile extent for
        both (a part's ellipsoid is a summary of a slab, not of a surface)."""
        sample = pts[:: max(1, pts.shape[0] // 512)]
        proj = np.sort(dirs @ sample.T, axis=1)
        m = proj.shape[1]
        k = max(int(0.01 * (m - 1)), 0)
        extent = proj[:, m - 1 - k] - proj[:, k]
        return extent, extent

    def candidates(
        self,
        closings,
        widths,
        openings_c,
        nearest_axis,
        u,
        ell: Ellipsoid,
        centre: np.ndarray,
        nbr: np.ndarray,
        T_WB,
        surroundings: Surroundings,
        preferred: list[np.ndarray],
        max_tilt: float | None = None,
    ):
        """Every (closing, approach) candidate about ``centre`` and its cost, cheapest first.

        About each closing direction, ``yaw_samples`` approaches over 360
        degrees, plus each ``preferred`` direction made normal to it.  The
        cost: J (the variance of P_r along the approach, in units of r^2), the
        pitch prior, approaching towards the base, and the width.  Approaches
        from the support's far side and outside the cone are dropped.
        Returns a dict of per-candidate arrays in cost order.
        """
        p, g = self.params, self.params.gripper
        d, h, up_W, out_W = base_geometry(centre, T_WB)
        theta = p.pitch_angle(d, h)
        ca, sa = self._yaw_basis()
        # an orthonormal (u, v) about each closing direction; approach(alpha) = cos u + sin v
        v = cross_rows(closings, u)
        C = closings.shape[0]
        A = ca[None, :, None] * u[:, None, :] + sa[None, :, None] * v[:, None, :]  # (C, K, 3)
        extra = []
        for a_W in preferred:
            a = a_W[None, :] - (closings @ a_W)[:, None] * closings
            norm = row_norms(a)
            extra.append(np.where(norm > 1e-6, a / np.maximum(norm, 1e-12), u))
        A = np.concatenate([A] + [e[:, None, :] for e in extra], axis=1)
        Kx = A.shape[1]
        yaw = np.arctan2(np.einsum("ckj,cj->ck", A, v), np.einsum("ckj,cj->ck", A, u)).reshape(-1)
        A = A.reshape(C * Kx, 3)
        X = np.repeat(closings, Kx, axis=0)
        W = np.repeat(widths, Kx)
        openings = np.repeat(openings_c, Kx)
        axis_idx = np.repeat(nearest_axis, Kx)

        # J(alpha): variance of P_r along each approach
        if nbr.shape[0] >= 3:
            mean = np.ones(nbr.shape[0]) @ nbr / nbr.shape[0]
            nbr_c = nbr - mean
            cov = nbr_c.T @ nbr_c / nbr_c.shape[0]
            # in units of r^2, so that J keeps its physical meaning (how deep the
            # surroundings reach along the approach) whatever their shape
            J = np.einsum("ij,jk,ik->i", A, cov, A) / max(p.neighbourhood_radius, 1e-3) ** 2
            if not surroundings.has_plane:
                # J does not tell an approach from its opposite; without a support to rule
                # out its far side, the gripper should come from the side P_r is not on
                J = J + ((A @ (mean - ell.center)) < 0)
        else:
            J = np.zeros(len(A))
        elevation = np.arcsin(np.clip(-(A @ up_W), -1.0, 1.0))
        # linear, not quadratic: a steady pull towards the preferred elevation that
        # J (a table's normal, clutter) can override, and small width differences cannot
        pitch_cost = np.abs(elevation - theta) / p.pitch_tolerance
        # approaching towards the base puts the wrist beyond the object
        base_cost = np.maximum(0.0, -(A @ out_W))
        cost = (
            p.weight_variance * J
            + p.weight_pitch * pitch_cost
            + p.weight_base * base_cost
            + p.weight_width * W / g.max_opening
        )
        # never from the support's far side
        admissible = (
            A @ surroundings.normal <= 1e-9 if surroundings.has_plane else np.ones(len(A), bool)
        )
        if max_tilt is not None:
            admissible &= A @ preferred[0] >= np.cos(max_tilt) - 1e-12
        closest = np.inf
        if p.approach_cone is not None:
            if admissible.any():
                closest = float(
                    np.arccos(np.clip(A[admissible] @ p.approach_cone.direction, -1, 1)).min()
                )
            admissible &= p.approach_cone.admits(A)
        order = np.flatnonzero(admissible)[np.argsort(cost[admissible], kind="stable")]
        return {
            "A": A[order],
            "X": X[order],
            "W": W[order],
            "O": openings[order],
            "axis": axis_idx[order],
            "yaw": yaw[order],
            "elevation": elevation[order],
            "cost": cost[order],
            "C": np.broadcast_to(centre, (order.size, 3)),
            "closest": closest,
        }

    def place(
        self,
        cand: dict,
        tgt: np.ndarray,
        ell: Ellipsoid,
        surroundings: Surroundings,
        found: list,
        reasons: dict,
        max_chunks: int | None = None,
        part: bool = False,
        noise: float = 0.0,
        observed: np.ndarray | None = None,
        sensor_noise: float = 0.0,
        beyond_centre: float = 0.0,
        recentre: bool | None = None,
    ) -> None:
        """Test ``cand`` in cost order with the hand model; append distinct free grasps to ``found``
        (up to ``num_candidates``) and count the reasons of the rejected ones.  ``recentre``:
        move the pads to the middle of what lies between them (default ``recentre_pads``)."""
        p, g = self.params, self.params.gripper
        placer = HandPlacer(
            self.hand,
            surroundings,
            tgt,
            p,
            part=part,
            noise=noise,
            observed=observed,
            sensor_noise=sensor_noise,
            beyond_centre=beyond_centre,
        )
        n = len(cand["A"])
        bounds = [0, p.num_candidates + _FIRST_CHUNK_EXTRA]
        while bounds[-1] < n:
            bounds.append(bounds[-1] + _CHUNK)
        for k_chunk, (start, stop) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
            if (
                len(found) >= p.num_candidates
                or start >= n
                or (max_chunks and k_chunk >= max_chunks)
            ):
                break
            sl = slice(start, min(stop, n))
            Ai, Xi, Ci = cand["A"][sl], cand["X"][sl], cand["C"][sl]
            R = np.stack((Xi, cross_rows(Ai, Xi), Ai), axis=2)  # (n, 3, 3), columns x, y, z
            # the approach line through the centre can pass beside the part the pads
            # reach (a tilted hand over a bottle's neck): recentre moves the hand over it
            rc = p.recentre_pads if recentre is None else recentre
            ok, positions, why, openings = placer.place(R, cand["O"][sl], Ci, recentre=rc)
            if p.hold_over_centre and not part and surroundings.has_plane:
                ok, positions, openings = self._over_centre(
                    placer,
                    R,
                    cand["O"][sl],
                    Ci,
                    surroundings.normal,
                    ok,
                    positions,
                    openings,
                    reach=g.pad_length,
                )
            for w in why[~ok]:
                reasons[w] = reasons.get(w, 0) + 1
            free = np.flatnonzero(ok)
            if free.size == 0:
                continue
            # each free hand against the better ones: those found before, and this chunk's
            T_found = np.array([f.T_WG for f in found]).reshape(-1, 4, 4)
            same_found = same_grasps(
                positions[free], R[free], T_found[:, :3, 3], T_found[:, :3, :3]
            ).any(axis=1)
            same_here = same_grasps(positions[free], R[free], positions[free], R[free])
            kept: list[int] = []
            for i, k in enumerate(free.tolist()):
                if same_found[i] or same_here[i, kept].any():
                    reasons["same as a better candidate"] = (
                        reasons.get("same as a better candidate", 0) + 1
                    )
                    continue
                kept.append(i)
                j = start + k
                T = make_transform(R[k], positions[k])
                found.append(
                    Grasp(
                        T,
                        float(openings[k]),
                        ell,
                        float(cand["elevation"][j]),
                        float(cand["yaw"][j]),
                        float(cand["cost"][j]),
                        closing_axis=int(cand["axis"][j]),
                        depth_shift=float(-(positions[k] - Ci[k]) @ Ai[k]),
                        mode="adaptive",
                        gripper=g,
                    )
                )
                if len(found) >= p.num_candidates:
                    break

    @staticmethod
    def _over_centre(placer, R, openings_in, centres, up, ok, positions, openings, reach):
        """The free hands of ``placer.place`` whose G lies more than ``reach`` above (or below)
        their centre, along ``up``, and more than a millimetre off the vertical through it,
        placed again on the approach line moved back by that offset, without the move across
        the approach onto what the pads reach (``hold_over_centre``); where that placement is
        free too, it replaces the first.

        Such a hand holds the top of a tall object, whose middle there is above its centre: a
        tilted approach through the centre, or the move onto a single view's seen front of the
        part between the pads, would put it off that middle (a standing bottle's, 10 cm above
        its centre: 1 cm off its axis, its pads closing on a chord)."""
        rel = positions - centres
        rise = rel @ up
        off = rel - np.outer(rise, up)
        moved = np.flatnonzero(
            ok & (np.abs(rise) > reach) & (np.sqrt(np.einsum("ij,ij->i", off, off)) > 1e-3)
        )
        if moved.size == 0:
            return ok, positions, openings
        # the line moved back by what its tilt puts G off (the depth along it, level); the
        # move across the approach is left out of the placement below
        approach = R[moved, :, 2]
        tilt = np.einsum("ij,ij->i", rel[moved], approach)[:, None] * approach
        tilt -= np.outer(tilt @ up, up)
        ok2, pos2, _, open2 = placer.place(
            R[moved], openings_in[moved], centres[moved] - tilt, recentre=False
        )
        take = moved[ok2]
        positions, openings = positions.copy(), openings.copy()
        positions[take], openings[take] = pos2[ok2], open2[ok2]
        return ok, positions, openings

    def plan(
        self,
        tgt,
        ell: Ellipsoid,
        nbr: np.ndarray,
        T_WB,
        surroundings: Surroundings,
        observed: np.ndarray | None = None,
        sensor_noise: float | None = None,
    ) -> Grasp:
        """The adaptive grasp (docs/algorithm.md); ``sensor_noise``: the noise of ``observed``
        when the caller measured it already (None: measured here)."""
        p, g = self.params, self.params.gripper
        preferred = self.preferred_directions(T_WB, surroundings)
        found: list[Grasp] = []
        reasons: dict[str, int] = {}
        closings, widths, openings_c, nearest_axis, u, smallest, sigma = self.closing_directions(
            tgt, ell, preferred
        )
        n_tried, closest = 0, np.inf
        whole = ""
        # the sensor's noise on the target, apart from the ellipsoid's misfit (on an even sample:
        # 2k points tell it as well as all)
        if sensor_noise is None:
            sensor_noise = (
                surroundings.height_noise(observed[:: max(1, observed.shape[0] // 2048)])
                if observed is not None and p.noise_aware
                else 0.0
            )
        # the top of the object above its support (the top of the points lies about two noise
        # widths above the object's)
        top = np.inf
        if surroundings.has_plane:
            h = surroundings.height(tgt[:: max(1, tgt.shape[0] // 512)])
            top = (
                float(np.partition(h, int(0.98 * (h.size - 1)))[int(0.98 * (h.size - 1))])
                - 2.0 * sensor_noise
            )
        # a flat object is held by a part first (see flat_object_height), the whole after
        flat = top < p.flat_object_height
        # a low object (lower than low_object_pads pad lengths: a pen, a phone, scissors, a
        # gamepad) is held with the pads across its height, closing parallel to its support
        # (within 3 deg: both fingertips as low): a tilted hand would pinch it above its middle,
        # where the fingertips cannot reach lower than the clearance
        low = top < p.low_object_pads * g.pad_length
        slope = np.abs(closings @ surroundings.normal) if low and closings.shape[0] else None
        level = slope <= np.sin(np.radians(3.0)) if slope is not None else None
        # where no level closing fits, the nearly level ones (within 10 deg: a curved banana's
        # 3-4) are tried first, then the parts, then the tilted closings (low_tilted_last; the
        # gamepad's were 18-20 deg, one pad 28 mm above the other: on top of it)
        tilted_last = level is not None and p.low_tilted_last and not level.any()
        parts_first = flat or tilted_last
        # (a flat object's parts come before any closing of its whole)
        nearly_level = slope <= np.sin(np.radians(10.0)) if tilted_last and not flat else None

        def try_candidates(cand, **placement):
            """Count ``cand`` as tried and place its hands into ``found`` (see :meth:`place`)."""
            nonlocal n_tried, closest
            n_tried, closest = n_tried + len(cand["A"]), min(closest, cand["closest"])
            self.place(cand, tgt, ell, surroundings, found, reasons, observed=observed, **placement)

        def grasp_whole(keep: np.ndarray | None = None):
            # keep: which closings (default: a low object's level ones where it has any, else all)
            c, w, o, a, uu = closings, widths, openings_c, nearest_axis, u
            if keep is None and level is not None and level.any():
                keep = level
            if keep is not None:
                c, w, o, a, uu = c[keep], w[keep], o[keep], a[keep], uu[keep]
            if not c.shape[0]:
                return
            cand = self.candidates(
                c,
                w,
                o,
                a,
                uu,
                ell,
                ell.center,
                nbr,
                T_WB,
                surroundings,
                preferred,
                max_tilt=p.part_max_tilt if low else None,
            )
            # the noise on the target: the larger of the support's sigma and the points' spread
            # about the ellipsoid (which also holds the ellipsoid's misfit: the whole-object check
            # in the placement is a veto of gross errors, not a fine one)
            try_candidates(
                cand,
                noise=max(surroundings.noise, sigma),
                sensor_noise=sensor_noise,
                beyond_centre=g.pad_length if low and p.noise_aware else 0.0,
            )

        if closings.shape[0] and not parts_first:
            grasp_whole()
        elif nearly_level is not None:
            grasp_whole(nearly_level)
        elif not closings.shape[0]:
            whole = (
                f"object too wide for the gripper: smallest width {smallest:.3g} m + margin "
                f"{g.width_margin:.3g} m > opening {g.max_opening:.3g} m of {g.name}"
            )
        n_parts = 0
        spacing = _spacing(tgt) if not found else 0.0
        if not found and spacing > 0.5 * g.pad_width:
            whole += ("; " if whole else "") + (
                "the target cloud is too sparse to look for a part to hold (points "
                f"{1e3 * spacing:.0f} mm "
                f"apart; a part needs them closer than half a pad, {0.5e3 * g.pad_width:.0f} mm)"
            )
        elif not found and not surroundings.has_plane:
            whole += ("; " if whole else "") + (
                "no support plane was found under it, so no part of it is looked for (a part's "
                "grasp relies on the object being solid down to its support)"
            )
        elif not found:
            # no grasp of the whole: one of a part the gripper can hold (a handle, a rim, a grip,
            # a flat object's edge), approached within part_max_tilt of the support's normal (a
            # tilted hand on a part holds it by an edge); first where the object's footprint on
            # its support is narrow, then on slabs of the cloud
            wide = (
                _wide_end(tgt, surroundings, g, p.collision_clearance, sensor_noise)
                if flat and p.flat_wide_end
                else None
            )
            if wide is not None:
                # a flat object with a wide end (the scissors' rings) is held across it first,
                # the pads on its two sides, where it is tallest; at its centre (the pads pulled
                # to the middle of what lies between them would slide towards the narrow part)
                w_centre, w_closing, w_width = wide
                n_parts += 1
                w = np.array([w_width])
                cand = self.candidates(
                    w_closing[None, :],
                    w,
                    # (opened wider, as for the whole object: the centre is the noisy points',
                    # and a pad that lands on a ring's top pushes it down)
                    pregrasp_opening(g, w, w, p.extra_opening),
                    np.zeros(1, dtype=int),
                    -surroundings.normal[None, :],
                    ell,
                    w_centre,
                    nbr,
                    T_WB,
                    surroundings,
                    preferred,
                    max_tilt=p.part_max_tilt,
                )
                # (across the whole cross-section: the fingers clear all of it, less the noise,
                # as for the whole object)
                try_candidates(
                    cand,
                    max_chunks=8,
                    noise=max(surroundings.noise, sensor_noise),
                    sensor_noise=sensor_noise,
                    recentre=False,
                )
            # (the parts after the wide end's grasps, for the validator when the arm reaches
            # none of those)
            n_wide = len(found)
            sources = [
                list(_footprint_parts(tgt, surroundings, g, spacing, p.collision_clearance)),
                list(_parts(tgt, min_points=max(20, tgt.shape[0] // 40))),
            ]
            for parts in sources:
                cands = []
                for part_centre, part_ell, part_pts, closing in parts:
                    n_parts += 1
                    if closing is None:
                        pc, pw, po, pn, pu, _, _ = self.closing_directions(
                            part_pts, part_ell, preferred, part=True
                        )
                    else:
                        pc, pw, po, pn, pu = self.footprint_closings(
                            part_pts, part_centre, closing, surroundings
                        )
                    if pc.shape[0]:
                        part_cand = self.candidates(
                            pc,
                            pw,
                            po,
                            pn,
                            pu,
                            ell,
                            part_centre,
                            nbr,
                            T_WB,
                            surroundings,
                            preferred,
                            max_tilt=p.part_max_tilt,
                        )
                        if closing is not None and p.weight_low_part > 0:
                            # a low part (a blade's tip) leaves the pads little to squeeze
                            # above the fingertips' clearance, a taller one (a ring, the pivot)
                            # more; its height where the pads close (see _part_height; the
                            # footprint's cell maxima are the noise's)
                            part_h = _part_height(part_pts, part_centre, surroundings, g)
                            part_cand["cost"] = part_cand["cost"] + p.weight_low_part * max(
                                0.0, 1.0 - part_h / _LOW_PART_HEIGHT
                            )
                        cands.append(part_cand)
                if not cands:
                    continue
                try_candidates(_merge_candidates(cands), max_chunks=8, part=True, noise=spacing)
                if len(found) > n_wide:
                    break
            found[n_wide:] = sorted(found[n_wide:], key=lambda gr: gr.cost)
        if not found and parts_first and closings.shape[0]:
            # (the tilted closings: the nearly level ones were tried before the parts)
            grasp_whole(None if nearly_level is None else ~nearly_level)
        if not found:
            if p.approach_cone is not None and n_tried == 0 and np.isfinite(closest):
                raise GraspEstimationError(
                    (whole + "; " if whole else "") + "no candidate within the approach cone "
                    f"({np.degrees(p.approach_cone.half_angle):.1f} deg "
                    f"about {np.round(p.approach_cone.direction, 3).tolist()}): "
                    "the closest feasible approach "
                    f"is {np.degrees(closest):.1f} deg away"
                    + (
                        " (approaches from below the support are not feasible)"
                        if surroundings.has_plane
                        else ""
                    )
                )
            detail = ", ".join(
                f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])
            )
            raise GraspEstimationError(
                (whole + "; and " if whole else "") + "no collision-free grasp of "
                f"{'the object or of any' if not whole else 'any'} of its "
                f"{n_parts} parts among {n_tried} candidates ({detail or 'none fits the stroke'}); "
                f"{surroundings.points.shape[0]} obstacle points near the target"
                + ("" if surroundings.has_plane else ", no support plane found")
            )
        best = replace(found[0])
        best.candidates = GraspGroup.from_grasps(found)
        return best


_FIRST_CHUNK_EXTRA = 3
#: the unit axes as rows (read-only: shared by every call)
_EYE3 = np.eye(3)
_EYE3.flags.writeable = False
#: added to |direction| so that of equal components the first axis is taken
_AXIS_TIE_BREAK = 1e-9 * np.arange(3)
_AXIS_TIE_BREAK.flags.writeable = False


def _frozen(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays made read-only (cached constants handed out to every call)."""
    for a in arrays:
        a.flags.writeable = False
    return arrays


_CHUNK = 32


def _spacing(points: np.ndarray, sample: int = 600) -> float:
    """The typical distance (m) between neighbouring points of a cloud: the median nearest-
    neighbour distance in an even sample, scaled back to the whole cloud."""
    from scipy.spatial import cKDTree

    stride = max(1, points.shape[0] // sample)
    sub = points[::stride]
    d, _ = cKDTree(sub).query(sub, k=2)
    return float(np.median(d[:, 1]) / np.sqrt(stride))


#: footprint parts lower than this are ranked down by ``weight_low_part`` (m)
_LOW_PART_HEIGHT = 0.010


def _part_height(points: np.ndarray, centre: np.ndarray, surroundings, g: GripperSpec) -> float:
    """How high a footprint part about ``centre`` stands: the median height above the support
    of the ``points`` within half a pad width of it along the support (the object's top there,
    the sensor's noise about it averaged out); twice the centre's height with fewer than 5.
    (Measured at the pads' two ends of the closing line instead, on the tuning seed, it chose
    more blades: an outline's points are the sparsest and noisiest.)"""
    d = points - centre
    lateral = d - np.outer(d @ surroundings.normal, surroundings.normal)
    near = np.einsum("ij,ij->i", lateral, lateral) <= (0.5 * g.pad_width) ** 2
    if near.sum() < 5:
        return 2.0 * float(surroundings.height(centre[None])[0])
    return float(np.median(surroundings.height(points[near])))


def _wide_end(
    points: np.ndarray, support, g: GripperSpec, clearance: float, sensor_noise: float
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """A flat object's widest cross-section across its long axis, where it is distinctly wider
    than along most of its length (the scissors' rings against their blades) and the stroke
    spans it: (centre, closing direction, width), or None.

    The points above the support are cut in slabs a pad wide across the footprint's long axis
    (its principal direction on the support), every 2 mm; a slab's width is the 2nd to 98th
    percentile of its points across the axis less twice the sensor's noise (which widens it
    by about that much).  The widest slab that fits the stroke with the clearance is taken
    when it is at least 1.5 times the median slab's width.  Slabs a pad wide are as wide as
    the widest over a stretch (two rings seen side by side: over most of their diameter),
    and which of them is widest is the noise's choice, up to 10-14 mm towards the rings'
    outer ends, where the pads slip (Table 2's scissors): so the run of fitting slabs within
    the sensor's noise (2-5 mm) of the widest is taken, at its middle.  The centre is the
    middle of the cross-sections there, at half the height of the widest slab."""
    h = support.height(points)
    pts, h = points[h > -0.005], np.maximum(h[h > -0.005], 0.0)
    if pts.shape[0] < 50:
        return None
    n = support.normal
    frame = _plane_frame(n)
    uv = pts @ frame
    uv_c = uv - uv.mean(axis=0)
    _, vecs = np.linalg.eigh(uv_c.T @ uv_c)
    s, t = uv_c @ vecs[:, 1], uv_c @ vecs[:, 0]  # along the long axis, across it
    half = 0.5 * g.pad_width
    steps = np.arange(s.min() + half, s.max() - half + 1e-9, 0.002)
    widths, mids, tops = [], [], []
    for s_k in steps:
        m = np.abs(s - s_k) <= half
        if m.sum() < 20:
            widths.append(0.0)
            mids.append(0.0)
            tops.append(0.0)
            continue
        lo, hi = np.percentile(t[m], [2.0, 98.0])
        widths.append(max(0.0, hi - lo - 2.0 * sensor_noise))
        mids.append(0.5 * (lo + hi))
        tops.append(float(np.percentile(h[m], 98.0)))
    widths = np.asarray(widths)
    if widths.size == 0 or not (widths > 0).any():
        return None
    fits = (widths > 0) & (widths + 2.0 * clearance <= g.max_opening)
    if not fits.any():
        return None
    k = int(np.argmax(np.where(fits, widths, -1.0)))
    if widths[k] < 1.5 * np.median(widths[widths > 0]):
        return None
    tie = widths[k] - min(max(sensor_noise, 0.002), 0.005)
    a = b = k
    while a > 0 and fits[a - 1] and widths[a - 1] >= tie:
        a -= 1
    while b < widths.size - 1 and fits[b + 1] and widths[b + 1] >= tie:
        b += 1
    along = 0.5 * (steps[a] + steps[b])
    across = float(np.mean(mids[a : b + 1]))
    centre_uv = uv.mean(axis=0) + along * vecs[:, 1] + across * vecs[:, 0]
    centre = frame @ centre_uv + (0.5 * tops[k] - support.offset) * n
    closing = frame @ vecs[:, 0]
    return centre, closing / np.linalg.norm(closing), float(widths[k])


def _merge_candidates(cands: list[dict]) -> dict:
    """One candidate set from several, cheapest first."""
    keys = [k for k in cands[0] if k != "closest"]
    out = {k: np.concatenate([c[k] for c in cands]) for k in keys}
    order = np.argsort(out["cost"], kind="stable")
    out = {k: v[order] for k, v in out.items()}
    out["closest"] = min(c["closest"] for c in cands)
    return out


def _footprint_parts(
    points: np.ndarray,
    support,
    g: GripperSpec,
    spacing: float,
    clearance: float,
    cell: float = 0.002,
    max_parts: int = 32,
    min_density: float = 0.6,
):
    """Narrow places of the target's footprint on its support: where a gripper can close
    across the object from above (a handle, a grip, a rim, the width of a flat object).

    The points above the support are rasterised on the plane (``cell`` m), the cells kept
    where they are dense (``min_density`` times the density about the median point, over 5 x 5
    cells: not the halo the sensor's noise scatters beyond the object), gaps of the
    points' ``spacing`` closed, and the distance of each footprint cell to the outside
    computed (a Euclidean distance transform): along the footprint's ridges it is half the
    object's local width, and the nearest outside cell gives the direction across it.
    Ridge cells narrow enough for the stroke (with the margin) are spread over 1 cm blocks
    (at most ``max_parts``).  Yields (centre, None, local points, closing direction) for each:
    the centre at half the height of the object there.
    """
    from scipy import ndimage

    n, offset = support.normal, support.offset
    frame = _plane_frame(n)
    h = points @ n + offset
    above = h > -0.005
    uv = points[above] @ frame
    h = np.maximum(h[above], 0.0)
    if uv.shape[0] < 10:
        return
    border = 3
    ij = np.floor(uv / cell).astype(np.int64)
    lo = ij.min(axis=0) - border
    ij -= lo
    shape = tuple(ij.max(axis=0) + border + 1)
    if shape[0] * shape[1] > 250_000:  # > 1 m x 1 m at 2 mm: not an object to hold by a part
        return
    count = np.zeros(shape)
    np.add.at(count, (ij[:, 0], ij[:, 1]), 1.0)
    # the footprint is where the points are dense: the sensor's noise scatters some of them
    # beyond the object (at 15 mm, a halo a few cm wide whose ridges are narrow places of
    # nothing), far sparser than the object's own: ``min_density`` of the density about the
    # median point (over 5 x 5 cells; the median point lies on the object, whose faces seen
    # edge-on pile up denser than its top)
    density = ndimage.uniform_filter(count, size=5, mode="constant")
    typical = np.median(density[ij[:, 0], ij[:, 1]])
    occ = (count > 0) & (density >= min_density * typical)
    top = np.zeros(shape)
    np.maximum.at(top, (ij[:, 0], ij[:, 1]), h)
    # gaps between the points (a random sample leaves holes of a few times its spacing)
    close = max(2, int(np.ceil(3.0 * spacing / cell)))
    occ = ndimage.binary_closing(
        occ, structure=np.ones((3, 3), bool), iterations=close, border_value=0
    )
    dist, (ni, nj) = ndimage.distance_transform_edt(occ, return_indices=True)
    half = dist * cell
    ridge = (
        (dist >= ndimage.maximum_filter(dist, size=3) - 1e-9)
        & (half >= 2 * cell)
        & (2 * half + 2 * clearance <= g.max_opening)
    )
    ci, cj = np.nonzero(ridge)
    if ci.size == 0:
        return
    # one ridge cell per 1 cm block, the narrowest there
    block = np.maximum(1, int(round(0.01 / cell)))
    key = (ci // block) * (shape[1] // block + 1) + (cj // block)
    order = np.lexsort((half[ci, cj], key))
    first = order[np.r_[True, key[order][1:] != key[order][:-1]]]
    if first.size > max_parts:
        first = first[np.linspace(0, first.size - 1, max_parts).astype(int)]
    tall = ndimage.maximum_filter(top, size=5)
    for k in first:
        i, j = ci[k], cj[k]
        across = np.array([ni[i, j] - i, nj[i, j] - j], dtype=float)
        if not across.any():
            continue
        across /= np.linalg.norm(across)
        uv_c = (np.array([i, j]) + lo + 0.5) * cell
        centre = frame @ uv_c + (0.5 * tall[i, j] - offset) * n
        closing = frame @ across
        near = np.sum((points - centre) ** 2, axis=1) <= (0.5 * g.max_opening + g.pad_width) ** 2
        if near.sum() < 5:
            continue
        yield centre, None, points[near], closing


def _parts(points: np.ndarray, depth: int = 3, min_points: int = 20):
    """Parts of a cloud for grasps where the whole gives none: a binary tree of halves, each
    split at its centroid across its longest principal axis, to ``depth`` levels (2 + 4 + 8
    parts).  Yields (ellipsoid, points) for each part, the covariance ("pca") ellipsoid
    centred on its points' robust bounding box, larger parts first."""
    level = [points]
    for _ in range(depth):
        nxt = []
        for pts in level:
            if pts.shape[0] < 2 * min_points:
                continue
            mean = pts.mean(axis=0)
            c = pts - mean
            _, vecs = np.linalg.eigh(c.T @ c)
            proj = c @ vecs[:, 2]
            for half in (pts[proj <= 0], pts[proj > 0]):
                if half.shape[0] >= min_points:
                    nxt.append(half)
        for pts in nxt:
            ell = fit_ellipsoid(pts, "pca")
            local = (pts - ell.center) @ ell.R
            lo, hi = np.percentile(local, [1, 99], axis=0)
            centre = ell.center + ell.R @ (0.5 * (lo + hi))
            yield centre, Ellipsoid(centre, ell.radii, ell.R, "part"), pts, None
        level = nxt

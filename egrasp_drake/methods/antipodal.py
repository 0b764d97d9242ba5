"""``antipodal``: a GPD-style grasp candidate generator and antipodal scorer (a baseline).

A re-implementation of the candidate generation of GPD (ten Pas et al.,
"Grasp Pose Detection in Point Clouds", IJRR 2017; the ``gpd`` package),
without its learned classifier: the candidates are ranked by a geometric
antipodal score instead.  It is named for what it is: *GPD-style*, not GPD.

Pipeline (defaults after GPD's ``cfg/eigen_params.cfg``):

1. the target cloud is voxelised (3 mm) and per-point normals are estimated by
   PCA of the ``normal_neighbours`` nearest points, oriented away from the
   target's ellipsoid centre (GPD orients them towards the camera, which a
   method here does not know);
2. ``num_samples`` (30) points are drawn at random (seeded) and each gets the
   local (Darboux) frame of the normals within ``nn_radius`` (1 cm): normal n
   (the dominant normal), curvature axis a (the direction the normals vary
   least along, e.g. a cylinder's axis) and binormal b = n x a;
3. hands are rotated about the curvature axis (GPD's ``hand_axes = 2``):
   ``num_orientations`` (8) angles over [-90, 90] deg; for each, approach
   z_G = -(cos t n + sin t b) (into the surface), closing x_G = cos t b - sin t n,
   and y_G = z_G x x_G = a;
4. ``num_finger_placements`` (10) offsets of the hand along x_G that keep the
   sample between the fingers;
5. the approach depth: the fingertips start ``init_bite`` (1 cm) beyond the
   first target point in the finger column and are pushed on in
   ``depth_step`` steps while the hand stays free (GPD's ``deepen_hand``);
6. a hand is rejected when it fails the project's one hand model
   (:class:`~egrasp_drake.estimation.hand.HandModel`: no environment point in
   its boxes, above the support plane, every point tested; GPD's own test is
   point-exact too), the target is in a finger or the housing, or fewer than
   ``min_enclosed`` target points lie between the pads;
7. the rest are scored: *full antipodal* when at least ``min_viable`` (6)
   points on each side of the closing region have normals within the
   friction cone (``friction_deg``, 20 deg) of the closing axis, outwards
   (GPD's antipodal test), *half antipodal* when one side has; plus a share
   for the number of points between the fingers.  The best ``num_selected``
   (5), after suppressing near-duplicates, are returned as ranked
   :class:`~egrasp_drake.estimation.grasp.Grasp` objects.

The hand is our :class:`GripperSpec`'s (its boxes, ``GripperSpec.hand_boxes``),
G as in ``docs/algorithm.md``: origin midway between the pad centres,
fingertips half a pad length beyond it along +z_G.

Layer 1: numpy and scipy only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace

import numpy as np
from scipy.spatial import cKDTree

from egrasp_drake.estimation.cloud import voxel_downsample
from egrasp_drake.estimation.ellipsoid import fit_ellipsoid
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import as_transform
from egrasp_drake.estimation.grasp_types import Grasp, GraspGroup
from egrasp_drake.estimation.gripper import AG95, GripperSpec
from egrasp_drake.estimation.hand import HandModel, Surroundings
from egrasp_drake.estimation.validation import as_points

__all__ = [
    "AntipodalParams",
    "AntipodalSampler",
    "CandidateSet",
    "make_antipodal",
    "estimate_normals",
]


@dataclass
class AntipodalParams:
    """Parameters of :class:`AntipodalSampler` (SI units; angles in degrees where named so).

    GPD's names and defaults where GPD has them (``cfg/eigen_params.cfg``:
    voxel_size 0.003, num_samples 30, nn_radius 0.01, num_orientations 8,
    num_finger_placements 10, hand_axes 2, deepen_hand 1, friction_coeff 20,
    min_viable 6, num_selected 5; hand_geometry.cfg: init_bite 0.01).
    """

    gripper: GripperSpec = AG95
    voxel_size: float = 0.003
    num_samples: int = 30
    nn_radius: float = 0.01
    normal_neighbours: int = 20
    num_orientations: int = 8
    num_finger_placements: int = 10
    init_bite: float = 0.01
    depth_step: float = 0.01
    friction_deg: float = 20.0
    min_viable: int = 6
    min_enclosed: int = 10
    num_selected: int = 5
    #: environment cloud voxel of the learned scorer's input (the collision test sees every point)
    environment_voxel: float = 0.005
    collision_clearance: float = 0.003
    #: points of the (noisy) target tolerated inside a finger or the housing
    collision_outliers: int = 2
    #: near-duplicate suppression among the selected: closer than this (m) and
    #: ``nms_angle_deg`` in orientation (0 turns it off; GPD's clustering is off by default too)
    nms_distance: float = 0.01
    nms_angle_deg: float = 15.0
    seed: int = 0

    def validate(self) -> None:
        if not isinstance(self.gripper, GripperSpec):
            raise GraspEstimationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}"
            )
        for key in ("voxel_size", "nn_radius", "init_bite", "depth_step", "environment_voxel"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise GraspEstimationError(
                    f"antipodal: {key} must be a positive length in metres, got {v!r}"
                )
        for key in (
            "num_samples",
            "num_orientations",
            "num_finger_placements",
            "num_selected",
            "normal_neighbours",
            "min_viable",
            "min_enclosed",
        ):
            v = getattr(self, key)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise GraspEstimationError(f"antipodal: {key} must be an integer >= 1, got {v!r}")
        if not 0 < self.friction_deg < 90:
            raise GraspEstimationError(
                f"antipodal: friction_deg must be in (0, 90), got {self.friction_deg!r}"
            )


def estimate_normals(
    points: np.ndarray, k: int = 20, center: np.ndarray | None = None, tree: cKDTree | None = None
) -> np.ndarray:
    """(N, 3) unit normals by PCA of each point's ``k`` nearest neighbours,
    oriented away from ``center`` (default: the centroid)."""
    n = points.shape[0]
    k = int(min(max(k, 3), n))
    tree = tree or cKDTree(points)
    _, idx = tree.query(points, k=k)
    nb = points[idx]  # (N, k, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    c = points.mean(axis=0) if center is None else np.asarray(center, dtype=float)
    flip = np.einsum("ij,ij->i", normals, points - c) < 0
    normals[flip] *= -1.0
    return normals


@dataclass
class CandidateSet(GraspGroup):
    """Every hand that passed the collision and enclosure tests, best first by the antipodal
    score: a :class:`~egrasp_drake.estimation.grasp_types.GraspGroup` (``T_WG``, ``width`` the
    opening used, ``cost`` = max(2.75 - heuristic, 0), lower is better) with the sampler's own
    per-candidate arrays: ``heuristic`` (K,) the antipodal score (higher is better),
    ``antipodal`` (K,) 2 full, 1 half, 0 not antipodal, ``enclosed`` (K,) target points between
    the pads.  ``target`` / ``normals`` (the voxelised target and its normals) and
    ``environment`` (voxelised) are what the hands were tested against, in W.
    """

    heuristic: np.ndarray = field(default_factory=lambda: np.zeros(0))
    antipodal: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    enclosed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    target: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    environment: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reasons: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    ARRAY_FIELDS = (*GraspGroup.ARRAY_FIELDS, "heuristic", "antipodal", "enclosed")


def _darboux(normals_nb: np.ndarray, normal: np.ndarray):
    """(n, a, b): the local frame of a sample from its neighbours' normals (k, 3)."""
    M = normals_nb.T @ normals_nb
    _, vecs = np.linalg.eigh(M)
    n = vecs[:, 2]
    if n @ normal < 0:
        n = -n
    a = vecs[:, 0] - (vecs[:, 0] @ n) * n
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    return n, a, b


class AntipodalSampler:
    """GPD-style candidates scored by antipodal quality (see the module docstring).

    >>> method = AntipodalSampler(ROBOTIQ_2F85)
    >>> grasp = method.estimate(target_W, environment_W, X_WB=np.eye(4))
    """

    name = "antipodal"

    def __init__(
        self, gripper: GripperSpec | None = None, params: AntipodalParams | None = None, **overrides
    ):
        params = params or AntipodalParams()
        if gripper is not None:
            params = replace(params, gripper=gripper)
        if overrides:
            known = {f.name for f in fields(AntipodalParams)}
            bad = sorted(set(overrides) - known)
            if bad:
                raise GraspEstimationError(
                    f"antipodal: unknown parameter(s) {bad}; known: {sorted(known)}"
                )
            params = replace(params, **overrides)
        params.validate()
        self.params = params

    # -- candidates -------------------------------------------------------------------
    def candidates(self, target, environment=None) -> CandidateSet:
        """Every feasible hand for ``target`` among ``environment`` (both (N, 3) in W)."""
        p, g = self.params, self.params.gripper
        t0 = time.perf_counter()
        tgt_raw = as_points(target, "target cloud", min_points=10, error=GraspEstimationError)
        if environment is None:
            env_raw = np.zeros((0, 3))
        else:
            env_raw = as_points(
                environment, "environment cloud", min_points=0, error=GraspEstimationError
            )
        ell = fit_ellipsoid(tgt_raw)
        tgt = voxel_downsample(tgt_raw, p.voxel_size)
        if tgt.shape[0] < 10:
            tgt = tgt_raw
        reach = g.length + 0.5 * g.max_opening + g.finger_thickness
        if env_raw.shape[0]:
            # only the environment the hand can reach from any sample matters
            near = np.linalg.norm(env_raw - ell.center, axis=1) <= reach + ell.radii[0]
            env = (
                voxel_downsample(env_raw[near], p.environment_voxel)
                if near.any()
                else np.zeros((0, 3))
            )
        else:
            env = env_raw
        tree = cKDTree(tgt)
        normals = estimate_normals(tgt, p.normal_neighbours, ell.center, tree)
        near_raw = (
            env_raw[np.linalg.norm(env_raw - ell.center, axis=1) <= reach + ell.radii[0]]
            if env_raw.shape[0]
            else env_raw
        )
        surroundings = Surroundings.from_cloud(
            near_raw, up=(0.0, 0.0, 1.0), target=tgt_raw, clearance=p.collision_clearance
        )
        hand = HandModel(g, p.collision_clearance)
        t1 = time.perf_counter()

        rng = np.random.default_rng(p.seed)
        S = min(int(p.num_samples), tgt.shape[0])
        samples = rng.choice(tgt.shape[0], size=S, replace=False)

        # O orientations x F finger placements: the (O, F, ...) of the shapes below
        n_orient, F = int(p.num_orientations), int(p.num_finger_placements)
        theta = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_orient)
        half_open = 0.5 * g.max_opening
        t, pl, pw, fl = g.finger_thickness, g.pad_length, g.pad_width, g.finger_length
        hx, hy, hz = g.housing
        c, k_out = p.collision_clearance, p.collision_outliers
        ox = np.linspace(-1.0, 1.0, F) * max(half_open - 0.005, 0.0) if F > 1 else np.zeros(1)
        n_depth = int(np.floor((fl - p.init_bite) / p.depth_step + 1e-9)) + 1
        bites = p.init_bite + p.depth_step * np.arange(max(n_depth, 1))
        D = bites.size
        cos_fc = np.cos(np.radians(p.friction_deg))
        # nothing beyond this along y_G touches any hand box (with clearance)
        y_keep = max(0.5 * hy, 0.5 * pw) + c + 1e-9

        out_T, out_w, out_anti, out_enc, out_L, out_R = [], [], [], [], [], []
        reasons = {
            "environment in the fingers": 0,
            "housing collides": 0,
            "target in a finger": 0,
            "too few points between the pads": 0,
            "nothing in the finger column": 0,
        }
        for s in samples:
            ps = tgt[s]
            nb = tree.query_ball_point(ps, p.nn_radius)
            if len(nb) < 3:
                continue
            n, a, b = _darboux(normals[nb], normals[s])
            ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
            n_t = ct * n + st * b  # (O, 3)
            x_G = ct * b - st * n
            z_G = -n_t
            R = np.stack(
                (x_G, np.broadcast_to(a, x_G.shape), z_G), axis=2
            )  # (O, 3, 3): columns x, y, z
            # the target in H; y_H = a for every orientation, so the points beyond the
            # widest box (the housing) along a can be dropped once, exactly
            rel = tgt - ps
            near_y = np.abs(rel @ a) <= y_keep
            rel = rel[near_y]
            H = np.einsum("oij,mi->ojm", R, rel)  # (O, 3, m)
            X, Y, Z = H[:, 0], H[:, 1], H[:, 2]
            Nx = np.einsum(
                "oi,mi->om", x_G, normals[near_y]
            )  # normals along the closing axis (O, m)
            Xp = X[:, None, :] - ox[None, :, None]  # (O, F, m)
            band_t = (np.abs(Y) <= 0.5 * pw)[:, None, :]
            col = band_t & (np.abs(Xp) <= half_open)
            has = col.any(axis=2)
            z_top = np.where(col, Z[:, None, :], np.inf).min(axis=2)  # (O, F)
            reasons["nothing in the finger column"] += int((~has).sum())
            if not has.any():
                continue
            z_top = np.where(has, z_top, 0.0)
            tip = z_top[:, :, None] + bites[None, None, :]  # (O, F, D)
            tip4 = tip[..., None]
            Z4 = Z[:, None, None, :]
            Xa4 = np.abs(Xp)[:, :, None, :]
            # target against the fingers: points in the finger span must stay inside the opening
            in_span = (
                band_t[:, :, None, :] & (Xa4 <= half_open + t) & (Z4 <= tip4) & (Z4 >= tip4 - fl)
            )
            reach_x = np.where(in_span, Xa4, 0.0).max(axis=3)  # (O, F, D)
            opening = np.minimum(g.max_opening, 2.0 * reach_x + g.width_margin)
            in_finger = (
                in_span & (Xa4 > 0.5 * opening[..., None]) & (Xa4 <= 0.5 * opening[..., None] + t)
            )
            bad_target_finger = in_finger.sum(axis=3) > k_out
            # the housing behind the fingers: neither target nor environment in it
            foot_t = ((np.abs(Y) <= 0.5 * hy + c)[:, None, :] & (np.abs(Xp) <= 0.5 * hx + c))[
                :, :, None, :
            ]
            back = tip4 - fl
            bad_housing = (foot_t & (Z4 <= back + c) & (Z4 >= back - hz)).sum(axis=3) > k_out
            # pads: target points between them
            in_pads = in_span & (Xa4 < 0.5 * opening[..., None]) & (Z4 >= tip4 - pl)
            enclosed = in_pads.sum(axis=3)
            few = enclosed < p.min_enclosed
            # the environment and the support: the one hand model, pushed from the first bite on
            open_of = opening.max(axis=2)  # (O, F): the widest along the push
            origin0 = ps + np.einsum(
                "oij,ofj->ofi",
                R,
                np.stack(
                    (
                        np.broadcast_to(ox, (n_orient, F)),
                        np.zeros((n_orient, F)),
                        tip[:, :, 0] - g.tip_offset,
                    ),
                    axis=2,
                ),
            )
            run = hand.free_run(
                np.repeat(R, F, axis=0),
                origin0.reshape(-1, 3),
                open_of.reshape(-1),
                surroundings,
                float(bites[-1] - bites[0]),
            ).reshape(n_orient, F)
            d_env = np.where(np.isfinite(run), np.floor(run / p.depth_step + 1e-9), -1).astype(int)
            env_free = np.arange(D)[None, None, :] <= d_env[:, :, None]
            free = ~(bad_housing | bad_target_finger) & env_free
            # deepen: from the initial bite on while the hand stays free; keep the deepest
            prefix = np.cumprod(free, axis=2).astype(bool)
            depth_i = prefix.sum(axis=2) - 1  # (O, F); -1: not free at the bite
            first = (~free[:, :, 0]) & has
            reasons["environment in the fingers"] += int((first & ~env_free[:, :, 0]).sum())
            reasons["housing collides"] += int(
                (first & env_free[:, :, 0] & bad_housing[:, :, 0]).sum()
            )
            reasons["target in a finger"] += int(
                (
                    first & env_free[:, :, 0] & ~bad_housing[:, :, 0] & bad_target_finger[:, :, 0]
                ).sum()
            )
            oo, ff = np.nonzero(has & (depth_i >= 0))
            if oo.size == 0:
                continue
            dd = depth_i[oo, ff]
            ok = ~few[oo, ff, dd]
            reasons["too few points between the pads"] += int((~ok).sum())
            oo, ff, dd = oo[ok], ff[ok], dd[ok]
            if oo.size == 0:
                continue
            # antipodal test on the points between the pads
            pads = in_pads[oo, ff, dd]  # (K, m)
            side = Xp[oo, ff]  # (K, m)
            nx = Nx[oo]
            left = (pads & (side < 0) & (-nx >= cos_fc)).sum(axis=1)
            right = (pads & (side > 0) & (nx >= cos_fc)).sum(axis=1)
            full = (left >= p.min_viable) & (right >= p.min_viable)
            half = (left >= p.min_viable) | (right >= p.min_viable)
            Rk = R[oo]
            origin = ps + np.einsum(
                "kij,kj->ki",
                Rk,
                np.column_stack((ox[ff], np.zeros(oo.size), tip[oo, ff, dd] - g.tip_offset)),
            )
            T = np.zeros((oo.size, 4, 4))
            T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = Rk, origin, 1.0
            out_T.append(T)
            out_w.append(opening[oo, ff, dd])
            out_anti.append(np.where(full, 2, np.where(half, 1, 0)))
            out_enc.append(enclosed[oo, ff, dd])
            out_L.append(left)
            out_R.append(right)
        t2 = time.perf_counter()
        if not out_T:
            detail = ", ".join(
                f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]) if v
            )
            raise GraspEstimationError(
                f"antipodal: no collision-free hand among {S} samples x {n_orient} orientations x "
                f"{F} finger placements ({detail or 'no sample had neighbours within nn_radius'}); "
                f"{env.shape[0]} environment voxels within {reach:.2f} m of the target"
            )
        T = np.concatenate(out_T)
        width = np.concatenate(out_w)
        anti = np.concatenate(out_anti)
        enc = np.concatenate(out_enc)
        support = np.minimum(np.concatenate(out_L), np.concatenate(out_R))
        # full antipodal first, then half; within a class, balanced contacts and more points between
        # the pads
        score = (
            anti
            + 0.5 * np.minimum(support, 3 * p.min_viable) / (3 * p.min_viable)
            + 0.25 * enc / max(enc.max(), 1)
        )
        order = np.argsort(-score, kind="stable")
        K = order.size
        cs = CandidateSet(
            T_WG=T[order],
            width=width[order],
            cost=np.maximum(2.75 - score[order], 0.0),
            pitch=np.zeros(K),
            yaw=np.zeros(K),
            closing_axis=np.zeros(K, dtype=int),
            depth_shift=np.zeros(K),
            ellipsoid=ell,
            mode=self.name,
            gripper=g,
            heuristic=score[order],
            antipodal=anti[order],
            enclosed=enc[order],
            target=tgt,
            normals=normals,
            environment=env,
            reasons=reasons,
        )
        cs.timings = {"normals": t1 - t0, "candidates": t2 - t1}
        return cs

    # -- selection ---------------------------------------------------------------------
    def select(
        self, cs: CandidateSet, order: np.ndarray | None = None, k: int | None = None
    ) -> np.ndarray:
        """Indices of up to ``k`` candidates in ``order`` (default: as ranked), near-duplicates
        skipped."""
        p = self.params
        k = int(p.num_selected if k is None else k)
        order = np.arange(len(cs)) if order is None else np.asarray(order)
        if p.nms_distance <= 0:
            return order[:k]
        cos_a = np.cos(np.radians(p.nms_angle_deg))
        chosen: list[int] = []
        for i in order:
            Ti = cs.T_WG[i]
            dup = False
            for j in chosen:
                Tj = cs.T_WG[j]
                if np.linalg.norm(Ti[:3, 3] - Tj[:3, 3]) < p.nms_distance:
                    # same approach and the closing axis the same up to sign (a parallel hand's
                    # symmetry)
                    if Ti[:3, 2] @ Tj[:3, 2] >= cos_a and abs(Ti[:3, 0] @ Tj[:3, 0]) >= cos_a:
                        dup = True
                        break
            if not dup:
                chosen.append(int(i))
                if len(chosen) >= k:
                    break
        return np.array(chosen, dtype=int)

    def grasps(
        self,
        cs: CandidateSet,
        idx: np.ndarray,
        cost: np.ndarray,
        X_WB=None,
        mode: str | None = None,
    ) -> Grasp:
        """Ranked :class:`Grasp` objects for candidates ``idx`` with ``cost`` (lower is better)."""
        T_WB = as_transform(X_WB)
        up = T_WB[:3, 2]
        ell = cs.ellipsoid
        found = []
        for i, cst in zip(idx, cost, strict=True):
            T = cs.T_WG[i].copy()
            approach, closing = T[:3, 2], T[:3, 0]
            elevation = float(np.arcsin(np.clip(-approach @ up, -1.0, 1.0)))
            axis = int(np.argmax(np.abs(ell.R.T @ closing)))
            found.append(
                Grasp(
                    T,
                    float(cs.width[i]),
                    ell,
                    elevation,
                    0.0,
                    float(cst),
                    closing_axis=axis,
                    depth_shift=0.0,
                    mode=mode or self.name,
                    gripper=cs.gripper,
                )
            )
        best = replace(found[0])
        best.candidates = GraspGroup.from_grasps(found)
        return best

    def estimate(self, target, environment=None, X_WB=None) -> Grasp:
        """The best antipodal hands (ranked in ``candidates``); GraspEstimationError if none."""
        t0 = time.perf_counter()
        cs = self.candidates(target, environment)
        idx = self.select(cs)
        # cost: 0 for a perfect full-antipodal hand, lower is better
        grasp = self.grasps(cs, idx, cs.cost[idx], X_WB)
        grasp.timings = {**cs.timings, "total": time.perf_counter() - t0}
        return grasp


def make_antipodal(gripper: GripperSpec, **params) -> AntipodalSampler:
    """Factory for the method registry: ``make_method("antipodal", gripper, num_samples=100)``."""
    return AntipodalSampler(gripper, **params)

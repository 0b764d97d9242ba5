"""``pointnet``: a PointNetGPD-style learned grasp scorer (a baseline).

After Liang et al., "PointNetGPD: Detecting Grasp Configurations from Point
Sets" (ICRA 2019): a small PointNet classifies a hand candidate from the
points inside its closing region, expressed in the grasp frame G.  The
candidates come from the GPD-style sampler
(:mod:`egrasp_drake.methods.antipodal`); the method returns the ones the
network rates most likely to succeed.  It is named for what it is: a
re-implementation of the idea, trained on this project's own simulator, not
the authors' network or weights.

Pieces (all here, torch only in this module):

* :func:`region_points` -- the candidate's input: target and environment
  points in the hand's finger column (|x_G| <= max_opening/2 + finger
  thickness, |y_G| <= pad width, from the back of the fingers to 1 cm past
  the tips), in G, scaled by half the maximum opening, with a fourth channel
  1 for target points and 0 for environment points, resampled to
  ``num_points`` rows (with replacement when fewer, as PointNetGPD does);
  optionally (``ModelConfig.global_features``, off by default and in the
  shipped weights, as in PointNetGPD) four global features beside the pooled
  ones: the world's up direction in G and the opening relative to the maximum;
* :class:`PointNetScorer` -- shared per-point MLP (4 -> 64 -> 128 -> 256),
  max pooling, then an MLP head (256 + globals -> 128 -> 64 -> 1 logit);
* :class:`GraspDataset` -- arrays (points, globals, labels, meta) in one
  ``.npz``; :func:`train` -- Adam with class-balanced BCE, the gripper's
  symmetry (a half turn about z_G) as augmentation, a held-out split by trial;
* checkpoints -- :func:`save_checkpoint` / :func:`load_checkpoint` (a torch
  file holding the weights, the model configuration and the training set's
  provenance; a JSON copy of the provenance beside it);
* :class:`PointNetGraspMethod` / :func:`make_pointnet` -- the grasp method.

Labels come from full simulated picks (``egrasp train-pointnet``, in
``egrasp_drake.apps.cmd_train_pointnet``): each trial executes one sampled
candidate and its outcome is the label.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.frames import as_transform
from egrasp_drake.estimation.grasp_types import Grasp
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.methods.antipodal import AntipodalSampler, CandidateSet

__all__ = [
    "CheckpointError",
    "ModelConfig",
    "PointNetScorer",
    "GraspDataset",
    "region_points",
    "candidate_features",
    "train",
    "evaluate",
    "save_checkpoint",
    "load_checkpoint",
    "default_checkpoint",
    "PointNetGraspMethod",
    "make_pointnet",
    "pairwise_auc",
    "device",
]

FORMAT = "egrasp-pointnet/1"
DATA_DIR = Path(__file__).resolve().parent.parent / "data"


class CheckpointError(GraspEstimationError):
    """A PointNet checkpoint is missing, unreadable or not one of ours (the message says which)."""


def device() -> torch.device:
    """CUDA when there is a GPU, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def default_checkpoint(gripper: GripperSpec | str) -> Path:
    """The shipped checkpoint for a gripper: ``egrasp_drake/data/pointnet_<gripper>.pt``."""
    name = gripper if isinstance(gripper, str) else gripper.name
    return DATA_DIR / f"pointnet_{name}.pt"


# -- features -------------------------------------------------------------------------------
@dataclass
class ModelConfig:
    """What the network sees and how big it is (stored in the checkpoint)."""

    num_points: int = 128
    channels: int = 4
    global_features: bool = False
    widths: tuple = (64, 128, 256)
    head: tuple = (128, 64)
    dropout: float = 0.3

    @property
    def num_globals(self) -> int:
        return 4 if self.global_features else 0


def region_points(
    T_WG: np.ndarray,
    gripper: GripperSpec,
    target: np.ndarray,
    environment: np.ndarray,
    num_points: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(num_points, 4) float32: the points in the candidate's finger column, in G
    (scaled by half the maximum opening), channel 3 = 1 for target points.
    All zeros when the region is empty."""
    g = gripper
    R, p = T_WG[:3, :3], T_WG[:3, 3]
    half = 0.5 * g.max_opening
    lim = np.array([half + g.finger_thickness, g.pad_width])
    z_lo, z_hi = g.tip_offset - g.finger_length, g.tip_offset + 0.01
    parts = []
    for pts, flag in ((target, 1.0), (environment, 0.0)):
        if pts.shape[0] == 0:
            continue
        q = (pts - p) @ R
        keep = (
            (np.abs(q[:, 0]) <= lim[0])
            & (np.abs(q[:, 1]) <= lim[1])
            & (q[:, 2] >= z_lo)
            & (q[:, 2] <= z_hi)
        )
        q = q[keep]
        if q.shape[0]:
            parts.append(np.column_stack((q / half, np.full(q.shape[0], flag))))
    if not parts:
        return np.zeros((num_points, 4), dtype=np.float32)
    allp = np.concatenate(parts)
    idx = rng.choice(allp.shape[0], size=num_points, replace=allp.shape[0] < num_points)
    return allp[idx].astype(np.float32)


def candidate_features(cs: CandidateSet, idx, X_WB=None, num_points: int = 128, seed: int = 0):
    """(points (K, num_points, 4), globals (K, 4)) for candidates ``idx`` of ``cs``."""
    idx = np.atleast_1d(np.asarray(idx, dtype=int))
    up = as_transform(X_WB)[:3, 2]
    rng = np.random.default_rng(seed)
    pts = np.zeros((idx.size, num_points, 4), dtype=np.float32)
    glob = np.zeros((idx.size, 4), dtype=np.float32)
    for k, i in enumerate(idx):
        T = cs.T_WG[i]
        pts[k] = region_points(T, cs.gripper, cs.target, cs.environment, num_points, rng)
        glob[k, :3] = T[:3, :3].T @ up
        glob[k, 3] = cs.width[i] / cs.gripper.max_opening
    return pts, glob


# -- model ----------------------------------------------------------------------------------
class PointNetScorer(nn.Module):
    """PointNet classifier: logit of success for a batch (B, N, C) of region points."""

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = c = config or ModelConfig()
        layers, cin = [], c.channels
        for w in c.widths:
            layers += [nn.Conv1d(cin, w, 1), nn.BatchNorm1d(w), nn.ReLU()]
            cin = w
        self.point_mlp = nn.Sequential(*layers)
        head, hin = [], cin + c.num_globals
        for w in c.head:
            head += [nn.Linear(hin, w), nn.ReLU(), nn.Dropout(c.dropout)]
            hin = w
        head.append(nn.Linear(hin, 1))
        self.head = nn.Sequential(*head)

    def forward(self, points: torch.Tensor, globals_: torch.Tensor | None = None) -> torch.Tensor:
        f = self.point_mlp(points.transpose(1, 2)).max(dim=2).values
        if self.config.num_globals:
            f = torch.cat((f, globals_), dim=1)
        return self.head(f).squeeze(1)


# -- data -----------------------------------------------------------------------------------
@dataclass
class GraspDataset:
    """Labelled candidates: ``points`` (K, N, 4), ``globals`` (K, 4), ``labels`` (K,)
    1 success / 0 failure / -1 not executed (the validator rejected it: no label),
    ``meta`` a list of dicts (object, seed, outcome, heuristic score, ...), and
    ``info`` (how the set was made)."""

    points: np.ndarray
    globals: np.ndarray
    labels: np.ndarray
    meta: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def labelled(self) -> GraspDataset:
        keep = self.labels >= 0
        return GraspDataset(
            self.points[keep],
            self.globals[keep],
            self.labels[keep],
            # meta may be empty (a dataset made without it): then it stays empty
            [m for m, k in zip(self.meta, keep, strict=False) if k],
            dict(self.info),
        )

    def subset(self, idx) -> GraspDataset:
        idx = np.asarray(idx, dtype=int)
        return GraspDataset(
            self.points[idx],
            self.globals[idx],
            self.labels[idx],
            [self.meta[i] for i in idx] if self.meta else [],
            dict(self.info),
        )

    def save(self, path) -> str:
        """Write ``.npz``; returns its sha256."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            points=self.points,
            globals=self.globals,
            labels=self.labels,
            meta=json.dumps(self.meta),
            info=json.dumps(self.info),
        )
        tmp.replace(path)
        return sha256(path)

    @classmethod
    def load(cls, path) -> GraspDataset:
        path = Path(path)
        if not path.is_file():
            raise GraspEstimationError(f"dataset {str(path)!r}: file not found")
        try:
            with np.load(path, allow_pickle=False) as z:
                return cls(
                    z["points"],
                    z["globals"],
                    z["labels"].astype(np.int64),
                    json.loads(str(z["meta"])),
                    json.loads(str(z["info"])),
                )
        except (OSError, ValueError, KeyError) as exc:
            raise GraspEstimationError(
                f"dataset {str(path)!r} is not a grasp dataset ({exc})"
            ) from None

    @classmethod
    def concatenate(cls, parts: list[GraspDataset]) -> GraspDataset:
        return cls(
            np.concatenate([p.points for p in parts]),
            np.concatenate([p.globals for p in parts]),
            np.concatenate([p.labels for p in parts]),
            sum((p.meta for p in parts), []),
            dict(parts[0].info) if parts else {},
        )


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def split_indices(n: int, held_out: float, seed: int):
    """(train, test) index arrays of a seeded random split."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    k = int(round(held_out * n))
    return np.sort(perm[k:]), np.sort(perm[:k])


def pairwise_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """P(score of a random success > score of a random failure), ties count half
    (the ROC AUC); NaN without both classes.  0.5 is chance."""
    scores, labels = np.asarray(scores, float), np.asarray(labels)
    pos, neg = scores[labels == 1], scores[labels == 0]
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    diff = pos[:, None] - neg[None, :]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / diff.size)


def _augment(points: torch.Tensor, glob: torch.Tensor, gen: torch.Generator):
    """A half turn about z_G for a random half of the batch (the hand is symmetric), and jitter."""
    flip = (torch.rand(points.shape[0], generator=gen) < 0.5).to(points.device)
    sign = torch.where(flip, -1.0, 1.0)[:, None]
    points = points.clone()
    glob = glob.clone()
    points[:, :, 0] *= sign
    points[:, :, 1] *= sign
    glob[:, 0] *= sign[:, 0]
    glob[:, 1] *= sign[:, 0]
    noise = torch.randn(points.shape[0], points.shape[1], 3, generator=gen).to(points.device) * 0.01
    points[:, :, :3] += noise
    return points, glob


@torch.no_grad()
def predict(
    model: PointNetScorer, points: np.ndarray, glob: np.ndarray, batch: int = 256
) -> np.ndarray:
    """Success probabilities (K,) for feature arrays."""
    model.eval()
    dev = next(model.parameters()).device
    out = []
    for i in range(0, points.shape[0], batch):
        p = torch.as_tensor(points[i : i + batch], device=dev)
        g = torch.as_tensor(glob[i : i + batch], device=dev)
        out.append(torch.sigmoid(model(p, g)).cpu().numpy())
    return np.concatenate(out) if out else np.zeros(0, dtype=np.float32)


def evaluate(model: PointNetScorer, data: GraspDataset) -> dict:
    """Accuracy, balanced accuracy and pairwise ranking AUC on ``data`` (labelled rows)."""
    data = data.labelled()
    if len(data) == 0:
        return {"n": 0}
    prob = predict(model, data.points, data.globals)
    y = data.labels
    pred = (prob >= 0.5).astype(int)
    tpr = float((pred[y == 1] == 1).mean()) if (y == 1).any() else float("nan")
    tnr = float((pred[y == 0] == 0).mean()) if (y == 0).any() else float("nan")
    return {
        "n": int(len(y)),
        "positives": int((y == 1).sum()),
        "accuracy": float((pred == y).mean()),
        "balanced_accuracy": float(np.nanmean([tpr, tnr])),
        "auc": pairwise_auc(prob, y),
        "majority_baseline": float(max((y == 1).mean(), (y == 0).mean())),
    }


def train(
    data: GraspDataset,
    config: ModelConfig | None = None,
    epochs: int = 60,
    batch_size: int = 32,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    held_out: float = 0.25,
    seed: int = 0,
    log=None,
) -> tuple[PointNetScorer, dict]:
    """Train a scorer on the labelled rows of ``data``; returns (model, metrics).

    ``held_out`` of the rows (a seeded random split; each row is a separate
    simulated trial) are kept out of training and evaluated at the end;
    ``metrics`` holds ``train`` and ``held_out`` evaluations, the split and
    the settings.  With ``held_out=0`` everything trains and only ``train``
    is reported.
    """
    config = config or ModelConfig(num_points=int(data.points.shape[1]))
    lab = data.labelled()
    if len(lab) < 4 or len(np.unique(lab.labels)) < 2:
        raise GraspEstimationError(
            f"training needs labelled successes and failures; got {len(lab)} labelled rows "
            f"({int((lab.labels == 1).sum())} successes)"
        )
    if lab.points.shape[1] != config.num_points:
        raise GraspEstimationError(
            f"dataset has {lab.points.shape[1]} points per candidate; "
            f"the model expects {config.num_points}"
        )
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    tr_idx, te_idx = (
        split_indices(len(lab), held_out, seed) if held_out > 0 else (np.arange(len(lab)), [])
    )
    tr = lab.subset(tr_idx)
    dev = device()
    model = PointNetScorer(config).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1))
    pos = max(int((tr.labels == 1).sum()), 1)
    neg = max(int((tr.labels == 0).sum()), 1)
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(neg / pos, device=dev))
    P = torch.as_tensor(tr.points)
    G = torch.as_tensor(tr.globals)
    Y = torch.as_tensor(tr.labels, dtype=torch.float32)
    t0 = time.perf_counter()
    for epoch in range(epochs):
        model.train()
        perm = torch.randperm(len(Y), generator=gen)
        total = 0.0
        for i in range(0, len(Y), batch_size):
            b = perm[i : i + batch_size]
            if b.numel() < 2:  # BatchNorm needs two samples
                continue
            p, g = _augment(P[b], G[b], gen)
            logit = model(p.to(dev), g.to(dev))
            loss = loss_fn(logit, Y[b].to(dev))
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * b.numel()
        sched.step()
        if log is not None and (epoch % 10 == 0 or epoch == epochs - 1):
            log(f"epoch {epoch + 1}/{epochs}: loss {total / len(Y):.4f}")
    metrics = {
        "train": evaluate(model, tr),
        "split": {
            "held_out_fraction": held_out,
            "seed": seed,
            "train": int(len(tr_idx)),
            "test": int(len(te_idx)),
        },
        "settings": {
            "epochs": epochs,
            "batch_size": batch_size,
            "lr": lr,
            "weight_decay": weight_decay,
        },
        "train_seconds": time.perf_counter() - t0,
        "device": str(dev),
    }
    if len(te_idx):
        te = lab.subset(te_idx)
        metrics["held_out"] = evaluate(model, te)
        heur = [m.get("heuristic_score") for m in te.meta] if te.meta else []
        if heur and all(h is not None for h in heur):
            metrics["held_out"]["heuristic_auc"] = pairwise_auc(np.array(heur), te.labels)
    model.eval()
    return model, metrics


# -- checkpoints ----------------------------------------------------------------------------
def save_checkpoint(
    path, model: PointNetScorer, gripper: GripperSpec | str, provenance: dict
) -> Path:
    """Write the weights, the model configuration and ``provenance`` to ``path``
    (a torch file), and the provenance to ``path`` with suffix ``.json``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = asdict(model.config)
    prov = {
        "format": FORMAT,
        "gripper": gripper if isinstance(gripper, str) else gripper.name,
        "model": cfg,
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "torch": torch.__version__,
        **provenance,
    }
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(
        {"format": FORMAT, "config": cfg, "state_dict": state, "provenance_json": json.dumps(prov)},
        tmp,
    )
    tmp.replace(path)
    path.with_suffix(".json").write_text(json.dumps(prov, indent=2, sort_keys=True) + "\n")
    return path


def load_checkpoint(path, map_location=None) -> tuple[PointNetScorer, dict]:
    """(model in eval mode, provenance) from a checkpoint written by :func:`save_checkpoint`.

    Raises :class:`CheckpointError` naming the path for a missing, unreadable
    or foreign file."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(
            f"PointNet checkpoint {str(path)!r} not found; train one with "
            f"`egrasp train-pointnet --out {path}` or pass checkpoint=<path>"
        )
    if not path.is_file():
        raise CheckpointError(f"PointNet checkpoint {str(path)!r} is not a file")
    try:
        blob = torch.load(path, map_location=map_location or device(), weights_only=True)
    except (
        Exception
    ) as exc:  # truncated zip, pickle garbage, wrong format: all the user can do is replace it
        raise CheckpointError(
            f"PointNet checkpoint {str(path)!r} cannot be read ({type(exc).__name__}: "
            f"{str(exc)[:200]}); retrain it with `egrasp train-pointnet`"
        ) from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        found = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(
            f"PointNet checkpoint {str(path)!r} is not an {FORMAT} checkpoint (found {found!r})"
        )
    try:
        cfg = dict(blob["config"])
        for key in ("widths", "head"):
            cfg[key] = tuple(cfg[key])
        model = PointNetScorer(ModelConfig(**cfg))
        model.load_state_dict(blob["state_dict"])
        prov = json.loads(blob["provenance_json"])
    except Exception as exc:
        raise CheckpointError(
            f"PointNet checkpoint {str(path)!r} is damaged ({type(exc).__name__}: {str(exc)[:200]})"
        ) from None
    model.to(map_location or device()).eval()
    return model, prov


# -- the grasp method -------------------------------------------------------------------------
class PointNetGraspMethod:
    """Antipodal candidates ranked by a PointNet's predicted success.

    ``estimate(target, environment, X_WB) -> Grasp`` with the ``num_selected``
    best (near-duplicates suppressed) in ``candidates``; ``cost`` is
    1 - predicted probability.  At most ``max_scored`` candidates are scored
    (the sampler's best by its antipodal heuristic, to bound the latency).
    """

    name = "pointnet"

    def __init__(
        self,
        gripper: GripperSpec,
        checkpoint=None,
        max_scored: int = 256,
        model=None,
        **sampler_params,
    ):
        self.gripper = gripper
        self.sampler = AntipodalSampler(gripper, **sampler_params)
        self.max_scored = int(max_scored)
        if model is not None:
            self.model, self.provenance = model, {}
            self.checkpoint = None
        else:
            self.checkpoint = (
                Path(checkpoint) if checkpoint is not None else default_checkpoint(gripper)
            )
            if checkpoint is None and not self.checkpoint.exists():
                shipped = sorted(p.stem[len("pointnet_") :] for p in DATA_DIR.glob("pointnet_*.pt"))
                raise CheckpointError(
                    f"no shipped PointNet weights for gripper {gripper.name!r} (shipped: "
                    f"{', '.join(shipped) or 'none'}); use one of those grippers (egrasp estimate "
                    "--gripper ...), pass checkpoint=<path>, or train weights for it with `egrasp "
                    f"train-pointnet --gripper {gripper.name} --out {self.checkpoint}` (on a "
                    "scenario with that gripper)"
                )
            self.model, self.provenance = load_checkpoint(self.checkpoint)
            trained_for = self.provenance.get("gripper")
            if trained_for and trained_for != gripper.name:
                raise CheckpointError(
                    f"PointNet checkpoint {str(self.checkpoint)!r} was trained for gripper "
                    f"{trained_for!r}, not {gripper.name!r}"
                )
        self.model.eval()

    def score(self, cs: CandidateSet, idx, X_WB=None) -> np.ndarray:
        pts, glob = candidate_features(cs, idx, X_WB, self.model.config.num_points)
        return predict(self.model, pts, glob)

    def estimate(self, target, environment=None, X_WB=None) -> Grasp:
        t0 = time.perf_counter()
        cs = self.sampler.candidates(target, environment)
        t1 = time.perf_counter()
        idx = np.arange(min(len(cs), self.max_scored))
        prob = self.score(cs, idx, X_WB)
        t2 = time.perf_counter()
        order = idx[np.argsort(-prob, kind="stable")]
        chosen = self.sampler.select(cs, order)
        p_of = dict(zip(idx.tolist(), prob.tolist(), strict=True))
        grasp = self.sampler.grasps(
            cs, chosen, np.array([1.0 - p_of[int(i)] for i in chosen]), X_WB, mode=self.name
        )
        grasp.timings = {
            **cs.timings,
            "sampling": t1 - t0,
            "scoring": t2 - t1,
            "total": time.perf_counter() - t0,
        }
        return grasp


def make_pointnet(gripper: GripperSpec, **params) -> PointNetGraspMethod:
    """Factory for the method registry: ``make_method("pointnet", gripper, checkpoint=path)``."""
    return PointNetGraspMethod(gripper, **params)

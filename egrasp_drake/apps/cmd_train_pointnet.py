"""``egrasp train-pointnet``: label antipodal candidates by simulated picks, train
the PointNetGPD-style scorer, write a checkpoint with its provenance.

Usage::

    egrasp train-pointnet [--trials 480] [--objects pen,banana,...] [--seed-start 1000]
                          [--noise 0.005] [--scenario tabletop] [--workers 2]
                          [--dataset labels.npz] [--from-dataset labels.npz]
                          [--epochs 60] [--held-out 0.25] [--out pointnet.pt]

Each trial is one full simulated pick (``run_pick``, the harness's trial) of
one object placed by its seed: the perceived target and environment clouds
go to the GPD-style sampler, one of its candidates is drawn (half the time
among its five best, otherwise among all) and executed, and the outcome is
the label (success 1; the object not coming up or slipping 0; the
validator rejecting the candidate: no label).  Trials are spread over
``--workers`` processes; the labelled set is saved to ``--dataset`` every
few trials (and reused with ``--from-dataset``).  Then the network trains on
all but ``--held-out`` of the labelled rows, is evaluated on those, and the
checkpoint (plus ``<out>.json``, the provenance: objects, seeds, noise,
scenario, label counts, dataset hash, held-out metrics, git commit,
command line) is written.
"""

from __future__ import annotations

import os
import sys
import time
import zlib
from pathlib import Path

DEFAULT_OBJECTS = (
    "pen",
    "banana",
    "apple",
    "bottle",
    "can",
    "gamepad",
    "scissors",
    "glasses_case",
    "mobile_phone",
    "box",
)
LABEL_METHOD = "_pointnet_label"


class _LabelMethod:
    """A grasp method that draws one antipodal candidate, records its features and
    returns it alone, so that the pick executes exactly that candidate."""

    name = LABEL_METHOD

    def __init__(self, gripper, rng, num_points: int, top_fraction: float = 0.5):
        from egrasp_drake.methods.antipodal import AntipodalSampler

        self.sampler = AntipodalSampler(gripper)
        self.rng = rng
        self.num_points = num_points
        self.top_fraction = top_fraction
        self.record = None

    def estimate(self, target, environment=None, X_WB=None):
        import numpy as np

        from egrasp_drake.methods.pointnet import candidate_features

        cs = self.sampler.candidates(target, environment)
        if self.rng.random() < self.top_fraction:
            pool = self.sampler.select(cs)
        else:
            pool = np.arange(len(cs))
        i = int(self.rng.choice(pool))
        pts, glob = candidate_features(
            cs, [i], X_WB, self.num_points, seed=int(self.rng.integers(1 << 31))
        )
        self.record = {
            "points": pts[0],
            "globals": glob[0],
            "heuristic_score": float(cs.heuristic[i]),
            "antipodal": int(cs.antipodal[i]),
            "candidates": len(cs),
            "rank": i,
        }
        return self.sampler.grasps(cs, np.array([i]), np.array([0.0]), X_WB, mode=LABEL_METHOD)


def label_trial(job: dict) -> dict:
    """One labelled trial (runs in a worker process)."""
    import numpy as np

    from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick
    from egrasp_drake.methods.registry import register_method

    rng = np.random.default_rng([job["seed"], zlib.crc32(job["object"].encode())])
    holder = {}

    def factory(gripper, **_):
        holder["m"] = _LabelMethod(gripper, rng, job["num_points"])
        return holder["m"]

    register_method(LABEL_METHOD, factory)
    t = time.perf_counter()
    try:
        r = run_pick(
            job["scenario"],
            job["object"],
            TrialSetup(job["noise"], job["seed"]),
            PickOptions(method=LABEL_METHOD),
        )
        outcome, reason = r.outcome, r.reason
    except Exception as exc:  # a broken trial must not end a long labelling run
        outcome, reason = "error", f"{type(exc).__name__}: {exc}"
    rec = holder.get("m").record if holder.get("m") is not None else None
    label = 1 if outcome == "success" else 0 if outcome in ("execution", "slip") else -1
    meta = {
        "object": job["object"],
        "seed": job["seed"],
        "noise": job["noise"],
        "outcome": outcome,
        "reason": reason[:160],
        "seconds": time.perf_counter() - t,
    }
    if rec is not None:
        meta.update({k: rec[k] for k in ("heuristic_score", "antipodal", "candidates", "rank")})
    return {
        "meta": meta,
        "label": label if rec is not None else -1,
        "points": None if rec is None else rec["points"],
        "globals": None if rec is None else rec["globals"],
    }


def _worker_init():
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def make_jobs(
    objects, trials: int, seed_start: int, noise: float, scenario: str, num_points: int
) -> list[dict]:
    """``trials`` jobs, objects in turn, seeds counting up from ``seed_start``."""
    objects = list(objects)
    return [
        {
            "object": objects[i % len(objects)],
            "seed": seed_start + i // len(objects),
            "noise": noise,
            "scenario": scenario,
            "num_points": num_points,
        }
        for i in range(trials)
    ]


def generate(jobs: list[dict], workers: int = 2, dataset_path=None, log=print, existing=None):
    """Run the labelling trials; returns a GraspDataset (also saved to ``dataset_path``
    every 20 trials).  Jobs already in ``existing`` (same object and seed) are skipped."""
    import multiprocessing as mp

    import numpy as np

    from egrasp_drake.methods.pointnet import GraspDataset

    rows_p, rows_g, rows_y, meta = [], [], [], []
    if existing is not None and len(existing):
        rows_p, rows_g, rows_y, meta = (
            list(existing.points),
            list(existing.globals),
            list(existing.labels),
            list(existing.meta),
        )
    done = {(m["object"], m["seed"]) for m in meta}
    todo = [j for j in jobs if (j["object"], j["seed"]) not in done]
    skipped = []
    num_points = jobs[0]["num_points"] if jobs else 128

    def snapshot():
        if not rows_y:
            return GraspDataset(
                np.zeros((0, num_points, 4), np.float32),
                np.zeros((0, 4), np.float32),
                np.zeros(0, np.int64),
                [],
                {},
            )
        return GraspDataset(
            np.stack(rows_p), np.stack(rows_g), np.array(rows_y, dtype=np.int64), list(meta), {}
        )

    def take(res):
        if res["points"] is None:
            skipped.append(res["meta"])
            return
        rows_p.append(res["points"])
        rows_g.append(res["globals"])
        rows_y.append(res["label"])
        meta.append(res["meta"])

    t0 = time.perf_counter()
    if workers <= 1:
        _worker_init()
        results = map(label_trial, todo)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init)
        results = pool.imap_unordered(label_trial, todo)
    try:
        for n, res in enumerate(results, 1):
            take(res)
            m = res["meta"]
            log(
                f"[{n}/{len(todo)}] {m['object']:12s} seed {m['seed']:5d} {m['outcome']:18s} "
                f"label {res['label']:+d}  {m['seconds']:.1f} s  ({time.perf_counter() - t0:.0f} s)"
            )
            if dataset_path is not None and n % 20 == 0:
                snapshot().save(dataset_path)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    ds = snapshot()
    ds.info = {"skipped_without_candidate": len(skipped)}
    if dataset_path is not None:
        ds.save(dataset_path)
    return ds


def _git_commit() -> str | None:
    import subprocess

    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance_of(ds, metrics: dict, args_dict: dict, dataset_sha: str | None) -> dict:
    import collections

    from egrasp_drake.apps.success import describe

    lab = ds.labelled()
    objects = collections.Counter(m["object"] for m in lab.meta)
    outcomes = collections.Counter(m["outcome"] for m in ds.meta)
    seeds = [m["seed"] for m in ds.meta]
    return {
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "git_commit": _git_commit(),
        "command": "egrasp train-pointnet " + " ".join(sys.argv[2:]) if len(sys.argv) > 1 else None,
        "arguments": args_dict,
        "dataset": {
            "sha256": dataset_sha,
            "trials": len(ds),
            "labelled": len(lab),
            "successes": int((lab.labels == 1).sum()),
            "failures": int((lab.labels == 0).sum()),
            "objects": dict(objects),
            "outcomes": dict(outcomes),
            "seeds": [min(seeds), max(seeds)] if seeds else None,
            "noise": sorted({m["noise"] for m in ds.meta}),
            "generation": {k: v for k, v in ds.info.items()},
            "labels": "one full simulated pick per candidate (egrasp_drake.apps.pick.run_pick); "
            f"success: {describe()}",
        },
        "metrics": metrics,
    }


def cmd_train_pointnet(args) -> int:

    from egrasp_drake.estimation.errors import GraspEstimationError
    from egrasp_drake.methods.pointnet import (
        GraspDataset,
        ModelConfig,
        save_checkpoint,
        sha256,
        train,
    )

    log = (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))
    dataset_path = Path(args.dataset) if args.dataset else None
    if args.from_dataset:
        ds = GraspDataset.load(args.from_dataset)
        dataset_path = Path(args.from_dataset)
        log(f"loaded {len(ds)} trials from {args.from_dataset}")
    else:
        objects = [o for o in args.objects.split(",") if o]
        from egrasp_drake.systems import models

        bad = [o for o in objects if o not in models.OBJECTS]
        if bad:
            raise GraspEstimationError(f"unknown object(s) {bad}; known: {sorted(models.OBJECTS)}")
        existing = (
            GraspDataset.load(dataset_path)
            if (dataset_path and dataset_path.exists() and args.resume)
            else None
        )
        jobs = make_jobs(
            objects, args.trials, args.seed_start, args.noise, args.scenario, args.num_points
        )
        ds = generate(jobs, args.workers, dataset_path, log, existing)
        ds.info.update(
            {
                "generated_by": "egrasp train-pointnet " + " ".join(sys.argv[2:]),
                "git_commit": _git_commit(),
                "objects": objects,
                "trials": args.trials,
                "seed_start": args.seed_start,
                "noise": args.noise,
                "scenario": args.scenario,
                "num_points": args.num_points,
                "candidate_draw": "half among the sampler's 5 best, "
                "half among all its candidates (seeded by object and seed)",
            }
        )
        if dataset_path is not None:
            ds.save(dataset_path)
    lab = ds.labelled()
    log(
        f"{len(ds)} trials, {len(lab)} labelled: {int((lab.labels == 1).sum())} successes, "
        f"{int((lab.labels == 0).sum())} failures"
    )
    # the weights belong to the gripper the labels were simulated with
    from egrasp_drake.estimation.gripper import gripper_by_name

    if args.gripper:
        gripper = gripper_by_name(args.gripper)
    if not args.gripper or not args.from_dataset:
        from egrasp_drake.systems.scenario import load_scenario

        scenario = ds.info.get("scenario", args.scenario) if args.from_dataset else args.scenario
        simulated = load_scenario(scenario).gripper.spec.spec
        if args.gripper and simulated.name != gripper.name:
            raise GraspEstimationError(
                f"--gripper {args.gripper}: the labels come from scenario {scenario!r}, "
                f"whose gripper is {simulated.name!r}"
            )
        gripper = simulated
    config = ModelConfig(num_points=int(ds.points.shape[1]), global_features=args.global_features)
    model, metrics = train(
        ds, config, epochs=args.epochs, held_out=args.held_out, seed=args.train_seed, log=log
    )
    if "held_out" in metrics:
        h = metrics["held_out"]
        log(
            f"held-out: n {h['n']}, accuracy {h['accuracy']:.3f} (majority "
            f"{h['majority_baseline']:.3f}), balanced {h['balanced_accuracy']:.3f}, AUC "
            f"{h['auc']:.3f}"
            + (
                f" (antipodal heuristic AUC {h['heuristic_auc']:.3f})"
                if "heuristic_auc" in h
                else ""
            )
        )
    if args.final_all and args.held_out > 0:
        # the reported numbers are from the split; the shipped weights then see every row
        model, m_all = train(
            ds, config, epochs=args.epochs, held_out=0.0, seed=args.train_seed, log=log
        )
        metrics["final_model"] = "retrained on all labelled rows after the held-out evaluation"
        metrics["train_all"] = m_all["train"]
    args_dict = {k: v for k, v in vars(args).items() if k != "func"}
    if (
        args.from_dataset
    ):  # nothing was simulated: the generation settings are the dataset's own (below)
        for k in (
            "trials",
            "objects",
            "seed_start",
            "noise",
            "scenario",
            "workers",
            "resume",
            "dataset",
            "num_points",
        ):
            args_dict.pop(k, None)
    dataset_sha = sha256(dataset_path) if dataset_path and dataset_path.exists() else None
    if args.export_held_out and args.held_out > 0:
        from egrasp_drake.methods.pointnet import split_indices

        _, te_idx = split_indices(len(lab), args.held_out, args.train_seed)
        held = lab.subset(te_idx)
        held.info = {
            "held_out_of": str(dataset_path) if dataset_path else None,
            "dataset_sha256": dataset_sha,
            "split": {"fraction": args.held_out, "seed": args.train_seed},
        }
        held.save(args.export_held_out)
        log(f"wrote the {len(held)} held-out rows to {args.export_held_out}")
    prov = provenance_of(ds, metrics, args_dict, dataset_sha)
    out = save_checkpoint(args.out, model, gripper, prov)
    log(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.json')}")
    return 0


def add_parser(subparsers) -> None:

    from egrasp_drake.apps.cli import _nonnegative_float, _positive_int

    p = subparsers.add_parser(
        "train-pointnet",
        help="label candidates by simulated picks and train the PointNetGPD-style scorer",
        description=__doc__.split("\n\n")[0],
    )
    sim = p.add_argument_group("labelling: one simulated pick per trial")
    sim.add_argument(
        "--trials",
        type=_positive_int,
        default=480,
        metavar="N",
        help="simulated trials, one labelled candidate each (default 480)",
    )
    sim.add_argument(
        "--objects",
        default=",".join(DEFAULT_OBJECTS),
        metavar="O1,O2",
        help=f"objects, comma-separated, used in turn (default {','.join(DEFAULT_OBJECTS)})",
    )
    sim.add_argument(
        "--seed-start",
        type=int,
        default=1000,
        metavar="SEED",
        help="first placement seed; evaluations use 0-99 (default 1000)",
    )
    sim.add_argument(
        "--noise",
        type=_nonnegative_float,
        default=0.005,
        metavar="SIGMA",
        help="Gaussian noise on each target point, metres (default 0.005)",
    )
    sim.add_argument(
        "--scenario",
        default="tabletop",
        metavar="FILE",
        help="scenario YAML, or the name of one in sim/ (default tabletop)",
    )
    sim.add_argument(
        "--workers",
        type=_positive_int,
        default=max(1, min(2, os.cpu_count() or 1)),
        metavar="K",
        help="worker processes (default: up to 2, the cores available)",
    )
    sim.add_argument(
        "--num-points",
        type=_positive_int,
        default=128,
        metavar="N",
        help="points per candidate region (default 128)",
    )
    sim.add_argument(
        "--dataset",
        default=None,
        metavar="LABELS.npz",
        help="save the labelled set here, every 20 trials (default: not saved)",
    )
    sim.add_argument("--resume", action="store_true", help="keep the trials already in --dataset")
    sim.add_argument(
        "--from-dataset",
        default=None,
        metavar="LABELS.npz",
        help="train on this labelled set and simulate nothing (default: simulate)",
    )
    tr = p.add_argument_group("training")
    tr.add_argument(
        "--gripper",
        default=None,
        metavar="NAME",
        help="gripper preset of the weights (default: the scenario's, tabletop: robotiq_2f85)",
    )
    tr.add_argument(
        "--epochs", type=_positive_int, default=60, metavar="N", help="training epochs (default 60)"
    )
    tr.add_argument(
        "--held-out",
        type=_fraction,
        default=0.25,
        metavar="F",
        help="fraction of labelled rows kept for evaluation, in [0, 1) (default 0.25)",
    )
    tr.add_argument(
        "--train-seed",
        type=int,
        default=0,
        metavar="SEED",
        help="seed of the split and of the training (default 0)",
    )
    tr.add_argument(
        "--global-features",
        action="store_true",
        help="give the network the up direction in G and the opening besides the points "
        "(PointNetGPD, and the default, use the points only)",
    )
    tr.add_argument(
        "--final-all",
        action="store_true",
        help="after the held-out evaluation, retrain on every labelled row for the written weights",
    )
    tr.add_argument(
        "--export-held-out",
        default=None,
        metavar="HELD.npz",
        help="also write the held-out rows for later evaluation of these weights (default: not "
        "written)",
    )
    tr.add_argument(
        "--out",
        default="pointnet.pt",
        metavar="FILE.pt",
        help="checkpoint path; its provenance goes beside it as .json (default pointnet.pt)",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_train_pointnet)


def _fraction(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction, got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text!r}")
    return value

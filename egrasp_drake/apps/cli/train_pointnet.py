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
command line) is written.  The labelling is
:mod:`egrasp_drake.apps.pointnet_labels`; the network :mod:`egrasp_drake.methods.pointnet`.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from egrasp_drake.apps.cli.common import fraction, nonnegative_float, positive_int
from egrasp_drake.apps.pointnet_labels import (
    DEFAULT_OBJECTS,
    generate,
    git_commit,
    make_jobs,
    provenance_of,
)

__all__ = ["TrainPointnetOptions", "add_parser", "run"]


@dataclass(frozen=True)
class TrainPointnetOptions:
    """``egrasp train-pointnet``'s options: one field per flag (its ``--help``; its
    parser holds the defaults)."""

    trials: int
    objects: str  # comma-separated
    seed_start: int
    noise: float
    scenario: str
    workers: int
    num_points: int
    dataset: str | None
    resume: bool
    from_dataset: str | None
    gripper: str | None
    epochs: int
    held_out: float
    train_seed: int
    global_features: bool
    final_all: bool
    export_held_out: str | None
    out: str
    quiet: bool


Options = TrainPointnetOptions


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "train-pointnet",
        help="label candidates by simulated picks and train the PointNetGPD-style scorer",
        description=__doc__.split("\n\n")[0],
    )
    sim = p.add_argument_group("labelling: one simulated pick per trial")
    sim.add_argument(
        "--trials",
        type=positive_int,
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
        type=nonnegative_float,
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
        type=positive_int,
        default=max(1, min(2, os.cpu_count() or 1)),
        metavar="K",
        help="worker processes (default: up to 2, the cores available)",
    )
    sim.add_argument(
        "--num-points",
        type=positive_int,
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
        "--epochs", type=positive_int, default=60, metavar="N", help="training epochs (default 60)"
    )
    tr.add_argument(
        "--held-out",
        type=fraction,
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
    return p


def run(options: TrainPointnetOptions) -> int:
    """Label (or load) the data set, train, evaluate on the held-out rows, write the
    checkpoint and its provenance; 0."""
    o = options
    from egrasp_drake.estimation.errors import GraspEstimationError
    from egrasp_drake.methods.pointnet import (
        GraspDataset,
        ModelConfig,
        save_checkpoint,
        sha256,
        train,
    )

    log = (lambda s: None) if o.quiet else (lambda s: print(s, flush=True))
    dataset_path = Path(o.dataset) if o.dataset else None
    if o.from_dataset:
        ds = GraspDataset.load(o.from_dataset)
        dataset_path = Path(o.from_dataset)
        log(f"loaded {len(ds)} trials from {o.from_dataset}")
    else:
        objects = [o for o in o.objects.split(",") if o]
        from egrasp_drake.systems import models

        bad = [o for o in objects if o not in models.OBJECTS]
        if bad:
            raise GraspEstimationError(f"unknown object(s) {bad}; known: {sorted(models.OBJECTS)}")
        existing = (
            GraspDataset.load(dataset_path)
            if (dataset_path and dataset_path.exists() and o.resume)
            else None
        )
        jobs = make_jobs(objects, o.trials, o.seed_start, o.noise, o.scenario, o.num_points)
        ds = generate(jobs, o.workers, dataset_path, log, existing)
        ds.info.update(
            {
                "generated_by": "egrasp train-pointnet " + " ".join(sys.argv[2:]),
                "git_commit": git_commit(),
                "objects": objects,
                "trials": o.trials,
                "seed_start": o.seed_start,
                "noise": o.noise,
                "scenario": o.scenario,
                "num_points": o.num_points,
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

    if o.gripper:
        gripper = gripper_by_name(o.gripper)
    if not o.gripper or not o.from_dataset:
        from egrasp_drake.systems.scenario import load_scenario

        scenario = ds.info.get("scenario", o.scenario) if o.from_dataset else o.scenario
        simulated = load_scenario(scenario).gripper.gripper_spec
        if o.gripper and simulated.name != gripper.name:
            raise GraspEstimationError(
                f"--gripper {o.gripper}: the labels come from scenario {scenario!r}, "
                f"whose gripper is {simulated.name!r}"
            )
        gripper = simulated
    config = ModelConfig(num_points=int(ds.points.shape[1]), global_features=o.global_features)
    model, metrics = train(
        ds, config, epochs=o.epochs, held_out=o.held_out, seed=o.train_seed, log=log
    )
    if "held_out" in metrics:
        h = metrics["held_out"]
        log(
            f"held-out: n {h['n']}, accuracy {h['accuracy']:.3f} (majority "
            f"{h['majority_baseline']:.3f}), "
            f"balanced {h['balanced_accuracy']:.3f}, AUC {h['auc']:.3f}"
            + (
                f" (antipodal heuristic AUC {h['heuristic_auc']:.3f})"
                if "heuristic_auc" in h
                else ""
            )
        )
    if o.final_all and o.held_out > 0:
        # the reported numbers are from the split; the shipped weights then see every row
        model, m_all = train(ds, config, epochs=o.epochs, held_out=0.0, seed=o.train_seed, log=log)
        metrics["final_model"] = "retrained on all labelled rows after the held-out evaluation"
        metrics["train_all"] = m_all["train"]
    # the command line as typed options (and the command, as the provenance always had it)
    args_dict = {"command": "train-pointnet", **dataclasses.asdict(o)}
    if (
        o.from_dataset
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
    if o.export_held_out and o.held_out > 0:
        from egrasp_drake.methods.pointnet import split_indices

        _, te_idx = split_indices(len(lab), o.held_out, o.train_seed)
        held = lab.subset(te_idx)
        held.info = {
            "held_out_of": str(dataset_path) if dataset_path else None,
            "dataset_sha256": dataset_sha,
            "split": {"fraction": o.held_out, "seed": o.train_seed},
        }
        held.save(o.export_held_out)
        log(f"wrote the {len(held)} held-out rows to {o.export_held_out}")
    prov = provenance_of(ds, metrics, args_dict, dataset_sha)
    out = save_checkpoint(o.out, model, gripper, prov)
    log(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.json')}")
    return 0

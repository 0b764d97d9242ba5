"""Labelled grasp candidates for the PointNetGPD-style scorer
(``egrasp train-pointnet``): one full simulated pick per candidate.

Each trial (:func:`label_trial`) is one ``run_pick`` of one object placed by
its seed: the perceived target and environment clouds go to the GPD-style
sampler, one of its candidates is drawn (half the time among its five best,
otherwise among all) and executed, and the outcome is the label (success 1;
the object not coming up or slipping 0; the validator rejecting the
candidate: no label).  :func:`generate` spreads the trials over worker
processes and saves the labelled set as it grows; :func:`provenance_of`
describes a trained checkpoint's data.
"""

from __future__ import annotations

import os
import sys
import time
import zlib
from pathlib import Path

__all__ = ["DEFAULT_OBJECTS", "generate", "git_commit", "label_trial", "make_jobs", "provenance_of"]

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


def git_commit() -> str | None:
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
        "git_commit": git_commit(),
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

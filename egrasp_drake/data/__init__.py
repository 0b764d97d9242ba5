"""Bundled example clouds (synthetic, with known truth).

Made by ``scripts/make_example_clouds.py``: single-view clouds of a few
objects resting on a table (z = 0) about 0.85 m from the arm base at the
origin of W, with 5 mm Gaussian noise, and one environment cloud (the table
around them and a clutter block).  ``examples.json`` records each object's
shape, true size and pose.

>>> from egrasp_drake.data import example_names, load_example, load_environment
>>> target = load_example("can")          # (N, 3) float64, W
>>> environment = load_environment()      # (M, 3) float64, W
>>> example_info("can")["center"]         # the true centre, metres

A bundled RGB-D frame (``frames.json``, made by
``scripts/make_example_frame.py``): ``clutter``, the simulated D455's view of
nine objects on a table, four pairs of them touching, with its label image
and each object's centre pixel and box:

>>> from egrasp_drake.data import frame_path, frame_info
>>> frame_info("clutter")["objects"]["can_3"]["centre_pixel"]   # [u, v]

numpy and json only (layer 1, no pydrake).
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = [
    "DATA_DIR",
    "example_names",
    "example_info",
    "examples_info",
    "load_example",
    "load_environment",
    "example_path",
    "environment_path",
    "frame_names",
    "frame_info",
    "frame_path",
]

DATA_DIR = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def _info() -> dict:
    path = DATA_DIR / "examples.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(
            f"bundled example index {path} is missing; regenerate it with "
            "scripts/make_example_clouds.py"
        ) from None


def examples_info() -> dict:
    """The whole of ``examples.json`` (camera, noise, examples, environment)."""
    return json.loads(json.dumps(_info()))  # a copy the caller may change


def example_names() -> list[str]:
    """Names of the bundled examples, e.g. ``["apple", "box", "can", "pen"]``."""
    return sorted(_info()["examples"])


def example_info(name: str) -> dict:
    """Truth and provenance of example ``name``: shape, size, X_WO, center, seed, ..."""
    examples = _info()["examples"]
    if name not in examples:
        raise ValueError(
            f"unknown example {name!r}; bundled examples: {', '.join(sorted(examples))}"
        )
    return json.loads(json.dumps(examples[name]))


def example_path(name: str) -> Path:
    """Path of the target cloud of example ``name`` (a .npy file)."""
    return DATA_DIR / example_info(name)["file"]


def environment_path() -> Path:
    """Path of the shared environment cloud (a .npy file)."""
    return DATA_DIR / _info()["environment"]["file"]


def load_example(name: str) -> np.ndarray:
    """The target cloud of example ``name``, (N, 3) float64 in W."""
    return np.load(example_path(name), allow_pickle=False).astype(np.float64)


def load_environment() -> np.ndarray:
    """The environment cloud shared by the examples, (M, 3) float64 in W."""
    return np.load(environment_path(), allow_pickle=False).astype(np.float64)


@lru_cache(maxsize=1)
def _frames() -> dict:
    path = DATA_DIR / "frames.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(
            f"bundled frame index {path} is missing; regenerate it with "
            "scripts/make_example_frame.py"
        ) from None


def frame_names() -> list[str]:
    """Names of the bundled RGB-D frames, e.g. ``["clutter"]``."""
    return sorted(_frames())


def frame_info(name: str) -> dict:
    """Truth and provenance of bundled frame ``name``: seed, camera pose, objects
    (label, model, touching, centre pixel, box)."""
    frames = _frames()
    if name not in frames:
        raise ValueError(
            f"unknown example frame {name!r}; bundled frames: {', '.join(sorted(frames))}"
        )
    return json.loads(json.dumps(frames[name]))


def frame_path(name: str) -> Path:
    """Path of bundled RGB-D frame ``name`` (an .npz for ``load_rgbd``)."""
    return DATA_DIR / frame_info(name)["file"]

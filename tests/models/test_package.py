"""The egrasp_models package: every model parses offline, the generators
reproduce the committed files, nothing refers to Drake's remote models."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from drake_model_helpers import REPO, fresh_parser
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant

from egrasp_drake.systems import models

REMOTE = "drake" + "_models"  # spelled apart so this file does not match its own grep


def test_models_dir_is_the_repo_models_folder():
    assert models.MODELS_DIR == REPO / "models"
    assert (models.MODELS_DIR / "package.xml").is_file()
    pm = PackageMap.MakeEmpty()
    models.add_egrasp_models_package(pm)
    models.add_egrasp_models_package(pm)  # twice is harmless
    assert Path(pm.GetPath(models.PACKAGE_NAME)).resolve() == models.MODELS_DIR.resolve()


def test_model_url():
    assert models.model_url("can") == "package://egrasp_models/objects/can.sdf"
    assert models.model_url("elfin5") == "package://egrasp_models/arms/elfin5.sdf"
    assert models.model_url("objects/can.sdf") == "package://egrasp_models/objects/can.sdf"
    assert models.model_path("ag95").is_file()
    with pytest.raises(KeyError, match="known models"):
        models.model_url("no_such_model")


@pytest.mark.parametrize("name", sorted(models.MODEL_PATHS))
def test_every_model_parses_offline(name):
    plant = MultibodyPlant(0.005)
    parser = fresh_parser(plant)
    assert not parser.package_map().Contains(REMOTE)
    (instance,) = parser.AddModelsFromUrl(models.model_url(name))
    plant.Finalize()
    assert plant.num_bodies() > 1
    assert plant.GetModelInstanceName(instance) == name


def test_add_model_renames():
    plant = MultibodyPlant(0.005)
    parser = Parser(plant)
    a = models.add_model(parser, "can", "can_1")
    b = models.add_model(parser, "can", "can_2")
    plant.Finalize()
    assert plant.GetModelInstanceName(a) == "can_1"
    assert plant.GetBodyByName("can", b).name() == "can"


def test_no_file_references_remote_models():
    offenders = []
    for path in (REPO / "models").rglob("*"):
        if path.is_file() and REMOTE in path.read_text(errors="ignore"):
            offenders.append(path)
    pattern = "package://" + REMOTE
    for folder in ("egrasp_drake", "sim", "scripts", "notebooks", "benchmarks"):
        for path in (REPO / folder).rglob("*"):
            if path.is_file() and path.suffix in {
                ".py",
                ".sdf",
                ".urdf",
                ".xml",
                ".yaml",
                ".yml",
                ".dmd",
                ".ipynb",
            }:
                if pattern in path.read_text(errors="ignore"):
                    offenders.append(path)
    assert not offenders, f"files referring to {REMOTE}: {offenders}"


def _run(script, out):
    subprocess.run(
        [sys.executable, str(REPO / "models" / script), str(out)],
        check=True,
        capture_output=True,
        cwd=REPO,
    )


def test_generate_meshes_reproduces_committed_objs(tmp_path):
    _run("generate_meshes.py", tmp_path)
    made = sorted(p.name for p in tmp_path.glob("*.obj"))
    assert made == [
        "banana.obj",
        "gamepad.obj",
        "gamepad_body.obj",
        "gamepad_grip_left.obj",
        "gamepad_grip_right.obj",
        "scissors.obj",
    ]
    for name in made:
        assert (tmp_path / name).read_bytes() == (REPO / "models" / "meshes" / name).read_bytes(), (
            name
        )


def test_generate_sdf_reproduces_committed_sdfs(tmp_path):
    _run("generate_sdf.py", tmp_path)
    made = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*.sdf"))
    assert made == sorted(models.MODEL_PATHS.values())
    for rel in made:
        assert (tmp_path / rel).read_bytes() == (REPO / "models" / rel).read_bytes(), (
            f"{rel} differs from the generator's output: run `python models/generate_sdf.py`"
        )


def test_plant_config_is_sap_hydroelastic():
    cfg = models.plant_config()
    assert cfg.discrete_contact_approximation == "sap"
    assert cfg.contact_model == "hydroelastic_with_fallback"
    assert cfg.time_step == 0.005

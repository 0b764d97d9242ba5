"""The PointNetGPD-style scorer: training loop, checkpoints, the method, and the
shipped weights against held-out simulated picks."""

import json
from pathlib import Path

import numpy as np
import pytest

# Skip the module without torch before importing the modules that need it.
torch = pytest.importorskip("torch")

from egrasp_drake import GraspEstimationError  # noqa: E402
from egrasp_drake.estimation.gripper import AG95, ROBOTIQ_2F85, ROBOTIQ_2F140  # noqa: E402
from egrasp_drake.methods.pointnet import (  # noqa: E402
    CheckpointError,
    GraspDataset,
    ModelConfig,
    PointNetGraspMethod,
    default_checkpoint,
    evaluate,
    load_checkpoint,
    pairwise_auc,
    predict,
    save_checkpoint,
    train,
)
from egrasp_drake.methods.registry import make_method  # noqa: E402
from tests.baselines.helpers import hand_hits, tiny_dataset  # noqa: E402
from tests.estimation.scenes import tabletop  # noqa: E402

HELD_OUT = Path(__file__).parent / "data" / "pointnet_heldout.npz"


@pytest.fixture(scope="module")
def tiny():
    return tiny_dataset()


@pytest.fixture(scope="module")
def tiny_model(tiny):
    return train(
        tiny, ModelConfig(num_points=64, global_features=False), epochs=40, held_out=0.3, seed=0
    )


def test_train_loop_learns_a_rule_from_the_points(tiny, tiny_model):
    model, metrics = tiny_model
    assert metrics["split"]["train"] + metrics["split"]["test"] == len(tiny.labelled())
    # the label is decided by the points; the held-out rows are ranked well above chance
    assert metrics["held_out"]["auc"] >= 0.7, metrics["held_out"]
    assert metrics["train"]["auc"] >= 0.7, metrics["train"]


def test_checkpoint_round_trip_keeps_weights_and_provenance(tmp_path, tiny, tiny_model):
    model, metrics = tiny_model
    path = save_checkpoint(
        tmp_path / "tiny.pt",
        model,
        ROBOTIQ_2F85,
        {"dataset": {"trials": len(tiny)}, "metrics": metrics},
    )
    loaded, prov = load_checkpoint(path, map_location="cpu")
    assert prov["gripper"] == "robotiq_2f85" and prov["dataset"]["trials"] == len(tiny)
    assert prov["format"] == "egrasp-pointnet/1" and prov["parameters"] > 0
    assert json.loads(path.with_suffix(".json").read_text()) == prov
    a = predict(model.cpu(), tiny.points, tiny.globals)
    b = predict(loaded, tiny.points, tiny.globals)
    assert np.allclose(a, b, atol=1e-6)


def test_missing_corrupt_and_foreign_checkpoints_are_clear_errors(tmp_path):
    with pytest.raises(CheckpointError, match="not found.*egrasp train-pointnet"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"\x00definitely not a torch file" * 10)
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(bad)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not an egrasp-pointnet/1 checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="is not a file"):
        load_checkpoint(tmp_path)
    # through the registry: a GraspEstimationError naming the path
    with pytest.raises(GraspEstimationError, match="nope.pt"):
        make_method("pointnet", ROBOTIQ_2F85, checkpoint=tmp_path / "nope.pt")


def test_a_gripper_without_shipped_weights_is_told_what_exists():
    with pytest.raises(
        CheckpointError,
        match="no shipped PointNet weights for gripper 'robotiq_2f140'.*ag95, robotiq_2f85",
    ):
        make_method("pointnet", ROBOTIQ_2F140)


def test_checkpoint_for_another_gripper_is_refused(tmp_path, tiny_model):
    path = save_checkpoint(tmp_path / "ag.pt", tiny_model[0], AG95, {})
    with pytest.raises(CheckpointError, match="trained for gripper 'ag95'"):
        PointNetGraspMethod(ROBOTIQ_2F85, checkpoint=path)


def test_method_ranks_sampler_candidates_by_the_network(tiny_model):
    model = tiny_model[0]
    m = PointNetGraspMethod(ROBOTIQ_2F85, model=model)
    scene = tabletop("can", seed=7, sigma=0.003)
    g = m.estimate(scene.target, scene.environment)
    assert g.mode == "pointnet" and 1 <= len(g.candidates) <= 5
    costs = [c.cost for c in g.candidates]
    assert costs == sorted(costs) and all(0.0 <= c <= 1.0 for c in costs)
    for c in g.candidates:
        hits = hand_hits(c, scene.environment)
        assert hits["finger_left"] + hits["finger_right"] + hits["housing"] <= 2, hits
    assert {"sampling", "scoring", "total"} <= set(g.timings)
    with pytest.raises(GraspEstimationError, match="target cloud"):
        m.estimate(np.zeros((3, 3)))


def test_pairwise_auc():
    assert pairwise_auc(np.array([0.9, 0.8, 0.1]), np.array([1, 1, 0])) == 1.0
    assert pairwise_auc(np.array([0.5, 0.5]), np.array([1, 0])) == 0.5
    assert np.isnan(pairwise_auc(np.array([0.5]), np.array([1])))


def test_dataset_round_trip_and_bad_files(tmp_path, tiny):
    sha = tiny.save(tmp_path / "d.npz")
    back = GraspDataset.load(tmp_path / "d.npz")
    assert len(sha) == 64 and len(back) == len(tiny) and back.meta == tiny.meta
    assert np.array_equal(back.points, tiny.points) and np.array_equal(back.labels, tiny.labels)
    with pytest.raises(GraspEstimationError, match="not found"):
        GraspDataset.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("junk")
    with pytest.raises(GraspEstimationError, match="not a grasp dataset"):
        GraspDataset.load(tmp_path / "junk.npz")


def test_training_needs_both_classes(tiny):
    one_class = GraspDataset(tiny.points, tiny.globals, np.ones(len(tiny), dtype=np.int64))
    with pytest.raises(GraspEstimationError, match="successes and failures"):
        train(one_class, ModelConfig(num_points=64), epochs=1)


def test_cli_trains_from_a_dataset_and_writes_a_checkpoint(tmp_path, tiny):
    from egrasp_drake.apps.cli import main

    tiny.save(tmp_path / "tiny.npz")
    out = tmp_path / "cli.pt"
    rc = main(
        [
            "train-pointnet",
            "--from-dataset",
            str(tmp_path / "tiny.npz"),
            "--epochs",
            "2",
            "--gripper",
            "robotiq_2f85",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    model, prov = load_checkpoint(out)
    assert model.config.num_points == 64
    assert prov["dataset"]["trials"] == len(tiny) and len(prov["dataset"]["sha256"]) == 64
    assert "held_out" in prov["metrics"]
    assert (
        main(
            [
                "train-pointnet",
                "--from-dataset",
                str(tmp_path / "missing.npz"),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 2
    )


# -- the shipped weights ---------------------------------------------------------------------
shipped = pytest.mark.skipif(
    not default_checkpoint("robotiq_2f85").exists(), reason="no shipped weights"
)


@shipped
def test_shipped_weights_rank_held_out_simulated_picks_better_than_chance():
    """Held-out labelled picks (never trained on; see docs/baselines.md for how
    they were made): a simulated success is ranked above a simulated failure
    with probability well above 1/2."""
    model, prov = load_checkpoint(default_checkpoint("robotiq_2f85"), map_location="cpu")
    data = GraspDataset.load(HELD_OUT).labelled()
    assert data.info.get("dataset_sha256") == prov["dataset"]["sha256"], (
        "held-out rows from another set"
    )
    m = evaluate(model, data)
    assert m["n"] >= 50 and 0 < m["positives"] < m["n"]
    assert m["auc"] > 0.6, m
    assert m["balanced_accuracy"] > 0.55, m
    # the numbers recorded at training time are the ones this test measures
    assert abs(prov["metrics"]["held_out"]["auc"] - m["auc"]) < 1e-6


@pytest.mark.parametrize("gripper", [ROBOTIQ_2F85, AG95], ids=lambda g: g.name)
def test_shipped_weights_are_small_and_described(gripper):
    path = default_checkpoint(gripper.name)
    if not path.exists():
        pytest.skip(f"no shipped weights for {gripper.name}")
    assert path.stat().st_size < 5e6
    prov = json.loads(path.with_suffix(".json").read_text())
    assert prov["gripper"] == gripper.name
    assert prov["dataset"]["labels"].startswith("one full simulated pick")
    assert prov["dataset"]["successes"] > 0 and prov["dataset"]["failures"] > 0
    # at training, its held-out rows were ranked well above chance
    held = prov["metrics"]["held_out"]
    assert held["n"] >= 50 and held["auc"] > 0.6, held
    g = make_method("pointnet", gripper).estimate(*_can())
    assert g.mode == "pointnet"
    # the grasp fits the gripper it was trained for
    assert 0 < g.width <= gripper.max_opening + 1e-9


def _can():
    s = tabletop("can", seed=0)
    return s.target, s.environment


@pytest.mark.slow
def test_one_labelling_trial_and_picks_with_both_baselines():
    """The labelling trial (a full simulated pick of one drawn candidate) and the
    pick with each baseline by name."""
    from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick
    from egrasp_drake.apps.pointnet_labels import label_trial

    res = label_trial(
        {"object": "apple", "seed": 1001, "noise": 0.005, "scenario": "tabletop", "num_points": 32}
    )
    assert res["points"].shape == (32, 4) and res["globals"].shape == (4,)
    assert res["label"] in (-1, 0, 1) and res["meta"]["outcome"] != "error", res["meta"]
    assert (res["label"] == 1) == (res["meta"]["outcome"] == "success")
    for method in ("antipodal", "pointnet"):
        r = run_pick("tabletop", "can", TrialSetup(seed=0), PickOptions(method=method))
        assert r.method == method and r.outcome not in ("estimation", "error"), (
            method,
            r.outcome,
            r.reason,
        )

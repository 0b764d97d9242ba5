"""Grid files: typed loading, errors naming file and key, seeds, trial lists (no simulation)."""

from __future__ import annotations

import pytest

from egrasp_drake.apps.bench.grid import GRID_DIR, GridError, derive_seed, load_grid


def write(tmp_path, text, name="g.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = """
name: t
scenario: {scenario}
trials: 3
methods: [adaptive, paper]
objects: [can, pen]
distances:
  - {{name: d1, min: 0.6, max: 0.8}}
  - {{name: d2, min: 0.8, max: 1.0}}
noise_mm: [5, 10]
"""


def good(tmp_path, **subs):
    text = GOOD.format(scenario=str(GRID_DIR.parent / "tabletop.yaml"))
    for k, v in subs.items():
        text = text.replace(k, v)
    return write(tmp_path, text)


@pytest.mark.parametrize(
    "name", ["quick", "paper_table1", "paper_table1_clutter", "paper_table1_kinematic"]
)
def test_shipped_grids_load(name):
    g = load_grid(name)
    assert g.name == name
    assert g.success_height == 0.20 and g.lift_height == 0.22 and g.lift_peak_acceleration == 4.0


def test_the_kinematic_table1_pairs_with_table1():
    ref, kin = load_grid("paper_table1"), load_grid("paper_table1_kinematic")
    assert kin.free_space == "kinematic" and ref.free_space == "simulated"
    assert {**kin.spec(), "name": ref.name, "free_space": None} == {
        **ref.spec(),
        "free_space": None,
    }
    assert kin.trials == ref.trials and kin.methods == ref.methods
    for a, b in zip(
        ref.iter_trials(["adaptive"], 2), kin.iter_trials(["adaptive"], 2), strict=True
    ):
        assert (a.cell, a.index, a.placement_seed, a.noise_seed) == (
            b.cell,
            b.index,
            b.placement_seed,
            b.noise_seed,
        )


def test_paper_table1_is_the_papers_grid():
    g = load_grid(GRID_DIR / "paper_table1.yaml")
    assert g.objects == [
        "pen",
        "banana",
        "apple",
        "bottle",
        "can",
        "gamepad",
        "scissors",
        "glasses_case",
    ]
    assert [(b.name, b.min, b.max) for b in g.distances] == [
        ("d1", 0.6, 0.8),
        ("d2", 0.8, 1.0),
        ("d3", 1.0, 1.2),
    ]
    assert g.noise == [0.005, 0.010, 0.015]
    assert g.trials == 1000
    assert len(g.all_trials(["adaptive"])) == 72_000


def test_trials_unique_and_balanced(tmp_path):
    g = load_grid(good(tmp_path))
    ts = g.all_trials(["adaptive", "paper"])
    assert len(ts) == 2 * 2 * 2 * 2 * 3
    assert len({t.key for t in ts}) == len(ts)
    # index-major: every cell's trial 0 comes before any trial 1... in blocks of 8
    assert max(t.index for t in ts[:16]) < 8


def test_seeds_do_not_depend_on_the_method(tmp_path):
    g = load_grid(good(tmp_path))
    by = {}
    for t in g.all_trials(["adaptive", "paper"]):
        by.setdefault((t.cell, t.index), set()).add((t.placement_seed, t.noise_seed))
    assert all(len(v) == 1 for v in by.values())
    # the noise levels of one object and bin share placements; noise draws differ
    a = g.trial("adaptive", "can", g.distances[0], 0.005, 1)
    b = g.trial("adaptive", "can", g.distances[0], 0.010, 1)
    assert a.placement_seed == b.placement_seed and a.noise_seed != b.noise_seed
    assert derive_seed(0, "x", 1) == derive_seed(0, "x", 1) < 2**31


@pytest.mark.parametrize(
    "old,new,message",
    [
        ("trials: 3", "trials: three", "key 'trials': expected int"),
        ("trials: 3", "trials: 0", "key 'trials': must be >= 1"),
        (
            "objects: [can, pen]",
            "objects: [can, teapot]",
            "key 'objects[1]': unknown object 'teapot'",
        ),
        (
            "methods: [adaptive, paper]",
            "methods: [adaptive, gpd9000]",
            "unknown grasp method 'gpd9000'",
        ),
        (
            "{name: d2, min: 0.8, max: 1.0}",
            "{name: d2, min: 1.0, max: 0.8}",
            "key 'distances[1]': needs 0 < min < max",
        ),
        (
            "{name: d2, min: 0.8, max: 1.0}",
            "{name: d2, min: 0.8}",
            "key 'distances[1].max': missing",
        ),
        ("noise_mm: [5, 10]", "noise_mm: [5, -1]", "key 'noise_mm[1]'"),
        ("noise_mm: [5, 10]", "noise: [5, 10]", "key 'noise': unknown key"),
        ("name: t", "", "key 'name': missing"),
    ],
)
def test_malformed_grid_errors_name_file_and_key(tmp_path, old, new, message):
    p = good(tmp_path, **{old: new})
    with pytest.raises(GridError) as e:
        load_grid(p)
    assert str(p) in str(e.value) and message in str(e.value)


def test_not_yaml_and_missing_file(tmp_path):
    p = write(tmp_path, "name: [unclosed\n")
    with pytest.raises(GridError, match="not valid YAML"):
        load_grid(p)
    with pytest.raises(GridError, match="file not found"):
        load_grid(tmp_path / "nope.yaml")
    with pytest.raises(GridError, match="key 'scenario': no scenario"):
        load_grid(good(tmp_path, **{str(GRID_DIR.parent / "tabletop.yaml"): "no_such_scene"}))

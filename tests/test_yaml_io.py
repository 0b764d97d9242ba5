"""The one YAML loader (egrasp_drake.yaml_io): alias bombs and recursive
aliases are refused before anything walks them, in scenarios and in grids;
quoted values in errors are short; ordinary aliases still load."""

from __future__ import annotations

from pathlib import Path

import pytest

from egrasp_drake.apps.bench.grid import GRID_DIR, GridError, load_grid
from egrasp_drake.yaml_io import MAX_ALIAS_NODES, YamlError, brief, compose_yaml, load_yaml

SIM = Path(__file__).resolve().parents[1] / "sim"


def alias_bomb(levels: int, width: int = 10) -> str:
    """A flow sequence of ``width ** levels`` numbers in about ``levels * width * 4`` characters."""
    parts = ["&l0 [" + ", ".join(["0.1"] * width) + "]"]
    for i in range(1, levels):
        parts.append(f"&l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "[" + ", ".join(parts) + "]"


def test_loader_refuses_an_alias_bomb_and_a_recursive_alias():
    bomb = f"x: {alias_bomb(6)}\n"  # 10^6 numbers in 300 characters
    assert len(bomb) < 400
    for load in (compose_yaml, load_yaml):
        with pytest.raises(
            YamlError, match=f"aliases .* expand to more than {MAX_ALIAS_NODES} nodes"
        ):
            load(bomb)
        with pytest.raises(YamlError, match="recursive alias"):
            load("x: &a [1, *a]\n")
        with pytest.raises(YamlError, match="not valid YAML"):
            load("x: [unclosed\n")


def test_loader_keeps_ordinary_aliases():
    text = (
        "base: &b {x: 1, y: [1, 2, 3]}\ncopies: [*b, *b, *b]\n" + f"small: {alias_bomb(3)}\n"
    )  # 1000 numbers
    data = load_yaml(text)
    assert data["copies"] == [{"x": 1, "y": [1, 2, 3]}] * 3
    assert sum(len(b) for a in data["small"][2] for b in a) == 1000
    assert compose_yaml(text).value[0][0].value == "base"


def test_brief_bounds_what_an_error_quotes():
    long = list(range(100_000))
    assert len(brief(long)) < 100 and brief(long).startswith("[0, 1, 2")
    assert len(brief("x" * 10_000)) < 100
    assert brief("can") == "'can'"


def test_scenario_alias_bomb_is_refused_with_file_and_line(tmp_path):
    from egrasp_drake.systems.scenario import ScenarioError, load_scenario

    text = (SIM / "tabletop.yaml").read_text()
    assert "arm:\n" in text
    p = tmp_path / "bomb.yaml"
    # translation: 10^7 floats (Drake's typed loader would expand them all)
    p.write_text(
        text.replace("arm:\n", f"arm:\n  base_pose:\n    translation: {alias_bomb(7)}\n", 1)
    )
    assert p.stat().st_size < 4000
    with pytest.raises(ScenarioError, match="an alias bomb") as e:
        load_scenario(p)
    assert str(e.value).startswith(f"{p}: line ")


def test_scenario_with_a_shared_block_still_loads(tmp_path):
    from egrasp_drake.systems.scenario import load_scenario

    text = (SIM / "tabletop.yaml").read_text()
    assert "bearing_deg: [-25, 25]" in text and "yaw_deg: [-180, 180]" in text
    p = tmp_path / "shared.yaml"
    p.write_text(
        text.replace("bearing_deg: [-25, 25]", "bearing_deg: &b [-25, 25]", 1).replace(
            "yaw_deg: [-180, 180]", "yaw_deg: *b", 1
        )
    )
    s = load_scenario(p)
    assert s.objects[0].placement.yaw_deg == [-25.0, 25.0]


def _grid_text(name_value: str) -> str:
    return (
        f"name: {name_value}\nscenario: {SIM / 'tabletop.yaml'}\ntrials: 1\nobjects: [can]\n"
        "distances: [{name: d1, min: 0.6, max: 0.8}]\nnoise_mm: [5]\n"
    )


def test_grid_alias_bomb_is_refused(tmp_path):
    p = tmp_path / "bomb.yaml"
    p.write_text(_grid_text(alias_bomb(6)))  # quoted whole by the old "expected str" message
    with pytest.raises(GridError, match="an alias bomb") as e:
        load_grid(p)
    assert str(p) in str(e.value) and len(str(e.value)) < 500


def test_grid_error_quotes_a_long_value_briefly(tmp_path):
    p = tmp_path / "long.yaml"
    p.write_text(_grid_text("[" + ", ".join(["can"] * 20_000) + "]"))  # no alias: a long value
    with pytest.raises(GridError, match="key 'name': expected str, got list") as e:
        load_grid(p)
    assert len(str(e.value)) < 500
    assert load_grid(GRID_DIR / "quick.yaml").name == "quick"

"""The one YAML loader (egrasp_drake.yaml_io): alias bombs and recursive
aliases are refused before anything walks them, in scenarios and in grids;
quoted values in errors are short; ordinary aliases still load; typed
documents (a dataclass as the schema) are checked and built naming the key,
the line and the value."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from egrasp_drake.apps.bench.grid import GRID_DIR, GridError, load_grid
from egrasp_drake.yaml_io import (
    MAX_ALIAS_NODES,
    SchemaError,
    YamlError,
    brief,
    check_schema,
    compose_yaml,
    load_typed,
    load_yaml,
)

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


# -- typed documents: a dataclass as the schema (grids build with it, scenarios check with it)


@dataclass(frozen=True)
class _Bin:
    name: str
    min: float
    max: float


@dataclass
class _Doc:
    name: str
    bins: list[_Bin]
    count: int = 1
    ratio: float = 0.5
    flag: bool = False
    tags: dict[str, int] = field(default_factory=dict)
    note: str | None = None


def test_load_typed_builds_nested_dataclasses_with_the_defaults():
    doc = load_typed(
        "name: t\nbins:\n  - {name: a, min: 1, max: 2.5}\ncount: 3\nflag: yes\ntags: {x: 1}\n", _Doc
    )
    assert doc == _Doc("t", [_Bin("a", 1.0, 2.5)], count=3, flag=True, tags={"x": 1})
    assert isinstance(doc.bins[0].min, float) and doc.ratio == 0.5 and doc.note is None
    assert load_typed("name: t\nbins: []\nratio: 1e-3\nnote: ~\n", _Doc).ratio == 1e-3


@pytest.mark.parametrize(
    "text, path, line, message",
    [
        (
            "name: t\nbins: []\ncount: three\n",
            "count",
            3,
            "expected int (a whole number), got 'three'",
        ),
        (
            "name: t\nbins: []\ncount: '3'\n",
            "count",
            3,
            "expected int (a whole number), got the string '3'",
        ),
        (
            "name: t\nbins: []\nratio: [1, 2]\n",
            "ratio",
            3,
            "expected a number, got list of 2 items",
        ),
        ("name: t\nbins:\n  - {name: a, min: 1}\n", "bins[0].max", 3, "missing (required)"),
        ("bins: []\n", "name", 1, "missing (required)"),
        (
            "name: t\nbins: []\ncolour: red\n",
            "colour",
            3,
            "unknown key 'colour'; expected one of [",
        ),
        (
            "name: t\nbins: {a: 1}\n",
            "bins",
            2,
            "expected a list of a _Bin mapping, got mapping of 1 keys",
        ),
        (
            "name: t\nbins: []\nflag: maybe\n",
            "flag",
            3,
            "expected bool (true or false), got 'maybe'",
        ),
    ],
)
def test_a_document_that_does_not_fit_names_the_key_the_line_and_the_value(
    text, path, line, message
):
    with pytest.raises(SchemaError) as e:
        load_typed(text, _Doc)
    assert (e.value.path, e.value.node.start_mark.line + 1) == (path, line)
    assert message in str(e.value)
    assert e.value.located("f.yaml").startswith(f"f.yaml:{line}: key '{path}': ")
    # the check alone (what scenarios use before Drake's loader) finds the same problem
    with pytest.raises(SchemaError, match=re.escape(message)):
        check_schema(compose_yaml(text), _Doc)


def test_an_empty_or_non_mapping_document_is_refused():
    with pytest.raises(SchemaError, match="empty; expected a _Doc mapping with keys"):
        load_typed("", _Doc)
    with pytest.raises(
        SchemaError, match="expected a _Doc mapping with keys .* got list of 2 items"
    ):
        load_typed("[1, 2]", _Doc)


def test_grid_errors_give_the_line_of_the_bad_key(tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text(_grid_text("t").replace("trials: 1", "trials: 0"))
    with pytest.raises(GridError, match=re.escape(f"{p}:3: key 'trials': must be >= 1, got 0")):
        load_grid(p)
    p.write_text(_grid_text("t").replace("noise_mm: [5]", "noise_mm: ['5']"))
    with pytest.raises(GridError, match=re.escape(f"{p}:6: key 'noise_mm[0]': expected a number")):
        load_grid(p)

"""Scenario numbers are bounded (a 1e-9 s step or a huge image would run for
hours; NaN would go wrong silently) and an LCM bus is never LCM's default
multicast by accident: each refusal names the file, the key and the value."""

from __future__ import annotations

import pytest

from egrasp_drake.systems.scenario import ScenarioError, load_scenario
from tests.systems.conftest import SIM

TABLETOP = (SIM / "tabletop.yaml").read_text()
HARDWARE = (SIM / "hardware_elfin5.yaml").read_text()


@pytest.mark.parametrize(
    "old,new,key,value",
    [
        ("time_step: 0.005", "time_step: 1e-9", "plant_config.time_step", "1e-09"),
        ("time_step: 0.005", "time_step: 0.5", "plant_config.time_step", "0.5"),
        ("width: 848", "width: 100000", "cameras[0].config.width", "100000"),
        ("height: 480", "height: 65536", "cameras[0].config.height", "65536"),
        ("fps: 30", "fps: 1e9", "cameras[0].config.fps", "1000000000.0"),
        ("min_distance: 0.8", "min_distance: nan", "objects[0].placement.min_distance", "nan"),
        (
            "max_distance: 1.0",
            "max_distance: 1e12",
            "objects[0].placement.max_distance",
            "1000000000000.0",
        ),
        (
            "bearing_deg: [-25, 25]",
            "bearing_deg: [-25, nan]",
            "objects[0].placement.bearing_deg[1]",
            "nan",
        ),
        (
            "support: table\n",
            "support: table\n      clearance: 50\n",
            "objects[0].placement.clearance",
            "50",
        ),
    ],
)
def test_absurd_or_nan_numbers_are_refused(tmp_path, old, new, key, value):
    assert old in TABLETOP, old
    p = tmp_path / "scene.yaml"
    p.write_text(TABLETOP.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert (
        msg.startswith(f"{p}:") and f"key '{key}': must be within" in msg and f"got {value}" in msg
    ), msg


def refused(tmp_path, text: str, old: str, new: str, match: str) -> None:
    """``text`` with ``old`` replaced by ``new`` is refused with a message matching ``match``."""
    assert old in text, old
    p = tmp_path / "scene.yaml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=match):
        load_scenario(p)


def test_absurd_base_pose_is_refused(tmp_path):
    refused(
        tmp_path,
        TABLETOP,
        "base_pose: {translation: [0, 0, 0]}",
        "base_pose: {translation: [1e308, 0, 0]}",
        r"key 'arm.base_pose': must be finite with a translation within 100 m",
    )


def test_hardware_periods_are_bounded(tmp_path):
    refused(
        tmp_path,
        HARDWARE,
        "  lcm_bus: default\n",
        "  lcm_bus: default\n  command_period: 1e-9\n",
        r"key 'hardware.command_period': must be within \[0.0001, 1\] s, got 1e-09",
    )


@pytest.mark.parametrize("url", ['""', '"tcpq://10.0.0.1:7700"'])
def test_an_empty_or_unknown_lcm_url_is_refused(tmp_path, url):
    refused(
        tmp_path,
        HARDWARE,
        '{lcm_url: "memq://"}',
        f"{{lcm_url: {url}}}",
        r"key 'lcm_buses.default.lcm_url': expected memq:// \(in-process\) or udpm://ADDRESS:PORT",
    )


def test_the_shipped_scenarios_are_within_the_bounds():
    for p in sorted(SIM.glob("*.yaml")):
        s = load_scenario(p)
        assert 1e-3 <= s.plant_config.time_step <= 0.02, p

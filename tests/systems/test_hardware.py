"""The hardware station over in-process LCM against the simulated driver,
and the camera sources."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from egrasp_drake.systems.camera_sources import (
    CameraSourceError,
    RealSenseCameraSource,
    ReplayCameraSource,
    load_rgbd_frame,
)
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.sim_driver import make_sim_driver
from egrasp_drake.systems.station import SIM_ONLY_PORTS, make_station, station_port_sizes
from tests.systems.conftest import REAL_RGBD, SIM, needs_real_rgbd, write_fake_frames


@pytest.fixture()
def hw_scenario(tmp_path):
    """hardware_elfin5.yaml with its replay camera on small synthetic frames
    (so this runs without ../shared/data)."""
    write_fake_frames(tmp_path)
    text = (SIM / "hardware_elfin5.yaml").read_text()
    text = text.replace('["../../shared/data/real_rgbd/uois_realsense_0*.npz"]', '["frame_*.npz"]')
    path = tmp_path / "hardware.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_hardware_yaml_uses_memq_and_replay():
    s = load_scenario(SIM / "hardware_elfin5.yaml")
    assert s.lcm_buses[s.hardware.lcm_bus].lcm_url == "memq://"
    assert s.hardware.cameras["camera"].kind == "replay"


def test_hardware_and_simulated_stations_have_the_same_controller_ports(hw_scenario):
    sim = station_port_sizes(make_station(hw_scenario))
    hw = station_port_sizes(make_station(hw_scenario, hardware=True))
    sim_common = {k: v for k, v in sim.items() if k.split(".")[-1] not in SIM_ONLY_PORTS}
    assert hw == sim_common
    assert {
        "arm.position": ("in", 6),
        "gripper.position": ("in", 1),
        "arm.position_measured": ("out", 6),
        "arm.state_estimated": ("out", 12),
        "gripper.state_measured": ("out", 2),
    }.items() <= hw.items()


def test_hardware_station_drives_the_simulated_driver_over_memq_lcm(hw_scenario):
    s = hw_scenario
    lcm = DrakeLcm("memq://")
    builder = DiagramBuilder()
    driver = builder.AddNamedSystem("driver", make_sim_driver(s, lcm=lcm))
    hw = builder.AddNamedSystem("hardware", make_station(s, hardware=True, lcm=lcm))
    q_cmd = s.arm.q0() + np.array([0.2, -0.1, 0.15, 0.2, -0.2, 0.3])
    q_src = builder.AddSystem(ConstantVectorSource(q_cmd))
    g_src = builder.AddSystem(ConstantVectorSource([0.03]))
    builder.Connect(q_src.get_output_port(), hw.GetInputPort("arm.position"))
    builder.Connect(g_src.get_output_port(), hw.GetInputPort("gripper.position"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    hc, dc = hw.GetMyContextFromRoot(ctx), driver.GetMyContextFromRoot(ctx)

    sim.AdvanceTo(0.02)
    receiver = driver.GetSubsystemByName("arm.command_receiver")
    rc = receiver.GetMyContextFromRoot(ctx)
    assert np.allclose(receiver.GetOutputPort("position").Eval(rc), q_cmd)  # the command arrived
    wsg = driver.GetSubsystemByName("gripper.command_receiver")
    assert wsg.GetOutputPort("position").Eval(wsg.GetMyContextFromRoot(ctx))[0] == pytest.approx(
        0.03
    )
    assert (
        wsg.GetOutputPort("force_limit").Eval(wsg.GetMyContextFromRoot(ctx))[0] == s.gripper.force()
    )

    sim.AdvanceTo(1.5)
    q_sim = driver.GetOutputPort("arm.position_measured").Eval(dc)
    q_hw = hw.GetOutputPort("arm.position_measured").Eval(hc)
    assert np.abs(q_sim - q_cmd).max() < 1e-3  # the robot moved there
    assert np.allclose(q_hw, q_sim, atol=1e-5)  # and reported it
    x_hw = hw.GetOutputPort("arm.state_estimated").Eval(hc)
    assert np.allclose(x_hw, driver.GetOutputPort("arm.state_estimated").Eval(dc), atol=1e-4)
    g_hw = hw.GetOutputPort("gripper.state_measured").Eval(hc)
    assert g_hw[0] == pytest.approx(0.03, abs=1e-3)
    assert np.allclose(g_hw, driver.GetOutputPort("gripper.state_measured").Eval(dc), atol=1e-4)
    # the wrist camera's pose from the reported joints matches the simulated camera
    X_hw = hw.GetOutputPort("camera.X_WC").Eval(hc)
    X_sim = driver.GetOutputPort("camera.X_WC").Eval(dc)
    assert np.allclose(X_hw.GetAsMatrix4(), X_sim.GetAsMatrix4(), atol=1e-4)
    depth = hw.GetOutputPort("camera.depth_image").Eval(hc)
    assert (depth.width(), depth.height()) == (64, 48)


def test_replay_source_frames_advance_with_time_and_loop(tmp_path):
    paths = write_fake_frames(tmp_path, n=3)
    src = ReplayCameraSource(tmp_path, fps=10.0)
    assert src.num_frames == 3 and src.paths == paths
    ctx = src.CreateDefaultContext()
    for t, i in [(0.0, 0), (0.15, 1), (0.25, 2), (0.31, 0)]:
        ctx.SetTime(t)
        d = src.GetOutputPort("depth_image").Eval(ctx).data[:, :, 0]
        rgb = src.GetOutputPort("rgb_image").Eval(ctx).data
        assert d[5, 5] == pytest.approx(0.5 + 0.1 * i) and d[0, 0] == 0.0
        assert rgb[5, 5, 0] == 10 * i and rgb[5, 5, 3] == 255
    held = ReplayCameraSource(paths, fps=10.0, loop=False)
    c = held.CreateDefaultContext()
    c.SetTime(5.0)
    assert held.GetOutputPort("depth_image").Eval(c).data[5, 5, 0] == pytest.approx(0.7)


def test_replay_source_errors_name_the_file(tmp_path):
    with pytest.raises(CameraSourceError, match="no .npz frames match"):
        ReplayCameraSource(str(tmp_path / "*.npz"))
    bad = tmp_path / "bad.npz"
    np.savez(bad, depth=np.zeros((4, 4), np.float32), K=np.eye(3))
    with pytest.raises(CameraSourceError, match=r"bad\.npz: no 'rgb' array"):
        load_rgbd_frame(bad)
    mm = tmp_path / "mm.npz"
    np.savez(mm, depth=np.zeros((4, 4), np.uint16), rgb=np.zeros((4, 4, 3), np.uint8), K=np.eye(3))
    with pytest.raises(CameraSourceError, match=r"mm\.npz: 'depth': .*depth_scale"):
        load_rgbd_frame(mm)


@needs_real_rgbd
def test_replay_source_plays_the_real_realsense_frames():
    files = sorted(REAL_RGBD.glob("*.npz"))
    src = ReplayCameraSource(files, fps=30.0)
    K = src.intrinsics
    assert (K.width, K.height) == (640, 480)
    assert (K.fx, K.fy, K.cx, K.cy) == pytest.approx((612.937, 613.173, 322.549, 248.158))
    ctx = src.CreateDefaultContext()
    for i, f in enumerate(files):
        ctx.SetTime(i / 30.0 + 1e-4)
        depth = src.GetOutputPort("depth_image").Eval(ctx).data[:, :, 0]
        rgb = src.GetOutputPort("rgb_image").Eval(ctx).data
        with np.load(f) as data:
            assert np.array_equal(depth, data["depth"])
            assert np.array_equal(rgb[:, :, :3], data["rgb"])
        valid = depth > 0
        assert 0.8 < valid.mean() < 0.99  # real sensor holes (README: 8-10 %)
        assert 0.3 < np.median(depth[valid]) < 2.0


@needs_real_rgbd
def test_hardware_yaml_replays_the_shared_frames():
    station = make_station(SIM / "hardware_elfin5.yaml", hardware=True)
    source = station.GetSubsystemByName("camera.source")
    assert source.num_frames == len(sorted(REAL_RGBD.glob("*.npz")))


def test_realsense_source_explains_what_is_missing():
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(CameraSourceError, match="needs the pyrealsense2 package"):
            RealSenseCameraSource()
    else:  # installed: without a device it must say so
        try:
            RealSenseCameraSource()
        except CameraSourceError as e:
            assert "no RealSense device" in str(e) or "cannot start" in str(e)


def test_missing_camera_source_is_a_clear_error(hw_scenario):
    hw_scenario.hardware.cameras.clear()
    with pytest.raises(
        CameraSourceError, match=r"camera 'camera' has no source: add hardware\.cameras\.camera"
    ):
        make_station(hw_scenario, hardware=True)


def test_the_floating_hand_has_no_hardware_station(hw_scenario):
    import dataclasses

    arm = dataclasses.replace(hw_scenario.arm, model="floating_hand", initial_positions=None)
    with pytest.raises(ValueError, match=r"arm\.model 'floating_hand' is a simulated model"):
        make_station(dataclasses.replace(hw_scenario, arm=arm), hardware=True)


def test_the_hardware_station_does_not_import_the_simulated_one():
    # station.py builds the hardware station on request (make_station(hardware=True)); the
    # simulated driver, which needs both, lives in sim_driver.py: no station <-> hardware cycle
    import subprocess
    import sys

    code = (
        "import sys, egrasp_drake.systems.hardware\n"
        "print('egrasp_drake.systems.station' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr

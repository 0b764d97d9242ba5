"""Camera source systems for the hardware station.

Each source is a LeafSystem with the output ports ``rgb_image``
(``ImageRgba8U``), ``depth_image`` (``ImageDepth32F``, metres, 0 where the
sensor gave no return) and ``X_WC`` (``RigidTransform`` of the optical frame,
fixed at construction), and an ``intrinsics`` attribute (layer 1's
:class:`CameraIntrinsics`) for the perception code:

* :class:`ReplayCameraSource` plays recorded RGB-D frames from ``.npz`` files
  holding ``depth`` (float32 (H, W) metres, or an integer image with a
  ``depth_scale`` entry), ``rgb`` (uint8 (H, W, 3)) and ``K`` (3x3), colour
  registered to depth (the layout of ``../shared/data/real_rgbd/``); frame
  ``floor(t * fps)``, looping or holding the last.
* :class:`RealSenseCameraSource` streams from a RealSense through the
  optional ``pyrealsense2`` package (colour aligned to depth), polled at
  ``fps`` by a periodic update.
* :class:`InputCameraSource` passes on images that arrive on its input ports
  (the hardware station exports them as ``{camera}.source.rgb_image`` and
  ``{camera}.source.depth_image``): a test wires a simulated camera to it.
"""

from __future__ import annotations

import glob
import math
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from egrasp_drake.estimation.camera import CameraIntrinsics, depth_to_metres
from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.estimation.rgbd import FrameError, load_rgbd

__all__ = [
    "CameraSourceError",
    "InputCameraSource",
    "RealSenseCameraSource",
    "ReplayCameraSource",
    "load_rgbd_frame",
    "make_camera_source",
]


class CameraSourceError(EgraspError):
    """A camera source cannot start: missing files or package, no device."""


def _rgba(rgb: np.ndarray) -> ImageRgba8U:
    h, w = rgb.shape[:2]
    image = ImageRgba8U(w, h)
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    return image


def _depth(depth: np.ndarray) -> ImageDepth32F:
    h, w = depth.shape[:2]
    image = ImageDepth32F(w, h)
    image.mutable_data[:, :, 0] = depth
    return image


def load_rgbd_frame(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb uint8 (H, W, 3), depth float32 (H, W) metres, K (3, 3))`` from
    one ``.npz`` frame (read and checked by layer 1's
    :func:`~egrasp_drake.estimation.rgbd.load_rgbd`), with a
    :class:`CameraSourceError` naming the file and the problem."""
    try:
        frame = load_rgbd(path)
    except FrameError as e:
        raise CameraSourceError(str(e)) from None
    return frame.rgb, frame.depth, np.array(frame.K, dtype=float)


class ReplayCameraSource(LeafSystem):
    """Plays recorded RGB-D frames (see the module docstring).

    ``files``: ``.npz`` paths, glob patterns or a folder (all ``*.npz`` in
    it, sorted); ``fps`` frames per second of simulated time; ``loop`` to
    start again after the last frame (else hold it); ``X_WC`` the pose given
    on the ``X_WC`` port.  All frames must share the image size and ``K``."""

    def __init__(
        self, files, fps: float = 30.0, loop: bool = True, X_WC: RigidTransform | None = None
    ):
        super().__init__()
        if isinstance(files, (str, Path)):
            files = [files]
        paths: list[Path] = []
        for f in files:
            p = Path(f)
            if p.is_dir():
                paths += sorted(p.glob("*.npz"))
            elif any(c in str(f) for c in "*?["):
                paths += sorted(Path(m) for m in glob.glob(str(f)))
            else:
                paths.append(p)
        if not paths:
            raise CameraSourceError(f"replay camera: no .npz frames match {list(map(str, files))}")
        for p in paths:
            if not p.is_file():
                raise CameraSourceError(f"replay camera: {p}: no such file")
        if not fps > 0:
            raise CameraSourceError(f"replay camera: fps must be > 0, got {fps}")
        self._fps, self._loop = float(fps), bool(loop)
        self.paths = paths
        self._rgb, self._depth = [], []
        K0 = None
        for p in paths:
            rgb, depth, K = load_rgbd_frame(p)
            if K0 is None:
                K0, shape0 = K, depth.shape
                self.intrinsics = CameraIntrinsics.from_K(K, depth.shape[1], depth.shape[0])
            elif depth.shape != shape0 or not np.allclose(K, K0):
                raise CameraSourceError(
                    f"{p}: size {depth.shape} / K differ from {paths[0]}'s; "
                    f"a replay source plays one camera"
                )
            self._rgb.append(_rgba(rgb))
            self._depth.append(_depth(depth))
        self._X_WC = RigidTransform() if X_WC is None else X_WC
        self.DeclareAbstractOutputPort("rgb_image", lambda: Value(ImageRgba8U()), self._calc_rgb)
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: Value(ImageDepth32F()), self._calc_depth
        )
        self.DeclareAbstractOutputPort("X_WC", lambda: Value(RigidTransform()), self._calc_pose)

    @property
    def num_frames(self) -> int:
        return len(self._rgb)

    def frame_index(self, t: float) -> int:
        i = int(math.floor(t * self._fps + 1e-9))
        return i % self.num_frames if self._loop else min(i, self.num_frames - 1)

    def _calc_rgb(self, context, output):
        output.set_value(self._rgb[self.frame_index(context.get_time())])

    def _calc_depth(self, context, output):
        output.set_value(self._depth[self.frame_index(context.get_time())])

    def _calc_pose(self, context, output):
        output.set_value(self._X_WC)


class RealSenseCameraSource(LeafSystem):
    """Streams aligned RGB-D from a RealSense (D4xx) through ``pyrealsense2``.

    ``serial`` picks the device (empty: the first found); ``width``,
    ``height``, ``fps`` the depth stream.  Raises :class:`CameraSourceError`
    when pyrealsense2 is not installed, when no device (or not the one with
    ``serial``) is connected, or when the stream cannot start.  Frames are
    polled at ``fps`` (simulated time) by a periodic update into the state;
    the outputs give the latest."""

    def __init__(
        self,
        serial: str = "",
        width: int = 848,
        height: int = 480,
        fps: float = 30.0,
        X_WC: RigidTransform | None = None,
        timeout_ms: int = 2000,
    ):
        super().__init__()
        try:
            import pyrealsense2 as rs
        except ImportError:
            raise CameraSourceError(
                "RealSenseCameraSource needs the pyrealsense2 package, which is not installed "
                "(pip install pyrealsense2; or use kind: replay with recorded frames)"
            ) from None
        self._rs = rs
        devices = list(rs.context().query_devices())
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if not devices:
            raise CameraSourceError("RealSenseCameraSource: no RealSense device is connected")
        if serial and serial not in serials:
            raise CameraSourceError(
                f"RealSenseCameraSource: no device with serial {serial!r}; connected: {serials}"
            )
        cfg = rs.config()
        if serial:
            cfg.enable_device(serial)
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, int(fps))
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, int(fps))
        self._pipeline = rs.pipeline()
        try:
            profile = self._pipeline.start(cfg)
        except RuntimeError as e:
            raise CameraSourceError(
                f"RealSenseCameraSource: cannot start {width}x{height}@{fps}: {e}"
            ) from None
        self._scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self._align = rs.align(rs.stream.depth)
        self._timeout = int(timeout_ms)
        intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        self.intrinsics = CameraIntrinsics(
            intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy
        )
        self._X_WC = RigidTransform() if X_WC is None else X_WC
        self._rgb_idx = self.DeclareAbstractState(Value(ImageRgba8U(width, height)))
        self._depth_idx = self.DeclareAbstractState(Value(ImageDepth32F(width, height)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / fps, 0.0, self._poll)
        self.DeclareAbstractOutputPort(
            "rgb_image",
            lambda: Value(ImageRgba8U()),
            lambda c, o: o.set_value(c.get_abstract_state(self._rgb_idx).get_value()),
        )
        self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: Value(ImageDepth32F()),
            lambda c, o: o.set_value(c.get_abstract_state(self._depth_idx).get_value()),
        )
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: Value(RigidTransform()), lambda c, o: o.set_value(self._X_WC)
        )

    def _poll(self, context, state):
        frames = self._align.process(self._pipeline.wait_for_frames(self._timeout))
        depth = np.asanyarray(frames.get_depth_frame().get_data())
        rgb = np.asanyarray(frames.get_color_frame().get_data())
        state.get_mutable_abstract_state(self._rgb_idx).set_value(_rgba(rgb))
        state.get_mutable_abstract_state(self._depth_idx).set_value(
            _depth(depth_to_metres(depth, self._scale).astype(np.float32))
        )

    def __del__(self):
        try:
            self._pipeline.stop()
        except Exception:
            pass


class InputCameraSource(LeafSystem):
    """Images from its input ports ``rgb_image`` (ImageRgba8U) and
    ``depth_image`` (ImageDepth32F, metres) passed on unchanged, with
    ``intrinsics`` given (the camera that makes them) and ``X_WC`` fixed
    (unused for a wrist camera, whose pose the hardware station computes).
    For a hardware station fed by a simulated camera (a test: the simulated
    station stands in for the robot), as a real camera's driver would feed it."""

    def __init__(self, intrinsics: CameraIntrinsics, X_WC: RigidTransform | None = None):
        super().__init__()
        self.intrinsics = intrinsics
        self._X_WC = RigidTransform() if X_WC is None else X_WC
        w, h = intrinsics.width, intrinsics.height
        rgb = self.DeclareAbstractInputPort("rgb_image", Value(ImageRgba8U(w, h)))
        depth = self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F(w, h)))
        self.DeclareAbstractOutputPort(
            "rgb_image",
            lambda: Value(ImageRgba8U(w, h)),
            lambda c, o: o.set_value(rgb.Eval(c)),
            {rgb.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: Value(ImageDepth32F(w, h)),
            lambda c, o: o.set_value(depth.Eval(c)),
            {depth.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: Value(RigidTransform()), lambda c, o: o.set_value(self._X_WC)
        )


def make_camera_source(
    config, base_dir: str | Path | None = None, X_WC: RigidTransform | None = None
):
    """A camera source from a scenario's ``CameraSourceConfig`` (replay file
    patterns relative to ``base_dir``, the scenario's folder)."""
    if config.kind == "replay":
        base = Path(base_dir) if base_dir is not None else Path.cwd()
        files = [f if Path(f).is_absolute() else str(base / f) for f in config.files]
        return ReplayCameraSource(files, fps=config.fps, loop=config.loop, X_WC=X_WC)
    if config.kind == "realsense":
        return RealSenseCameraSource(serial=config.serial, fps=config.fps, X_WC=X_WC)
    raise CameraSourceError(
        f"unknown camera source kind {config.kind!r}; expected 'replay' or 'realsense'"
    )

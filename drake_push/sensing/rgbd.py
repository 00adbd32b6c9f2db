"""The Intel RealSense D435i RGB-D camera, rendered by RenderEngineVtk at 10 Hz.

Colour, depth and label images share one pinhole model, the depth imager's, as the RealSense
SDK gives when colour is aligned to depth (`rs2::align` to the depth stream); the real colour
imager is narrower (69° x 42°), so a real aligned colour image has blank margins that the
simulation renders instead. Modes: the 16:9 resolutions both streams offer. Intrinsics come
from the published depth field of view, 87° x 58°: f_x = (W/2) / tan(87°/2),
f_y = (H/2) / tan(58°/2) (223.4 and 216.5 px at 424 x 240; the 3 % difference is within the
datasheet's ±3° tolerance).

Default mode 424 x 240, the smallest mode both streams offer: on the CPU-only (Mesa llvmpipe)
EGL renderer that headless machines have, RenderEngineVtk's colour pass costs ~50 ns per pixel
even for an empty scene (~5 ms at 424 x 240, ~4x that at 848 x 480), and at 424 x 240 a pushed
object still covers >20000 pixels, one pixel being ~4.5 mm at 1 m.

Depth noise: the stereo RMS error model σ(z) = z² · s / (f_x · b) with subpixel accuracy
s = 0.08 px and baseline b = 0.05 m (Intel's depth-quality note), Gaussian per pixel and frame;
7 mm at 1 m for 424 x 240. Minimum depth (Min-Z) ≈ 0.28 m at 848 x 480, scaling with the image
width (the disparity search range is fixed in pixels): 0.14 m at 424 x 240.
Depth image conventions are Drake's: metres along the optical axis, 0 closer than the minimum,
inf beyond the maximum or where nothing was rendered.

Frames: camera body B on the robot's `sensor_mount` (x = optical axis, y left, z up; see
`SensorMount`), optical frame C with Drake's convention (x right, y down, z forward).
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    FrameId,
    QueryObject,
    RenderCameraCore,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, ImageRgba8U

from drake_push.sensing.lidar import SENSOR_MOUNT_FRAME, SensorMount
from drake_push.sensing.rendering import (
    RENDERER_NAME,
    add_renderer,
    base_frame_pose,
    pixel_intrinsics,
)
from drake_push.sim.world import World

D435I_MODES = ((1280, 720), (848, 480), (640, 360), (424, 240))
"""16:9 resolutions that the D435i's depth and colour streams both offer."""

X_BC = RigidTransform(RotationMatrix(np.array([[0.0, 0.0, 1.0],
                                               [-1.0, 0.0, 0.0],
                                               [0.0, -1.0, 0.0]])), np.zeros(3))
"""Optical frame C (x right, y down, z forward) in the camera body frame B (x forward, z up)."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _finite(name: str, value) -> None:
    _check(isinstance(value, (int, float)) and not isinstance(value, bool)
           and math.isfinite(value), f"{name} must be a finite number, got {value!r}")


def _default_camera_mount() -> SensorMount:
    return SensorMount(xyz=[0.0, 0.0, 0.0], rpy_deg=[0.0, 60.0, 0.0])


@dataclass
class RgbdCameraConfig:
    """The simulated D435i.

    Default mount: at the `sensor_mount` origin, (0.20, 0, 0.60) in R, optical axis pitched 60°
    down, so the 58° vertical field spans 31°–89° below the horizon and the ROI's floor-to-top
    extent in front of the bumper is in view.
    """

    period: float = 0.1
    """Frame period (s): 10 Hz."""
    offset: float = 0.0
    """Time of the first frame (s)."""
    width: int = 424
    height: int = 240
    hfov_deg: float = 87.0
    vfov_deg: float = 58.0
    mount: SensorMount = field(default_factory=_default_camera_mount)
    min_depth: Optional[float] = None
    """Min-Z (m); None gives 0.28 · width / 848."""
    max_depth: float = 10.0
    """Farthest depth reported (m)."""
    depth_noise_scale: float = 1.0
    """Multiplier of the stereo noise model; 0 gives noise-free depth."""
    subpixel_rms: float = 0.08
    """Stereo matching subpixel RMS error (px)."""
    baseline: float = 0.05
    """Stereo baseline (m)."""
    render_label: bool = True
    """Also render the label image (ground-truth segmentation; costs one more render)."""
    seed: int = 0
    """Seed of the depth noise: frame k draws from numpy's default_rng((seed, k))."""

    def validate(self) -> "RgbdCameraConfig":
        for name in ("period", "offset", "hfov_deg", "vfov_deg", "max_depth",
                     "depth_noise_scale", "subpixel_rms", "baseline"):
            _finite(f"rgbd.{name}", getattr(self, name))
        _check(self.period > 0, f"rgbd.period must be > 0 s, got {self.period}")
        _check(self.offset >= 0, f"rgbd.offset must be >= 0 s, got {self.offset}")
        _check((self.width, self.height) in D435I_MODES,
               f"rgbd.width x rgbd.height must be a D435i 16:9 mode {D435I_MODES}, got "
               f"{self.width} x {self.height}")
        for name in ("hfov_deg", "vfov_deg"):
            value = getattr(self, name)
            _check(10 < value < 150, f"rgbd.{name} must be in (10, 150) deg, got {value}")
        self.mount.validate("rgbd.mount")
        if self.min_depth is not None:
            _finite("rgbd.min_depth", self.min_depth)
            _check(0 < self.min_depth < self.max_depth,
                   f"rgbd.min_depth must be > 0 and < rgbd.max_depth, got {self.min_depth}")
        _check(self.max_depth > 0, f"rgbd.max_depth must be > 0 m, got {self.max_depth}")
        for name in ("depth_noise_scale", "subpixel_rms", "baseline"):
            value = getattr(self, name)
            _check(value >= 0 if name == "depth_noise_scale" else value > 0,
                   f"rgbd.{name} must be {'>= 0' if name == 'depth_noise_scale' else '> 0'}, "
                   f"got {value}")
        _check(isinstance(self.render_label, bool),
               f"rgbd.render_label must be true or false, got {self.render_label!r}")
        _check(isinstance(self.seed, int) and self.seed >= 0,
               f"rgbd.seed must be a non-negative integer, got {self.seed!r}")
        return self

    @property
    def effective_min_depth(self) -> float:
        """Min-Z (m): `min_depth`, or 0.28 m scaled by width / 848."""
        return self.min_depth if self.min_depth is not None else 0.28 * self.width / 848.0

    def camera_info(self) -> CameraInfo:
        fx = 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)
        fy = 0.5 * self.height / math.tan(math.radians(self.vfov_deg) / 2)
        return CameraInfo(self.width, self.height, fx, fy,
                          self.width / 2.0 - 0.5, self.height / 2.0 - 0.5)


def depth_noise_sigma(depth: np.ndarray, focal_px: float, subpixel_rms: float = 0.08,
                      baseline: float = 0.05) -> np.ndarray:
    """RMS depth error (m) of a stereo camera at `depth` (m): z² · s / (f · b)."""
    depth = np.asarray(depth, dtype=float)
    return depth * depth * (subpixel_rms / (focal_px * baseline))


def noisy_depth(depth: np.ndarray, focal_px: float, rng: np.random.Generator | None,
                scale: float = 1.0, subpixel_rms: float = 0.08, baseline: float = 0.05,
                min_depth: float = 0.0, max_depth: float = np.inf) -> np.ndarray:
    """(H, W) float32 depth (m) with the stereo noise added to the valid pixels, 0 where the
    noisy depth is below `min_depth` and inf beyond `max_depth` or where there was no depth."""
    depth = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = (depth > 0) & (depth < np.inf)
    z = np.where(valid, depth, np.float32(0.0))
    if scale > 0 and rng is not None:
        k = np.float32(scale * subpixel_rms / (focal_px * baseline))
        z += (k * z * z) * rng.standard_normal(z.shape, dtype=np.float32)
    out = np.where(valid, z, np.float32(np.inf))
    out[valid & (z < min_depth)] = 0.0
    out[z > max_depth] = np.inf
    return out


class RgbdCamera(LeafSystem):
    """The D435i, one frame every `config.period` seconds.

    Input ports:
      query_object: the SceneGraph's QueryObject.
    Output ports (state, updated at the frame rate):
      color_image: ImageRgba8U.
      depth_image: ImageDepth32F, depth along the optical axis (m), with noise and Min-Z.
      label_image: ImageLabel16I, RenderLabel per pixel (body index; only if render_label).

    Attributes: `K` (3 x 3, pixel-index convention, see `pixel_intrinsics`), `X_RC` (optical
    frame in the base frame R), `camera_info`.
    """

    def __init__(self, parent_frame_id: FrameId, X_RM: RigidTransform,
                 config: RgbdCameraConfig = RgbdCameraConfig(),
                 renderer_name: str = RENDERER_NAME):
        super().__init__()
        config.validate()
        self._config = config
        self._parent_frame_id = parent_frame_id
        self.camera_info = config.camera_info()
        self.K = pixel_intrinsics(self.camera_info)
        self._X_PC = config.mount.pose().multiply(X_BC)
        self.X_RC = X_RM.multiply(self._X_PC)
        core = RenderCameraCore(renderer_name, self.camera_info,
                                ClippingRange(0.01, config.max_depth + 1.0), RigidTransform())
        self._color_camera = ColorRenderCamera(core, False)
        self._depth_camera = DepthRenderCamera(core, DepthRange(0.02, config.max_depth))
        w, h = config.width, config.height

        self.query_object_input = self.DeclareAbstractInputPort(
            "query_object", Value(QueryObject()))
        self._color_state = self.DeclareAbstractState(Value(ImageRgba8U(w, h)))
        self._depth_state = self.DeclareAbstractState(Value(ImageDepth32F(w, h)))
        self._frame_state = self.DeclareDiscreteState(1)  # frames taken so far
        self.color_image_output = self.DeclareStateOutputPort("color_image", self._color_state)
        self.depth_image_output = self.DeclareStateOutputPort("depth_image", self._depth_state)
        self.label_image_output = None
        if config.render_label:
            self._label_state = self.DeclareAbstractState(Value(ImageLabel16I(w, h)))
            self.label_image_output = self.DeclareStateOutputPort("label_image",
                                                                  self._label_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, config.offset, self._capture)

    @property
    def config(self) -> RgbdCameraConfig:
        return self._config

    def render_images(self, query_object: QueryObject, rng: np.random.Generator | None = None):
        """(ImageRgba8U, ImageDepth32F, ImageLabel16I or None) of one frame; the depth noise is
        drawn from `rng` (noise-free if None)."""
        cfg = self._config
        frame, X_PC = self._parent_frame_id, self._X_PC
        color = query_object.RenderColorImage(self._color_camera, frame, X_PC)
        depth = query_object.RenderDepthImage(self._depth_camera, frame, X_PC)
        depth.mutable_data[..., 0] = noisy_depth(
            depth.data[..., 0], self.K[0, 0], rng,
            cfg.depth_noise_scale if rng is not None else 0.0, cfg.subpixel_rms, cfg.baseline,
            cfg.effective_min_depth, cfg.max_depth)
        label = (query_object.RenderLabelImage(self._color_camera, frame, X_PC)
                 if cfg.render_label else None)
        return color, depth, label

    def render(self, query_object: QueryObject, rng: np.random.Generator | None = None):
        """Like `render_images`, as arrays: colour (H, W, 4) uint8, depth (H, W) float32 (m),
        label (H, W) int16 or None."""
        color, depth, label = self.render_images(query_object, rng)
        return (np.array(color.data), np.array(depth.data)[..., 0],
                None if label is None else np.array(label.data)[..., 0])

    def frame_generator(self, frame: int) -> np.random.Generator:
        """The depth-noise generator of frame `frame`: default_rng((seed, frame))."""
        return np.random.default_rng((self._config.seed, frame))

    def _capture(self, context, state):
        frame = int(context.get_discrete_state(self._frame_state).GetAtIndex(0))
        state.get_mutable_discrete_state(self._frame_state).SetAtIndex(0, frame + 1)
        color, depth, label = self.render_images(self.query_object_input.Eval(context),
                                                 self.frame_generator(frame))
        state.get_mutable_abstract_state(self._color_state).set_value(color)
        state.get_mutable_abstract_state(self._depth_state).set_value(depth)
        if label is not None:
            state.get_mutable_abstract_state(self._label_state).set_value(label)


def add_rgbd_camera(builder: DiagramBuilder, world: World,
                    config: RgbdCameraConfig = RgbdCameraConfig(),
                    renderer_name: str = RENDERER_NAME, name: str = "rgbd_camera") -> RgbdCamera:
    """Adds the renderer (if missing) and an RgbdCamera on the robot's `sensor_mount`, wired to
    the world's SceneGraph."""
    add_renderer(world, renderer_name)
    plant = world.plant
    mount = plant.GetBodyByName(SENSOR_MOUNT_FRAME, world.base)
    camera = builder.AddNamedSystem(name, RgbdCamera(
        plant.GetBodyFrameIdOrThrow(mount.index()), base_frame_pose(world, SENSOR_MOUNT_FRAME),
        config, renderer_name))
    builder.Connect(world.scene_graph.get_query_output_port(), camera.query_object_input)
    return camera

"""The Ouster OS0-32 spinning LiDAR, emulated with depth renders or closed-form ray casts.

Drake has no ray casting (drake#15260), so by default (`backend: render`) each 10 Hz frame
renders one or more pinhole depth images from the LiDAR's origin and samples them along the
real beam directions through a lookup computed once: beam b falls at the continuous pixel
(u_b, v_b) of camera c(b), and its range is depth(u_b, v_b) / cos(angle between the beam and
c's optical axis). `backend: raycast` instead casts every beam in closed form against the
floor, the robot and the object at the frame's poses (`drake_push.sensing.raycast`): no
renderer, the exact range along the beam, for scenes of boxes, cylinders and convex meshes.

Only the beams that pass through `coverage` (the paper's ROI by default) are emulated, and the
cameras are fitted to exactly those beams: the beams are split by azimuth into as few sectors as
`max_sector_deg` allows (two for the default mount), one camera per sector. A frame therefore
holds the returns of the ROI's beams — including where they end beyond the ROI — not a 360° scan.

The beam geometry and the sampling of the renders (bilinear on smooth surfaces, the nearest
pixel's ray elsewhere) are plain functions in `drake_push.sensing.lidar_beams`.

Beam table: the 32 `beam_altitude_angles` of a real OS-0-32-U1 (uniform beams, +43.88° to
−45.40°) from the calibration file `tests/pcaps/OS-0-32-U1_v2.2.0_1024x10.json` shipped with
ouster-sdk. The per-beam azimuth offsets and the 27.67 mm beam-origin radius of that file are
ignored: all beams of a column share one azimuth and fire from the sensor origin.

Frames: LiDAR frame L = x forward (azimuth 0), y left, z up along the spin axis, posed on the
robot's `sensor_mount` frame by `mount`; the output cloud is in the base frame R (m).
Self-returns (the robot's own plate, bumper...) are dropped before noise is added, as a
self-filter on the real robot would; see `drake_push.sensing.rendering.robot_boxes`.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    FrameId,
    QueryObject,
    RenderCameraCore,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.perception import PointCloud
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.lidar_beams import (
    INTERPOLATIONS,
    beam_directions,
    beams_through_box,
    build_lookup,
    fill_point_cloud,
    fit_cameras,
    sample_beam_ranges,
)
from drake_push.sensing.raycast import SceneCaster
from drake_push.sensing.rendering import (
    RENDERER_NAME,
    RayBoxIntervals,
    add_renderer,
    base_frame_pose,
    robot_boxes,
)
from drake_push.sim.world import World
from drake_push.validation import check, check_finite

OS0_32_ELEVATIONS_DEG = (
    43.88, 40.9, 37.94, 34.98, 32.06, 29.16, 26.25, 23.37, 20.51, 17.66, 14.81, 11.99, 9.17,
    6.35, 3.55, 0.72, -2.09, -4.9, -7.72, -10.55, -13.38, -16.22, -19.06, -21.92, -24.79,
    -27.68, -30.58, -33.49, -36.43, -39.39, -42.38, -45.4,
)
"""Beam elevations (deg) of an OS-0-32-U1, top to bottom (ouster-sdk calibration file)."""

SENSOR_MOUNT_FRAME = "sensor_mount"
DROPOUT_MODES = ("hold", "empty")
BACKENDS = ("render", "raycast")


@dataclass
class SensorMount:
    """Pose of a sensor's body frame B in the robot's `sensor_mount` frame M.

    B is x forward, y left, z up (for a camera, x is the optical axis); `rpy_deg` are Drake's
    roll-pitch-yaw (R = Rz(yaw)·Ry(pitch)·Rx(roll)), so a positive pitch tilts x down.
    """

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Position of B in M (m)."""
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Orientation of B in M: roll, pitch, yaw (deg)."""

    def validate(self, name: str = "mount") -> None:
        for key in ("xyz", "rpy_deg"):
            value = getattr(self, key)
            check(isinstance(value, (list, tuple)) and len(value) == 3,
                   f"{name}.{key} must be a list of 3 numbers, got {value!r}")
            for i, v in enumerate(value):
                check_finite(f"{name}.{key}[{i}]", v)
        check(max(abs(v) for v in self.xyz) <= 2.0,
               f"{name}.xyz must lie within 2 m of the sensor_mount frame, got {self.xyz}")

    def pose(self) -> RigidTransform:
        """X_MB."""
        return RigidTransform(RollPitchYaw(np.radians(self.rpy_deg)), np.asarray(self.xyz, float))


def _default_lidar_mount() -> SensorMount:
    return SensorMount(xyz=[0.0, 0.0, 0.0], rpy_deg=[0.0, 45.0, 0.0])


@dataclass
class LidarConfig:
    """The emulated OS0-32 and how it is rendered.

    Default mount: at the `sensor_mount` origin, (0.20, 0, 0.60) in R, i.e. 1.10 m above the
    floor, spin axis pitched 45° forward, so the beams span 1°–90° below the horizon straight
    ahead and every beam through the ROI exists. On the projection plane h_b (the top plate,
    z = 0 in R) the beam rings straight ahead are 3.2 cm (at x = 0.32) to 4.2 cm (at x = 0.61)
    apart (`beam_spacing_on_plane`): the paper's g_x = 2 cm, "slightly above the beam spacing",
    is below it for this mount; the spacing scales with the LiDAR's height above the plane, and
    ~2 cm near the bumper needs the LiDAR ~0.35 m above the plate.
    """

    period: float = 0.1
    """Frame period (s): 10 Hz."""
    offset: float = 0.0
    """Time of the first frame (s)."""
    mount: SensorMount = field(default_factory=_default_lidar_mount)
    elevations_deg: list[float] = field(default_factory=lambda: list(OS0_32_ELEVATIONS_DEG))
    """Beam elevations in L (deg)."""
    columns: int = 1024
    """Columns (azimuth steps) per turn: 512, 1024 or 2048."""
    min_range: float = 0.3
    """Returns closer than this are dropped (m)."""
    max_range: float = 35.0
    """Returns farther than this are dropped (m)."""
    range_noise: float = 0.01
    """Standard deviation of the Gaussian range noise along the beam (m); 0 disables it."""
    dropout_probability: float = 0.0
    """Probability that a frame is lost."""
    dropout_mode: str = "hold"
    """What a lost frame gives: "hold" keeps the previous cloud (what a driver's subscriber sees
    when a scan is missing), "empty" publishes an empty cloud."""
    seed: int = 0
    """Seed of the noise and dropout: frame k draws from numpy's default_rng((seed, k))."""
    coverage: DescriptorConfig = field(default_factory=DescriptorConfig)
    """Box in R whose beams are emulated (its x/y/z bounds; the cell sizes are unused)."""
    pixel_pitch_deg: float = 0.5
    """Angular width of a render pixel at the image centre (deg), across the beam columns
    (which are 360 / columns = 0.35° apart at 1024 columns)."""
    vertical_pitch_deg: Optional[float] = None
    """Angular height of a render pixel at the image centre (deg), along the beam elevations
    (≈ 2.8-3.0° apart); None gives `pixel_pitch_deg`. Coarser rows cost less to render, but a
    beam near a silhouette falls back to its nearest pixel's ray, up to half a pixel away, and
    the 4 x 4 smoothness stencil spans more: at 1.0° the renders have half the rows (~0.4 ms
    less per frame), but the 95th percentile range error doubles (1.6 -> 3.5 mm) and 2 of 14
    test scenes get a descriptor column 3-3.6 cm off an ideal ray cast that 0.5° pixels keep
    within 1.3 cm (a LiDAR-RGB-D agreement test then fails), so the default keeps 0.5°. 0.75°
    (opt-in) keeps 2/3 of the rows (0.8-0.9x the renders' time, bench_lidar_frame.py) and the
    95th percentile range error at 0.9-1.7 mm; its descriptor stays within 1.24 cm of the
    default's on 12 test scenes (tests/test_lidar.py) and the agreement tests pass, but it is
    not bit-identical to the default the shipped CPMs were trained on."""
    max_sector_deg: float = 70.0
    """Widest azimuth span that one camera covers (deg); fewer cameras cost less."""
    interpolation: str = "bilinear"
    """Depth sampling: "bilinear" (nearest at discontinuities) or "nearest"."""
    self_filter: bool = True
    """Drop returns from the robot's own geometry."""
    self_filter_margin: float = 0.005
    """Growth of the robot's boxes for the self-filter (m)."""
    backend: str = "render"
    """How a frame's ranges are found: "render" (depth renders sampled along the beams, as
    the shipped CPMs were trained) or "raycast" (each beam cast in closed form at the frame's
    poses; no renderer; boxes, cylinders and convex meshes only, else an error at build;
    0.34x a frame's time; docs/index.md "The LiDAR by ray casting" for what it changes)."""

    def validate(self) -> "LidarConfig":
        for name in ("period", "offset", "min_range", "max_range", "range_noise",
                     "dropout_probability", "pixel_pitch_deg", "max_sector_deg",
                     "self_filter_margin"):
            check_finite(f"lidar.{name}", getattr(self, name))
        if self.vertical_pitch_deg is not None:
            check_finite("lidar.vertical_pitch_deg", self.vertical_pitch_deg)
            check(0.05 <= self.vertical_pitch_deg <= 5,
                   f"lidar.vertical_pitch_deg must be in [0.05, 5] deg or null, got "
                   f"{self.vertical_pitch_deg}")
        check(self.period > 0, f"lidar.period must be > 0 s, got {self.period}")
        check(self.offset >= 0, f"lidar.offset must be >= 0 s, got {self.offset}")
        self.mount.validate("lidar.mount")
        check(isinstance(self.elevations_deg, (list, tuple)) and len(self.elevations_deg) > 0,
               f"lidar.elevations_deg must be a non-empty list, got {self.elevations_deg!r}")
        for i, e in enumerate(self.elevations_deg):
            check_finite(f"lidar.elevations_deg[{i}]", e)
            check(abs(e) < 89.0, f"lidar.elevations_deg[{i}] must be in (-89, 89) deg, got {e}")
        check(isinstance(self.columns, int) and 16 <= self.columns <= 4096,
               f"lidar.columns must be an integer in [16, 4096] (OS0: 512, 1024, 2048), got "
               f"{self.columns!r}")
        check(0 < self.min_range < self.max_range,
               f"lidar.min_range must be > 0 and < lidar.max_range, got min_range="
               f"{self.min_range} and max_range={self.max_range}")
        check(self.range_noise >= 0, f"lidar.range_noise must be >= 0 m, got {self.range_noise}")
        check(0 <= self.dropout_probability <= 1,
               f"lidar.dropout_probability must be in [0, 1], got {self.dropout_probability}")
        check(self.dropout_mode in DROPOUT_MODES,
               f"lidar.dropout_mode must be one of {DROPOUT_MODES}, got {self.dropout_mode!r}")
        check(isinstance(self.seed, int) and self.seed >= 0,
               f"lidar.seed must be a non-negative integer, got {self.seed!r}")
        self.coverage.validate()
        check(0.05 <= self.pixel_pitch_deg <= 5,
               f"lidar.pixel_pitch_deg must be in [0.05, 5] deg, got {self.pixel_pitch_deg}")
        check(10 <= self.max_sector_deg <= 120,
               f"lidar.max_sector_deg must be in [10, 120] deg, got {self.max_sector_deg}")
        check(self.interpolation in INTERPOLATIONS,
               f"lidar.interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}")
        check(isinstance(self.self_filter, bool),
               f"lidar.self_filter must be true or false, got {self.self_filter!r}")
        check(self.backend in BACKENDS,
               f"lidar.backend must be one of {BACKENDS}, got {self.backend!r}")
        check(self.self_filter_margin >= 0,
               f"lidar.self_filter_margin must be >= 0 m, got {self.self_filter_margin}")
        return self


def beam_spacing_on_plane(config: LidarConfig, X_RL: RigidTransform, z_plane: float,
                          x_range=(0.30, 0.62)) -> np.ndarray:
    """Spacing along x (m) between successive beam rings where the column closest to the robot's
    +x axis meets the horizontal plane z = z_plane of R, within x_range (the paper's criterion
    for g_x: slightly above this spacing on the projection plane)."""
    d = beam_directions(config.elevations_deg, config.columns) @ X_RL.rotation().matrix().T
    mean = d.mean(axis=0)
    d = d[:, np.abs(np.arctan2(mean[:, 1], mean[:, 0])).argmin()]
    o = X_RL.translation()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (z_plane - o[2]) / d[:, 2]
    x = o[0] + t * d[:, 0]
    x = np.sort(x[(t > 0) & (x > x_range[0]) & (x < x_range[1])])
    return np.diff(x)


# ---------------------------------------------------------------------------------------------
# The System.

class Lidar(LeafSystem):
    """The OS0-32, one frame every `config.period` seconds.

    .. pydrake_system::

        name: Lidar
        input_ports:
        - query_object
        output_ports:
        - point_cloud

    Input ports:
      query_object: the SceneGraph's QueryObject (renders the depth images, or poses the
        geometry that the beams are cast against).
    Output ports (state, updated at the frame rate):
      point_cloud: Drake PointCloud of the frame's returns, xyz in the base frame R (m).

    `parent_frame_id` is the geometry frame of the robot's `sensor_mount` body and `X_RM` its
    pose in R (constant: the mount is welded to `base_link`). `world` is the scene that
    `backend: raycast` casts against (required for it, unused by "render").
    """

    def __init__(self, parent_frame_id: FrameId, X_RM: RigidTransform,
                 config: LidarConfig = LidarConfig(), renderer_name: str = RENDERER_NAME,
                 self_filter_boxes: np.ndarray | None = None, world: World | None = None):
        super().__init__()
        config.validate()
        self._config = config
        self._parent_frame_id = parent_frame_id
        X_ML = config.mount.pose()
        self.X_RL = X_RM.multiply(X_ML)
        cov = config.coverage
        dirs_L = beam_directions(config.elevations_deg, config.columns).reshape(-1, 3)
        dirs_R = dirs_L @ self.X_RL.rotation().matrix().T
        through = beams_through_box(self.X_RL.translation(), dirs_R,
                                    [cov.x_min, cov.y_min, cov.z_min],
                                    [cov.x_max, cov.y_max, cov.z_max],
                                    config.min_range, config.max_range)
        # Indices (elevation-major, into the B x C beam grid) of the emulated beams.
        self.beam_indices = np.flatnonzero(through)
        self.cameras, owner = fit_cameras(dirs_L[through], config.pixel_pitch_deg,
                                          config.max_sector_deg,
                                          vertical_pitch_deg=config.vertical_pitch_deg)
        self.lookup = build_lookup(dirs_L[through], self.cameras, owner, self.X_RL)
        self._X_PC = [X_ML.multiply(cam.X_LC) for cam in self.cameras]
        self._depth_cameras = [
            DepthRenderCamera(
                RenderCameraCore(renderer_name, cam.info(),
                                 ClippingRange(0.01, config.max_range + 0.1), RigidTransform()),
                DepthRange(0.02, config.max_range))
            for cam in self.cameras]
        self._self_filter_boxes = (np.asarray(self_filter_boxes, float).reshape(-1, 2, 3)
                                   if config.self_filter and self_filter_boxes is not None
                                   else None)
        # The robot is rigid with the LiDAR: each beam (and each nearest-pixel ray) crosses the
        # robot's boxes at fixed distances, so the self-filter compares ranges with those.
        self._own_beam = self._own_pixel = None
        if self._self_filter_boxes is not None and len(self._self_filter_boxes):
            lookup = self.lookup
            self._own_beam = RayBoxIntervals.build(lookup.origin, lookup.beam_dir,
                                                   self._self_filter_boxes)
            self._own_pixel = RayBoxIntervals.build(lookup.origin, lookup.pixel_dir,
                                                    self._self_filter_boxes)

        self._caster = None
        if config.backend == "raycast":
            check(world is not None, "lidar.backend 'raycast' needs the world to cast against "
                  "(Lidar(..., world=world), as add_lidar passes it)")
            self._caster = SceneCaster(world, self.lookup.origin, self.lookup.beam_dir)
            self._along_beam = np.ones(self.lookup.size, dtype=bool)

        self._query_object_input = self.DeclareAbstractInputPort(
            "query_object", Value(QueryObject()))
        self._cloud_state = self.DeclareAbstractState(Value(PointCloud(0)))
        self._frame_state = self.DeclareDiscreteState(1)  # frames taken so far
        self._point_cloud_output = self.DeclareStateOutputPort("point_cloud", self._cloud_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, config.offset, self._scan)

    def get_query_object_input_port(self):
        return self._query_object_input

    def get_point_cloud_output_port(self):
        return self._point_cloud_output

    @property
    def config(self) -> LidarConfig:
        return self._config

    def render_depths(self, query_object: QueryObject) -> list[np.ndarray]:
        """The (H, W) depth renders (m) of every camera, for the current poses."""
        return [np.asarray(query_object.RenderDepthImage(camera, self._parent_frame_id,
                                                         X_PC).data)[..., 0]
                for camera, X_PC in zip(self._depth_cameras, self._X_PC)]

    def scan(self, query_object: QueryObject, rng: np.random.Generator | None = None
             ) -> np.ndarray:
        """(N, 3) returns in R (m) of one frame; noise drawn from `rng` (none if None).

        With renders, the same returns as `lidar_points(*sample_ranges(...), ...)` with the
        robot's boxes, with the self-filter done on precomputed distances along each ray; cast,
        the same self-filter, noise and range limits on the cast ranges."""
        cfg, lookup = self._config, self.lookup
        if self._caster is not None:  # every return along its beam
            ranges, smooth = self._caster.ranges(query_object), self._along_beam
        else:
            depths = self.render_depths(query_object)
            flat = depths[0].ravel() if len(depths) == 1 else np.concatenate(
                [d.ravel() for d in depths])
            ranges, smooth = sample_beam_ranges(flat, lookup, cfg.interpolation)
        keep = np.isfinite(ranges)
        for own, use in ((self._own_beam, smooth), (self._own_pixel, ~smooth)):
            if own is not None and own.index.size:
                hit = own.index[own.contains(ranges[own.index]) & use[own.index]]
                keep[hit] = False
        if rng is not None and cfg.range_noise > 0:
            # The draws of rng.normal(0, sigma, N), which computes 0 + sigma * z.
            noise = rng.standard_normal(ranges.shape)
            noise *= cfg.range_noise
            ranges += noise  # a new array of either backend
        with np.errstate(invalid="ignore"):
            keep &= ranges >= cfg.min_range
            keep &= ranges <= cfg.max_range
        return lookup.returns(np.flatnonzero(keep), ranges, smooth)

    def frame_generator(self, frame: int) -> np.random.Generator:
        """The noise and dropout generator of frame `frame` (a function of `seed` and `frame`
        only, so runs are reproducible and no generator object is copied with the state)."""
        return np.random.default_rng((self._config.seed, frame))

    def _scan(self, context, state):
        frame = int(context.get_discrete_state(self._frame_state).GetAtIndex(0))
        state.get_mutable_discrete_state(self._frame_state).SetAtIndex(0, frame + 1)
        rng = self.frame_generator(frame)
        cfg = self._config
        if cfg.dropout_probability > 0 and rng.random() < cfg.dropout_probability:
            if cfg.dropout_mode == "empty":
                state.get_mutable_abstract_state(self._cloud_state).set_value(PointCloud(0))
            return
        points = self.scan(self.get_query_object_input_port().Eval(context), rng)
        fill_point_cloud(
            state.get_mutable_abstract_state(self._cloud_state).get_mutable_value(), points)


def add_lidar(builder: DiagramBuilder, world: World, config: LidarConfig = LidarConfig(),
              renderer_name: str = RENDERER_NAME, name: str = "lidar") -> Lidar:
    """Adds the renderer (if missing; not for `backend: raycast`) and a Lidar on the robot's
    `sensor_mount`, wired to the world's SceneGraph."""
    if config.backend == "render":
        add_renderer(world, renderer_name)
    plant = world.plant
    mount = plant.GetBodyByName(SENSOR_MOUNT_FRAME, world.base)
    lidar = builder.AddNamedSystem(name, Lidar(
        plant.GetBodyFrameIdOrThrow(mount.index()), base_frame_pose(world, SENSOR_MOUNT_FRAME),
        config, renderer_name, robot_boxes(world, config.self_filter_margin), world))
    builder.Connect(world.scene_graph.get_query_output_port(), lidar.get_query_object_input_port())
    return lidar

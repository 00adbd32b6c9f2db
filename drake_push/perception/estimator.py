"""The Contact Perception Module without a Drake Diagram: frames in, contact out, one at a time.

    from drake_push.perception.estimator import ContactEstimator

    estimator = ContactEstimator.from_directory()          # the shipped CPM, LiDAR descriptor
    kind, l, sigma = estimator.update(t, points_in_R)      # per frame, e.g. in a ROS callback

`points_in_R` are the frame's points in the robot's base frame R (m; `drake_push.io.mount` moves
a sensor's points there). For the LiDAR (`kind='lidar'`) they are the cloud itself
(`proximity_descriptor`); for the RGB-D camera (`kind='rgbd'`) they are the object's edge points
(`edge_descriptor`), which `DepthEdges` finds in a depth image as the simulator's RgbdDescriptor
does (`rgbd_frame_edges`). Nothing here builds a plant: the module imports pydrake (before torch)
and the networks.

Resampling to the CPM's rate (`period`, 10 Hz): the ticks are t_k = t_0 + k · period with t_0 the
first frame's time. Each frame goes to its nearest tick, k = round((t - t_0) / period); the first
frame of a tick feeds it and later frames of the same tick are dropped (a 30 Hz camera is
decimated to 10 Hz); ticks that get no frame repeat the previous descriptor (a subscriber holding
the last message, the simulator's "hold" dropout). Frames at the CPM's rate, jitter below half a
period included, map one to one. Frame times must increase.

Each tick pushes its descriptor into the window and runs both networks with the System's own
plain functions (`push_descriptor` of `drake_push.perception.window`; `cpm_step` and
`single_torch_thread` of `drake_push.perception.cpm_system`, and on a full window
`predict_with_uncertainty`, which `cpm_step` runs there): on the same descriptor stream the
estimates equal the in-loop `ContactPerceptionModule`'s. `step_descriptors` does the same for a
whole recording with the networks batched (offline: `drake-push perceive`). sigma is the
standard deviation of l (m, `predict_with_uncertainty`); NaN where the model has none (the
shipped one has none).
"""

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from drake_push.perception.checkpoint import load_cpm
from drake_push.perception.cpm_system import cpm_step, single_torch_thread
from drake_push.perception.models import CpmModel, DescriptorMismatchError, \
    descriptor_mismatch, predict_with_uncertainty
from drake_push.perception.window import WARMUPS, push_descriptor
from drake_push.perception.window_networks import WindowNetworks
from drake_push.sensing.descriptor import (
    DescriptorConfig,
    edge_descriptor,
    edge_vectors,
    proximity_descriptor,
    proximity_vectors,
)
from drake_push.sensing.descriptor_systems import RgbdDescriptorConfig, rgbd_frame_edges
from drake_push.sensing.segmentation import CameraModel, DepthSegmenter

KINDS = ("lidar", "rgbd")


class Estimate(NamedTuple):
    """A contact estimate: type (0 none / 1 point / 2 line), l the lateral contact position on the
    bumper (y in R, m; 0 for none) and sigma its standard deviation (m; NaN: not estimated)."""

    type: int
    l: float
    sigma: float


@dataclass
class Tick:
    """One CPM update: tick time t (s), the time of the frame that fed it (s; an earlier one's
    for a held tick), its descriptor (S norms, m), the estimate and the CTE's probabilities."""

    t: float
    frame_t: float
    descriptor: np.ndarray
    estimate: Estimate
    probabilities: np.ndarray
    held: bool = False


def shipped_model_dir():
    """The folder of the CPM shipped with drake-push."""
    # Imported on use: the station's config module pulls in the whole simulator's configs.
    from drake_push.station.config import CpmConfig

    return CpmConfig().resolved_model_dir()


class DepthEdges:
    """Depth images of one camera -> the object's edge points in R, frame after frame.

    `K` pixel-index intrinsics, `X_RC` the optical frame's pose in R (4 x 4), `robot_boxes` the
    robot's own volume (K, 2, 3) in R, `floor_z` the floor's z in R (m; None: the segmenter's
    default); the segmenter tracks the object across calls."""

    def __init__(self, K, width: int, height: int, X_RC, descriptor: DescriptorConfig,
                 config: RgbdDescriptorConfig | None = None, robot_boxes=None,
                 floor_z: float | None = None):
        config = (config or RgbdDescriptorConfig()).validate()
        if config.segmenter != "depth":
            raise ValueError("DepthEdges needs rgbd_descriptor.segmenter 'depth' (real depth "
                             "images have no render labels)")
        if floor_z is not None:
            config = dataclasses.replace(config, depth_segmenter=dataclasses.replace(
                config.depth_segmenter, floor_height=float(floor_z)))
        self.config = config
        self.camera = CameraModel(np.asarray(K, float), np.asarray(X_RC, float), int(width),
                                  int(height))
        self.descriptor = descriptor
        self.segmenter = DepthSegmenter(self.config.depth_segmenter)
        self.segmenter.reset(self.camera, descriptor, robot_boxes)
        self._rays = self.camera.rays_R().astype(np.float32)

    def __call__(self, depth) -> np.ndarray:
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"depth image must be {self.camera.width} x {self.camera.height} px, "
                             f"got shape {depth.shape}")
        return rgbd_frame_edges(self.segmenter, depth, self.camera, self._rays, self.descriptor,
                                self.config)[1]


class ContactEstimator:
    """The CPM fed one frame at a time (see the module docstring for the resampling rule)."""

    def __init__(self, model: CpmModel, kind: str = "lidar",
                 descriptor_config: DescriptorConfig | None = None, warmup: str = "none",
                 period: float = 0.1):
        """`model` (`load_cpm`); `kind` 'lidar' or 'rgbd' (which descriptor the points feed);
        `descriptor_config` refused when it differs from the model's (None: the model's);
        `warmup` as the System's; `period` (s) of the CPM's ticks."""
        if kind not in KINDS:
            raise ValueError(f"ContactEstimator.kind must be one of {KINDS}, got {kind!r}")
        if warmup not in WARMUPS:
            raise ValueError(f"ContactEstimator.warmup must be one of {WARMUPS}, got {warmup!r}")
        if isinstance(period, bool) or not isinstance(period, (int, float)) \
                or not math.isfinite(period) or period <= 0:
            raise ValueError(f"ContactEstimator.period must be a positive number of seconds, got "
                             f"{period!r}")
        problem = descriptor_mismatch(model.descriptor, descriptor_config)
        if problem is not None:
            raise DescriptorMismatchError(f"the CPM model does not fit this descriptor: {problem}")
        self.model = model
        self.networks = WindowNetworks.of_model(model)
        """The System's numpy networks (None: torch), which one window at a time runs on,
        copied from the model's weights here."""
        self.kind = kind
        self.descriptor_config = model.descriptor.descriptor_config()
        self.warmup = warmup
        self.period = float(period)
        self.reset()

    @classmethod
    def from_directory(cls, model_dir=None, kind: str = "lidar", **kwargs) -> "ContactEstimator":
        """The estimator of the CPM in `model_dir` (None: the shipped model)."""
        model_dir = shipped_model_dir() if model_dir is None else model_dir
        return cls(load_cpm(model_dir, kwargs.get("descriptor_config")), kind, **kwargs)

    def reset(self) -> None:
        """Forget the stream: an empty window, no ticks yet."""
        T, S = self.model.descriptor.window, self.model.descriptor.S
        self._window = np.zeros((T, S))
        self._count = 0
        self._t0 = None
        self._last_tick = None
        self._last_frame_t = None
        self._held = None  # (frame time, descriptor) of the newest tick
        self._last = None

    def descriptor(self, points_in_R) -> np.ndarray:
        """(S,) descriptor (m) of one frame's points in R: the LiDAR's proximity descriptor, or
        the RGB-D edge descriptor of edge points; for a model on the ends (feature 'end_x') the
        proximity vectors' end x in R before the norm (m)."""
        if self.model.descriptor.feature == "end_x":
            function = proximity_vectors if self.kind == "lidar" else edge_vectors
        else:
            function = proximity_descriptor if self.kind == "lidar" else edge_descriptor
        return function(points_in_R, self.descriptor_config)

    def _assign(self, t: float, descriptor) -> list[tuple]:
        """The resampling rule for one frame: [(tick time, frame time, descriptor, held)] of the
        ticks it produces, oldest first (none when the frame is dropped)."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"frame time must be a finite number of seconds, got {t!r}")
        if self._last_frame_t is not None and not t > self._last_frame_t:
            raise ValueError(f"frame times must increase: got t = {t!r} s after "
                             f"{self._last_frame_t!r} s")
        descriptor = np.array(descriptor, dtype=float)
        if self._t0 is None:
            self._t0 = t
        k = round((t - self._t0) / self.period)
        self._last_frame_t = t
        if self._last_tick is not None and k <= self._last_tick:
            return []
        start = 0 if self._last_tick is None else self._last_tick + 1
        ticks = [(self._t0 + j * self.period, *self._held, True) for j in range(start, k)]
        ticks.append((self._t0 + k * self.period, t, descriptor, False))
        self._last_tick, self._held = k, (t, descriptor)
        return ticks

    def step_descriptor(self, t: float, descriptor) -> list[Tick]:
        """Feeds one frame's descriptor (S norms, m) taken at time t (s); returns the ticks it
        produced, oldest first: none when the frame is dropped, several when ticks without a
        frame are held before it."""
        return self.step_descriptors([t], [descriptor])

    def step_descriptors(self, times, descriptors) -> list[Tick]:
        """Feeds frames' descriptors (S norms, m) taken at `times` (s), in order; returns their
        ticks. The networks run once on all the ticks' full windows: on one window exactly as
        the System's `cpm_step` runs them (`predict_with_uncertainty` with the numpy
        `WindowNetworks`, which also gives sigma), on many batched in torch (~15x less time
        per tick on one core for a whole recording; l then differs from the one-window result
        by float32 rounding, below 1e-6 m). Warm-up ticks (a window not yet full) are `cpm_step`'s."""
        plan = []
        for t, descriptor in zip(times, descriptors):
            for tick_t, frame_t, d, held in self._assign(t, descriptor):
                self._window, self._count = push_descriptor(self._window, self._count, d)
                plan.append((tick_t, frame_t, d, held, self._window, self._count))
        T = self.model.descriptor.window
        full = [i for i, row in enumerate(plan) if row[5] >= T]
        outputs = {}
        with single_torch_thread():
            if full:
                windows = np.stack([plan[i][4] for i in full])
                contact, probabilities, _, sigma = predict_with_uncertainty(
                    self.model, windows[0] if len(full) == 1 else windows,
                    networks=self.networks if len(full) == 1 else None)
                contact, probabilities, sigma = (np.atleast_2d(contact),
                                                 np.atleast_2d(probabilities),
                                                 np.atleast_1d(sigma))
                outputs = {i: (contact[n], probabilities[n], sigma[n])
                           for n, i in enumerate(full)}
            for i, row in enumerate(plan):
                if i not in outputs:
                    outputs[i] = cpm_step(self.model, row[4], row[5], self.warmup,
                                          self.networks)
        ticks = []
        for i, (tick_t, frame_t, d, held, _, _) in enumerate(plan):
            contact, probabilities, sigma = outputs[i]
            ticks.append(Tick(tick_t, frame_t, d, Estimate(int(contact[0]), float(contact[1]),
                                                           float(sigma)),
                              np.asarray(probabilities, dtype=float), held))
        if ticks:
            self._last = ticks[-1]
        return ticks

    def step(self, t: float, points_in_R) -> list[Tick]:
        """Feeds one frame's points in R taken at time t (s); see `step_descriptor`."""
        return self.step_descriptor(t, self.descriptor(points_in_R))

    def update(self, t: float, points_in_R) -> Estimate:
        """Feeds one frame and returns the newest estimate (type, l, sigma)."""
        self.step(t, points_in_R)
        return self._last.estimate

    @property
    def last(self) -> Tick | None:
        """The newest tick (None before the first frame)."""
        return self._last

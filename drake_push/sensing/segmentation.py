"""Segmenters: which pixels of an RGB-D frame belong to the pushed object.

The paper tracks the object with SAM2 from a point prompt on the object in front of the robot.
Two stand-ins share one small interface (`Segmenter`):

- `LabelSegmenter`: the simulator's label image (ground truth: the object's render labels).
- `DepthSegmenter`: classical and label-free. Pixels are back-projected into the base frame R;
  the floor (by height) and the robot's own volume are removed; the rest is cut into surfaces at
  depth discontinuities and split into connected components. The object is seeded once on the
  component in front of the robot (the one under the image point of the ROI centre, else the one
  with most pixels inside the ROI) and then tracked frame to frame as the component that overlaps
  the previous mask most (else the one nearest its centroid, else it is re-seeded).

Images are numpy arrays: colour (H, W, 3|4) uint8, depth (H, W) in m (0 / inf / NaN = no depth),
label (H, W) int. Masks are (H, W) bool.
"""

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields

import numpy as np

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sim.world import TOP_PLATE_HEIGHT


@dataclass
class CameraModel:
    """What a segmenter knows about the camera: pixel-index intrinsics K (3 x 3; the ray of
    pixel (u, v) is ((u - cx) / fx, (v - cy) / fy, 1)), the optical frame's pose X_RC in the
    base frame R (4 x 4 or RigidTransform), and the image size."""

    K: np.ndarray
    X_RC: object
    width: int
    height: int

    def X_RC_matrix(self) -> np.ndarray:
        X = self.X_RC.GetAsMatrix4() if hasattr(self.X_RC, "GetAsMatrix4") else self.X_RC
        X = np.asarray(X, dtype=float)
        if X.shape != (4, 4):
            raise ValueError(f"CameraModel.X_RC must be 4 x 4 or a RigidTransform, got {X.shape}")
        return X

    def rays_R(self) -> np.ndarray:
        """(H, W, 3) ray of every pixel in R, scaled so that depth · ray + origin = the point."""
        K = np.asarray(self.K, dtype=float)
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        rays_C = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                           np.ones(u.shape)], axis=-1)
        return rays_C @ self.X_RC_matrix()[:3, :3].T

    def project(self, p_R) -> np.ndarray:
        """(u, v) pixel-index coordinates of the base-frame point p_R (NaN behind the camera)."""
        X = self.X_RC_matrix()
        p_C = X[:3, :3].T @ (np.asarray(p_R, dtype=float) - X[:3, 3])
        if p_C[2] <= 0:
            return np.array([np.nan, np.nan])
        K = np.asarray(self.K, dtype=float)
        return np.array([K[0, 0] * p_C[0] / p_C[2] + K[0, 2], K[1, 1] * p_C[1] / p_C[2] + K[1, 2]])


class Segmenter(ABC):
    """Object segmentation of an RGB-D stream. `reset` starts a new stream (a new trial)."""

    def reset(self, camera: CameraModel, roi: DescriptorConfig | None = None,
              exclude_boxes: np.ndarray | None = None) -> None:
        """Forget the stream so far. `roi`: where the object to track starts (the paper's ROI by
        default); `exclude_boxes`: (K, 2, 3) boxes in R (the robot's own volume) to ignore."""

    @abstractmethod
    def segment(self, color: np.ndarray, depth: np.ndarray,
                label: np.ndarray | None = None) -> np.ndarray:
        """(H, W) bool mask of the pushed object in this frame."""


class LabelSegmenter(Segmenter):
    """The object's pixels in the simulator's label image (needs `label`)."""

    def __init__(self, labels):
        self.labels = np.atleast_1d(np.asarray(labels, dtype=np.int64))
        if self.labels.size == 0:
            raise ValueError("LabelSegmenter needs at least one render label of the object")

    def segment(self, color, depth, label=None):
        if label is None:
            raise ValueError("LabelSegmenter needs the label image; connect the camera's "
                             "label_image output (RgbdCameraConfig.render_label = true)")
        label = np.asarray(label)
        if label.ndim == 3 and label.shape[2] == 1:
            label = label[..., 0]
        return np.isin(label, self.labels)


@dataclass
class DepthSegmenterConfig:
    """Parameters of `DepthSegmenter` (lengths in m)."""

    floor_height: float = -TOP_PLATE_HEIGHT
    """z of the floor in R."""
    floor_margin: float = 0.03
    """Points less than this above the floor are floor (covers the depth noise)."""
    edge_abs: float = 0.03
    edge_rel: float = 0.03
    """Neighbouring pixels whose depths differ by more than edge_abs + edge_rel · depth lie on
    different surfaces."""
    max_depth: float = 3.0
    """Pixels deeper than this are background."""
    robot_margin: float = 0.01
    """Growth of the robot's boxes (`exclude_boxes`) before removing their pixels."""
    min_pixels: int = 30
    """Components smaller than this are never the object."""
    track_radius: float = 0.15
    """Without overlap, a component whose centroid is within this fraction of the image width of
    the previous centroid continues the track."""

    def validate(self) -> "DepthSegmenterConfig":
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) \
                    or not math.isfinite(value):
                raise ValueError(f"segmenter.{f.name} must be a finite number, got {value!r}")
        for name in ("floor_margin", "edge_abs", "edge_rel", "robot_margin"):
            if getattr(self, name) < 0:
                raise ValueError(f"segmenter.{name} must be >= 0, got {getattr(self, name)}")
        if self.max_depth <= 0:
            raise ValueError(f"segmenter.max_depth must be > 0 m, got {self.max_depth}")
        if not isinstance(self.min_pixels, int) or self.min_pixels < 1:
            raise ValueError(f"segmenter.min_pixels must be an integer >= 1, got "
                             f"{self.min_pixels!r}")
        if not 0 < self.track_radius <= 1:
            raise ValueError(f"segmenter.track_radius must be in (0, 1], got {self.track_radius}")
        return self


def ray_box_interval(origin: np.ndarray, rays: np.ndarray, lo, hi):
    """(t_near, t_far) of the rays origin + t · rays (N, 3) through the box [lo, hi]; a ray
    misses the box where t_far < max(t_near, 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo, float) - origin) / rays
        t2 = (np.asarray(hi, float) - origin) / rays
    t_near = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2)).max(axis=1)
    t_far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2)).min(axis=1)
    return t_near, t_far


def surface_components(depth: np.ndarray, keep: np.ndarray, edge_abs: float, edge_rel: float):
    """(count, labels (H, W) int32, stats, centroids) of cv2.connectedComponentsWithStats on the
    `keep` pixels after removing the far pixel of every depth discontinuity (4-neighbours whose
    depths differ by more than edge_abs + edge_rel · the nearer depth). Label 0 = not kept."""
    import cv2

    z = np.where(keep, depth, np.inf).astype(np.float32)
    far = np.zeros(z.shape, dtype=bool)

    def mark(a, b, far_a, far_b):
        with np.errstate(invalid="ignore"):
            near = np.minimum(a, b)
            jump = (np.abs(a - b) > edge_abs + edge_rel * near) & np.isfinite(near)
        far_a |= jump & (a > b)
        far_b |= jump & (b > a)

    mark(z[:, :-1], z[:, 1:], far[:, :-1], far[:, 1:])
    mark(z[:-1, :], z[1:, :], far[:-1, :], far[1:, :])
    return cv2.connectedComponentsWithStats((keep & ~far).astype(np.uint8), connectivity=4)


def regrow(mask: np.ndarray, depth: np.ndarray, keep: np.ndarray, edge_abs: float,
           edge_rel: float) -> np.ndarray:
    """`mask` grown by one pixel into `keep` pixels whose depth continues the mask's (within the
    discontinuity threshold of the mean depth of their masked 4-neighbours)."""
    import cv2

    m = mask.astype(np.float32)
    z = np.where(mask, depth, 0).astype(np.float32)
    cross = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], np.float32)
    count = cv2.filter2D(m, -1, cross, borderType=cv2.BORDER_CONSTANT)
    total = cv2.filter2D(z, -1, cross, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
        grow = keep & ~mask & (count > 0) & (np.abs(depth - mean) <= edge_abs + edge_rel * mean)
    return mask | grow


class DepthSegmenter(Segmenter):
    """Label-free segmentation of the pushed object from depth (see the module docstring)."""

    def __init__(self, config: DepthSegmenterConfig | None = None):
        self.config = (config or DepthSegmenterConfig()).validate()
        self._camera = None
        self._previous = None
        self._centroid = None

    def reset(self, camera: CameraModel, roi: DescriptorConfig | None = None,
              exclude_boxes: np.ndarray | None = None) -> None:
        self._camera = camera
        self._rays = camera.rays_R().astype(np.float32)
        self._origin = camera.X_RC_matrix()[:3, 3].astype(np.float32)
        self._roi = roi or DescriptorConfig()
        self._previous = None
        self._centroid = None
        # The robot is rigid with the camera, so each pixel ray crosses the robot's boxes at
        # fixed depths: keep, per pixel that meets a box, the depth interval of each box.
        boxes = np.zeros((0, 2, 3)) if exclude_boxes is None else np.asarray(exclude_boxes, float)
        boxes = boxes.reshape(-1, 2, 3) + self.config.robot_margin * np.array([-1.0, 1.0])[:, None]
        rays = self._rays.reshape(-1, 3).astype(float)
        t_in = np.full((len(rays), len(boxes)), np.inf)
        t_out = np.full((len(rays), len(boxes)), -np.inf)
        for k, (lo, hi) in enumerate(boxes):
            near, far = ray_box_interval(self._origin.astype(float), rays, lo, hi)
            hit = far >= np.maximum(near, 0.0)
            t_in[hit, k], t_out[hit, k] = np.maximum(near[hit], 0.0), far[hit]
        crossing = np.flatnonzero(np.isfinite(t_in).any(axis=1))
        self._robot_pixels = crossing
        self._robot_t_in = t_in[crossing].astype(np.float32)
        self._robot_t_out = t_out[crossing].astype(np.float32)

    @property
    def tracking(self) -> bool:
        """True once the object has been found in a frame since the last reset."""
        return self._previous is not None

    def __deepcopy__(self, memo):
        # Copies (e.g. Drake cloning a Context's state every frame) share the per-camera
        # geometry, which reset() replaces but nothing mutates; only the track is copied.
        clone = copy.copy(self)
        clone._previous = None if self._previous is None else self._previous.copy()
        clone._centroid = None if self._centroid is None else self._centroid.copy()
        return clone

    def _kept_pixels(self, depth: np.ndarray) -> np.ndarray:
        cfg = self.config
        with np.errstate(invalid="ignore"):
            valid = (depth > 0) & (depth <= cfg.max_depth)
            height = self._origin[2] + depth * self._rays[..., 2]
            keep = valid & (height > cfg.floor_height + cfg.floor_margin)
        if self._robot_pixels.size:
            d = depth.ravel()[self._robot_pixels][:, None]
            own = ((d >= self._robot_t_in) & (d <= self._robot_t_out)).any(axis=1)
            keep.ravel()[self._robot_pixels[own]] = False
        return keep

    def _seed(self, labels, stats, depth, count) -> int:
        roi = self._roi
        points = self._origin + np.where(np.isfinite(depth), depth, 0)[..., None] * self._rays
        uv = self._camera.project([0.5 * (roi.x_min + roi.x_max), 0.5 * (roi.y_min + roi.y_max),
                                   0.5 * (roi.z_min + roi.z_max)])
        candidate = stats[:, 4] >= self.config.min_pixels
        candidate[0] = False
        if not candidate.any():
            return 0
        if np.all(np.isfinite(uv)):
            u, v = int(round(uv[0])), int(round(uv[1]))
            if 0 <= v < labels.shape[0] and 0 <= u < labels.shape[1]:
                k = labels[v, u]
                p = points[v, u]
                if candidate[k] and roi.x_min < p[0] < roi.x_max \
                        and roi.y_min < p[1] < roi.y_max:
                    return int(k)
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        inside = ((x > roi.x_min) & (x < roi.x_max) & (y > roi.y_min) & (y < roi.y_max)
                  & (z > roi.z_min) & (z < roi.z_max))
        votes = np.bincount(labels[inside], minlength=count)
        votes[~candidate] = 0
        return int(votes.argmax()) if votes.max() > 0 else 0

    def _track(self, labels, stats, centroids, count) -> int:
        overlap = np.bincount(labels[self._previous], minlength=count)
        overlap[0] = 0
        small = stats[:, 4] < self.config.min_pixels
        overlap[small] = 0
        if overlap.max() > 0:
            return int(overlap.argmax())
        distance = np.linalg.norm(centroids - self._centroid, axis=1)
        distance[0] = np.inf
        distance[small] = np.inf
        k = int(distance.argmin())
        if distance[k] <= self.config.track_radius * labels.shape[1]:
            return k
        return 0

    def segment(self, color, depth, label=None):
        if self._camera is None:
            raise ValueError("DepthSegmenter.reset(camera) must be called before segment()")
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim == 3 and depth.shape[2] == 1:
            depth = depth[..., 0]
        shape = (self._camera.height, self._camera.width)
        if depth.shape != shape:
            raise ValueError(f"depth must have shape {shape}, got {depth.shape}")
        cfg = self.config
        keep = self._kept_pixels(depth)
        count, labels, stats, centroids = surface_components(depth, keep, cfg.edge_abs,
                                                             cfg.edge_rel)
        k = 0
        if self._previous is not None:
            k = self._track(labels, stats, centroids, count)
        if k == 0:
            k = self._seed(labels, stats, depth, count)
        if k == 0:
            return np.zeros(shape, dtype=bool)
        mask = regrow(labels == k, depth, keep, cfg.edge_abs, cfg.edge_rel)
        self._previous = mask
        self._centroid = centroids[k]
        return mask


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks (1.0 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union

"""Drake Systems that turn sensor frames into the S = 12 proximity descriptor at the sensor rate.

`LidarDescriptor`: a base-frame cloud -> `proximity_descriptor` (the paper's LiDAR path).
`RgbdDescriptor`: depth (+ colour, + label) -> segment the pushed object -> Canny edges ->
back-project with the intrinsics and depth -> base frame -> `edge_descriptor` (the paper's RGB-D
path). The math is in plain functions (`rgbd_edge_points`, `roi_pixels`) and in
`drake_push.sensing.descriptor`; the Systems only move data between ports.

Edge source (`RgbdDescriptorConfig.edge_source`): the paper runs Canny on the masked colour image
("color"), which needs the colour render (~4x the depth render's cost on a CPU renderer). The
default "roi_mask" runs Canny on the mask of the object's pixels that back-project inside the
ROI instead: the outline of the object's part in the ROI. Its lower side runs across the
object's faces where the ROI's z band cuts them off above the floor (or where the robot's top
plate hides them), so every column the object occupies gets an edge on its near face, as the
colour edges of the top crease give it; on the test scenes the two agree within 1 cm (see
`tests/test_descriptor_systems.py`). "mask", the outline of the whole mask, misses the middle of
a box face: its lower edge stands on the floor, below the ROI.

Both Systems sample their inputs in a periodic event (`period`, `offset`): give them the sensor's
period and an offset a little after the sensor's frame times, or they read the previous frame.
An empty, all-NaN/inf or all-outside-ROI input gives the empty descriptor (x_max - start_x in
every column).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import Value
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from drake_push.sensing.descriptor import (
    DescriptorConfig,
    backproject,
    descriptor_norms,
    edge_pixels,
    edge_vectors,
    proximity_vectors,
    transform_points,
)
from drake_push.sensing.segmentation import (
    CameraModel,
    DepthSegmenter,
    DepthSegmenterConfig,
    LabelSegmenter,
    Segmenter,
)
from drake_push.validation import check_choice, check_finite

SEGMENTERS = ("depth", "label")
EDGE_SOURCES = ("color", "mask", "roi_mask")


def _check_timing(name: str, period: float, offset: float) -> None:
    for key, value in (("period", period), ("offset", offset)):
        check_finite(f"{name}.{key}", value)
    if period <= 0:
        raise ValueError(f"{name}.period must be > 0 s, got {period}")
    if offset < 0:
        raise ValueError(f"{name}.offset must be >= 0 s, got {offset}")


@dataclass
class RgbdDescriptorConfig:
    """How the RGB-D path finds the object's edges."""

    segmenter: str = "depth"
    """"depth" (DepthSegmenter, no labels) or "label" (the simulator's label image)."""
    depth_segmenter: DepthSegmenterConfig = field(default_factory=DepthSegmenterConfig)
    edge_source: str = "roi_mask"
    """Image whose Canny edges are back-projected: "color" (the masked colour image, as in the
    paper; needs rgbd.render_color = true), "mask" (the segmentation mask: the object's outline)
    or "roi_mask" (the mask of the object's pixels inside the ROI: the outline of the object's
    part in the ROI). See the module docstring."""
    canny_low: float = 50.0
    canny_high: float = 150.0
    """cv2.Canny hysteresis thresholds on the grey masked image (any thresholds in (0, 255]
    find a mask's outline)."""
    edge_dilate_px: int = 3
    """Edges are kept within the mask dilated by this many pixels (see `edge_pixels`)."""

    def validate(self) -> "RgbdDescriptorConfig":
        check_choice("rgbd_descriptor.segmenter", self.segmenter, SEGMENTERS)
        self.depth_segmenter.validate()
        check_choice("rgbd_descriptor.edge_source", self.edge_source, EDGE_SOURCES)
        for name in ("canny_low", "canny_high"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"rgbd_descriptor.{name} must be a number >= 0, got {value!r}")
        if self.canny_low > self.canny_high:
            raise ValueError(f"rgbd_descriptor.canny_low must be <= canny_high, got "
                             f"{self.canny_low} > {self.canny_high}")
        if not isinstance(self.edge_dilate_px, int) or self.edge_dilate_px < 0:
            raise ValueError(f"rgbd_descriptor.edge_dilate_px must be an integer >= 0, got "
                             f"{self.edge_dilate_px!r}")
        return self


def _window(mask: np.ndarray, pad: int):
    """(rows, cols) slices of the bounding box of `mask`'s pixels grown by `pad`, or None."""
    import cv2  # imported on use: it adds ~0.1 s to the import of the package

    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0:
        return None
    height, width = mask.shape
    return (slice(max(y - pad, 0), min(y + h + pad, height)),
            slice(max(x - pad, 0), min(x + w + pad, width)))


def rgbd_edge_points(color: np.ndarray, depth: np.ndarray, mask: np.ndarray, K: np.ndarray,
                     X_RC, low: float = 50.0, high: float = 150.0,
                     dilate_px: int = 3) -> np.ndarray:
    """(N, 3) base-frame points (m) of the Canny edges of the masked object.

    `color` is the image whose edges are taken: (H, W, 3|4) RGB(A) or (H, W) grey (for the
    "mask" edge sources, the mask itself as 0 / 255). The mask is eroded by one pixel before
    masking so that the silhouette's edge pixels fall on the object (where the depth is the
    object's), and only edge pixels inside the mask are back-projected. `K` uses pixel-index
    coordinates (`rendering.pixel_intrinsics`); `X_RC` is the optical frame's pose in R. The
    work is done in the mask's bounding box (the result is the full image's).
    """
    import cv2

    mask = np.ascontiguousarray(mask, dtype=bool)
    window = _window(mask, dilate_px + 2)  # Canny's 3 x 3 stencils then see only zeros beyond
    if window is None:
        return np.empty((0, 3))
    sub = mask[window]
    inner = cv2.erode(sub.view(np.uint8), np.ones((3, 3), np.uint8)) > 0
    uv = edge_pixels(np.asarray(color)[window], inner if inner.any() else sub, low, high,
                     dilate_px)
    if len(uv):
        uv = uv[sub[uv[:, 1], uv[:, 0]]]
        uv += [window[1].start, window[0].start]
    return transform_points(X_RC, backproject(depth, uv, K))


def roi_pixels(mask: np.ndarray, depth: np.ndarray, rays_R: np.ndarray, origin_R,
               roi: DescriptorConfig) -> np.ndarray:
    """(H, W) bool: the pixels of `mask` whose back-projection origin_R + depth · ray lies
    strictly inside the ROI box (pixels without depth never do). `rays_R` (H, W, 3) are the
    pixel rays in R scaled to unit optical-axis depth (`CameraModel.rays_R`)."""
    mask = np.ascontiguousarray(mask, dtype=bool)
    out = np.zeros(mask.shape, dtype=bool)
    window = _window(mask, 0)
    if window is None:
        return out
    z = np.asarray(depth)[window]
    rays = rays_R[window]
    inside = mask[window] & (z > 0)
    with np.errstate(invalid="ignore"):
        for axis, lo, hi in ((0, roi.x_min, roi.x_max), (1, roi.y_min, roi.y_max),
                             (2, roi.z_min, roi.z_max)):
            c = z * rays[..., axis]
            c += np.float32(origin_R[axis])  # NaN / inf depths fail both comparisons
            inside &= c > lo
            inside &= c < hi
    out[window] = inside
    return out


def _edge_image(source: str, color, mask: np.ndarray):
    """The image whose Canny edges `rgbd_edge_points` takes for `source`: the colour image, or
    the (clipped) mask as 0 / 255."""
    if source == "color":
        return color
    return np.ascontiguousarray(mask, dtype=bool).view(np.uint8) * np.uint8(255)


def rgbd_frame_edges(segmenter, depth: np.ndarray, camera: CameraModel, rays_R: np.ndarray,
                     descriptor: DescriptorConfig, config: RgbdDescriptorConfig, color=None,
                     label=None) -> tuple[np.ndarray, np.ndarray]:
    """(mask (H, W) bool, edge points (N, 3) in R, m) of one RGB-D frame: the RGB-D path of
    `RgbdDescriptor` (which calls it), as a plain function. Segments the pushed object (the stateful
    `segmenter`, reset on `camera`), keeps the ROI part of the mask for edge source "roi_mask"
    (`rays_R`: `camera.rays_R()` as float32), takes the Canny edges of the colour image (edge
    source "color") or of the mask, and back-projects them with the depth (H, W, m; 0, NaN or
    inf = no depth)."""
    if config.edge_source == "color" and color is None:
        raise ValueError("rgbd_descriptor.edge_source 'color' needs colour images; depth-only "
                         "input works with 'roi_mask' or 'mask'")
    mask = segmenter.segment(color, depth, label)
    edge_mask = mask
    if config.edge_source == "roi_mask":
        edge_mask = roi_pixels(mask, depth, rays_R, camera.X_RC_matrix()[:3, 3], descriptor)
    points = rgbd_edge_points(_edge_image(config.edge_source, color, edge_mask), depth, edge_mask,
                              camera.K, camera.X_RC, config.canny_low, config.canny_high,
                              config.edge_dilate_px)
    return mask, points


def _single_channel(image) -> np.ndarray:
    data = np.asarray(image.data)
    return data[..., 0] if data.ndim == 3 else data


class LidarDescriptor(LeafSystem):
    """The LiDAR path: cloud -> S proximity-vector norms, sampled every `period` seconds.

    .. pydrake_system::

        name: LidarDescriptor
        input_ports:
        - point_cloud
        output_ports:
        - descriptor
        - proximity_end_x

    Input ports:
      point_cloud: Drake PointCloud, xyz in the base frame R (m).
    Output ports (state):
      descriptor: (S,) norms ||P_end_s - P_start_s|| (m).
      proximity_end_x: (S,) x of each P_end_s in R (m; x_max for an empty column): the
        descriptor before the norm, which folds the first cell's front half onto its back half
        (`descriptor.descriptor_norms`), so it keeps which side of the cell centre a point is on.
    """

    def __init__(self, config: DescriptorConfig = DescriptorConfig(), period: float = 0.1,
                 offset: float = 0.0):
        super().__init__()
        self._config = config.validate()
        _check_timing("lidar_descriptor", period, offset)
        self._point_cloud_input = self.DeclareAbstractInputPort("point_cloud",
                                                               Value(PointCloud(0)))
        self._descriptor_state = self.DeclareDiscreteState(config.empty_descriptor())
        self._end_x_state = self.DeclareDiscreteState(np.full(config.S, config.x_max))
        self._descriptor_output = self.DeclareStateOutputPort("descriptor",
                                                             self._descriptor_state)
        self._end_x_output = self.DeclareStateOutputPort("proximity_end_x", self._end_x_state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)

    def get_point_cloud_input_port(self):
        return self._point_cloud_input

    def get_descriptor_output_port(self):
        return self._descriptor_output

    def get_proximity_end_x_output_port(self):
        return self._end_x_output

    def _update(self, context, discrete_state):
        cloud = self._point_cloud_input.Eval(context)
        end_x = proximity_vectors(cloud.xyzs().T, self._config)
        discrete_state.set_value(self._descriptor_state, descriptor_norms(end_x, self._config))
        discrete_state.set_value(self._end_x_state, end_x)


class RgbdDescriptor(LeafSystem):
    """The RGB-D path: segment, edges, back-project -> S norms, sampled every `period` seconds.

    .. pydrake_system::

        name: RgbdDescriptor
        input_ports:
        - color_image (optional)
        - depth_image
        - label_image (optional)
        output_ports:
        - descriptor
        - proximity_end_x
        - mask
        - edge_points

    Input ports:
      color_image: ImageRgba8U (only needed by edge_source "color"; may stay unconnected).
      depth_image: ImageDepth32F, depth along the optical axis (m).
      label_image: ImageLabel16I (only needed by the "label" segmenter; may stay unconnected).
    Output ports (state):
      descriptor: (S,) norms (m), min-x edge point per column.
      proximity_end_x: (S,) that min x per column in R (m; x_max for an empty column), before
        the norm (see LidarDescriptor).
      mask: (H, W) bool numpy mask of the object.
      edge_points: (N, 3) numpy edge points in the base frame R (m).

    `camera` gives the intrinsics and the camera pose in R; `labels` the object's render labels
    (for the "label" segmenter); `exclude_boxes` the robot's own volume (for "depth"). A given
    `segmenter` replaces the one named in `config`. The segmenter's tracking state lives in the
    Context (each new Context starts from a freshly reset copy).
    """

    def __init__(self, camera: CameraModel, descriptor: DescriptorConfig = DescriptorConfig(),
                 config: RgbdDescriptorConfig = RgbdDescriptorConfig(), period: float = 0.1,
                 offset: float = 0.0, labels=None, exclude_boxes=None,
                 segmenter: Segmenter | None = None):
        super().__init__()
        self._descriptor = descriptor.validate()
        self._config = config.validate()
        _check_timing("rgbd_descriptor", period, offset)
        self._camera = camera
        if segmenter is None:
            if config.segmenter == "label":
                if labels is None:
                    raise ValueError("rgbd_descriptor.segmenter 'label' needs the object's "
                                     "render labels (labels=...)")
                segmenter = LabelSegmenter(labels)
            else:
                segmenter = DepthSegmenter(config.depth_segmenter)
        segmenter.reset(camera, descriptor, exclude_boxes)
        w, h = camera.width, camera.height
        self._rays = (camera.rays_R().astype(np.float32) if config.edge_source == "roi_mask"
                      else None)
        self._origin = camera.X_RC_matrix()[:3, 3].copy()
        self._color_image_input = self.DeclareAbstractInputPort("color_image",
                                                               Value(ImageRgba8U(w, h)))
        self._depth_image_input = self.DeclareAbstractInputPort("depth_image",
                                                               Value(ImageDepth32F(w, h)))
        self._label_image_input = self.DeclareAbstractInputPort("label_image",
                                                               Value(ImageLabel16I(w, h)))
        self._descriptor_state = self.DeclareDiscreteState(descriptor.empty_descriptor())
        self._end_x_state = self.DeclareDiscreteState(np.full(descriptor.S, descriptor.x_max))
        self._segmenter_state = self.DeclareAbstractState(Value[object](segmenter))
        self._mask_state = self.DeclareAbstractState(Value[object](np.zeros((h, w), bool)))
        self._edge_state = self.DeclareAbstractState(Value[object](np.empty((0, 3))))
        self._descriptor_output = self.DeclareStateOutputPort("descriptor",
                                                             self._descriptor_state)
        self._end_x_output = self.DeclareStateOutputPort("proximity_end_x", self._end_x_state)
        self._mask_output = self.DeclareStateOutputPort("mask", self._mask_state)
        self._edge_points_output = self.DeclareStateOutputPort("edge_points", self._edge_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)

    def get_color_image_input_port(self):
        return self._color_image_input

    def get_depth_image_input_port(self):
        return self._depth_image_input

    def get_label_image_input_port(self):
        return self._label_image_input

    def get_descriptor_output_port(self):
        return self._descriptor_output

    def get_proximity_end_x_output_port(self):
        return self._end_x_output

    def get_mask_output_port(self):
        return self._mask_output

    def get_edge_points_output_port(self):
        return self._edge_points_output

    def _update(self, context, state):
        cfg = self._config
        depth = _single_channel(self.get_depth_image_input_port().Eval(context))
        color = (np.asarray(self.get_color_image_input_port().Eval(context).data)
                 if self._color_image_input.HasValue(context) else None)
        label = (_single_channel(self.get_label_image_input_port().Eval(context))
                 if self._label_image_input.HasValue(context) else None)
        shape = (self._camera.height, self._camera.width)
        if depth.shape != shape or (color is not None and color.shape[:2] != shape):
            raise ValueError(f"RgbdDescriptor expects {self._camera.width} x "
                             f"{self._camera.height} images, got depth {depth.shape}"
                             + ("" if color is None else f" and colour {color.shape}"))
        if cfg.edge_source == "color" and color is None:
            raise ValueError("rgbd_descriptor.edge_source 'color' needs the colour image: "
                             "connect color_image (rgbd.render_color = true)")
        segmenter = state.get_mutable_abstract_state(self._segmenter_state).get_mutable_value()
        mask, points = rgbd_frame_edges(segmenter, depth, self._camera, self._rays,
                                        self._descriptor, cfg, color, label)
        end_x = edge_vectors(points, self._descriptor)
        discrete = state.get_mutable_discrete_state()
        discrete.set_value(self._descriptor_state, descriptor_norms(end_x, self._descriptor))
        discrete.set_value(self._end_x_state, end_x)
        state.get_mutable_abstract_state(self._mask_state).set_value(mask)
        state.get_mutable_abstract_state(self._edge_state).set_value(points)

"""The LiDAR emulation's geometry, as plain numpy: beam directions, which beams cross the
coverage box, the pinhole cameras fitted to them, the per-beam pixel lookup and the sampling of
the depth renders along the beams (`drake_push.sensing.lidar` renders and uses them).

Sampling: where the 4 x 4 pixels around a beam lie on one smooth surface (the inverse depth,
affine in the pixel coordinates on any plane, has no second difference there), 1/depth is
interpolated bilinearly, which is exact on planes however oblique. Elsewhere — silhouettes,
creases, grazing faces — the nearest pixel is used and the return is placed on that pixel's own
ray (at most half a pixel, 0.25° by default, from the beam), so every return lies on a rendered
surface and no "flying" points are invented between a foreground edge and the background. The
price is that a beam grazing a silhouette may hit or miss it half a pixel early; a descriptor
column that holds only such a sliver of the object can then differ by a cell from an ideal ray
cast (see `tests/test_lidar.py`).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.sensors import CameraInfo

from drake_push.sensing.rendering import RENDER_PIXEL_OFFSET, points_in_boxes

SMOOTH_TOLERANCE = 0.02
"""Largest second difference of inverse depth, relative to the inverse depth, across the 4 x 4
pixels around a beam for which the depth is interpolated (else the nearest pixel is used)."""
INTERPOLATIONS = ("bilinear", "nearest")


def beam_directions(elevations_deg, columns: int) -> np.ndarray:
    """(B, C, 3) unit beam directions in L for B elevations (deg) and C columns; column 0 points
    along +x and azimuth grows counter-clockwise (towards +y)."""
    el = np.radians(np.asarray(elevations_deg, dtype=float))[:, None]
    az = (2.0 * np.pi / columns) * np.arange(columns)[None, :]
    az = np.where(az > np.pi, az - 2.0 * np.pi, az)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                     np.sin(el) * np.ones_like(az)], axis=-1)


def ray_box_entry(origin: np.ndarray, dirs: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: (t_in, t_out) distances at which rays origin + t·dirs enter and leave the box
    [lo, hi]; a ray misses when t_out < max(t_in, 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t1 = (np.asarray(lo, float) - origin) * inv
        t2 = (np.asarray(hi, float) - origin) * inv
    t_near = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
    t_far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
    return t_near.max(axis=-1), t_far.min(axis=-1)


def beams_through_box(origin: np.ndarray, dirs: np.ndarray, lo, hi,
                      min_range: float, max_range: float) -> np.ndarray:
    """(N,) bool: rays that cross the box [lo, hi] within [min_range, max_range] of the origin."""
    t_in, t_out = ray_box_entry(origin, dirs, lo, hi)
    return (t_out >= np.maximum(t_in, min_range)) & (np.maximum(t_in, 0.0) <= max_range)


@dataclass
class LidarCamera:
    """One pinhole depth camera of the emulation: optical frame C posed in L (Drake's camera
    convention: x right, y down, z along the optical axis) and its pixel grid."""

    X_LC: RigidTransform
    width: int
    height: int
    focal_x: float
    focal_y: float
    cx: float
    cy: float

    def info(self) -> CameraInfo:
        return CameraInfo(self.width, self.height, self.focal_x, self.focal_y, self.cx, self.cy)


def _camera_rotation(axis: np.ndarray) -> RotationMatrix:
    z = axis / np.linalg.norm(axis)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return RotationMatrix(np.column_stack([x, np.cross(z, x), z]))


def fit_cameras(dirs_L: np.ndarray, pixel_pitch_deg: float, max_sector_deg: float,
                margin_px: int = 3, vertical_pitch_deg: float | None = None
                ) -> tuple[list[LidarCamera], np.ndarray]:
    """Cameras whose images contain every beam of `dirs_L` (N, 3), and (N,) the camera of each.

    The beams are split into ceil(azimuth span / max_sector_deg) equal azimuth sectors; each
    sector's camera looks along the mean of its beams and its image is the bounding box of their
    projections plus `margin_px` (grown to the largest camera's size, so that all images have
    one size), at `pixel_pitch_deg` per pixel column and `vertical_pitch_deg` (default: the
    same) per pixel row at the image centre. Image rows run along the beam elevations (the
    camera's x axis is horizontal in L).
    """
    if len(dirs_L) == 0:
        raise ValueError("no LiDAR beam passes through the coverage box: check lidar.mount "
                         "and lidar.coverage")
    mean = dirs_L.mean(axis=0)
    az0 = math.atan2(mean[1], mean[0])
    az = np.arctan2(dirs_L[:, 1], dirs_L[:, 0]) - az0
    az = (az + np.pi) % (2.0 * np.pi) - np.pi
    lo, hi = az.min(), az.max()
    count = max(1, math.ceil((hi - lo) / math.radians(max_sector_deg) - 1e-9))
    sector = np.minimum(((az - lo) / max(hi - lo, 1e-12) * count).astype(int), count - 1)
    fx = 1.0 / math.tan(math.radians(pixel_pitch_deg))
    fy = 1.0 / math.tan(math.radians(vertical_pitch_deg or pixel_pitch_deg))
    cameras = []
    owner = np.empty(len(dirs_L), dtype=int)
    for k in range(count):
        members = np.flatnonzero(sector == k)
        if members.size == 0:
            continue
        R_LC = _camera_rotation(dirs_L[members].mean(axis=0))
        d_C = dirs_L[members] @ R_LC.matrix()
        if d_C[:, 2].min() < math.cos(math.radians(75.0)):
            raise ValueError(
                f"a LiDAR camera sector spans more than 150 deg; lower lidar.max_sector_deg "
                f"(now {max_sector_deg}) or narrow lidar.coverage")
        u, v = d_C[:, 0] / d_C[:, 2], d_C[:, 1] / d_C[:, 2]
        cx = margin_px - u.min() * fx
        cy = margin_px - v.min() * fy
        width = int(math.ceil((u.max() - u.min()) * fx)) + 2 * margin_px + 1
        height = int(math.ceil((v.max() - v.min()) * fy)) + 2 * margin_px + 1
        owner[members] = len(cameras)
        cameras.append(LidarCamera(RigidTransform(R_LC, np.zeros(3)), width, height, fx, fy,
                                   cx, cy))
    # One image size for all cameras (the extra pixels split between the two sides): the
    # renderer then never resizes its window between the cameras of a frame (~0.1 ms each).
    width = max(cam.width for cam in cameras)
    height = max(cam.height for cam in cameras)
    for cam in cameras:
        cam.cx += (width - cam.width) // 2
        cam.cy += (height - cam.height) // 2
        cam.width, cam.height = width, height
    return cameras, owner


@dataclass
class BeamLookup:
    """Precomputed sampling of the depth renders for the emulated beams.

    Indices are into the concatenation of the cameras' flattened depth images. All directions
    are unit vectors in R; `origin` is the LiDAR origin in R.
    """

    origin: np.ndarray
    beam_dir: np.ndarray        # (N, 3) true beam directions
    beam_scale: np.ndarray      # (N,) 1 / cos(beam, optical axis)
    corner_weight: np.ndarray   # (4, N) bilinear weights of the beam's 2 x 2 pixel block
    line_index: np.ndarray      # (4, 4, N) two rows and two columns of 4 pixels through them
    pixel_index: np.ndarray     # (N,) nearest pixel
    pixel_dir: np.ndarray       # (N, 3) ray through the nearest pixel's centre
    pixel_scale: np.ndarray     # (N,) 1 / cos(pixel ray, optical axis)

    def __post_init__(self):
        self.corner_weight32 = self.corner_weight.astype(np.float32)
        # (2N, 3): row n is beam n's direction, row N + n its nearest pixel's ray, so a frame
        # gathers each return's direction in one take (`returns`).
        self.ray_dir = np.concatenate([self.beam_dir, self.pixel_dir])
        # (3N,): the origin once per beam, as flattened (N, 3) rows.
        self.origin_rows = np.tile(self.origin, self.size)

    def returns(self, beams: np.ndarray, ranges: np.ndarray, smooth: np.ndarray
                ) -> np.ndarray:
        """(K, 3) points in R (m) of the beams `beams` (K,) at `ranges` (N,) (m) from `origin`:
        along the beam where `smooth` (N,) holds for it, else along its nearest pixel's ray.

        origin + range * direction, evaluated as such in float64, on the flattened rows (numpy
        broadcasts over a trailing axis of 3 several times slower)."""
        points = self.ray_dir.take(np.where(smooth.take(beams), beams, beams + self.size),
                                   axis=0)
        flat = points.reshape(-1)
        flat *= np.repeat(ranges.take(beams), 3)
        flat += self.origin_rows[:flat.size]
        return points

    @property
    def size(self) -> int:
        return len(self.beam_dir)


def build_lookup(dirs_L: np.ndarray, cameras: list[LidarCamera], owner: np.ndarray,
                 X_RL: RigidTransform) -> BeamLookup:
    """The BeamLookup of beams `dirs_L` (N, 3), beam n seen by camera `owner[n]`."""
    n = len(dirs_L)
    corner_weight = np.empty((4, n))
    line_index = np.empty((4, 4, n), dtype=np.intp)
    pixel_index = np.empty(n, dtype=np.intp)
    pixel_dir_L = np.empty((n, 3))
    beam_scale = np.empty(n)
    pixel_scale = np.empty(n)
    start = 0
    for k, cam in enumerate(cameras):
        members = np.flatnonzero(owner == k)
        R_LC = cam.X_LC.rotation().matrix()
        d_C = dirs_L[members] @ R_LC
        # Continuous pixel-index coordinates: RenderEngineVtk draws pixel (i, j) along the ray
        # through (i + RENDER_PIXEL_OFFSET, j + RENDER_PIXEL_OFFSET) of the camera's K.
        cx, cy = cam.cx - RENDER_PIXEL_OFFSET, cam.cy - RENDER_PIXEL_OFFSET
        u = cx + cam.focal_x * d_C[:, 0] / d_C[:, 2]
        v = cy + cam.focal_y * d_C[:, 1] / d_C[:, 2]
        beam_scale[members] = 1.0 / d_C[:, 2]
        i0 = np.clip(np.floor(u).astype(np.intp), 1, cam.width - 3)
        j0 = np.clip(np.floor(v).astype(np.intp), 1, cam.height - 3)
        a, b = u - i0, v - j0
        corner_weight[:, members] = np.stack(
            [(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b])
        steps = np.arange(-1, 3)[:, None]
        for row in range(2):
            line_index[row][:, members] = start + (j0 + row) * cam.width + i0 + steps
            line_index[2 + row][:, members] = start + (j0 + steps) * cam.width + i0 + row
        i = np.clip(np.rint(u).astype(np.intp), 0, cam.width - 1)
        j = np.clip(np.rint(v).astype(np.intp), 0, cam.height - 1)
        pixel_index[members] = start + j * cam.width + i
        ray_C = np.column_stack([(i - cx) / cam.focal_x, (j - cy) / cam.focal_y,
                                 np.ones(len(i))])
        pixel_scale[members] = np.linalg.norm(ray_C, axis=1)
        pixel_dir_L[members] = (ray_C / pixel_scale[members][:, None]) @ R_LC.T
        start += cam.width * cam.height
    R_RL = X_RL.rotation().matrix()
    return BeamLookup(origin=X_RL.translation().copy(), beam_dir=dirs_L @ R_RL.T,
                      beam_scale=beam_scale,
                      corner_weight=corner_weight, line_index=line_index,
                      pixel_index=pixel_index,
                      pixel_dir=pixel_dir_L @ R_RL.T, pixel_scale=pixel_scale)


def sample_ranges(depth_flat: np.ndarray, lookup: BeamLookup, interpolation: str = "bilinear"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(N,) ranges (m; inf where there is no return) and (N, 3) directions in R of the beams,
    from the concatenated flattened depth renders (m; 0 or inf where there is nothing)."""
    ranges, smooth = sample_beam_ranges(depth_flat, lookup, interpolation)
    return ranges, np.where(smooth[:, None], lookup.beam_dir, lookup.pixel_dir)


def sample_beam_ranges(depth_flat: np.ndarray, lookup: BeamLookup, interpolation: str
            ) -> tuple[np.ndarray, np.ndarray]:
    """(N,) ranges (m; inf where there is no return) and (N,) bool: which beams were
    interpolated (their return lies along the beam; the others' along their nearest pixel's
    ray)."""
    near = depth_flat.take(lookup.pixel_index)
    # No return where the depth is 0 (or NaN); an inf depth gives an inf range by itself.
    ranges = np.where(near > 0, near * lookup.pixel_scale, np.inf)
    if interpolation != "bilinear":
        return ranges, np.zeros(len(ranges), dtype=bool)
    # One smooth surface around the beam: the inverse depth, which is affine in the pixel
    # coordinates on a plane, has (almost) no second difference along the two rows and two
    # columns of four pixels through the beam's 2 x 2 block. There 1/depth is interpolated
    # bilinearly (exact on planes, however oblique). A pixel without depth (0: inverse inf;
    # inf: inverse 0, excluded by level > 0 in the block and else making the second
    # difference inf or NaN) is never smooth. Float32 throughout, like the depth images. The
    # inverse of the whole image costs less than that of the 16 pixels gathered per beam.
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.reciprocal(depth_flat).take(lookup.line_index)
        curvature = inverse[:, :-2] + inverse[:, 2:]
        curvature -= inverse[:, 1:-1]
        curvature -= inverse[:, 1:-1]
        np.abs(curvature, out=curvature)
        level = inverse[:2, 1:3].min(axis=(0, 1))  # the 2 x 2 block (the columns repeat it)
        smooth = level > 0
        smooth &= curvature.max(axis=(0, 1)) <= np.float32(SMOOTH_TOLERANCE) * level
        w = lookup.corner_weight32
        blend = w[0] * inverse[0, 1]
        blend += w[1] * inverse[0, 2]
        blend += w[2] * inverse[1, 1]
        blend += w[3] * inverse[1, 2]
        blended = lookup.beam_scale / blend
    return np.where(smooth, blended, ranges), smooth


def lidar_points(ranges: np.ndarray, dirs: np.ndarray, origin: np.ndarray, min_range: float,
                 max_range: float, noise: np.ndarray | None = None,
                 self_filter_boxes: np.ndarray | None = None) -> np.ndarray:
    """(K, 3) returns in R: the finite `ranges` (N,) along `dirs` (N, 3) from `origin`, minus the
    self-returns inside `self_filter_boxes` (checked before noise), plus `noise` (N,) (m) along
    the beam, kept where the noisy range is within [min_range, max_range]."""
    keep = np.isfinite(ranges)
    if noise is not None:
        noise = noise[keep]
    ranges, dirs = ranges[keep], dirs[keep]
    points = origin + ranges[:, None] * dirs
    if self_filter_boxes is not None and len(self_filter_boxes):
        own = points_in_boxes(points, self_filter_boxes)
        if own.any():
            ranges, dirs, points = ranges[~own], dirs[~own], points[~own]
            noise = None if noise is None else noise[~own]
    if noise is not None:
        ranges = ranges + noise
        points = points + noise[:, None] * dirs
    ok = (ranges >= min_range) & (ranges <= max_range)
    return points if ok.all() else points[ok]


def to_point_cloud(points: np.ndarray) -> PointCloud:
    """A Drake PointCloud (xyz, float32) holding the (N, 3) points."""
    cloud = PointCloud(len(points))
    if len(points):
        cloud.mutable_xyzs()[:] = np.asarray(points, dtype=np.float32).T
    return cloud


def fill_point_cloud(cloud: PointCloud, points: np.ndarray) -> None:
    """Makes `cloud` (xyz only) hold the (N, 3) points, in place: the same float32 values as
    `to_point_cloud(points)`, without a new cloud. Drake stores xyz as a column-major 3 x N
    matrix, so its (N, 3) transpose is C-ordered and takes the rows as they are."""
    cloud.resize(len(points))
    if len(points):
        cloud.mutable_xyzs().T[:] = points

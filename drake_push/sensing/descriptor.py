"""Proximity-vector descriptor: point clouds in the base frame R -> S norms.

Frame R: origin at the centre of the robot's top plate, 0.50 m above the floor, x forward,
y left, z up; the front bumper face is at x = 0.30 m, the start of the ROI. All lengths in m.

LiDAR path (paper, "Preprocessing LiDAR Sensor Data"): ROI filter, bird's-eye projection,
an M x S voxel grid V_{m,s} (cell m along x, column s along y) and, per column, the mean x of
the points in the nearest occupied cell. RGB-D path ("Processing RGB-D Camera Data"): Canny
edges of the segmented object, back-projected with the depth and intrinsics, transformed into
R, then per column the minimum x. Either way the descriptor is ||P_end_s - P_start_s|| with
P_start_s the centre of the column's first cell, and an empty column reads x_max.

Cell edges are half-open, a_m <= x < a_{m+1}: a point on an edge belongs to the higher cell.

Bad clouds, the same in every function that takes one (`roi_filter`, `voxel_occupancy`,
`proximity_vectors`, `proximity_descriptor`, `edge_vectors`, `edge_descriptor`): points with
a NaN or inf coordinate are dropped (they lie in no cell; a Drake PointCloud marks missing
returns that way) and a cloud with no point in the ROI, N = 0 included, gives the empty
descriptor (`DescriptorConfig.empty_descriptor`, every column x_max), an all-zero occupancy
and an empty ROI: a degraded result, not an error. Anything but an (N, 3) array of numbers (or
a PointCloud) is a ValueError naming the shape it got
(`transform_points` checks the shape too but passes NaN rows through).
"""

import functools
import math
from dataclasses import dataclass, fields

import numpy as np

# Index tolerance, in cells: edges such as 0.36 are not exact in binary, and
# (0.36 - 0.30) / 0.02 = 2.9999999999999996 must still land in cell 3.
_EDGE_TOL = 1e-9


@dataclass
class DescriptorConfig:
    """ROI bounds (strict) and voxel cell sizes in the base frame R, in m.

    Plain float fields so that pydrake.common.yaml.yaml_load_typed can load it.
    """

    x_min: float = 0.30
    x_max: float = 0.62
    y_min: float = -0.30
    y_max: float = 0.30
    z_min: float = -0.40
    z_max: float = 0.50
    g_x: float = 0.02
    g_y: float = 0.05

    @property
    def M(self) -> int:
        """Number of cells along x (rows of the voxel grid)."""
        return int(round((self.x_max - self.x_min) / self.g_x))

    @property
    def S(self) -> int:
        """Number of columns along y (length of the descriptor)."""
        return int(round((self.y_max - self.y_min) / self.g_y))

    @property
    def start_x(self) -> float:
        """x of every P_start_s: the centre of the first cell."""
        return self.x_min + 0.5 * self.g_x

    def column_centers_y(self) -> np.ndarray:
        """(S,) y of each column centre (= P_start_s,y), in m."""
        return self.y_min + self.g_y * (np.arange(self.S) + 0.5)

    def validate(self) -> "DescriptorConfig":
        """Raise ValueError naming the first bad field; return self when valid."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"DescriptorConfig.{f.name} must be a finite number, got {value!r}")
        for axis in "xyz":
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not lo < hi:
                raise ValueError(
                    f"DescriptorConfig.{axis}_min must be < {axis}_max, got "
                    f"{axis}_min={lo} and {axis}_max={hi}"
                )
        for axis in "xy":
            g = getattr(self, f"g_{axis}")
            if not g > 0:
                raise ValueError(f"DescriptorConfig.g_{axis} must be > 0, got {g}")
            span = getattr(self, f"{axis}_max") - getattr(self, f"{axis}_min")
            ratio = span / g
            if abs(ratio - round(ratio)) > 1e-6:
                raise ValueError(
                    f"DescriptorConfig.g_{axis}={g} must divide {axis}_max - {axis}_min = {span:g} "
                    f"into a whole number of cells, got {ratio:g}"
                )
        return self

    def empty_descriptor(self) -> np.ndarray:
        """(S,) norms when every column is empty: x_max - start_x each."""
        return np.full(self.S, self.x_max - self.start_x)


def _config(cfg: DescriptorConfig | None) -> DescriptorConfig:
    return DescriptorConfig() if cfg is None else cfg


def _not_numeric(points) -> ValueError:
    return ValueError(f"points must have shape (N, 3) and hold numbers, got a "
                      f"{type(points).__name__} that is ragged or not numeric")


def _as_points(points) -> np.ndarray:
    """(N, 3) float array from an array-like or a Drake PointCloud (xyzs() is 3 x N)."""
    if hasattr(points, "xyzs"):
        points = points.xyzs().T
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise _not_numeric(points) from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {arr.shape}")
    return arr


def _columns(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, z views (float32 or float64, any strides, no copy) of an (N, 3) array-like or a
    Drake PointCloud (whose xyzs() is 3 x N float32)."""
    if hasattr(points, "xyzs"):
        xyz = np.asarray(points.xyzs())
        if xyz.ndim != 2 or xyz.shape[0] != 3:
            raise ValueError(f"points.xyzs() must have shape (3, N), got {xyz.shape}")
        return xyz[0], xyz[1], xyz[2]
    try:
        arr = np.asarray(points)
        if arr.dtype != np.float32 and arr.dtype != np.float64:
            arr = arr.astype(float)
    except (TypeError, ValueError):
        raise _not_numeric(points) from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {arr.shape}")
    return arr[:, 0], arr[:, 1], arr[:, 2]


@functools.lru_cache(maxsize=64)
def _float32_bounds(bounds: tuple) -> tuple:
    """Float32 thresholds for (lo, hi, lo, hi, ...) float64 bounds such that, for every float32
    v, v > lo32 <=> v > lo and v < hi32 <=> v < hi exactly: float32 input is then compared
    without a float64 copy and with float64 semantics."""
    out = []
    with np.errstate(over="ignore"):
        for k, value in enumerate(bounds):
            t = np.float32(value)
            if k % 2 == 0 and float(t) > value:  # lower bound: the largest float32 <= value
                t = np.nextafter(t, np.float32(-np.inf))
            elif k % 2 == 1 and float(t) < value:  # upper bound: the smallest float32 >= value
                t = np.nextafter(t, np.float32(np.inf))
            out.append(t)
    return tuple(out)


def _roi_xy(points, cfg: DescriptorConfig) -> tuple[np.ndarray, np.ndarray]:
    """float64 x and y (contiguous) of the points strictly inside the ROI; drops NaN / inf.

    Two stages, so that only the x column of the whole cloud is read contiguously: the x test
    (which rejects most of a LiDAR scan), then the y and z tests on the points that pass it.
    Float32 input is compared in float32 against thresholds with float64 semantics.
    """
    x, y, z = _columns(points)
    bounds = (cfg.x_min, cfg.x_max, cfg.y_min, cfg.y_max, cfg.z_min, cfg.z_max)
    if x.dtype == np.float32:
        bounds = _float32_bounds(bounds)
    x = np.ascontiguousarray(x)  # one strided copy of x: the comparisons then run contiguous
    # NaN and +-inf fail the strict comparisons, so they are dropped here.
    mask = x > bounds[0]
    mask &= x < bounds[1]
    x, y, z = x[mask], y[mask], z[mask]
    mask = y > bounds[2]
    mask &= y < bounds[3]
    mask &= z > bounds[4]
    mask &= z < bounds[5]
    x, y = x[mask], y[mask]
    if x.dtype == np.float32:
        x, y = x.astype(float), y.astype(float)
    return x, y


def _cell_indices(x: np.ndarray, y: np.ndarray, cfg: DescriptorConfig):
    """Cell m = floor((x - x_min)/g_x) and column s = floor((y - y_min)/g_y), clipped, for
    points strictly inside the ROI (so the quotients are positive and truncation is floor)."""
    m = x - cfg.x_min
    m /= cfg.g_x
    m += _EDGE_TOL
    m = m.astype(np.intp)
    s = y - cfg.y_min
    s /= cfg.g_y
    s += _EDGE_TOL
    s = s.astype(np.intp)
    np.minimum(m, cfg.M - 1, out=m)
    np.minimum(s, cfg.S - 1, out=s)
    return m, s


def roi_filter(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(K, 3) points of an (N, 3) base-frame cloud strictly inside the ROI (m).

    Rows with NaN or inf are dropped; N = 0 is allowed. Raises ValueError on any other shape.
    """
    cfg = _config(cfg)
    pts = _as_points(points)
    x, y, z = pts.T
    with np.errstate(invalid="ignore"):
        mask = (
            (x > cfg.x_min) & (x < cfg.x_max)
            & (y > cfg.y_min) & (y < cfg.y_max)
            & (z > cfg.z_min) & (z < cfg.z_max)
        )
    return pts[mask]


def voxel_occupancy(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(M, S) int point counts of the voxel grid V_{m,s} for an (N, 3) base-frame cloud (NaN /
    inf rows dropped; no point in the ROI: all zeros)."""
    cfg = _config(cfg)
    m, s = _cell_indices(*_roi_xy(points, cfg), cfg)
    counts = np.bincount(m * cfg.S + s, minlength=cfg.M * cfg.S)
    return counts.reshape(cfg.M, cfg.S)


def proximity_vectors(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(S,) end x of each proximity vector, in R (m).

    Mean x of the points in the nearest occupied cell of column s, or x_max if the column is empty.
    """
    cfg = _config(cfg)
    x, y = _roi_xy(points, cfg)
    M, S = cfg.M, cfg.S
    if x.size == 0:
        return np.full(S, cfg.x_max)
    m, key = _cell_indices(x, y, cfg)
    key *= M
    key += m  # s * M + m: column-major, so each column's cells are one contiguous row
    counts = np.bincount(key, minlength=M * S)
    sums = np.bincount(key, weights=x, minlength=M * S)
    nearest = (counts.reshape(S, M) > 0).argmax(axis=1)  # first occupied cell of each column
    nearest += _column_starts(M, S)
    n = counts[nearest]
    return np.where(n > 0, sums[nearest] / np.maximum(n, 1), cfg.x_max)


@functools.lru_cache(maxsize=16)
def _column_starts(M: int, S: int) -> np.ndarray:
    starts = np.arange(S) * M
    starts.flags.writeable = False
    return starts


def descriptor_norms(end_x, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(S,) norms ||P_end_s - P_start_s|| (m) of the (S,) end x of the proximity vectors
    (`proximity_vectors`, `edge_vectors`).

    P_end and P_start share y and z, so the norm is |end_x - start_x|: it differs from
    end_x - start_x only for points in the first half of the first cell (x < 0.31 m), where it
    folds a point 4 mm in front of the face (x = 0.304) onto one 16 mm in front (0.316): both
    read 6 mm."""
    return np.abs(np.asarray(end_x, dtype=float) - _config(cfg).start_x)


def proximity_descriptor(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(S,) norms ||P_end_s - P_start_s|| (m) of an (N, 3) base-frame LiDAR cloud (LiDAR path).

    NaN / inf rows are dropped; no point in the ROI gives `cfg.empty_descriptor()`; another
    shape is a ValueError."""
    cfg = _config(cfg)
    return descriptor_norms(proximity_vectors(points, cfg), cfg)


def edge_vectors(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(S,) end x per column for the RGB-D path: min x of the ROI points in column s, else x_max."""
    cfg = _config(cfg)
    x, y = _roi_xy(points, cfg)
    end_x = np.full(cfg.S, cfg.x_max)
    if x.size:
        _, s = _cell_indices(x, y, cfg)
        np.minimum.at(end_x, s, x)
    return end_x


def edge_descriptor(points, cfg: DescriptorConfig | None = None) -> np.ndarray:
    """(S,) norms (m) from (N, 3) base-frame edge points: end x = min x per column (RGB-D path).

    NaN / inf rows are dropped; no point in the ROI gives `cfg.empty_descriptor()`; another
    shape is a ValueError."""
    cfg = _config(cfg)
    return descriptor_norms(edge_vectors(points, cfg), cfg)


def edge_pixels(rgb_or_gray, mask, low: float = 50, high: float = 150, dilate_px: int = 3) -> np.ndarray:
    """(N, 2) int (u, v) = (column, row) pixels of the Canny edges of the masked object.

    As in the paper the image is masked first (so the silhouette always yields edges), then
    cv2.Canny(low, high) runs, and edges are kept within the mask dilated by `dilate_px`.
    `rgb_or_gray` is (H, W) or (H, W, 3|4) RGB(A); `mask` is (H, W), nonzero on the object.
    """
    import cv2

    img = np.asarray(rgb_or_gray)
    if img.ndim == 3:
        img = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY)
    if img.ndim != 2:
        raise ValueError(f"image must have shape (H, W) or (H, W, 3|4), got {np.shape(rgb_or_gray)}")
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    mask = np.asarray(mask).astype(bool)
    if mask.shape != img.shape:
        raise ValueError(f"mask must have the image's shape {img.shape}, got {mask.shape}")
    edges = cv2.Canny(np.where(mask, img, 0).astype(np.uint8), low, high)
    if dilate_px > 0:
        kernel = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)
        keep = cv2.dilate(mask.astype(np.uint8), kernel) > 0
    else:
        keep = mask
    v, u = np.nonzero((edges > 0) & keep)
    return np.column_stack([u, v])


def backproject(depth, pixels_uv, K) -> np.ndarray:
    """(K, 3) camera-frame points (m) of pixels (u, v) with pinhole intrinsics K (3 x 3).

    depth is (H, W) in m (Drake's depth image squeezes to this). Camera frame: x right, y down,
    z along the optical axis. Pixels whose depth is <= 0, NaN or inf are dropped. Only the
    depths of the given pixels are read (and converted to float64).
    """
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must have shape (H, W), got {depth.shape}")
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"K must have shape (3, 3), got {K.shape}")
    uv = np.asarray(pixels_uv)
    if uv.size == 0:
        return np.empty((0, 3))
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"pixels_uv must have shape (N, 2), got {uv.shape}")
    u, v = uv[:, 0], uv[:, 1]
    h, w = depth.shape
    if u.min() < 0 or v.min() < 0 or u.max() >= w or v.max() >= h:
        raise ValueError(f"pixels_uv must lie inside the {w} x {h} image")
    z = depth[v.astype(np.intp), u.astype(np.intp)].astype(float)
    ok = np.isfinite(z) & (z > 0)
    if not ok.all():
        u, v, z = u[ok], v[ok], z[ok]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.column_stack([z * (u - cx) / fx, z * (v - cy) / fy, z])


def transform_points(X_RC, points) -> np.ndarray:
    """(N, 3) points p_R = X_RC p_C; X_RC is a 4 x 4 matrix or a pydrake RigidTransform."""
    if hasattr(X_RC, "GetAsMatrix4"):
        X_RC = X_RC.GetAsMatrix4()
    T = np.asarray(X_RC, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"X_RC must be a RigidTransform or have shape (4, 4), got {T.shape}")
    pts = _as_points(points)
    return pts @ T[:3, :3].T + T[:3, 3]

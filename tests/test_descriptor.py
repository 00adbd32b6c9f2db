"""Tests of drake_push.sensing.descriptor against geometry known in closed form.

Default config: ROI x (0.30, 0.62), y (-0.30, 0.30), z (-0.40, 0.50); cells 0.02 x 0.05 m
-> M = 16, S = 12; P_start x = 0.31; an empty column reads 0.62 - 0.31 = 0.31.
"""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_push.sensing.descriptor import (
    DescriptorConfig,
    backproject,
    edge_descriptor,
    edge_pixels,
    proximity_descriptor,
    proximity_vectors,
    roi_filter,
    transform_points,
    voxel_occupancy,
)

CFG = DescriptorConfig()
EMPTY = 0.31
Z_LEVELS = np.linspace(-0.39, 0.45, 8)


def _extrude(xy, z_levels=Z_LEVELS):
    """(N*Z, 3) points: each (x, y) repeated at every z level."""
    xy = np.asarray(xy, dtype=float)
    z = np.repeat(z_levels, len(xy))
    return np.column_stack([np.tile(xy, (len(z_levels), 1)), z])


def _box_face(x=0.45, y_lo=-0.2, y_hi=0.2, n=400):
    """Dense plane x = const, y strictly inside [y_lo, y_hi), z from -0.4 to 0.2."""
    y = y_lo + (np.arange(n) + 0.5) * (y_hi - y_lo) / n
    z = np.linspace(-0.4, 0.2, 31)[1:]  # z = -0.4 lies on the (strict) ROI bound
    return _extrude(np.column_stack([np.full(n, x), y]), z)


def _clip_segment(p0, p1, lo, hi):
    """Liang-Barsky: the part of segment p0->p1 inside the box [lo, hi) (2-D), or None."""
    d = p1 - p0
    t0, t1 = 0.0, 1.0
    for k in range(2):
        if abs(d[k]) < 1e-15:
            if not lo[k] <= p0[k] < hi[k]:
                return None
            continue
        ta, tb = sorted(((lo[k] - p0[k]) / d[k], (hi[k] - p0[k]) / d[k]))
        t0, t1 = max(t0, ta), min(t1, tb)
    if t1 - t0 <= 1e-12:
        return None
    return p0 + t0 * d, p0 + t1 * d


def _analytic_polygon_end_x(vertices, cfg=CFG):
    """Per column: arc-length mean x of the polygon's boundary in the nearest occupied cell."""
    verts = np.asarray(vertices, dtype=float)
    edges = list(zip(verts, np.roll(verts, -1, axis=0)))
    out = np.full(cfg.S, cfg.x_max)
    for s in range(cfg.S):
        for m in range(cfg.M):
            lo = np.array([cfg.x_min + m * cfg.g_x, cfg.y_min + s * cfg.g_y])
            hi = lo + [cfg.g_x, cfg.g_y]
            pieces = [c for c in (_clip_segment(a, b, lo, hi) for a, b in edges) if c]
            length = sum(np.linalg.norm(q1 - q0) for q0, q1 in pieces)
            if length > 1e-9:
                out[s] = sum(np.linalg.norm(q1 - q0) * 0.5 * (q0[0] + q1[0]) for q0, q1 in pieces) / length
                break
    return out


def _sample_polygon(vertices, step=2e-4):
    """Boundary points of a closed polygon, uniform in arc length."""
    verts = np.asarray(vertices, dtype=float)
    out = []
    for a, b in zip(verts, np.roll(verts, -1, axis=0)):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        t = (np.arange(n) + 0.5) / n
        out.append(a + t[:, None] * (b - a))
    return np.vstack(out)


def _rotated_square(center, side, angle):
    c, s = math.cos(angle), math.sin(angle)
    half = side / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    return half @ np.array([[c, s], [-s, c]]) + center


def _reference_end_x(points, cfg=CFG):
    """Per-point loop straight from the paper's equations (no shared code with the module)."""
    cells = {}
    for x, y, z in np.asarray(points, dtype=float):
        if not (cfg.x_min < x < cfg.x_max and cfg.y_min < y < cfg.y_max and cfg.z_min < z < cfg.z_max):
            continue
        m = min(int(math.floor(round((x - cfg.x_min) / cfg.g_x, 9))), cfg.M - 1)
        s = min(int(math.floor(round((y - cfg.y_min) / cfg.g_y, 9))), cfg.S - 1)
        cells.setdefault((m, s), []).append(x)
    out = np.full(cfg.S, cfg.x_max)
    for s in range(cfg.S):
        ms = [m for (m, ss) in cells if ss == s]
        if ms:
            out[s] = np.mean(cells[(min(ms), s)])
    return out


def _roi_min_x_per_column(pts):
    """Per column: min x of the ROI points (x_max if none), by a plain loop over columns."""
    inside = roi_filter(pts, CFG)
    s = np.floor((inside[:, 1] + 0.30) / 0.05 + 1e-9).astype(int)
    out = np.full(12, 0.62)
    for k in range(12):
        if np.any(s == k):
            out[k] = inside[s == k, 0].min()
    return out


# --- DescriptorConfig -------------------------------------------------------------------------


def test_config_defaults_dimensions_and_empty_descriptor():
    assert (CFG.M, CFG.S) == (16, 12)
    assert CFG.start_x == pytest.approx(0.31)
    np.testing.assert_allclose(CFG.empty_descriptor(), np.full(12, EMPTY), atol=1e-12)
    np.testing.assert_allclose(CFG.column_centers_y(), -0.275 + 0.05 * np.arange(12))
    assert CFG.validate() is CFG


def test_config_dimensions_survive_float_error():
    # 0.1 + 0.2 - 0.0 = 0.30000000000000004: a plain int() of the ratio would give 15 / 2.
    cfg = DescriptorConfig(x_min=0.0, x_max=0.1 + 0.22, g_x=0.02, y_min=0.0, y_max=0.1 + 0.2, g_y=0.1)
    assert (cfg.M, cfg.S) == (16, 3)
    cfg.validate()


@pytest.mark.parametrize(
    "overrides, pattern",
    [
        (dict(x_min=0.7), r"x_min must be < x_max"),
        (dict(y_min=0.3), r"y_min must be < y_max"),
        (dict(z_max=-0.5), r"z_min must be < z_max"),
        (dict(g_x=0.0), r"g_x must be > 0"),
        (dict(g_y=-0.05), r"g_y must be > 0"),
        (dict(g_x=0.03), r"g_x=0.03 must divide x_max - x_min = 0.32 into a whole number"),
        (dict(g_y=0.07), r"g_y=0.07 must divide y_max - y_min = 0.6 into a whole number"),
        (dict(z_min=float("nan")), r"z_min must be a finite number"),
        (dict(x_max=float("inf")), r"x_max must be a finite number"),
    ],
)
def test_config_validation_names_the_field(overrides, pattern):
    with pytest.raises(ValueError, match=pattern):
        DescriptorConfig(**overrides).validate()


def test_config_yaml_round_trip():
    cfg = DescriptorConfig(x_max=0.70, g_x=0.04, y_min=-0.25, y_max=0.25)
    back = yaml_load_typed(schema=DescriptorConfig, data=yaml_dump_typed(cfg))
    assert back == cfg
    partial = yaml_load_typed(schema=DescriptorConfig, data="g_y: 0.1\n")
    assert partial == DescriptorConfig(g_y=0.1) and partial.S == 6


# --- LiDAR descriptor on known geometry -------------------------------------------------------


def test_box_face_covers_exactly_columns_2_to_9():
    d = proximity_descriptor(_box_face(), CFG)
    expected = np.full(12, EMPTY)
    expected[2:10] = 0.45 - 0.31
    np.testing.assert_allclose(d, expected, atol=1e-9)
    assert d.shape == (12,)


def test_cylinder_front_arc_matches_closed_form():
    r, cx = 0.25, 0.30 + 0.25 + 0.02
    phi = np.linspace(-np.pi, np.pi, 40000, endpoint=False) + np.pi / 40000
    pts = _extrude(np.column_stack([cx - r * np.cos(phi), r * np.sin(phi)]))
    # Front arc x(phi) = cx - r cos(phi), y = r sin(phi), uniform in phi. In column s the nearest
    # cell m holds phi in [p1, p2); the mean of x over it is cx - r (sin p2 - sin p1) / (p2 - p1).
    expected = np.full(12, CFG.x_max)
    for s in range(12):
        b0, b1 = -0.30 + 0.05 * s, -0.25 + 0.05 * s
        if b1 <= -r or b0 >= r:
            continue
        col = np.arcsin(np.clip([b0, b1], -r, r) / r)  # phi range of the column
        near = np.min(np.abs(col)) if b0 * b1 >= 0 else 0.0
        m = math.floor((cx - r * math.cos(near) - 0.30) / 0.02 + 1e-9)
        a_hi = 0.30 + 0.02 * (m + 1)
        lim = math.acos(min(1.0, (cx - a_hi) / r))  # |phi| < lim  <=>  x < a_{m+1}
        p1, p2 = max(col[0], -lim), min(col[1], lim)
        expected[s] = cx - r * (math.sin(p2) - math.sin(p1)) / (p2 - p1)
    assert expected[0] == CFG.x_max and expected[11] == CFG.x_max  # |y| > r: empty
    np.testing.assert_allclose(proximity_vectors(pts, CFG), expected, atol=1e-3)
    np.testing.assert_allclose(proximity_descriptor(pts, CFG), expected - 0.31, atol=1e-3)
    # The closed form lies within one cell behind the arc's nearest x in each column.
    nearest = cx - np.sqrt(r**2 - np.minimum(np.abs(CFG.column_centers_y()[1:11]) - 0.025, r) ** 2)
    assert np.all((expected[1:11] >= nearest) & (expected[1:11] < nearest + 0.02))


@pytest.mark.parametrize("center", [(0.60, 0.0), (0.70, -0.10)])
def test_box_rotated_30deg_matches_clipped_front_edges(center):
    verts = _rotated_square(np.array(center), 0.40, math.radians(30))
    pts = _extrude(_sample_polygon(verts))
    expected = _analytic_polygon_end_x(verts)
    got = proximity_vectors(pts, CFG)
    np.testing.assert_allclose(got, expected, atol=1e-3)
    # Not trivially the nearest point: the cell mean lies behind the column's min x somewhere.
    assert np.any(got - _roi_min_x_per_column(pts) > 2e-3)


def test_nearest_cell_wins_over_denser_farther_cells():
    y = np.full(50, 0.01)  # column 6
    near = np.column_stack([[0.351, 0.355], [0.01, 0.01], [0.0, 0.1]])  # cell 2
    far = np.column_stack([np.linspace(0.45, 0.60, 50), y, np.zeros(50)])
    d = proximity_descriptor(np.vstack([far, near]), CFG)
    assert d[6] == pytest.approx(0.353 - 0.31)
    assert np.all(np.delete(d, 6) == pytest.approx(EMPTY))


def test_point_on_cell_boundary_goes_to_higher_cell():
    for m in range(1, 16):
        x = round(0.30 + 0.02 * m, 10)
        occ = voxel_occupancy([[x, 0.01, 0.0]], CFG)
        assert occ[m, 6] == 1 and occ.sum() == 1, f"x = {x} not in cell {m}"
    for s in range(1, 12):
        y = round(-0.30 + 0.05 * s, 10)
        occ = voxel_occupancy([[0.401, y, 0.0]], CFG)
        assert occ[5, s] == 1 and occ.sum() == 1, f"y = {y} not in column {s}"
    # Mean of the nearest cell: 0.34 is cell 2 with 0.355, not cell 1 on its own.
    d = proximity_descriptor([[0.34, 0.01, 0.0], [0.355, 0.01, 0.0]], CFG)
    assert d[6] == pytest.approx(0.3475 - 0.31)


def test_roi_bounds_are_strict():
    on_bounds = np.array(
        [[0.30, 0.0, 0.0], [0.62, 0.0, 0.0], [0.4, -0.30, 0.0], [0.4, 0.30, 0.0], [0.4, 0.0, -0.40], [0.4, 0.0, 0.50]]
    )
    assert roi_filter(on_bounds, CFG).shape == (0, 3)
    inside = np.array([[0.3001, -0.2999, -0.3999], [0.6199, 0.2999, 0.4999]])
    np.testing.assert_array_equal(roi_filter(inside, CFG), inside)
    occ = voxel_occupancy(inside, CFG)
    assert occ[0, 0] == 1 and occ[15, 11] == 1


def test_first_half_cell_norm_is_distance_to_start():
    # x = 0.305 lies before P_start (0.31): the norm is |0.305 - 0.31|, not negative.
    d = proximity_descriptor([[0.305, 0.01, 0.0]], CFG)
    assert d[6] == pytest.approx(0.005)


def test_floor_and_clutter_outside_roi_are_ignored():
    rng = np.random.default_rng(3)
    floor = np.column_stack([rng.uniform(0, 3, 5000), rng.uniform(-2, 2, 5000), np.full(5000, -0.5)])
    sides = np.column_stack([rng.uniform(0.3, 0.6, 2000), rng.choice([-1, 1], 2000) * rng.uniform(0.31, 1, 2000),
                             rng.uniform(-0.3, 0.3, 2000)])
    behind = np.column_stack([rng.uniform(-1, 0.3, 2000), rng.uniform(-0.3, 0.3, 2000), rng.uniform(-0.3, 0.3, 2000)])
    clutter = np.vstack([floor, sides, behind])
    np.testing.assert_allclose(proximity_descriptor(clutter, CFG), CFG.empty_descriptor())
    both = np.vstack([clutter, _box_face()])
    np.testing.assert_allclose(proximity_descriptor(both, CFG), proximity_descriptor(_box_face(), CFG))


def test_matches_per_point_reference_on_random_clouds():
    rng = np.random.default_rng(7)
    for _ in range(5):
        pts = rng.uniform([0.2, -0.4, -0.6], [0.7, 0.4, 0.6], (3000, 3))
        pts[:, 0] = np.round(pts[:, 0], 2)  # many points exactly on cell edges
        np.testing.assert_allclose(proximity_vectors(pts, CFG), _reference_end_x(pts), atol=1e-12)


def test_non_default_config():
    cfg = DescriptorConfig(x_min=0.0, x_max=0.5, g_x=0.1, y_min=-1.0, y_max=1.0, g_y=0.5)
    d = proximity_descriptor([[0.27, 0.2, 0.0], [0.21, 0.3, 0.0], [0.45, -0.9, 0.0]], cfg)
    np.testing.assert_allclose(d, [0.45 - 0.05, 0.45, 0.24 - 0.05, 0.45])


# --- degenerate input -------------------------------------------------------------------------


def test_nan_and_inf_rows_are_dropped():
    face = _box_face()
    bad = np.array([[np.nan, 0.0, 0.0], [0.35, np.nan, 0.0], [0.35, 0.0, np.inf], [-np.inf, 0, 0], [np.inf] * 3])
    dirty = np.vstack([bad, face, bad])
    np.testing.assert_allclose(proximity_descriptor(dirty, CFG), proximity_descriptor(face, CFG))
    np.testing.assert_allclose(edge_descriptor(dirty, CFG), edge_descriptor(face, CFG))
    assert len(roi_filter(dirty, CFG)) == len(face)
    np.testing.assert_allclose(proximity_descriptor(bad, CFG), CFG.empty_descriptor())


@pytest.mark.parametrize("fn", [proximity_descriptor, edge_descriptor])
@pytest.mark.parametrize(
    "points",
    [np.empty((0, 3)), [[1.0, 0.0, 0.0], [0.4, 0.0, -0.5], [0.4, 0.5, 0.0]], np.full((4, 3), np.nan)],
    ids=["empty", "all-outside", "all-nan"],
)
def test_degenerate_input_gives_empty_descriptor(fn, points):
    np.testing.assert_allclose(fn(points, CFG), CFG.empty_descriptor())


def test_empty_input_everywhere():
    assert roi_filter(np.empty((0, 3)), CFG).shape == (0, 3)
    np.testing.assert_array_equal(voxel_occupancy(np.empty((0, 3)), CFG), np.zeros((16, 12)))
    np.testing.assert_allclose(proximity_vectors(np.empty((0, 3)), CFG), np.full(12, 0.62))


@pytest.mark.parametrize("shape", [(3, 10), (10,), (10, 2), (2, 3, 3), (0,)])
@pytest.mark.parametrize("fn", [roi_filter, proximity_descriptor, edge_descriptor, voxel_occupancy])
def test_wrong_shape_raises(fn, shape):
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got \(" + ", ".join(map(str, shape))):
        fn(np.zeros(shape), CFG)


def test_accepts_drake_point_cloud():
    from pydrake.perception import PointCloud

    face = _box_face()
    cloud = PointCloud(len(face))
    cloud.mutable_xyzs()[:] = face.T
    np.testing.assert_allclose(proximity_descriptor(cloud, CFG), proximity_descriptor(face, CFG), atol=1e-6)


def test_float32_input_keeps_float64_semantics_without_copies():
    """Float32 clouds (a PointCloud's xyzs(), its (N, 3) transpose) are compared in float32 with
    thresholds equivalent to the float64 bounds: a float32 point is inside exactly when its
    float64 value is, including points that round onto a bound."""
    from pydrake.perception import PointCloud

    rng = np.random.default_rng(7)
    pts = rng.uniform([0.25, -0.35, -0.45], [0.70, 0.35, 0.55], (4000, 3))
    # float32 neighbours of every bound, on both sides
    for axis, (lo, hi) in enumerate([(CFG.x_min, CFG.x_max), (CFG.y_min, CFG.y_max),
                                      (CFG.z_min, CFG.z_max)]):
        for bound in (lo, hi):
            b32 = np.float32(bound)
            for v in (np.nextafter(b32, np.float32(-1)), b32, np.nextafter(b32, np.float32(1))):
                p = np.array([0.45, 0.02, 0.0], np.float32)
                p[axis] = v
                pts = np.vstack([pts, p])
    pts32 = pts.astype(np.float32)
    as64 = pts32.astype(float)
    cloud = PointCloud(len(pts32))
    cloud.mutable_xyzs()[:] = pts32.T
    for fn in (proximity_descriptor, edge_descriptor, proximity_vectors):
        expected = fn(as64, CFG)
        np.testing.assert_array_equal(fn(pts32, CFG), expected)
        np.testing.assert_array_equal(fn(cloud, CFG), expected)
        np.testing.assert_array_equal(fn(np.asfortranarray(pts32), CFG), expected)
        np.testing.assert_array_equal(fn(cloud.xyzs().T, CFG), expected)
    np.testing.assert_array_equal(voxel_occupancy(pts32, CFG), voxel_occupancy(as64, CFG))
    assert len(roi_filter(as64, CFG)) == int(voxel_occupancy(pts32, CFG).sum())


def test_integer_and_list_input():
    pts = [[0, 0, 0], [1, 0, 0]]
    np.testing.assert_allclose(proximity_descriptor(pts, CFG), CFG.empty_descriptor())
    np.testing.assert_allclose(proximity_descriptor(np.array(pts, np.int64), CFG),
                               CFG.empty_descriptor())


# --- RGB-D path -------------------------------------------------------------------------------


def test_edge_descriptor_uses_min_x_per_column():
    # A solid slab, layers every 2 mm from x = 0.45 to 0.55: min x is the face (0.45) while the
    # nearest-cell mean is that of the layers 0.450 ... 0.458 in [0.44, 0.46), i.e. 0.454.
    slab = np.vstack([_box_face(x=x, n=80) for x in np.linspace(0.45, 0.55, 51)])
    expected = np.full(12, EMPTY)
    expected[2:10] = 0.14
    np.testing.assert_allclose(edge_descriptor(slab, CFG), expected, atol=1e-9)
    np.testing.assert_allclose(edge_descriptor(_box_face(), CFG), expected, atol=1e-9)
    np.testing.assert_allclose(proximity_descriptor(slab, CFG)[2:10], 0.454 - 0.31, atol=1e-9)


def test_edge_descriptor_rotated_box_is_the_front_edge_min():
    verts = _rotated_square(np.array([0.60, 0.0]), 0.40, math.radians(30))
    pts = _extrude(_sample_polygon(verts))
    # Front vertex is at angle 165 deg from the centre; each column's min is where x is smallest.
    expected = _roi_min_x_per_column(pts) - 0.31
    np.testing.assert_allclose(edge_descriptor(pts, CFG), expected, atol=1e-12)
    vx = 0.60 - 0.2 * math.sqrt(2) * math.cos(math.radians(15))  # front vertex x
    assert edge_descriptor(pts, CFG).min() == pytest.approx(vx - 0.31, abs=1e-3)


def test_edge_pixels_follow_the_masked_object():
    img = np.full((120, 160), 40, np.uint8)
    img[30:70, 40:100] = 200  # the object
    img[90:110, 120:150] = 220  # another object, not in the mask
    mask = np.zeros_like(img, bool)
    mask[30:70, 40:100] = True
    uv = edge_pixels(img, mask)
    assert uv.shape[1] == 2 and len(uv) > 100
    u, v = uv[:, 0], uv[:, 1]
    assert u.min() >= 37 and u.max() <= 102 and v.min() >= 27 and v.max() <= 72
    # Edges lie on the outline, none in the interior.
    interior = (u > 42) & (u < 97) & (v > 32) & (v < 67)
    assert not interior.any()
    assert {39, 40}.intersection(u) and {99, 100}.intersection(u)
    rgb = np.repeat(img[..., None], 3, axis=2)
    np.testing.assert_array_equal(edge_pixels(rgb, mask), uv)
    assert len(edge_pixels(img, np.zeros_like(mask))) == 0


def test_edge_pixels_find_the_silhouette_without_contrast():
    # Object and background share one grey: only masking before Canny reveals the outline.
    img = np.full((60, 80), 128, np.uint8)
    mask = np.zeros_like(img, bool)
    mask[20:40, 30:50] = True
    u, v = edge_pixels(img, mask).T
    assert len(u) > 40 and u.min() >= 27 and u.max() <= 52 and v.min() >= 17 and v.max() <= 42


def test_backproject_plane_at_one_metre():
    K = np.array([[500.0, 0, 320], [0, 400.0, 240], [0, 0, 1]])
    depth = np.ones((480, 640), np.float32)
    uv = np.array([[320, 240], [420, 240], [320, 340], [0, 0], [639, 479]])
    pts = backproject(depth, uv, K)
    expected = [[0, 0, 1], [0.2, 0, 1], [0, 0.25, 1], [-0.64, -0.6, 1], [319 / 500, 239 / 400, 1]]
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    depth2 = depth * 2.0
    np.testing.assert_allclose(backproject(depth2, uv, K), 2 * np.asarray(expected), atol=1e-12)


def test_backproject_drops_invalid_depth_and_checks_shapes():
    K = np.array([[100.0, 0, 5], [0, 100.0, 5], [0, 0, 1]])
    depth = np.ones((10, 10))
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3] = 0.0, -1.0, np.nan, np.inf
    uv = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [5, 5]])
    np.testing.assert_allclose(backproject(depth, uv, K), [[0, 0, 1]])
    assert backproject(depth, np.empty((0, 2)), K).shape == (0, 3)
    assert backproject(depth[..., None], uv, K).shape == (1, 3)
    with pytest.raises(ValueError, match="K must have shape"):
        backproject(depth, uv, np.eye(4))
    with pytest.raises(ValueError, match="inside the 10 x 10 image"):
        backproject(depth, [[10, 0]], K)


def test_transform_points_matrix_and_rigid_transform_agree():
    X = RigidTransform(RollPitchYaw(0.1, -0.7, 0.3), [0.2, -0.1, 0.6])
    pts = np.random.default_rng(0).normal(size=(20, 3))
    expected = np.array([X.multiply(p) for p in pts])
    np.testing.assert_allclose(transform_points(X, pts), expected, atol=1e-12)
    np.testing.assert_allclose(transform_points(X.GetAsMatrix4(), pts), expected, atol=1e-12)
    with pytest.raises(ValueError, match="X_RC"):
        transform_points(np.eye(3), pts)


def test_rgbd_chain_on_a_rendered_plane():
    """A camera looking straight down sees a box's top face; the chain recovers its front x = 0.45."""
    K = np.array([[300.0, 0, 80], [0, 300.0, 60], [0, 0, 1]])
    # Camera 0.6 m above a floor-parallel plane; the object's top face z_R = 0.2 spans
    # x in [0.45, 0.75], y in [-0.2, 0.2]. Camera at (0.5, 0, 0.8) in R, optical axis -z_R,
    # image right = -y_R, image down = -x_R.
    X_RC = RigidTransform(RotationMatrix(np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1.0]])), [0.5, 0.0, 0.8])
    h, w = 120, 160
    v, u = np.mgrid[0:h, 0:w]
    x_r = 0.5 - 0.6 * (v - 60) / 300.0
    y_r = -0.6 * (u - 80) / 300.0
    on = (x_r >= 0.45) & (x_r <= 0.75) & (np.abs(y_r) <= 0.2)
    depth = np.where(on, 0.6, 1.3)  # the floor at z_R = -0.5 is 1.3 m away
    img = np.where(on, 180, 60).astype(np.uint8)
    uv = edge_pixels(img, on)
    pts_R = transform_points(X_RC, backproject(depth, uv, K))
    d = edge_descriptor(pts_R, CFG)
    np.testing.assert_allclose(d[3:9], 0.45 - 0.31, atol=0.003)
    np.testing.assert_allclose(d[[0, 1, 10, 11]], EMPTY)  # the image spans |y| <= 0.16

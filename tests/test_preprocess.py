"""Preprocessing: crop, thinning, outliers, levelling, dominant direction."""
import numpy as np
import pytest

from cloud2ifc.engine.stages import preprocess as pre


def _room(angle_deg=0.0, tilt_deg=0.0, seed=0):
    rng = np.random.default_rng(seed)
    pts = []
    for n, f in ((100_000, lambda u, v: (6 * u, 4 * v, 0 * u)), (100_000, lambda u, v: (6 * u, 4 * v, 0 * u + 3)),
                 (50_000, lambda u, v: (0 * u, 4 * u, 3 * v)), (50_000, lambda u, v: (0 * u + 6, 4 * u, 3 * v)),
                 (70_000, lambda u, v: (6 * u, 0 * u, 3 * v)), (70_000, lambda u, v: (6 * u, 0 * u + 4, 3 * v))):
        u, v = rng.random(n), rng.random(n)
        pts.append(np.column_stack(f(u, v)))
    xyz = np.concatenate(pts) + rng.normal(0, 0.002, (sum(len(p) for p in pts), 3))
    a = np.radians(angle_deg)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    t = np.radians(tilt_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    return (xyz @ rz.T @ rx.T).astype(np.float32)


@pytest.mark.parametrize("angle", [0.0, 17.3, 38.0, 71.0])
def test_dominant_direction_of_rotated_room(angle):
    normals, planarity, _, _ = pre.voxel_normals(_room(angle))
    found, _ = pre.dominant_direction(normals, planarity)
    assert abs((found - angle + 45) % 90 - 45) < 0.2


def test_levelling_removes_tilt():
    xyz = _room(20.0, tilt_deg=2.0)
    normals, planarity, _, centres = pre.voxel_normals(xyz)
    rotation, tilt, floor_z = pre.levelling_rotation(normals, planarity, centres)
    assert floor_z == pytest.approx(0.0, abs=0.01)
    assert tilt == pytest.approx(2.0, abs=0.05)
    level = xyz @ rotation.T.astype(np.float32)
    floor = level[np.abs(level[:, 2] - np.median(level[level[:, 2] < 1.0, 2])) < 0.01]
    design = np.column_stack([floor[:, 0], floor[:, 1], np.ones(len(floor))])
    slope = np.linalg.lstsq(design, floor[:, 2], rcond=None)[0][:2]
    assert np.degrees(np.arctan(np.hypot(*slope))) < 0.05   # the floor is level again


def test_outliers_removed_and_surfaces_kept():
    xyz = _room()
    rng = np.random.default_rng(1)
    stray = (rng.random((200, 3)) * [30, 30, 10] + [10, 10, 0]).astype(np.float32)
    keep = pre.outlier_mask(np.concatenate([xyz, stray]), 0.1, 3)
    assert keep[:len(xyz)].mean() > 0.999
    assert keep[len(xyz):].mean() < 0.05


@pytest.mark.parametrize("min_neighbours", [2, 3, 6])
def test_outliers_match_a_direct_neighbour_count(min_neighbours):
    # sparse clumps, some at the grid's edges (lowest/highest voxel in x, y, z), in blocks of work
    # smaller than the cloud: every kept point has min_neighbours points in its 3x3x3 voxels
    rng = np.random.default_rng(4)
    xyz = (rng.random((3000, 3)) * [4, 3, 2]).astype(np.float32)
    xyz = np.concatenate([xyz, xyz[:500] + np.float32(0.01), [[0, 0, 0], [4, 3, 2], [4, 0, 2]]]).astype(np.float32)
    cells = np.floor(xyz / np.float32(0.1)).astype(np.int64)
    count: dict = {}
    for c in map(tuple, cells):
        count[c] = count.get(c, 0) + 1
    offsets = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]
    expected = np.array([sum(count.get((x + dx, y + dy, z + dz), 0) for dx, dy, dz in offsets) >= min_neighbours
                         for x, y, z in cells])
    keep = pre.outlier_mask(xyz, 0.1, min_neighbours, chunk_points=1000)
    assert 0 < (~expected).sum() < len(xyz)   # the case tests both answers
    assert np.array_equal(keep, expected)


def test_crop_and_thin():
    xyz = _room()
    inside = pre.crop_mask(xyz, (0, 0, -1), (3, 4, 5))
    assert 0.3 < inside.mean() < 0.7 and np.all(xyz[inside, 0] <= 3)
    kept = pre.voxel_thin(xyz, 0.05)
    cells = np.unique(np.floor(xyz[kept] / 0.05).astype(np.int64), axis=0)
    assert len(cells) == len(kept)
    assert len(pre.voxel_thin(xyz, 0)) == len(xyz)


def test_exact_duplicates_are_the_later_copies_of_repeated_points_and_nothing_else():
    rng = np.random.default_rng(5)
    xyz = rng.random((50_000, 3)).astype(np.float32)
    xyz[40_000:41_000] = xyz[:1000]          # a station read twice
    xyz[45_000] = xyz[44_999]                # a repeat right after its original
    xyz[46_000] = np.nextafter(xyz[1], np.float32(2))   # one bit apart: no duplicate
    found = pre.exact_duplicates(xyz)
    assert found.tolist() == list(range(40_000, 41_000)) + [45_000]
    assert len(pre.exact_duplicates(xyz[:1])) == 0


def test_duplicates_are_counted_in_the_warnings_and_dropped_unless_asked_to_keep_them():
    from cloud2ifc.engine.core.progress import StageContext
    from cloud2ifc.engine.model import PointCloud
    from cloud2ifc.engine.params import Params
    xyz = _room()
    cloud = PointCloud(np.concatenate([xyz, xyz[:20_000]]))
    params = Params()
    params.preprocess.drop_duplicates = False
    kept = pre.run(cloud, params, StageContext(lambda f, s: None, lambda: False))
    assert kept.diagnostics["duplicates"] == 20_000 and len(kept.products["points"]) >= len(cloud) - 100
    assert any("20,000 points are exact duplicates" in w and "kept" in w for w in kept.warnings)
    dropped = pre.run(cloud, Params(), StageContext(lambda f, s: None, lambda: False))
    assert dropped.diagnostics["removed_as_duplicates"] == 20_000
    assert len(dropped.products["points"]) <= len(xyz)
    assert any("20,000 points are exact duplicates" in w and "dropped" in w for w in dropped.warnings)

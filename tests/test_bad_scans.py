"""Odd and broken scans through the whole pipeline: a clear error naming the file, or a result that
says what is wrong. Never a crash, never a hang."""
import numpy as np
import pytest

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.errors import InputError, NoBuildingError
from cloud2ifc.engine.io import write_las, write_xyz
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.sim.scanner import simple_building


def run_file(path):
    return pipeline.run(str(path)).building


@pytest.fixture(scope="module")
def small_building():
    cloud, truth = simple_building(seed=3, storeys=1)
    keep = np.random.default_rng(0).random(len(cloud)) < 0.35  # a lighter scan keeps the tests quick
    return cloud.subset(keep), truth


def test_zero_points(tmp_path):
    path = tmp_path / "empty.las"
    write_las(str(path), PointCloud(np.zeros((0, 3))))
    with pytest.raises(InputError, match="empty.las"):
        run_file(path)


@pytest.mark.parametrize("n", [1, 5, 300])
def test_a_few_points_give_an_error_or_a_result_that_says_nothing_was_found(tmp_path, n):
    path = tmp_path / "few.las"
    write_las(str(path), PointCloud(np.random.default_rng(0).uniform(0, 3, (n, 3))))
    try:
        building = run_file(path)
    except InputError as error:
        assert str(error).startswith(str(path))
        return
    assert building.walls == [] and building.openings == []
    assert building.warnings, "an empty result must say why"


def test_all_points_on_one_plane(tmp_path):
    rng = np.random.default_rng(1)
    xyz = np.column_stack([rng.uniform(0, 10, 200_000), rng.uniform(0, 8, 200_000), np.zeros(200_000)])
    path = tmp_path / "plane.las"
    write_las(str(path), PointCloud(xyz))
    # (a few points repeat once rounded to the LAS scale: dropped as exact duplicates)
    with pytest.raises(NoBuildingError, match=f"{path}: no building here: 19999[0-9] points over 10 x 8 x 0 m.*"
                                              "no floor found, 0 levels"):
        run_file(path)


def test_nan_and_inf_rows_are_dropped_and_counted(tmp_path, small_building):
    cloud, truth = small_building
    xyz = cloud.world_xyz()
    xyz[::1000, 0] = np.nan
    xyz[1::1000, 2] = np.inf
    path = tmp_path / "nan.xyz"
    write_xyz(str(path), PointCloud(xyz - cloud.origin, cloud.origin))
    building = run_file(path)
    dropped = int(np.ceil(len(xyz) / 1000)) + int(np.ceil((len(xyz) - 1) / 1000))
    assert any(f"dropped {dropped} points" in w for w in building.warnings), building.warnings
    assert len(building.storeys) == len(truth.storeys)


def test_millimetre_file_is_detected_and_rescaled(tmp_path, small_building):
    cloud, truth = small_building
    path = tmp_path / "mm.las"
    write_las(str(path), PointCloud(cloud.xyz.astype(np.float64) * 1000.0, cloud.origin * 1000.0))
    building = run_file(path)
    assert any("millimetres" in w for w in building.warnings)
    assert len(building.storeys) == len(truth.storeys)
    height = building.storeys[0].height
    assert height == pytest.approx(truth.storeys[0].height, abs=0.05)


def test_coordinates_around_1e7_m_keep_the_geometry(tmp_path, small_building):
    cloud, truth = small_building
    offset = np.array([9_876_543.0, 12_345_678.0, 432.0])
    path = tmp_path / "far.las"
    write_las(str(path), PointCloud(cloud.xyz, cloud.origin + offset))
    building = run_file(path)
    assert len(building.storeys) == len(truth.storeys)
    assert np.allclose(np.add(building.origin, 0), cloud.origin + offset, atol=1000)


def test_duplicated_points_give_the_same_storeys_and_walls(tmp_path, small_building):
    cloud, truth = small_building
    once = pipeline.run(cloud).building
    doubled = PointCloud(np.concatenate([cloud.xyz, cloud.xyz]), cloud.origin)
    twice = pipeline.run(doubled).building
    assert len(twice.storeys) == len(once.storeys)
    assert len(twice.walls) == len(once.walls)
    for a, b in zip(once.walls, twice.walls):
        assert np.allclose(a.start, b.start, atol=0.02) and np.allclose(a.end, b.end, atol=0.02)


def test_a_large_millimetre_file_is_scaled_before_it_is_thinned(tmp_path, small_building):
    """Thinning works in metres: a file in millimetres above io.thin_above_points is recognised
    from its header and scaled while read, so the 3 cm voxels still thin it."""
    cloud, truth = small_building
    path = tmp_path / "mm_large.las"
    write_las(str(path), PointCloud(cloud.xyz.astype(np.float64) * 1000.0, cloud.origin * 1000.0))
    params = Params()
    params.io.thin_above_points = len(cloud) // 2
    state = pipeline.run(str(path), params)
    warnings = " ".join(state.building.warnings)
    assert "millimetres" in warnings and "thinned to" in warnings
    assert len(state.raw_cloud) < 0.9 * len(cloud)
    assert len(state.building.storeys) == len(truth.storeys)
    assert state.building.storeys[0].height == pytest.approx(truth.storeys[0].height, abs=0.05)

"""Scanner stations as free-space evidence (engine/stages/walls/evidence.py): carried through the readers
as a scanner's file gives them, estimated when it does not, and the rays from them counted."""
import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.io import read_cloud, write_e57, write_pcd
from cloud2ifc.engine.model import PointCloud, Storey
from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, simulate
from cloud2ifc.engine.stages.walls.evidence import ray_free_space, scan_stations
from cloud2ifc.engine.stages.walls.selection import min_cut_labels

COARSE = 2.0


@pytest.fixture(scope="module")
def survey():
    """A one-storey building, one station per room, two outside, in survey coordinates."""
    spec = BuildingSpec(storeys=1, seed=5, survey_offset=(512000.0, 5412000.0, 250.0))
    return simulate(spec, ScanSpec(seed=5, angular_step_deg=COARSE))


def test_the_simulator_gives_its_stations_inside_their_points(survey):
    cloud, truth = survey
    assert cloud.stations is not None and len(cloud.stations) == int(cloud.scan_index.max()) + 1
    for k, station in enumerate(cloud.stations):
        own = cloud.xyz[cloud.scan_index == k]
        # a scanner's nearest returns lie all round it, a few metres at most
        assert np.min(np.linalg.norm(own - station, axis=1)) < 3.0


def test_e57_keeps_the_stations_in_its_scan_poses(tmp_path, survey):
    cloud, _ = survey
    path = tmp_path / "survey.e57"
    write_e57(path, cloud)
    back = read_cloud(path)
    assert back.stations is not None
    shift = cloud.origin - back.origin
    assert np.abs(back.stations - (cloud.stations + shift)).max() < 1e-3
    assert np.abs(back.world_xyz()[:100] - cloud.world_xyz()[:100]).max() < 1e-3


def test_a_pcd_viewpoint_is_the_station_and_the_default_one_is_none(tmp_path):
    xyz = np.random.default_rng(0).uniform(-3, 3, (500, 3)).astype(np.float32)
    plain = tmp_path / "plain.pcd"
    write_pcd(plain, PointCloud(xyz))
    assert read_cloud(plain).stations is None
    text = plain.read_bytes().replace(b"VIEWPOINT 0 0 0 1 0 0 0", b"VIEWPOINT 0.5 -1 1.4 1 0 0 0")
    placed = tmp_path / "placed.pcd"
    placed.write_bytes(text)
    cloud = read_cloud(placed)
    assert cloud.stations.tolist() == [[0.5, -1.0, pytest.approx(1.4)]]
    assert any("VIEWPOINT" in w for w in cloud.warnings)


def test_stations_estimated_from_the_floor_lie_near_the_true_ones(survey):
    cloud, truth = survey
    storeys = [Storey(id="S0", elevation=truth.storeys[0].elevation, height=truth.storeys[0].height)]
    unknown = PointCloud(cloud.xyz, cloud.origin, scan_index=cloud.scan_index)
    found = scan_stations(unknown, storeys)
    rooms = shapely.union_all([Polygon(s.outline) for s in truth.spaces])
    inside = [k for k, s in enumerate(cloud.stations) if rooms.contains(Point(s[:2]))]
    assert len(inside) == len(truth.spaces)
    assert found.estimated[inside].all() and any("estimated" in w for w in found.warnings)
    error = np.linalg.norm(found.positions[inside, :2] - cloud.stations[inside, :2], axis=1)
    assert np.median(error) < 0.5, error
    given = scan_stations(cloud, storeys)
    assert not given.estimated.any() and np.allclose(given.positions, cloud.stations)


def test_rays_mark_the_space_between_station_and_wall_and_not_beyond():
    """One station at (0, 0, 1.5), points on the floor round it and on a wall at x = 4: the rays
    cross x = 1..3.5 at wall height, never the wall's cell or beyond it."""
    y, z = np.meshgrid(np.linspace(-2, 2, 41), np.linspace(0.1, 2.5, 25))
    wall = np.column_stack([np.full(y.size, 4.0), y.ravel(), z.ravel()])
    x, y = np.meshgrid(np.linspace(-1.5, 3.9, 28), np.linspace(-2, 2, 21))
    floor = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    points = np.concatenate([wall, floor])
    cloud = PointCloud(points, scan_index=np.zeros(len(points), np.uint16), stations=[[0.0, 0.0, 1.5]])
    storey = Storey(id="S0", elevation=0.0, height=2.6)
    grid = Grid(-1.0, -3.0, 0.1, 60, 70)
    stations = scan_stations(cloud, [storey])
    inside = [np.ones((grid.rows, grid.cols), bool)]
    counts = ray_free_space(cloud, stations, [storey], grid, inside)
    band = counts.band_room[0]
    flat, _ = grid.cell_index(np.array([1.0, 2.0, 3.5, 4.05, 4.5]), np.zeros(5))
    assert (band.ravel()[flat[:3]] > 0).all()
    assert (band.ravel()[flat[3:]] == 0).all()


def test_min_cut_fills_a_weak_cell_open_to_a_room_and_keeps_a_walled_one_out():
    """Cells 0 (room, seen), 1 (weakly seen, open to 0), 2 (not seen, walled off from 1), 3 (the box
    edge: outside)."""
    area = np.array([10.0, 4.0, 4.0, 20.0])
    free = np.array([0.9, 0.2, 0.0, 0.0])
    pairs = np.array([[0, 1], [1, 2], [2, 3], [0, 3]])
    cost = np.array([4.0, 0.08, 0.08, 0.1])   # open 4 m edge; walled edges
    room = min_cut_labels(area * free, area * (1 - free), pairs, cost, np.zeros(4, bool),
                          np.array([False, False, False, True]))
    assert room.tolist() == [True, True, False, False]
    seeded = min_cut_labels(area * free, area * (1 - free), pairs, cost, np.array([False, False, True, False]),
                            np.array([False, False, False, True]))
    assert seeded.tolist() == [True, True, True, False]

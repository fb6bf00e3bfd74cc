"""Slabs and storeys on simulated buildings (engine.synthetic + engine.evaluate) and on small cases."""
import pickle
from pathlib import Path

import numpy as np
import pytest

from cloud2ifc.engine.evaluate import evaluate
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run
from shared_data import IFC_MODELS as IFC_DIR


def _fast_params() -> Params:
    p = Params()
    p.preprocess.outlier_removal = False
    return p


@pytest.fixture(scope="session", params=[("simple", 0), ("simple", 1), ("realistic", 0)],
                ids=lambda k: f"{k[0]}{k[1]}")
def storeys_run(request):
    cloud, truth = request.getfixturevalue("simulated")(*request.param)
    return run(cloud, _fast_params(), stop_after="storeys"), truth


def test_storeys_count_elevation_and_slab_thickness(storeys_run):
    state, truth = storeys_run
    report = evaluate(state.building, truth)
    assert len(state.building.storeys) == len(truth.storeys)
    assert report.storeys.max_elevation_error_m <= 0.01
    # the ceiling is the room's, not a band of door and window heads through the walls
    assert max(abs(e) for e in report.storeys.height_error_m) <= 0.02, report.storeys.height_error_m
    intermediate = [e for e, (d, t) in zip(report.slabs.thickness_error_m, report.slabs.pairs)
                    if state.building.slabs[[s.id for s in state.building.slabs].index(d)].kind == "intermediate"]
    assert intermediate and max(abs(e) for e in intermediate) <= 0.01
    kinds = sorted(s.kind for s in state.building.slabs)
    assert kinds.count("roof") == 1 and kinds.count("floor") == 1
    roof = [s for s in state.building.slabs if s.kind == "roof"][0]
    assert "thickness" in roof.assumed
    for storey in state.building.storeys:
        # the wall band avoids furniture and the ceiling
        assert storey.wall_band_bottom_m == pytest.approx(storey.elevation + 1.2, abs=1e-6)
        assert storey.wall_band_top_m == pytest.approx(storey.elevation + storey.height - 0.3, abs=1e-6)


def _box_room(floor=True, ceiling=True, table=False, seed=0, height=3.0):
    """Points on the faces of a 6 x 4 m room (2 mm noise): walls, optionally floor, ceiling, a table top."""
    rng = np.random.default_rng(seed)
    pts = []
    def plane(n, fx, fy, fz):
        u, v = rng.random(n), rng.random(n)
        pts.append(np.column_stack([fx(u, v), fy(u, v), fz(u, v)]) + rng.normal(0, 0.002, (n, 3)))
    if floor:
        plane(200_000, lambda u, v: 6 * u, lambda u, v: 4 * v, lambda u, v: 0 * u)
    if ceiling:
        plane(200_000, lambda u, v: 6 * u, lambda u, v: 4 * v, lambda u, v: 0 * u + height)
    if table:
        plane(40_000, lambda u, v: 1 + 3 * u, lambda u, v: 1 + 2 * v, lambda u, v: 0 * u + 0.75)
    top = height if ceiling else 2.6
    for x in (0.0, 6.0):
        plane(80_000, lambda u, v: 0 * u + x, lambda u, v: 4 * u, lambda u, v: top * v)
    for y in (0.0, 4.0):
        plane(120_000, lambda u, v: 6 * u, lambda u, v: 0 * u + y, lambda u, v: top * v)
    return PointCloud(np.concatenate(pts).astype(np.float32))


def test_single_room_is_one_storey_and_table_level_is_ignored():
    state = run(_box_room(table=True), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1
    assert b.storeys[0].elevation == pytest.approx(0.0, abs=0.005)
    assert b.storeys[0].height == pytest.approx(3.0, abs=0.01)
    assert [s.kind for s in b.slabs] == ["floor", "roof"]
    outline = np.array(b.slabs[0].outline)
    assert outline[:, 0].max() - outline[:, 0].min() == pytest.approx(6.0, abs=0.25)


def test_room_without_ceiling_takes_height_from_wall_tops_and_says_so():
    state = run(_box_room(ceiling=False), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1
    assert "height" in b.storeys[0].assumed
    assert b.storeys[0].height == pytest.approx(2.6, abs=0.05)
    assert any("no ceiling" in w for w in b.warnings)


def _scanned_slab_footprint(truth, slab_id: str):
    """The plan footprint of the slab boxes the simulator put in the scanned scene for `slab_id`."""
    from shapely import union_all
    from shapely.geometry import Polygon
    from cloud2ifc.engine.sim.scanner import make_scene
    scene = make_scene(truth)
    boxes = []
    for c, axes, half, label in zip(scene.centres, scene.axes, scene.half_sizes, scene.labels):
        if label == f"slab {slab_id}":
            u, v = axes[0, :2] * half[0], axes[1, :2] * half[1]
            boxes.append(Polygon([c[:2] - u - v, c[:2] + u - v, c[:2] + u + v, c[:2] - u + v]))
    return union_all(boxes)


def test_slab_outlines_reach_the_outer_faces_and_keep_an_l_shape(storeys_run):
    """Every slab outline covers the scanned slab within 5 % of its area, L-shaped ones included
    (the scanned slab is the truth outline: see test_synthetic)."""
    from shapely.geometry import Polygon
    state, truth = storeys_run
    for slab in state.building.slabs:
        outline = Polygon(slab.outline)
        assert outline.is_valid and outline.area > 0
        truth_slab = min(truth.slabs, key=lambda t: abs(t.top_z - slab.top_z))
        scanned = _scanned_slab_footprint(truth, truth_slab.id)
        assert outline.area == pytest.approx(scanned.area, rel=0.05), slab.id
        assert outline.symmetric_difference(scanned).area <= 0.05 * scanned.area, slab.id
        if scanned.convex_hull.area > 1.03 * scanned.area:   # an L-shaped slab: the notch stays open
            assert outline.convex_hull.area > 1.01 * outline.area, f"{slab.id}: the L's notch is filled"


def test_a_sagging_ceiling_is_one_surface():
    """A ceiling 12 cm lower at the room's ends than in its middle (a sag, or a scanner's range
    error) is still one ceiling, not two surfaces that each cover too little of the floor."""
    cloud = _box_room(ceiling=False)
    rng = np.random.default_rng(5)
    x, y = rng.random(200_000) * 6, rng.random(200_000) * 4
    z = 3.0 - 0.12 * np.hypot(x - 3, y - 2) / np.hypot(3, 2)
    xyz = np.concatenate([cloud.xyz, np.column_stack([x, y, z]).astype(np.float32)])
    state = run(PointCloud(xyz), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1 and "height" not in b.storeys[0].assumed, b.warnings
    assert b.storeys[0].height == pytest.approx(float(np.mean(z)), abs=0.02)


@pytest.mark.parametrize("below_m", [0.07, 0.10])
def test_lamps_a_few_cm_under_the_ceiling_do_not_lower_it(below_m):
    """Small lamps hung all over the room 7-10 cm under its ceiling, the ceiling seen between
    them in the same plan cells: their band's probe up to the ceiling is cut to nothing, and was
    judged empty, so the lamps were taken for the ceiling (storeys 7-11 cm low on level sites).
    The storey is as high as the room."""
    cloud = _box_room()
    rng = np.random.default_rng(7)
    centres = np.stack(np.meshgrid(np.arange(0.1, 6.0, 0.2), np.arange(0.1, 4.0, 0.2)), -1).reshape(-1, 2)
    plate = rng.random((len(centres), 60, 2)) * 0.1 - 0.05      # 10 cm plates 20 cm apart, 60 points each
    xy = (centres[:, None, :] + plate).reshape(-1, 2)
    lamps = np.column_stack([xy, 3.0 - below_m + rng.normal(0, 0.002, len(xy))])
    state = run(PointCloud(np.concatenate([cloud.xyz, lamps.astype(np.float32)])), _fast_params(),
                stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1, b.warnings
    assert b.storeys[0].height == pytest.approx(3.0, abs=0.02), b.warnings


def test_a_floor_split_in_two_peaks_by_the_registration_is_one_floor():
    """Two quarters of a room's floor 3 cm below the other two (stations registered a little apart):
    two z peaks that both look like floors under the one ceiling. They are one floor: the storey's
    floor covers the whole room (not half of it), its elevation between the two."""
    cloud = _box_room(floor=False)
    rng = np.random.default_rng(3)
    x, y = rng.random(300_000) * 6, rng.random(300_000) * 4
    z = np.where((x < 3.0) ^ (y < 2.0), 0.0, -0.03) + rng.normal(0, 0.002, len(x))
    xyz = np.concatenate([cloud.xyz, np.column_stack([x, y, z]).astype(np.float32)])
    state = run(PointCloud(xyz), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1, b.warnings
    assert -0.025 < b.storeys[0].elevation < -0.005
    assert state.product("surfaces").levels[0].floor.area_m2 >= 0.9 * 6 * 4, b.warnings


def test_rerunning_preprocess_starts_from_the_cloud_as_read():
    xyz = _box_room().xyz.astype(np.float64)
    t = np.radians(2.0)
    tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    cloud = PointCloud((xyz @ tilt.T).astype(np.float32))
    first = run(cloud, _fast_params(), stop_after="storeys")
    again = run(state=first, params=_fast_params(), start_stage="preprocess", stop_after="storeys")
    assert first.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(2.0, abs=0.05)
    # the same tilt again (not ~0: the levelled cloud is not levelled a second time)
    assert again.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(first.diagnostics["preprocess"]["tilt_deg"],
                                                                       abs=1e-9)
    assert again.diagnostics["preprocess"]["points_in"] == len(cloud)
    assert again.building.storeys[0].elevation == pytest.approx(first.building.storeys[0].elevation, abs=1e-6)


def _two_storey_box_seen_from_outside(seed=0):
    """A 10 x 8 m two-storey box: ground floor 0.0, its ceiling 2.5, a 0.2 m slab, an upper floor at
    2.7 scanned from one station (sparse walls), and facade outer faces 0.3 m outside the rooms seen
    densely from outside over their whole height (0-5.5 m): they cross the slab's thickness."""
    rng = np.random.default_rng(seed)
    pts = []

    def plane(n, fx, fy, fz):
        u, v = rng.random(n), rng.random(n)
        pts.append(np.column_stack([fx(u, v), fy(u, v), fz(u, v)]) + rng.normal(0, 0.002, (n, 3)))

    for z, n in ((0.0, 200_000), (2.5, 200_000), (2.7, 60_000)):
        plane(n, lambda u, v: 10 * u, lambda u, v: 8 * v, lambda u, v: 0 * u + z)
    for z0, z1, n in ((0.0, 2.5, 60_000), (2.7, 5.0, 4_000)):   # inner wall faces per side
        for x in (0.0, 10.0):
            plane(n, lambda u, v: 0 * u + x, lambda u, v: 8 * u, lambda u, v: z0 + (z1 - z0) * v)
        for y in (0.0, 8.0):
            plane(n, lambda u, v: 10 * u, lambda u, v: 0 * u + y, lambda u, v: z0 + (z1 - z0) * v)
    for x in (-0.3, 10.3):                                         # facade outer faces
        plane(150_000, lambda u, v: 0 * u + x, lambda u, v: -0.3 + 8.6 * u, lambda u, v: 5.5 * v)
    for y in (-0.3, 8.3):
        plane(150_000, lambda u, v: -0.3 + 10.6 * u, lambda u, v: 0 * u + y, lambda u, v: 5.5 * v)
    return PointCloud(np.concatenate(pts).astype(np.float32))


def test_facades_crossing_a_slab_do_not_hide_the_floor_above_it():
    """Points of a facade seen from outside lie just below the upper floor (inside its slab's
    thickness) as much as above it: they are no evidence, so the sparse upper room still makes the
    2.7 m surface a floor and the building two storeys."""
    state = run(_two_storey_box_seen_from_outside(), _fast_params(), stop_after="storeys")
    surfaces = {round(s["z"], 1): s for s in state.diagnostics["slabs"]["surfaces"]}
    assert surfaces[2.7]["role"] == "floor", surfaces[2.7]
    assert surfaces[2.7]["cells_through"] > 0   # the facade cells were seen and left out
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0, 2.7]
    assert b.storeys[0].height == pytest.approx(2.5, abs=0.01)
    intermediate = [s for s in b.slabs if s.kind == "intermediate"]
    assert len(intermediate) == 1 and intermediate[0].thickness == pytest.approx(0.2, abs=0.01)


FZK = IFC_DIR / "AC20-FZK-Haus.ifc"


def _ifc_scan(request, path: Path, angular_step_deg: float, ground_z: float | None = None):
    """scan_ifc(path, seed=0, ground_z=) cached on disk in pytest's cache (loading and scanning take
    15-30 s), keyed by the file's size and modification time."""
    from cloud2ifc.engine.sim.ifc_scenes import scan_ifc
    stat = path.stat()
    folder = request.config.cache.mkdir("cloud2ifc-ifc-scans")
    site = "" if ground_z is None else f"-ground{ground_z}"
    cached = folder / f"{path.stem}-{stat.st_size}-{int(stat.st_mtime)}-{angular_step_deg}{site}.pkl"
    if cached.exists():
        return pickle.loads(cached.read_bytes())
    data = scan_ifc(path, seed=0, angular_step_deg=angular_step_deg, ground_z=ground_z)
    cached.write_bytes(pickle.dumps(data))
    return data


def _check_fzk_storeys(cloud, truth):
    from cloud2ifc.engine.sim.ifc_scenes import scoring_truth
    state = run(cloud, Params(), stop_after="storeys")
    b = state.building
    surfaces = state.diagnostics["slabs"]["surfaces"]
    attic = min(surfaces, key=lambda s: abs(s["z"] - 2.7))
    assert abs(attic["z"] - 2.7) < 0.03 and attic["role"] == "floor", attic
    assert len(b.storeys) == 2, b.warnings
    assert b.storeys[0].elevation == pytest.approx(0.0, abs=0.03)
    assert b.storeys[1].elevation == pytest.approx(2.7, abs=0.03)
    # the ground storey reaches its own ceiling (2.5 m), so its wall band stays below the attic floor
    assert b.storeys[0].height == pytest.approx(2.5, abs=0.03)
    assert b.storeys[0].wall_band_top_m < 2.5
    report = evaluate(b, scoring_truth(truth))
    assert report.slabs.matched == len(truth.slabs) == 2, report.slabs
    return b


@pytest.mark.skipif(not FZK.exists(), reason=f"the shared IFC sample is not in {IFC_DIR}")
def test_fzk_haus_has_two_storeys_and_its_attic_floor_is_a_floor(request):
    """The AC20-FZK-Haus scanned coarsely (1.5 deg, about 0.2 M points): the attic floor at 2.70 m,
    whose slab edge is crossed by facades seen from outside and by the stair hole, is a floor."""
    _check_fzk_storeys(*_ifc_scan(request, FZK, 1.5))


@pytest.mark.slow
@pytest.mark.skipif(not FZK.exists(), reason=f"the shared IFC sample is not in {IFC_DIR}")
def test_fzk_haus_storeys_at_full_resolution(request):
    """The same at the scanner resolution of tests/test_ifc_scenes.py (0.5 deg, about 2 M points)."""
    _check_fzk_storeys(*_ifc_scan(request, FZK, 0.5))


# ------------------------------------------------------------------------------------------
# Real sites (issue 19): terrain off the ground floor's level, a crawl space, no ceiling at all
# ------------------------------------------------------------------------------------------
class _Faces:
    """Points on rectangles (2 mm noise), for small hand-made scenes."""

    def __init__(self, seed: int):
        self.rng, self.parts = np.random.default_rng(seed), []

    def plane(self, n, fx, fy, fz):
        u, v = self.rng.random(n), self.rng.random(n)
        self.parts.append(np.column_stack([fx(u, v), fy(u, v), fz(u, v)]) + self.rng.normal(0, 0.002, (n, 3)))

    def cloud(self) -> PointCloud:
        return PointCloud(np.concatenate(self.parts).astype(np.float32))


def _house_on_site(terrain_z=0.0, slope=0.0, crawl_space=False, ceilings=True, terrain_points=900_000, seed=0):
    """A 10 x 8 m house scanned inside and out: ground floor 0.0 (its ceiling 2.5), a 0.2 m slab,
    upper floor 2.7 (its ceiling 5.2), rooms' inner wall faces; without `ceilings`, one open room
    whose walls stop at 2.6 m. Outside: facade outer faces 0.3 m out from the terrain up to the
    top, and the terrain out to 12 m around at terrain_z + slope * x, densely seen (more points
    than any floor, as from stations on it). crawl_space: a 0.75 m crawl space under the ground
    slab (its floor at -1.0, its ceiling the slab's underside at -0.25), scanned from inside."""
    f = _Faces(seed)
    rooms = [(0.0, 2.5), (2.7, 5.2)] if ceilings else [(0.0, 2.6)]
    if crawl_space:
        rooms = [(-1.0, -0.25)] + rooms
    for z0, z1 in rooms:
        f.plane(200_000, lambda u, v: 10 * u, lambda u, v: 8 * v, lambda u, v: 0 * u + z0)
        if ceilings:
            f.plane(200_000, lambda u, v: 10 * u, lambda u, v: 8 * v, lambda u, v: 0 * u + z1)
        for x in (0.0, 10.0):
            f.plane(40_000, lambda u, v: 0 * u + x, lambda u, v: 8 * u, lambda u, v: z0 + (z1 - z0) * v)
        for y in (0.0, 8.0):
            f.plane(50_000, lambda u, v: 10 * u, lambda u, v: 0 * u + y, lambda u, v: z0 + (z1 - z0) * v)
    top = rooms[-1][1] + (0.3 if ceilings else 0.0)   # the roof slab on the walls

    def ground(x):
        return terrain_z + slope * x

    for x in (-0.3, 10.3):   # facade outer faces, from the terrain up
        f.plane(100_000, lambda u, v: 0 * u + x, lambda u, v: -0.3 + 8.6 * u,
                lambda u, v: ground(x) + (top - ground(x)) * v)
    for y in (-0.3, 8.3):
        f.plane(100_000, lambda u, v: -0.3 + 10.6 * u, lambda u, v: 0 * u + y,
                lambda u, v: ground(-0.3 + 10.6 * u) + (top - ground(-0.3 + 10.6 * u)) * v)
    xy = f.rng.random((terrain_points, 2)) * [34.6, 32.6] - [12.3, 12.3]
    xy = xy[~((xy[:, 0] > -0.3) & (xy[:, 0] < 10.3) & (xy[:, 1] > -0.3) & (xy[:, 1] < 8.3))]
    f.parts.append(np.column_stack([xy, ground(xy[:, 0])]) + f.rng.normal(0, 0.002, (len(xy), 3)))
    return f.cloud()


@pytest.mark.parametrize("terrain_z", [-1.25, 0.8], ids=["terrain 1.25 m below", "terrain 0.8 m above"])
def test_terrain_off_the_ground_floor_is_never_a_storey(terrain_z):
    state = run(_house_on_site(terrain_z), _fast_params(), stop_after="storeys")
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0, 2.7], b.warnings
    assert [round(s.height, 2) for s in b.storeys] == [2.5, 2.5]
    assert any(f"level at z={terrain_z:.2f} m left out: terrain" in w for w in b.warnings), b.warnings


def test_a_sloping_site_neither_tilts_the_building_nor_makes_a_storey():
    """Terrain rising 8 % along x, seen densely from outside, is the largest and lowest horizontal-ish
    surface; it is not square to the walls, so it does not level the scan (it used to tilt the
    whole building by 4.6 deg and leave no storey)."""
    state = run(_house_on_site(-0.6, slope=0.08), _fast_params(), stop_after="storeys")
    assert state.diagnostics["preprocess"]["tilt_deg"] < 0.05
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0, 2.7], b.warnings
    assert [round(s.height, 2) for s in b.storeys] == [2.5, 2.5]


def test_a_tilted_scan_of_a_sloping_site_is_levelled_by_its_floor():
    xyz = _house_on_site(-0.6, slope=0.08).xyz.astype(np.float64)
    t = np.radians(1.5)
    tilt = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    state = run(PointCloud((xyz @ tilt.T).astype(np.float32)), _fast_params(), stop_after="storeys")
    assert state.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(1.5, abs=0.05)
    assert [round(s.height, 2) for s in state.building.storeys] == [2.5, 2.5]


def test_a_crawl_space_is_reported_not_a_storey():
    """A 0.75 m crawl space under the ground floor: its floor's ceiling is the ground slab's
    underside, too low for a storey; it must neither become a storey nor take the ground floor's
    ceiling from it."""
    state = run(_house_on_site(-1.25, crawl_space=True), _fast_params(), stop_after="storeys")
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0, 2.7], b.warnings
    assert any("level at z=-1.00 m left out: only 0.75 m under its ceiling" in w and "crawl space" in w
               for w in b.warnings), b.warnings
    ground = [s for s in b.slabs if s.kind == "floor"][0]
    assert ground.top_z == pytest.approx(0.0, abs=0.01)


def test_walls_near_their_tops_are_no_crawl_space_under_the_roof():
    """The demo's walls give small peaks 0.1-0.4 m under the roof's underside (split-level peaks
    are taken from 1 % of the largest); two of them, each judged empty on the side the other's band
    cut its probe to nothing, are a "floor" 0.29 m under a "ceiling". That level lies inside the
    upper storey (over its floor, under its ceiling): wall tops, not a crawl space, which lies under
    a storey (still reported: test_a_crawl_space_is_reported_not_a_storey); the storeys stay."""
    from cloud2ifc.engine.cli import DEMO_SCAN
    state = run(str(DEMO_SCAN), Params(), stop_after="storeys")
    b = state.building
    assert not [w for w in b.warnings if "crawl space" in w], b.warnings
    assert [round(s.elevation, 2) for s in b.storeys] == [251.5, 254.63]
    assert [round(s.height, 2) for s in b.storeys] == [2.84, 3.15]
    crawl = run(_house_on_site(-1.25, crawl_space=True), _fast_params(), stop_after="storeys").building
    assert [w for w in crawl.warnings if "crawl space" in w], crawl.warnings


def test_terrain_below_an_open_room_without_ceiling_is_not_its_floor():
    """No ceiling anywhere (an open room) and the terrain 1 m below it, larger than the room and
    with the facade standing on it: the room's floor, bounded by its walls, is the storey, not the
    terrain (which used to become the one storey, as the largest open floor)."""
    state = run(_house_on_site(-1.0, ceilings=False), _fast_params(), stop_after="storeys")
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0], b.warnings
    assert b.storeys[0].height == pytest.approx(2.6, abs=0.05)
    assert any("level at z=-1.00 m left out: terrain" in w for w in b.warnings), b.warnings



def _simulated_site(scan: dict | None = None, **site) -> tuple:
    """A small 2-storey building on the simulator's site options, scanned coarsely (1.5 deg: a few
    hundred thousand points) from every room and outside (`scan`: other ScanSpec options)."""
    from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, simulate
    spec = BuildingSpec(storeys=site.pop("storeys", 2), seed=site.pop("seed", 1), foundation_walls=True,
                        length_range_m=(9.0, 11.0), depth_range_m=(7.0, 9.0), **site)
    return simulate(spec, ScanSpec(seed=1, stations_per_room=1, outside_stations=True, angular_step_deg=1.5,
                                   **(scan or {})))


def test_a_split_level_wing_is_its_own_storey_with_its_walls():
    """A wing half a storey up beside the main building (its floor at 1.55 m, its ceiling at the
    height of the upper storey's window sills): three storeys, the wing's named Level 0.5; the
    wing's three walls stand on it, not the main building's (whose storeys leave the wing's walls
    crossing their wall bands to the wing)."""
    from shapely.geometry import LineString, Polygon
    cloud, truth = _simulated_site(split_level=True)
    state = run(cloud, _fast_params(), stop_after="walls")
    b = state.building
    assert [round(s.elevation, 2) for s in b.storeys] == [s.elevation for s in truth.storeys], b.warnings
    assert [s.name for s in b.storeys] == ["Level 0", "Level 0.5", "Level 1"]
    assert max(abs(d.height - t.height) for d, t in zip(b.storeys, truth.storeys)) <= 0.02
    wing = b.storeys[1]
    plan = Polygon(next(s for s in truth.slabs if s.id == "SL0.5").outline)
    on_wing = [LineString([w.start, w.end]) for w in b.walls if w.storey_id == wing.id]
    for t in (w for w in truth.walls if w.storey_id == "S0.5"):
        axis = LineString([t.start, t.end])
        assert any(a.hausdorff_distance(axis) <= 0.1 for a in on_wing), (t.id, on_wing)
    # besides its own: the main facade it stands against (the side of its room) and, still, the
    # two faces of an interior wall meeting that facade next to the wing; not the main building's
    # others
    assert sum(not plan.buffer(0.3).contains(a) for a in on_wing) <= 3, on_wing


def _house_with_wing(roof_points: int, seed: int = 0) -> PointCloud:
    """`_house_on_site` (terrain 0.3 m below) with a wing against its x = 10.3 facade: a 3.7 x 3.4 m
    room, floor 1.35 (half a storey up), ceiling 3.85, four 0.4 x 0.4 m lamps 0.2 m under it, the
    inner faces of its three walls and their outer faces from the terrain to its roof at 4.1, and
    `roof_points` points on that roof (seen from masts outside: a point or two in a cell)."""
    f = _Faces(seed)
    x0, x1, y0, y1, floor, ceiling, roof = 10.3, 14.0, 2.3, 5.7, 1.35, 3.85, 4.1
    for z, n in ((floor, 60_000), (ceiling, 60_000)):
        f.plane(n, lambda u, v: x0 + (x1 - x0) * u, lambda u, v: y0 + (y1 - y0) * v, lambda u, v: 0 * u + z)
    f.plane(20_000, lambda u, v: 0 * u + x1, lambda u, v: y0 + (y1 - y0) * u, lambda u, v: floor + (ceiling - floor) * v)
    for y in (y0, y1):
        f.plane(20_000, lambda u, v: x0 + (x1 - x0) * u, lambda u, v: 0 * u + y,
                lambda u, v: floor + (ceiling - floor) * v)
    for lx, ly in ((11.0, 3.0), (11.0, 4.6), (12.8, 3.0), (12.8, 4.6)):
        f.plane(3_000, lambda u, v: lx + 0.4 * u, lambda u, v: ly + 0.4 * v, lambda u, v: 0 * u + ceiling - 0.2)
    f.plane(20_000, lambda u, v: 0 * u + x1 + 0.3, lambda u, v: y0 - 0.3 + (y1 - y0 + 0.6) * u,
            lambda u, v: -0.3 + (roof + 0.3) * v)
    for y in (y0 - 0.3, y1 + 0.3):
        f.plane(20_000, lambda u, v: x0 + (x1 + 0.3 - x0) * u, lambda u, v: 0 * u + y, lambda u, v: -0.3 + (roof + 0.3) * v)
    f.plane(roof_points, lambda u, v: x0 + (x1 + 0.3 - x0) * u, lambda u, v: y0 - 0.3 + (y1 - y0 + 0.6) * v,
            lambda u, v: 0 * u + roof)
    house = _house_on_site(-0.3, seed=seed).xyz
    x, y = house[:, 0], house[:, 1]   # the terrain stops at the wing's foundation walls
    under = (x > x0) & (x < x1 + 0.3) & (y > y0 - 0.3) & (y < y1 + 0.3) & (house[:, 2] < 0)
    return PointCloud(np.concatenate([house[~under], np.concatenate(f.parts).astype(np.float32)]))


@pytest.mark.parametrize("roof_points", [0, 150], ids=["roof unseen", "roof seen from masts"])
def test_a_split_level_wing_whose_roof_the_masts_see_keeps_its_storey(roof_points):
    """Masts outside see the wing's roof a slab's thickness over its ceiling: a point or two over
    many of the ceiling's cells, against dozens from the lamps under them. The wing's ceiling is
    still a ceiling (it was "points on both sides", and the wing's floor, with no ceiling over it,
    was left out as a platform inside the ground storey)."""
    b = run(_house_with_wing(roof_points), _fast_params(), stop_after="storeys").building
    assert [round(s.elevation, 2) for s in b.storeys] == [0.0, 1.35, 2.7], b.warnings
    assert [s.name for s in b.storeys] == ["Level 0", "Level 0.5", "Level 1"]
    assert round(b.storeys[1].height, 2) == 2.5


@pytest.mark.parametrize("step_m", [0.2, 0.45])
def test_a_garage_a_step_down_is_part_of_the_ground_storey(step_m):
    """A ground-floor room (a garage) whose floor lies a step lower than the rest: still one
    ground storey at the ground floor's level, the garage's floor reported as left out, and the
    garage's walls found on that storey."""
    from shapely.geometry import LineString, Polygon
    cloud, truth = _simulated_site(garage_step_m=step_m)
    b = run(cloud, _fast_params(), stop_after="walls").building
    assert [round(s.elevation, 2) for s in b.storeys] == [s.elevation for s in truth.storeys], b.warnings
    assert any(f"level at z={-step_m:.2f} m left out" in w for w in b.warnings), b.warnings
    garage = Polygon(next(s for s in truth.slabs if s.id == "SL0G").outline)
    ground = [LineString([w.start, w.end]) for w in b.walls if w.storey_id == b.storeys[0].id]
    around = [w for w in truth.walls if w.storey_id == "S0"
              and LineString([w.start, w.end]).distance(garage) < 0.5 * w.thickness + 0.05]
    assert len(around) >= 4
    for t in around:   # the walls round the garage, where they run along it
        part = LineString([t.start, t.end]).intersection(garage.buffer(0.5 * t.thickness + 0.05))
        assert any(a.hausdorff_distance(part) <= 0.3 or part.within(a.buffer(0.15)) for a in ground), (t.id, part)


@pytest.mark.parametrize("above_ceiling_m, walls_m", [(0.05, None), (-0.08, None), (0.0, 0.15)],
                         ids=["terrain 5 cm above the ceiling", "terrain 8 cm below it",
                              "terrain level with it, 15 cm walls"])
def test_a_basement_whose_ceiling_is_at_the_terrain_keeps_its_storey(above_ceiling_m, walls_m):
    """The terrain around the building within 10 cm of the basement's ceiling (the ground slab's
    underside), in a z band of its own just above or below it, or in the ceiling's own band with
    only a thin wall between the two: the terrain must not take the basement's ceiling away
    (below it, it cut the ceiling's probe short and played its part; level with it, the band was
    one part with floor and ceiling votes, "a furniture level"), and is never a storey."""
    from cloud2ifc.engine.sim.scanner import BuildingSpec, make_building
    walls = {} if walls_m is None else {"exterior_thickness_range_m": (walls_m, walls_m)}
    building = make_building(BuildingSpec(storeys=1, seed=1, basement=True, length_range_m=(9.0, 11.0),
                                          depth_range_m=(7.0, 9.0), **walls))
    slab = next(s for s in building.slabs if s.id == "SL0")   # the ground slab: its underside is the ceiling
    cloud, truth = _simulated_site(storeys=1, basement=True, terrain_drop_m=slab.thickness - above_ceiling_m,
                                   **walls)
    b = run(cloud, _fast_params(), stop_after="storeys").building
    assert [round(s.elevation, 2) for s in b.storeys] == [s.elevation for s in truth.storeys], b.warnings
    assert max(abs(d.height - t.height) for d, t in zip(b.storeys, truth.storeys)) <= 0.02


@pytest.fixture(scope="module")
def roof_room_site():
    """The small building with a 1 m parapet round its roof and a room on the roof (simulated once)."""
    return _simulated_site(roof_room=True, parapet_height_m=1.0)


@pytest.mark.parametrize("roof_room", [True, False], ids=["a room on the roof", "a parapet alone"])
def test_a_roof_storey_only_where_walls_stand_on_the_roof(roof_room, request):
    """A 1 m parapet round the roof, with or without a room on the roof (a penthouse, its four
    walls, windows and door, its own roof): the room is a storey of its own on the roof slab
    with its four walls; the parapet alone is no storey and no wall."""
    from shapely.geometry import LineString
    cloud, truth = (request.getfixturevalue("roof_room_site") if roof_room
                    else _simulated_site(roof_room=False, parapet_height_m=1.0))
    b = run(cloud, _fast_params(), stop_after="walls").building
    assert [round(s.elevation, 2) for s in b.storeys] == [s.elevation for s in truth.storeys], b.warnings
    assert max(abs(d.height - t.height) for d, t in zip(b.storeys, truth.storeys)) <= 0.02
    top, truth_top = b.storeys[-1], truth.storeys[-1]
    on_top = [LineString([w.start, w.end]) for w in b.walls if w.storey_id == top.id]
    expected = [LineString([w.start, w.end]) for w in truth.walls if w.storey_id == truth_top.id]
    assert len(on_top) == len(expected)
    for axis in expected:
        assert any(a.hausdorff_distance(axis) <= 0.15 for a in on_top), (axis, on_top)


def _without_walls_of(cloud: PointCloud, truth, storey_id: str) -> PointCloud:
    """`cloud` without the points of the walls of truth storey `storey_id` (within 8 cm of their
    faces, from the storey's floor to its ceiling): its floor and roof stay, on no wall."""
    storey = truth.storey(storey_id)
    xy, z = cloud.xyz[:, :2].astype(np.float64), cloud.xyz[:, 2]
    near = np.zeros(len(cloud), bool)
    for w in truth.walls_of(storey_id):
        u = (xy - w.start) @ w.direction
        v = (xy - w.start) @ w.normal
        near |= (u > -0.3) & (u < w.length + 0.3) & (np.abs(v) < w.thickness / 2 + 0.08)
    return cloud.subset(~(near & (z > storey.elevation + 0.05) & (z < storey.elevation + storey.height + 0.02)))


def test_a_level_on_which_no_wall_stands_is_left_out_and_reported(roof_room_site):
    """The room on the roof without its walls (a roof terrace under a canopy, behind its parapet):
    the slabs stage still finds a level on the roof slab, but no wall stands on it. After the
    walls stage it is left out: marked rejected with its reason, said in the warnings, no
    IfcBuildingStorey, its floor slab written on the storey below (the roof of that storey). A
    re-run from the walls stage decides it again, the same way, and says it once."""
    from cloud2ifc.engine.checks import check_model
    from cloud2ifc.engine.ifc.write import exportable
    cloud, truth = roof_room_site
    cloud = _without_walls_of(cloud, truth, truth.storeys[-1].id)
    state = run(cloud, _fast_params(), stop_after="walls")
    b = state.building
    kept = [s for s in b.storeys if s.status != "rejected"]
    assert [round(s.elevation, 2) for s in kept] == [s.elevation for s in truth.storeys[:-1]], b.warnings
    terrace = next(s for s in b.storeys if s.status == "rejected")
    assert abs(terrace.elevation - truth.storeys[-1].elevation) <= 0.03 and terrace.left_out == "no wall stands on it"
    said = [w for w in b.warnings if f"level {terrace.name} at z={terrace.elevation:.2f} m left out: no wall" in w]
    assert len(said) == 1, b.warnings
    written, notes = exportable(b)
    assert [s.id for s in written.storeys] == [s.id for s in kept]
    terrace_slab = next(sl for sl in written.slabs if abs(sl.top_z - terrace.elevation) < 0.01)
    assert terrace_slab.storey_id == kept[-1].id
    assert any(f"its level {terrace.id} was left out" in n for n in notes), notes
    assert not [f for f in check_model(b).findings if terrace.id in f.element_ids]   # no floor "in no space"
    again = run(state=state, params=_fast_params(), start_stage="walls", stop_after="walls").building
    assert [(s.id, s.status, s.left_out) for s in again.storeys] == [(s.id, s.status, s.left_out) for s in b.storeys]
    assert sum("left out: no wall" in w for w in again.warnings) == 1, again.warnings


def test_a_level_left_out_is_a_storey_again_once_walls_stand_on_it():
    """The decision after the walls stage is made again from the current walls: a level left out
    for want of walls is a storey again when its walls are there (a re-run from the walls stage
    with other parameters), a gallery under its hall's ceiling with no walls of its own stays a
    storey, walls that close no room leave their level out, and a storey the user rejected or
    accepted is left as it is; walls that close no room under a storey with rooms keep theirs."""
    from cloud2ifc.engine.model import Storey, Wall
    from cloud2ifc.engine.stages.storeys import leave_out_empty_levels

    def room(storey_id, z, x0=0.0, size=5.0):
        corners = [(x0, 0.0), (x0 + size, 0.0), (x0 + size, size), (x0, size)]
        return [Wall(id=f"W{storey_id}-{k}", storey_id=storey_id, start=list(a), end=list(b), base_z=z)
                for k, (a, b) in enumerate(zip(corners, corners[1:] + corners[:1]))]

    hall = Storey(id="S0", name="Level 0", elevation=0.0, height=5.4)
    gallery = Storey(id="S1", name="Level 0.5", elevation=2.6, height=2.8)
    upper = Storey(id="S2", name="Level 1", elevation=5.7, height=2.7)
    roof = Storey(id="S3", name="Level 2", elevation=8.7, height=2.5)
    walls = room("S0", 0.0) + room("S2", 5.7)
    storeys, warnings = leave_out_empty_levels([hall, gallery, upper, roof], walls)
    assert [(s.status, s.left_out) for s in storeys] == [("proposed", "")] * 3 + [("rejected", "no wall stands on it")]
    assert warnings == ["level Level 2 at z=8.70 m left out: no wall stands on it; not a storey (its slab goes "
                        "to the storey below)"]
    again, warnings = leave_out_empty_levels(storeys, walls + room("S3", 8.7))
    assert [(s.status, s.left_out) for s in again] == [("proposed", "")] * 4 and warnings == []
    two = room("S3", 8.7)[:2]
    assert leave_out_empty_levels(storeys, walls + two)[0][3].left_out == "its 2 walls close no room"
    # below a storey with rooms, walls that close none are a storey whose rooms did not close: kept
    unclosed = leave_out_empty_levels([hall, upper], room("S0", 0.0)[:3] + room("S2", 5.7))[0]
    assert [(s.status, s.left_out) for s in unclosed] == [("proposed", "")] * 2
    mine = [Storey(id="S0", elevation=0.0, height=2.7), Storey(id="S1", elevation=3.0, status="rejected"),
            Storey(id="S2", elevation=6.0, status="accepted")]
    assert [(s.status, s.left_out) for s in leave_out_empty_levels(mine, room("S0", 0.0))[0]] == \
        [("proposed", ""), ("rejected", ""), ("accepted", "")]


DUPLEX = IFC_DIR / "webifc_duplex.ifc"


@pytest.mark.slow
@pytest.mark.skipif(not DUPLEX.exists(), reason=f"the shared IFC sample is not in {IFC_DIR}")
def test_duplex_on_terrain_below_its_ground_floor_keeps_its_two_storeys(request):
    """The Duplex scanned coarsely (1.5 deg) from its rooms and from its terrain 1.30 m below the
    ground floor, where the foundation walls stand out of the ground: two storeys at the floors
    with rooms (0.02, 3.12 m), the terrain reported as left out."""
    from cloud2ifc.engine.sim.ifc_scenes import scoring_truth
    cloud, truth = _ifc_scan(request, DUPLEX, 1.5, ground_z=-1.30)
    state = run(cloud, Params(), stop_after="storeys")
    b = state.building
    report = evaluate(b, scoring_truth(truth))
    assert report.storeys.count_detected == report.storeys.matched == 2, b.warnings
    assert report.storeys.max_elevation_error_m < 0.03
    assert all(s.elevation > -0.1 for s in b.storeys)


def test_a_plateau_wider_than_the_peak_window_is_no_surface_and_no_warning(recwarn):
    """A run of equal counts wider than the 1 m peak window (a sparse scan's walls) has no
    prominence: scipy warned on stderr about it (PeakPropertyWarning); it is simply no surface."""
    from cloud2ifc.engine.core.zhist import ZHistogram
    from cloud2ifc.engine.stages.slabs import find_surfaces
    counts = np.zeros(400, np.int64)
    counts[20], counts[40:340], counts[360] = 1000, 5, 800   # floor, 3 m of walls, ceiling
    surfaces, _ = find_surfaces(ZHistogram(0.01, 0.0, counts))
    assert [s.z for s in surfaces] == pytest.approx([0.205, 3.605])
    assert not [w for w in recwarn.list if "peak" in str(w.message)], [str(w.message) for w in recwarn.list]


def test_a_basements_cover_leaves_out_the_terrain_in_its_ceilings_band():
    """The terrain a few cm under a basement's ceiling lies in the ceiling's z band, 10 m from the
    basement's floor: it is no part of the storey (its slab was once traced on the terrain)."""
    from types import SimpleNamespace

    from cloud2ifc.engine.stages.slabs import storey_cover
    floor = np.zeros((200, 200), bool)
    floor[20:60, 20:60] = True
    ceiling = floor.copy()
    ceiling[120:190, 100:190] = True            # the terrain beside the building, 6 m away
    cover = storey_cover(SimpleNamespace(floor=SimpleNamespace(mask=floor), ceiling=SimpleNamespace(mask=ceiling)))
    assert cover[20:60, 20:60].all()
    assert not cover[100:, :].any()


def test_a_speckled_band_gives_only_its_parts_large_enough_to_judge():
    """Clutter in a band parts it into thousands of specks; each used to become a full-size mask
    (19 GB and 75 s on a 9 M-point scan): only the parts that can be judged come back."""
    from cloud2ifc.engine.stages.slabs import _regions
    seeds = np.zeros((1000, 1000), bool)
    seeds[::10, ::10] = True                     # 10,000 specks 1 m apart on 0.1 m cells
    seeds[100:300, 100:300] = True               # one floor of 400 m2
    parts = _regions(seeds, seeds, 2, min_seed_cells=400)
    assert len(parts) == 1 and parts[0][150, 150]


def test_rooms_the_registration_lifted_share_the_ground_floor_whose_band_takes_in_the_level_terrain():
    """On a level site the ground floor's z band takes in the terrain around the building, so a
    ceiling lies over only a small share of it; rooms a few centimetres higher (registration) are
    still the same floor. Terrain a few centimetres below a floor, with no ceiling over it, is not."""
    from cloud2ifc.engine.products import CEILING, FLOOR, Surface
    from cloud2ifc.engine.stages.slabs import _twin

    def surface(z, role, rows, cols, shape=(300, 300)):
        s = Surface(z=z, half_width_m=0.03, count=1, prominence=1.0, role=role)
        s.mask = np.zeros(shape, bool)
        s.mask[rows, cols] = True
        return s

    site_and_floor = surface(-0.04, FLOOR, slice(0, 300), slice(0, 300))     # 30 x 30 m, terrain and all
    ceiling = surface(2.64, CEILING, slice(100, 200), slice(100, 200))       # over the 10 x 10 m building
    lifted_rooms = surface(0.03, FLOOR, slice(110, 150), slice(110, 150))
    assert _twin(lifted_rooms, [site_and_floor], [site_and_floor, ceiling, lifted_rooms], (2.0, 8.0), 0.5)

    terrain_ring = surface(-0.08, FLOOR, slice(0, 300), slice(0, 300))
    terrain_ring.mask[95:205, 95:205] = False                                 # outside the walls only
    ground_floor = surface(0.0, FLOOR, slice(100, 200), slice(100, 200))
    assert not _twin(ground_floor, [terrain_ring], [terrain_ring, ceiling, ground_floor], (2.0, 8.0), 0.5)


def test_a_footprint_is_the_same_on_its_bounding_box_as_on_the_whole_site():
    """footprint_mask works on the mask's bounding box (a 9 M-point scan's slabs took 86 s filling
    holes over the whole site for each of 428 small parts): its cells are those of the closing and
    hole filling done over the whole raster, also where a part touches the raster's edge."""
    import cv2
    from scipy import ndimage

    from cloud2ifc.engine.stages.slabs import _dilate, footprint_mask

    def on_whole_raster(mask, close_cells):
        kernel = np.ones((2 * close_cells + 1, 2 * close_cells + 1), np.uint8)
        closed = cv2.erode(_dilate(mask, close_cells).astype(np.uint8), kernel, borderValue=0).astype(bool)
        return ndimage.binary_fill_holes(closed | mask)

    rng = np.random.default_rng(5)
    for _ in range(60):
        mask = np.zeros((int(rng.integers(20, 160)), int(rng.integers(20, 160))), bool)
        for _ in range(int(rng.integers(1, 6))):
            r, c = rng.integers(0, mask.shape[0]), rng.integers(0, mask.shape[1])
            mask[r:r + rng.integers(1, 40), c:c + rng.integers(1, 40)] = True
        mask &= rng.random(mask.shape) > 0.3 * rng.random()
        for close_cells in (1, 3):
            assert np.array_equal(footprint_mask(mask, close_cells), on_whole_raster(mask, close_cells))


def test_a_ceiling_seen_a_few_cm_higher_from_a_lifted_station_is_no_roof_storey():
    """The registration lifts one station by 3 cm: part of the top storey's ceiling band is a peak
    of its own 3 cm over the ceiling, judged a floor (the roof and parapets seen above it). No slab
    is that thin: it is no storey (8950 had a third storey with no walls at the roof), and the note
    says which level went and why."""
    from cloud2ifc.engine.products import CEILING, FLOOR, Surface
    from cloud2ifc.engine.stages.slabs import pair_levels

    def surface(z, role, rows, cols, shape=(120, 120)):
        s = Surface(z=z, half_width_m=0.03, count=1000, prominence=1.0, role=role, area_m2=1.0)
        s.mask = np.zeros(shape, bool)
        s.mask[rows, cols] = True
        return s

    ground = surface(0.0, FLOOR, slice(10, 110), slice(10, 110))
    first_ceiling = surface(2.7, CEILING, slice(10, 110), slice(10, 110))
    first = surface(3.0, FLOOR, slice(10, 110), slice(10, 110))
    top_ceiling = surface(6.0, CEILING, slice(10, 110), slice(10, 110))
    lifted = surface(6.03, FLOOR, slice(20, 60), slice(20, 60))
    levels, notes = pair_levels([ground, first_ceiling, first, top_ceiling, lifted])
    assert [round(level.floor.z, 2) for level in levels] == [0.0, 3.0]
    assert any("z=6.03 m left out" in n and "less than a slab" in n for n in notes), notes
    # a real floor a slab's thickness over that ceiling (a room on the roof) is still a storey
    roof_room = surface(6.25, FLOOR, slice(20, 60), slice(20, 60))
    levels, _ = pair_levels([ground, first_ceiling, first, top_ceiling, roof_room])
    assert [round(level.floor.z, 2) for level in levels] == [0.0, 3.0, 6.25]


def test_a_gallery_over_part_of_a_double_height_hall_is_its_own_storey_named_level_0_5():
    """A ground storey 5.4 m high with a gallery 2.6 m up over part of its largest room, under the
    same ceiling: the gallery's floor and the hall's shared one ceiling, so the gallery was left
    out as "a platform or furniture level". It is a storey of its own, "Level 0.5" between
    Level 0 and Level 1, with no walls of its own (the hall's stay the ground storey's), and the
    warnings say it is a mezzanine."""
    cloud, truth = _simulated_site(mezzanine=True)
    state = run(cloud, _fast_params(), stop_after="walls")
    b = state.building
    assert [s.name for s in b.storeys] == ["Level 0", "Level 0.5", "Level 1"], b.warnings
    assert [round(s.elevation, 2) for s in b.storeys] == pytest.approx([s.elevation for s in truth.storeys], abs=0.02)
    walls = {s.name: sum(w.storey_id == s.id for w in b.walls) for s in b.storeys}
    assert walls["Level 0.5"] == 0 and walls["Level 1"] == sum(w.storey_id == "S1" for w in truth.walls), walls
    assert any("mezzanine" in w and "z=2.56 m" in w for w in b.warnings), b.warnings
    # the gallery's slab is the gallery (out to the outer faces of the hall's walls it meets), not the
    # whole storey its band crosses with holes for the hall
    from shapely.geometry import Polygon
    gallery = Polygon(next(sl for sl in b.slabs if sl.storey_id == b.storeys[1].id).outline)
    truth_gallery = Polygon(next(sl for sl in truth.slabs if sl.storey_id == "S0.5").outline)
    assert gallery.intersection(truth_gallery).area >= 0.9 * truth_gallery.area
    assert gallery.area <= 1.6 * truth_gallery.area, (gallery.area, truth_gallery.area)
    assert next(sl for sl in b.slabs if sl.storey_id == b.storeys[1].id).voids == []


def test_a_gallery_has_its_floor_within_its_halls_rooms_as_spaces():
    """A gallery has no walls of its own, so no walls close a room on it: its spaces are its floor
    slab within the rooms of the hall under the same ceiling (a gallery over two rooms has one space
    in each). A storey with no walls that is no gallery gets none."""
    from cloud2ifc.engine.model import Slab, Space, Storey
    from cloud2ifc.engine.stages.spaces import gallery_rooms

    def box(x0, y0, x1, y1):
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    hall, gallery = Storey(id="S0", elevation=0.0, height=5.4), Storey(id="S1", elevation=2.6, height=2.8)
    roof = Storey(id="S2", elevation=5.7, height=2.6)
    spaces = [Space(id="a", storey_id="S0", outline=box(0, 0, 5, 4)), Space(id="b", storey_id="S0", outline=box(5, 0, 10, 4))]
    slabs = [Slab(id="SL1", kind="intermediate", storey_id="S1", outline=box(3, 0, 7, 2)),
             Slab(id="SL2", kind="intermediate", storey_id="S2", outline=box(0, 0, 10, 4))]
    rooms = gallery_rooms(gallery, [hall, gallery, roof], slabs, spaces)
    assert [round(r.area, 2) for r in rooms] == [4.0, 4.0] and [r.bounds[0] for r in rooms] == [3.0, 5.0]
    assert gallery_rooms(roof, [hall, gallery, roof], slabs, spaces) == []


def test_a_site_sloping_away_steeply_with_stations_far_down_it_is_never_a_storey():
    """Terrain falling 20 % away from the building, outside stations 8-18 m out on it (the lowest
    over a metre under the ground floor, their points reaching 4 m down the slope): the two storeys
    and their walls as on a level site, no storey on the terrain."""
    cloud, truth = _simulated_site(seed=2, terrain_drop_m=0.3, terrain_slope_pct=20.0,
                                   scan=dict(outside_distance_m=(8.0, 18.0)))
    assert np.asarray(cloud.stations)[:, 2].min() < -0.9 and cloud.xyz[:, 2].min() < -3.0
    state = run(cloud, _fast_params(), stop_after="walls")
    b = state.building
    assert [(s.name, round(s.elevation, 2)) for s in b.storeys] == [(s.name, s.elevation) for s in truth.storeys], \
        b.warnings
    assert [sum(w.storey_id == s.id for w in b.walls) for s in b.storeys] == \
        [sum(w.storey_id == s.id for w in truth.walls) for s in truth.storeys]


def test_a_wing_floor_too_faint_for_the_whole_scan_is_found_under_its_own_ceiling():
    """A split-level wing's floor that furniture hides to a few thousand points is no peak of the
    whole scan's histogram (8905 lost its wing storey so), but it is the peak under the wing's
    ceiling part: hidden_floors finds it there, paired with that ceiling, and leaves out a peak
    whose band an existing surface already has."""
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.core.zhist import ZHistogram
    from cloud2ifc.engine.products import CEILING, Surface
    from cloud2ifc.engine.stages.slabs import find_surfaces, hidden_floors
    rng = np.random.default_rng(2)

    def plane(n, x0, x1, y0, y1, z):
        return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), z + rng.normal(0, 0.003, n)])

    main = [plane(400_000, 0, 10, 0, 8, z) for z in (0.0, 2.8, 3.1, 5.9)]     # the main storeys' floors, ceilings
    wing = [plane(3_000, 10.4, 14, 1, 6, 1.55), plane(60_000, 10.4, 14, 1, 6, 4.0)]   # faint floor, its ceiling
    walls = np.column_stack([rng.uniform(0, 14, 300_000), rng.uniform(0, 8, 300_000), rng.uniform(0, 6, 300_000)])
    cloud = PointCloud(np.concatenate(main + wing + [walls]).astype(np.float32))
    hist = ZHistogram(0.01)
    hist.add(cloud.xyz)
    surfaces = find_surfaces(hist)[0]
    assert not any(abs(s.z - 1.55) < 0.05 for s in surfaces)       # no peak of the whole scan
    grid = Grid.covering(0, 0, 14, 8, 0.1)
    ceiling = Surface(z=4.0, half_width_m=0.03, count=60_000, prominence=1.0, role=CEILING, z_lo=3.97, z_hi=4.03)
    ceiling.mask = np.zeros((grid.rows, grid.cols), bool)
    ceiling.mask[10:60, 104:140] = True
    found = hidden_floors(cloud, [ceiling], surfaces, hist, grid, (2.0, 8.0), 1_000_000)
    assert [(round(f.z, 2), c) for f, c in found] == [(1.55, ceiling)]
    assert hidden_floors(cloud, [ceiling], surfaces + [found[0][0]], hist, grid, (2.0, 8.0), 1_000_000) == []

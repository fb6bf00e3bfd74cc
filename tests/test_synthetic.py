"""The scanner simulator: deterministic, consistent truth, and the effects a real survey shows."""
import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from cloud2ifc.engine.sim.scanner import (GLASS, BuildingSpec, Scene, ScanSpec, make_building, make_scene,
                              realistic_building, scan_building, scanner_stations, simple_building,
                              simulate)

COARSE = 1.0  # deg; enough points to measure faces, fast enough for unit tests


def wall_frame(cloud, wall):
    """(u along axis from start, v to the left of the axis, z) of every point."""
    rel = cloud.xyz[:, :2].astype(np.float64) - np.asarray(wall.start)
    return rel @ wall.direction, rel @ wall.normal, cloud.xyz[:, 2].astype(np.float64)


def face_points(cloud, truth, wall, side, band_m=0.03):
    """Points on one face (side=+1 left/inner for façade walls, -1 right/outer) away from openings
    and ends."""
    u, v, z = wall_frame(cloud, wall)
    keep = (u > 0.6) & (u < wall.length - 0.6) & (z > wall.base_z + 0.1) & (z < wall.base_z + wall.height - 0.1)
    for o in truth.openings_of(wall.id):
        keep &= (u < o.u_start_m - 0.1) | (u > o.u_start_m + o.width_m + 0.1)
    return keep & (np.abs(v - side * wall.thickness / 2) < band_m)


@pytest.fixture(scope="module")
def simple():
    return simple_building(seed=0, storeys=2)


@pytest.fixture(scope="module")
def rotated():
    spec = BuildingSpec(storeys=2, seed=4, rotation_deg=27.0, survey_offset=(512000.0, 5412000.0, 250.0),
                        non_orthogonal_wall=True, furniture=True, ceiling_lamps=True, footprint="L")
    return simulate(spec, ScanSpec(seed=4, angular_step_deg=COARSE))


def test_same_seed_gives_the_same_points():
    spec, scan = BuildingSpec(storeys=1, seed=5, furniture=True), ScanSpec(seed=5, angular_step_deg=2.0)
    a, ta = simulate(spec, scan)
    b, tb = simulate(spec, scan)
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.scan_index, b.scan_index)
    assert ta.to_dict() == tb.to_dict()
    c, _ = simulate(spec, ScanSpec(seed=6, angular_step_deg=2.0))
    assert len(c) != len(a) or not np.array_equal(c.xyz, a.xyz)


@pytest.mark.parametrize("seed,footprint,tilted", [(0, "rect", False), (1, "rect", True), (2, "L", True),
                                                   (3, "L", False), (11, "rect", True), (12, "L", True)])
def test_truth_is_consistent(seed, footprint, tilted):
    truth = make_building(BuildingSpec(storeys=3, seed=seed, footprint=footprint, non_orthogonal_wall=tilted))
    footprint_poly = Polygon(truth.slabs[0].outline)
    assert 10 * 8 - 1e-6 <= footprint_poly.envelope.area
    assert [s.kind for s in truth.slabs] == ["floor", "intermediate", "intermediate", "roof"]
    for below, above in zip(truth.storeys, truth.storeys[1:]):
        slab = next(s for s in truth.slabs if s.storey_id == above.id)
        assert above.elevation == pytest.approx(below.elevation + below.height + slab.thickness)
    for storey in truth.storeys:
        assert 2.6 <= storey.height <= 3.4
        walls = truth.walls_of(storey.id)
        assert 3 <= len(truth.spaces_of(storey.id)) <= 6
        for wall in walls:
            assert wall.base_z == storey.elevation and wall.height == storey.height
            lo, hi = (0.25, 0.5) if wall.is_external else (0.08, 0.25)
            assert lo <= wall.thickness <= hi
            for p in (wall.start, wall.end):
                assert footprint_poly.buffer(1e-6).contains(Point(p))
                others = [LineString([w.start, w.end]) for w in walls if w is not wall]
                assert min(o.distance(Point(p)) for o in others) < 1e-6, f"{wall.id} end not on another axis"
            spans = sorted((o.u_start_m, o.u_start_m + o.width_m) for o in truth.openings_of(wall.id))
            for (a0, a1), (b0, _) in zip(spans, spans[1:]):
                assert a1 < b0, f"openings overlap in {wall.id}"
            for o in truth.openings_of(wall.id):
                assert 0 < o.u_start_m and o.u_start_m + o.width_m < wall.length
                assert o.sill_m + o.height_m < wall.height
                if o.kind == "door":
                    assert o.sill_m == 0 and 2.0 <= o.height_m <= 2.3
                else:
                    assert wall.is_external and 0.8 <= o.sill_m <= 1.0 and 0.8 <= o.width_m <= 1.6
        rooms = [Polygon(s.outline) for s in truth.spaces_of(storey.id)]
        for i, room in enumerate(rooms):
            assert footprint_poly.contains(room)
            assert room.area == pytest.approx(truth.spaces_of(storey.id)[i].area_m2, rel=1e-6)
            assert all(room.intersection(other).area < 1e-6 for other in rooms[i + 1:])
    if tilted:
        assert any(60 - 1e-6 <= abs(np.degrees(np.arctan2(w.direction[1], w.direction[0]))) % 180 <= 75 + 1e-6
                   or 105 - 1e-6 <= abs(np.degrees(np.arctan2(w.direction[1], w.direction[0]))) % 180 <= 120 + 1e-6
                   for w in truth.walls)


def test_point_counts_are_plausible(simple):
    cloud, truth = simple
    per_storey = len(cloud) / len(truth.storeys)
    assert 0.5e6 <= per_storey <= 2.5e6
    assert cloud.xyz.dtype == np.float32
    assert cloud.scan_index.max() + 1 == len(scanner_stations(truth, ScanSpec(), make_scene(truth)))


def test_points_lie_on_the_truth_faces(simple):
    cloud, truth = simple
    cloud = cloud.subset(slice(None, None, 7))
    for wall in truth.walls:
        u, v, z = wall_frame(cloud, wall)
        inside = face_points(cloud, truth, wall, +1, band_m=0.05)
        # the scanned face sits at half the thickness from the axis, within the range noise
        assert np.median(np.abs(v[inside] - wall.thickness / 2)) < 0.004, wall.id


def test_rotation_and_survey_offset_apply_to_cloud_and_truth(rotated):
    cloud, truth = rotated
    assert np.allclose(cloud.origin, [512000.0, 5412000.0, 250.0]) and truth.origin == [512000.0, 5412000.0, 250.0]
    unrotated = make_building(BuildingSpec(storeys=2, seed=4, footprint="L", non_orthogonal_wall=True))
    a = np.radians(27.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    for w0, w in zip(unrotated.walls, truth.walls):
        assert np.allclose(rot @ w0.start, w.start) and np.allclose(rot @ w0.end, w.end)
    checked = 0
    for wall in truth.walls_of("S0"):
        u, v, z = wall_frame(cloud, wall)
        inner = face_points(cloud, truth, wall, +1, band_m=0.05)
        if inner.sum() > 200:
            checked += 1
            # furniture in front of a face adds points off it; the face itself is within noise
            near = np.abs(v[inner] - wall.thickness / 2) < 0.006
            assert near.mean() > 0.8, wall.id
    assert checked >= 5


def test_a_box_in_front_of_a_wall_leaves_a_shadow():
    truth = make_building(BuildingSpec(storeys=1, seed=3))
    scan = ScanSpec(seed=3, angular_step_deg=0.5, outside_stations=False)
    base = make_scene(truth)
    station = scanner_stations(truth, scan, base)[0]
    bare = scan_building(truth, scan, base)
    # aim at the nearest wall point the first station sees at its own height
    own = bare.xyz[(bare.scan_index == 0) & (np.abs(bare.xyz[:, 2] - station[2]) < 0.05)].astype(np.float64)
    own_range = np.linalg.norm(own - station, axis=1)
    target = own[np.argmin(np.where(own_range > 2.0, own_range, np.inf))]
    box_centre = station + 0.6 * (target - station)  # far enough not to move the station
    occluder = Scene(box_centre[None], np.eye(3)[None], np.array([[0.25, 0.25, 0.25]]), np.array([0], np.int8), ["box"])
    scene = Scene(np.r_[base.centres, occluder.centres], np.r_[base.axes, occluder.axes],
                  np.r_[base.half_sizes, occluder.half_sizes], np.r_[base.material, occluder.material],
                  base.labels + occluder.labels)

    def points_behind_the_box(cloud):
        p = cloud.xyz[cloud.scan_index == 0].astype(np.float64)
        d = p - station
        rng = np.linalg.norm(d, axis=1)
        along = (box_centre - station) @ d.T / rng
        closest = station + (along / rng)[:, None] * d
        in_cone = (along > 0) & (np.linalg.norm(closest - box_centre, axis=1) < 0.15)
        return int((in_cone & (rng > np.linalg.norm(box_centre - station) + 0.5)).sum())

    assert np.allclose(scanner_stations(truth, scan, scene)[0], station)
    without = points_behind_the_box(bare)
    with_box = points_behind_the_box(scan_building(truth, scan, scene))
    assert without > 100
    assert with_box == 0


@pytest.mark.parametrize("outside", [False, True])
def test_exterior_walls_are_one_sided_without_outside_stations(outside):
    truth = make_building(BuildingSpec(storeys=1, seed=1))
    cloud = scan_building(truth, ScanSpec(seed=1, angular_step_deg=COARSE, outside_stations=outside))
    ratios = []
    for wall in (w for w in truth.walls if w.is_external):
        inner = face_points(cloud, truth, wall, +1).sum()
        outer = face_points(cloud, truth, wall, -1).sum()
        ratios.append(outer / max(inner, 1))
    if outside:
        assert min(ratios) > 0.05  # every façade side seen from outside
    else:
        assert max(ratios) < 0.005


def test_inside_only_fraction_leaves_some_facades_one_sided():
    truth = make_building(BuildingSpec(storeys=1, seed=2))
    cloud = scan_building(truth, ScanSpec(seed=2, angular_step_deg=COARSE, inside_only_rooms_fraction=0.5))
    seen = [face_points(cloud, truth, w, -1).sum() > 100 for w in truth.walls if w.is_external]
    assert sum(seen) == 2  # half of the 4 sides


def test_glass_returns_only_a_fraction_of_the_rays():
    truth = make_building(BuildingSpec(storeys=1, seed=7))
    scene = make_scene(truth)
    glass = scene.material == GLASS

    def on_glass(cloud):
        xyz = cloud.xyz.astype(np.float64)
        count = 0
        for k in np.flatnonzero(glass):  # pane volume, less 2 cm at the edges (the reveals)
            local = (xyz - scene.centres[k]) @ scene.axes[k].T
            count += int(np.all(np.abs(local) <= scene.half_sizes[k] + [-0.02, 0.01, -0.02], axis=1).sum())
        return count

    def count(fraction):
        cloud = scan_building(truth, ScanSpec(seed=7, angular_step_deg=COARSE, glass_return_fraction=fraction,
                                              range_noise_m=0.0), scene)
        return on_glass(cloud)

    opaque, sparse = count(1.0), count(0.03)
    assert opaque > 2000
    assert 0.015 < sparse / opaque < 0.05


@pytest.mark.slow
def test_realistic_building_is_harder():
    cloud, truth = realistic_building(seed=1, storeys=2)
    assert cloud.origin[0] > 500000 and truth.origin == list(cloud.origin)
    angle = np.degrees(np.arctan2(*truth.walls[0].direction[::-1])) % 90
    assert 15 <= angle <= 40
    assert 0.5e6 <= len(cloud) / 2 <= 4e6
    one_sided = [face_points(cloud, truth, w, -1).sum() < 50 for w in truth.walls_of("S0") if w.is_external]
    assert any(one_sided) and not all(one_sided)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_scanned_slabs_are_the_truth_outlines(seed):
    """The boxes the scanner sees for a slab cover its outline exactly, L-shaped ones included."""
    from shapely import union_all
    truth = make_building(BuildingSpec(seed=seed, storeys=1, footprint="L", rotation_deg=20.0 * seed))
    scene = make_scene(truth)
    for slab in truth.slabs:
        boxes = []
        for c, axes, half, label in zip(scene.centres, scene.axes, scene.half_sizes, scene.labels):
            if label == f"slab {slab.id}":
                u, v = axes[0, :2] * half[0], axes[1, :2] * half[1]
                boxes.append(Polygon([c[:2] - u - v, c[:2] + u - v, c[:2] + u + v, c[:2] - u + v]))
        outline = Polygon(slab.outline)
        assert union_all(boxes).symmetric_difference(outline).area < 1e-4 * outline.area, slab.id

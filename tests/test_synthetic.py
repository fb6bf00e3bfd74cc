"""The scanner simulator: deterministic, consistent truth, and the effects a real survey shows."""
import numpy as np
import pytest
import shapely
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


# ------------------------------------------------------------------------------------------
# Survey realism, clutter and sites (all off by default)
# ------------------------------------------------------------------------------------------
def distance_to_scene(scene, xyz, labels=None):
    """(N,) distance of every point to the nearest surface of the scene's boxes (or of those whose
    label starts with one of `labels`)."""
    keep = [k for k, lab in enumerate(scene.labels) if labels is None or lab.startswith(tuple(labels))]
    best = np.full(len(xyz), np.inf)
    for k0 in range(0, len(keep), 32):
        ks = keep[k0:k0 + 32]
        local = np.einsum("kji,nki->nkj", scene.axes[ks], xyz[:, None, :] - scene.centres[ks][None])
        q = np.abs(local) - scene.half_sizes[ks][None]
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=2)
        inside = np.minimum(q.max(axis=2), 0.0)
        best = np.minimum(best, np.abs(outside + inside).min(axis=1))
    return best


@pytest.fixture(scope="module")
def plain():
    """A 1-storey building scanned coarsely from inside only, and its scene."""
    truth = make_building(BuildingSpec(storeys=1, seed=8, survey_offset=(512000.0, 5412000.0, 250.0)))
    return truth, make_scene(truth)


def _scan_plain(plain, **options):
    truth, scene = plain
    return scan_building(truth, ScanSpec(seed=8, angular_step_deg=2.0, outside_stations=False, **options), scene)


def test_stray_points_lie_at_the_distance_asked_and_glitches_at_the_survey_zero(plain):
    truth, scene = plain
    cloud = _scan_plain(plain, stray_points=30, stray_range_m=(500.0, 900.0), origin_glitch_points=7)
    world = cloud.world_xyz()
    at_zero = np.linalg.norm(world, axis=1) < 1.0
    assert at_zero.sum() == 7
    stations = scanner_stations(truth, ScanSpec(seed=8, outside_stations=False), scene) + cloud.origin
    nearest = np.min(np.linalg.norm(world[~at_zero, None] - stations[None], axis=2), axis=1)
    assert ((nearest > 450) & (nearest < 950)).sum() == 30
    assert (nearest > 100).sum() == 30  # and no others far away


def test_registration_error_moves_each_station_by_its_own_pose(plain):
    from cloud2ifc.engine.sim.scanner import registration_errors
    truth, scene = plain
    exact = _scan_plain(plain)
    scan = ScanSpec(seed=8, angular_step_deg=2.0, outside_stations=False, registration_error_m=0.02,
                    registration_error_deg=0.1)
    moved = scan_building(truth, scan, scene)
    stations = scanner_stations(truth, scan, scene)
    rotations, translations = registration_errors(scan, len(stations))
    assert len(stations) >= 3 and np.allclose(translations[0], 0) and np.allclose(rotations[0], np.eye(3))
    assert np.median(np.linalg.norm(translations[1:, :2], axis=1)) > 0.01
    for s, origin in enumerate(stations):
        a = exact.xyz[exact.scan_index == s].astype(np.float64)
        b = moved.xyz[moved.scan_index == s].astype(np.float64)
        expected = (a - origin) @ rotations[s].T + origin + translations[s]
        assert np.abs(b - expected).max() < 1e-4, s
        if s:
            assert np.median(np.linalg.norm(b - a, axis=1)) > 0.002, s


def test_mixed_pixels_put_points_between_foreground_and_background(plain):
    truth, scene = plain
    clean = _scan_plain(plain, range_noise_m=0.0)
    mixed = _scan_plain(plain, range_noise_m=0.0, mixed_pixel_probability=1.0)
    off_clean = distance_to_scene(scene, clean.xyz.astype(np.float64)) > 0.03
    off_mixed = distance_to_scene(scene, mixed.xyz.astype(np.float64)) > 0.03
    assert off_clean.mean() < 0.001
    assert off_mixed.mean() > 0.005
    assert len(mixed) == len(clean)
    # a floor seen at a grazing angle is no depth edge: nothing is pushed through it
    rooms = shapely.union_all([Polygon(s.outline).buffer(-0.2) for s in truth.spaces])
    xyz = mixed.xyz.astype(np.float64)
    under = shapely.contains_xy(rooms, xyz[:, 0], xyz[:, 1]) & (xyz[:, 2] < truth.storeys[0].elevation - 0.02)
    assert under.sum() < 1e-4 * len(mixed)


def test_range_noise_grows_with_distance(plain):
    from cloud2ifc.engine.sim.scanner import cast_rays
    truth, scene = plain
    cloud = _scan_plain(plain, range_noise_m=0.0, range_noise_per_m=0.002)
    stations = scanner_stations(truth, ScanSpec(seed=8, outside_stations=False), scene)
    ranges, errors = [], []
    for s, origin in enumerate(stations):
        rel = cloud.xyz[cloud.scan_index == s].astype(np.float64) - origin
        r = np.linalg.norm(rel, axis=1)
        exact, _, _ = cast_rays(scene, origin, rel / r[:, None], glass_return_fraction=0.0)
        ranges.append(r)
        errors.append(r - exact)
    r, err = np.concatenate(ranges), np.abs(np.concatenate(errors))
    near, far = r < 3.0, r > 7.0
    assert near.sum() > 500 and far.sum() > 500
    assert np.median(err[far]) > 2.0 * np.median(err[near])
    # |N(0, 0.002 r)| has the median 0.6745 * 0.002 r
    assert np.median(err[far] / r[far]) == pytest.approx(0.6745 * 0.002, rel=0.15)
    assert np.median(err[near] / r[near]) == pytest.approx(0.6745 * 0.002, rel=0.15)


def test_far_returns_are_lost_and_coarse_stations_are_thin(plain):
    truth, scene = plain
    stations = scanner_stations(truth, ScanSpec(seed=8, outside_stations=False), scene)

    def ranges(cloud):
        return np.linalg.norm(cloud.xyz.astype(np.float64) - stations[cloud.scan_index], axis=1)

    full, lossy = ranges(_scan_plain(plain)), ranges(_scan_plain(plain, range_half_return_m=6.0))
    assert (lossy < 2.0).sum() > 0.9 * (full < 2.0).sum()
    assert (lossy > 8.0).sum() < 0.45 * (full > 8.0).sum()
    coarse = _scan_plain(plain, coarse_station_fraction=1.0, coarse_step_factor=2.0)
    assert 0.2 < len(coarse) / len(full) < 0.3


@pytest.fixture(scope="module")
def site():
    """One storey with a basement, a split-level wing and a parapet on terrain 0.8 m above the ground
    floor, with clutter, open doors, outdoor objects and a neighbour's facade; scanned coarsely with
    raised outside stations."""
    spec = BuildingSpec(storeys=1, seed=21, basement=True, split_level=True, parapet_height_m=0.8,
                        terrain_drop_m=-0.8, furniture=True, clutter_per_room=3, open_door_fraction=1.0,
                        outdoor_objects=True, neighbour_distance_m=5.0, rotation_deg=15.0)
    scan = ScanSpec(seed=21, angular_step_deg=2.0, outside_raised_fraction=0.5)
    truth = make_building(spec)
    scene = make_scene(truth, spec)
    return spec, scan, truth, scene, scan_building(truth, scan, scene)


def test_site_truth_names_the_storeys(site):
    spec, scan, truth, scene, cloud = site
    assert [(s.id, s.name) for s in truth.storeys] == [("S-1", "Level -1"), ("S0", "Level 0"),
                                                        ("S0.5", "Level 0.5")]
    basement, ground, split = truth.storeys
    assert basement.elevation + basement.height == pytest.approx(truth.slabs[1].bottom_z)
    above = next(s for s in truth.slabs if s.kind == "roof" and s.storey_id == "S0")
    assert split.elevation == pytest.approx(above.top_z / 2, abs=0.01)
    assert not [o for o in truth.openings if o.kind == "window" and truth.wall(o.wall_id).storey_id == "S-1"]
    wing = Polygon(next(s for s in truth.slabs if s.id == "SL0.5").outline)
    assert len(truth.walls_of("S0.5")) == 3 and len(truth.spaces_of("S0.5")) == 1
    assert wing.buffer(1e-6).contains(Polygon(truth.spaces_of("S0.5")[0].outline))
    assert not any(lab.startswith(("parapet", "terrain", "foundation")) for lab in
                   [w.id for w in truth.walls] + [s.name for s in truth.storeys])


def _floor_points(cloud, truth, storey_id):
    storey = truth.storey(storey_id)
    rooms = shapely.union_all([Polygon(s.outline).buffer(-0.3) for s in truth.spaces_of(storey_id)])
    xyz = cloud.xyz.astype(np.float64)
    band = np.abs(xyz[:, 2] - storey.elevation) < 0.03
    return int(shapely.contains_xy(rooms, xyz[band, 0], xyz[band, 1]).sum())


def test_split_level_and_basement_floors_are_scanned_at_their_heights(site):
    spec, scan, truth, scene, cloud = site
    for sid in ("S-1", "S0", "S0.5"):
        assert _floor_points(cloud, truth, sid) > 300, sid


def test_raised_terrain_lies_at_its_offset_and_stops_at_the_building(site):
    spec, scan, truth, scene, cloud = site
    plan = shapely.union_all([Polygon(s.outline) for s in truth.slabs])
    xyz = cloud.xyz.astype(np.float64)
    ring = shapely.contains_xy(plan.buffer(8.0), xyz[:, 0], xyz[:, 1]) & \
        ~shapely.contains_xy(plan.buffer(1.0), xyz[:, 0], xyz[:, 1])
    z = xyz[ring, 2]
    assert np.abs(z - 0.8).min() < 0.01
    ground = np.abs(z - 0.8) < 0.02
    assert ground.sum() > 0.3 * ring.sum()
    assert (np.abs(z) < 0.02).sum() < 0.01 * ground.sum()   # no ground at the floor's level outside


def test_parapet_stands_on_the_roof(site):
    spec, scan, truth, scene, cloud = site
    roof = next(s for s in truth.slabs if s.kind == "roof" and s.storey_id == "S0")
    outline = Polygon(roof.outline)
    xyz = cloud.xyz.astype(np.float64)
    band = (xyz[:, 2] > roof.top_z + 0.1) & (xyz[:, 2] < roof.top_z + spec.parapet_height_m - 0.05)
    near_edge = shapely.distance(outline.exterior, shapely.points(xyz[band, :2])) < 0.25
    assert near_edge.sum() > 100


def test_clutter_leaves_and_outdoor_objects_are_in_the_scene_and_the_cloud(site):
    spec, scan, truth, scene, cloud = site
    labels = np.array([lab.split()[0] for lab in scene.labels])
    frame = np.arctan2(truth.walls[0].direction[1], truth.walls[0].direction[0])
    angle = np.degrees(np.arctan2(scene.axes[:, 0, 1], scene.axes[:, 0, 0]) - frame) % 90
    oblique = (angle > 5) & (angle < 85)
    assert oblique[np.isin(labels, ["desk", "chair", "shelf", "cabinet"])].sum() >= 3
    assert oblique[labels == "leaf"].sum() >= 2
    plan = shapely.union_all([Polygon(s.outline) for s in truth.slabs])
    xyz = cloud.xyz.astype(np.float64)
    for kind in ("hedge", "vehicle", "fence", "neighbour"):
        ks = np.flatnonzero(labels == kind)
        assert len(ks), kind
        for k in ks:
            u, v = scene.axes[k, 0, :2] * scene.half_sizes[k, 0], scene.axes[k, 1, :2] * scene.half_sizes[k, 1]
            c = scene.centres[k, :2]
            foot = Polygon([c - u - v, c + u - v, c + u + v, c - u + v])
            gap = foot.distance(Polygon(truth.slabs[0].outline))
            if kind == "neighbour":
                assert gap == pytest.approx(spec.neighbour_distance_m, abs=0.01)
            else:
                assert gap > 1.0 and foot.distance(plan) > 1.0, kind
        on = distance_to_scene(Scene(scene.centres[ks], scene.axes[ks], scene.half_sizes[ks], scene.material[ks],
                                     [scene.labels[k] for k in ks]), xyz) < 0.01
        assert on.sum() > 50, kind


def test_raised_outside_stations_look_at_the_upper_storeys(site):
    spec, scan, truth, scene, cloud = site
    stations = scanner_stations(truth, scan, scene)
    outside = stations[~shapely.contains_xy(shapely.union_all([Polygon(s.outline) for s in truth.slabs]),
                                            stations[:, 0], stations[:, 1])]
    height = outside[:, 2] - 0.8   # above the raised terrain
    assert np.any(np.abs(height - 1.5) < 1e-6)
    raised = height[np.abs(height - 1.5) > 1e-6]
    assert len(raised) and np.all((raised >= 3.0) & (raised <= 6.0))


@pytest.mark.parametrize("drop,slope", [(1.25, 0.0), (0.3, 10.0)])
def test_sunken_and_sloping_terrain(drop, slope):
    spec = BuildingSpec(storeys=1, seed=9, terrain_drop_m=drop, terrain_slope_pct=slope, foundation_walls=True)
    truth = make_building(spec)
    scene = make_scene(truth, spec)
    cloud = scan_building(truth, ScanSpec(seed=9, angular_step_deg=2.0), scene)
    plan = Polygon(truth.slabs[0].outline)
    xyz = cloud.xyz.astype(np.float64)
    ring = shapely.contains_xy(plan.buffer(10.0), xyz[:, 0], xyz[:, 1]) & \
        ~shapely.contains_xy(plan.buffer(0.5), xyz[:, 0], xyz[:, 1])
    ground = xyz[ring & (distance_to_scene(scene, xyz, ["terrain"]) < 0.01)]
    assert len(ground) > 1000
    # least-squares plane z = a x + b y + c through the terrain points, compared at the centre
    fit, *_ = np.linalg.lstsq(np.c_[ground[:, :2], np.ones(len(ground))], ground[:, 2], rcond=None)
    centre = np.asarray(plan.centroid.coords[0])
    assert fit[:2] @ centre + fit[2] == pytest.approx(-drop, abs=0.01)
    assert 100 * np.hypot(*fit[:2]) == pytest.approx(slope, abs=0.1)
    under = shapely.contains_xy(plan.buffer(-0.5), xyz[:, 0], xyz[:, 1])
    below_slab = (xyz[:, 2] < truth.slabs[0].bottom_z - 0.05) & under
    assert below_slab.sum() == 0   # the building stands on its foundations, nothing seen under it


def test_realistic_spec_turns_everything_on_and_is_deterministic():
    from cloud2ifc.engine.sim.scanner import SITES, realistic_spec
    spec, scan = realistic_spec(5)
    assert realistic_spec(5) == (spec, scan)
    assert spec.clutter_per_room >= 2 and spec.outdoor_objects and spec.open_door_fraction > 0
    assert scan.registration_error_m > 0 and scan.mixed_pixel_probability > 0 and scan.stray_points > 0
    assert scan.range_noise_per_m > 0 and scan.range_half_return_m and scan.outside_raised_fraction > 0
    by_site = {s: realistic_spec(5, site=s)[0] for s in SITES}
    assert by_site["raised"].terrain_drop_m == -0.8 and by_site["sunken"].terrain_drop_m == 1.25
    assert by_site["sloping"].terrain_slope_pct > 0 and by_site["basement"].basement
    assert by_site["split level"].split_level
    with pytest.raises(ValueError, match="site"):
        realistic_spec(5, site="moon")


def test_the_garage_site_is_opt_in_and_leaves_the_rest_of_the_survey_as_drawn():
    """realistic_spec(seed, site="garage") is the level site's survey with a ground-floor room a
    step of 0.15-0.5 m down; it is never drawn, so every drawn site stays what it was."""
    import dataclasses
    from cloud2ifc.engine.sim.scanner import OPT_IN_SITES, SITES, realistic_spec
    assert "garage" in OPT_IN_SITES and "garage" not in SITES
    for seed in range(5):
        garage, scan = realistic_spec(seed, site="garage")
        level, level_scan = realistic_spec(seed, site="level")
        assert 0.15 <= garage.garage_step_m <= 0.5 and level.garage_step_m == 0.0
        assert dataclasses.replace(garage, terrain_drop_m=level.terrain_drop_m, garage_step_m=0.0) == level
        assert scan == level_scan
    truth = make_building(realistic_spec(0, site="garage")[0])
    ground, step = (next(sl for sl in truth.slabs if sl.id == k) for k in ("SL0", "SL0G"))
    assert step.storey_id == "S0" and step.top_z == pytest.approx(ground.top_z - realistic_spec(0, site="garage")[0].garage_step_m)
    assert [st.id for st in truth.storeys] == ["S0", "S1"]


def test_the_steep_slope_and_mezzanine_sites_are_opt_in_and_leave_the_drawn_sites_as_they_were():
    """realistic_spec(seed, site="steep slope") is a site falling 15-25 % with the outside stations
    8-18 m out; site="mezzanine" a level site whose ground storey is a double-height hall with a
    gallery, "Level 0.5" in the truth with no walls. Neither is drawn: the drawn sites stay."""
    import dataclasses
    from cloud2ifc.engine.sim.scanner import OPT_IN_SITES, SITES, realistic_spec
    assert {"steep slope", "mezzanine"} <= set(OPT_IN_SITES) and not {"steep slope", "mezzanine"} & set(SITES)
    for seed in range(5):
        steep, steep_scan = realistic_spec(seed, site="steep slope")
        level, level_scan = realistic_spec(seed, site="level")
        assert 15 <= steep.terrain_slope_pct <= 25 and steep_scan.outside_distance_m == (8.0, 18.0)
        assert dataclasses.replace(steep_scan, outside_distance_m=level_scan.outside_distance_m) == level_scan
        mezzanine, mezzanine_scan = realistic_spec(seed, site="mezzanine")
        assert mezzanine.mezzanine and mezzanine_scan == level_scan
        assert dataclasses.replace(mezzanine, terrain_drop_m=level.terrain_drop_m, mezzanine=False) == level
    truth = make_building(realistic_spec(0, site="mezzanine")[0])
    assert [st.name for st in truth.storeys] == ["Level 0", "Level 0.5", "Level 1"]
    ground, gallery = truth.storeys[0], truth.storeys[1]
    assert ground.height > 4.8 and gallery.elevation + gallery.height == pytest.approx(ground.elevation + ground.height)
    assert not [w for w in truth.walls if w.storey_id == "S0.5"] and len(truth.spaces_of("S0.5")) == 1


def test_default_spec_adds_none_of_the_new_objects():
    truth = make_building(BuildingSpec(storeys=2, seed=3))
    scene = make_scene(truth, BuildingSpec(storeys=2, seed=3))
    assert {lab.split()[0] for lab in scene.labels} == {"wall", "glass", "slab", "terrain"}
    assert scene.labels.count("terrain") == 1 and [s.id for s in truth.storeys] == ["S0", "S1"]

"""Simulated scans of two architect-made IFC models (engine.synthetic_ifc): the truth read from the IFC,
the scan's occlusion, and the whole pipeline scored against the truth (issue 7, item 1)."""
import time

import numpy as np
import pytest

from cloud2ifc.engine.sim.scanner import GLASS
from cloud2ifc.engine.sim.ifc_scenes import (TAG_LINING, TAG_LOW_WALL, TAG_NO_ROOM, TAG_NOT_PRISMATIC, ifc_scene, ifc_truth,
                                  render_station, room_stations, scan_ifc, scoring_truth,
                                  terrain_stations)

from shared_data import IFC_MODELS as IFC_DIR
FZK = IFC_DIR / "AC20-FZK-Haus.ifc"
DUPLEX = IFC_DIR / "webifc_duplex.ifc"
pytestmark = pytest.mark.skipif(not FZK.exists() or not DUPLEX.exists(),
                                reason=f"the shared IFC samples are not in {IFC_DIR}")
COARSE = 1.0  # deg: about 60 000 rays per station, enough to check occlusion quickly


@pytest.fixture(scope="module")
def fzk():
    return ifc_truth(FZK)


@pytest.fixture(scope="module")
def duplex():
    return ifc_truth(DUPLEX)


@pytest.fixture(scope="module")
def fzk_coarse_scan():
    return scan_ifc(FZK, seed=3, angular_step_deg=COARSE)


def _kinds(truth):
    return sum(o.kind == "door" for o in truth.openings), sum(o.kind == "window" for o in truth.openings)


# ------------------------------------------------------------------------------------------
# Truth from the IFC
# ------------------------------------------------------------------------------------------
def test_fzk_truth_counts_and_storeys(fzk):
    assert [round(s.elevation, 3) for s in fzk.storeys] == [0.0, 2.7]
    assert len(fzk.walls) == 13
    assert _kinds(fzk) == (5, 11)
    assert len(fzk.spaces) == 7
    # the ground floor's rooms are 2.5 m high (floor slab top 0.0, slab above from 2.5 m)
    assert fzk.storeys[0].height == pytest.approx(2.5, abs=0.01)
    # horizontal slabs: the base slab and the attic floor; the pitched roof is not a level
    assert [(s.kind, round(s.top_z, 3), round(s.thickness, 3)) for s in fzk.slabs] == [
        ("floor", 0.0, 0.2), ("intermediate", 2.7, 0.2)]
    assert sum("not horizontal" in w for w in fzk.warnings) == 2


def test_fzk_centrelines_are_mid_body_not_on_the_axis(fzk):
    """ArchiCAD's Axis lies on the exterior face; the truth axis must be the centreline."""
    ground = [w for w in fzk.walls if w.storey_id == fzk.storeys[0].id]
    exterior = [w for w in ground if abs(w.thickness - 0.30) < 0.005]
    interior = [w for w in ground if abs(w.thickness - 0.24) < 0.005]
    assert len(exterior) == 4 and len(interior) == 5
    # the façade's outer faces are x = 0, x = 12, y = 0, y = 10: centrelines 15 cm inside them
    xs = sorted(round(w.start[0], 3) for w in exterior if abs(w.start[0] - w.end[0]) < 1e-6)
    ys = sorted(round(w.start[1], 3) for w in exterior if abs(w.start[1] - w.end[1]) < 1e-6)
    assert xs == [0.15, 11.85] and ys == [0.15, 9.85]
    # mitred corners: the centrelines end where they meet (11.7 m and 9.7 m long)
    assert sorted(round(w.length, 3) for w in exterior) == [9.7, 9.7, 11.7, 11.7]


def test_fzk_openings_and_scoring_set(fzk):
    for o in fzk.openings:
        wall = fzk.wall(o.wall_id)
        assert 0.0 <= o.u_start_m and o.u_start_m + o.width_m <= wall.length + 1e-6
        assert (o.sill_m == 0.0) == (o.kind == "door")
        assert o.height_m > 0.9 and o.width_m > 0.8
    windows = sorted((round(o.sill_m, 2), round(o.width_m, 2), round(o.height_m, 2))
                     for o in fzk.openings if o.kind == "window" and fzk.wall(o.wall_id).storey_id == fzk.storeys[0].id)
    assert windows[0] == (0.8, 2.0, 1.2) and len(windows) == 9
    upper = [w for w in fzk.walls if w.storey_id == fzk.storeys[1].id]
    # two gables under the pitched roof, two 0.67 m knee walls: none is scored
    assert all(TAG_NOT_PRISMATIC in w.assumed for w in upper)
    assert sum(TAG_LOW_WALL in w.assumed for w in upper) == 2
    scored = scoring_truth(fzk)
    assert len(scored.storeys) == 2 and len(scored.walls) == 9 and len(scored.openings) == 14


def test_duplex_truth_counts_and_storeys(duplex):
    assert [round(s.elevation, 3) for s in duplex.storeys] == [-1.25, 0.0, 3.1, 6.0]
    assert len(duplex.walls) == 57
    # 24 windows in the file: 2 are skylights in the roof, not in a wall
    assert _kinds(duplex) == (14, 22)
    assert duplex.origin[:2] == [0.0, -18.0]
    # a finish floor 1-2 cm thick lies on each structural slab: the slab truth's top is the finish
    assert [(s.kind, round(s.top_z, 2)) for s in duplex.slabs] == [("floor", 0.02), ("intermediate", 3.12),
                                                                  ("roof", 6.46)]
    assert all(0 <= c < 25 for w in duplex.walls for c in (*w.start, *w.end))
    # the foundation storey and the roof terrace have no room: not scored
    no_room = [s.name for s in duplex.storeys if TAG_NO_ROOM in s.assumed]
    assert no_room == ["T/FDN", "Roof"]
    scored = scoring_truth(duplex)
    assert [s.name for s in scored.storeys] == ["Level 1", "Level 2"]
    # the two 15 cm stud linings against the ground floor's masonry party walls: one solid to a scanner
    linings = [w for w in duplex.walls if TAG_LINING in w.assumed]
    assert len(linings) == 2 and all(abs(w.thickness - 0.152) < 0.002 for w in linings)
    # bulkheads above the suspended ceilings and skylight curbs do not reach the wall band
    assert all(w.base_z <= duplex.storey(w.storey_id).elevation + 0.05 for w in scored.walls)
    assert 30 <= len(scored.walls) <= 40
    assert all(o.wall_id in {w.id for w in scored.walls} for o in scored.openings)


def test_missing_file_names_it(tmp_path):
    from cloud2ifc.engine.errors import InputError
    with pytest.raises(InputError, match="nothing.ifc"):
        ifc_truth(tmp_path / "nothing.ifc")
    bad = tmp_path / "bad.ifc"
    bad.write_text("not an ifc file")
    with pytest.raises(InputError, match="bad.ifc"):
        ifc_scene(bad)


# ------------------------------------------------------------------------------------------
# The scan
# ------------------------------------------------------------------------------------------
def _nearest_hit_brute_force(triangles, origin, d):
    """Textbook Moller-Trumbore of one ray against every triangle; nearest distance or inf."""
    v0, v1, v2 = triangles[:, 0] - origin, triangles[:, 1] - origin, triangles[:, 2] - origin
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    s = -v0
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.einsum("ij,ij->i", s, p) / det
        q = np.cross(s, e1)
        v = q @ d / det
        t = np.einsum("ij,ij->i", e2, q) / det
        ok = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
    return t[ok].min() if ok.any() else np.inf


@pytest.mark.parametrize("where", ["room", "terrain"])
def test_render_station_finds_the_nearest_surface_of_every_ray(fzk, where):
    scene = ifc_scene(FZK)
    station = room_stations(fzk, scene)[0] if where == "room" else terrain_stations(fzk, scene)[0]
    t, k, dirs = render_station(scene.triangles, scene.material, station, angular_step_deg=2.0,
                                glass_return_fraction=1.0)
    rng = np.random.default_rng(1)
    flat = rng.choice(t.size, 300, replace=False)
    expected = np.array([_nearest_hit_brute_force(scene.triangles, station, dirs.reshape(-1, 3)[i]) for i in flat])
    got = t.reshape(-1)[flat]
    assert np.array_equal(np.isfinite(got), np.isfinite(expected))
    finite = np.isfinite(got)
    # a closed room with glass that stops every ray; outside, the sky
    assert finite.mean() > 0.95 if where == "room" else 0.2 < finite.mean() < 0.8
    assert np.max(np.abs(got[finite] - expected[finite])) < 1e-6
    # the winning triangle is the one the point lies on
    hits = np.flatnonzero(np.isfinite(t.reshape(-1)))
    points = station + dirs.reshape(-1, 3)[hits] * t.reshape(-1)[hits, None]
    tri = scene.triangles[k.reshape(-1)[hits]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    assert np.max(np.abs(np.einsum("ij,ij->i", points - tri[:, 0], normal))) < 1e-6


def test_scene_leaves_out_doors_voids_and_rooms(fzk):
    scene = ifc_scene(FZK)
    assert not {"IfcDoor", "IfcOpeningElement", "IfcSpace"} & set(scene.classes)
    glass_owners = {scene.classes[p] for p in np.unique(scene.product[scene.material == GLASS])}
    assert glass_owners == {"IfcWindow"}
    assert scene.triangles.shape == (len(scene), 3, 3) and len(scene) > 10_000


def test_two_stations_per_room_inside_their_rooms(fzk):
    from shapely.geometry import Point, Polygon
    scene = ifc_scene(FZK)
    stations = room_stations(fzk, scene, stations_per_room=2, rng=np.random.default_rng(2))
    rooms = [s for s in fzk.spaces if TAG_NO_ROOM not in s.assumed]
    assert len(stations) == 2 * len(rooms)
    for k, space in enumerate(rooms):
        pair = stations[2 * k:2 * k + 2]
        room = Polygon(space.outline)
        assert all(room.buffer(-0.3).contains(Point(p[0], p[1])) for p in pair)
        assert np.hypot(*(pair[0, :2] - pair[1, :2])) > 1.0
        assert np.allclose(pair[:, 2], fzk.storey(space.storey_id).elevation + 1.5)


def test_glass_lets_most_rays_through(fzk):
    scene = ifc_scene(FZK)
    station = room_stations(fzk, scene)[0]
    opaque = render_station(scene.triangles, scene.material, station, angular_step_deg=1.0,
                            glass_return_fraction=1.0)[1]
    clear = render_station(scene.triangles, scene.material, station, angular_step_deg=1.0,
                           glass_return_fraction=0.03, rng=np.random.default_rng(0))[1]
    on_glass_opaque = np.isin(opaque, np.flatnonzero(scene.material == GLASS)).sum()
    on_glass_clear = np.isin(clear, np.flatnonzero(scene.material == GLASS)).sum()
    assert on_glass_opaque > 200
    assert on_glass_clear < 0.1 * on_glass_opaque


def _inside_wall_solid(xyz, truth, wall, margin_m=0.01):
    """Points strictly inside the wall's solid (shrunk by margin_m), outside its openings."""
    rel = xyz[:, :2].astype(np.float64) - wall.start
    u, v, z = rel @ wall.direction, rel @ wall.normal, xyz[:, 2].astype(np.float64)
    inside = ((np.abs(v) < wall.thickness / 2 - margin_m) & (u > margin_m) & (u < wall.length - margin_m)
              & (z > wall.base_z + margin_m) & (z < wall.base_z + wall.height - margin_m))
    bottom = truth.storey(wall.storey_id).elevation
    for o in truth.openings_of(wall.id):
        inside &= ~((u > o.u_start_m - margin_m) & (u < o.u_start_m + o.width_m + margin_m)
                    & (z > bottom + o.sill_m - margin_m) & (z < bottom + o.sill_m + o.height_m + margin_m))
    return inside


def test_scan_sees_only_visible_surfaces(fzk_coarse_scan):
    cloud, truth = fzk_coarse_scan
    rays_per_station = 360 * 150  # 1 deg grid from -60 to +89 deg
    counts = np.bincount(cloud.scan_index)
    rooms = len([s for s in truth.spaces if TAG_NO_ROOM not in s.assumed])
    assert rooms == 7 and len(counts) > rooms  # plus stations outside
    # inside a room nearly every ray returns (the rest leave through windows); outside, the sky
    assert np.all(counts[:rooms] > 0.75 * rays_per_station) and np.all(counts[:rooms] <= rays_per_station)
    assert np.all(counts[rooms:] > 0.15 * rays_per_station) and np.all(counts[rooms:] < 0.8 * rays_per_station)
    # no point inside any wall (the scan does not see through solids), 1 cm = 5 sigma of the noise
    prismatic = [w for w in truth.walls if TAG_NOT_PRISMATIC not in w.assumed]
    inside = sum(int(_inside_wall_solid(cloud.xyz, truth, w).sum()) for w in prismatic)
    assert inside == 0
    # floors of both storeys seen, nothing below the ground or above the roof ridge (6.32 m)
    z = cloud.xyz[:, 2]
    assert z.min() > -0.05 and z.max() < 6.4
    assert np.sum(np.abs(z - 2.7) < 0.01) > 10_000 and np.sum(np.abs(z - 0.0) < 0.01) > 50_000


def test_scan_is_deterministic_for_a_seed():
    a, _ = scan_ifc(FZK, seed=5, angular_step_deg=3.0)
    b, _ = scan_ifc(FZK, seed=5, angular_step_deg=3.0)
    c, _ = scan_ifc(FZK, seed=6, angular_step_deg=3.0)
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.scan_index, b.scan_index)
    assert len(a) != len(c) or not np.array_equal(a.xyz, c.xyz)


# ------------------------------------------------------------------------------------------
# The whole pipeline on the scans (issue 7 item 1)
# ------------------------------------------------------------------------------------------
def _pipeline_scores(path, angular_step_deg):
    """Scan `path`, run the pipeline, score it. Walls and openings: recall against the scored truth
    (straight prismatic walls spanning the wall band, in storeys with rooms), precision against the
    whole truth (a detected gable is a wall, not a false positive)."""
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.params import Params
    from cloud2ifc.engine.pipeline import run
    started = time.perf_counter()
    cloud, truth = scan_ifc(path, seed=0, angular_step_deg=angular_step_deg)
    scan_s = time.perf_counter() - started
    state = run(cloud, Params())
    run_s = time.perf_counter() - started - scan_s
    detected = state.building
    scored, everything = evaluate(detected, scoring_truth(truth)), evaluate(detected, truth)
    wall_p, wall_r = everything.walls.precision, scored.walls.recall
    op_p, op_r = everything.openings.precision, scored.openings.recall
    figures = dict(points=len(cloud), scan_s=round(scan_s, 1), pipeline_s=round(run_s, 1),
                   storeys=[round(s.elevation, 3) for s in detected.storeys],
                   truth_storeys=[round(s.elevation, 3) for s in scoring_truth(truth).storeys],
                   wall_precision=round(wall_p, 3), wall_recall=round(wall_r, 3),
                   opening_precision=round(op_p, 3), opening_recall=round(op_r, 3),
                   opening_f1=round(2 * op_p * op_r / (op_p + op_r) if op_p + op_r else 0.0, 3),
                   summary=scored.summary(), warnings=detected.warnings[:10])
    print(path.name, figures)
    return scored, figures


@pytest.fixture(scope="module")
def fzk_run():
    return _pipeline_scores(FZK, 0.5)


@pytest.fixture(scope="module")
def duplex_run():
    return _pipeline_scores(DUPLEX, 0.7)


@pytest.mark.slow
def test_fzk_pipeline_storeys_exact(fzk_run):
    scored, figures = fzk_run
    s = scored.storeys
    assert s.count_detected == s.count_truth == s.matched == 2, figures
    assert s.max_elevation_error_m < 0.03, figures


@pytest.mark.slow
def test_fzk_pipeline_walls(fzk_run):
    _, figures = fzk_run
    assert figures["wall_recall"] >= 0.85 and figures["wall_precision"] >= 0.9, figures


@pytest.mark.slow
def test_fzk_pipeline_openings(fzk_run):
    _, figures = fzk_run
    assert figures["opening_f1"] >= 0.8, figures


@pytest.mark.slow
def test_duplex_pipeline_storeys_exact(duplex_run):
    scored, figures = duplex_run
    s = scored.storeys
    assert s.count_detected == s.count_truth == s.matched == 2, figures
    assert s.max_elevation_error_m < 0.03, figures


@pytest.mark.slow
def test_duplex_pipeline_walls(duplex_run):
    """The ground floor's 0.493 m masonry party walls with a 0.152 m lining are one 0.645 m solid
    (paired beyond walls.max_thickness_m because both faces look onto rooms, nothing lies between
    them and no thinner wall shows inside that span); the 17 m Level-2 party wall runs on behind
    the stud walls covering both its faces over 4.3 m (the gap is enclosed by faces, not open).
    Measured 2026-12-13: recall 0.93, precision 0.97 (was 0.83 / 0.82)."""
    _, figures = duplex_run
    assert figures["wall_recall"] >= 0.85 and figures["wall_precision"] >= 0.9, figures


@pytest.mark.slow
def test_duplex_pipeline_openings(duplex_run):
    _, figures = duplex_run
    assert figures["opening_f1"] >= 0.8, figures

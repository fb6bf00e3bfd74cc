"""Elevation rasters and door/window detection, on simulated scans with known truth.

Openings are tested independently of wall detection first: the truth walls (openings and spaces
dropped) go into the elevation/openings stages. Positions are checked in centimetres with
engine.evaluate, including the absolute z of every opening's bottom (storey elevation + sill).
The end-to-end tests at the bottom run the whole pipeline from the point cloud, so they also
measure what the detected walls allow.
"""
from __future__ import annotations

import copy
import functools

import numpy as np
import pytest

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.stages.elevation import BANDS, elevation_rasters, wall_label_raster
from cloud2ifc.engine.errors import Cancelled
from cloud2ifc.engine.model import Building, PointCloud, Storey, Wall
from cloud2ifc.engine.stages.openings import detect_all_openings
from cloud2ifc.engine.params import OpeningParams, Params
from cloud2ifc.engine.products import ScanFrame
from cloud2ifc.engine.core.spacing import surface_spacing
from cloud2ifc.engine.evaluate import evaluate


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def walls_only(truth: Building) -> Building:
    """The truth without its openings and spaces: what the wall detection would hand over."""
    b = copy.deepcopy(truth)
    b.openings, b.spaces = [], []
    return b


def scan_frame(cloud) -> ScanFrame:
    """The frame preprocess hands on for a level cloud: no rotation, its measured point spacing."""
    return ScanFrame(np.eye(3), 0.0, surface_spacing(cloud.xyz))


def run_openings(cloud, truth: Building, params: Params | None = None) -> pipeline.PipelineState:
    """elevation -> openings -> spaces on the truth walls, through the pipeline."""
    state = pipeline.PipelineState(products={"points": cloud, "frame": scan_frame(cloud)}, building=walls_only(truth),
                                   origin=cloud.origin.copy(),
                                   completed=list(pipeline.STAGES[:pipeline.STAGES.index("elevation")]))
    return pipeline.run(state=state, params=params or Params(), start_stage="elevation")


def bottom_z_errors_cm(detected: Building, truth: Building, pairs) -> dict[str, float]:
    """|absolute bottom z (storey elevation + sill) error| in cm per matched truth opening id."""
    det = {o.id: o for o in detected.openings}
    tru = {o.id: o for o in truth.openings}
    return {t: abs(detected.opening_bottom_z(det[d]) - truth.opening_bottom_z(tru[t])) * 100 for d, t in pairs}


@pytest.fixture(scope="session")
def truth_wall_run(simulated):
    """truth_wall_run(kind, seed) -> (cloud, truth, state of elevation..spaces on the truth walls)."""
    @functools.lru_cache(maxsize=None)
    def get(kind: str, seed: int):
        cloud, truth = simulated(kind, seed)
        return cloud, truth, run_openings(cloud, truth)
    return get


# ------------------------------------------------------------------------------------------
# elevation rasters
# ------------------------------------------------------------------------------------------
def test_label_raster_gives_abutting_wall_cells_to_the_nearest_surface():
    through = Wall(id="A", storey_id="S", start=[0, 0], end=[6, 0], thickness=0.3)
    abutting = Wall(id="B", storey_id="S", start=[3, 0], end=[3, 4], thickness=0.1)
    grid, labels = wall_label_raster([through, abutting], ["S"], cell_m=0.05, face_margin_m=0.05,
                                     front_depth_m=0.5)

    def label_at(x, y):
        flat, _ = grid.cell_index(np.array([x]), np.array([y]))
        return labels[0].reshape(-1)[flat[0]]

    assert label_at(3.0, -0.15) == 1        # outer face of A behind the junction stays A's
    assert label_at(3.0, 0.5) == 2          # on B's axis, clear of A
    assert label_at(3.05, 1.0) == 2         # B's face
    assert label_at(1.0, 0.6) == 1          # in front of A
    assert label_at(1.0, 2.0) == 0          # too far from every wall


def test_rasters_add_up_across_chunks_and_bands_are_right():
    wall = Wall(id="W", storey_id="S", start=[1, 1], end=[1, 5], thickness=0.2, base_z=0.5, height=3)  # normal -x
    storey = Storey(id="S", elevation=0.5, height=3)
    rng = np.random.default_rng(0)
    n = 20000
    u = rng.uniform(0, 4, n)
    z = rng.uniform(0.5, 3.5, n)
    left = np.c_[np.full(n, 1 - 0.1), 1 + u, z]       # the normal's side (-x) face
    right = np.c_[np.full(n, 1 + 0.1), 1 + u, z]
    inside = np.c_[np.full(n // 10, 1.0), 1 + u[:n // 10], z[:n // 10]]
    front = np.c_[np.full(n // 4, 1 - 0.5), 1 + u[:n // 4], z[:n // 4]]
    xyz = np.vstack([left, right, inside, front]).astype(np.float32)
    one = elevation_rasters([xyz], [wall], [storey])["W"]
    many = elevation_rasters([xyz[i::3] for i in range(3)], [wall], [storey])["W"]
    for band in BANDS:
        assert np.array_equal(one.faces[band], many.faces[band]), band
    assert one.faces["left"].sum() == n and one.faces["right"].sum() == n
    assert one.faces["inside"].sum() == n // 10 and one.faces["left_front"].sum() == n // 4
    assert one.faces["right_front"].sum() == 0
    # z is measured from the storey elevation: nothing below row 0 and the rows cover 0..3 m
    assert one.grid.rows == 150 and one.faces["left"][:, :].sum(axis=1).min() > 0


def test_rasters_are_the_same_when_the_accumulator_is_split_into_groups(monkeypatch):
    """Large buildings count their cells in several np.bincount groups: same images as one group."""
    from cloud2ifc.engine.stages import elevation
    walls = [Wall(id=f"W{k}", storey_id="S", start=[0, 2.0 * k], end=[6, 2.0 * k], thickness=0.2, height=3)
             for k in range(4)]
    storey = Storey(id="S", elevation=0.0, height=3)
    rng = np.random.default_rng(2)
    n = 200_000
    xyz = np.c_[rng.uniform(-0.5, 6.5, n), rng.uniform(-0.5, 6.5, n), rng.uniform(-0.2, 3.2, n)].astype(np.float32)
    one = elevation_rasters([xyz], walls, [storey])
    monkeypatch.setattr(elevation, "_MAX_CELLS_PER_BINCOUNT", 50_000)
    assert len(elevation._cell_groups(elevation.wall_frames(walls, {"S": 0.0}, 0.02).offset)) == 4
    split = elevation_rasters([xyz[: n // 2], xyz[n // 2:]], walls, [storey])
    for w in walls:
        for band in BANDS:
            assert np.array_equal(one[w.id].faces[band], split[w.id].faces[band]), (w.id, band)
    assert sum(r.extra["point_count"] for r in one.values()) > n / 4


def test_rasters_are_stored_per_wall_in_the_diagnostics(truth_wall_run):
    cloud, truth, state = truth_wall_run("simple", 0)
    rasters = state.products["elevation_rasters"]
    assert set(rasters) == {w.id for w in truth.walls}
    w = truth.walls[0]
    r = rasters[w.id]
    assert r.grid.cols == int(np.ceil(w.length / r.grid.cell_m))
    assert set(r.faces) == set(BANDS) and r.u_profile.shape == (r.grid.cols,)
    # a façade scanned from inside and outside has points on both faces
    assert r.faces["left"].sum() > 1000 and r.faces["right"].sum() > 1000


# ------------------------------------------------------------------------------------------
# accuracy on simulated buildings
# ------------------------------------------------------------------------------------------
def check_accuracy(kind: str, seed: int, truth_wall_run, min_f1: float, min_kind_accuracy: float,
                   max_false: int) -> None:
    """Openings on the truth walls: F1, kinds, median size errors <= 2 cm (engine.evaluate), and
    every matched opening at its true absolute height (storey elevation + sill) within 3 cm."""
    cloud, truth, state = truth_wall_run(kind, seed)
    o = evaluate(state.building, truth).openings
    print(f"{kind} seed {seed}: F1 {o.f1:.3f} P {o.precision:.3f} R {o.recall:.3f} kind {o.kind_accuracy:.3f} "
          f"median cm width {o.width_error_median_cm:.2f} height {o.height_error_median_cm:.2f} "
          f"sill {o.sill_error_median_cm:.2f} bottom z {o.bottom_z_error_median_cm:.2f}; "
          f"missed {o.unmatched_truth}, extra {o.unmatched_detected}")
    assert o.f1 >= min_f1
    assert o.kind_accuracy >= min_kind_accuracy
    for name in ("width", "height", "sill", "bottom_z"):
        assert getattr(o, f"{name}_error_median_cm") <= 2.0, name
    # every opening at its true height: a storey-elevation or slab-bottom mix-up moves whole storeys
    off = {t: round(e, 1) for t, e in bottom_z_errors_cm(state.building, truth, o.pairs).items() if e > 3.0}
    assert not off, f"openings off their true absolute height (cm): {off}"
    # no opening where there is none: an unmatched detection would be a shadow or clutter
    assert len(o.unmatched_detected) <= max_false
    # per wall: no wall gets more openings than it has (a split window, a shadow next to a door)
    for wall in truth.walls:
        assert len(state.building.openings_of(wall.id)) <= len(truth.openings_of(wall.id)) + max_false, wall.id


def test_simple_building_openings(truth_wall_run):
    check_accuracy("simple", 0, truth_wall_run, min_f1=0.97, min_kind_accuracy=1.0, max_false=0)


def test_realistic_building_openings(truth_wall_run):
    """Seed 0 has two windows that cannot be found from the scan: one in a room that no station saw
    (no point on either face over the wall's full height there), one on a façade seen from inside
    only, so sparsely that its reveals hold a handful of points (rejected as a possible shadow)."""
    check_accuracy("realistic", 0, truth_wall_run, min_f1=0.96, min_kind_accuracy=0.97, max_false=1)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_simple_building_openings_more_seeds(seed, truth_wall_run):
    check_accuracy("simple", seed, truth_wall_run, min_f1=0.97, min_kind_accuracy=1.0, max_false=0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_realistic_building_openings_more_seeds(seed, truth_wall_run):
    check_accuracy("realistic", seed, truth_wall_run, min_f1=0.92, min_kind_accuracy=0.97, max_false=1)


def test_a_window_merged_with_an_unscanned_stretch_is_split_off_and_found(simulated):
    """Realistic seed 0, wall W1-2, with the wall's points removed over a full-height stretch beside
    its window (as behind a tall cabinet): the window's empty cells join that stretch; cut where
    the region's vertical extent jumps, the window is found at its size."""
    cloud, truth = simulated("realistic", 0)
    wall = truth.wall("W1-2")
    window = truth.openings_of("W1-2")[0]
    d = np.subtract(wall.end, wall.start) / wall.length
    local = cloud.xyz[:, :2].astype(np.float64) - wall.start
    u, v = local @ d, local @ [-d[1], d[0]]
    window_end = window.u_start_m + window.width_m
    stretch = (np.abs(v) < wall.thickness / 2 + 0.1) & (u > window_end) & (u < window_end + 0.9)
    state = run_openings(cloud.subset(~stretch), truth)
    found = [o for o in state.building.openings_of("W1-2") if abs(o.u_center_m - window.u_center_m) < 0.1]
    assert len(found) == 1 and found[0].kind == "window"
    # no jamb is left between the two: the cut lies within 8 cm of the edge (measured: 6 cm)
    assert abs(found[0].width_m - window.width_m) < 0.08 and abs(found[0].sill_m - window.sill_m) < 0.03
    # the unscanned stretch beside it, from the floor up, is a rejected piece of its own
    assert any(r["u_start_m"] >= window_end - 0.08 and r["sill_m"] < 0.05
               for r in state.diagnostics["openings"]["W1-2"]["rejected"])


def test_cabinet_shadows_are_rejected_with_a_reason(truth_wall_run):
    cloud, truth, state = truth_wall_run("realistic", 0)
    rejected = [r for d in state.diagnostics["openings"].values() for r in d.get("rejected", [])]
    assert any("shadow" in r["reason"] for r in rejected)
    for d in state.diagnostics["openings"].values():
        if "thresholds" in d:
            assert d["thresholds"]["empty_fraction"] == Params().openings.empty_fraction
    for o in state.building.openings:
        assert 0 < o.confidence <= 1 and o.point_support >= 0


def test_ground_floor_openings_sit_on_the_floor_not_the_slab_bottom(truth_wall_run):
    cloud, truth, state = truth_wall_run("simple", 0)
    ground = min(truth.storeys, key=lambda s: s.elevation)
    det = {o.id: o for o in state.building.openings}
    pairs = [(truth.element(t), det[d]) for d, t in evaluate(state.building, truth).openings.pairs]
    doors = [(t, d) for t, d in pairs if t.kind == "door" and truth.wall(t.wall_id).storey_id == ground.id]
    assert doors
    for t, d in doors:
        assert abs(state.building.opening_bottom_z(d) - ground.elevation) < 0.02


# ------------------------------------------------------------------------------------------
# pipeline: re-run from the rasters alone, cancel
# ------------------------------------------------------------------------------------------
def test_openings_rerun_from_rasters_without_touching_points(monkeypatch, truth_wall_run):
    cloud, truth, state = truth_wall_run("simple", 0)

    def no_points(self, *args, **kwargs):
        raise AssertionError("the openings stage must not read points")

    monkeypatch.setattr(PointCloud, "chunks", no_points)
    strict = Params()
    strict.openings.min_width_m = 1.05          # only the wide openings remain
    again = pipeline.run(state=state, params=strict, start_stage="openings")
    assert again.building.openings and all(o.width_m >= 1.05 for o in again.building.openings)
    assert len(again.building.openings) < len(state.building.openings)
    assert any("narrower" in r["reason"] for d in again.diagnostics["openings"].values()
               for r in d["rejected"])
    assert again.products["elevation_rasters"] is state.products["elevation_rasters"]
    assert again.building.spaces                  # later stages re-ran too
    # the earlier state is untouched
    assert any(o.width_m < 1.05 for o in state.building.openings)


def test_rerun_that_drops_an_opening_keeps_the_ids_of_the_others(truth_wall_run):
    """Ids come from the position along the wall, so a user's edit of an opening stays on it when a
    re-run with another min_width_m drops a neighbour (numbering them 0, 1, ... would shift it)."""
    cloud, truth, state = truth_wall_run("simple", 0)
    before = {o.id: o for o in state.building.openings}
    widths = sorted({round(o.width_m, 2) for o in before.values()})
    params = Params()
    params.openings.min_width_m = (widths[0] + widths[1]) / 2       # drops the narrowest ones only
    again = pipeline.run(state=state, params=params, start_stage="openings")
    after = {o.id: o for o in again.building.openings}
    dropped = set(before) - set(after)
    assert dropped and len(after) == len(before) - len(dropped)
    assert set(after) <= set(before)
    for oid, o in after.items():     # the same opening (a coarser sliver filter moves edges < 1 mm)
        b = before[oid]
        assert o.wall_id == b.wall_id and o.kind == b.kind
        assert np.allclose([o.u_start_m, o.width_m, o.sill_m, o.height_m],
                           [b.u_start_m, b.width_m, b.sill_m, b.height_m], atol=0.005)
    # the test can fail: some dropped opening had a neighbour further along its wall
    assert any(o.wall_id == before[d].wall_id and o.u_start_m > before[d].u_start_m
               for d in dropped for o in after.values())


def test_opening_ids_are_the_centre_in_decimetres_with_a_suffix_on_collision():
    from cloud2ifc.engine.stages.openings import opening_id
    assert opening_id("W1-1", 2.349) == "W1-1-O0023"
    assert opening_id("W1-1", 12.36) == "W1-1-O0124"
    assert opening_id("W1-1", 2.31, {"W1-1-O0023"}) == "W1-1-O0023-2"
    assert opening_id("W1-1", 2.31, {"W1-1-O0023", "W1-1-O0023-2"}) == "W1-1-O0023-3"


def test_a_rerun_with_other_evidence_params_recomputes_what_they_change(truth_wall_run):
    """The evidence kept in the rasters for re-runs is only reused for the same params: a re-run
    after another empty_fraction / occluder margin gives what a fresh run with those params gives."""
    cloud, truth, state = truth_wall_run("realistic", 0)
    rasters, walls = state.products["elevation_rasters"], state.building.walls
    changed = OpeningParams(empty_fraction=0.3, occluder_margin_m=0.1, min_width_m=0.5)
    fresh, _ = detect_all_openings(copy.deepcopy(rasters), walls, changed)
    detect_all_openings(rasters, walls, OpeningParams())
    again, _ = detect_all_openings(rasters, walls, changed)
    default, _ = detect_all_openings(rasters, walls, OpeningParams())
    assert again == fresh
    assert default == state.building.openings
    # the test can fail: evidence kept from the default params would give other openings
    stale, _ = detect_all_openings(copy.deepcopy(rasters), walls, OpeningParams(min_width_m=0.5))
    assert stale != fresh


def test_morphology_and_median_helpers_match_their_scipy_numpy_definitions():
    from scipy import ndimage
    from cloud2ifc.engine.stages.openings import median_count, open_rectangle
    rng = np.random.default_rng(5)
    for rows, cols in [(1, 1), (2, 5), (4, 6), (7, 3), (8, 8)]:
        mask = rng.random((41, 67)) < 0.8
        assert np.array_equal(open_rectangle(mask, rows, cols),
                              ndimage.binary_opening(mask, np.ones((rows, cols), bool)))
    counts = rng.poisson(2.0, (30, 50))
    for zeros in (0, 3, int((counts == 0).sum())):
        kept = np.concatenate([np.zeros((counts == 0).sum() - zeros, int), counts[counts > 0]])
        assert median_count(counts, zeros) == np.median(kept)


def test_cancel_during_elevation_leaves_no_partial_result(simulated):
    cloud, truth = simulated("simple", 0)
    start = pipeline.PipelineState(products={"points": cloud, "frame": scan_frame(cloud)}, building=walls_only(truth),
                                   origin=cloud.origin.copy(),
                                   completed=list(pipeline.STAGES[:pipeline.STAGES.index("elevation")]))
    calls = []
    params = Params()
    params.io.chunk_points = 500_000

    def cancel():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(Cancelled):
        pipeline.run(state=start, params=params, start_stage="elevation", cancel=cancel)
    assert "elevation_rasters" not in start.products and not start.building.openings


def test_detect_all_openings_reports_progress_and_handles_unseen_walls():
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[4, 0], thickness=0.2, height=3)
    rasters = elevation_rasters([np.zeros((0, 3), np.float32)], [wall], [Storey(id="S", height=3)])
    seen = []
    openings, diag = detect_all_openings(rasters, [wall], OpeningParams(), report=seen.append)
    assert openings == [] and "not" in diag["W"]["note"] and seen == [1.0]


def test_a_rectangle_hole_in_a_synthetic_face_is_found_to_the_centimetre():
    """A hand-made two-sided wall with one window: exact edges, kind and confidence."""
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, base_z=1.0, height=3)
    storey = Storey(id="S", elevation=1.0, height=3)
    rng = np.random.default_rng(1)
    u = rng.uniform(0, 5, 400_000)
    z = rng.uniform(0, 3, 400_000)
    hole = (u > 1.234) & (u < 2.456) & (z > 0.913) & (z < 2.111)
    side = np.where(rng.random(len(u)) < 0.5, 0.1, -0.1)
    xyz = np.c_[u, side, z + 1.0][~hole].astype(np.float32)
    rasters = elevation_rasters([xyz], [wall], [storey])
    openings, diag = detect_all_openings(rasters, [wall])
    assert len(openings) == 1
    o = openings[0]
    assert o.kind == "window"
    assert abs(o.u_start_m - 1.234) < 0.015 and abs(o.width_m - 1.222) < 0.02
    assert abs(o.sill_m - 0.913) < 0.015 and abs(o.height_m - 1.198) < 0.02


# ------------------------------------------------------------------------------------------
# end to end: the whole pipeline from the point cloud, openings on the DETECTED walls
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def full_run(simulated):
    """full_run(kind, seed) -> (truth, state, evaluation report) of pipeline.run(cloud, Params())."""
    @functools.lru_cache(maxsize=None)
    def get(kind: str, seed: int):
        cloud, truth = simulated(kind, seed)
        state = pipeline.run(cloud, Params())
        report = evaluate(state.building, truth)
        print(f"end to end {kind} seed {seed}: walls F1 {report.walls.f1:.2f}; openings F1 "
              f"{report.openings.f1:.3f} P {report.openings.precision:.2f} R {report.openings.recall:.2f}")
        return truth, state, report
    return get


# Issue-4 targets: opening F1 >= 0.97 (simple) and >= 0.92 (realistic) from the point cloud.
# Measured 2026-12-13 with the walls of that day (wall F1 1.00 on all eight): simple seeds 0-3
# opening F1 1.00, 0.99, 1.00, 0.98; realistic seeds 0-3 0.99, 0.98, 0.99, 1.00; precision 1.00.
def check_end_to_end(kind: str, seed: int, full_run, target_f1: float) -> None:
    truth, state, report = full_run(kind, seed)
    o = report.openings
    assert o.f1 >= target_f1, f"opening F1 {o.f1:.3f} with wall F1 {report.walls.f1:.2f}"
    assert o.precision >= 0.95
    assert o.kind_accuracy >= 0.97
    for name in ("width", "height", "bottom_z"):
        assert getattr(o, f"{name}_error_median_cm") <= 2.0, name
    # every opening lies inside its (detected) wall
    for opening in state.building.openings:
        wall = state.building.wall(opening.wall_id)
        assert -0.01 <= opening.u_start_m and opening.u_start_m + opening.width_m <= wall.length + 0.01
        assert opening.sill_m + opening.height_m <= wall.height + 0.01


@pytest.mark.parametrize("kind,target_f1", [("simple", 0.97), ("realistic", 0.92)])
def test_end_to_end_openings_on_detected_walls(kind, target_f1, full_run):
    check_end_to_end(kind, 0, full_run, target_f1)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("kind,target_f1", [("simple", 0.97), ("realistic", 0.92)])
def test_end_to_end_openings_on_detected_walls_more_seeds(kind, target_f1, seed, full_run):
    check_end_to_end(kind, seed, full_run, target_f1)


# Half the doors closed, a leaf flush with one face (measured 2026-12-13: openings F1 0.986, 0.988,
# 0.958, 1.000 on seeds 0-3, kind accuracy 1.00; 0.941, 0.935, 0.862, 0.945 before doors closed
# flush were found from their recess)
def test_end_to_end_closed_doors_are_found_from_their_recess(full_run):
    check_end_to_end("closed doors", 0, full_run, 0.95)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_end_to_end_closed_doors_more_seeds(seed, full_run):
    check_end_to_end("closed doors", seed, full_run, 0.93)


def test_a_door_closed_flush_with_one_face_is_found_from_the_other():
    """A hand-made wall scanned from both rooms: a leaf flush with its left face fills that face,
    the right face shows the recess (and the leaf behind its plane): a door, to the centimetre."""
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, height=3)
    rng = np.random.default_rng(3)
    u, z = rng.uniform(0, 5, 400_000), rng.uniform(0, 3, 400_000)
    door = (u > 1.734) & (u < 2.646) & (z < 2.083)
    left = np.c_[u, np.full(len(u), 0.1), z][rng.random(len(u)) < 0.5]          # leaf flush with it
    right = np.c_[u, np.full(len(u), -0.1), z][~door & (rng.random(len(u)) < 0.5)]
    leaf = np.c_[u, np.full(len(u), 0.06), z][door & (rng.random(len(u)) < 0.5)]  # seen through the recess
    rasters = elevation_rasters([np.vstack([left, right, leaf]).astype(np.float32)], [wall],
                                [Storey(id="S", height=3)])
    openings, diag = detect_all_openings(rasters, [wall])
    assert diag["W"]["seen_faces"] == ["left", "right"]
    assert [o.kind for o in openings] == ["door"]
    o = openings[0]
    assert abs(o.u_start_m - 1.734) < 0.015 and abs(o.width_m - 0.912) < 0.02
    assert abs(o.height_m - 2.083) < 0.02


def test_end_to_end_rooms_on_detected_walls(full_run):
    """Rooms come from the detected axes: on the simple building nearly every room is found."""
    truth, state, report = full_run("simple", 0)
    assert report.spaces.recall >= 0.8 and report.spaces.area_error_median_pct <= 3.0


# ------------------------------------------------------------------------------------------
# edge refinement and region splitting on hand-made data
# ------------------------------------------------------------------------------------------
def test_window_edges_are_unbiased_when_scan_lines_are_sparser_than_cells():
    """Vertical scan lines every 5 cm (2.5 raster cells): the face step alone fixes each edge only
    to within a line spacing, but over many line phases the width error averages out (a fill
    fraction or median level would make every window about a spacing too wide)."""
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, height=3)
    storey = Storey(id="S", elevation=0.0, height=3)
    rng = np.random.default_rng(3)
    errors = []
    for phase in np.linspace(0, 0.05, 8, endpoint=False):
        u = np.repeat(np.arange(phase, 5, 0.05), 300)
        z = rng.uniform(0, 3, len(u))
        keep = ~((u > 1.5) & (u < 2.7) & (z > 0.9) & (z < 2.1))
        side = np.where(rng.random(len(u)) < 0.5, 0.1, -0.1)
        xyz = np.c_[u, side, z][keep].astype(np.float32)
        openings, _ = detect_all_openings(elevation_rasters([xyz], [wall], [storey]), [wall])
        assert len(openings) == 1
        errors.append(openings[0].width_m - 1.2)
    # each edge lies within half a line spacing; on average over the phases, on the true edge
    assert abs(np.mean(errors)) < 0.015 and np.max(np.abs(errors)) < 0.06


def test_a_region_is_cut_where_its_vertical_extent_jumps():
    from cloud2ifc.engine.stages.openings import split_at_steps
    region = np.zeros((100, 60), dtype=bool)
    region[40:80, 0:30] = True        # a window: sill row 40, head row 80
    region[0:100, 30:60] = True       # an unscanned stretch from floor to top beside it
    region[0:40, 12] = True           # one stray column reaching down (noise): no cut there
    pieces = split_at_steps(region, row0=5, col0=100, step_cells=7, min_cols=10)
    assert [(r0, r1, c0, c1) for r0, r1, c0, c1, _ in pieces] == [(5, 85, 100, 130), (5, 105, 130, 160)]
    assert pieces[1][4].all()


def _recessed_door_scene(face_below_door: bool = False, points_per_metre: float = 50.0,
                         desk_m: float | None = None, jambs_from_m: float = 0.8,
                         right_jamb_from_m: float | None = None, sill_m: float | None = None):
    """A one-sided 0.3 m wall, 4 m long, whose room face (y = +0.15) was scanned only on
    u 2.6-3.4 (20 % of it: a desk and a cupboard hid the rest), with a closed leaf set back in
    its frame at u 1.5-2.3: the leaf at y = -0.05 and the frame (jambs at u 1.5 and 2.3, head
    at z 2.1) inside the wall's thickness, seen from `jambs_from_m` (0.8 m) up. face_below_door:
    the face is solid between the jambs below 0.9 m (a window whose sill is hidden instead of a
    door). desk_m: a desk top this high stands before u 1.2-2.6, 0.1-0.6 m out from the face.
    right_jamb_from_m: the right jamb seen from there up instead (the leaf from the higher of the
    two); sill_m: a line across the frame at that height inside the wall (a window's sill)."""
    step = 1 / points_per_metre
    grid_u, grid_z = np.meshgrid(np.arange(0, 4, step), np.arange(0, 3, step))
    u, z = grid_u.ravel(), grid_z.ravel()
    face = (u > 2.6) & (u < 3.4) | (face_below_door & (u > 1.5) & (u < 2.3) & (z < 0.9))
    parts = [np.c_[u[face], np.full(face.sum(), 0.15), z[face]]]
    jambs_from = {1.5: jambs_from_m, 2.3: jambs_from_m if right_jamb_from_m is None else right_jamb_from_m}
    leaf = (u > 1.5) & (u < 2.3) & (z > max(jambs_from.values())) & (z < 2.1)
    parts.append(np.c_[u[leaf], np.full(leaf.sum(), -0.05), z[leaf]])
    depth = np.arange(-0.05, 0.15, step)      # reveals span the leaf's setback: a line face-on
    if desk_m is not None:
        du, dy = (a.ravel() for a in np.meshgrid(np.arange(1.2, 2.6, step), np.arange(0.25, 0.75, step)))
        parts.append(np.c_[du, dy, np.full(len(du), desk_m)])
    for jamb_u, from_m in jambs_from.items():
        zz, dd = (a.ravel() for a in np.meshgrid(np.arange(from_m, 2.1, step), depth))
        parts.append(np.c_[np.full(len(zz), jamb_u), dd, zz])
    for line_z in (2.1,) if sill_m is None else (2.1, sill_m):
        uu, dd = (a.ravel() for a in np.meshgrid(np.arange(1.5, 2.3, step), depth))
        parts.append(np.c_[uu, dd, np.full(len(uu), line_z)])
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[4, 0], thickness=0.3, height=3)
    rasters = elevation_rasters([np.vstack(parts).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    return detect_all_openings(rasters, [wall])


def test_a_closed_door_set_back_in_its_frame_is_found_from_the_frame():
    """The room face is too little seen for empty-face evidence (as in the real office scans);
    the frame inside the wall still shows the door, to the centimetre."""
    openings, diag = _recessed_door_scene()
    assert diag["W"]["seen_faces"] == []
    assert [o.kind for o in openings] == ["door"]
    door = openings[0]
    assert abs(door.u_start_m - 1.5) < 0.03 and abs(door.width_m - 0.8) < 0.04
    assert abs(door.height_m - 2.1) < 0.04 and door.sill_m == 0.0
    assert any("frame" in a for a in door.assumed)


def test_a_door_frame_behind_a_desk_is_a_door_when_its_jambs_run_down_to_the_desk():
    """The real office scans' door: a desk hides its lower 0.78 m; its jambs are seen from the head
    down to the desk top (a window's would end at its sill), so it is a door, and it says the
    lower part was assumed."""
    openings, diag = _recessed_door_scene(desk_m=0.78)
    assert [o.kind for o in openings] == ["door"], diag["W"]["frames"]
    door = openings[0]
    assert abs(door.u_start_m - 1.5) < 0.03 and abs(door.height_m - 2.1) < 0.04
    assert any("lower part hidden up to 0.8" in a for a in door.assumed)


def test_a_frame_behind_a_desk_whose_jambs_end_above_it_or_behind_a_higher_occluder_is_no_door():
    # the jambs end 0.2 m above the desk top: a window's sill may lie there
    openings, diag = _recessed_door_scene(desk_m=0.75, jambs_from_m=0.95)
    assert openings == [] and "jamb ends at 0.9" in diag["W"]["frames"][0]["reason"]
    openings, diag = _recessed_door_scene(desk_m=0.75, jambs_from_m=1.05)   # none seen below the jamb band
    assert openings == [] and "jamb ends at 1.0" in diag["W"]["frames"][0]["reason"]
    # something higher than a desk (a sideboard of 0.9 m) may hide any window's sill
    openings, diag = _recessed_door_scene(desk_m=0.9, jambs_from_m=0.92)
    assert openings == [] and "a hidden sill cannot be ruled out" in diag["W"]["frames"][0]["reason"]


def test_a_frame_whose_jambs_are_seen_down_to_the_floor_is_a_door_whatever_stands_before_it():
    """An open leaf (or a sideboard) stands before the doorway higher than a desk, but both jambs
    are seen unbroken from the floor to the head: no sill interrupts them, so it is a door; with
    the jambs seen only from 0.92 m up behind the same thing it stays undecided (no door)."""
    openings, diag = _recessed_door_scene(desk_m=0.9, jambs_from_m=0.0)
    assert [o.kind for o in openings] == ["door"], diag["W"]["frames"]
    assert abs(openings[0].u_start_m - 1.5) < 0.03 and abs(openings[0].height_m - 2.1) < 0.04
    openings, diag = _recessed_door_scene(desk_m=0.9, jambs_from_m=0.92)
    assert openings == []


def test_a_frame_with_one_jamb_seen_to_the_floor_behind_an_open_leaf_is_a_door_unless_a_sill_crosses_it():
    """An open leaf stands before the doorway up to 0.9 m and hides one jamb below that (its hinge
    side); the other jamb is seen unbroken from the floor and no sill line crosses the frame: a
    door, saying how it was decided. A line across the frame at 0.9 m with the wall empty of
    points below it is a window's sill: no door."""
    openings, diag = _recessed_door_scene(desk_m=0.9, jambs_from_m=0.0, right_jamb_from_m=0.92)
    assert [o.kind for o in openings] == ["door"], diag["W"]["frames"]
    assert abs(openings[0].u_start_m - 1.5) < 0.03 and abs(openings[0].height_m - 2.1) < 0.04
    assert any("one jamb runs down to the floor" in a for a in openings[0].assumed)
    openings, diag = _recessed_door_scene(desk_m=0.9, jambs_from_m=0.0, right_jamb_from_m=0.92, sill_m=0.9)
    assert openings == [], [o.assumed for o in openings]


def test_a_frame_over_a_solid_lower_face_or_of_a_few_points_is_no_door():
    openings, diag = _recessed_door_scene(face_below_door=True)
    assert openings == [] and "is empty between them" in diag["W"]["frames"][0]["reason"]
    # mullions seen through glass: lines of a few points each
    openings, diag = _recessed_door_scene(points_per_metre=4.0)
    assert openings == []


def _two_faced_wall_without(left_out, seed: int):
    """detect_all_openings on a 5 m wall, 0.2 m thick, both faces scanned uniformly (400 000
    points) except where left_out(u, z, side) (arrays, m; side +-0.1) is True."""
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, height=3)
    storey = Storey(id="S", elevation=0.0, height=3)
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 5, 400_000)
    z = rng.uniform(0, 3, 400_000)
    side = np.where(rng.random(len(u)) < 0.5, 0.1, -0.1)
    xyz = np.c_[u, side, z][~left_out(u, z, side)].astype(np.float32)
    return detect_all_openings(elevation_rasters([xyz], [wall], [storey]), [wall])


def test_a_window_with_a_pot_on_part_of_its_sill_is_one_window():
    """A flower pot on the sill (points on the room face over 0.3 m of the window's width, 0.2 m
    up) makes the empty region's bottom jump, so it is cut there; the pieces either side have the
    same refined sill and head, so they are one window, not a narrow window and a sliver."""
    openings, diag = _two_faced_wall_without(
        lambda u, z, side: ((u > 1.234) & (u < 2.456) & (z > 0.913) & (z < 2.111))
        & ~((u > 1.6) & (u < 1.9) & (z < 1.12) & (side > 0)), seed=4)
    assert diag["W"]["merged_pieces"] >= 1
    assert [o.kind for o in openings] == ["window"]
    o = openings[0]
    assert abs(o.u_start_m - 1.234) < 0.02 and abs(o.width_m - 1.222) < 0.03
    assert abs(o.height_m + o.sill_m - 2.111) < 0.02 and abs(o.sill_m - 0.913) < 0.1


def _face_hole_scene(one_sided: bool, hole: tuple[float, float, float, float], reveal_points: bool,
                     cabinet: bool = False, seed: int = 5):
    """A 5 m wall, 0.3 m thick, its faces at y = +-0.15 scanned uniformly (one face only when
    `one_sided`), with a rectangle hole = (u0, u1, z0, z1) (m) empty on the faces; reveal_points:
    the scan looked into it and a few points (about 4 per metre, too few for a reveal line) lie on
    its jambs, head and sill inside the wall; cabinet: a cabinet front 0.2 m before the y = -0.15
    face covers u 1-4.5 from the floor to 2.2 m (it hides that face there)."""
    rng = np.random.default_rng(seed)
    n = 200_000 if one_sided else 400_000
    u, z = rng.uniform(0, 5, n), rng.uniform(0, 3, n)
    side = np.full(n, 0.15) if one_sided else np.where(rng.random(n) < 0.5, 0.15, -0.15)
    u0, u1, z0, z1 = hole
    empty = (u > u0) & (u < u1) & (z > z0) & (z < z1)
    if cabinet:
        empty |= (side < 0) & (u > 1) & (u < 4.5) & (z < 2.2)
    parts = [np.c_[u, side, z][~empty]]
    if cabinet:
        cu, cz = rng.uniform(1, 4.5, 40_000), rng.uniform(0, 2.2, 40_000)
        parts.append(np.c_[cu, np.full(len(cu), -0.35), cz])
    if reveal_points:
        outline = 2 * (u1 - u0 + z1 - z0)
        k = int(4 * outline)
        t = rng.uniform(0, outline, k)
        along = np.where(t < u1 - u0, u0 + t, np.where(t < 2 * (u1 - u0), u0 + t - (u1 - u0), 0))
        up = np.where(t < u1 - u0, z0, np.where(t < 2 * (u1 - u0), z1, 0))
        rest = t - 2 * (u1 - u0)
        side_cols = rest >= 0
        along[side_cols] = np.where(rest[side_cols] < z1 - z0, u0, u1)
        up[side_cols] = z0 + np.mod(rest[side_cols], z1 - z0)
        parts.append(np.c_[along, rng.uniform(-0.12, 0.12, k), up])
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.3, height=3)
    rasters = elevation_rasters([np.vstack(parts).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    return detect_all_openings(rasters, [wall])


def test_a_window_on_a_one_sided_wall_without_reveal_lines_is_found_from_points_inside_the_wall():
    """A far, sparsely scanned exterior wall: the window's reveals hold a few points (no line a
    reveal edge can be placed on), but the scan did look into the wall there: a window."""
    openings, diag = _face_hole_scene(True, (1.5, 2.7, 0.9, 2.1), reveal_points=True)
    assert len(diag["W"]["seen_faces"]) == 1
    assert [o.kind for o in openings] == ["window"]
    assert abs(openings[0].u_start_m - 1.5) < 0.03 and abs(openings[0].width_m - 1.2) < 0.05
    assert any("no edge seen as a reveal" in a for a in openings[0].assumed)
    # the same hole with nothing seen inside the wall is a shadow, and so is an empty stretch
    # from the floor (furniture's shadows reach the floor) even with points inside the wall
    openings, diag = _face_hole_scene(True, (1.5, 2.7, 0.9, 2.1), reveal_points=False)
    assert openings == [] and "a shadow" in diag["W"]["rejected"][0]["reason"]
    openings, diag = _face_hole_scene(True, (1.5, 2.5, 0.0, 2.1), reveal_points=True)
    assert openings == [] and "at floor level" in diag["W"]["rejected"][0]["reason"]


def test_a_door_whose_other_face_a_cabinet_hides_needs_points_inside_the_wall():
    """Both faces empty over a door-sized stretch, but a cabinet stands before one of them: that
    face's emptiness is its shadow. With nothing inside the wall there it is no door; with a few
    points on the jambs and head (the scan looked through) it is."""
    openings, diag = _face_hole_scene(False, (2.0, 3.0, 0.0, 2.1), reveal_points=False, cabinet=True)
    assert openings == []
    assert any("hidden by something before it" in r["reason"] for r in diag["W"]["rejected"])
    openings, _ = _face_hole_scene(False, (2.0, 3.0, 0.0, 2.1), reveal_points=True, cabinet=True)
    assert [o.kind for o in openings] == ["door"]
    assert abs(openings[0].u_start_m - 2.0) < 0.04 and abs(openings[0].width_m - 1.0) < 0.06
    # without the cabinet both empty faces are the evidence, as before
    openings, _ = _face_hole_scene(False, (2.0, 3.0, 0.0, 2.1), reveal_points=False)
    assert [o.kind for o in openings] == ["door"]


def test_a_window_over_an_unscanned_stretch_reaching_the_floor_stays_one_window():
    """Below the middle of a 1.5 m window both faces are empty down to the floor over 0.6 m (a
    shadow, an unscanned stretch): the region is cut into a sill piece, a piece reaching the floor
    and a sill piece, all with the window's head. That is one window, not a door between two
    narrow windows."""
    openings, diag = _two_faced_wall_without(
        lambda u, z, side: ((u > 1.5) & (u < 3.0) & (z > 0.9) & (z < 2.1))
        | ((u > 1.95) & (u < 2.55) & (z < 0.9)), seed=6)
    assert [o.kind for o in openings] == ["window"], diag["W"]["rejected"]
    o = openings[0]
    assert abs(o.u_start_m - 1.5) < 0.03 and abs(o.width_m - 1.5) < 0.05
    assert abs(o.sill_m - 0.9) < 0.05 and abs(o.sill_m + o.height_m - 2.1) < 0.03


def test_pieces_reaching_the_floor_join_only_a_window_whose_pieces_agree_on_its_sill():
    from cloud2ifc.engine.stages.openings import agreeing_pieces

    def edges(u0, u1, z0, z1):
        return {"u0": u0, "u1": u1, "z0": z0, "z1": z1,
                "sources": {"u0": "face", "u1": "face", "z0": "floor" if z0 == 0 else "face", "z1": "face"}}
    pieces = [(0, 45, 105, 50, 75), (0, 0, 105, 75, 105), (0, 45, 105, 105, 130)]
    one = [edges(1.0, 1.5, 0.9, 2.1), edges(1.5, 2.1, 0.0, 2.1), edges(2.1, 2.6, 0.91, 2.1)]
    assert agreeing_pieces(pieces, one, 0.02, 0.4) == [[0, 1, 2]]
    # a shadow reaching the floor, then two sill pieces that disagree (0.47 against 0.9 m): no one
    # window is there to join, so they are left apart
    pieces = [(0, 0, 105, 50, 80), (0, 25, 105, 80, 105), (0, 45, 105, 105, 130)]
    apart = [edges(1.0, 1.6, 0.0, 2.1), edges(1.6, 2.1, 0.47, 2.1), edges(2.1, 2.6, 0.9, 2.1)]
    assert agreeing_pieces(pieces, apart, 0.02, 0.4) == [[0], [1], [2]]


def _window_over_a_shadow_scene(sill_m: float | None, seed: int = 6):
    """A 5 m wall, 0.2 m thick, both faces scanned, with an opening at u 1.2-2.4 up to z 2.1 whose
    faces are empty from the floor up (a desk's shadow under a window on both faces: nothing
    says on the faces where the sill is). Inside the wall's thickness the scan saw the opening's
    jambs and head, and with `sill_m` a sill's top surface there (the jambs standing on it; the
    wall solid below it); with None the jambs run down to the floor (a doorway)."""
    def left_out(u, z, side):
        return (u > 1.2) & (u < 2.4) & (z < 2.1)
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, height=3)
    rng = np.random.default_rng(seed)
    u, z = rng.uniform(0, 5, 400_000), rng.uniform(0, 3, 400_000)
    side = np.where(rng.random(len(u)) < 0.5, 0.1, -0.1)
    parts = [np.c_[u, side, z][~left_out(u, z, side)]]
    step = 0.01
    depth = np.arange(-0.08, 0.08, step)
    bottom = 0.0 if sill_m is None else sill_m
    for jamb_u in (1.2, 2.4):
        zz, dd = (a.ravel() for a in np.meshgrid(np.arange(bottom, 2.1, step), depth))
        parts.append(np.c_[np.full(len(zz), jamb_u), dd, zz])
    for line_z in (2.1,) if sill_m is None else (2.1, sill_m):
        uu, dd = (a.ravel() for a in np.meshgrid(np.arange(1.2, 2.4, step), depth))
        parts.append(np.c_[uu, dd, np.full(len(uu), line_z)])
    xyz = np.vstack(parts).astype(np.float32)
    return detect_all_openings(elevation_rasters([xyz], [wall], [Storey(id="S", height=3)]), [wall])


def test_an_opening_empty_to_the_floor_with_a_sill_line_inside_the_wall_is_a_window():
    """Both faces are empty under a window down to the floor (a desk's shadow): the line of the
    sill's top inside the wall, with the wall solid under it, makes it a window from that sill,
    not a door; the same emptiness with jambs running to the floor and no sill stays a door."""
    openings, diag = _window_over_a_shadow_scene(sill_m=0.9)
    assert [o.kind for o in openings] == ["window"], diag["W"]["rejected"]
    o = openings[0]
    assert abs(o.sill_m - 0.9) < 0.03 and abs(o.sill_m + o.height_m - 2.1) < 0.03
    assert abs(o.u_start_m - 1.2) < 0.03 and abs(o.width_m - 1.2) < 0.04
    openings, diag = _window_over_a_shadow_scene(sill_m=None)
    assert [o.kind for o in openings] == ["door"], diag["W"]["rejected"]
    assert abs(openings[0].height_m - 2.1) < 0.03


def test_ceiling_returns_over_a_wall_are_not_points_seen_inside_it():
    """A strip of a one-sided wall under the ceiling is empty on its face (2.4-2.9 m: a shadow of
    a lamp or a beam) and shows nothing inside the wall, but the ceiling's returns lie over the
    wall's footprint in its top rows: they are no sign the scan looked into the wall, so the strip
    stays a shadow, not a high window."""
    rng = np.random.default_rng(5)
    u, z = rng.uniform(0, 5, 200_000), rng.uniform(0, 3, 200_000)
    empty = (u > 1.5) & (u < 2.7) & (z > 2.4) & (z < 2.9)
    face = np.c_[u, np.full(len(u), 0.15), z][~empty]
    ceiling = np.c_[rng.uniform(0, 5, 20_000), rng.uniform(-0.15, 0.15, 20_000), rng.uniform(2.96, 3.0, 20_000)]
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.3, height=3)
    rasters = elevation_rasters([np.vstack([face, ceiling]).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    openings, diag = detect_all_openings(rasters, [wall])
    assert openings == [], [o.assumed for o in openings]
    rejected = diag["W"]["rejected"][0]
    assert rejected["inside_points_per_m"] == 0 and "a shadow" in rejected["reason"]


def test_a_face_hole_behind_which_the_scan_saw_a_surface_inside_the_wall_is_no_window():
    """A one-sided wall's face has an empty rectangle, but the scan saw a surface 10 cm behind the
    face's plane across it (the wall's own face, the thickness assumed for the wall being wrong
    there): points fill the inside band over the whole rectangle and around it, so it is no
    window (glass leaves sparse returns, a leaf ends at the outline); with only a few points on its
    outline, or a surface filling the rectangle only, it is an opening."""
    rng = np.random.default_rng(7)
    u, z = rng.uniform(0, 5, 200_000), rng.uniform(0, 3, 200_000)
    hole = (u > 1.5) & (u < 2.7) & (z > 0.9) & (z < 2.1)
    face = np.c_[u, np.full(len(u), 0.15), z][~hole]
    su, sz = rng.uniform(1.2, 3.0, 30_000), rng.uniform(0.6, 2.4, 30_000)
    surface = np.c_[su, np.full(len(su), 0.05), sz]
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.3, height=3)
    rasters = elevation_rasters([np.vstack([face, surface]).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    openings, diag = detect_all_openings(rasters, [wall])
    assert openings == [], [o.assumed for o in openings]
    assert any("the wall's own surface" in r["reason"] for r in diag["W"]["rejected"])
    # a leaf set back in its frame fills the rectangle too, but ends at its outline: an opening
    leaf = surface[(su > 1.5) & (su < 2.7) & (sz > 0.9) & (sz < 2.1)]
    rasters = elevation_rasters([np.vstack([face, leaf]).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    openings, diag = detect_all_openings(rasters, [wall])
    assert len(openings) == 1 and abs(openings[0].u_start_m - 1.5) < 0.03
    openings, diag = _face_hole_scene(True, (1.5, 2.7, 0.9, 2.1), reveal_points=True)
    assert [o.kind for o in openings] == ["window"]


def test_two_shadows_overlapping_on_the_two_faces_are_no_door():
    """Each face of a wall scanned from both sides has a shadow reaching the floor (of something
    standing well before it), the two overlapping over a door-sized 1.0 x 2.0 m stretch, and the
    scan saw nothing inside the wall there: no door, as the left face stays empty past the
    overlap's left side and the right face past its right side. The same stretch empty on both
    faces alone (a hole with its outline on both) is a door, as before."""
    def shadows(u, z, side):
        return (((side > 0) & (u > 1.0) & (u < 3.5) & (z < 2.0))
                | ((side < 0) & (u > 2.5) & (u < 4.6) & (z < 2.6)))
    openings, diag = _two_faced_wall_without(shadows, seed=7)
    assert openings == [], [(o.kind, o.u_start_m, o.width_m) for o in openings]
    assert any("two shadows meeting" in r["reason"] for r in diag["W"]["rejected"])
    openings, _ = _two_faced_wall_without(lambda u, z, side: (u > 2.5) & (u < 3.5) & (z < 2.0), seed=7)
    assert [o.kind for o in openings] == ["door"]
    assert abs(openings[0].u_start_m - 2.5) < 0.03 and abs(openings[0].width_m - 1.0) < 0.05


def _thin_far_wall_scene(stray_points: list[tuple[float, float]], windows: list[tuple[float, float]],
                         seed: int = 8):
    """detect_all_openings on a 6 m wall, 0.3 m thick, seen from one side only and thinly (its face
    at y = 0.15 holds about 0.6 points per 2 cm cell), with windows (u0, u1) from 0.9 to 2.1 m
    empty on the face, their sill and head lines seen inside the wall, and a stray point before
    the face 0.3 m out at each (u, z) of stray_points (a mixed pixel, noise)."""
    rng = np.random.default_rng(seed)
    u, z = rng.uniform(0, 6, 27_000), rng.uniform(0, 3, 27_000)
    hole = np.zeros(len(u), dtype=bool)
    parts = []
    for u0, u1 in windows:
        hole |= (u > u0) & (u < u1) & (z > 0.9) & (z < 2.1)
        for line_z in (0.9, 2.1):
            lu = rng.uniform(u0, u1, 200)
            parts.append(np.c_[lu, rng.uniform(-0.12, 0.12, len(lu)), line_z + rng.normal(0, 0.004, len(lu))])
    parts.append(np.c_[u, np.full(len(u), 0.15), z][~hole])
    parts.append(np.array([[su, 0.45, sz] for su, sz in stray_points]).reshape(-1, 3))
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[6, 0], thickness=0.3, height=3)
    rasters = elevation_rasters([np.vstack(parts).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    return detect_all_openings(rasters, [wall])


def test_a_window_cut_in_two_by_a_stray_point_on_a_thin_far_wall_is_one_window():
    """A stray point before a thinly scanned one-sided wall, near the head of a 1.4 m window's right
    part, takes cells out of the evidence (its occluder margin): the window comes as two pieces,
    the right one's head cut low. The face between them is as empty as the hole: one window."""
    openings, diag = _thin_far_wall_scene([(2.75, 2.02)], [(1.5, 2.9)])
    assert len(diag["W"]["seen_faces"]) == 1
    assert [o.kind for o in openings] == ["window"], [(o.u_start_m, o.width_m) for o in openings]
    o = openings[0]
    assert abs(o.u_start_m - 1.5) < 0.04 and abs(o.width_m - 1.4) < 0.06
    assert abs(o.sill_m - 0.9) < 0.03 and abs(o.sill_m + o.height_m - 2.1) < 0.03
    assert diag["W"]["joined_pieces"] == 1


def test_two_windows_with_scanned_wall_between_them_stay_two():
    """Two windows 0.12 m apart on the same thin far wall, sharing sill and head: the pier between
    them is scanned like the wall, not empty like the holes, so they stay two windows."""
    openings, diag = _thin_far_wall_scene([], [(1.5, 2.3), (2.42, 3.2)])
    assert [o.kind for o in openings] == ["window", "window"], diag["W"]["rejected"]
    assert diag["W"]["joined_pieces"] == 0
    assert abs(openings[0].u_start_m - 1.5) < 0.04 and abs(openings[0].width_m - 0.8) < 0.06
    assert abs(openings[1].u_start_m - 2.42) < 0.04 and abs(openings[1].width_m - 0.78) < 0.06


def _door_behind_a_low_object_scene(jambs_from_m: float, seed: int = 9):
    """detect_all_openings on a 5 m wall, 0.2 m thick, both faces scanned uniformly, with a 1.0 x
    2.1 m doorway at u 2-3 empty on both faces, except a low object against the right face across
    it (its points in that face's band, 0.3-0.8 m up); a desk 0.95 m high before the left face
    (its top 0.3-0.6 m out); the frame's jambs inside the wall seen from `jambs_from_m` up to the
    head line at 2.1 m."""
    rng = np.random.default_rng(seed)
    u, z = rng.uniform(0, 5, 400_000), rng.uniform(0, 3, 400_000)
    side = np.where(rng.random(len(u)) < 0.5, 0.1, -0.1)
    doorway = (u > 2.0) & (u < 3.0) & (z < 2.1) & ~((side < 0) & (z > 0.3) & (z < 0.8))
    parts = [np.c_[u, side, z][~doorway]]
    du, dy = (a.ravel() for a in np.meshgrid(np.arange(1.7, 3.3, 0.02), np.arange(0.4, 0.7, 0.02)))
    parts.append(np.c_[du, dy, np.full(len(du), 0.95)])
    depth = np.arange(-0.08, 0.08, 0.02)
    for jamb_u in (2.0, 3.0):
        zz, dd = (a.ravel() for a in np.meshgrid(np.arange(jambs_from_m, 2.1, 0.02), depth))
        parts.append(np.c_[np.full(len(zz), jamb_u), dd, zz])
    uu, dd = (a.ravel() for a in np.meshgrid(np.arange(2.0, 3.0, 0.02), depth))
    parts.append(np.c_[uu, dd, np.full(len(uu), 2.1)])
    wall = Wall(id="W", storey_id="S", start=[0, 0], end=[5, 0], thickness=0.2, height=3)
    rasters = elevation_rasters([np.vstack(parts).astype(np.float32)], [wall], [Storey(id="S", height=3)])
    return detect_all_openings(rasters, [wall])


def test_a_door_frame_whose_jambs_run_to_the_floor_is_a_door_over_a_low_object_against_one_face():
    """A low object against one face across a doorway makes that face's emptiness start 0.8 m up,
    like a window's sill, and a desk before the other face hides the doorway's lower part. The
    jambs are seen unbroken down to the floor behind them, which a window's would not be (they end
    at its sill): a door, 1.0 x 2.1 m. With the jambs seen only from the object's top up it stays
    the window the faces show."""
    openings, diag = _door_behind_a_low_object_scene(jambs_from_m=0.0)
    assert [o.kind for o in openings] == ["door"], diag["W"]["frames"]
    door = openings[0]
    assert abs(door.u_start_m - 2.0) < 0.03 and abs(door.width_m - 1.0) < 0.04
    assert abs(door.height_m - 2.1) < 0.04 and door.sill_m == 0.0
    openings, diag = _door_behind_a_low_object_scene(jambs_from_m=0.8)
    assert [o.kind for o in openings] == ["window"], diag["W"]["frames"]
    assert abs(openings[0].sill_m - 0.8) < 0.05

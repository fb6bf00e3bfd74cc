"""Elevation rasters and door/window detection, on simulated scans with known truth.

Openings are tested independently of wall detection: the truth walls (openings and spaces
dropped) go into the elevation/openings stages. Positions are checked in centimetres, including
the absolute z of every opening's bottom (storey elevation + sill).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from engine import pipeline
from engine.elevation import BANDS, elevation_rasters, wall_label_raster
from engine.errors import Cancelled
from engine.model import Building, Opening, Storey, Wall
from engine.openings import detect_all_openings
from engine.params import OpeningParams, Params
from engine.synthetic import realistic_building, simple_building


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def walls_only(truth: Building) -> Building:
    """The truth without its openings and spaces: what the wall detection would hand over."""
    b = copy.deepcopy(truth)
    b.openings, b.spaces = [], []
    return b


def chunks_of(cloud, n=1_000_000):
    return [cloud.xyz[i:i + n] for i in range(0, len(cloud), n)]


def match_openings(detected: Building, truth: Building):
    """Hungarian matching per wall on the overlap of the rectangles; returns (pairs, fp, fn)."""
    pairs, fp, fn = [], 0, 0
    for wall in truth.walls:
        t = truth.openings_of(wall.id)
        d = detected.openings_of(wall.id)
        if not t or not d:
            fp, fn = fp + len(d), fn + len(t)
            continue
        cost = np.zeros((len(t), len(d)))
        for i, a in enumerate(t):
            for j, b in enumerate(d):
                du = min(a.u_start_m + a.width_m, b.u_start_m + b.width_m) - max(a.u_start_m, b.u_start_m)
                dz = min(a.sill_m + a.height_m, b.sill_m + b.height_m) - max(a.sill_m, b.sill_m)
                inter = max(du, 0) * max(dz, 0)
                cost[i, j] = -inter / (a.width_m * a.height_m + b.width_m * b.height_m - inter)
        rows, cols = linear_sum_assignment(cost)
        good = [(i, j) for i, j in zip(rows, cols) if cost[i, j] < -0.5]
        pairs += [(t[i], d[j]) for i, j in good]
        fp += len(d) - len(good)
        fn += len(t) - len(good)
    return pairs, fp, fn


def scores(detected: Building, truth: Building) -> dict:
    pairs, fp, fn = match_openings(detected, truth)
    tp = len(pairs)
    err = np.array([[abs(d.u_start_m - t.u_start_m), abs(d.width_m - t.width_m), abs(d.height_m - t.height_m),
                     abs(d.sill_m - t.sill_m),
                     abs(detected.opening_bottom_z(d) - truth.opening_bottom_z(t))] for t, d in pairs])
    return {"f1": 2 * tp / max(2 * tp + fp + fn, 1), "tp": tp, "fp": fp, "fn": fn,
            "kind_accuracy": float(np.mean([t.kind == d.kind for t, d in pairs])) if pairs else 0.0,
            "median_cm": dict(zip(("u", "width", "height", "sill", "bottom_z"), np.median(err, axis=0) * 100)),
            "max_bottom_z_cm": float(err[:, 4].max() * 100),
            "bottom_z_within_3cm": float(np.mean(err[:, 4] <= 0.03)), "pairs": pairs}


def run_openings(cloud, truth: Building, params: Params | None = None) -> pipeline.PipelineState:
    """elevation -> openings -> spaces on the truth walls, through the pipeline."""
    state = pipeline.PipelineState(cloud=cloud, building=walls_only(truth), origin=cloud.origin.copy(),
                                   completed=list(pipeline.STAGES[:pipeline.STAGES.index("elevation")]))
    return pipeline.run(state=state, params=params or Params(), start_stage="elevation")


# ------------------------------------------------------------------------------------------
# fixtures: each simulated building once per session
# ------------------------------------------------------------------------------------------
_CACHE: dict = {}


def simulated(kind: str, seed: int):
    if (kind, seed) not in _CACHE:
        make = simple_building if kind == "simple" else realistic_building
        cloud, truth = make(seed)
        _CACHE[(kind, seed)] = (cloud, truth, run_openings(cloud, truth))
    return _CACHE[(kind, seed)]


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


def test_rasters_are_stored_per_wall_in_the_diagnostics():
    cloud, truth, state = simulated("simple", 0)
    rasters = state.diagnostics["elevation"]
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
def check_simple(seed):
    cloud, truth, state = simulated("simple", seed)
    s = scores(state.building, truth)
    print(f"simple seed {seed}: F1 {s['f1']:.3f} tp {s['tp']} fp {s['fp']} fn {s['fn']} kind {s['kind_accuracy']:.3f} "
          f"median cm {({k: round(v, 2) for k, v in s['median_cm'].items()})}")
    assert s["f1"] >= 0.97
    assert s["kind_accuracy"] == 1.0
    for key in ("width", "height", "sill", "u"):
        assert s["median_cm"][key] <= 2.0, key
    # absolute z of every opening's bottom (storey elevation + sill): the 0.30 m slab-bottom bug fails
    assert s["bottom_z_within_3cm"] >= 0.95 and s["max_bottom_z_cm"] < 20.0


def check_realistic(seed):
    cloud, truth, state = simulated("realistic", seed)
    s = scores(state.building, truth)
    print(f"realistic seed {seed}: F1 {s['f1']:.3f} tp {s['tp']} fp {s['fp']} fn {s['fn']} "
          f"kind {s['kind_accuracy']:.3f} median cm {({k: round(v, 2) for k, v in s['median_cm'].items()})}")
    assert s["f1"] >= 0.92
    assert s["kind_accuracy"] >= 0.97
    for key in ("width", "height", "sill"):
        assert s["median_cm"][key] <= 2.0, key
    # absolute z of every opening's bottom: the 0.30 m slab-bottom bug would fail both
    assert s["bottom_z_within_3cm"] >= 0.9 and s["max_bottom_z_cm"] < 20.0
    # no opening where there is none: every unmatched detection would be a shadow or clutter
    assert s["fp"] <= 1


def test_simple_building_openings():
    check_simple(0)


def test_realistic_building_openings():
    check_realistic(0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_simple_building_openings_more_seeds(seed):
    check_simple(seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_realistic_building_openings_more_seeds(seed):
    check_realistic(seed)


def test_cabinet_shadows_are_rejected_with_a_reason():
    cloud, truth, state = simulated("realistic", 0)
    rejected = [r for d in state.diagnostics["openings"].values() for r in d.get("rejected", [])]
    assert any("shadow" in r["reason"] for r in rejected)
    for d in state.diagnostics["openings"].values():
        if "thresholds" in d:
            assert d["thresholds"]["empty_fraction"] == Params().openings.empty_fraction
    for o in state.building.openings:
        assert 0 < o.confidence <= 1 and o.point_support >= 0


def test_ground_floor_openings_sit_on_the_floor_not_the_slab_bottom():
    cloud, truth, state = simulated("simple", 0)
    ground = min(truth.storeys, key=lambda s: s.elevation)
    doors = [(t, d) for t, d in scores(state.building, truth)["pairs"]
             if t.kind == "door" and truth.wall(t.wall_id).storey_id == ground.id]
    assert doors
    for t, d in doors:
        assert abs(state.building.opening_bottom_z(d) - ground.elevation) < 0.02


# ------------------------------------------------------------------------------------------
# pipeline: re-run from the rasters alone, cancel
# ------------------------------------------------------------------------------------------
def test_openings_rerun_from_rasters_without_touching_points(monkeypatch):
    cloud, truth, state = simulated("simple", 0)

    def no_points(self, *args, **kwargs):
        raise AssertionError("the openings stage must not read points")

    monkeypatch.setattr(pipeline.PipelineState, "chunks", no_points)
    strict = Params()
    strict.openings.min_width_m = 1.05          # only the wide openings remain
    again = pipeline.run(state=state, params=strict, start_stage="openings")
    assert again.building.openings and all(o.width_m >= 1.05 for o in again.building.openings)
    assert len(again.building.openings) < len(state.building.openings)
    assert any("narrower" in r["reason"] for d in again.diagnostics["openings"].values()
               for r in d["rejected"])
    assert again.diagnostics["elevation"] is state.diagnostics["elevation"]
    assert again.building.spaces                  # later stages re-ran too
    # the earlier state is untouched
    assert any(o.width_m < 1.05 for o in state.building.openings)


def test_cancel_during_elevation_leaves_no_partial_result():
    cloud, truth, _ = simulated("simple", 0)
    start = pipeline.PipelineState(cloud=cloud, building=walls_only(truth), origin=cloud.origin.copy(),
                                   completed=list(pipeline.STAGES[:pipeline.STAGES.index("elevation")]))
    calls = []
    params = Params()
    params.io.chunk_points = 500_000

    def cancel():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(Cancelled):
        pipeline.run(state=start, params=params, start_stage="elevation", cancel=cancel)
    assert "elevation" not in start.diagnostics and not start.building.openings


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

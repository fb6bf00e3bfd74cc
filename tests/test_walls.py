"""Walls on simulated buildings, scored with engine.evaluate (several seeds, never tuned to one).

Figures reached when this was written (issue-3 targets in brackets): simple seeds 0/1/2 (and 3):
F1 1.00 [0.98], axis offset median 0.01-0.02 cm [1 cm]; realistic seeds 0/1/2 (and 3, 4): F1 1.00
[0.95], the 60-75 deg wall found on every storey, axis offset median 0.02-0.03 cm [2 cm].
"""
import pickle

import numpy as np
import pytest

from engine.evaluate import evaluate
from engine.params import Params
from engine.pipeline import run


def _simulated(request, kind: str, seed: int):
    """Simulated (cloud, truth), cached on disk in pytest's cache (simulation takes 10-20 s)."""
    from engine import synthetic
    folder = request.config.cache.mkdir("cloud2ifc-sim-v2")
    path = folder / f"{kind}{seed}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes())
    data = (synthetic.simple_building if kind == "simple" else synthetic.realistic_building)(seed)
    path.write_bytes(pickle.dumps(data))
    return data


def _walls_of(request, kind, seed):
    cloud, truth = _simulated(request, kind, seed)
    params = Params()
    params.preprocess.outlier_removal = False
    state = run(cloud, params, stop_after="walls")
    return state, truth, evaluate(state.building, truth)


_SLOW = pytest.mark.slow


@pytest.fixture(scope="session", params=[0, 1, pytest.param(2, marks=_SLOW)], ids=lambda s: f"simple{s}")
def simple(request):
    return _walls_of(request, "simple", request.param)


@pytest.fixture(scope="session", params=[0, pytest.param(1, marks=_SLOW), pytest.param(2, marks=_SLOW)],
                ids=lambda s: f"realistic{s}")
def realistic(request):
    return _walls_of(request, "realistic", request.param)


def test_simple_building_walls(simple):
    state, truth, report = simple
    w = report.walls
    assert w.f1 >= 0.98, (w.unmatched_detected, w.unmatched_truth)
    assert w.axis_offset_median_cm <= 1.0
    assert w.thickness_error_measured_median_cm <= 1.0
    # every detected wall carries its evidence
    assert all(x.point_support > 0 and 0 < x.confidence <= 1 for x in state.building.walls)
    # exterior walls are found as exterior
    det = {x.id: x for x in state.building.walls}
    tru = {x.id: x for x in truth.walls}
    pairs = [(det[d], tru[t]) for d, t in w.pairs]
    assert np.mean([d.is_external == t.is_external for d, t in pairs]) >= 0.9


def _oblique_truth_ids(state, truth):
    frame = np.radians(state.diagnostics["preprocess"]["dominant_direction_deg"])
    out = []
    for t in truth.walls:
        angle = np.degrees(np.arctan2(t.direction[1], t.direction[0]) - frame) % 90
        if 10 < angle < 80:
            out.append(t.id)
    return out


def test_realistic_building_walls(realistic):
    state, truth, report = realistic
    w = report.walls
    assert w.f1 >= 0.95, (w.unmatched_detected, w.unmatched_truth)
    assert w.axis_offset_median_cm <= 2.0


def test_realistic_building_non_orthogonal_wall_found(realistic):
    state, truth, report = realistic
    matched = {t for _, t in report.walls.pairs}
    oblique = _oblique_truth_ids(state, truth)
    assert oblique and all(t in matched for t in oblique)


def test_one_sided_walls_are_flagged_assumed(realistic):
    state, _, _ = realistic
    one_sided = [x for x in state.building.walls if "thickness" in x.assumed]
    p = Params().walls
    defaults = np.array([p.default_exterior_thickness_m, p.default_interior_thickness_m])
    assert one_sided
    assert all(np.min(np.abs(defaults - x.thickness)) < 1e-6 for x in one_sided)


def test_seen_side_and_furniture_rules_on_a_tiny_frame():
    """A face with floor points on one side only is seen from that side; a low face with a line
    seen above it from the same side is furniture (no wall)."""
    from engine import walls as wl
    nv, nu, n_slices = 200, 40, 8
    frame = wl.FamilyFrame(0.0, 0.0, 0.0, nu, nv)
    arr = wl.FamilyArrays(*(np.zeros((nv, nu), np.int32) for _ in range(2)), np.zeros((nv, nu)),
                          np.zeros((nv, nu), np.uint8), np.zeros((nv, nu), np.int32), n_slices)
    wall_row, cabinet_row = 150, 100           # room at low v: the cabinet stands in front of the wall
    arr.counts[wall_row, :] = 50
    arr.bits[wall_row, :] = 0b11100000          # only the top of the wall is seen above the cabinet
    arr.counts[cabinet_row, 5:25] = 80
    arr.bits[cabinet_row, 5:25] = 0b00011111    # the cabinet's front reaches slice 4
    arr.labelled[:] = arr.counts
    arr.room[:95, :] = 2                        # floor and ceiling seen in the room
    arr.room[101:148, :] = 1                    # ceiling above the cabinet
    faces = wl.extract_faces(arr, frame, 0, np.array([cabinet_row]), min_face_length_m=0.3,
                             min_height_fraction=0.6)
    assert len(faces) == 1 and faces[0].side in (-1, 0)   # ceiling seen above the cabinet: 2:1 at best
    assert abs(faces[0].u0 - 0.5) < 0.11 and abs(faces[0].u1 - 2.5) < 0.11
    assert wl.drop_furniture_faces(faces, arr, frame, np.array([cabinet_row, wall_row])) == []


def _tiny_arrays(nv=200, nu=40, n_slices=8):
    from engine import walls as wl
    frame = wl.FamilyFrame(0.0, 0.0, 0.0, nu, nv)
    z = lambda dtype=np.int32: np.zeros((nv, nu), dtype)
    return frame, wl.FamilyArrays(z(), z(), z(np.float64), z(np.uint8), z(), n_slices, z())


def test_a_face_that_does_not_reach_the_ceiling_is_no_wall():
    """A shelf's front covers the whole band of a low storey but is never seen just below the
    ceiling; the wall is."""
    from engine import walls as wl
    frame, arr = _tiny_arrays()
    shelf_row, wall_row = 100, 150
    for row, reach in ((shelf_row, False), (wall_row, True)):
        arr.counts[row, 5:35] = 40
        arr.bits[row, 5:35] = 0xFF
        if reach:
            arr.top[row, 5:35] = 3
    arr.room[:95, :] = 2
    faces = wl.extract_faces(arr, frame, 0, np.array([shelf_row, wall_row]), min_top_fraction=0.5)
    assert [f.row for f in faces] == [wall_row]


def test_collinear_pieces_merge_across_a_lintel_but_not_across_open_space_or_a_crossing_wall():
    from engine import walls as wl
    from engine.pipeline import _crossing_test
    frame, arr = _tiny_arrays(nu=100)
    a = wl.WallPiece(0, 1.00, 1.20, 0.5, 2.5, True, True, 100)
    b = wl.WallPiece(0, 1.00, 1.20, 3.5, 5.5, True, True, 100)
    lintel = lambda x, y: wl.gap_shows_wall(arr, frame, x, y)
    arr.room[80:140, :] = 1                        # floor and ceiling seen all along the line
    assert len(wl.merge_collinear([a, b], gap_is_wall=lintel)) == 2      # open space in the gap
    arr.top[frame.row(1.0), 20:40] = 2                                    # the lintel above a door
    assert len(wl.merge_collinear([a, b], gap_is_wall=lintel)) == 1
    # a wall of the other direction passing through the gap splits them; one ending on the line does not
    through = wl.WallPiece(0, -3.1, -2.9, -3.0, 3.0, True, True, 100).body(wl.FamilyFrame(90.0, 0, 0, 1, 1))
    ending = wl.WallPiece(0, -3.1, -2.9, 1.1, 3.0, True, True, 100).body(wl.FamilyFrame(90.0, 0, 0, 1, 1))
    assert len(wl.merge_collinear([a, b], blocked=_crossing_test(frame, [through]), gap_is_wall=lintel)) == 2
    assert len(wl.merge_collinear([a, b], blocked=_crossing_test(frame, [ending]), gap_is_wall=lintel)) == 1

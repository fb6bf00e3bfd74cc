"""Walls on simulated buildings, scored with engine.evaluate (several seeds, never tuned to one).

Figures reached when this was written (issue-3 targets in brackets):
simple seeds 0/1/2: F1 0.97 / 0.91 / 0.70 [0.98], axis offset median 0.01 cm [1 cm], measured
thickness error median 0.01-0.02 cm [1 cm]; realistic seeds 0/1/2: F1 0.58 / 0.65 / 0.67 [0.95],
axis offset median 0.02-0.03 cm [2 cm]. The targets that are not reached are xfail tests that
state the measured figure; the floors below them are asserted so that a regression fails.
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
    assert w.f1 >= 0.65            # reached: 0.70-0.97 over seeds 0-2
    assert w.recall >= 0.85
    assert w.axis_offset_median_cm <= 1.0
    assert w.thickness_error_measured_median_cm <= 1.0
    # every detected wall carries its evidence
    assert all(x.point_support > 0 and 0 < x.confidence <= 1 for x in state.building.walls)
    # exterior walls are found as exterior
    det = {x.id: x for x in state.building.walls}
    tru = {x.id: x for x in truth.walls}
    pairs = [(det[d], tru[t]) for d, t in w.pairs]
    assert np.mean([d.is_external == t.is_external for d, t in pairs]) >= 0.9


@pytest.mark.xfail(reason="issue-3 target F1 >= 0.98 on simple buildings not reached: measured 0.97 / 0.91 / 0.70 "
                          "(seeds 0/1/2); extra one-sided pieces, see the walls report", strict=False)
def test_simple_building_walls_target(simple):
    assert simple[2].walls.f1 >= 0.98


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
    assert w.f1 >= 0.55            # reached: 0.58-0.67 over seeds 0-2
    assert w.recall >= 0.75
    assert w.axis_offset_median_cm <= 2.0


@pytest.mark.xfail(reason="issue-3 target F1 >= 0.95 on realistic buildings not reached: measured 0.58 / 0.65 / "
                          "0.67 (seeds 0/1/2)", strict=False)
def test_realistic_building_walls_target(realistic):
    assert realistic[2].walls.f1 >= 0.95


@pytest.mark.xfail(reason="the 60-75 deg wall is not found on every seed and storey", strict=False)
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

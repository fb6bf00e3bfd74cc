"""evaluate(): every score reacts to the defect it is meant to measure."""
import copy

import numpy as np
import pytest

from cloud2ifc.engine.evaluate import evaluate
from cloud2ifc.engine.model import Building, Wall
from cloud2ifc.engine.sim.scanner import BuildingSpec, make_building


@pytest.fixture(scope="module")
def truth() -> Building:
    return make_building(BuildingSpec(storeys=2, seed=3, rotation_deg=22.0, non_orthogonal_wall=True,
                                      survey_offset=(512000.0, 5412000.0, 250.0)))


def shifted(wall: Wall, metres: float) -> None:
    """Move a wall sideways (along its normal) in place."""
    n = wall.normal * metres
    wall.start = list(np.asarray(wall.start) + n)
    wall.end = list(np.asarray(wall.end) + n)


def test_truth_against_itself_is_perfect(truth):
    report = evaluate(copy.deepcopy(truth), truth)
    for group in (report.storeys, report.slabs, report.walls, report.openings, report.spaces):
        assert group.precision == 1.0 and group.recall == 1.0 and group.f1 == 1.0
        assert not group.unmatched_detected and not group.unmatched_truth
    assert report.storeys.max_elevation_error_m == 0.0
    assert report.walls.axis_offset_median_cm == pytest.approx(0.0, abs=1e-9)
    assert report.walls.axis_offset_p90_cm == pytest.approx(0.0, abs=1e-9)
    assert report.walls.thickness_error_median_cm == 0.0 and report.walls.endpoint_error_median_cm == 0.0
    assert report.openings.kind_accuracy == 1.0 and report.openings.width_error_median_cm == 0.0
    assert report.openings.bottom_z_error_median_cm == 0.0
    assert report.spaces.iou_median == pytest.approx(1.0) and report.spaces.area_error_median_pct == pytest.approx(0.0)
    assert report.to_dict()["walls"]["f1"] == 1.0 and "walls P 1.00" in report.summary()


def test_two_missing_walls_lower_recall_by_their_share(truth):
    detected = copy.deepcopy(truth)
    gone = {detected.walls[1].id, detected.walls[6].id}
    detected.walls = [w for w in detected.walls if w.id not in gone]
    lost_openings = [o for o in detected.openings if o.wall_id in gone]
    detected.openings = [o for o in detected.openings if o.wall_id not in gone]
    report = evaluate(detected, truth)
    n = len(truth.walls)
    assert report.walls.recall == pytest.approx((n - 2) / n)
    assert report.walls.precision == 1.0
    assert sorted(report.walls.unmatched_truth) == sorted(gone)
    assert report.openings.recall == pytest.approx(1 - len(lost_openings) / len(truth.openings))


def test_walls_moved_by_10_cm_report_10_cm_and_fail_a_tighter_tolerance(truth):
    detected = copy.deepcopy(truth)
    for wall in detected.walls:
        shifted(wall, 0.10)
    report = evaluate(detected, truth)
    assert report.walls.recall == 1.0
    assert report.walls.axis_offset_median_cm == pytest.approx(10.0, abs=1e-6)
    assert report.walls.axis_offset_p90_cm == pytest.approx(10.0, abs=1e-6)
    assert report.walls.endpoint_error_median_cm == pytest.approx(10.0, abs=1e-6)
    strict = evaluate(detected, truth, wall_max_offset_m=0.05)
    assert strict.walls.recall == 0.0 and strict.walls.precision == 0.0
    assert strict.openings.recall == 0.0  # openings need their host walls matched


def test_one_wall_moved_too_far_is_unmatched(truth):
    detected = copy.deepcopy(truth)
    moved = detected.walls[0]
    shifted(moved, 0.40)
    report = evaluate(detected, truth)
    assert moved.id in report.walls.unmatched_detected and moved.id in report.walls.unmatched_truth
    assert report.walls.precision == pytest.approx(1 - 1 / len(truth.walls))


def test_a_door_turned_into_a_window_lowers_kind_accuracy(truth):
    detected = copy.deepcopy(truth)
    door = next(o for o in detected.openings if o.kind == "door")
    door.kind = "window"
    report = evaluate(detected, truth)
    assert report.openings.recall == 1.0
    assert report.openings.kind_accuracy == pytest.approx(1 - 1 / len(truth.openings))


def test_opening_size_and_position_errors(truth):
    detected = copy.deepcopy(truth)
    for o in detected.openings:
        o.width_m += 0.04
        o.u_start_m -= 0.02  # keeps the centre in place
        o.height_m += 0.06
        o.sill_m += 0.03
    report = evaluate(detected, truth)
    assert report.openings.recall == 1.0
    assert report.openings.width_error_median_cm == pytest.approx(4.0)
    assert report.openings.height_error_median_cm == pytest.approx(6.0)
    assert report.openings.sill_error_median_cm == pytest.approx(3.0)
    assert report.openings.bottom_z_error_median_cm == pytest.approx(3.0)
    far = copy.deepcopy(truth)
    far.openings[0].u_start_m += 0.5
    assert evaluate(far, truth).openings.recall == pytest.approx(1 - 1 / len(truth.openings))


def test_rejected_elements_are_ignored_and_extra_ones_cost_precision(truth):
    detected = copy.deepcopy(truth)
    extra = Wall(id="extra", storey_id="S0", start=[1.0, 1.0], end=[1.0, 3.0], thickness=0.1,
                 base_z=0.0, height=detected.storeys[0].height)
    detected.walls.append(extra)
    assert evaluate(detected, truth).walls.precision == pytest.approx(len(truth.walls) / (len(truth.walls) + 1))
    extra.status = "rejected"
    detected.walls[0].status = "rejected"
    report = evaluate(detected, truth)
    assert report.walls.precision == 1.0
    assert report.walls.recall == pytest.approx(1 - 1 / len(truth.walls))


def test_storey_slab_and_space_errors(truth):
    detected = copy.deepcopy(truth)
    detected.storeys[1].elevation += 0.05
    detected.slabs[0].thickness += 0.02
    room = detected.spaces[0]
    room.outline = [[x * 0.9 + 0.1 * np.mean(np.asarray(room.outline)[:, 0]),
                     y * 0.9 + 0.1 * np.mean(np.asarray(room.outline)[:, 1])] for x, y in room.outline]
    report = evaluate(detected, truth)
    assert report.storeys.max_elevation_error_m == pytest.approx(0.05)
    assert max(abs(e) for e in report.slabs.thickness_error_m) == pytest.approx(0.02)
    assert report.spaces.recall == 1.0  # a room 10 % smaller each way still overlaps by IoU 0.81
    assert report.spaces.area_error_median_pct == 0.0  # the other rooms are exact
    assert evaluate(detected, truth, space_min_iou=0.9).spaces.recall == pytest.approx(1 - 1 / len(truth.spaces))


def test_a_different_local_origin_is_compensated(truth):
    detected = copy.deepcopy(truth)
    delta = np.array([3.0, -2.0, 1.0])
    detected.origin = list(np.asarray(truth.origin) + delta)
    for w in detected.walls:
        w.start, w.end = list(np.asarray(w.start) - delta[:2]), list(np.asarray(w.end) - delta[:2])
        w.base_z -= delta[2]
    for s in detected.storeys:
        s.elevation -= delta[2]
    for s in detected.slabs:
        s.top_z -= delta[2]
        s.outline = [list(np.asarray(p) - delta[:2]) for p in s.outline]
    for s in detected.spaces:
        s.outline = [list(np.asarray(p) - delta[:2]) for p in s.outline]
    report = evaluate(detected, truth)
    assert report.walls.f1 == 1.0 and report.walls.axis_offset_median_cm == pytest.approx(0.0, abs=1e-6)
    assert report.openings.f1 == 1.0 and report.spaces.f1 == 1.0 and report.storeys.f1 == 1.0
    assert report.storeys.max_elevation_error_m == pytest.approx(0.0, abs=1e-9)


def test_an_empty_detection_scores_zero(truth):
    report = evaluate(Building(origin=truth.origin), truth)
    assert report.walls.recall == 0.0 and report.walls.f1 == 0.0 and report.walls.axis_offset_median_cm is None
    assert report.openings.recall == 0.0 and report.spaces.recall == 0.0

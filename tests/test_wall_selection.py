"""The storey-wide wall decision (engine/stages/walls/selection.py) on a hand-made storey: a 6 m x 4 m
room whose floor was seen, candidate walls as the earlier steps hand them over, with the junk the
scans of users show: a hedge outside, a rotated desk's face in the room, a cabinet's face in front
of a wall, a far wall found only in part, an exterior wall's outer face unpaired."""
import numpy as np
import pytest

from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.joining import WallDraft
from cloud2ifc.engine.stages.walls.pairing import WallPiece
from cloud2ifc.engine.stages.walls.selection import decide_walls

GRID = Grid(-3.0, -3.0, 0.1, 100, 120)


def _free(x0=0.0, y0=0.0, x1=6.0, y1=4.0) -> np.ndarray:
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = GRID.centres(rows.ravel(), cols.ravel())
    return ((x > x0) & (x < x1) & (y > y0) & (y < y1)).reshape(GRID.rows, GRID.cols)


def _draft(angle_deg, u0, u1, v_lo, v_hi, seen_lo=True, seen_hi=True, support=1000) -> WallDraft:
    """A draft of the family at `angle_deg`: u along it, v across (FamilyFrame's frame)."""
    frame = FamilyFrame(angle_deg, 0.0, 0.0, 1, 1)
    piece = WallPiece(0, v_lo, v_hi, u0, u1, seen_lo, seen_hi, support)
    return WallDraft(frame.xy(u0, piece.axis_v), frame.xy(u1, piece.axis_v), piece.thickness, piece, frame)


def _room_walls():
    """The room's four walls, one-sided (seen from inside), 0.2 m assumed; at x = 6 only 1-3 m found."""
    return [_draft(0, 0, 6, -0.2, 0.0, False, True),      # y = 0, seen from +y
            _draft(0, 0, 6, 4.0, 4.2, True, False),       # y = 4, seen from -y
            _draft(90, 0, 4, 0.0, 0.2, False, True),      # x = 0 (v = -x), seen from -v = +x
            _draft(90, 1, 3, -6.2, -6.0, True, False, 200)]  # x = 6, the thinly scanned far end


def _ends(walls):
    return sorted((tuple(np.round(w.start, 2)), tuple(np.round(w.end, 2))) for w in walls)


def test_the_rooms_walls_stay_and_the_far_one_runs_on_to_the_corners():
    walls, diag = decide_walls(_room_walls(), _free(), GRID)
    assert len(walls) == 4
    far = [w for w in walls if abs(w.start[0] - 6.1) < 0.05 and abs(w.end[0] - 6.1) < 0.05]
    assert len(far) == 1 and sorted([far[0].start[1], far[0].end[1]]) == pytest.approx([-0.1, 4.1], abs=0.02)
    assert diag["room_cells"] >= 1 and diag["room_area_m2"] == pytest.approx(6.2 * 4.2, rel=0.05)


def test_junk_goes_a_hedge_a_rotated_desk_and_a_cabinet_in_front_of_a_wall():
    hedge = _draft(0, 1, 5, -2.5, -2.2, True, False)                   # 2.5 m outside, seen from outside
    desk = _draft(10, 2.0, 3.5, 1.0, 1.05, False, True, 300)           # a face at 10 deg in the room
    cabinet = _draft(0, 1, 3, 3.4, 3.6, True, False, 300)              # 0.4 m in front of the y = 4 wall
    walls, diag = decide_walls(_room_walls() + [hedge, desk, cabinet], _free(), GRID)
    assert len(walls) == 4, _ends(walls)
    reasons = [c["reason"] for c in diag["candidates"]]
    assert reasons[4].startswith("dropped: no room") and reasons[5].startswith("dropped: inside a room")


def test_inner_and_outer_face_of_an_exterior_wall_become_one_wall_of_the_measured_thickness():
    outer = _draft(0, 0.5, 5.5, -0.35, -0.05, True, False, 800)      # its outer face at y = -0.35, seen from -y
    walls, _ = decide_walls(_room_walls() + [outer], _free(), GRID)
    assert len(walls) == 4
    south = [w for w in walls if abs(w.direction[1]) < 0.1 and max(w.start[1], w.end[1]) < 1]
    assert len(south) == 1
    assert south[0].thickness == pytest.approx(0.35, abs=0.01)
    assert south[0].piece.seen_lo and south[0].piece.seen_hi
    assert south[0].start[1] == pytest.approx(-0.175, abs=0.01)


def test_a_station_makes_a_room_of_an_unseen_floor_and_rays_through_a_candidate_drop_it():
    """A second room at x = 6..9 whose floor no one saw: without evidence its far wall (x = 9) stands
    outside the building and goes; with a station in it, it is a room, closed by its walls. A
    candidate at x = 3 that the rays crossed low and high along its whole length is no wall."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    east = [_draft(0, 6, 9, -0.2, 0.0, False, True), _draft(0, 6, 9, 4.0, 4.2, True, False),
            _draft(90, 0, 4, -9.2, -9.0, True, False)]
    ghost = _draft(90, 0.5, 3.5, -3.05, -2.95, True, True, 500)
    walls, _ = decide_walls(_room_walls() + east, _free(), GRID)
    assert not any(abs(w.start[0] - 9.1) < 0.05 and abs(w.end[0] - 9.1) < 0.05 for w in walls), _ends(walls)
    crossed = np.zeros((GRID.rows, GRID.cols), np.int64)
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = GRID.centres(rows.ravel(), cols.ravel())
    crossed.ravel()[(x > 1) & (x < 5) & (y > 0.2) & (y < 3.8)] = 10
    evidence = Evidence(np.array([[7.5, 2.0], [2.0, 2.0]]), np.zeros((0, 2)), crossed, crossed)
    walls, diag = decide_walls(_room_walls() + east + [ghost], _free(), GRID, evidence=evidence)
    assert any(abs(w.start[0] - 9.1) < 0.05 and abs(w.end[0] - 9.1) < 0.05 for w in walls), _ends(walls)
    assert not any(abs(w.start[0] - 3.0) < 0.1 and abs(w.end[0] - 3.0) < 0.1 for w in walls), _ends(walls)
    assert len(diag["crossed_by_rays"]) == 1


def _rays_below_the_ceiling_only():
    """Evidence with rays seen just above the floor over the room and none just below the ceiling:
    every candidate in it seems to reach the ceiling."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = GRID.centres(rows.ravel(), cols.ravel())
    low = np.zeros((GRID.rows, GRID.cols), np.int64)
    low.ravel()[(x > 0.2) & (x < 5.8) & (y > 0.2) & (y < 3.8)] = 10
    return Evidence(np.array([[4.0, 2.0]]), np.zeros((0, 2)), low, np.zeros_like(low))


def test_short_one_sided_stubs_go_unless_a_room_needs_them_to_close():
    """A 1 m face seen from one side in the room (a wardrobe's side, up to the ceiling) is furniture;
    the far wall found over 1 m only is a stub too, but the room closes on it, so it comes back."""
    walls = _room_walls()
    walls[3] = _draft(90, 0.8, 1.7, -6.1, -6.0, True, False, 200)   # 0.1 m: joins reach less far
    stub = _draft(90, 0.1, 1.1, -2.05, -1.95, True, False, 400)       # at x = 2, from the south wall
    kept, diag = decide_walls(walls + [stub], _free(), GRID, evidence=_rays_below_the_ceiling_only())
    assert len(kept) == 4, _ends(kept)
    assert diag["candidates"][4]["reason"].startswith("dropped: one face seen and shorter")
    far = [w for w in kept if abs(w.start[0] - 6.05) < 0.05 and abs(w.end[0] - 6.05) < 0.05]
    assert len(far) == 1 and sorted([far[0].start[1], far[0].end[1]]) == pytest.approx([-0.1, 4.1], abs=0.02)


def test_a_dropped_stub_a_few_millimetres_off_the_rooms_boundary_still_closes_it():
    """The room's far side follows another candidate of the same wall, 1 cm off the dropped 0.5 m stub
    at x = 6.05 (the boundary runs 6.05 -> 6.07 m over the 4 m): the stub comes back and runs on."""
    from shapely.geometry import Polygon

    from cloud2ifc.engine.stages.walls.selection import close_rooms
    kept = _room_walls()[:3]
    stub = _draft(90, 1.5, 2.0, -6.1, -6.0, True, False, 200)
    walls = close_rooms(kept, [stub], Polygon([(0, 0), (6.05, 0), (6.07, 4), (0, 4)]))
    assert len(walls) == 4 and walls[3] is stub
    assert sorted([stub.start[1], stub.end[1]]) == pytest.approx([0.0, 4.0], abs=0.05)


def test_a_tall_cabinet_face_beside_a_wall_goes():
    """A face 2.5 m long 0.4 m in front of the y = 4 wall, seen from the room, reaching the ceiling:
    no room is 0.4 m wide, it is a cabinet's front."""
    cabinet = _draft(0, 1, 3.5, 3.4, 3.6, True, False, 300)
    kept, diag = decide_walls(_room_walls() + [cabinet], _free(), GRID, evidence=_rays_below_the_ceiling_only())
    assert not diag["candidates"][4]["reason"].startswith("dropped")   # the labels alone keep it
    assert len(kept) == 4, _ends(kept)
    assert not any(abs(w.start[1] - 3.5) < 0.05 for w in kept)


def test_a_partition_run_on_past_a_t_junction_ends_there_and_both_stay():
    """A partition at x = 3 and one at y = 2 that runs 0.8 m past it (a merge across the junction):
    not two walls crossing, a T-junction."""
    across = _draft(90, 0, 4, -3.05, -2.95, True, True, 2000)
    run_on = _draft(0, 0, 3.8, 1.95, 2.05, True, True, 1000)
    kept, _ = decide_walls(_room_walls() + [across, run_on], _free(), GRID)
    assert len(kept) == 6, _ends(kept)
    middle = [w for w in kept if abs(w.start[1] - 2.0) < 0.05 and abs(w.end[1] - 2.0) < 0.05]
    assert len(middle) == 1 and max(middle[0].start[0], middle[0].end[0]) == pytest.approx(3.0, abs=0.02)


def test_a_split_levels_copy_of_the_main_facade_goes_stacked_storeys_keep_theirs():
    from cloud2ifc.engine.model import Wall
    from cloud2ifc.engine.stages.walls.building import drop_copies_across_storeys
    main = Wall(id="W0-0", storey_id="S0", start=[0, 0], end=[10, 0], thickness=0.3, base_z=0.0, height=3.0)
    above = Wall(id="W2-0", storey_id="S2", start=[0, 0], end=[10, 0], thickness=0.3, base_z=3.3, height=3.0)
    wing = Wall(id="W1-0", storey_id="S1", start=[2, 0.03], end=[6, 0.03], thickness=0.3, base_z=1.6, height=2.5)
    wing_own = Wall(id="W1-1", storey_id="S1", start=[2, 0], end=[2, -4], thickness=0.2, base_z=1.6, height=2.5)
    kept, dropped = drop_copies_across_storeys([main, above, wing, wing_own])
    assert dropped == ["W1-0"] and [w.id for w in kept] == ["W0-0", "W2-0", "W1-1"]


def test_a_station_in_a_room_its_storeys_ceiling_missed_stands_in_that_storey():
    from cloud2ifc.engine.model import Storey
    from cloud2ifc.engine.stages.walls.evidence import station_storeys
    storeys = [Storey(id="S0", elevation=0.0, height=3.0), Storey(id="S1", elevation=3.3, height=3.0)]
    ground, upper = _free(0, 0, 3, 4), _free(0, 0, 6, 4)          # the ground floor's east room was lost
    stations = np.array([[1.5, 2.0, 1.5], [4.5, 2.0, 1.5], [4.5, 2.0, 4.8], [8.0, 2.0, 1.5]])
    assert station_storeys(stations, storeys, GRID, [ground, upper]).tolist() == [0, 0, 1, -1]


def test_a_wing_whose_copy_is_longer_still_leaves_the_main_storeys_walls():
    """The wing (beside the heights of the storey below and the one above) saw more of the facade
    than the ground storey's wall: the ground storey's wall stays, the wing's copy goes."""
    from cloud2ifc.engine.model import Wall
    from cloud2ifc.engine.stages.walls.building import drop_copies_across_storeys
    main = Wall(id="W0-0", storey_id="S0", start=[2, 0], end=[8, 0], thickness=0.3, base_z=0.0, height=3.0)
    above = Wall(id="W2-0", storey_id="S2", start=[0, 5], end=[1, 5], thickness=0.3, base_z=3.3, height=3.0)
    wing = Wall(id="W1-0", storey_id="S1", start=[0, 0.03], end=[10, 0.03], thickness=0.3, base_z=1.6, height=2.5)
    kept, dropped = drop_copies_across_storeys([main, above, wing])
    assert dropped == ["W1-0"]


def test_a_short_panel_seen_from_both_sides_does_not_undo_the_wall_it_leans_on():
    """A 2 m panel 6 cm thick at 10 degrees, both faces seen, leaning on the south wall (seen from the
    room only, with more points): they meet at a sliver of an angle, so one goes, and it is the panel."""
    panel = _draft(10, 1.03, 3.03, 0.04, 0.10, True, True, 300)
    kept, _ = decide_walls(_room_walls() + [panel], _free(), GRID)
    assert len(kept) == 4, _ends(kept)
    south = [w for w in kept if abs(w.start[1] + 0.1) < 0.05 and abs(w.end[1] + 0.1) < 0.05]
    assert len(south) == 1 and abs(south[0].end[0] - south[0].start[0]) == pytest.approx(6.2, abs=0.02)


def test_two_partitions_meeting_a_crossing_wall_with_a_jog_stay_two_walls():
    """Partitions at y = 2.0 (x 0-3) and y = 2.09 (x 3-6) meet the partition at x = 3 from its two
    sides, their axes 9 cm apart: two walls, each on its own axis, not one merged across the jog."""
    across = _draft(90, 0, 4, -3.05, -2.95, True, True, 2000)
    west = _draft(0, 0, 3, 1.9, 2.1, True, True, 1000)
    east = _draft(0, 3, 6, 1.99, 2.19, True, True, 900)
    kept, _ = decide_walls(_room_walls() + [across, west, east], _free(), GRID)
    assert len(kept) == 7, _ends(kept)
    for y, x_far in ((2.0, -0.1), (2.09, 6.1)):
        piece = [w for w in kept if abs(w.start[1] - y) < 0.01 and abs(w.end[1] - y) < 0.01]
        assert len(piece) == 1 and sorted([piece[0].start[0], piece[0].end[0]]) == pytest.approx(
            sorted([x_far, 3.0]), abs=0.02)


PLAN_GRID = Grid(-3.0, -3.0, 0.02, 500, 600)


def _band_points(*boxes) -> np.ndarray:
    """A wall-band density on PLAN_GRID holding points in each (x0, y0, x1, y1) box."""
    rows, cols = np.mgrid[0:PLAN_GRID.rows, 0:PLAN_GRID.cols]
    x, y = PLAN_GRID.centres(rows.ravel(), cols.ravel())
    density = np.zeros(PLAN_GRID.rows * PLAN_GRID.cols, np.int32)
    for x0, y0, x1, y1 in boxes:
        density[(x > x0) & (x < x1) & (y > y0) & (y < y1)] = 5
    return density.reshape(PLAN_GRID.rows, PLAN_GRID.cols)


def _partition_found_in_part(density, top_rays=None):
    """The room split at x = 3 by a partition whose faces were found over its first 0.6 m only."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    partition = _draft(90, 0, 0.6, -3.05, -2.95, True, True, 300)
    evidence = Evidence(np.array([[1.5, 2.0], [4.5, 2.0]]), np.zeros((0, 2)),
                        None if top_rays is None else np.zeros_like(top_rays), top_rays, density, PLAN_GRID)
    walls, diag = decide_walls(_room_walls() + [partition], _free(), GRID, evidence=evidence)
    middle = [w for w in walls if abs(w.start[0] - 3.0) < 0.05 and abs(w.end[0] - 3.0) < 0.05]
    assert len(middle) == 1, _ends(walls)
    return sorted([middle[0].start[1], middle[0].end[1]]), diag


def test_a_partition_found_in_part_runs_on_to_the_wall_its_points_reach():
    """The band shows the partition on from 0.6 m to the far wall, with a 0.9 m doorway (its lintel
    unseen) in it: the partition runs on to the y = 4 wall."""
    density = _band_points((2.96, 0.0, 3.04, 2.0), (2.96, 2.9, 3.04, 4.0))
    ends, diag = _partition_found_in_part(density)
    assert ends == pytest.approx([-0.1, 4.1], abs=0.02)
    assert len(diag["run_on_to_walls"]) == 1 and diag["run_on_to_walls"][0]["longest_gap_m"] == pytest.approx(0.9, abs=0.05)


@pytest.mark.parametrize("case", ["open passage", "gap wider than a doorway", "rays passed over it"])
def test_a_partition_found_in_part_stays_short_without_evidence_that_it_goes_on(case):
    """No points past 1.2 m (an open passage); points with a 1.6 m gap; points all along (shelves
    on the line) but rays crossed the line just below the ceiling: it stays 0.6 m (plus its join)."""
    boxes = {"open passage": [(2.96, 0.0, 3.04, 1.2)],
             "gap wider than a doorway": [(2.96, 0.0, 3.04, 1.4), (2.96, 3.0, 3.04, 4.0)],
             "rays passed over it": [(2.96, 0.0, 3.04, 4.0)]}[case]
    top = None
    if case == "rays passed over it":
        rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
        x, y = GRID.centres(rows.ravel(), cols.ravel())
        top = np.zeros((GRID.rows, GRID.cols), np.int64)
        top.ravel()[(x > 0.2) & (x < 5.8) & (y > 1.0) & (y < 3.8)] = 10
    ends, diag = _partition_found_in_part(_band_points(*boxes), top)
    assert ends == pytest.approx([-0.1, 0.6], abs=0.02)
    assert diag["run_on_to_walls"] == []


def test_a_partition_does_not_run_on_over_a_wall_a_little_off_its_line():
    """Past the partition found over 0.6 m (0.1 m thick) stands a 0.2 m thick piece 0.1 m off its
    line from y = 2.5 (a jog); the band shows points all along: running on either of them would lay
    one over the other, so both stay as found (the jog's two walls)."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    partition = _draft(90, 0, 0.6, -3.05, -2.95, True, True, 300)
    jog = _draft(90, 2.5, 4.0, -3.2, -3.0, True, True, 300)
    density = _band_points((2.96, 0.0, 3.04, 2.5), (3.01, 2.5, 3.19, 4.0))
    evidence = Evidence(np.array([[1.5, 2.0], [4.5, 2.0]]), np.zeros((0, 2)), None, None, density, PLAN_GRID)
    walls, diag = decide_walls(_room_walls() + [partition, jog], _free(), GRID, evidence=evidence)
    assert len(walls) == 6, _ends(walls)
    first = [w for w in walls if abs(w.start[0] - 3.0) < 0.03 and abs(w.end[0] - 3.0) < 0.03]
    assert len(first) == 1 and sorted([first[0].start[1], first[0].end[1]]) == pytest.approx([-0.1, 0.6], abs=0.02)
    assert diag["run_on_to_walls"] == []


def test_a_partition_ending_at_a_t_junction_does_not_run_on_through_that_wall():
    """A partition from the wall across the room at y = 2 to the north wall, and a 1.1 m cabinet on
    its line beyond the y = 2 wall (points in the band): its end at the junction stays there."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    across = _draft(0, 0, 6, 1.95, 2.05, True, True, 2000)
    partition = _draft(90, 2.0, 4.0, -3.05, -2.95, True, True, 800)
    density = _band_points((2.96, 0.9, 3.04, 4.0))
    evidence = Evidence(np.array([[1.5, 1.0], [1.5, 3.0], [4.5, 3.0]]), np.zeros((0, 2)), None, None, density,
                        PLAN_GRID)
    walls, diag = decide_walls(_room_walls() + [across, partition], _free(), GRID, evidence=evidence)
    middle = [w for w in walls if abs(w.start[0] - 3.0) < 0.03 and abs(w.end[0] - 3.0) < 0.03]
    assert len(middle) == 1 and sorted([middle[0].start[1], middle[0].end[1]]) == pytest.approx([2.0, 4.1], abs=0.02)


@pytest.mark.parametrize("lintel", [True, False])
def test_a_partition_split_at_a_doorway_is_one_wall_when_the_band_shows_its_lintel(lintel):
    """The room split at x = 3 by a partition found in two pieces, y 0-1.5 and 2.4-4, a 0.9 m doorway
    between: with the lintel's points in the wall band over the doorway it is one wall from wall to
    wall (the door is an opening in it); with the band empty there (an open passage) two stay."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    south = _draft(90, 0, 1.5, -3.05, -2.95, True, True, 600)
    north = _draft(90, 2.4, 4.0, -3.06, -2.96, True, True, 500)
    boxes = [(2.96, 0.0, 3.04, 4.0)] if lintel else [(2.96, 0.0, 3.04, 1.5), (2.96, 2.4, 3.04, 4.0)]
    evidence = Evidence(np.array([[1.5, 2.0], [4.5, 2.0]]), np.zeros((0, 2)), None, None, _band_points(*boxes),
                        PLAN_GRID)
    walls, diag = decide_walls(_room_walls() + [south, north], _free(), GRID, evidence=evidence)
    middle = [w for w in walls if abs(w.start[0] - 3.0) < 0.05 and abs(w.end[0] - 3.0) < 0.05]
    if lintel:
        assert len(walls) == 5 and len(middle) == 1, _ends(walls)
        assert sorted([middle[0].start[1], middle[0].end[1]]) == pytest.approx([-0.1, 4.1], abs=0.02)
        assert len(diag["bridged_doorways"]) == 1
    else:
        assert len(walls) == 6 and len(middle) == 2, _ends(walls)
        assert diag["bridged_doorways"] == []


def test_a_pair_of_faces_holding_a_thinner_wall_in_its_body_is_no_wall():
    """A 0.16 m partition at x = 3 seen on both faces, and a 0.56 m 'wall' paired from its west face
    and a cabinet front 0.4 m beyond its east face: a face lies inside that body, so it goes and the
    partition stays; a 0.56 m wall with nothing seen inside it stays."""
    partition = _draft(90, 0, 4, -3.08, -2.92, True, True, 900)
    spanning = _draft(90, 0.5, 3.5, -3.48, -2.92, True, True, 1200)
    walls, _ = decide_walls(_room_walls() + [partition, spanning], _free(), GRID)
    middle = [w for w in walls if abs(w.start[0] - 3.0) < 0.3 and abs(w.end[0] - 3.0) < 0.3]
    assert len(walls) == 5 and len(middle) == 1, _ends(walls)
    assert middle[0].thickness == pytest.approx(0.16) and middle[0].start[0] == pytest.approx(3.0, abs=0.01)
    walls, _ = decide_walls(_room_walls() + [_draft(90, 0, 4, -3.28, -2.72, True, True, 1200)], _free(), GRID)
    assert len(walls) == 5 and any(w.thickness == pytest.approx(0.56) for w in walls)


def _corner_both_walls_stop_short_of(top_rays=None):
    """The room's y = 4 and x = 6 walls found only up to 1.1 m before their corner (6.1, 4.1), a
    desk's face at 20 deg to the y = 4 wall beside it, and the strip between the desk's line and
    the corner barely covered (a thinly scanned far end): that strip's cell is outside the room
    cells, so the room's boundary there runs along the desk's line."""
    from cloud2ifc.engine.stages.walls.selection import Evidence
    walls = _room_walls()
    walls[1] = _draft(0, 0, 5.0, 4.0, 4.2, True, False)          # y = 4 up to x = 5.0
    walls[3] = _draft(90, 0, 3.0, -6.2, -6.0, True, False, 200)  # x = 6 up to y = 3.0
    desk = _draft(160, -2.49, -1.49, -4.92, -4.89, False, True, 300)   # (3.08, 4.1) to (4.02, 3.76)
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = GRID.centres(rows.ravel(), cols.ravel())
    beyond_desk_line = (-np.sin(np.radians(160)) * x + np.cos(np.radians(160)) * y) < -4.905
    free = _free() & ~beyond_desk_line.reshape(GRID.rows, GRID.cols)
    evidence = Evidence(np.array([[3.0, 2.0]]), np.zeros((0, 2)), None if top_rays is None else np.zeros_like(top_rays),
                        top_rays)
    return decide_walls(walls + [desk], free, GRID, evidence=evidence)


def test_two_walls_that_both_stop_short_of_their_corner_run_on_to_it():
    walls, diag = _corner_both_walls_stop_short_of()
    assert len(walls) == 4, _ends(walls)
    corner = [w for w in walls if any(np.hypot(*(p - (6.1, 4.1))) < 0.02 for p in (w.start, w.end))]
    assert len(corner) == 2, _ends(walls)
    assert len(diag["corners_closed"]) == 1


def test_a_corner_the_rays_passed_through_below_the_ceiling_stays_open():
    """An open passage at the corner: the stations saw through it just below the ceiling."""
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = GRID.centres(rows.ravel(), cols.ravel())
    top = (((x > 4.9) & (y > 2.9)) * 10).reshape(GRID.rows, GRID.cols)
    walls, diag = _corner_both_walls_stop_short_of(top)
    assert diag["corners_closed"] == []
    assert not any(np.hypot(*(p - (6.1, 4.1))) < 0.3 for w in walls for p in (w.start, w.end)), _ends(walls)

"""Wall candidates where the scanned free space ends (engine/stages/walls/freespace.py), on a
hand-made storey: a 6 m x 4 m room whose walls at y = 0, x = 0 and x = 6 were found, and whose
wall at y = 4 returned no face (seen only through a doorway at a grazing angle); its floor cover
stops on a slant 12 deg off that wall, touching it at x = 0 only."""
import numpy as np
import pytest

from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.freespace import (
    StationReach, free_space_walls, onto_walls_above_or_below, station_reach,
)
from cloud2ifc.engine.stages.walls.joining import WallDraft
from cloud2ifc.engine.stages.walls.pairing import WallPiece

GRID = Grid(-3.0, -3.0, 0.1, 100, 120)
FRAMES = [FamilyFrame(0.0, 0.0, 0.0, 1, 1), FamilyFrame(90.0, 0.0, 0.0, 1, 1)]
STATION = np.array([[3.0, 1.0, 1.5]])


def _slanted_room(slant_deg=12.0, beyond=False) -> np.ndarray:
    """The room's free space, its top edge falling from y = 4 at x = 0 at `slant_deg`; `beyond`:
    a second room seen behind the missing wall (y 4.3 to 7)."""
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = (c.reshape(rows.shape) for c in GRID.centres(rows.ravel(), cols.ravel()))
    free = (x > 0) & (x < 6) & (y > 0) & (y < 4.0 - np.tan(np.radians(slant_deg)) * x)
    if beyond:
        free |= (x > 0) & (x < 6) & (y > 4.3) & (y < 7.0)
    return free


def _draft(family: int, u0, u1, v_lo, v_hi, seen_lo, seen_hi) -> WallDraft:
    frame = FRAMES[family]
    piece = WallPiece(family, v_lo, v_hi, u0, u1, seen_lo, seen_hi, 1000)
    return WallDraft(frame.xy(u0, piece.axis_v), frame.xy(u1, piece.axis_v), piece.thickness, piece, frame)


def _three_walls():
    return [_draft(0, 0, 6, -0.2, 0.0, False, True),     # y = 0, seen from the room
            _draft(1, 0, 4, 0.0, 0.2, False, True),      # x = 0 (v = -x)
            _draft(1, 0, 2, -6.2, -6.0, True, False)]    # x = 6, found only up to y = 2: its cover stops too


def _all_round(range_m=20.0) -> StationReach:
    return StationReach(STATION[:, :2], np.array([range_m]), np.ones((1, 180), bool))


def _candidates(drafts, free, reach):
    return free_space_walls(drafts, free, GRID, FRAMES, [0, 1], reach, np.array([True]), thickness_m=0.3)


def test_a_wall_with_no_face_is_proposed_where_the_slanted_cover_ends_from_wall_to_wall():
    found, evidence = _candidates(_three_walls(), _slanted_room(), _all_round())
    assert len(found) == 1, evidence
    wall = found[0]
    # its inner face where the free space reaches farthest (y = 4), 0.3 m assumed beyond it
    assert wall.start[1] == pytest.approx(4.15, abs=0.03) and wall.end[1] == pytest.approx(4.15, abs=0.03)
    assert sorted([wall.start[0], wall.end[0]]) == pytest.approx([-0.1, 6.1], abs=0.03)   # axis to axis
    assert wall.piece.seen_lo and not wall.piece.seen_hi and "assumed" in wall.piece.side_evidence
    assert [e["kept"] for e in evidence].count("proposed") == 1


def test_no_wall_where_free_space_ends_at_the_stations_range():
    # the station saw 3.2 m far: the floor beyond y = 4 was out of its reach, not hidden by a wall
    found, evidence = _candidates(_three_walls(), _slanted_room(), _all_round(range_m=3.2))
    assert found == [] and any("edge of what they saw" in e["kept"] for e in evidence)


def test_no_wall_along_a_side_the_station_did_not_scan():
    points = np.array([[3.0 + 5 * np.cos(a), 1.0 + 5 * np.sin(a), 1.0] for a in np.radians(np.arange(180, 360, 0.5))])
    reach = station_reach(points, np.zeros(len(points), np.int64), STATION)
    assert reach.range_m[0] == pytest.approx(5.0, abs=0.01)
    found, evidence = _candidates(_three_walls(), _slanted_room(), reach)
    assert found == [] and any("edge of what they saw" in e["kept"] for e in evidence)
    # the same points all round: the side was scanned, the wall is proposed
    around = np.array([[3.0 + 5 * np.cos(a), 1.0 + 5 * np.sin(a), 1.0] for a in np.radians(np.arange(0, 360, 0.5))])
    found, _ = _candidates(_three_walls(), _slanted_room(), station_reach(around, np.zeros(len(around), np.int64),
                                                                            STATION))
    assert len(found) == 1


def test_no_wall_where_a_candidate_stands_free_space_goes_on_or_no_wall_meets_its_ends():
    top = _draft(0, 0, 6, 4.0, 4.3, True, False)
    assert _candidates(_three_walls() + [top], _slanted_room(), _all_round())[0] == []
    # a room seen beyond: the free space does not end at y = 4 (the next room's end is another line)
    beyond = _candidates(_three_walls(), _slanted_room(beyond=True), _all_round())[0]
    assert not any(abs(w.start[1] - 4.15) < 1.0 for w in beyond)
    # with only the wall at y = 0 the lines at y = 4, x = 0 and x = 6 have an end on no wall
    found, evidence = _candidates(_three_walls()[:1], _slanted_room(), _all_round())
    assert found == [] and sum("meets no wall" in e["kept"] for e in evidence) == 3


def test_a_wall_placed_on_the_free_space_moves_onto_the_measured_wall_of_the_storey_above():
    """The free space's edge is a poor line (furniture along the wall, rays and the mask's closing
    crossing its face): the same facade measured a storey up, 16 cm off, places it; a wall of the
    storey above 0.8 m away, or one with no face measured, does not."""
    found, _ = _candidates(_three_walls(), _slanted_room(), _all_round())
    placed = found[0]
    y_placed = float(placed.start[1])
    above = _draft(0, -0.1, 6.1, y_placed - 0.16 - 0.13, y_placed - 0.16 + 0.13, True, False)   # 0.26 m, measured inner face
    far = _draft(0, -0.1, 6.1, y_placed + 0.8 - 0.1, y_placed + 0.8 + 0.1, True, True)
    moves = onto_walls_above_or_below([_three_walls() + [placed], [above, far]], [[placed], []])
    assert list(moves) == [0] and moves[0][0]["shift_m"] == pytest.approx(-0.16, abs=0.005)   # into the room
    assert placed.start[1] == pytest.approx(y_placed - 0.16, abs=0.005)
    assert placed.end[1] == pytest.approx(y_placed - 0.16, abs=0.005)
    assert placed.thickness == pytest.approx(0.26) and placed.piece.thickness == pytest.approx(0.26)

    found, _ = _candidates(_three_walls(), _slanted_room(), _all_round())
    alone = found[0]
    unseen = _draft(0, -0.1, 6.1, y_placed - 0.3, y_placed, False, False)
    unseen.piece.support = 0
    assert onto_walls_above_or_below([[alone], [far, unseen]], [[alone], []]) == {}
    assert alone.start[1] == pytest.approx(y_placed)


def test_the_face_stands_where_the_room_ends_not_where_rays_past_the_corner_or_a_window_reach():
    """Rays graze the far wall's corner (its face found only up to y = 2): the free space runs
    0.25 m past the missing wall's line inside that wall's body; and through a window in the
    missing wall (x 2-3.2) rays light 0.3 m beyond it. The face stays where the room's floor ends
    (y = 4), its position marked assumed."""
    room = _slanted_room(slant_deg=0.0)
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = (c.reshape(rows.shape) for c in GRID.centres(rows.ravel(), cols.ravel()))
    corner = room | ((x > 6.0) & (x < 6.2) & (y > 3.0) & (y < 4.25))
    found, _ = _candidates(_three_walls(), corner, _all_round())
    assert len(found) == 1
    assert found[0].start[1] == pytest.approx(4.15, abs=0.03) and found[0].end[1] == pytest.approx(4.15, abs=0.03)
    assert found[0].assumed == ("position",)

    window = room | ((x > 2.0) & (x < 3.2) & (y < 4.3))
    found, evidence = free_space_walls(_three_walls(), window, GRID, FRAMES, [0, 1], _all_round(), np.array([True]),
                                       thickness_m=0.3, cover=room)
    assert len(found) == 1
    assert found[0].start[1] == pytest.approx(4.15, abs=0.03) and found[0].end[1] == pytest.approx(4.15, abs=0.03)
    assert [e.get("placed_by") for e in evidence if e["kept"] == "proposed"] == ["the floor and ceiling points"]
    from cloud2ifc.engine.stages.walls.joining import make_walls
    wall = make_walls(found, "S0", 0.0, 3.0)[0]
    assert wall.assumed == ["thickness", "position"]


def test_a_placed_wall_moves_onto_the_wall_of_the_storey_below_that_a_measured_one_placed():
    """A basement's facade measured; the ground floor's and the upper floor's walls there placed on
    their free space, 35 cm out and 45 cm in: both end on the basement's axis, no longer assumed."""
    measured = _draft(0, -0.1, 6.1, 4.0, 4.3, True, False)
    ground = _draft(0, -0.1, 6.1, 4.35, 4.65, True, False)
    upper = _draft(0, -0.1, 6.1, 3.55, 3.85, True, False)
    for d in (ground, upper):
        d.piece.support = 0
        d.assumed = ("position",)
    moves = onto_walls_above_or_below([[measured], [ground], [upper]], [[], [ground], [upper]])
    assert sorted(moves) == [1, 2]
    for d in (ground, upper):
        assert d.start[1] == pytest.approx(4.15, abs=0.005) and d.end[1] == pytest.approx(4.15, abs=0.005)
        assert d.assumed == ()


def test_no_wall_where_the_free_space_lies_under_open_sky():
    """A terrace at floor level beside the room (y 4 to 7, floor seen, rays crossed it through the
    door): its free space ends at y = 7, but no ceiling was seen over it, so no wall stands there;
    the same line with the ceiling seen over the room beside it is proposed."""
    rows, cols = np.mgrid[0:GRID.rows, 0:GRID.cols]
    x, y = (c.reshape(rows.shape) for c in GRID.centres(rows.ravel(), cols.ravel()))
    terrace = (x > 0) & (x < 6) & (y > 0) & (y < 7.0)
    walls = [_draft(0, 0, 6, -0.2, 0.0, False, True), _draft(1, 0, 7, 0.0, 0.2, False, True),
             _draft(1, 0, 7, -6.2, -6.0, True, False)]
    args = (walls, terrace, GRID, FRAMES, [0, 1], _all_round(), np.array([True]))
    found, evidence = free_space_walls(*args, thickness_m=0.3, ceiling=terrace & (y < 4.0))
    assert found == [] and any("open sky" in e["kept"] for e in evidence)
    found, _ = free_space_walls(*args, thickness_m=0.3, ceiling=terrace)
    assert len(found) == 1 and found[0].start[1] == pytest.approx(7.15, abs=0.03)

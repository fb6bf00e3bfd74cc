"""The wall rules a handheld (SLAM) scan needs and a tripod scan does not contradict: a face's
neighbourhood read beyond its own noise tails, its open side under the ceiling, one surface
doubled by the trajectory's drift taken as one face, smears across a line that are no face, and
a piece of a stray direction not carried along the building's edge."""
import numpy as np
import pytest

from cloud2ifc.engine.core.rasters import Grid
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.building import _room_side_by_ceiling
from cloud2ifc.engine.stages.walls.faces import (Face, _seen_side, drop_smeared_faces, face_spread_bins,
                                                 merge_doubled_faces)
from cloud2ifc.engine.stages.walls.merging import extend_along_outline
from cloud2ifc.engine.stages.walls.pairing import WallPiece, pair_faces
from shapely.geometry import Polygon

#: the tails of a plane's points: NOISE_TAIL_SIGMAS standard deviations of the scan's noise
TAILS = 3.5


def _wall_with_floor_on_one_side(noise_bins: float, rows: int = 80, cols: int = 30, face_row: int = 40):
    """(room, counts) histograms of a wall face at `face_row`: its foot and head (below and above
    the band: "room" points) spread across by `noise_bins`, the floor beside it on +v only."""
    offsets = np.arange(rows) - face_row
    ridge = 200.0 * np.exp(-0.5 * (offsets / noise_bins) ** 2)
    floor = np.where(offsets > 0, 2.0, 0.0)
    room = np.repeat((ridge + floor)[:, None], cols, axis=1)
    counts = np.zeros((rows, cols))
    counts[face_row] = 100
    return room, counts


def test_the_side_a_face_was_seen_from_is_read_beyond_its_own_noise():
    """A handheld's 2.5 cm of noise spreads a wall's foot and head across both sides of its face:
    probed from 3 cm out (a tripod's mm), the floor on one side no longer stands out (unknown
    side); probed beyond the noise tails the floor tells the side."""
    room, counts = _wall_with_floor_on_one_side(noise_bins=2.5)
    assert _seen_side(room, 40, 0, 30, (3, 25), counts) == 0
    face = Face(0, 0.4, 0.0, 3.0, 3000, row=40, reach_bins=TAILS * 2.5)
    assert _seen_side(room, 40, 0, 30, (face.clear_bins(3), 25), counts) == 1
    # a tripod scan's face: its tails stay within the 3 bins it always skipped
    room, counts = _wall_with_floor_on_one_side(noise_bins=0.3)
    assert Face(0, 0.4, 0.0, 3.0, 3000, row=40, reach_bins=TAILS * 0.3).clear_bins(3) == 3
    assert _seen_side(room, 40, 0, 30, (3, 25), counts) == 1


def test_a_face_seen_from_the_terrain_outside_the_entrance_opens_towards_the_ceiling():
    """The walk stands outside the entrance, so the terrain there is denser than the floor inside
    and the facade's inner face was "seen from outside": where the ceiling lies over one side only,
    that side is the room. A partition with ceiling on both sides keeps its side."""
    grid = Grid(-5.0, -5.0, 0.1, 100, 100)
    ceiling = np.zeros((grid.rows, grid.cols), bool)
    ceiling[:50, :] = True                      # the room lies at y < 0, the terrain at y > 0
    frame = FamilyFrame(0.0, -5.0, -5.0, 100, 1000)
    facade = Face(0, 0.0, -3.0, 3.0, 2000, side=1, reach_bins=TAILS * 2.0)
    assert _room_side_by_ceiling(facade, frame, ceiling, grid).side == -1
    ceiling[:, :] = True
    partition = Face(0, 0.0, -3.0, 3.0, 2000, side=1, reach_bins=TAILS * 2.0)
    assert _room_side_by_ceiling(partition, frame, ceiling, grid).side == 1


def test_a_surface_doubled_by_drift_is_one_face_not_a_thin_wall():
    """A face seen at two times of a walk lies twice, 6 cm apart (the drift between the visits):
    unmerged, the two copies of unknown side paired into a 6 cm wall; merged (closer than the two
    copies' noise tails, 2 x 3.5 x 1.4 cm) they are one face at their points' mean, which pairs
    with the wall's other face. A thin wall's faces (seen from opposite sides) stay apart, and on
    a tripod scan's noise nothing 4 cm apart merges."""
    frame = FamilyFrame(0.0, 0.0, 0.0, 100, 500)
    first, second = Face(0, 1.00, 0.0, 3.0, 1000, row=100), Face(0, 1.06, 0.2, 3.2, 500, row=106)
    other = Face(0, 1.26, 0.0, 3.2, 1200, side=1, row=126)
    pieces, _ = pair_faces([first, second])
    assert [round(q.thickness, 2) for q in pieces] == [0.06]
    merged = merge_doubled_faces([first, second, other], frame, 2 * TAILS * 0.014)
    assert len(merged) == 2
    face = next(f for f in merged if f is not other)
    assert face.v == pytest.approx(1.02, abs=1e-6) and (face.u0, face.u1) == (0.0, 3.2)
    pieces, _ = pair_faces(merged)
    assert [round(q.thickness, 2) for q in pieces] == [0.24]
    thin = [Face(0, 1.00, 0.0, 3.0, 1000, side=-1), Face(0, 1.07, 0.0, 3.0, 1000, side=1)]
    assert len(merge_doubled_faces(thin, frame, 2 * TAILS * 0.014)) == 2
    assert len(merge_doubled_faces([first, Face(0, 1.04, 0.0, 3.0, 900)], frame, 2 * TAILS * 0.003)) == 2


def test_a_smear_across_a_line_is_no_face_on_a_noisy_scan():
    """A wall of another direction crossing a line at 23 deg lies 40 cm along it, smeared across:
    its spread (the profile's half width) is far beyond the scan's noise and it is dropped; a face
    spread by the noise and drift stays."""
    smear = face_spread_bins(np.full((40, 10), 50.0), 20, 0, 10)   # as many points 12 cm either side
    assert smear > 8
    profile = np.exp(-0.5 * ((np.arange(40) - 20) / 2.0) ** 2)[:, None] * np.ones((1, 10))
    plane = face_spread_bins(profile, 20, 0, 10)
    assert plane == pytest.approx(2.0, abs=0.6)
    faces = [Face(0, 0.2, 0.0, 0.4, 300, spread_bins=smear), Face(0, 0.6, 0.0, 3.0, 3000, spread_bins=plane)]
    kept = drop_smeared_faces([[(np.array([20, 60]), faces)]], 0.01, 0.015)[0][0][1]
    assert kept == faces[1:]


def test_a_stray_directions_piece_is_not_carried_along_the_building_edge():
    """A 1 m piece at 15 deg to the façade straddling the floor's edge shows the façade pattern
    (room beyond one face, outside beyond the other) for as long as the edge takes to cross its
    band: carried along, it became a 3 m wall; of a stray family, it runs on only where the edge
    runs along it."""
    floor = Polygon([(0, 0), (8, 0), (8, 5), (0, 5)])
    frame = FamilyFrame(15.0, 0.0, 0.0, 1, 1)
    u, v = frame.uv(np.float32(4.0), np.float32(0.0))
    piece = WallPiece(0, float(v) - 0.15, float(v) + 0.15, float(u) - 0.5, float(u) + 0.5, True, False, 100)
    carried = extend_along_outline([piece], frame, floor)[0]
    assert carried.u1 - carried.u0 > 2.0
    kept = extend_along_outline([piece], frame, floor, max_angle_deg=10.0)[0]
    assert (kept.u0, kept.u1) == (piece.u0, piece.u1)
    # a façade piece of that stray family lying along the edge still runs on to the corners
    square = Polygon([frame.xy(0, 0), frame.xy(8, 0), frame.xy(8, 5), frame.xy(0, 5)])
    facade = WallPiece(0, -0.3, 0.0, 1.0, 3.0, True, True, 100)
    out = extend_along_outline([facade], frame, square, max_angle_deg=10.0)[0]
    assert out.u0 == pytest.approx(0.0, abs=0.21) and out.u1 == pytest.approx(8.0, abs=0.21)

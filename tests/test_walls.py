"""Walls on simulated buildings, scored with engine.evaluate (several seeds, never tuned to one).

Figures reached when this was written (issue-3 targets in brackets): simple seeds 0/1/2 (and 3):
F1 1.00 [0.98], axis offset median 0.01-0.02 cm [1 cm]; realistic seeds 0/1/2 (and 3, 4): F1 1.00
[0.95], the 60-75 deg wall found on every storey, axis offset median 0.02-0.03 cm [2 cm].
"""

import numpy as np
import pytest

from cloud2ifc.engine.evaluate import evaluate
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run
from cloud2ifc.engine.stages.walls import accumulate, directions, merging, pairing
from cloud2ifc.engine.stages.walls import faces as wall_faces


def _walls_of(request, kind, seed):
    cloud, truth = request.getfixturevalue("simulated")(kind, seed)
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
    nv, nu, n_slices = 200, 40, 8
    frame = accumulate.FamilyFrame(0.0, 0.0, 0.0, nu, nv)
    arr = accumulate.FamilyArrays(*(np.zeros((nv, nu), np.int32) for _ in range(2)), np.zeros((nv, nu)),
                          np.zeros((nv, nu), np.uint8), np.zeros((nv, nu), np.int32), n_slices)
    wall_row, cabinet_row = 150, 100           # room at low v: the cabinet stands in front of the wall
    arr.counts[wall_row, :] = 50
    arr.bits[wall_row, :] = 0b11100000          # only the top of the wall is seen above the cabinet
    arr.counts[cabinet_row, 5:25] = 80
    arr.bits[cabinet_row, 5:25] = 0b00011111    # the cabinet's front reaches slice 4
    arr.labelled[:] = arr.counts
    arr.room[:95, :] = 2                        # floor and ceiling seen in the room
    arr.room[101:148, :] = 1                    # ceiling above the cabinet
    faces = wall_faces.extract_faces(arr, frame, 0, np.array([cabinet_row]), min_face_length_m=0.3,
                             min_height_fraction=0.6)
    assert len(faces) == 1 and faces[0].side in (-1, 0)   # ceiling seen above the cabinet: 2:1 at best
    assert abs(faces[0].u0 - 0.5) < 0.11 and abs(faces[0].u1 - 2.5) < 0.11
    assert wall_faces.drop_furniture_faces(faces, arr, frame, np.array([cabinet_row, wall_row])) == []


def _tiny_arrays(nv=200, nu=40, n_slices=8):
    frame = accumulate.FamilyFrame(0.0, 0.0, 0.0, nu, nv)
    z = lambda dtype=np.int32: np.zeros((nv, nu), dtype)
    return frame, accumulate.FamilyArrays(z(), z(), z(np.float64), z(np.uint8), z(), n_slices, z())


def test_a_face_that_does_not_reach_the_ceiling_is_no_wall():
    """A shelf's front covers the whole band of a low storey but is never seen just below the
    ceiling; the wall is."""
    frame, arr = _tiny_arrays()
    shelf_row, wall_row = 100, 150
    for row, reach in ((shelf_row, False), (wall_row, True)):
        arr.counts[row, 5:35] = 40
        arr.bits[row, 5:35] = 0xFF
        if reach:
            arr.top[row, 5:35] = 3
    arr.room[:95, :] = 2
    faces = wall_faces.extract_faces(arr, frame, 0, np.array([shelf_row, wall_row]), min_top_fraction=0.5)
    assert [f.row for f in faces] == [wall_row]


def test_collinear_pieces_merge_across_a_lintel_but_not_across_open_space_or_a_crossing_wall():
    from cloud2ifc.engine.stages.walls.building import _crossing_test
    frame, arr = _tiny_arrays(nu=100)
    a = pairing.WallPiece(0, 1.00, 1.20, 0.5, 2.5, True, True, 100)
    b = pairing.WallPiece(0, 1.00, 1.20, 3.5, 5.5, True, True, 100)
    lintel = lambda x, y: merging.gap_shows_wall(arr, frame, x, y)
    arr.room[80:140, :] = 1                        # floor and ceiling seen all along the line
    assert len(merging.merge_collinear([a, b], gap_is_wall=lintel)) == 2      # open space in the gap
    arr.top[frame.row(1.0), 20:40] = 2                                    # the lintel above a door
    assert len(merging.merge_collinear([a, b], gap_is_wall=lintel)) == 1
    # a wall of the other direction passing through the gap splits them; one ending on the line does not
    through = pairing.WallPiece(0, -3.1, -2.9, -3.0, 3.0, True, True, 100).body(accumulate.FamilyFrame(90.0, 0, 0, 1, 1))
    ending = pairing.WallPiece(0, -3.1, -2.9, 1.1, 3.0, True, True, 100).body(accumulate.FamilyFrame(90.0, 0, 0, 1, 1))
    assert len(merging.merge_collinear([a, b], blocked=_crossing_test(frame, [through]), gap_is_wall=lintel)) == 2
    assert len(merging.merge_collinear([a, b], blocked=_crossing_test(frame, [ending]), gap_is_wall=lintel)) == 1


def _face(v, u0, u1, side, support=1000):
    return wall_faces.Face(0, v, u0, u1, support, side)


def test_a_thick_solid_pairs_unless_a_thinner_wall_shows_inside_it():
    """Two faces 0.645 m apart (masonry and its lining) that both look onto rooms, with nothing seen
    between them, are one wall; the same span beside a 0.55 m wall seen on the next stretch (a
    party wall with stud walls against both faces) stays two one-sided walls."""
    frame, arr = _tiny_arrays(nv=300, nu=120)
    lo, hi = _face(1.00, 0.0, 4.0, -1), _face(1.645, 0.0, 4.0, 1)
    pieces, leftovers = pairing.pair_faces([lo, hi], counts=arr.counts, frame=frame, room=arr.room)
    assert len(pieces) == 1 and pieces[0].thickness == pytest.approx(0.645) and not leftovers
    # thicker than a wall can be: no pair
    far = _face(2.2, 0.0, 4.0, 1)
    assert pairing.pair_faces([lo, far], counts=arr.counts, frame=frame, room=arr.room)[0] == []
    # unknown sides are not enough beyond the ordinary limit
    assert pairing.pair_faces([_face(1.0, 0.0, 4.0, 0), hi], counts=arr.counts, frame=frame, room=arr.room)[0] == []
    # stud walls (0.09 m here) against both faces of a 0.55 m wall seen bare on the next stretch
    studs = [_face(1.0, 0.0, 4.0, -1), _face(1.73, 0.0, 4.0, 1)]
    assert len(pairing.pair_faces(studs, counts=arr.counts, frame=frame, room=arr.room)[0]) == 1
    inner = [_face(1.09, 4.0, 10.0, -1), _face(1.64, 4.0, 10.0, 1)]
    pieces, leftovers = pairing.pair_faces(studs + inner, counts=arr.counts, frame=frame, room=arr.room)
    assert [round(p.thickness, 2) for p in pieces] == [0.55]
    assert len(leftovers) == 2
    # floor seen between the faces (two walls with a passage between): no pair
    arr.room[frame.row(1.2):frame.row(1.45), :] = 3
    arr.room[:frame.row(0.95), :] = 3
    arr.room[frame.row(1.7):, :] = 3
    assert pairing.pair_faces([lo, hi], counts=arr.counts, frame=frame, room=arr.room)[0] == []


def test_a_party_wall_runs_on_behind_linings_but_not_across_an_open_gap():
    """Two pieces of a 0.55 m wall 4.3 m apart (more than walls.merge_gap_m) merge when stud
    walls' faces were seen just beyond both its faces over the gap and nothing inside it; with the
    floor seen through the gap they stay apart."""
    frame, arr = _tiny_arrays(nv=300, nu=160)
    a = pairing.WallPiece(0, 1.00, 1.55, 0.0, 6.5, True, True, 1000)
    b = pairing.WallPiece(0, 1.00, 1.55, 10.8, 15.0, True, True, 1000)
    gap = slice(frame.col(6.5), frame.col(10.8))
    for v in (0.91, 1.64):                                   # the stud walls' faces
        arr.counts[frame.row(v), gap] = 40
    test = lambda x, y: merging.gap_shows_wall(arr, frame, x, y)
    assert test(a, b) == merging.ENCLOSED
    assert len(merging.merge_collinear([a, b], gap_is_wall=test)) == 1
    arr.room[frame.row(1.1):frame.row(1.45), gap] = 2        # floor seen where the wall would stand
    assert test(a, b) == ""
    assert len(merging.merge_collinear([a, b], gap_is_wall=test)) == 2


def test_a_gap_is_hidden_only_when_nothing_was_seen_there():
    """Nothing seen near the line (behind a tall cabinet) hides the gap; the floor seen right at
    the line (a void or a passage whose band is empty) shows it open."""
    frame, arr = _tiny_arrays(nu=100)
    a = pairing.WallPiece(0, 1.00, 1.20, 0.5, 2.5, True, True, 100)
    b = pairing.WallPiece(0, 1.00, 1.20, 5.0, 7.0, True, True, 100)
    assert merging.gap_shows_wall(arr, frame, a, b) == "hidden"
    arr.room[frame.row(0.9):frame.row(1.3), :] = 1
    assert merging.gap_shows_wall(arr, frame, a, b) == ""


def test_a_guessed_side_yields_to_a_seen_one_on_the_same_face_line():
    """A one-sided piece whose open side was guessed, on the face line of one seen from the room,
    is the same wall: they merge with the seen side, not into a sliver between the two guesses."""
    seen = pairing.WallPiece(0, -3.44, -3.14, 0.0, 2.2, False, True, 900, side_seen=True)
    guessed = pairing.WallPiece(0, -3.142, -3.022, -2.8, -2.2, True, False, 100, side_seen=False)
    merged = merging.merge_collinear([seen, guessed])
    assert len(merged) == 1
    m = merged[0]
    assert (m.v_lo, m.v_hi, m.seen_lo, m.seen_hi, m.u0, m.u1) == (-3.44, -3.14, False, True, -2.8, 2.2)


def test_a_far_sparse_wall_is_a_face_a_sparse_pane_beside_a_dense_floor_is_not():
    """A wall 8 m from the station holds a few points per column spread over 15 cm, each column
    covering a few of the band's slices; the floor beside it is as sparse. Its face is found (the
    coverage is pooled over neighbouring columns and the strip follows the spread). The same
    points beside a densely scanned floor are a glass pane or a railing: no face."""
    rng = np.random.default_rng(5)
    frame, arr = _tiny_arrays(nv=300, nu=80)
    row = 150
    cols = np.arange(10, 55)                                 # a 4.5 m wall
    for c in cols:
        for _ in range(6):                                   # 6 points per 10 cm column
            r = row + int(rng.integers(-6, 7))
            arr.counts[r, c] += 1
            arr.bits[r, c] |= np.uint8(1 << int(rng.integers(0, 8)))
    arr.labelled[:] = arr.counts
    arr.room[row + 5:row + 30, cols] = rng.integers(0, 2, (25, len(cols)))   # sparse floor at 8 m
    faces = wall_faces.extract_faces(arr, frame, 0, np.array([row]), min_top_fraction=0.0)
    assert len(faces) == 1 and faces[0].u1 - faces[0].u0 >= 3.5, faces
    assert abs(faces[0].v - row * frame.v_bin_m) < 0.03
    arr.room[row + 5:row + 30, :] = 40                       # the floor beside it is dense
    assert wall_faces.extract_faces(arr, frame, 0, np.array([row]), min_top_fraction=0.0) == []


def test_structure_tensor_on_occupied_tiles_equals_the_whole_image():
    """Filtering only the tiles that hold mask pixels gives the whole image's directions there."""
    rng = np.random.default_rng(3)
    mask = np.zeros((700, 500), bool)
    for _ in range(40):
        r, c = rng.integers(0, 700), rng.integers(0, 500)
        mask[r:r + rng.integers(3, 150), c:c + 4] = True
        mask[r:r + 4, c:c + rng.integers(3, 150)] = True
    mask[450:, :] = False
    whole_deg, whole_coh = directions._structure_tensor(mask, 2.0)
    deg, coh = directions.orientations(mask, 2.0, tile_px=64)
    assert np.abs(deg - whole_deg)[mask].max() < 1e-3
    assert np.abs(coh - whole_coh)[mask].max() < 1e-4


@pytest.fixture(scope="module")
def two_distant_copies(request):
    """simple0 alone and beside a copy of itself 150 m away (a site of two buildings)."""
    cloud, _ = request.getfixturevalue("simulated")("simple", 0)
    from cloud2ifc.engine.model import PointCloud
    params = Params()
    params.preprocess.outlier_removal = False
    alone = run(cloud, params, stop_after="walls")
    shift = np.array([150.0, 0.0, 0.0], np.float32)
    pair = run(PointCloud(np.concatenate([cloud.xyz, cloud.xyz + shift])), params, stop_after="walls")
    return alone, pair


def test_a_distant_second_building_doubles_the_walls_not_the_arrays(two_distant_copies):
    alone, pair = two_distant_copies
    assert len(pair.building.walls) == 2 * len(alone.building.walls)
    # every wall of the building alone is found again, within 1 cm, in both copies
    origin_shift = alone.origin - pair.origin
    ends = lambda w: np.array([w.start, w.end])
    found = [ends(w) for w in pair.building.walls]
    for w in alone.building.walls:
        for dx in (0.0, 150.0):
            e = ends(w) + origin_shift[:2] + [dx, 0.0]
            assert min(min(np.abs(f - e).max(), np.abs(f[::-1] - e).max()) for f in found) < 0.01, (w.id, dx)
    # the face histograms cover the two buildings, not the 170 m site between them
    for sid in (s.id for s in alone.building.storeys):
        assert pair.diagnostics["walls"][sid]["histogram_cells"] <= 2.5 * alone.diagnostics["walls"][sid]["histogram_cells"]


def test_coverage_counts_the_slices_seen_in_a_cell_or_its_neighbours():
    """A sparse wall: each cell holds points of a slice or two, its neighbours the others."""
    from cloud2ifc.engine.stages.plan import coverage
    bits = np.zeros((5, 7), np.uint8)
    bits[2, 2], bits[2, 3], bits[2, 4] = 0b000011, 0b001100, 0b110000
    assert coverage(bits, 6)[2, 3] == 6      # the union of the three cells' slices
    assert coverage(bits, 6)[2, 2] == 4 and coverage(bits, 6)[2, 1] == 0   # an empty cell is no wall


def test_a_sparse_scan_gets_a_coarser_plan_cell():
    """A wall sampled every 4 cm along and in a different slice per column is seen over the
    band's height only on cells of several 2 cm cells; counts add up when coarsened."""
    from cloud2ifc.engine.model import Storey
    from cloud2ifc.engine.stages.plan import BandAccumulator, full_height_share
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.core.zhist import ZHistogram
    xs = np.arange(0.0, 4.0, 0.04)
    z = 0.2 + (np.arange(len(xs)) % 6) * (2.4 / 6) + 0.1        # one slice per column, cycling
    pts = np.column_stack([xs, np.full(len(xs), 1.0), z]).astype(np.float32)
    hist = ZHistogram(0.01)
    hist.add(np.vstack([pts, [[0, 0, 0.0], [0, 0, 3.0]]]).astype(np.float32))
    storey = Storey(id="S0", name="S0", elevation=0.0, height=3.0, wall_band_bottom_m=0.2, wall_band_top_m=2.6)
    acc = BandAccumulator([storey], Grid(-0.5, -0.5, 0.02, 150, 300), hist, 6)
    acc.add(pts)
    assert full_height_share(acc) == 0.0
    coarse = acc.coarsened(4)
    assert coarse.grid.cell_m == pytest.approx(0.08) and coarse.density.sum() == acc.density.sum()
    assert full_height_share(coarse) > 0.9


def test_extend_along_outline_carries_a_facade_to_the_building_edge_only():
    """A façade piece 2 m long on the edge of a 8 x 5 m floor reaches the corners (a glazed stretch
    shows no wall in the band); an interior piece (floor on both sides) and the outside stay put."""
    from shapely.geometry import Polygon
    from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
    from cloud2ifc.engine.stages.walls.merging import extend_along_outline
    from cloud2ifc.engine.stages.walls.pairing import WallPiece
    frame = FamilyFrame(0.0, 0.0, 0.0, 1, 1)
    floor = Polygon([(0, 0), (8, 0), (8, 5), (0, 5)])
    facade = WallPiece(0, -0.3, 0.0, 1.0, 3.0, True, True, 100)     # outer face at y -0.3, room above
    interior = WallPiece(0, 2.0, 2.12, 1.0, 3.0, True, True, 100)
    out = extend_along_outline([facade, interior], frame, floor)
    assert out[0].u0 == pytest.approx(0.0, abs=0.21) and out[0].u1 == pytest.approx(8.0, abs=0.21)
    assert (out[1].u0, out[1].u1) == (1.0, 3.0)
    # a collinear piece beyond an end stops the extension: both move towards each other and meet
    # halfway (never overlapping), and each still reaches its corner
    other = WallPiece(0, -0.3, 0.0, 5.0, 6.0, True, True, 50)
    out = extend_along_outline([facade, other], frame, floor)
    assert out[0].u1 == pytest.approx(4.0, abs=0.01) and out[1].u0 == pytest.approx(4.0, abs=0.01)
    assert out[0].u0 == pytest.approx(0.0, abs=0.21) and out[1].u1 == pytest.approx(8.0, abs=0.21)


def test_a_door_beside_a_junction_does_not_cut_the_partition_short():
    """A partition whose door sits right beside the wall it meets leaves no face there: its end is
    carried over the doorway when the band shows the lintel, and not over an open passage."""
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.stages.walls.joining import WallDraft, reach_across_doorways

    grid = Grid(-1.0, -1.0, 0.02, 400, 400)

    def drafts():
        through = WallDraft(np.array([0.0, 0.0]), np.array([6.0, 0.0]), 0.3, None, None)
        partition = WallDraft(np.array([3.0, 1.25]), np.array([3.0, 5.0]), 0.12, None, None)  # stops 1.1 m short
        return through, partition

    lintel = np.zeros((grid.rows, grid.cols), dtype=np.int64)
    ys = np.arange(0.16, 1.25, 0.02)
    flat, inside = grid.cell_index(np.full(len(ys), 3.0), ys)
    lintel.ravel()[flat[inside]] = 5
    through, partition = drafts()
    reach_across_doorways([through, partition], lintel, grid, reach_m=1.6)
    assert partition.start[1] == pytest.approx(0.15, abs=0.01)   # on the through wall's face
    assert partition.end[1] == pytest.approx(5.0)

    through, partition = drafts()
    reach_across_doorways([through, partition], np.zeros_like(lintel), grid, reach_m=1.6)
    assert partition.start[1] == pytest.approx(1.25)              # an open passage stays open

    through, partition = drafts()
    reach_across_doorways([through, partition], lintel, grid, reach_m=0.8)
    assert partition.start[1] == pytest.approx(1.25)              # beyond the reach


def test_a_wing_wall_whose_band_runs_on_in_line_with_a_main_wall_stops_at_the_wings_plan():
    """A split level's side wall is in line with a partition of the storey above: its band runs on
    1.2 m into the main building. The wall keeps its 6 m on the wing's plan (it was kept whole,
    then went as a wall crossing the facade); a wall wholly on the plan is unchanged, and one mostly
    off it keeps its longest stretch on it."""
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
    from cloud2ifc.engine.stages.walls.building import _standing_on
    from cloud2ifc.engine.stages.walls.joining import to_drafts
    grid = Grid(-2.0, -2.0, 0.05, 200, 300)
    wing = np.zeros((grid.rows, grid.cols), bool)
    wing[:, int(2.0 / 0.05):int(8.0 / 0.05)] = True   # the wing's plan: x 0 to 6 m
    frame = FamilyFrame(0.0, 0.0, 0.0, 1, 1)

    def draft(u0, u1):
        return to_drafts([pairing.WallPiece(0, 1.9, 2.1, u0, u1, True, True, 700)], frame)[0]

    running_on, inside, mostly_off = _standing_on([draft(0.0, 7.2), draft(1.0, 5.0), draft(4.0, 10.0)], wing, grid)
    assert running_on.start[0] == pytest.approx(0.0, abs=0.06) and running_on.end[0] == pytest.approx(6.0, abs=0.06)
    assert running_on.piece.u1 == pytest.approx(6.0, abs=0.06) and running_on.piece.support < 700
    assert (inside.start[0], inside.end[0]) == (1.0, 5.0)
    assert mostly_off.start[0] == pytest.approx(4.0, abs=0.06) and mostly_off.end[0] == pytest.approx(6.0, abs=0.06)

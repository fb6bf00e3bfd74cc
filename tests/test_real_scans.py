"""Two real single-station laser scans of one office room (PCD binary_compressed, frame not levelled).

The room, measured by hand on the wall band of the levelled scans: about 10.7 m x 4.55 m between
its wall faces, floor to ceiling about 2.93 m (a plane fitted to the ceiling points sits 2.95 m above
the floor's above the station; both surfaces sag away from the scanner, the ceiling by about 13 cm
at 5.5 m, so the mean height is a little lower). A doorway shows the next room; windows and the
doorway let the scanner see ceilings and floors beyond the room.
"""

import numpy as np
import pytest

from cloud2ifc.engine.pipeline import run

from shared_data import REAL_SCANS as DATA
SCANS = ["room_scan1.pcd", "room_scan2.pcd"]

pytestmark = pytest.mark.skipif(not all((DATA / s).exists() for s in SCANS), reason="real scans not available")


@pytest.fixture(scope="module", params=SCANS)
def real_run(request):
    return request.param, run(str(DATA / request.param))


def _plane_fit(xyz: np.ndarray, iterations: int = 6, inlier_m: float = 0.02):
    """Least-squares plane z = a + b x + c y, refitted on the points within `inlier_m` of it."""
    keep = np.ones(len(xyz), bool)
    for _ in range(iterations):
        design = np.column_stack([np.ones(len(xyz)), xyz[:, 0], xyz[:, 1]])
        coef = np.linalg.lstsq(design[keep], xyz[keep, 2], rcond=None)[0]
        keep = np.abs(xyz[:, 2] - design @ coef) <= inlier_m
    return coef, keep


def test_one_storey_with_floor_and_ceiling_about_three_metres_apart(real_run):
    name, state = real_run
    b = state.building
    assert len(b.storeys) == 1, b.warnings
    storey = b.storeys[0]
    assert "height" not in storey.assumed, "the ceiling must be found, not the wall tops"
    assert sorted(s.kind for s in b.slabs) == ["floor", "roof"]
    assert storey.height == pytest.approx(3.0, abs=0.15)


def test_levelled_floor_and_height_agree_with_direct_plane_fits(real_run):
    name, state = real_run
    storey = state.building.storeys[0]
    xyz = state.cloud.xyz.astype(np.float64)
    near = np.hypot(xyz[:, 0], xyz[:, 1]) < 6.0   # the room around the station
    floor = xyz[near & (np.abs(xyz[:, 2] - storey.elevation) < 0.1)]
    ceiling = xyz[near & (np.abs(xyz[:, 2] - (storey.elevation + storey.height)) < 0.15)]
    floor_coef, floor_in = _plane_fit(floor)
    ceiling_coef, _ = _plane_fit(ceiling)
    tilt_left = np.degrees(np.arctan(np.hypot(*floor_coef[1:])))
    assert tilt_left < 0.15, f"{name}: floor still tilted by {tilt_left:.3f} deg after levelling"
    x, y = floor[floor_in, 0].mean(), floor[floor_in, 1].mean()
    fitted_height = (ceiling_coef - floor_coef) @ [1.0, x, y]
    assert storey.elevation == pytest.approx(floor_coef @ [1.0, x, y], abs=0.02)
    assert storey.height == pytest.approx(fitted_height, abs=0.05)


def test_pipeline_runs_end_to_end_and_finds_walls(real_run):
    name, state = real_run
    assert state.completed[-1] == "spaces"
    if name == "room_scan2.pcd" and not state.building.walls:
        pytest.xfail("walls: measured 0 walls on room_scan2: the 2 cm plan raster holds 3505 occupied cells and "
                     "its wall mask 190 (real density is far below the simulator's)")
    assert len(state.building.walls) >= 2, f"{name}: {len(state.building.walls)} walls"


def _room_walls(walls, min_length_m=2.0):
    """Spacings of the parallel pairs among walls longer than `min_length_m`."""
    long = [w for w in walls if w.length >= min_length_m]
    spacings = []
    for i, a in enumerate(long):
        for b in long[i + 1:]:
            if abs(a.direction @ b.direction) > np.cos(np.radians(5)):
                spacings.append(abs(a.normal @ (np.subtract(b.start, a.start))))
    return long, spacings


def test_the_four_walls_of_the_room(real_run):
    """Both end walls, the far one 8 m from the station (a sparse, noisy face: faces are judged
    against the density the scan shows around them), and both long walls."""
    name, state = real_run
    long, spacings = _room_walls(state.building.walls)
    assert len(long) >= 4, f"{name}: {len(long)} walls of 2 m or more"
    # axes lie half a wall thickness behind the faces: 4.55 m and 10.7 m plus one thickness
    assert any(4.5 <= s <= 5.2 for s in spacings), spacings
    assert any(10.5 <= s <= 11.4 for s in spacings), spacings


@pytest.fixture(scope="module")
def selected_run(real_run):
    """The scan re-run from the walls stage with the storey-wide selection (walls.select_by_rooms)."""
    from cloud2ifc.engine.params import Params
    name, state = real_run
    params = Params()
    params.walls.select_by_rooms = True
    return name, run(state=state, params=params, start_stage="walls")


def test_one_closed_room_of_four_walls_and_nothing_outside_it(selected_run):
    """With walls.select_by_rooms the room is closed by its four walls (the far end, thinly scanned,
    too), one IfcSpace fills it (about 10.7 m x 4.55 m between the faces), no wall stands outside it
    (the next room seen through the doorway, furniture and a recess are no walls)."""
    from shapely.geometry import LineString, Polygon
    name, state = selected_run
    b = state.building
    assert len(b.walls) == 4, [(w.id, w.start, w.end) for w in b.walls]
    assert len(b.spaces) == 1, f"{name}: {len(b.spaces)} spaces"
    room = Polygon(b.spaces[0].outline)
    assert 44.0 <= room.area <= 50.0, room.area
    for w in b.walls:
        assert room.buffer(w.thickness + 0.1).contains(LineString([w.start, w.end])), w.id


#: The room's door, measured by hand in each levelled scan (x, y of its centre in the scan's own frame,
#: m): a closed leaf set 25 cm back in the end wall, its frame (the jambs, the head at about 2.3 m)
#: seen inside the wall's thickness; a desk hides it below 0.75 m, and the room face around it is
#: little seen (in scan2 on 24.8 % of the wall: too little for empty-face evidence), so it is found
#: from its frame: its jambs run down to the desk, where a window's would end at a sill. The north long wall also has a 2.1 m wide passage under a lintel (the next room's
#: floor seen through it), which is not asserted: furniture hides its edges in both scans.
DOOR_CENTRE = {"room_scan1.pcd": (-2.62, -0.17), "room_scan2.pcd": (-3.73, 2.90)}


def test_the_doorway(real_run):
    name, state = real_run
    b = state.building
    walls = {w.id: w for w in b.walls}
    found = []
    for o in b.openings:
        if o.kind != "door":
            continue
        w = walls[o.wall_id]
        centre = np.asarray(w.start) + np.asarray(w.direction) * o.u_center_m
        found.append((float(np.hypot(*(centre - DOOR_CENTRE[name]))), round(o.width_m, 2), round(o.height_m, 2)))
    # scan2 sees the leaf obliquely: its near jamb hides part of it (0.48 m against scan1's 0.64 m)
    assert any(d <= 0.3 and 0.4 <= wid <= 1.2 and 1.9 <= h <= 2.6 for d, wid, h in found), found
    # the desk shadow beside it (empty up to 2.2 m, 0.75 m off) is no door
    assert all(d <= 0.3 or d > 3.0 for d, _, _ in found), found


def _tilted(cloud, axis: str, degrees: float = 0.1):
    """`cloud` turned by `degrees` about the x or y axis (its stations with it)."""
    from cloud2ifc.engine.model import PointCloud
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    turn = np.array([[1, 0, 0], [0, c, -s], [0, s, c]] if axis == "x" else [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return PointCloud((cloud.xyz.astype(np.float64) @ turn.T).astype(np.float32), cloud.origin, cloud.rgb,
                      cloud.intensity, cloud.scan_index, cloud.source,
                      stations=None if cloud.stations is None else cloud.stations @ turn.T)


def _room_of_four_walls_and_the_door(b, name):
    """The room as a user sees it: 4 walls, one space of about 10.7 m x 4.55 m, the door."""
    from shapely.geometry import Polygon
    assert (len(b.walls), len(b.spaces), [o.kind for o in b.openings]) == (4, 1, ["door"]), (name, b.warnings)
    assert 44.0 <= Polygon(b.spaces[0].outline).area <= 50.0, (name, b.spaces[0].area_m2)


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("name", SCANS)
def test_a_scan_tilted_a_tenth_of_a_degree_keeps_its_four_walls_and_its_room(name, axis):
    """A real scan's walls must not hang on a tenth of a degree of levelling: each scan turned by
    0.1 deg about x or y (the levelling then takes out 0.98-1.04 deg instead of 1.06 for room_scan1,
    1.64-1.70 instead of 1.73 for room_scan2) keeps its 4 walls, its door and its room. On
    room_scan2 turned about y the far end wall and the long wall both stop 0.9-1.0 m short of their
    corner (a junk line cuts the corner off the room cells): the room closes across it
    (spaces.closed_axis_lines)."""
    from cloud2ifc.engine.io import read_cloud
    _room_of_four_walls_and_the_door(run(_tilted(read_cloud(str(DATA / name)), axis)).building, name)


def test_room_scan2_with_its_duplicates_kept_keeps_its_four_walls_and_its_room():
    """room_scan2 stores most points twice; kept (preprocess.drop_duplicates off) they weigh twice
    in every count, and its far corner stays open by 0.7-0.8 m on both walls: the room still closes."""
    from cloud2ifc.engine.params import Params
    params = Params()
    params.preprocess.drop_duplicates = False
    _room_of_four_walls_and_the_door(run(str(DATA / "room_scan2.pcd"), params).building, "room_scan2.pcd")

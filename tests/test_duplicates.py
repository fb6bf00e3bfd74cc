"""The same scan given twice, or a second copy a millimetre off (overlapping stations that are no
exact duplicates), must give the model of the scan itself (issue 15): same storeys, walls and
openings within about a centimetre."""

import numpy as np
import pytest

from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.pipeline import run

from shared_data import REAL_SCANS


def _model(state) -> tuple[list, list, list]:
    """(storeys (elevation, height), walls (start x, y, end x, y, thickness), openings
    (kind, u_start, width, height, sill)), each sorted, in metres."""
    b = state.building
    walls = [(*w.start, *w.end, w.thickness) for w in b.walls]
    openings = [(o.kind, o.u_start_m, o.width_m, o.height_m, o.sill_m) for o in b.openings]
    return (sorted((s.elevation, s.height) for s in b.storeys), sorted(walls), sorted(openings))


def _largest_difference(a, b) -> dict:
    """Per kind of element: the largest difference (m) between an element of model a and the
    nearest one of model b (of the same kind for openings), or a note when the counts differ."""
    out = {}
    for name, x, y in zip(("storeys", "walls", "openings"), a, b):
        if len(x) != len(y):
            out[name] = f"{len(x)} vs {len(y)}"
            continue
        skip = int(name == "openings")   # the kind
        # a wall may run either way
        y = y + [(*q[2:4], *q[:2], q[4]) for q in y] if name == "walls" else y
        out[name] = float(max((min((np.abs(np.subtract(p[skip:], q[skip:])).max() for q in y if q[:skip] == p[:skip]),
                                   default=np.inf) for p in x), default=0.0))
    return out


def _within(diff: dict, tolerance_m: dict) -> bool:
    """Whether every kind named in tolerance_m has as many elements and differs by at most that."""
    return all(isinstance(diff[k], float) and diff[k] <= t for k, t in tolerance_m.items())


@pytest.mark.slow
def test_a_simulated_building_given_twice_or_with_a_copy_a_millimetre_off_gives_the_same_model():
    """A dense scan (1.5 M points, one storey): exact duplicates are dropped or weigh twice alike;
    a copy shifted by 1 mm doubles every count. Measured: storeys and walls within 2 mm, openings
    within 1.3 cm (a door's edge refined from twice the points)."""
    from cloud2ifc.engine.sim.scanner import simple_building
    cloud, _ = simple_building(3, storeys=1)
    shifted = PointCloud(cloud.xyz + np.float32(0.001), cloud.origin, cloud.rgb, cloud.intensity, cloud.scan_index,
                         cloud.source, stations=cloud.stations)
    alone = _model(run(cloud))
    assert len(alone[1]) >= 6 and len(alone[2]) >= 10
    for given in (PointCloud.concatenate([cloud, cloud]), PointCloud.concatenate([cloud, shifted])):
        diff = _largest_difference(alone, _model(run(given)))
        assert _within(diff, {"storeys": 0.01, "walls": 0.01, "openings": 0.02}), diff


@pytest.mark.skipif(not (REAL_SCANS / "room_scan1.pcd").exists(), reason="real scans not available")
def test_room_scan1_with_and_without_its_duplicates_gives_the_same_walls_and_openings():
    """room_scan1 stores every point twice: without them (the default; 56,159 points, 3.6 cm
    between points against 2.5 cm as stored) the point-count thresholds follow the spacing, and
    the levelling, the 4 walls, the door and the room come out as with them (measured: the same
    to the millimetre)."""
    source = str(REAL_SCANS / "room_scan1.pcd")
    kept = Params()
    kept.preprocess.drop_duplicates = False
    with_them, without = run(source, kept), run(source)
    assert without.diagnostics["preprocess"]["removed_as_duplicates"] == 56_427
    for state in (with_them, without):
        b = state.building
        assert (len(b.walls), len(b.spaces), [o.kind for o in b.openings]) == (4, 1, ["door"]), b.warnings
    diff = _largest_difference(_model(with_them), _model(without))
    assert _within(diff, {"walls": 0.02, "openings": 0.02}), diff
    assert without.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(
        with_them.diagnostics["preprocess"]["tilt_deg"], abs=0.01)


@pytest.mark.skipif(not (REAL_SCANS / "room_scan2.pcd").exists(), reason="real scans not available")
@pytest.mark.xfail(strict=True, reason="open (issue 15): room_scan2 without its duplicates (4.0 cm between points) "
                   "and with 80 % of those left (4.5 cm) keeps its 4 walls and its room, but refines its end walls' "
                   "direction 1 deg off (49.1 -> 48.1 deg, 90.7 deg from the long walls: walls.directions.refine_angle "
                   "on sparse 4 cm plan cells), and the door's jamb, seen obliquely, then ends at 0.86 m above the "
                   "desk before it (0.72 m): a window")
def test_room_scan2_thinned_further_keeps_its_room_of_four_walls_and_the_door():
    from cloud2ifc.engine.io import read_cloud
    from cloud2ifc.engine.stages.preprocess import exact_duplicates
    cloud = read_cloud(str(REAL_SCANS / "room_scan2.pcd"))
    keep = np.random.default_rng(1).random(len(cloud)) < 0.8
    keep[exact_duplicates(cloud.xyz)] = False
    sparse = cloud.subset(keep)
    b = run(sparse).building
    assert (len(b.walls), len(b.spaces), [o.kind for o in b.openings]) == (4, 1, ["door"]), b.warnings

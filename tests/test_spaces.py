"""Rooms from wall axes: every simulated room found, clear floor area within 3 %."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from cloud2ifc.engine.evaluate import plan_iou
from cloud2ifc.engine.model import Storey, Wall
from cloud2ifc.engine.stages.spaces import detect_spaces, room_polygons
from cloud2ifc.engine.sim.scanner import make_building, BuildingSpec


def test_two_rooms_with_walls_of_different_thickness_and_a_t_junction_gap():
    walls = [Wall(id="a", storey_id="S", start=[0, 0], end=[8, 0], thickness=0.3),
             Wall(id="b", storey_id="S", start=[8, 0], end=[8, 5], thickness=0.3),
             Wall(id="c", storey_id="S", start=[8, 5], end=[0, 5], thickness=0.3),
             Wall(id="d", storey_id="S", start=[0, 5], end=[0, 0], thickness=0.3),
             # interior wall stopping 5 cm short of the façade axes: still closes
             Wall(id="e", storey_id="S", start=[3, 0.05], end=[3, 4.95], thickness=0.1)]
    spaces, diag = detect_spaces(walls, [Storey(id="S", elevation=0, height=2.8)])
    assert len(spaces) == 2 and diag["S"]["rooms"] == 2
    areas = sorted(s.area_m2 for s in spaces)
    assert areas[0] == pytest.approx((3 - 0.15 - 0.05) * 4.7, rel=1e-3)
    assert areas[1] == pytest.approx((8 - 0.15 - 3 - 0.05) * 4.7, rel=1e-3)
    assert all(s.height_m == 2.8 and s.name.startswith("Room 0.") for s in spaces)
    assert Polygon(spaces[0].outline).exterior.is_ccw


def test_a_room_whose_wall_stops_a_doorway_short_of_the_corner_closes_across_the_gap():
    # the wall piece over a door beside the corner was not found: the room still gives its space,
    # bounded by the walls and closed across the 0.9 m gap, with the clear area of the whole room
    walls = [Wall(id="a", storey_id="S", start=[0, 0], end=[6, 0], thickness=0.2),
             Wall(id="b", storey_id="S", start=[6, 0], end=[6, 4], thickness=0.2),
             Wall(id="c", storey_id="S", start=[6, 4], end=[0.9, 4], thickness=0.2),
             Wall(id="d", storey_id="S", start=[0, 4], end=[0, 0], thickness=0.2)]
    spaces, _ = detect_spaces(walls, [Storey(id="S", elevation=0, height=2.8)])
    assert len(spaces) == 1
    assert spaces[0].area_m2 == pytest.approx(5.8 * 3.8, rel=0.02)
    # a gap wider than max_gap_m (no doorway) leaves the room open
    assert detect_spaces(walls, [Storey(id="S", elevation=0, height=2.8)], max_gap_m=0.3)[0] == []


def test_a_room_whose_two_walls_both_stop_short_of_their_corner_closes_at_the_corner():
    # the far corner thinly scanned: the east wall ends 0.8 m and the north wall 0.9 m before it;
    # each alone meets no other wall within the gap, their run-ons meet at the corner
    walls = [Wall(id="a", storey_id="S", start=[0, 0], end=[6, 0], thickness=0.2),
             Wall(id="b", storey_id="S", start=[6, 0], end=[6, 3.2], thickness=0.2),
             Wall(id="c", storey_id="S", start=[5.1, 4], end=[0, 4], thickness=0.2),
             Wall(id="d", storey_id="S", start=[0, 4], end=[0, 0], thickness=0.2)]
    spaces, _ = detect_spaces(walls, [Storey(id="S", elevation=0, height=2.8)])
    assert len(spaces) == 1
    assert spaces[0].area_m2 == pytest.approx(5.8 * 3.8, rel=0.02)
    # both 1.9 m short, farther than a doorway past the plain extension: the corner stays open
    apart = [walls[0], Wall(id="b", storey_id="S", start=[6, 0], end=[6, 2.1], thickness=0.2),
             Wall(id="c", storey_id="S", start=[4.1, 4], end=[0, 4], thickness=0.2), walls[3]]
    assert detect_spaces(apart, [Storey(id="S", elevation=0, height=2.8)])[0] == []


def test_no_rooms_without_enclosure():
    walls = [Wall(id="a", storey_id="S", start=[0, 0], end=[8, 0]),
             Wall(id="b", storey_id="S", start=[8, 0], end=[8, 5])]
    assert room_polygons(walls) == []


@pytest.mark.parametrize("seed,footprint,oblique", [(0, "rect", False), (1, "L", True), (2, "L", False),
                                                    (3, "rect", True)])
def test_every_simulated_room_is_found_with_its_area(seed, footprint, oblique):
    truth = make_building(BuildingSpec(seed=seed, storeys=2, footprint=footprint, non_orthogonal_wall=oblique,
                                       rotation_deg=20.0 * seed))
    spaces, _ = detect_spaces(truth.walls, truth.storeys)
    for storey in truth.storeys:
        mine = [s for s in spaces if s.storey_id == storey.id]
        theirs = truth.spaces_of(storey.id)
        assert len(mine) == len(theirs)
        for t in theirs:
            tp = Polygon(t.outline)
            best = max(mine, key=lambda s: plan_iou(Polygon(s.outline), tp))
            assert abs(best.area_m2 - t.area_m2) / t.area_m2 < 0.03
            assert best.height_m == pytest.approx(storey.height)


def test_demo_scan_end_to_end_finds_every_room_and_opening():
    """The bundled demo scan (rotated, survey offset, doors beside junctions) through the whole
    pipeline: every room closed and found with its area, every opening found."""
    from cloud2ifc.engine import RESOURCES
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.model import Building
    from cloud2ifc.engine.pipeline import run
    truth = Building.from_json((RESOURCES / "demo" / "demo_truth.json").read_text())
    report = evaluate(run(str(RESOURCES / "demo" / "demo_scan.laz")).building, truth)
    assert report.walls.f1 == 1.0
    assert report.spaces.recall == 1.0 and report.spaces.area_error_median_pct < 3.0
    assert report.openings.f1 >= 0.97 and report.openings.kind_accuracy == 1.0


def test_the_spaces_stage_reports_the_floor_it_could_not_cover():
    # a 6 m x 4 m slab, walls on three sides only: no space, and the stage says how much floor is left
    from cloud2ifc.engine.core.progress import StageContext
    from cloud2ifc.engine.model import Slab
    from cloud2ifc.engine.params import Params
    from cloud2ifc.engine.stages.spaces import run
    storey = Storey(id="S0", name="Level 0", elevation=0.0, height=2.8)
    walls = [Wall(id=f"W{k}", storey_id="S0", start=list(a), end=list(b), thickness=0.2)
             for k, (a, b) in enumerate([((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4))])]
    slab = Slab(id="SL0", kind="floor", storey_id="S0", outline=[[-0.1, -0.1], [6.1, -0.1], [6.1, 4.1], [-0.1, 4.1]])
    result = run(walls, [storey], [slab], [], Params(), StageContext(lambda f, s: None, lambda: False))
    assert result.products["spaces"] == []
    assert len(result.warnings) == 1 and "of the floor of Level 0 lie in no space" in result.warnings[0]
    assert result.diagnostics["S0"]["uncovered_floor_m2"] == pytest.approx(6.0 * 3.9, rel=0.05)


def test_a_single_room_scanned_from_its_middle_with_thin_far_ends_is_one_closed_space():
    # a 12 m x 4.5 m room scanned from one station near its middle, returns thinning with range
    # (half of them lost at 4 m: the far ends get about a fifth of the points): its 4 walls and
    # one space over its clear floor, nothing outside it
    import shapely
    from shapely.geometry import Polygon

    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.params import Params
    from cloud2ifc.engine.pipeline import run
    from cloud2ifc.engine.sim.scanner import ScanSpec, scan_building

    truth = make_building(BuildingSpec(seed=3, storeys=1, length_range_m=(12.0, 12.0), depth_range_m=(4.5, 4.5)))
    facade = [w for w in truth.walls if w.is_external]
    truth.walls = facade
    truth.openings = [o for o in truth.openings if o.wall_id in {w.id for w in facade}]
    room = Polygon([w.start for w in facade]).buffer(-facade[0].thickness / 2, join_style="mitre")
    truth.spaces = truth.spaces[:1]
    truth.spaces[0].outline = [list(p) for p in room.exterior.coords[:-1]]
    truth.spaces[0].area_m2 = room.area
    cloud = scan_building(truth, ScanSpec(seed=1, outside_stations=False, angular_step_deg=0.25,
                                          range_half_return_m=4.0))
    building = run(cloud, Params()).building
    walls = evaluate(building, truth).walls
    assert (walls.count_detected, walls.precision, walls.recall) == (4, 1.0, 1.0)
    assert len(building.spaces) == 1
    space = Polygon(building.spaces[0].outline)
    shift = np.subtract(building.origin, truth.origin)[:2]
    assert shapely.affinity.translate(space, *shift).intersection(room).area >= 0.95 * room.area

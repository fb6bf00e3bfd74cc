"""Model checks (engine/checks.py) on small hand-made models: each check finds its fault, with the
elements' ids, and a clean closed room has no finding."""
import pytest

from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.model import Building, Opening, Slab, Space, Storey, Wall
from cloud2ifc.engine.stages.spaces import detect_spaces


def _room(extra_walls=(), openings=(), slab_outline=None, spaces=True) -> Building:
    """A 6 m x 4 m room of 0.2 m walls (axes on the rectangle), its floor slab out to the outer faces."""
    storey = Storey(id="S0", name="Level 0", elevation=0.0, height=2.8)
    corners = [(0, 0), (6, 0), (6, 4), (0, 4)]
    walls = [Wall(id=f"W{k}", storey_id="S0", start=list(corners[k]), end=list(corners[(k + 1) % 4]), thickness=0.2)
             for k in range(4)] + list(extra_walls)
    slab = Slab(id="SL0", kind="floor", storey_id="S0", top_z=0.0,
                outline=slab_outline or [[-0.1, -0.1], [6.1, -0.1], [6.1, 4.1], [-0.1, 4.1]])
    b = Building(storeys=[storey], slabs=[slab], walls=walls, openings=list(openings))
    if spaces:
        b.spaces = detect_spaces(b.walls, b.storeys)[0]
    return b


def _found(b: Building, check: str) -> list[list[str]]:
    return [sorted(f.element_ids) for f in check_model(b).findings if f.check == check]


def test_a_clean_closed_room_has_no_finding():
    report = check_model(_room())
    assert report.findings == []
    assert report.walls_checked == 4
    assert set(report.to_dict()["counts"]) == {"short_walls", "close_parallel_walls", "overlapping_walls",
                                                "walls_outside_slab", "overlapping_openings", "uncovered_floor"}


def test_a_stub_is_a_short_wall():
    stub = Wall(id="X", storey_id="S0", start=[2.0, 0.0], end=[2.0, 0.45], thickness=0.1)
    assert _found(_room([stub]), "short_walls") == [["X"]]


def test_a_copy_beside_a_wall_is_a_close_parallel_pair():
    copy = Wall(id="X", storey_id="S0", start=[0.5, 0.35], end=[5.5, 0.35], thickness=0.2)
    assert _found(_room([copy]), "close_parallel_walls") == [["W0", "X"]]
    # a partition 1 m inside is a room's width away: no finding
    far = Wall(id="Y", storey_id="S0", start=[0.0, 1.0], end=[6.0, 1.0], thickness=0.1)
    assert _found(_room([far]), "close_parallel_walls") == []


def test_a_wall_through_another_overlaps_beyond_the_joins_a_t_junction_does_not():
    through = Wall(id="X", storey_id="S0", start=[3.0, -1.0], end=[3.0, 2.0], thickness=0.2)
    assert _found(_room([through]), "overlapping_walls") == [["W0", "X"]]
    tee = Wall(id="T", storey_id="S0", start=[3.0, 0.0], end=[3.0, 4.0], thickness=0.1)
    assert _found(_room([tee]), "overlapping_walls") == []


def test_a_hedge_outside_the_slab_is_flagged():
    hedge = Wall(id="H", storey_id="S0", start=[8.0, 0.0], end=[8.0, 3.0], thickness=0.3)
    assert _found(_room([hedge]), "walls_outside_slab") == [["H"]]


def test_a_room_whose_far_end_was_scanned_thinly_is_not_outside_its_slab():
    """The floor traced from the points stops 2 m short of the far wall (a thinly scanned end of the
    room): the slab is modelled on the walls' outer faces, as in the IFC, so no wall is outside it;
    a hedge beyond the room still is."""
    short_floor = [[-0.1, -0.1], [4.0, -0.1], [4.0, 4.1], [-0.1, 4.1]]
    assert _found(_room(slab_outline=short_floor), "walls_outside_slab") == []
    hedge = Wall(id="H", storey_id="S0", start=[8.0, 0.0], end=[8.0, 3.0], thickness=0.3)
    assert _found(_room([hedge], slab_outline=short_floor), "walls_outside_slab") == [["H"]]


def test_the_same_door_in_two_walls_overlaps():
    copy = Wall(id="X", storey_id="S0", start=[0.0, 0.05], end=[6.0, 0.05], thickness=0.2)
    doors = [Opening(id="D1", wall_id="W0", kind="door", u_start_m=2.0, width_m=0.9, height_m=2.0),
             Opening(id="D2", wall_id="X", kind="door", u_start_m=2.3, width_m=0.9, height_m=2.0),
             Opening(id="D3", wall_id="W2", kind="window", u_start_m=1.0, width_m=1.0, height_m=1.0, sill_m=1.0)]
    assert _found(_room([copy], doors), "overlapping_openings") == [["D1", "D2"]]


def test_floor_in_no_space_is_flagged_with_its_area():
    b = _room(spaces=False)
    findings = [f for f in check_model(b).findings if f.check == "uncovered_floor"]
    assert [f.element_ids for f in findings] == [["S0"]]
    assert findings[0].value == pytest.approx(5.8 * 3.8, rel=0.02)
    b.spaces = [Space(id="R", storey_id="S0", outline=[[0.1, 0.1], [3.0, 0.1], [3.0, 3.9], [0.1, 3.9]])]
    left = [f.value for f in check_model(b).findings if f.check == "uncovered_floor"]
    assert left == [pytest.approx(2.9 * 3.8, rel=0.03)]


def test_rejected_elements_are_not_checked():
    stub = Wall(id="X", storey_id="S0", start=[2.0, 0.0], end=[2.0, 0.45], thickness=0.1, status="rejected")
    assert check_model(_room([stub])).findings == []


def _office_floor(rooms: int, storey_id: str = "S0", z: float = 0.0) -> list[Wall]:
    """A storey of `rooms` x `rooms` 3 m rooms: every room side its own 0.15 m wall."""
    walls = []
    for k in range(rooms + 1):
        for j in range(rooms):
            walls.append(Wall(id=f"{storey_id}-h{k}-{j}", storey_id=storey_id, start=[3.0 * j, 3.0 * k],
                              end=[3.0 * j + 3.0, 3.0 * k], thickness=0.15, base_z=z))
            walls.append(Wall(id=f"{storey_id}-v{k}-{j}", storey_id=storey_id, start=[3.0 * k, 3.0 * j],
                              end=[3.0 * k, 3.0 * j + 3.0], thickness=0.15, base_z=z))
    return walls


def test_checks_of_a_large_office_floor_take_a_fraction_of_a_second_storey_by_storey():
    import time
    storeys = [Storey(id="S0", name="Level 0", elevation=0.0, height=3.0),
               Storey(id="S1", name="Level 1", elevation=3.0, height=3.0)]
    b = Building(storeys=storeys, walls=_office_floor(25) + _office_floor(4, "S1", 3.0))
    dup = Wall(id="dup", storey_id="S0", start=[30.0, 0.2], end=[33.0, 0.2], thickness=0.15)
    b.walls.append(dup)
    started = time.perf_counter()
    whole = check_model(b)
    seconds = time.perf_counter() - started
    print(f"\nchecks of {len(b.walls)} walls: {seconds:.2f} s")
    assert seconds < 3.0                            # every pair compared took 10 s (1400 walls)
    assert [f.element_ids for f in whole.findings] == [["S0-h0-10", "dup"]]
    # storey by storey: the same findings and walls
    parts = [check_model(b, [s.id]) for s in storeys]
    assert [f.element_ids for p in parts for f in p.findings] == [["S0-h0-10", "dup"]]
    assert sum(p.walls_checked for p in parts) == whole.walls_checked == len(b.walls)


def test_a_split_levels_floor_ending_on_the_main_facade_is_covered():
    """A wing at +1.5 m whose room closes on the main building's 0.6 m facade (a wall of the ground
    storey): the floor under that facade is no room of the wing left out."""
    main = Storey(id="S0", name="Level 0", elevation=0.0, height=3.0)
    wing = Storey(id="S1", name="Level 0.5", elevation=1.5, height=2.5)
    facade = Wall(id="F", storey_id="S0", start=[0, 0], end=[10, 0], thickness=0.6, height=3.0)
    corners = [(2, 0), (2, -4), (6, -4), (6, 0)]
    own = [Wall(id=f"V{k}", storey_id="S1", start=list(corners[k]), end=list(corners[k + 1]), thickness=0.2,
                base_z=1.5, height=2.5) for k in range(3)]
    slab = Slab(id="SL1", kind="floor", storey_id="S1", top_z=1.5,
                outline=[[1.9, -4.1], [6.1, -4.1], [6.1, 0.3], [1.9, 0.3]])
    b = Building(storeys=[main, wing], slabs=[slab], walls=[facade] + own)
    b.spaces = detect_spaces(b.walls, b.storeys)[0]
    assert len([s for s in b.spaces if s.storey_id == "S1"]) == 1
    assert _found(b, "uncovered_floor") == []

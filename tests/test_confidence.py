"""Wall confidence (engine/confidence.py): junk scores low, clean walls high, from the storey alone."""
from __future__ import annotations

import pytest
from shapely.geometry import Polygon

from cloud2ifc.engine.confidence import calibrate_wall_confidence, wall_evidence
from cloud2ifc.engine.model import Wall

FLOOR = Polygon([(0, 0), (10, 0), (10, 8), (0, 8)])


def _wall(wall_id, start, end, support_per_m2=400.0, one_sided=False, thickness=0.2, height=2.6):
    length = ((end[0] - start[0]) ** 2 + (end[1] - start[1]) ** 2) ** 0.5
    return Wall(id=wall_id, start=list(start), end=list(end), thickness=thickness, height=height,
                point_support=int(support_per_m2 * length * height), assumed=["thickness"] if one_sided else [])


def _room():
    """A 10 x 8 m room's four walls, one interior wall, and the junk a cluttered scan adds."""
    return [_wall("south", (0, 0), (10, 0)), _wall("east", (10, 0), (10, 8)), _wall("north", (10, 8), (0, 8)),
            _wall("west", (0, 8), (0, 0)), _wall("inner", (5, 0), (5, 8), support_per_m2=300),
            _wall("stub", (2, 3), (2.5, 3)),                                        # a 0.5 m piece of clutter
            _wall("copy", (0.5, 0.3), (9.5, 0.3), support_per_m2=120),              # the south wall found twice
            _wall("hedge", (2, -3), (8, -3), one_sided=True),                       # outside the floor
            _wall("thin", (7, 2), (9, 2), support_per_m2=15),                       # a few points only
            _wall("shelf", (6, 6), (7.8, 6), one_sided=True)]                       # short and one-sided


def test_junk_scores_low_and_clean_walls_high():
    walls = calibrate_wall_confidence(_room(), FLOOR)
    conf = {w.id: w.confidence for w in walls}
    clean = [conf[i] for i in ("south", "east", "north", "west", "inner")]
    junk = [conf[i] for i in ("stub", "copy", "hedge", "thin", "shelf")]
    assert min(clean) >= 0.9, conf
    assert max(junk) < 0.5, conf
    assert all(0 < c <= 1 for c in conf.values())


def test_evidence_names_what_is_wrong_with_each_piece_of_junk():
    evidence = wall_evidence(_room(), FLOOR)
    index = {w.id: i for i, w in enumerate(_room())}
    assert evidence["length_m"][index["stub"]] == pytest.approx(0.5)
    assert evidence["duplicate_share"][index["copy"]] == pytest.approx(1.0)
    assert evidence["duplicate_share"][index["south"]] == 0.0           # the stronger of the two keeps its score
    assert evidence["inside_share"][index["hedge"]] == 0.0
    assert evidence["inside_share"][index["south"]] == pytest.approx(1.0)
    assert evidence["support_share"][index["thin"]] < 0.1
    assert bool(evidence["one_sided"][index["shelf"]])


def test_the_score_does_not_depend_on_the_scanners_density():
    sparse = _room()
    for w in sparse:
        w.point_support //= 10
    dense, thin = calibrate_wall_confidence(_room(), FLOOR), calibrate_wall_confidence(sparse, FLOOR)
    assert [w.confidence for w in thin] == pytest.approx([w.confidence for w in dense], abs=0.03)
    # without a floor outline nothing is judged outside
    assert calibrate_wall_confidence(_room(), None)[7].confidence > 0.3


def test_a_free_standing_wall_and_a_diagonal_across_a_corner_score_below_the_walls_around_them():
    walls = _room()[:5] + [_wall("cabinet", (6.5, 3), (8.5, 3)),          # seen from both sides, both ends free
                           _wall("diagonal", (0, 6), (2, 8))]             # meets west and north at 45 degrees
    evidence = wall_evidence(walls, FLOOR)
    assert list(evidence["free_ends"]) == [0, 0, 0, 0, 0, 2, 0]
    assert evidence["off_grid_deg"][-1] == pytest.approx(45.0, abs=1.0) and max(evidence["off_grid_deg"][:6]) < 1.0
    conf = {w.id: w.confidence for w in calibrate_wall_confidence(walls, FLOOR)}
    clean = min(conf[i] for i in ("south", "east", "north", "west", "inner"))
    assert conf["cabinet"] < 0.7 * clean and conf["diagonal"] < 0.9 * clean, conf

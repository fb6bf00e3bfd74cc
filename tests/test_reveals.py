"""One-sided walls measured from their window and door reveals (engine/stages/reveals.py)."""
import numpy as np
import pytest

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.evaluate import _wall_geometry, evaluate
from cloud2ifc.engine.model import Wall
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.stages.reveals import reveal_depth, rejoin_walls, wall_thickness


def test_a_reveal_ends_where_its_points_end_and_stray_points_beyond_the_outer_corner_move_nothing():
    rng = np.random.default_rng(3)
    surface = rng.uniform(0.0, 0.37, 400) + rng.normal(0, 0.002, 400)
    strays = rng.uniform(0.45, 0.9, 6)        # mixed pixels between the corner and the outside
    assert reveal_depth(np.r_[surface, strays], 1.0, 8)[0] == pytest.approx(0.37, abs=0.005)


def test_a_sparsely_scanned_reveal_with_its_points_strung_out_beyond_a_gap_is_no_measurement():
    rng = np.random.default_rng(4)
    near = rng.uniform(0.0, 0.06, 20)
    strung = rng.uniform(0.12, 0.35, 15)      # the rest of the surface, seen only here and there
    assert reveal_depth(np.r_[near, strung], 1.0, 8) is None
    assert reveal_depth(rng.uniform(0.0, 0.3, 5), 1.0, 8) is None    # too few points


def test_behind_a_window_frame_the_reveal_is_followed_across_the_frames_shadow_only_when_the_glass_is_known():
    rng = np.random.default_rng(6)
    front = rng.uniform(0.0, 0.15, 300)                     # the sill in front of the frame
    frame = rng.normal(0.15, 0.002, 80)                     # the frame's face, holding glass at 0.185
    behind = np.repeat([0.31, 0.35, 0.39], 12) + rng.normal(0, 0.002, 36)   # scan lines past the frame
    depths = np.r_[front, frame, behind]
    depth, uncertainty = reveal_depth(depths, 1.0, 8, glass_m=0.185)
    assert depth == pytest.approx(0.40, abs=0.015) and 0 < uncertainty <= 0.02
    assert reveal_depth(depths, 1.0, 8) is None            # a gap that long, with no frame known: unknown


def test_reveals_that_end_at_the_frame_only_bound_the_thickness_from_below():
    framed = [{"kind": "window", "glass_m": 0.2,
               "surfaces": {"head": (0.17, 0.0), "sill": (0.168, 0.0), "left jamb": (0.40, 0.02)}},
              {"kind": "window", "glass_m": 0.2, "surfaces": {"right jamb": (0.41, 0.02)}}]
    thickness, used = wall_thickness(framed, 2, 0.03)
    assert thickness == pytest.approx(0.405) and used["at_least_m"] == pytest.approx(0.17)
    hidden, why = wall_thickness([{**framed[0], "surfaces": {"head": (0.17, 0.0)}}], 2, 0.03)
    assert hidden is None and "frame" in why["reason"] and why["at_least_m"] == pytest.approx(0.17)


def test_the_wall_is_the_deepest_group_of_agreeing_reveals_and_one_surface_alone_is_not_enough():
    reveals = [{"kind": "window", "surfaces": {"head": (0.349, 0.0), "sill": (0.351, 0.0), "left jamb": (0.22, 0.03)}},
               {"kind": "window", "surfaces": {"head": (0.12, 0.0)}},
               {"kind": "door", "surfaces": {"head": (0.31, 0.0)}}]
    thickness, used = wall_thickness(reveals, 2, 0.03)
    assert thickness == pytest.approx(0.35, abs=0.002) and used["from"] == "windows"
    alone, why = wall_thickness([{"kind": "window", "surfaces": {"head": (0.40, 0.0)}}], 2, 0.03)
    assert alone is None and "agree" in why["reason"]
    doors, used = wall_thickness([{"kind": "door", "surfaces": {"head": (0.30, 0.0), "left jamb": (0.31, 0.0)}}],
                                 2, 0.03)
    assert doors == pytest.approx(0.305) and used["from"] == "doors"
    # jambs, seen in scan lines far apart, overshoot as often as they fall short: a sill or head
    # they agree with (within their uncertainty) measures the wall
    sparse = [{"kind": "window", "surfaces": {"left jamb": (0.478, 0.03), "right jamb": (0.465, 0.03),
                                              "head": (0.440, 0.0)}}]
    assert wall_thickness(sparse, 2, 0.03)[0] == pytest.approx(0.44)


def test_walls_joined_to_a_moved_axis_follow_it_and_its_own_ends_follow_theirs():
    # an L corner of two exterior walls and an interior wall ending on the first one's axis
    a = Wall(id="A", storey_id="S0", start=[0.0, 0.0], end=[10.0, 0.0], thickness=0.3)
    b = Wall(id="B", storey_id="S0", start=[0.0, 0.0], end=[0.0, 8.0], thickness=0.3)
    c = Wall(id="C", storey_id="S0", start=[5.0, 0.0], end=[5.0, 8.0], thickness=0.1)
    moved = {"A": (np.array([0.0, -0.05]), np.array([10.0, -0.05])),
             "B": (np.array([-0.1, 0.0]), np.array([-0.1, 8.0]))}
    out = {w.id: w for w in rejoin_walls([a, b, c], moved)}
    assert out["A"].start == pytest.approx([-0.1, -0.05]) and out["A"].end == pytest.approx([10.0, -0.05])
    assert out["B"].start == pytest.approx([-0.1, -0.05]) and out["B"].end == pytest.approx([-0.1, 8.0])
    assert out["C"].start == pytest.approx([5.0, -0.05]) and out["C"].end == pytest.approx([5.0, 8.0])


@pytest.fixture(scope="module")
def indoor_run(simulated):
    cloud, truth = simulated("indoor", 21, 1)
    return pipeline.run(cloud), truth


def test_exterior_walls_seen_from_inside_only_get_their_thickness_and_axis_from_the_reveals(indoor_run):
    state, truth = indoor_run
    b = state.building
    report = evaluate(b, truth)
    assert report.walls.f1 == 1.0
    det, true = {w.id: w for w in b.walls}, {w.id: w for w in truth.walls}
    exterior = [(det[d], true[t]) for d, t in report.walls.pairs if true[t].is_external]
    assert exterior
    measured = [(d, t) for d, t in exterior if "thickness" not in d.assumed]
    assert len(measured) >= len(exterior) - 1, [d.assumed for d, _ in exterior]
    errors_cm = [abs(d.thickness - t.thickness) * 100 for d, t in measured]
    offsets_cm = [_wall_geometry(d, t, np.zeros(3))[1] * 100 for d, t in exterior]
    assert np.median(errors_cm) <= 1.0 and max(errors_cm) <= 3.0, errors_cm
    assert np.median(offsets_cm) <= 1.0, offsets_cm
    # the user is told which walls were measured and which assumed
    diag = state.diagnostics["reveals"]["walls"]
    assert all(diag[d.id]["measured"] for d, _ in measured)
    assert any("measured from their window and door reveals" in w for w in b.warnings)


def test_a_rerun_from_openings_measures_the_same_walls(indoor_run):
    state, _ = indoor_run
    again = pipeline.run(state=state, params=Params.from_dict(state.building.params),
                         start_stage="openings")
    assert [(w.id, w.start, w.end, w.thickness, w.assumed) for w in again.building.walls] == \
        [(w.id, w.start, w.end, w.thickness, w.assumed) for w in state.building.walls]


def test_a_wall_without_reveals_borrows_the_largest_agreeing_group_of_measured_thicknesses():
    """Measured exterior walls 0.381 and 0.404 m agree; a false wall (0.09) and a reveal hidden by
    a closed leaf (0.165) do not: the unmeasured walls take 0.39 m, not nothing (the median of all
    four, 0.27 m, agrees with none of them)."""
    from cloud2ifc.engine.stages.reveals import agreeing_thickness
    value, count = agreeing_thickness([0.09, 0.381, 0.165, 0.404], 0.03)
    assert count == 2 and abs(value - 0.3925) < 1e-9
    assert agreeing_thickness([0.30], 0.03) is None
    assert agreeing_thickness([0.2, 0.3, 0.4], 0.03) is None
    # two groups of two: the thicker one
    assert agreeing_thickness([0.20, 0.21, 0.36, 0.37], 0.03)[0] == pytest.approx(0.365)

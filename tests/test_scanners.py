"""Other scanner models (engine/sim/scanners.py) and what the engine makes of their scans: a
handheld SLAM walk (no stations in the file, 1-3 cm of noise, drift) and a phase-shift TLS (fine
step thinned, mixed pixels from the beam footprint, short range); and the rules that follow the
scan's own noise (surface bands, the measured spread of flat surfaces)."""
from dataclasses import replace

import numpy as np
import pytest

from cloud2ifc.engine.core.noise import surface_noise
from cloud2ifc.engine.core.zhist import ZHistogram
from cloud2ifc.engine.evaluate import evaluate
from cloud2ifc.engine.pipeline import run
from cloud2ifc.engine.sim.scanner import BuildingSpec, ScanSpec, make_building, make_scene, realistic_spec
from cloud2ifc.engine.sim.scanners import (HandheldSpec, PhaseShiftSpec, handheld_scan, phase_shift_scan,
                                           survey_spec, walk_path)
from cloud2ifc.engine.stages.slabs import find_surfaces


def test_the_tls_survey_is_realistic_specs_own_and_the_others_keep_its_building():
    for seed, site in ((7000, None), (8003, "sloping")):
        spec, scan = realistic_spec(seed, 2, site)
        assert survey_spec(seed, 2, site, "tls") == (spec, scan)
        assert survey_spec(seed, 2, site, "handheld")[0] == spec
        fine = survey_spec(seed, 2, site, "phase shift")[1]
        assert fine.scan.stations_per_room == scan.stations_per_room and 0.1 <= fine.scan.angular_step_deg <= 0.2
        assert 40 <= fine.scan.max_range_m <= 80
    with pytest.raises(ValueError, match="scanner must be one of"):
        survey_spec(7000, 2, None, "airborne")


@pytest.fixture(scope="module")
def small_building():
    spec = BuildingSpec(storeys=1, seed=3, furniture=True)
    truth = make_building(spec)
    return truth, make_scene(truth, spec)


def test_a_handheld_walk_goes_in_by_the_entrance_through_every_room_and_out(small_building):
    from shapely.geometry import Point, Polygon
    truth, _ = small_building
    path = walk_path(truth)
    rooms = [Polygon(s.outline) for s in truth.spaces]
    assert all(any(room.contains(Point(p[:2])) for p in path) for room in rooms)
    footprint = Polygon(truth.slabs[0].outline)
    assert not footprint.contains(Point(path[0][:2])) and not footprint.contains(Point(path[-1][:2]))
    assert np.allclose(path[0], path[-1])


def test_a_handheld_scan_gives_the_storey_and_its_walls_on_the_right_side_of_their_faces(small_building):
    """A SLAM walk (2 cm of range noise, 4 cm and 0.15 deg of drift, no stations in the file): the
    storey at its height (the surface bands follow the 1.4 cm the flat surfaces measure; at the
    2 cm a TLS needs they did not), as many walls as the truth and every wall within 5 cm, the
    exterior ones seen from inside only with their body outside the seen face. Before, the
    entrance's facade (the walk also stands outside the door, where the terrain is denser than the
    floor inside) had its body inside the room, 20 cm off, and a partition's face doubled by the
    drift paired with itself into a 6 cm wall: 6 of 7 within 5 cm. The run says the scan is noisy
    and the stations were estimated."""
    from cloud2ifc.engine.evaluate import matched_walls
    truth, scene = small_building
    cloud = handheld_scan(truth, HandheldSpec(seed=3, pose_step_m=0.5, angular_step_deg=4.0), scene)
    assert cloud.stations is None and cloud.scan_index is None
    state = run(cloud)
    b = state.building
    assert len(b.storeys) == 1 and abs(b.storeys[0].elevation) < 0.05, b.warnings
    assert len(b.walls) == len(truth.walls), b.warnings
    assert set(matched_walls(b, truth, wall_max_offset_m=0.05).values()) == {w.id for w in truth.walls}, b.warnings
    assert any("a noisy scan" in w for w in b.warnings), b.warnings
    assert any("stations estimated" in w for w in b.warnings), b.warnings
    assert 0.008 < state.diagnostics["preprocess"]["surface_noise_m"] < 0.03


@pytest.mark.parametrize("slab_m, noise_m", [pytest.param(None, 0.025, marks=pytest.mark.slow), (0.2, 0.03)])
def test_a_handheld_scan_of_two_storeys_gives_each_its_floor_and_ceiling(slab_m, noise_m):
    """Two storeys walked with 2.5-3 cm of range noise: the ground floor's ceiling and the upper
    floor 0.2-0.25 m above it (the slab between) are told apart, each storey's elevation and height
    within 3 cm (before the bands followed the surfaces' spread, the ground storey reached up to
    the upper floor: 3.34 m high for 3.09 m; before the two faces of a 0.2 m slab were judged as
    such, the short probe between their wide bands was bridged and the ceiling became the floor)."""
    spec = BuildingSpec(storeys=2, seed=4, furniture=True)
    if slab_m is not None:
        spec = replace(spec, slab_thickness_range_m=(slab_m, slab_m))
    truth = make_building(spec)
    cloud = handheld_scan(truth, HandheldSpec(seed=3, pose_step_m=0.8, angular_step_deg=5.0, range_noise_m=noise_m),
                          make_scene(truth, spec))
    b = run(cloud).building
    assert len(b.storeys) == 2, b.warnings
    for found, true in zip(b.storeys, sorted(truth.storeys, key=lambda st: st.elevation)):
        assert found.elevation == pytest.approx(true.elevation, abs=0.03)
        assert found.height == pytest.approx(true.height, abs=0.03), b.warnings


@pytest.mark.slow
def test_a_phase_shift_scan_gives_the_storey_and_walls_within_five_centimetres(small_building):
    truth, scene = small_building
    scan = PhaseShiftSpec(replace(ScanSpec(seed=3, outside_stations=True), angular_step_deg=0.15,
                                  max_range_m=50.0, mixed_pixel_probability=0.9), rays_per_station=60_000)
    cloud = phase_shift_scan(truth, scan, scene)
    assert len(cloud.stations) == int(cloud.scan_index.max()) + 1
    b = run(cloud).building
    assert len(b.storeys) == 1 and abs(b.storeys[0].elevation) < 0.03, b.warnings
    walls = evaluate(b, truth, wall_max_offset_m=0.05).walls
    assert walls.recall >= 0.9 and walls.precision >= 0.9, (walls, b.warnings)


def test_a_sagging_ceilings_band_reaches_its_far_part():
    """A ceiling seen sagging away from the scanner (1 cm bins): the sharp peak of its near part and,
    5 cm lower, a lesser peak of its far part, a shallow valley between (one surface). The band
    takes in the whole fall of the strongest peak, not only the lesser one's: before, it began at
    the lesser peak's own narrow width and left out most of the far part."""
    ceiling = [60, 100, 300, 900, 1700, 2000, 1500, 1600, 2200, 2688, 1400, 100]
    counts = np.zeros(400, np.int64)
    counts[20] = 6000                               # the floor
    counts[40:354] = 60                             # the walls between
    counts[354:354 + len(ceiling)] = ceiling        # from 3.54 m up: the far part peaks at 3.59, the near at 3.63
    (floor, top), _ = find_surfaces(ZHistogram(0.01, 0.0, counts))
    assert top.z_lo <= 3.565 and top.z_hi >= 3.64, (top.z_lo, top.z_hi)


def test_a_noisy_scans_surface_bands_cover_their_spread():
    """A handheld scan's 2 cm of noise: the band of a ceiling and that of the floor 25 cm above it
    (a slab between) reach 3.5 standard deviations, not the 2 of where the peak has fallen by 90 %."""
    rng = np.random.default_rng(0)
    sigma = 0.02
    z = np.concatenate([rng.normal(0.0, sigma, 200_000), rng.uniform(0.1, 2.8, 50_000),
                        rng.normal(2.9, sigma, 150_000), rng.normal(3.15, sigma, 200_000)])
    hist = ZHistogram(0.01)
    hist.add(np.column_stack([np.zeros_like(z), np.zeros_like(z), z]).astype(np.float32))
    surfaces, _ = find_surfaces(hist)
    assert len(surfaces) == 3
    for s, at in zip(surfaces, (0.0, 2.9, 3.15)):
        assert s.z_lo <= at - 3.0 * sigma and s.z_hi >= at + 3.0 * sigma and abs(s.z - at) < 0.01, s
    assert surfaces[1].z_hi <= surfaces[2].z_lo


@pytest.mark.parametrize("sigma", [0.003, 0.02])
def test_the_spread_of_flat_surfaces_is_measured(sigma):
    """Floors and ceilings of 3 mm (a tripod TLS) and of 2 cm (a handheld) of noise, walls around:
    the measured spread is within 15 % of it."""
    rng = np.random.default_rng(1)
    n = 300_000
    xy = rng.uniform(0, 10, (n, 2))
    floor = np.column_stack([xy, rng.normal(0.0, sigma, n)])
    ceiling = np.column_stack([xy[::-1], rng.normal(3.0, sigma, n)])
    wall = np.column_stack([rng.normal(0.0, sigma, n // 2), rng.uniform(0, 10, n // 2), rng.uniform(0, 3, n // 2)])
    measured = surface_noise(np.concatenate([floor, ceiling, wall]).astype(np.float32))
    assert measured == pytest.approx(sigma, rel=0.15)

"""Slabs and storeys on simulated buildings (engine.synthetic + engine.evaluate) and on small cases."""
import pickle

import numpy as np
import pytest

from engine.evaluate import evaluate
from engine.model import PointCloud
from engine.params import Params
from engine.pipeline import run


def _simulated(request, kind: str, seed: int):
    """Simulated (cloud, truth), cached on disk in pytest's cache (simulation takes seconds)."""
    from engine import synthetic
    folder = request.config.cache.mkdir("cloud2ifc-sim")
    path = folder / f"{kind}{seed}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes())
    data = (synthetic.simple_building if kind == "simple" else synthetic.realistic_building)(seed)
    path.write_bytes(pickle.dumps(data))
    return data


def _fast_params() -> Params:
    p = Params()
    p.preprocess.outlier_removal = False
    return p


@pytest.fixture(scope="session", params=[("simple", 0), ("simple", 1), ("realistic", 0)],
                ids=lambda k: f"{k[0]}{k[1]}")
def storeys_run(request):
    cloud, truth = _simulated(request, *request.param)
    return run(cloud, _fast_params(), stop_after="storeys"), truth


def test_storeys_count_elevation_and_slab_thickness(storeys_run):
    state, truth = storeys_run
    report = evaluate(state.building, truth)
    assert len(state.building.storeys) == len(truth.storeys)
    assert report.storeys.max_elevation_error_m <= 0.01
    intermediate = [e for e, (d, t) in zip(report.slabs.thickness_error_m, report.slabs.pairs)
                    if state.building.slabs[[s.id for s in state.building.slabs].index(d)].kind == "intermediate"]
    assert intermediate and max(abs(e) for e in intermediate) <= 0.01
    kinds = sorted(s.kind for s in state.building.slabs)
    assert kinds.count("roof") == 1 and kinds.count("floor") == 1
    roof = [s for s in state.building.slabs if s.kind == "roof"][0]
    assert "thickness" in roof.assumed
    for storey in state.building.storeys:
        # the wall band avoids furniture and the ceiling
        assert storey.wall_band_bottom_m == pytest.approx(storey.elevation + 1.2, abs=1e-6)
        assert storey.wall_band_top_m == pytest.approx(storey.elevation + storey.height - 0.3, abs=1e-6)


def _box_room(floor=True, ceiling=True, table=False, seed=0, height=3.0):
    """Points on the faces of a 6 x 4 m room (2 mm noise): walls, optionally floor, ceiling, a table top."""
    rng = np.random.default_rng(seed)
    pts = []
    def plane(n, fx, fy, fz):
        u, v = rng.random(n), rng.random(n)
        pts.append(np.column_stack([fx(u, v), fy(u, v), fz(u, v)]) + rng.normal(0, 0.002, (n, 3)))
    if floor:
        plane(200_000, lambda u, v: 6 * u, lambda u, v: 4 * v, lambda u, v: 0 * u)
    if ceiling:
        plane(200_000, lambda u, v: 6 * u, lambda u, v: 4 * v, lambda u, v: 0 * u + height)
    if table:
        plane(40_000, lambda u, v: 1 + 3 * u, lambda u, v: 1 + 2 * v, lambda u, v: 0 * u + 0.75)
    top = height if ceiling else 2.6
    for x in (0.0, 6.0):
        plane(80_000, lambda u, v: 0 * u + x, lambda u, v: 4 * u, lambda u, v: top * v)
    for y in (0.0, 4.0):
        plane(120_000, lambda u, v: 6 * u, lambda u, v: 0 * u + y, lambda u, v: top * v)
    return PointCloud(np.concatenate(pts).astype(np.float32))


def test_single_room_is_one_storey_and_table_level_is_ignored():
    state = run(_box_room(table=True), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1
    assert b.storeys[0].elevation == pytest.approx(0.0, abs=0.005)
    assert b.storeys[0].height == pytest.approx(3.0, abs=0.01)
    assert [s.kind for s in b.slabs] == ["floor", "roof"]
    outline = np.array(b.slabs[0].outline)
    assert outline[:, 0].max() - outline[:, 0].min() == pytest.approx(6.0, abs=0.25)


def test_room_without_ceiling_takes_height_from_wall_tops_and_says_so():
    state = run(_box_room(ceiling=False), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1
    assert "height" in b.storeys[0].assumed
    assert b.storeys[0].height == pytest.approx(2.6, abs=0.05)
    assert any("no ceiling" in w for w in b.warnings)


def test_slab_outlines_reach_the_outer_faces_and_keep_an_l_shape(storeys_run):
    from shapely.geometry import Polygon
    state, truth = storeys_run
    truth_outline = Polygon(truth.slabs[0].outline)
    for slab in state.building.slabs:
        outline = Polygon(slab.outline)
        assert outline.is_valid and outline.area > 0
        if truth_outline.convex_hull.area > 1.03 * truth_outline.area:   # an L-shaped building
            assert outline.convex_hull.area > 1.01 * outline.area, f"{slab.id}: the L's notch is filled"
        else:
            assert outline.area == pytest.approx(truth_outline.area, rel=0.05), slab.id


def test_a_sagging_ceiling_is_one_surface():
    """A ceiling 12 cm lower at the room's ends than in its middle (a sag, or a scanner's range
    error) is still one ceiling, not two surfaces that each cover too little of the floor."""
    cloud = _box_room(ceiling=False)
    rng = np.random.default_rng(5)
    x, y = rng.random(200_000) * 6, rng.random(200_000) * 4
    z = 3.0 - 0.12 * np.hypot(x - 3, y - 2) / np.hypot(3, 2)
    xyz = np.concatenate([cloud.xyz, np.column_stack([x, y, z]).astype(np.float32)])
    state = run(PointCloud(xyz), _fast_params(), stop_after="storeys")
    b = state.building
    assert len(b.storeys) == 1 and "height" not in b.storeys[0].assumed, b.warnings
    assert b.storeys[0].height == pytest.approx(float(np.mean(z)), abs=0.02)


def test_rerunning_preprocess_starts_from_the_cloud_as_read():
    xyz = _box_room().xyz.astype(np.float64)
    t = np.radians(2.0)
    tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    cloud = PointCloud((xyz @ tilt.T).astype(np.float32))
    first = run(cloud, _fast_params(), stop_after="storeys")
    again = run(state=first, params=_fast_params(), start_stage="preprocess", stop_after="storeys")
    assert first.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(2.0, abs=0.05)
    # the same tilt again (not ~0: the levelled cloud is not levelled a second time)
    assert again.diagnostics["preprocess"]["tilt_deg"] == pytest.approx(first.diagnostics["preprocess"]["tilt_deg"],
                                                                       abs=1e-9)
    assert again.diagnostics["preprocess"]["points_in"] == len(cloud)
    assert again.building.storeys[0].elevation == pytest.approx(first.building.storeys[0].elevation, abs=1e-6)

"""A cloud larger than `io.thin_above_points` is read once in chunks, thinned to one point per
voxel while reading, and gives the same building as the in-memory run on the thinned copy."""
import numpy as np
import pytest

from bench.bench_pipeline import make_tiled_laz
from cloud2ifc.engine import pipeline
from cloud2ifc.engine.io import read_cloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.core.voxels import voxel_thin_indices


@pytest.fixture(scope="module")
def five_million_point_scan(tmp_path_factory):
    path = tmp_path_factory.mktemp("huge") / "tiled.las"  # LAS: the test is about streaming, not LAZ decoding
    assert make_tiled_laz(str(path), 5_000_000) == 5_000_000
    return path


def test_streamed_run_equals_in_memory_run_on_thinned_copy(five_million_point_scan):
    params = Params()
    params.io.thin_above_points = 1_000_000
    params.io.chunk_points = 500_000
    streamed = pipeline.run(str(five_million_point_scan), params)
    assert any("read 5,000,000 points, thinned" in w for w in streamed.building.warnings)

    whole = read_cloud(str(five_million_point_scan))
    thinned = whole.subset(voxel_thin_indices(whole.xyz, params.io.thin_voxel_m))
    del whole
    assert f"thinned to {len(thinned):,} " in " ".join(streamed.building.warnings)
    in_memory = pipeline.run(thinned, params)

    a, b = streamed.building, in_memory.building
    assert len(a.storeys) == len(b.storeys) >= 2
    assert [s.elevation for s in a.storeys] == pytest.approx([s.elevation for s in b.storeys], abs=1e-6)
    assert len(a.walls) == len(b.walls) > 4 * 8  # four copies of the demo building, at least 8 walls each
    for wa, wb in zip(a.walls, b.walls):
        assert np.allclose(wa.start, wb.start, atol=1e-6) and np.allclose(wa.end, wb.end, atol=1e-6)
    assert [(o.kind, round(o.u_start_m, 6)) for o in a.openings] == [(o.kind, round(o.u_start_m, 6)) for o in b.openings]


def test_thinning_a_scan_keeps_what_the_detection_finds():
    """A scan above `io.thin_above_points` is thinned while read; the demo building thinned to the
    default voxel must still be found whole (what makes thinning every large scan safe)."""
    from cloud2ifc.engine import RESOURCES
    from cloud2ifc.engine.evaluate import evaluate
    from cloud2ifc.engine.model import Building
    params = Params()
    params.io.thin_above_points = 1
    state = pipeline.run(str(RESOURCES / "demo" / "demo_scan.laz"), params)
    assert any("thinned to" in w for w in state.building.warnings)
    assert len(state.cloud) < 0.8 * 1_196_404
    scores = evaluate(state.building, Building.from_json((RESOURCES / "demo" / "demo_truth.json").read_text()))
    assert scores.storeys.matched == 2 and scores.walls.f1 >= 0.95 and scores.openings.f1 >= 0.95, scores.summary()


def test_a_large_text_scan_is_thinned_like_any_other(tmp_path):
    """A text file's point count is unknown before reading: above `io.thin_above_points` it is
    thinned after reading, to the same cloud a streamed format would give."""
    from cloud2ifc.engine.io import write_xyz
    from cloud2ifc.engine.model import PointCloud
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 4, (60_000, 3)) * [1, 1, 0.02]
    path = tmp_path / "floor.xyz"
    write_xyz(str(path), PointCloud(xyz))
    params = Params()
    params.io.thin_above_points = 50_000
    state = pipeline.run(str(path), params, stop_after="read")
    whole = read_cloud(str(path))
    expected = whole.subset(voxel_thin_indices(whole.xyz, params.io.thin_voxel_m))
    np.testing.assert_array_equal(state.raw_cloud.xyz, expected.xyz)
    assert len(expected) < 0.8 * len(whole)
    assert f"read 60,000 points, thinned to {len(expected):,}" in " ".join(state.building.warnings)

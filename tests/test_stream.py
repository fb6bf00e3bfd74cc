"""Streaming a cloud chunk by chunk gives exactly the voxel-thinned cloud read at once."""
import numpy as np
import pytest

from engine.model import PointCloud
from engine.stream import stream_thinned, voxel_thin_indices


def _chunks(cloud, n):
    for start in range(0, len(cloud), n):
        yield cloud.subset(slice(start, start + n))


@pytest.mark.parametrize("chunk_points, compact_every", [(1000, 10**9), (777, 3000), (10**6, 10)])
def test_streamed_equals_thinned_in_memory(chunk_points, compact_every):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-3, 3, (20000, 3)) * [1, 1, 0.1]
    cloud = PointCloud(xyz, origin=[512000.0, 5412000.0, 250.0], scan_index=rng.integers(0, 3, 20000).astype(np.uint16))
    expected = cloud.subset(voxel_thin_indices(cloud.xyz, 0.05))
    streamed = stream_thinned(_chunks(cloud, chunk_points), 0.05, compact_every_points=compact_every)
    assert 1000 < len(streamed) < len(cloud)
    np.testing.assert_array_equal(streamed.xyz, expected.xyz)
    np.testing.assert_array_equal(streamed.scan_index, expected.scan_index)
    assert "thinned" in streamed.warnings[-1]


def test_chunks_with_different_origins_are_moved_to_the_first():
    a = PointCloud([[0.0, 0.0, 0.0]], origin=[100.0, 0.0, 0.0])
    b = PointCloud([[0.5, 0.0, 0.0]], origin=[101.0, 0.0, 0.0])
    out = stream_thinned([a, b], 0.1)
    np.testing.assert_allclose(out.xyz, [[0, 0, 0], [1.5, 0, 0]], atol=1e-6)


def test_one_point_per_voxel():
    xyz = np.array([[0.01, 0.01, 0.01], [0.02, 0.02, 0.02], [0.11, 0.0, 0.0]])
    assert voxel_thin_indices(xyz, 0.1).tolist() == [0, 2]

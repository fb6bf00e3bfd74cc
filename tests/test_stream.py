"""Streaming a cloud chunk by chunk gives exactly the voxel-thinned cloud read at once."""
import numpy as np
import pytest

from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.io.stream import stream_thinned
from cloud2ifc.engine.core.voxels import voxel_thin_indices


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


@pytest.fixture(scope="module")
def two_laz_files(tmp_path_factory):
    """Two LAZ files of a scanned room with 16-bit colour, at survey coordinates."""
    from cloud2ifc.engine.io import write_las
    folder = tmp_path_factory.mktemp("ranges")
    rng = np.random.default_rng(4)
    paths = []
    for k in range(2):
        xyz = rng.uniform(0, 6, (120_000, 3)) * [1, 1, 0.5]
        rgb = rng.integers(0, 256, (len(xyz), 3)).astype(np.uint8)
        cloud = PointCloud(xyz, origin=[512000.0 + k, 5412000.0, 250.0], rgb=rgb,
                           intensity=rng.integers(0, 4000, len(xyz)).astype(np.float32))
        paths.append(str(folder / f"part{k}.laz"))
        write_las(paths[-1], cloud)
    return paths


def test_point_ranges_of_a_file_add_up_to_the_file(two_laz_files):
    from cloud2ifc.engine.io import iter_chunks, read_cloud
    path = two_laz_files[0]
    whole = read_cloud(path)
    pieces = [c for start, stop in [(0, 50_001), (50_001, 99_999), (99_999, 120_000)]
              for c in iter_chunks(path, 7_000, origin=whole.origin, point_range=(start, stop))]
    np.testing.assert_array_equal(np.concatenate([c.xyz for c in pieces]), whole.xyz)
    np.testing.assert_array_equal(np.concatenate([c.rgb for c in pieces]), whole.rgb)


def test_jobs_give_the_same_cloud_as_one_process(two_laz_files):
    from cloud2ifc.engine.io.stream import stream_thinned_files
    one = stream_thinned_files(two_laz_files, 0.05, chunk_points=20_000, jobs=1)
    seen = []
    two = stream_thinned_files(two_laz_files, 0.05, chunk_points=20_000, jobs=2, compact_every_points=30_000,
                               on_points=seen.append)
    assert 50_000 < len(one) < 240_000
    for name in ("xyz", "rgb", "intensity", "scan_index"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name))
    np.testing.assert_array_equal(two.origin, one.origin)
    assert set(np.unique(two.scan_index)) == {0, 1}
    assert seen[-1] == 240_000 and seen == sorted(seen) and len(seen) >= 4
    assert two.warnings[-1] == one.warnings[-1]


def test_cancel_stops_the_worker_processes(two_laz_files):
    import time
    from cloud2ifc.engine.errors import Cancelled
    from cloud2ifc.engine.io.stream import stream_thinned_files

    calls = []

    def cancel(points_read):
        calls.append(points_read)
        if len(calls) > 2:
            raise Cancelled()
    start = time.monotonic()
    with pytest.raises(Cancelled):
        stream_thinned_files(two_laz_files * 4, 0.05, chunk_points=20_000, jobs=2, on_points=cancel)
    assert time.monotonic() - start < 20
    assert calls[-1] < 8 * 120_000          # stopped before the workers had read everything


def test_a_truncated_file_read_by_workers_names_the_file(two_laz_files, tmp_path):
    from cloud2ifc.engine.errors import InputError
    from cloud2ifc.engine.io.stream import stream_thinned_files
    broken = tmp_path / "broken.laz"
    data = open(two_laz_files[0], "rb").read()
    broken.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(InputError) as info:
        stream_thinned_files([str(broken)], 0.05, chunk_points=20_000, jobs=2)
    assert str(info.value).startswith(str(broken))


def test_an_empty_file_among_several_is_named_with_jobs_as_without(two_laz_files, tmp_path):
    import laspy
    from cloud2ifc.engine.errors import InputError
    from cloud2ifc.engine.io.stream import stream_thinned_files
    empty = tmp_path / "empty.laz"
    with laspy.open(str(empty), mode="w", header=laspy.LasHeader(point_format=6, version="1.4")):
        pass
    for jobs in (1, 2):
        with pytest.raises(InputError) as info:
            stream_thinned_files([two_laz_files[0], str(empty)], 0.05, chunk_points=20_000, jobs=jobs)
        assert str(info.value).startswith(str(empty)) and "no points" in str(info.value)

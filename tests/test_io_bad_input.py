"""Bad input gives engine.errors.InputError naming the file and the problem, never a library
traceback or a hang; a fuzz test feeds the text, PLY and PCD readers random and mutated bytes."""
from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io import iter_chunks, read_cloud, write_e57, write_las, write_pcd, write_ply, write_xyz
from cloud2ifc.engine.model import PointCloud


def _cloud(n=5000):
    rng = np.random.default_rng(3)
    return PointCloud(rng.uniform(0, 10, (n, 3)), [400_000.0, 5_000_000.0, 0.0],
                      rng.integers(0, 256, (n, 3), dtype=np.uint8), rng.uniform(0, 100, n).astype(np.float32))


def _raises(path, *words):
    with pytest.raises(InputError) as info:
        read_cloud(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    for word in words:
        assert word in message, message
    return message


WRITERS = {
    "las": write_las, "laz": write_las, "e57": write_e57, "ply": write_ply,
    "pcd": write_pcd, "pcd-compressed": lambda p, c: write_pcd(p, c, data="binary_compressed"),
    "ply-ascii": lambda p, c: write_ply(p, c, binary=False), "pcd-ascii": lambda p, c: write_pcd(p, c, data="ascii"),
}


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("valid")
    files = {}
    for fmt, writer in WRITERS.items():
        path = folder / f"ok-{fmt}.{fmt.split('-')[0]}"
        writer(path, _cloud())
        files[fmt] = path
    files["xyz"] = folder / "ok.xyz"
    write_xyz(files["xyz"], _cloud(200))
    return files


def test_missing_file(tmp_path):
    _raises(tmp_path / "nope.e57", "not found")


@pytest.mark.parametrize("ext", [".las", ".laz", ".e57", ".ply", ".pcd", ".xyz", ".pts"])
def test_empty_file(tmp_path, ext):
    path = tmp_path / f"empty{ext}"
    path.write_bytes(b"")
    _raises(path, "empty")


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_truncated_file(tmp_path, valid_files, fmt):
    data = valid_files[fmt].read_bytes()
    path = tmp_path / valid_files[fmt].name
    path.write_bytes(data[: len(data) // 2])
    _raises(path)
    with pytest.raises(InputError):
        list(iter_chunks(path, 1000))


def test_zero_points(tmp_path):
    ply = tmp_path / "zero.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n"
                    b"property float y\nproperty float z\nend_header\n")
    _raises(ply, "no points")
    las = tmp_path / "zero.las"
    write_las(las, PointCloud(np.empty((0, 3))))
    _raises(las, "no points")
    text = tmp_path / "zero.xyz"
    text.write_text("X Y Z\n")
    _raises(text, "no line of 3 or more numbers")


def test_unknown_format(tmp_path):
    path = tmp_path / "scan.rcp"
    path.write_bytes(b"some proprietary thing\x00\x01")
    _raises(path, "unknown point cloud format")


def test_binary_file_with_xyz_name(tmp_path):
    path = tmp_path / "scan.xyz"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    _raises(path, "binary")


def test_text_file_with_a_las_name(tmp_path):
    path = tmp_path / "scan.las"
    path.write_text("1 2 3\n")
    _raises(path, "not LAS")


def test_stray_header_line_in_the_middle_names_the_line(tmp_path):
    path = tmp_path / "scan.xyz"
    lines = ["x y z"] + [f"{i} {i} {i}" for i in range(10)] + ["x y z"] + ["1 2 3"] * 5
    path.write_text("\n".join(lines) + "\n")
    _raises(path, "line 12")


def test_wrong_column_count_names_the_line(tmp_path):
    path = tmp_path / "scan.csv"
    path.write_text("1,2,3\n4,5,6\n7,8\n")
    _raises(path, "line 3", "2 values, expected 3")


def test_broken_line_in_a_later_chunk_names_the_line(tmp_path):
    path = tmp_path / "scan.xyz"
    lines = [f"{i} 1 2" for i in range(2500)]
    lines[2222] = "1 2 abc"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="line 2223"):
        list(iter_chunks(path, chunk_points=1000))


def test_all_nan_coordinates(tmp_path):
    path = tmp_path / "nan.xyz"
    path.write_text("nan 1 2\ninf 1 2\n")
    _raises(path, "no points", "NaN/inf")


def test_nan_points_are_counted_not_hidden(tmp_path):
    cloud = PointCloud(np.array([[0, 0, 0], [np.nan, 0, 0], [1, 1, 1], [0, np.inf, 0.0]]))
    path = tmp_path / "nan.ply"
    write_ply(path, cloud)
    result = read_cloud(path)
    assert len(result) == 2
    assert any("dropped 2 points with NaN/inf" in w for w in result.warnings)


def test_corrupt_lzf_block(tmp_path, valid_files):
    data = bytearray(valid_files["pcd-compressed"].read_bytes())
    start = data.index(b"DATA binary_compressed\n") + len("DATA binary_compressed\n") + 8
    data[start] = 0xFF  # a back-reference before the start of the output
    path = tmp_path / "bad.pcd"
    path.write_bytes(bytes(data))
    _raises(path, "LZF")


def _outcome(path):
    """Read `path`: a PointCloud or InputError are fine; anything else fails the test."""
    try:
        cloud = read_cloud(path)
    except InputError as err:
        assert str(err).startswith(str(path))
        return
    assert isinstance(cloud, PointCloud) and np.isfinite(cloud.xyz).all()


FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(data=st.binary(min_size=1, max_size=2000), ext=st.sampled_from([".xyz", ".pts", ".csv", ".ply", ".pcd"]))
def test_fuzz_random_bytes(tmp_path, data, ext):
    path = tmp_path / f"fuzz{ext}"
    path.write_bytes(data)
    _outcome(path)


@FUZZ
@given(fmt=st.sampled_from(["ply", "ply-ascii", "pcd", "pcd-ascii", "pcd-compressed", "xyz"]),
       cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=8))
def test_fuzz_mutated_valid_files(tmp_path, valid_files, fmt, cut, flips):
    data = bytearray(valid_files[fmt].read_bytes())
    for where, value in flips:
        data[int(where * (len(data) - 1))] = value
    data = data[: max(1, int(cut * len(data)))] if cut < 0.95 else data
    path = tmp_path / valid_files[fmt].name
    path.write_bytes(bytes(data))
    _outcome(path)


# -- headers that disagree with their data, and data read twice -------------------------------------
def _las_with_count(path, cloud, count):
    """A LAS 1.4 file whose header states `count` points (legacy and 64-bit counts)."""
    write_las(path, cloud)
    data = bytearray(path.read_bytes())
    data[107:111] = count.to_bytes(4, "little")
    data[247:255] = count.to_bytes(8, "little")
    path.write_bytes(bytes(data))


def test_a_las_header_count_smaller_than_its_data_is_reported(tmp_path):
    path = tmp_path / "short-count.las"
    _las_with_count(path, _cloud(1000), 100)
    cloud = read_cloud(path)
    assert len(cloud) == 100
    assert any("header says 100 points but the point data holds 1000" in w for w in cloud.warnings), cloud.warnings


def test_a_las_scale_of_zero_is_refused(tmp_path):
    path = tmp_path / "scale0.las"
    write_las(path, _cloud(100))
    data = bytearray(path.read_bytes())
    data[131:139] = np.float64(0.0).tobytes()   # the x scale factor
    path.write_bytes(bytes(data))
    _raises(path, "a scale of 0")


def test_a_pcd_whose_width_times_height_is_not_points_is_refused(tmp_path, valid_files):
    data = valid_files["pcd"].read_bytes().replace(b"HEIGHT 1\n", b"HEIGHT 2\n", 1)
    path = tmp_path / "organised.pcd"
    path.write_bytes(data)
    _raises(path, "WIDTH x HEIGHT = 10000 but POINTS = 5000")


def test_a_ply_with_a_duplicate_property_is_refused(tmp_path):
    path = tmp_path / "twice.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float x\n"
                     b"property float y\nproperty float z\nend_header\n1 2 3 4\n5 6 7 8\n")
    _raises(path, "property x is declared twice")


def test_a_byte_order_mark_does_not_eat_the_first_point(tmp_path):
    path = tmp_path / "bom.xyz"
    path.write_bytes("\ufeff1.5 2.5 3.5\n4 5 6\n".encode("utf-8"))
    cloud = read_cloud(path)
    assert len(cloud) == 2 and cloud.xyz[0].tolist() == [1.5, 2.5, 3.5]


def test_an_e57_with_an_empty_scan_reads_its_other_scans(tmp_path):
    path = tmp_path / "stations.e57"
    write_e57(path, [PointCloud(np.empty((0, 3))), _cloud(1000)])
    cloud = read_cloud(path)
    assert len(cloud) == 1000 and set(cloud.scan_index.tolist()) == {1}
    assert any("scan 0 holds no points: skipped" in w for w in cloud.warnings)


def test_a_compressed_pcd_larger_than_memory_is_refused_before_decoding(tmp_path, valid_files, monkeypatch):
    from cloud2ifc.engine.core import memory
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: 100_000)   # the block needs 140 kB
    _raises(valid_files["pcd-compressed"], "binary_compressed block would take", "memory available")


def test_a_fifo_is_not_a_point_cloud(tmp_path):
    path = tmp_path / "pipe.xyz"
    os.mkfifo(path)
    _raises(path, "not a regular file")


def test_coordinates_beyond_1e15_m_are_not_called_nan(tmp_path):
    path = tmp_path / "far.xyz"
    path.write_text("1e16 0 0\n2e16 0 0\n")
    _raises(path, "beyond 1e15 m")


def test_the_same_scan_given_twice_reads_as_the_scan_once(valid_files, tmp_path):
    from cloud2ifc.engine import pipeline
    scan = valid_files["las"]
    copy = tmp_path / "copy-of-scan.las"
    copy.write_bytes(scan.read_bytes())
    link = tmp_path / "hard-link.las"
    os.link(scan, link)
    once = pipeline.run(str(scan), stop_after="read").raw_cloud
    for twice in ([scan, scan], [scan, copy], [scan, link]):
        state = pipeline.run([str(p) for p in twice], stop_after="read")
        again = state.raw_cloud
        assert np.array_equal(again.xyz, once.xyz) and np.array_equal(again.rgb, once.rgb)
        assert np.array_equal(again.intensity, once.intensity) and np.array_equal(again.scan_index, once.scan_index)
        assert f"{twice[1]}: the same data as {scan}: read once" in state.building.warnings

"""Readers and writers: every format round-trips to 1 mm, survey coordinates included; E57 poses;
iter_chunks equals read_cloud; text layouts; the real PCD scans."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cloud2ifc.engine.io import count_points, iter_chunks, read_cloud, write_e57, write_las, write_pcd, write_ply, write_xyz
from cloud2ifc.engine.io.lzf import lzf_decompress
from cloud2ifc.engine.model import PointCloud

from shared_data import REAL_SCANS as REAL
MM = 0.001


def _survey_cloud(n=20_000, seed=1) -> PointCloud:
    """A 30 x 20 x 9 m box of points at UTM-like coordinates, with colour and integer intensity."""
    rng = np.random.default_rng(seed)
    world = np.array([512_345.678, 5_412_345.678, 312.345]) + rng.uniform(0, 1, (n, 3)) * [30, 20, 9]
    origin = np.array([512_000.0, 5_412_000.0, 0.0])
    return PointCloud((world - origin).astype(np.float32), origin,
                      rng.integers(0, 256, (n, 3), dtype=np.uint8),
                      rng.integers(0, 4096, n).astype(np.float32))


@pytest.fixture(scope="module")
def survey():
    return _survey_cloud()


def _write(fmt: str, folder: Path, cloud: PointCloud) -> Path:
    """Write `cloud` in one of the format variants below; returns the path."""
    writers = {
        "las": lambda p: write_las(p, cloud), "laz": lambda p: write_las(p, cloud),
        "e57": lambda p: write_e57(p, cloud), "e57-float": lambda p: write_e57(p, cloud, storage="float"),
        "e57-spherical": lambda p: write_e57(p, cloud, storage="spherical"),
        "ply": lambda p: write_ply(p, cloud), "ply-ascii": lambda p: write_ply(p, cloud, binary=False),
        "pcd": lambda p: write_pcd(p, cloud), "pcd-ascii": lambda p: write_pcd(p, cloud, data="ascii"),
        "pcd-compressed": lambda p: write_pcd(p, cloud, data="binary_compressed"),
        "xyz": lambda p: write_xyz(p, cloud), "csv": lambda p: write_xyz(p, cloud, sep=","),
        "txt": lambda p: write_xyz(p, cloud, sep="\t"), "pts": lambda p: write_xyz(p, cloud, sep=";"),
    }
    ext = fmt.split("-")[0]
    path = folder / f"cloud-{fmt}.{ext}"
    writers[fmt](path)
    return path


FORMATS = ["las", "laz", "e57", "e57-float", "e57-spherical", "ply", "ply-ascii", "pcd", "pcd-ascii",
           "pcd-compressed", "xyz", "csv", "txt", "pts"]


@pytest.fixture(scope="module")
def written(tmp_path_factory, survey):
    folder = tmp_path_factory.mktemp("formats")
    return {fmt: _write(fmt, folder, survey) for fmt in FORMATS}


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_keeps_survey_coordinates_to_1mm(written, survey, fmt):
    cloud = read_cloud(written[fmt])
    assert len(cloud) == len(survey)
    error = np.abs(cloud.world_xyz() - survey.world_xyz()).max()
    assert error < MM, f"{fmt}: {error * 1000:.2f} mm"
    assert np.all(np.abs(cloud.origin[:2]) > 5e5), "survey easting/northing belong in the origin"
    assert np.abs(cloud.xyz).max() < 1000
    np.testing.assert_array_equal(cloud.rgb, survey.rgb)
    np.testing.assert_allclose(cloud.intensity, survey.intensity, atol=0.5)
    assert not cloud.warnings


@pytest.mark.parametrize("fmt", ["e57", "ply", "xyz"])  # LAS cannot span 5000 km at 1 mm
def test_glitch_points_at_the_survey_zero_first_do_not_cost_precision(tmp_path, survey, fmt):
    """A survey file whose first points are glitches at 0,0,0: the origin still lies at the survey
    site, so the building's points keep millimetres (float32 about the zero would keep ~3 cm)."""
    glitch_world = np.zeros((10, 3))
    world = np.vstack([glitch_world, survey.world_xyz()])
    with_glitches = PointCloud((world - survey.origin).astype(np.float32), survey.origin.copy())
    path = _write(fmt, tmp_path, with_glitches)
    cloud = read_cloud(path)
    assert np.all(np.abs(cloud.origin[:2]) > 5e5), cloud.origin
    error = np.abs(cloud.world_xyz()[10:] - survey.world_xyz()).max()
    assert error < MM, f"{fmt}: {error * 1000:.2f} mm"


@pytest.mark.parametrize("fmt", FORMATS)
def test_iter_chunks_gives_the_points_of_read_cloud(written, fmt):
    whole = read_cloud(written[fmt])
    chunks = list(iter_chunks(written[fmt], chunk_points=6_000))
    assert len(chunks) == 4 and all(len(c) <= 6_000 for c in chunks)
    assert len({tuple(c.origin) for c in chunks}) == 1
    joined = np.concatenate([c.world_xyz() for c in chunks])
    np.testing.assert_allclose(joined, whole.world_xyz(), atol=1e-6, rtol=0)
    np.testing.assert_array_equal(np.concatenate([c.rgb for c in chunks]), whole.rgb)


@pytest.mark.parametrize("fmt", FORMATS)
def test_count_points_from_header(written, survey, fmt):
    expected = None if fmt in ("xyz", "csv", "txt", "pts") else len(survey)
    assert count_points(written[fmt]) == expected


def test_format_is_picked_by_content_not_extension(written, tmp_path):
    renamed = tmp_path / "scan.data.ply"  # a LAS file with a PLY name
    renamed.write_bytes(written["las"].read_bytes())
    assert len(read_cloud(renamed)) == 20_000


def _cube(n_per_face=500, seed=2) -> np.ndarray:
    """Points on the faces of a 2 m cube centred at (0, 0, 1)."""
    rng = np.random.default_rng(seed)
    faces = []
    for axis in range(3):
        for side in (-1.0, 1.0):
            p = rng.uniform(-1, 1, (n_per_face, 3))
            p[:, axis] = side
            faces.append(p)
    return np.concatenate(faces) + [0, 0, 1]


def _rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.mark.parametrize("storage", ["scaled", "spherical"])
def test_e57_two_scans_of_one_cube_land_on_each_other(tmp_path, storage):
    cube = _cube()
    # Station 2 stands at (512 010, 5 412 003, 300) turned 40 degrees: it sees the cube in its own frame.
    station = np.array([512_010.0, 5_412_003.0, 300.0])
    rotation = _rz(np.radians(40))
    world = cube + [512_000.0, 5_412_000.0, 300.0]
    scan2_local = (world - station) @ rotation  # R^T (world - t)
    pose2 = np.eye(4)
    pose2[:3, :3], pose2[:3, 3] = rotation, station
    scan1 = PointCloud(cube, [512_000.0, 5_412_000.0, 300.0])
    scan2 = PointCloud(scan2_local)
    path = tmp_path / "two.e57"
    write_e57(path, [scan1, scan2], poses=[np.eye(4), pose2], storage=storage)
    cloud = read_cloud(path)
    assert len(cloud) == 2 * len(cube)
    np.testing.assert_array_equal(np.bincount(cloud.scan_index), [len(cube), len(cube)])
    a = cloud.world_xyz()[cloud.scan_index == 0]
    b = cloud.world_xyz()[cloud.scan_index == 1]
    assert np.abs(a - world).max() < MM
    assert np.abs(b - world).max() < MM
    # The pose is a quaternion w x y z: (w, 0, 0, z) for a turn about z; reading without it would be off by metres.
    assert np.abs(scan2_local - cube).max() > 1.0


def test_e57_pose_given_as_quaternion_and_translation(tmp_path):
    cube = _cube(100)
    angle = np.radians(90)
    quaternion = (np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2))  # w x y z
    path = tmp_path / "q.e57"
    write_e57(path, [PointCloud(cube)], poses=[(quaternion, (5.0, 0.0, 0.0))])
    cloud = read_cloud(path)
    expected = cube @ _rz(angle).T + [5, 0, 0]
    assert np.abs(cloud.world_xyz() - expected).max() < MM


def test_e57_without_colour_or_intensity(tmp_path):
    path = tmp_path / "bare.e57"
    write_e57(path, PointCloud(_cube(50)))
    cloud = read_cloud(path)
    assert cloud.rgb is None and cloud.intensity is None and len(cloud) == 300


def test_list_of_files_concatenates_with_scan_index(tmp_path, survey):
    a, b = tmp_path / "a.las", tmp_path / "b.ply"
    write_las(a, survey.subset(slice(0, 1000)))
    write_ply(b, survey.subset(slice(1000, 3000)))
    cloud = read_cloud([a, b])
    assert len(cloud) == 3000
    np.testing.assert_array_equal(np.bincount(cloud.scan_index), [1000, 2000])
    assert np.abs(cloud.world_xyz() - survey.world_xyz()[:3000]).max() < MM
    assert len(list(iter_chunks([a, b], 1000))) == 3


def test_ply_big_endian_doubles_with_extra_properties_and_faces(tmp_path):
    xyz = _cube(20)
    n = len(xyz)
    header = (f"ply\nformat binary_big_endian 1.0\ncomment test\nelement vertex {n}\n"
              "property double x\nproperty double y\nproperty double z\nproperty float nx\n"
              "property ushort red\nproperty ushort green\nproperty ushort blue\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.zeros(n, dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("nx", ">f4"),
                             ("r", ">u2"), ("g", ">u2"), ("b", ">u2")])
    rec["x"], rec["y"], rec["z"] = xyz.T
    rec["r"] = 65535
    path = tmp_path / "be.ply"
    path.write_bytes(header.encode() + rec.tobytes() + bytes([3]) + np.array([0, 1, 2], ">i4").tobytes())
    cloud = read_cloud(path)
    assert np.abs(cloud.world_xyz() - xyz).max() < 1e-6
    assert np.all(cloud.rgb[:, 0] == 255) and np.all(cloud.rgb[:, 1] == 0)


def test_text_header_lines_count_line_decimal_comma_and_nan_rows(tmp_path):
    path = tmp_path / "scan.pts"
    rows = ["4", "1,5;2,5;3,5;10;255;0;0", "nan;1;1;5;0;0;0", "4;5;6;7;0;255;0", "1;inf;2;1;0;0;255",
            "7;8;9;11;1;2;3"]
    path.write_text("\n".join(rows) + "\n")
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.world_xyz(), [[1.5, 2.5, 3.5], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(cloud.intensity, [10, 7, 11])
    np.testing.assert_array_equal(cloud.rgb, [[255, 0, 0], [0, 255, 0], [1, 2, 3]])
    assert any("dropped 2 points with NaN/inf coordinates" in w for w in cloud.warnings)


def test_text_named_header_and_tabs_and_millimetres(tmp_path):
    path = tmp_path / "scan.txt"
    path.write_text("// exported\nX\tY\tZ\n1000\t2000\t3000\n-500\t0\t250\n")
    cloud = read_cloud(path, unit_scale=0.001)
    np.testing.assert_allclose(cloud.world_xyz(), [[1, 2, 3], [-0.5, 0, 0.25]], atol=1e-6)
    assert cloud.rgb is None and cloud.intensity is None


def test_text_six_columns_that_are_normals_are_ignored_with_a_warning(tmp_path):
    path = tmp_path / "normals.xyz"
    path.write_text("0 0 0 0.0 -1.0 0.0\n1 1 1 0.5 0.5 0.7071\n")
    cloud = read_cloud(path)
    assert cloud.rgb is None and len(cloud) == 2
    assert any("not colours" in w for w in cloud.warnings)


def test_text_colour_as_floats_0_to_1(tmp_path):
    path = tmp_path / "f.csv"
    path.write_text("x,y,z,r,g,b\n0,0,0,1.0,0.5,0.0\n1,1,1,0.2,0.2,0.2\n")
    np.testing.assert_array_equal(read_cloud(path).rgb, [[255, 128, 0], [51, 51, 51]])


def test_with_colour_false_skips_colour(written):
    assert read_cloud(written["las"], with_colour=False).rgb is None


def test_lzf_overlapping_back_reference():
    # literal "ab", then a back-reference of 6 bytes from 2 bytes back: "abababab"
    stream = bytes([1]) + b"ab" + bytes([(6 - 2) << 5, 1])
    assert lzf_decompress(stream, 8) == b"abababab"


@pytest.mark.skipif(not REAL.exists(), reason="shared real data not present")
@pytest.mark.parametrize("name,count", [("room_scan1.pcd", 112_586), ("room_scan2.pcd", None)])
def test_real_pcd_binary_compressed_scans(name, count):
    import time

    start = time.perf_counter()
    cloud = read_cloud(REAL / name)
    seconds = time.perf_counter() - start
    assert seconds < 0.5
    if count is not None:
        assert len(cloud) == count
    assert len(cloud) == count_points(REAL / name) > 100_000
    z = cloud.xyz[:, 2]
    floor, ceiling = np.percentile(z, [1, 99])
    assert -1.45 < floor < -1.15, floor
    assert 1.55 < ceiling < 1.85, ceiling
    # floor and ceiling are dense horizontal bands: many more points than a 12 cm band at desk height
    band = lambda centre: np.mean(np.abs(z - centre) < 0.06)  # noqa: E731
    assert band(-1.3) > 0.05 and band(1.7) > 0.15 and band(0.2) < 0.03

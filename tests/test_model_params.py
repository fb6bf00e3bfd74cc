"""The data model round-trips through JSON; params reject bad keys and values by name."""
import json

import numpy as np
import pytest

from cloud2ifc.engine.model import Building, Opening, PointCloud, Slab, Space, Storey, Wall, write_atomically
from cloud2ifc.engine.params import (GROUPS, ORDERED_PAIRS, Params, ParamsError, check_params,
                                     check_params_for_extent, describe)


def _building() -> Building:
    return Building(
        name="Test", origin=[512345.678, 5412345.678, 250.125],
        storeys=[Storey(id="S0", name="Storey 0", elevation=0.0, height=2.8, wall_band_bottom_m=1.2,
                        wall_band_top_m=2.5, confidence=0.9, point_support=1000)],
        slabs=[Slab(id="B0", kind="floor", top_z=0.0, thickness=0.25, outline=[[0, 0], [10, 0], [10, 8], [0, 8]],
                    storey_id="S0", assumed=["thickness"])],
        walls=[Wall(id="W0", storey_id="S0", start=[0.1, 0.2], end=[9.9, 0.2], thickness=0.3, height=2.8,
                    is_external=True, confidence=0.75, point_support=12345)],
        openings=[Opening(id="O0", wall_id="W0", kind="window", u_start_m=1.5, width_m=1.2, height_m=1.4,
                          sill_m=0.9)],
        spaces=[Space(id="R0", storey_id="S0", name="Room 0.1", outline=[[0, 0], [4, 0], [4, 3]], area_m2=6.0)],
        params=Params().to_dict(), warnings=["no ceiling found"])


def test_building_json_round_trip_is_lossless():
    b = _building()
    again = Building.from_json(b.to_json())
    assert again == b
    assert again.origin[0] == 512345.678
    assert again.opening_bottom_z(again.openings[0]) == pytest.approx(0.9)


def test_point_cloud_keeps_survey_millimetres_via_origin():
    world = np.array([[512345.678, 5412345.679, 250.001], [512350.001, 5412340.002, 253.5]])
    origin = np.floor(world.min(axis=0))
    cloud = PointCloud(world - origin, origin)
    assert cloud.xyz.dtype == np.float32
    assert np.abs(cloud.world_xyz() - world).max() < 1e-4
    with pytest.raises(ValueError, match="intensity"):
        PointCloud(np.zeros((3, 3)), intensity=np.zeros(2))


def test_params_toml_round_trip_and_defaults_file(tmp_path):
    from cloud2ifc.engine import RESOURCES
    p = Params()
    p.walls.min_length_m = 0.75
    path = tmp_path / "p.toml"
    p.to_toml(str(path))
    assert Params.from_toml(str(path)) == p
    assert Params.from_toml(str(RESOURCES / "default_params.toml")) == Params()


@pytest.mark.parametrize("text, key", [
    ("[walls]\nmin_lenght_m = 1\n", "walls.min_lenght_m"),
    ("[wals]\nmin_length_m = 1\n", "wals"),
    ("[walls]\nmin_length_m = -3\n", "walls.min_length_m"),
    ("[walls]\nmin_length_m = \"long\"\n", "walls.min_length_m"),
    ("[io]\nchunk_points = 2.5e5\n", None),
    ("[spaces]\nenabled = 1\n", "spaces.enabled"),
])
def test_params_errors_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    if key is None:  # a whole number written as a float is accepted
        assert Params.from_toml(str(path)).io.chunk_points == 250000
        return
    with pytest.raises(ParamsError) as err:
        Params.from_toml(str(path))
    assert key in str(err.value) and str(path) in str(err.value)


def test_params_not_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[walls\n")
    with pytest.raises(ParamsError, match="broken.toml"):
        Params.from_toml(str(path))


def test_every_param_has_unit_doc_and_a_valid_default():
    for group in GROUPS:
        for spec in describe(group):
            assert spec["doc"], f"{group}.{spec['name']} has no description"
            lo, hi = spec["min"], spec["max"]
            if isinstance(spec["default"], (int, float)) and not isinstance(spec["default"], bool):
                assert lo is None or spec["default"] >= lo, f"{group}.{spec['name']}"
                assert hi is None or spec["default"] <= hi, f"{group}.{spec['name']}"


def test_write_atomically_leaves_old_file_on_failure(tmp_path):
    path = tmp_path / "out.json"
    write_atomically(path, "old")

    class Boom:
        def encode(self, *_):
            raise RuntimeError("disk full")
    with pytest.raises(Exception):
        write_atomically(path, Boom())
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    json.loads(Building().to_json())


@pytest.mark.parametrize("group, key, value", [
    ("plan", "cell_m", float("nan")), ("slabs", "z_bin_m", float("nan")), ("elevation", "cell_m", float("nan")),
    ("project", "site_elevation_m", float("inf")), ("preprocess", "voxel_m", float("nan")),
    ("io", "jobs", float("nan")), ("io", "chunk_points", float("-inf")),
])
def test_nan_and_inf_are_refused_with_key_and_value(group, key, value):
    with pytest.raises(ParamsError) as err:
        Params.from_dict({group: {key: value}})
    message = str(err.value)
    assert f"{group}.{key} = {value}" in message and "finite" in message


@pytest.mark.parametrize("group, low, high", ORDERED_PAIRS)
def test_a_lower_limit_above_its_upper_limit_is_refused(group, low, high):
    params = Params()
    defaults = getattr(params, group)
    setattr(defaults, low, getattr(defaults, high) + 0.01)
    with pytest.raises(ParamsError) as err:
        check_params(params, "p.toml")
    assert f"{group}.{low}" in str(err.value) and f"{group}.{high}" in str(err.value)
    check_params(Params())   # the defaults are consistent


def test_crossed_limits_in_a_file_name_the_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[storeys]\nmin_height_m = 6.0\nmax_height_m = 3.0\n")
    with pytest.raises(ParamsError, match=r"p.toml: storeys.min_height_m = 6.0 is above storeys.max_height_m = 3.0"):
        Params.from_toml(str(path))


def test_a_thinning_voxel_finer_than_a_millimetre_is_refused():
    params = Params()
    params.preprocess.voxel_m = 1e-12
    with pytest.raises(ParamsError, match="preprocess.voxel_m = 1e-12"):
        check_params(params)
    params.preprocess.voxel_m = 0.0    # 0: keep every point
    check_params(params)


def test_rasters_too_large_for_the_clouds_extent_are_refused():
    params = Params()
    check_params_for_extent(params, [60.0, 40.0, 12.0], memory_bytes=2**33)   # a building: fine
    with pytest.raises(ParamsError, match=r"plan_cell_m = 0.1 m is too small .* 1e\+07 x 1e\+07"):
        check_params_for_extent(params, [1e7, 1e7, 10.0], memory_bytes=2**33)  # unit_scale 1e6 on a 10 m scan
    params.elevation.cell_m = 0.005
    with pytest.raises(ParamsError, match="elevation.cell_m = 0.005"):
        check_params_for_extent(params, [3000.0, 1.0, 3000.0], memory_bytes=2**33)
    params = Params()
    params.preprocess.voxel_m = 0.001
    with pytest.raises(ParamsError, match="preprocess.voxel_m"):
        check_params_for_extent(params, [1e4, 1e4, 1e4], memory_bytes=2**60)


def test_params_file_that_is_a_folder_or_not_utf8(tmp_path):
    with pytest.raises(ParamsError, match="is a folder"):
        Params.from_toml(str(tmp_path))
    path = tmp_path / "latin1.toml"
    path.write_bytes("[project]\nproject_name = \"Müller\"\n".encode("latin-1"))
    with pytest.raises(ParamsError, match="latin1.toml: .*UTF-8"):
        Params.from_toml(str(path))


def test_write_atomically_writes_through_a_symlink(tmp_path):
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_atomically(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_write_atomically_fits_the_temporary_name_in_255_bytes(tmp_path):
    path = tmp_path / ("é" * 120 + ".json")     # 244 bytes in UTF-8: legal
    write_atomically(path, "data")
    assert path.read_text() == "data"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]

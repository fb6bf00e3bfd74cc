"""The data model round-trips through JSON; params reject bad keys and values by name."""
import json

import numpy as np
import pytest

from cloud2ifc.engine.model import Building, Opening, PointCloud, Slab, Space, Storey, Wall, write_atomically
from cloud2ifc.engine.params import GROUPS, Params, ParamsError, describe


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

"""A .c2i project file that is damaged, hand-edited or hostile opens as one InputError naming the file
and the field, never as a traceback or a half-open project; sources survive moving the project."""
from __future__ import annotations

import copy
import io
import json
import os
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.model import Building, Opening, Slab, Space, Storey, Wall
from cloud2ifc.engine.pipeline import PipelineState
from cloud2ifc.engine.products import ScanFrame
from cloud2ifc.engine.edits import exportable_building
from cloud2ifc.engine.project import Project


def _project(source: str = "/scans/house.las") -> Project:
    building = Building(
        origin=[512000.0, 5412000.0, 250.0],
        storeys=[Storey(id="S0", name="Storey 0", elevation=0.0, height=2.8)],
        slabs=[Slab(id="B0", kind="floor", top_z=0.0, thickness=0.25, outline=[[0, 0], [8, 0], [8, 6]], storey_id="S0")],
        walls=[Wall(id="W0", storey_id="S0", start=[0.0, 0.0], end=[8.0, 0.0], thickness=0.3, height=2.8)],
        openings=[Opening(id="O0", wall_id="W0", kind="door", u_start_m=1.0, width_m=0.9, height_m=2.0)],
        spaces=[Space(id="R0", storey_id="S0", name="Room", outline=[[0, 0], [8, 0], [8, 6]], area_m2=24.0)])
    state = PipelineState(sources=[source], building=building, origin=np.array(building.origin))
    state.products = {"frame": ScanFrame(np.eye(3), 12.5)}
    state.diagnostics = {"plan": {"density": np.arange(12.0).reshape(3, 4)}}
    state.completed = ["read", "preprocess"]
    project = Project()
    project.state = state
    project.set_field("W0", "thickness", 0.25)
    return project


@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "house.c2i"
    _project().save(str(path))
    return path


def _doc(path) -> dict:
    return json.loads(path.read_text())


def _write(path, doc) -> None:
    path.write_text(json.dumps(doc))


def _refused(path, *words) -> str:
    with pytest.raises(InputError) as info:
        Project.load(str(path))
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    for word in words:
        assert word in message, message
    return message


def test_a_saved_project_opens_whole(saved):
    project = Project.load(str(saved))
    assert project.building.walls[0].thickness == 0.25
    assert project.products["frame"].dominant_direction_deg == 12.5
    assert project.diagnostics["plan"]["density"].shape == (3, 4)


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.update(edits=[1, 2]), ["field edits", "object"]),
    (lambda d: d.update(building="a house"), ["field building", "object"]),
    (lambda d: d.update(sources=5), ["field sources", "list"]),
    (lambda d: d.update(origin=[float("nan"), 0.0, 0.0]), ["field origin[0]", "finite"]),
    (lambda d: d["building"].update(origin=[0.0, 0.0]), ["field building.origin", "3 numbers"]),
    (lambda d: d["building"]["walls"][0].pop("start"), ["field building.walls[0]", "missing start"]),
    (lambda d: d["building"]["walls"][0].update(thickness="thick"), ["building.walls[0].thickness", "number"]),
    (lambda d: d["building"]["walls"][0].update(height=float("inf")), ["building.walls[0].height", "finite"]),
    (lambda d: d["building"]["walls"][0].update(colour="red"), ["building.walls[0]", "colour"]),
    (lambda d: d["building"]["openings"][0].update(wall_id="W9"), ["building.openings[0].wall_id", "W9"]),
    (lambda d: d["building"]["openings"][0].update(kind="hatch"), ["building.openings[0].kind", "hatch"]),
    (lambda d: d["building"]["storeys"].append(d["building"]["storeys"][0]), ["building.storeys[1].id", "twice"]),
    (lambda d: d["edits"]["overrides"]["W0"].update(thickness=[1]), ["edits.overrides['W0'].thickness"]),
    (lambda d: d["edits"]["overrides"]["W0"].update(nonsense=1), ["edits.overrides['W0'].nonsense"]),
    (lambda d: d["edits"]["anchors"]["W0"].pop("base_z"), ["edits.anchors['W0']", "base_z"]),
    (lambda d: d["edits"].update(added={"U1": {"kind": "wall", "data": {"id": "U1"}}}), ["edits.added['U1'].data"]),
    (lambda d: d["params"].update(walls={"min_length_m": float("nan")}), ["field params", "walls.min_length_m"]),
    (lambda d: d["params"].update(storeys={"min_height_m": 6.0, "max_height_m": 3.0}), ["storeys.min_height_m"]),
    (lambda d: d.update(version="2"), ["field version"]),
    (lambda d: d.update(timings={"read": "slow"}), ["field timings['read']"]),
    (lambda d: d["products"].update(frame={"__type__": "ScanFrame", "levelling": 1}), ["field products"]),
])
def test_a_tampered_project_names_the_file_and_the_field(saved, edit, words):
    doc = _doc(saved)
    edit(doc)
    _write(saved, doc)
    _refused(saved, *words)


def test_deep_nesting_is_refused(saved):
    doc = _doc(saved)
    saved.write_text('{"format": "cloud2ifc-project", "edits": ' + "[" * 100_000 + "]" * 100_000 + "}")
    _refused(saved, "nested")
    doc["products"] = {"frame": json.loads("[" * 900 + "]" * 900)}   # parses; decoding it must not overflow
    _write(saved, doc)
    try:
        Project.load(str(saved))
    except InputError as err:
        assert str(err).startswith(str(saved))


def test_a_folder_or_a_binary_file_is_refused(tmp_path):
    _refused(tmp_path, "folder")
    binary = tmp_path / "x.c2i"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    _refused(binary, "not a cloud2ifc project")


@pytest.mark.parametrize("name", ["../elsewhere.npz", "/etc/passwd", "sub/house.c2i.npz", ".."])
def test_the_sidecar_must_lie_beside_the_project(saved, name):
    doc = _doc(saved)
    doc["diagnostics_file"] = name
    _write(saved, doc)
    _refused(saved, "diagnostics_file", "beside the project")


def test_a_damaged_sidecar_names_the_sidecar(saved):
    sidecar = saved.parent / (saved.name + ".npz")
    sidecar.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match=f"^{sidecar}: damaged project sidecar"):
        Project.load(str(saved))


def test_a_sidecar_that_expands_beyond_memory_is_refused_before_decompressing(saved, monkeypatch):
    from cloud2ifc.engine.core import memory
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{"d.plan.density": np.zeros((4096, 4096))})   # 134 MB in 130 kB
    sidecar = saved.parent / (saved.name + ".npz")
    sidecar.write_bytes(buffer.getvalue())
    assert os.path.getsize(sidecar) < 1_000_000
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: 100_000_000)
    with pytest.raises(InputError, match=f"^{sidecar}: the project's arrays would take 0.134 GB"):
        Project.load(str(saved))


def test_only_the_arrays_the_project_refers_to_are_decompressed(saved):
    sidecar = saved.parent / (saved.name + ".npz")
    with zipfile.ZipFile(sidecar, "a") as archive:   # a stowaway array nobody refers to, and corrupt
        archive.writestr("junk.npy", b"\x93NUMPY garbage")
    assert Project.load(str(saved)).diagnostics["plan"]["density"].shape == (3, 4)


def test_sources_are_stored_absolute_and_relative_and_found_after_moving(tmp_path, monkeypatch):
    folder = tmp_path / "job"
    folder.mkdir()
    scan = folder / "scans" / "house.las"
    scan.parent.mkdir()
    scan.write_bytes(b"LASF")
    monkeypatch.chdir(folder)
    project = _project(source="scans/house.las")     # given relative, as on a command line
    project.save(str(folder / "house.c2i"))
    doc = _doc(folder / "house.c2i")
    assert doc["sources"] == [str(scan)] and doc["sources_relative"] == ["scans/house.las"]
    monkeypatch.chdir(tmp_path)
    assert Project.load(str(folder / "house.c2i")).sources == [str(scan)]
    moved = tmp_path / "moved"
    folder.rename(moved)                              # the absolute path is gone: the relative one is found
    assert Project.load(str(moved / "house.c2i")).sources == [str(moved / "scans" / "house.las")]


def test_an_older_project_with_a_relative_source_resolves_it_from_the_project_folder(saved, tmp_path, monkeypatch):
    doc = _doc(saved)
    doc["sources"] = ["house.las"]
    del doc["sources_relative"]
    _write(saved, doc)
    monkeypatch.chdir("/")
    assert Project.load(str(saved)).sources == [str(tmp_path / "house.las")]


# -- fuzz ------------------------------------------------------------------------------------------
_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
                     max_leaves=8)
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _paths(value, prefix=()):
    """Every key path into a JSON value."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, prefix + (key,))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _paths(item, prefix + (index,))


def _outcome(path) -> None:
    """Loading gives a usable Project or an InputError naming the file; anything else fails."""
    try:
        project = Project.load(str(path))
    except InputError as err:
        assert str(err).startswith(str(path)) and "\n" not in str(err)
        return
    if project.building is not None:
        exportable_building(project.building)
        for opening in project.building.openings:
            project.building.wall(opening.wall_id)
        project.adopt_state(project.state)


@pytest.fixture(scope="module")
def seed(tmp_path_factory):
    path = tmp_path_factory.mktemp("seed") / "house.c2i"
    _project().save(str(path))
    return _doc(path), (path.parent / (path.name + ".npz")).read_bytes()


@FUZZ
@given(data=st.data())
def test_fuzz_project_files_with_replaced_values(tmp_path, seed, data):
    doc, sidecar = copy.deepcopy(seed[0]), seed[1]
    paths = [p for p in _paths(doc) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(paths))
        parent = doc
        try:
            for key in where[:-1]:
                parent = parent[key]
            parent[where[-1]] = data.draw(_JSON)
        except (KeyError, IndexError, TypeError):
            continue   # an earlier replacement removed this path
    path = tmp_path / "fuzz.c2i"
    path.write_text(json.dumps(doc))
    (tmp_path / "fuzz.c2i.npz").write_bytes(sidecar)
    _outcome(path)


@FUZZ
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=6),
       in_sidecar=st.booleans())
def test_fuzz_project_files_with_mutated_bytes(tmp_path, seed, cut, flips, in_sidecar):
    text, sidecar = bytearray(json.dumps(seed[0]).encode()), bytearray(seed[1])
    target = sidecar if in_sidecar else text
    for where, value in flips:
        target[int(where * (len(target) - 1))] = value
    if cut < 0.9:
        del target[max(1, int(cut * len(target))):]
    path = tmp_path / "house.c2i"
    path.write_bytes(bytes(text))
    (tmp_path / "house.c2i.npz").write_bytes(bytes(sidecar))
    _outcome(path)


def test_a_sidecar_array_whose_header_claims_more_than_it_stores_is_refused(saved):
    sidecar = saved.parent / (saved.name + ".npz")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    with zipfile.ZipFile(sidecar, "w") as archive:
        archive.writestr("d.plan.density.npy", header.getvalue() + b"\0" * 64)
    with pytest.raises(InputError, match=f"^{sidecar}: array d.plan.density: its header"):
        Project.load(str(saved))


def test_the_last_runs_params_are_checked_too(saved):
    doc = _doc(saved)
    doc["building"]["params"] = {"plan": {"cell_m": "fine"}}
    _write(saved, doc)
    _refused(saved, "field building.params", "plan.cell_m")


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["products"].update(frame={"levelling_rotation": 1}), ["field products.frame", "ScanFrame"]),
    (lambda d: d["products"]["frame"].update(dominant_direction_deg="north"), ["products.frame.dominant_direction_deg"]),
    (lambda d: d["products"].update(plan_rasters={"S0": {"__type__": "PlanRaster", "storey_id": "S0", "density": None,
                                                       "mask": None, "grid": {"__type__": "Grid", "x0": 0, "y0": 0,
                                                                              "cell_m": 0.0, "rows": 2, "cols": 2}}}),
     ["products.plan_rasters.S0.grid", "positive cell"]),
])
def test_products_of_the_wrong_type_or_shape_are_refused(saved, edit, words):
    doc = _doc(saved)
    edit(doc)
    _write(saved, doc)
    _refused(saved, *words)

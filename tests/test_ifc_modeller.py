"""The IFC a modeller keeps (issue 13): project identity, levels at +-0.00, plans square to the
axes, types by size, standard property sets, materials with colours, real dates, readable files."""
from __future__ import annotations

import math
import os
import shutil
import stat

import numpy as np
import pytest

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element

from cloud2ifc.engine import cli
from cloud2ifc.engine.ifc import validate_ifc, write_ifc
from cloud2ifc.engine.ifc.write import build_model
from cloud2ifc.engine.model import Building, Opening, Storey, Wall

from shared_data import REAL_SCANS
from test_ifc import SURVEY_ORIGIN, box_building, project_params, synthetic_truth

ROOM_SCANS = [REAL_SCANS / "room_scan1.pcd", REAL_SCANS / "room_scan2.pcd"]
needs_real_scans = pytest.mark.skipif(not all(p.exists() for p in ROOM_SCANS), reason="real scans not available")
STAMP = 1_765_000_000  # 2025-12-06


def _guids(path) -> set[str]:
    return {e.GlobalId for e in ifcopenshell.open(str(path)).by_type("IfcRoot")}


@pytest.fixture(scope="module")
def room_exports(tmp_path_factory):
    """Each real room scan copied (mtime STAMP) and exported by the command line; scan 1 twice,
    from two folders, to two file names of the same name."""
    folder = tmp_path_factory.mktemp("rooms")
    paths = []
    for scan, run, stamp in [(ROOM_SCANS[0], "a", STAMP), (ROOM_SCANS[1], "a", STAMP + 60), (ROOM_SCANS[0], "b", STAMP)]:
        (folder / run).mkdir(exist_ok=True)
        copy = folder / run / scan.name
        shutil.copyfile(scan, copy)
        os.utime(copy, (stamp, stamp))
        out = folder / run / f"{scan.stem}.ifc"
        assert cli.main([str(copy), "-o", str(out), "--quiet"]) == 0
        paths.append(out)
    return paths


@needs_real_scans
def test_two_real_scans_share_no_globalid_and_a_rerun_keeps_every_byte(room_exports):
    first, second, again = room_exports
    assert not _guids(first) & _guids(second)  # federated in one BIM tool: nothing merges
    assert first.read_bytes() == again.read_bytes()  # the same scan elsewhere: same GlobalIds, same bytes


@needs_real_scans
def test_scanner_frame_scan_has_no_map_conversion_no_null_island_and_a_real_date(room_exports):
    model = ifcopenshell.open(str(room_exports[0]))
    assert len(model.by_type("IfcMapConversion")) == 0 and len(model.by_type("IfcProjectedCRS")) == 0
    site = model.by_type("IfcSite")[0]
    assert site.RefLatitude is None and site.RefLongitude is None
    assert [s.Elevation for s in model.by_type("IfcBuildingStorey")] == [0.0]
    assert model.header.file_name.time_stamp == "2025-12-06T05:46:40"  # the input's modification time
    history = model.by_type("IfcOwnerHistory")[0]
    assert history.CreationDate == history.LastModifiedDate == STAMP
    assert validate_ifc(model) == []
    mode = stat.S_IMODE(room_exports[0].stat().st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


@pytest.fixture(scope="module")
def demo_export(tmp_path_factory):
    """The demo scan exported by the command line with --project-uid and SOURCE_DATE_EPOCH set."""
    out = tmp_path_factory.mktemp("demo") / "demo.ifc"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SOURCE_DATE_EPOCH", "1700000000")
        assert cli.main(["--demo", "-o", str(out), "--quiet", "--project-uid", "site-42"]) == 0
    return ifcopenshell.open(str(out))


def test_cli_project_uid_flag_and_source_date_epoch(demo_export):
    """--project-uid names the identity; SOURCE_DATE_EPOCH overrides the inputs' date."""
    from cloud2ifc.engine.ifc.guids import GuidSource, project_identity
    model = demo_export
    assert model.by_type("IfcProject")[0].GlobalId == GuidSource(project_identity("site-42", "", (0, 0, 0)))("IfcProject")
    assert model.header.file_name.time_stamp == "2023-11-14T22:13:20"
    assert model.by_type("IfcOwnerHistory")[0].CreationDate == 1700000000


def test_demo_passes_the_stricter_ids_with_types_no_more_than_sizes(demo_export):
    ids_module = pytest.importorskip("ifctester.ids")
    from cloud2ifc.engine import RESOURCES
    model = demo_export
    ids = ids_module.open(str(RESOURCES / "cloud2ifc.ids"), validate=True)
    ids.validate(model)
    assert [s.name for s in ids.specifications if not s.status] == []
    assert validate_ifc(model) == []
    for ifc_class, type_class in (("IfcDoor", "IfcDoorType"), ("IfcWindow", "IfcWindowType")):
        sizes = {(round(e.OverallWidth, 3), round(e.OverallHeight, 3)) for e in model.by_type(ifc_class)}
        assert len(model.by_type(type_class)) == len(sizes)
        assert all(e.IsTypedBy[0].RelatingType.Name == e.ObjectType for e in model.by_type(ifc_class))
    assert min(s.Elevation for s in model.by_type("IfcBuildingStorey")) == 0.0
    assert all(len(outline) == 4 for outline in _slab_outlines(model).values())  # the demo is rectangular


def test_content_uid_follows_the_content_not_the_name_or_order(tmp_path):
    from cloud2ifc.engine.ifc.guids import content_uid
    big = np.random.default_rng(0).bytes(3 << 20)
    (tmp_path / "a.bin").write_bytes(big)
    (tmp_path / "copy.bin").write_bytes(big)
    (tmp_path / "b.bin").write_bytes(big[:-1] + b"x")  # differs in the last byte only
    (tmp_path / "c.bin").write_bytes(b"small")
    assert content_uid([tmp_path / "a.bin"]) == content_uid([tmp_path / "copy.bin"])
    assert content_uid([tmp_path / "a.bin"]) != content_uid([tmp_path / "b.bin"])
    assert content_uid([tmp_path / "a.bin", tmp_path / "c.bin"]) == content_uid([tmp_path / "c.bin", tmp_path / "a.bin"])
    assert content_uid([tmp_path / "a.bin", tmp_path / "c.bin"]) != content_uid([tmp_path / "a.bin"])


def test_a_project_keeps_its_own_uid(tmp_path):
    from cloud2ifc.engine.project import Project
    one, two = Project(), Project()
    assert one.params.project.project_uid and one.params.project.project_uid != two.params.project.project_uid
    one.save(str(tmp_path / "p.c2i"))
    assert Project.load(str(tmp_path / "p.c2i")).params.project.project_uid == one.params.project.project_uid


def test_files_are_written_with_the_users_umask(tmp_path):
    from cloud2ifc.engine.model import write_atomically
    path = tmp_path / "m.ifc"
    old = os.umask(0o022)
    try:
        write_ifc(box_building(n_storeys=1), path)
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        write_atomically(path, "replaced")  # a replaced file too
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o077)
        write_atomically(path, "private")
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)


# -- levels and axes ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def rotated_survey():
    """The simulator's building, rotated 23 degrees, with a non-orthogonal wall, at survey coordinates."""
    building = synthetic_truth(seed=1, rotation_deg=23.0, survey_offset=SURVEY_ORIGIN, non_orthogonal_wall=True)
    return building, build_model(building, project_params())


def _axis_direction(ifc_wall):
    x_axis = ifc_wall.ObjectPlacement.RelativePlacement.RefDirection
    return (1.0, 0.0) if x_axis is None else x_axis.DirectionRatios[:2]


def test_rotated_building_is_square_to_the_axes_and_the_map_keeps_its_orientation(rotated_survey):
    building, model = rotated_survey
    ifc_walls = {w.Name: w for w in model.by_type("IfcWall")}
    for wall in building.walls:  # along x or along y, but for the non-orthogonal walls
        angle = math.degrees(math.atan2(wall.direction[1], wall.direction[0]))
        orthogonal = abs((angle - 23.0 + 45.0) % 90.0 - 45.0) < 1e-6
        assert (np.abs(_axis_direction(ifc_walls[wall.id])).min() < 1e-9) == orthogonal, wall.id
    assert sum(np.abs(_axis_direction(w)).min() >= 1e-9 for w in ifc_walls.values()) == 2
    conversion = model.by_type("IfcMapConversion")[0]
    angle = math.degrees(math.atan2(conversion.XAxisOrdinate, conversion.XAxisAbscissa))
    assert angle % 90 == pytest.approx(23.0, abs=1e-6)
    north = conversion.SourceCRS.TrueNorth.DirectionRatios
    assert north == pytest.approx((math.sin(math.radians(angle)), math.cos(math.radians(angle))))
    # a wall corner lands at its survey coordinates through the map conversion
    wall = building.walls[0]
    ifc_wall = next(w for w in model.by_type("IfcWall") if w.Name == wall.id)
    start = ifc_wall.ObjectPlacement.RelativePlacement.Location.Coordinates[:2]  # storeys sit at x = y = 0
    c, s = conversion.XAxisAbscissa, conversion.XAxisOrdinate
    east_north = (conversion.Eastings + c * start[0] - s * start[1], conversion.Northings + s * start[0] + c * start[1])
    assert east_north == pytest.approx((SURVEY_ORIGIN[0] + wall.start[0], SURVEY_ORIGIN[1] + wall.start[1]), abs=1e-6)


def test_levels_start_at_zero_in_whole_millimetres(rotated_survey):
    building, model = rotated_survey
    elevations = sorted(s.Elevation for s in model.by_type("IfcBuildingStorey"))
    assert elevations[0] == 0.0
    assert all(e == round(e, 3) for e in elevations)
    truth = sorted(s.elevation for s in building.storeys)
    assert np.allclose(np.array(elevations), np.array(truth) - truth[0], atol=0.0005)
    conversion = model.by_type("IfcMapConversion")[0]
    assert conversion.OrthogonalHeight == pytest.approx(SURVEY_ORIGIN[2] + truth[0], abs=0.0005)
    assert model.by_type("IfcSite")[0].RefLatitude is not None  # given in the project properties


# -- types, property sets, materials ---------------------------------------------------------------

def _mixed_sizes() -> Building:
    """One storey, 0.238 and 0.242 m walls (one 240 mm type) and a 0.113 m one, doors of 0.89 and
    0.91 m in the thick walls, of 0.80 and 0.90 m in the thin one."""
    b = Building(name="Sizes")
    b.storeys = [Storey(id="s", elevation=0.0, height=2.8)]
    b.walls = [Wall(id="a", storey_id="s", start=[0, 0], end=[6, 0], thickness=0.238, height=2.8),
               Wall(id="b", storey_id="s", start=[6, 0], end=[6, 5], thickness=0.242, height=2.8),
               Wall(id="c", storey_id="s", start=[0, 2], end=[5.8, 2], thickness=0.113, height=2.8)]
    b.openings = [Opening(id="d1", wall_id="a", kind="door", u_start_m=0.5, width_m=0.89, height_m=2.09),
                  Opening(id="d2", wall_id="b", kind="door", u_start_m=0.5, width_m=0.91, height_m=2.11),
                  Opening(id="d3", wall_id="c", kind="door", u_start_m=2.0, width_m=0.80, height_m=2.10),
                  Opening(id="d4", wall_id="c", kind="door", u_start_m=4.0, width_m=0.90, height_m=2.10),
                  Opening(id="w1", wall_id="a", kind="window", u_start_m=3.0, width_m=1.2, height_m=1.2, sill_m=0.9)]
    return b


def test_types_per_rounded_thickness_and_per_size(tmp_path):
    model = write_ifc(_mixed_sizes(), tmp_path / "sizes.ifc")
    assert validate_ifc(model) == []
    assert sorted(t.Name for t in model.by_type("IfcWallType")) == ["Wall 115 mm", "Wall 240 mm"]
    for ifc_wall in model.by_type("IfcWall"):
        usage = ifcopenshell.util.element.get_material(ifc_wall, should_skip_usage=False)
        layers = sum(layer.LayerThickness for layer in usage.ForLayerSet.MaterialLayers)
        qto = ifcopenshell.util.element.get_pset(ifc_wall, "Qto_WallBaseQuantities")
        body = next(r for r in ifc_wall.Representation.Representations if r.RepresentationIdentifier == "Body")
        ys = [p.Coordinates[1] for p in body.Items[0].SweptArea.OuterCurve.Points]
        assert layers == qto["Width"] == max(ys) - min(ys)  # exactly: one rounding everywhere
        assert ifc_wall.IsTypedBy[0].RelatingType.Name == f"Wall {round(layers * 1000)} mm"
    doors = {d.Name: d for d in model.by_type("IfcDoor")}
    assert sorted(t.Name for t in model.by_type("IfcDoorType")) == ["Door 800 x 2100", "Door 900 x 2100"]
    assert doors["d1"].IsTypedBy[0].RelatingType == doors["d2"].IsTypedBy[0].RelatingType
    assert (doors["d1"].OverallWidth, doors["d2"].OverallWidth) == (0.9, 0.9)
    detection = ifcopenshell.util.element.get_pset(doors["d1"], "Cloud2IFC_Detection")
    assert detection["MeasuredWidth"] == pytest.approx(0.89)  # what the scan showed is kept
    assert "operation_type" in detection["AssumedValues"]
    door_type = doors["d1"].IsTypedBy[0].RelatingType
    assert len(door_type.RepresentationMaps) == 2  # one body per host wall depth: 240 and 115 mm
    assert doors["d4"].IsTypedBy[0].RelatingType == door_type


def test_standard_property_sets_and_styled_materials():
    building = box_building()
    model = build_model(building, project_params())
    get = ifcopenshell.util.element.get_pset
    for ifc_class, pset in (("IfcWall", "Pset_WallCommon"), ("IfcDoor", "Pset_DoorCommon"),
                            ("IfcWindow", "Pset_WindowCommon"), ("IfcSpace", "Pset_SpaceCommon"),
                            ("IfcSlab", "Pset_SlabCommon")):
        for element in model.by_type(ifc_class):
            assert isinstance((get(element, pset) or {}).get("IsExternal"), bool), (ifc_class, element.Name)
    doors = {d.Name: d for d in model.by_type("IfcDoor")}
    assert get(doors["s0-front"], "Pset_DoorCommon")["IsExternal"] is True
    assert get(doors["s0-d0"], "Pset_DoorCommon")["IsExternal"] is False
    slabs = {s.Name: s for s in model.by_type("IfcSlab")}
    assert [slabs[n].PredefinedType for n in ("slab0", "slab1", "roof")] == ["BASESLAB", "FLOOR", "ROOF"]
    assert [get(slabs[n], "Pset_SlabCommon")["IsExternal"] for n in ("slab0", "slab1", "roof")] == [True, False, True]
    for element in model.by_type("IfcWall") + model.by_type("IfcSlab") + model.by_type("IfcDoor") + \
            model.by_type("IfcWindow"):
        material = ifcopenshell.util.element.get_material(element, should_skip_usage=True)
        materials = [material] if material.is_a("IfcMaterial") else \
            [layer.Material for layer in material.MaterialLayers]
        for m in materials:
            styled = [item for rep in m.HasRepresentation for r in rep.Representations for item in r.Items]
            assert styled and styled[0].Styles[0].is_a("IfcSurfaceStyle"), (element.Name, m.Name)
    for space in model.by_type("IfcSpace"):
        body = space.Representation.Representations[0]
        assert body.Items[0].StyledByItem, space.Name
    layers = {layer.Name: layer for layer in model.by_type("IfcPresentationLayerAssignment")}
    assert sorted(layers) == ["Doors", "Openings", "Slabs", "Spaces", "Walls", "Windows"]
    for wall in model.by_type("IfcWall"):
        assert all(r.LayerAssignments[0] == layers["Walls"] for r in wall.Representation.Representations)


def test_type_level_property_sets_are_shared_and_can_be_unshared():
    """Walls (doors, windows, slabs) of one type and the same IsExternal share one common property
    set, as authoring tools do; each still reads its own values, and unsharing gives one wall its
    own copy to edit without touching the others."""
    import ifcopenshell.api.pset
    model = build_model(box_building(), project_params())
    get = ifcopenshell.util.element.get_pset
    for ifc_class, pset_name in (("IfcWall", "Pset_WallCommon"), ("IfcDoor", "Pset_DoorCommon"),
                                 ("IfcWindow", "Pset_WindowCommon"), ("IfcSlab", "Pset_SlabCommon")):
        elements = model.by_type(ifc_class)
        groups = {(e.IsTypedBy[0].RelatingType.Name, get(e, pset_name)["IsExternal"]) for e in elements}
        psets = [p for p in model.by_type("IfcPropertySet") if p.Name == pset_name]
        assert len(psets) == len(groups) < len(elements) or ifc_class == "IfcSlab", ifc_class
        for element in elements:
            assert get(element, pset_name)["Reference"] == element.IsTypedBy[0].RelatingType.Name
    walls = [w for w in model.by_type("IfcWall") if get(w, "Pset_WallCommon")["IsExternal"]]
    shared = model.by_id(get(walls[0], "Pset_WallCommon")["id"])
    copy = ifcopenshell.api.pset.unshare_pset(model, products=[walls[0]], pset=shared)[0]
    ifcopenshell.api.pset.edit_pset(model, pset=copy, properties={"IsExternal": False})
    assert get(walls[0], "Pset_WallCommon")["IsExternal"] is False
    assert get(walls[1], "Pset_WallCommon")["IsExternal"] is True


def test_space_boundaries_to_walls_slabs_doors_and_windows():
    """Each room of the box is bounded by the four walls around it (their surfaces run the room's
    whole perimeter, floor to ceiling), by its floor slab and by the slab or roof above it, and by
    the doors and windows in those walls (inside their wall's boundary, on the room's side)."""
    import shapely
    building = box_building()
    model = build_model(building, project_params())
    spaces = {ifcopenshell.util.element.get_pset(s, "Cloud2IFC_Detection")["ElementId"]: s
              for s in model.by_type("IfcSpace")}
    expected = {"s0-r0": {"s0-ext0", "s0-int0", "s0-ext2", "s0-ext3", "slab0", "slab1"},
                "s0-r1": {"s0-ext0", "s0-ext1", "s0-int1", "s0-int0", "slab0", "slab1"},
                "s1-r0": {"s1-ext0", "s1-int0", "s1-ext2", "s1-ext3", "slab1", "roof"}}
    for space_id, names in expected.items():
        space = building.spaces[[s.id for s in building.spaces].index(space_id)]
        bounds = [b for b in model.by_type("IfcRelSpaceBoundary1stLevel") if b.RelatingSpace == spaces[space_id]
                  and b.ParentBoundary is None]
        assert {b.RelatedBuildingElement.Name for b in bounds} == names
        walls = [b for b in bounds if b.RelatedBuildingElement.is_a("IfcWall")]
        run = sum(b.ConnectionGeometry.SurfaceOnRelatingElement.OuterBoundary.Points[1].Coordinates[0] for b in walls)
        assert run == pytest.approx(shapely.Polygon(space.outline).length, abs=1e-6)
        sides = {b.RelatedBuildingElement.Name: b.InternalOrExternalBoundary for b in bounds}
        assert sides[space_id[:2] + "-ext0"] == "EXTERNAL" and sides[space_id[:2] + "-int0"] == "INTERNAL"
        assert sides.get("slab0", "EXTERNAL_EARTH") == "EXTERNAL_EARTH" and sides.get("roof", "EXTERNAL") == "EXTERNAL"
    children = {(b.RelatingSpace.Name, b.RelatedBuildingElement.Name): b
                for b in model.by_type("IfcRelSpaceBoundary1stLevel") if b.ParentBoundary is not None
                and b.RelatedBuildingElement.Name.startswith("s0-")}
    assert sorted(children) == [("Room 2", "s0-d0"), ("Room 2", "s0-d1"), ("Room 2", "s0-w1"),
                                ("Room A", "s0-d0"), ("Room A", "s0-w0")]  # the front door opens on no room
    window = children[("Room A", "s0-w0")]
    assert window.ParentBoundary.RelatedBuildingElement.Name == "s0-ext0"
    corners = [p.Coordinates for p in window.ConnectionGeometry.SurfaceOnRelatingElement.OuterBoundary.Points]
    assert shapely.Polygon(corners).area == pytest.approx(1.2 * 1.3)  # the window's clear opening
    assert min(c[1] for c in corners) == pytest.approx(0.9)  # on its sill
    clipped = [p.Coordinates for p in children[("Room 2", "s0-w1")].ConnectionGeometry.SurfaceOnRelatingElement
               .OuterBoundary.Points]
    assert shapely.Polygon(clipped).area == pytest.approx((3.94 - 3.0) * 1.2)  # only where it opens on Room 2


def _slab_outlines(model):
    return {s.Name: [p.Coordinates for p in s.Representation.Representations[0].Items[0].SweptArea.OuterCurve.Points][:-1]
            for s in model.by_type("IfcSlab")}


def test_slab_outlines_on_the_outer_wall_faces():
    """A rectangle for a rectangular building (the traced outline bulges 20 cm out of the front
    door here), an L for an L; a storey whose walls leave a gap keeps its traced outline, and says so."""
    import shapely
    building = box_building(n_storeys=1)
    building.slabs[0].outline = [[-0.15, -0.15], [10.15, -0.15], [10.15, 8.15], [6.0, 8.15], [5.5, 8.35],
                                 [5.0, 8.15], [-0.15, 8.15]]
    outlines = _slab_outlines(build_model(building, project_params()))
    for name in ("slab0", "roof"):
        assert len(outlines[name]) == 4
        assert shapely.Polygon(outlines[name]).symmetric_difference(shapely.box(-0.15, -0.15, 10.15, 8.15)).area < 1e-9
    l_model = build_model(synthetic_truth(seed=2, storeys=3, footprint="L"), project_params())
    assert all(len(o) == 6 for o in _slab_outlines(l_model).values())
    building.walls = [w for w in building.walls if w.id != "s0-ext1"]  # a gap in the ring of walls
    model = build_model(building, project_params())
    assert len(_slab_outlines(model)["slab0"]) == 7
    warnings = ifcopenshell.util.element.get_pset(model.by_type("IfcProject")[0], "Cloud2IFC_Export")["Warnings"]
    assert "slab slab0: its storey's walls do not enclose it" in warnings


# -- stairwells, datum, author, the GUI's date (issue 13, second round) ----------------------------

def test_a_stairwell_voids_its_slab_and_leaves_its_net_area():
    building = box_building()
    slab = next(s for s in building.slabs if s.storey_id == "s1")
    slab.voids = [[[5.0, 1.0], [6.2, 1.0], [6.2, 3.8], [5.0, 3.8]]]
    model = build_model(building, project_params())
    assert validate_ifc(model) == []
    ifc_slab = next(s for s in model.by_type("IfcSlab") if s.Name == slab.id)
    voids = [rel.RelatedOpeningElement for rel in ifc_slab.HasOpenings]
    assert len(voids) == 1 and voids[0].PredefinedType == "OPENING"
    assert all(not s.HasOpenings for s in model.by_type("IfcSlab") if s != ifc_slab)
    quantities = ifcopenshell.util.element.get_psets(ifc_slab)["Qto_SlabBaseQuantities"]
    assert quantities["GrossArea"] - quantities["NetArea"] == pytest.approx(1.2 * 2.8, abs=1e-6)
    settings = ifcopenshell.geom.settings()
    volume = ifcopenshell.util.shape.get_volume(ifcopenshell.geom.create_shape(settings, ifc_slab).geometry)
    assert volume == pytest.approx(quantities["NetVolume"], rel=1e-4)  # the void is cut from the body


def test_a_chosen_datum_is_the_zero_level_and_the_map_keeps_the_real_height():
    building = box_building(origin=SURVEY_ORIGIN, ground_elevation_m=0.30)
    params = project_params()
    ground = build_model(building, params)
    assert sorted(s.Elevation for s in ground.by_type("IfcBuildingStorey")) == [0.0, 3.2]
    params.project.datum, params.project.datum_height_m = "height", SURVEY_ORIGIN[2] + 1.0004
    model = build_model(building, params)
    assert sorted(s.Elevation for s in model.by_type("IfcBuildingStorey")) == [-0.7, 2.5]
    assert model.by_type("IfcMapConversion")[0].OrthogonalHeight == pytest.approx(SURVEY_ORIGIN[2] + 1.0)
    assert validate_ifc(model) == []


def test_the_author_is_the_system_user_unless_the_project_names_one(monkeypatch):
    import getpass
    from cloud2ifc.engine.ifc.write import export_notes
    from cloud2ifc.engine.params import Params
    monkeypatch.setattr(getpass, "getuser", lambda: "surveyor-without-account")
    model = build_model(box_building(), Params())
    assert model.header.file_name.author == ("surveyor-without-account",)
    user = model.by_type("IfcOwnerHistory")[0].OwningUser
    assert user.ThePerson.Identification == "surveyor-without-account"
    assert user.TheOrganization.Name == "surveyor-without-account"
    assert any("surveyor-without-account" in n for n in export_notes(box_building(), Params()))
    named = build_model(box_building(), project_params())
    assert named.header.file_name.author == ("Ada Lovelace",)
    assert named.by_type("IfcOwnerHistory")[0].OwningUser.TheOrganization.Name == "Survey Ltd"

    def no_user():
        raise OSError("no user name")
    monkeypatch.setattr(getpass, "getuser", no_user)
    assert build_model(box_building(), Params()).header.file_name.author == ("unknown author",)


def test_the_gui_export_is_dated_by_the_scan_or_the_last_edit(tmp_path, monkeypatch):
    import queue
    import time
    from cloud2ifc.engine.pipeline import PipelineState
    from cloud2ifc.engine.project import Project
    from cloud2ifc.gui.export_process import export_one
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    scan = tmp_path / "scan.xyz"
    scan.write_text("0 0 0\n")
    os.utime(scan, (STAMP, STAMP))
    project = Project()
    project.state = PipelineState(sources=[str(scan)], building=box_building())
    assert project.export_timestamp_s() == STAMP  # an unedited result: the command line's date
    path, messages = tmp_path / "gui.ifc", queue.Queue()
    export_one(project.building.to_dict(), project.params.to_dict(), str(path), project.export_timestamp_s(),
               messages)
    while (message := messages.get(timeout=60))[0] == "progress":
        pass
    assert message[0] == "written", message
    assert ifcopenshell.open(str(path)).header.file_name.time_stamp == "2025-12-06T05:46:40"
    project.set_field("s0-ext0", "thickness", 0.35)
    assert abs(project.export_timestamp_s() - time.time()) < 60  # edited: the day of the edit
    project.save(str(tmp_path / "p.c2i"))
    assert Project.load(str(tmp_path / "p.c2i")).export_timestamp_s() == project.export_timestamp_s()

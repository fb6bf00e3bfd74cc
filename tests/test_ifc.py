"""IFC4 export: validity, geometry, georeferencing, round trip, IDS, determinism, large models.

Why this file is over 600 lines: the IFC writer's whole contract (spatial tree, walls, openings,
slabs, spaces, quantities, georeferencing, validation) is tested against one set of small hand-made
buildings.
"""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
import shapely

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.shape

from cloud2ifc.engine import RESOURCES
from cloud2ifc.engine.ifc import read_ifc, validate_ifc, write_ifc
from cloud2ifc.engine.model import Building, Opening, Slab, Space, Storey, Wall
from cloud2ifc.engine.params import Params


# -- hand-made buildings ----------------------------------------------------------------------

def _rotate(points, angle_deg, shift=(0.0, 0.0)):
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return [[c * x - s * y + shift[0], s * x + c * y + shift[1]] for x, y in points]


def box_building(n_storeys=2, ground_elevation_m=0.0, storey_height_m=2.9, slab_m=0.3, angle_deg=0.0,
                 origin=(0.0, 0.0, 0.0), size=(10.0, 8.0)) -> Building:
    """A box of size[0] x size[1] m (axis lines), 0.3 m exterior walls, an interior wall at x = 4 with a
    door, a cross wall (T-junction) with a door, one front door and windows, on n storeys."""
    sx, sy = size
    b = Building(name="Box", origin=list(origin))
    rot = lambda pts: _rotate(pts, angle_deg)  # noqa: E731
    z = ground_elevation_m
    for k in range(n_storeys):
        sid = f"s{k}"
        b.storeys.append(Storey(id=sid, name=f"Level {k}", elevation=z, height=storey_height_m,
                                confidence=0.9, point_support=10_000))
        hull = rot([[-0.15, -0.15], [sx + 0.15, -0.15], [sx + 0.15, sy + 0.15], [-0.15, sy + 0.15]])
        b.slabs.append(Slab(id=f"slab{k}", kind="floor" if k == 0 else "intermediate", top_z=z,
                            thickness=slab_m, outline=hull, storey_id=sid, point_support=5000))
        corners = rot([[0, 0], [sx, 0], [sx, sy], [0, sy]])
        for i in range(4):
            b.walls.append(Wall(id=f"{sid}-ext{i}", storey_id=sid, start=corners[i], end=corners[(i + 1) % 4],
                                thickness=0.3, base_z=z, height=storey_height_m, is_external=True,
                                confidence=0.8, point_support=3000))
        inner = rot([[4.0, 0.0], [4.0, sy]])
        b.walls.append(Wall(id=f"{sid}-int0", storey_id=sid, start=inner[0], end=inner[1], thickness=0.12,
                            base_z=z, height=storey_height_m, is_external=False, assumed=["thickness"]))
        cross = rot([[4.0, 4.0], [sx, 4.0]])
        b.walls.append(Wall(id=f"{sid}-int1", storey_id=sid, start=cross[0], end=cross[1], thickness=0.12,
                            base_z=z, height=storey_height_m, is_external=None))
        b.openings += [
            Opening(id=f"{sid}-d0", wall_id=f"{sid}-int0", kind="door", u_start_m=1.0, width_m=0.9,
                    height_m=2.1, sill_m=0.0, confidence=0.7),
            Opening(id=f"{sid}-d1", wall_id=f"{sid}-int1", kind="door", u_start_m=2.5, width_m=0.8,
                    height_m=2.0, sill_m=0.0),
            Opening(id=f"{sid}-w0", wall_id=f"{sid}-ext0", kind="window", u_start_m=1.5, width_m=1.2,
                    height_m=1.3, sill_m=0.9),
            Opening(id=f"{sid}-w1", wall_id=f"{sid}-ext1", kind="window", u_start_m=3.0, width_m=1.0,
                    height_m=1.2, sill_m=1.0),
        ]
        if k == 0:
            b.openings.append(Opening(id=f"{sid}-front", wall_id=f"{sid}-ext2", kind="door", u_start_m=2.0,
                                      width_m=1.0, height_m=2.2, sill_m=0.0))
        room_a = rot([[0.15, 0.15], [3.94, 0.15], [3.94, sy - 0.15], [0.15, sy - 0.15]])
        room_b = rot([[4.06, 0.15], [sx - 0.15, 0.15], [sx - 0.15, 3.94], [4.06, 3.94]])
        b.spaces += [Space(id=f"{sid}-r0", storey_id=sid, name="Room A", outline=room_a,
                           area_m2=shapely.Polygon(room_a).area, height_m=storey_height_m),
                     Space(id=f"{sid}-r1", storey_id=sid, name="", outline=room_b, area_m2=0.0,
                           height_m=storey_height_m)]
        z += storey_height_m + slab_m
    hull = rot([[-0.15, -0.15], [sx + 0.15, -0.15], [sx + 0.15, sy + 0.15], [-0.15, sy + 0.15]])
    b.slabs.append(Slab(id="roof", kind="roof", top_z=z, thickness=slab_m, outline=hull,
                        storey_id=f"s{n_storeys - 1}"))
    return b


def edge_case_building() -> Building:
    """A storey without walls, a wall with three openings, a 0.3 m wall, a wall at 67 degrees,
    rejected elements, a raised ground floor (elevation 0.30 m)."""
    b = Building(name="Edge cases", origin=[1000.0, 2000.0, 100.0])
    b.storeys = [Storey(id="g", name="Ground", elevation=0.30, height=2.7),
                 Storey(id="empty", name="Attic", elevation=3.30, height=2.2),
                 Storey(id="gone", name="Rejected storey", elevation=6.0, status="rejected")]
    b.slabs = [Slab(id="f0", kind="floor", top_z=0.30, thickness=0.25,
                    outline=[[-1, -1], [9, -1], [9, 6], [-1, 6]], storey_id="g"),
               Slab(id="f1", kind="intermediate", top_z=3.30, thickness=0.3,
                    outline=[[-1, -1], [9, -1], [9, 6], [-1, 6]], storey_id="empty")]
    d67 = np.array([math.cos(math.radians(67)), math.sin(math.radians(67))])
    b.walls = [
        Wall(id="long", storey_id="g", start=[0, 0], end=[8, 0], thickness=0.24, base_z=0.30, height=2.7,
             is_external=True),
        Wall(id="short", storey_id="g", start=[8, 0], end=[8, 0.3], thickness=0.24, base_z=0.30, height=2.7),
        Wall(id="slant", storey_id="g", start=[0, 0], end=list(d67 * 5.0), thickness=0.175, base_z=0.30,
             height=2.7),
        Wall(id="lower", storey_id="g", start=[2, 3], end=[6, 3], thickness=0.1, base_z=0.5, height=2.0,
             is_external=False),
        Wall(id="nope", storey_id="g", start=[1, 1], end=[3, 1], status="rejected"),
        Wall(id="orphan", storey_id="gone", start=[1, 1], end=[3, 1], base_z=6.0),
    ]
    b.openings = [
        Opening(id="o1", wall_id="long", kind="door", u_start_m=0.5, width_m=0.9, height_m=2.1, sill_m=0.0),
        Opening(id="o2", wall_id="long", kind="window", u_start_m=2.5, width_m=1.5, height_m=1.4, sill_m=0.85),
        Opening(id="o3", wall_id="long", kind="window", u_start_m=5.0, width_m=2.0, height_m=1.0, sill_m=1.2),
        Opening(id="o4", wall_id="slant", kind="window", u_start_m=1.0, width_m=1.0, height_m=1.0, sill_m=1.0),
        Opening(id="o5", wall_id="lower", kind="window", u_start_m=1.0, width_m=1.0, height_m=1.0, sill_m=0.5),
        Opening(id="o-rej", wall_id="long", kind="window", u_start_m=7.0, width_m=0.5, height_m=0.5,
                sill_m=1.0, status="rejected"),
        Opening(id="o-nowall", wall_id="nope", kind="door", u_start_m=0.5, width_m=0.8, height_m=2.0),
    ]
    b.spaces = [Space(id="sp", storey_id="empty", name="Attic room", outline=[[0, 0], [8, 0], [8, 5], [0, 5]],
                      area_m2=40.0, height_m=2.2),
                Space(id="sp-rej", storey_id="g", outline=[[0, 0], [1, 0], [1, 1]], status="rejected")]
    return b


def grid_building(n_walls=500, storey_height_m=3.0) -> Building:
    """Rooms of 4 x 4 m on a grid; about n_walls walls, each with a door or a window."""
    b = Building(name="Grid", origin=[0.0, 0.0, 0.0])
    b.storeys.append(Storey(id="s0", name="Level 0", elevation=0.0, height=storey_height_m))
    cells = int(math.ceil(math.sqrt(n_walls / 2)))
    k = 0
    for i in range(cells + 1):
        for j in range(cells):
            for start, end in (([4.0 * i, 4.0 * j], [4.0 * i, 4.0 * j + 4]),
                               ([4.0 * j, 4.0 * i], [4.0 * j + 4, 4.0 * i])):
                if k >= n_walls:
                    break
                b.walls.append(Wall(id=f"w{k}", storey_id="s0", start=start, end=end, thickness=0.1 + (k % 3) * 0.05,
                                    base_z=0.0, height=storey_height_m))
                kind = "door" if k % 2 else "window"
                b.openings.append(Opening(id=f"o{k}", wall_id=f"w{k}", kind=kind, u_start_m=1.5, width_m=0.9,
                                          height_m=2.1 if kind == "door" else 1.2, sill_m=0.0 if kind == "door" else 0.9))
                k += 1
    return b


def synthetic_truth(**spec) -> Building:
    """The scanner simulator's truth building (no scan needed)."""
    synthetic = pytest.importorskip("cloud2ifc.engine.sim.scanner")
    return synthetic.make_building(synthetic.BuildingSpec(**spec))


SURVEY_ORIGIN = (512345.678, 5412345.678, 250.0)
BUILDINGS = {
    "box": lambda: box_building(),
    "rotated": lambda: box_building(angle_deg=30.0, origin=SURVEY_ORIGIN, ground_elevation_m=0.30),
    "edge": edge_case_building,
    "synthetic": lambda: synthetic_truth(seed=1, rotation_deg=23.0, survey_offset=SURVEY_ORIGIN,
                                         non_orthogonal_wall=True),
    "synthetic_L": lambda: synthetic_truth(seed=2, storeys=3, footprint="L"),
}


def project_params(crs_name="EPSG:25832") -> Params:
    params = Params()
    p = params.project
    p.project_name, p.long_name, p.description = "Survey 42", "Office survey 42", "As-built model from scans"
    p.building_name, p.building_type = "Main house", "Office"
    p.author_given_name, p.author_family_name, p.organisation = "Ada", "Lovelace", "Survey Ltd"
    p.site_latitude_deg, p.site_longitude_deg, p.site_elevation_m = 48.137154, -11.576124, 519.0
    p.crs_name = crs_name
    return params


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """name -> (written building, exported part of it as the IFC models it (in the model frame, sizes
    rounded to their types'), path, opened model); written once per module."""
    from cloud2ifc.engine.ifc.write import as_modelled, exportable
    folder = tmp_path_factory.mktemp("ifc")
    result = {}
    for name, make in BUILDINGS.items():
        try:
            building = make()
        except pytest.skip.Exception:
            continue
        path = folder / f"{name}.ifc"
        write_ifc(building, path, project_params("" if name == "edge" else "EPSG:25832"))
        result[name] = (building, as_modelled(exportable(building)[0])[0], path, ifcopenshell.open(str(path)))
    return result


def _model(exported, name):
    if name not in exported:
        pytest.skip(f"{name} building not available (engine.synthetic missing)")
    return exported[name]


def _world_settings(openings=True):
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    if not openings:
        settings.set("disable-opening-subtractions", True)
    return settings


def _verts(model_product, settings):
    shape = ifcopenshell.geom.create_shape(settings, model_product)
    return np.asarray(shape.geometry.verts, float).reshape(-1, 3), shape


def _by_name(model, ifc_class):
    return {e.Name: e for e in model.by_type(ifc_class)}


def _plan_polygon(verts, wall=None):
    """Plan outline (convex hull) of a convex body's vertices: in the local xy frame, or in `wall`'s
    frame (u along its axis from its start, v to the left) when given."""
    xy = verts[:, :2]
    if wall is not None:
        rel = xy - wall.start
        xy = np.stack([rel @ wall.direction, rel @ wall.normal], axis=1)
    return shapely.MultiPoint(xy).convex_hull


def _by_element_id(model, ifc_class):
    return {ifcopenshell.util.element.get_pset(e, "Cloud2IFC_Detection")["ElementId"]: e
            for e in model.by_type(ifc_class)}


# -- validity, geometry --------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(BUILDINGS))
def test_file_is_valid_ifc4(exported, name):
    building, _, path, model = _model(exported, name)
    assert model.schema == "IFC4"
    assert validate_ifc(path) == []


def test_validator_reports_broken_rules(exported):
    _, _, path, _ = _model(exported, "edge")
    model = ifcopenshell.open(str(path))
    model.by_type("IfcOwnerHistory")[0].LastModifiedDate = None  # where-rule: ADDED needs a date
    model.by_type("IfcWall")[0].GlobalId = "not a guid"
    errors = validate_ifc(model)
    assert len(errors) == 2
    assert any("IfcOwnerHistory" in e for e in errors) and any("GlobalId" in e for e in errors)


@pytest.mark.parametrize("name", list(BUILDINGS))
def test_every_product_triangulates_at_its_position(exported, name):
    _, kept, _, model = _model(exported, name)
    settings = _world_settings()
    products = [p for p in model.by_type("IfcProduct") if p.Representation is not None]
    assert len(products) >= len(kept.walls) + 2 * len(kept.openings) + len(kept.slabs) + len(kept.spaces)
    for product in products:
        verts, shape = _verts(product, settings)
        assert len(verts) >= 8 and len(shape.geometry.faces) >= 12, product
    walls = _by_name(model, "IfcWall")
    for wall in kept.walls:  # body bottom at base_z, axis ends at the body's ends (local frame, m)
        verts, _ = _verts(walls[wall.id], _world_settings(openings=False))
        assert verts[:, 2].min() == pytest.approx(wall.base_z, abs=1e-6)
        assert verts[:, 2].max() == pytest.approx(wall.base_z + wall.height, abs=1e-6)
        rel = verts[:, :2] - wall.start
        along = rel @ wall.direction  # the body runs along its axis, give or take its junctions
        reach = 2 * max(w.thickness for w in kept.walls_of(wall.storey_id))
        assert -reach < along.min() < wall.length / 2 < along.max() < wall.length + reach
        assert np.abs(rel @ wall.normal).max() == pytest.approx(wall.thickness / 2, abs=1e-6)


@pytest.mark.parametrize("name", list(BUILDINGS))
def test_openings_at_their_true_absolute_height(exported, name):
    _, kept, _, model = _model(exported, name)
    voids = {o.HasFillings[0].RelatedBuildingElement.Name: o for o in model.by_type("IfcOpeningElement")}
    fillings = {**_by_name(model, "IfcDoor"), **_by_name(model, "IfcWindow")}
    assert sorted(voids) == sorted(o.id for o in kept.openings)
    settings = _world_settings()
    for opening in kept.openings:
        wall = kept.wall(opening.wall_id)
        bottom = kept.storey(wall.storey_id).elevation + opening.sill_m
        verts, _ = _verts(voids[opening.id], settings)
        assert verts[:, 2].min() == pytest.approx(bottom, abs=1e-6), opening.id
        assert verts[:, 2].max() == pytest.approx(bottom + opening.height_m, abs=1e-6)
        rel = verts[:, :2] - wall.start
        assert (rel @ wall.direction).min() == pytest.approx(opening.u_start_m, abs=1e-6)
        assert np.abs(rel @ wall.normal).max() > wall.thickness / 2 + 0.04  # deeper than the wall
        filling, _ = _verts(fillings[opening.id], settings)
        assert filling[:, 2].min() == pytest.approx(bottom, abs=0.03)  # door/window body in its opening
        centre = (filling[:, :2] - wall.start) @ wall.normal
        assert abs(centre.min() + centre.max()) / 2 < 0.01  # centred in the wall
        assert fillings[opening.id].OverallWidth == pytest.approx(opening.width_m)
        assert fillings[opening.id].OverallHeight == pytest.approx(opening.height_m)
        assert fillings[opening.id].is_a() == ("IfcDoor" if opening.kind == "door" else "IfcWindow")


def test_raised_ground_floor_is_the_datum_and_openings_not_shifted(exported):
    """The scan's ground floor is 0.30 m above its local zero: in the IFC it is +-0.000 (its absolute
    height in the map conversion), and its openings stay at their sill above it (the reference
    implementation put ground-floor openings 0.30 m too low)."""
    building, kept, _, model = _model(exported, "rotated")
    assert building.storeys[0].elevation == pytest.approx(0.30) and kept.storeys[0].elevation == 0.0
    assert [s.Elevation for s in model.by_type("IfcBuildingStorey")] == [0.0, 3.2]
    assert model.by_type("IfcMapConversion")[0].OrthogonalHeight == pytest.approx(SURVEY_ORIGIN[2] + 0.30)
    verts, _ = _verts(_by_name(model, "IfcOpeningElement")["Opening s0-w0"], _world_settings())
    assert verts[:, 2].min() == pytest.approx(0.9, abs=1e-6)


@pytest.mark.parametrize("name", ["box", "edge", "synthetic"])
def test_wall_volume_minus_openings(exported, name):
    _, kept, _, model = _model(exported, name)
    walls = _by_name(model, "IfcWall")
    checked = 0
    for wall in kept.walls:
        openings = kept.openings_of(wall.id)
        with_cuts = ifcopenshell.util.shape.get_volume(_verts(walls[wall.id], _world_settings())[1].geometry)
        verts, shape = _verts(walls[wall.id], _world_settings(False))
        solid = ifcopenshell.util.shape.get_volume(shape.geometry)
        plan = _plan_polygon(verts, wall)  # the body's outline in the wall frame (u along, v across)
        elevation = kept.storey(wall.storey_id).elevation
        cut = 0.0
        for o in openings:  # each void cuts the body's plan outline over its u range, and its z range
            bottom = max(elevation + o.sill_m, wall.base_z)
            top = min(elevation + o.sill_m + o.height_m, wall.base_z + wall.height)
            strip = shapely.box(o.u_start_m, -wall.thickness, o.u_start_m + o.width_m, wall.thickness)
            cut += plan.intersection(strip).area * max(top - bottom, 0.0)
        qto = ifcopenshell.util.element.get_pset(walls[wall.id], "Qto_WallBaseQuantities")
        assert solid == pytest.approx(qto["Length"] * wall.height * wall.thickness, rel=1e-6)
        assert with_cuts == pytest.approx(solid - cut, rel=1e-6), wall.id
        assert qto["NetVolume"] == pytest.approx(with_cuts, rel=1e-6)
        assert qto["GrossVolume"] == pytest.approx(solid, rel=1e-6)
        assert qto["GrossSideArea"] == pytest.approx(qto["Length"] * wall.height, rel=1e-9)
        assert qto["NetSideArea"] <= qto["GrossSideArea"] - 0.5 * cut / wall.thickness
        checked += bool(openings)
    assert checked >= 3


# -- clean junctions, door/window depth ------------------------------------------------------------

def _wall_plans(model, walls):
    """{wall id: (plan polygon in the local frame, volume m3)} of the bodies without openings."""
    ifc_walls, result = _by_name(model, "IfcWall"), {}
    for wall in walls:
        verts, shape = _verts(ifc_walls[wall.id], _world_settings(openings=False))
        result[wall.id] = (_plan_polygon(verts), ifcopenshell.util.shape.get_volume(shape.geometry))
    return result


@pytest.mark.parametrize("name", ["box", "rotated"])
def test_exterior_corners_are_closed_without_overlap(exported, name):
    """The four exterior walls of the 10 x 8 m box (0.3 m) tile the exact ring between the outer and
    inner face rectangles: no t/2 x t/2 notch outside a corner, no overlap inside. The box scanned
    30 degrees rotated is square to the IFC's axes, like the unrotated one."""
    _, kept, _, model = _model(exported, name)
    for storey in kept.storeys:
        ext = [w for w in kept.walls_of(storey.id) if "-ext" in w.id]
        plans = _wall_plans(model, ext)
        outer = shapely.box(-0.15, -0.15, 10.15, 8.15)
        inner = shapely.box(0.15, 0.15, 9.85, 7.85)
        ring = outer.difference(inner)
        union = shapely.union_all([plan for plan, _ in plans.values()])
        assert union.area == pytest.approx(ring.area, rel=1e-6)
        assert union.symmetric_difference(ring).area < 1e-6 * ring.area  # corners closed
        assert sum(plan.area for plan, _ in plans.values()) == pytest.approx(union.area, rel=1e-6)  # no overlap
        assert sum(v for _, v in plans.values()) == pytest.approx(ring.area * storey.height, rel=1e-6)


def test_t_junction_stems_end_on_the_through_walls_face(exported):
    """The interior walls of the box stop on the faces of the walls they meet: no two bodies overlap
    and the storey's wall volume is the analytic one; their axes still run to the junction points."""
    _, kept, _, model = _model(exported, "box")
    walls = kept.walls_of("s0")
    plans = _wall_plans(model, walls)
    ids = sorted(plans)
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            assert plans[ids[a]][0].intersection(plans[ids[b]][0]).area < 1e-9, (ids[a], ids[b])
    height = kept.storeys[0].height
    ring = 2 * 0.3 * (10.0 + 8.0)
    stem_x = (8.0 - 0.15 - 0.15) * 0.12  # x = 4 wall between the inner faces of ext0 and ext2
    stem_y = (10.0 - 0.15 - (4.0 + 0.06)) * 0.12  # y = 4 wall from the x = 4 wall's face to ext1's face
    assert sum(v for _, v in plans.values()) == pytest.approx((ring + stem_x + stem_y) * height, rel=1e-6)
    qto = ifcopenshell.util.element.get_pset(_by_name(model, "IfcWall")["s0-int1"], "Qto_WallBaseQuantities")
    assert qto["Length"] == pytest.approx(10.0 - 0.15 - 4.06)
    axis = next(r for r in _by_name(model, "IfcWall")["s0-int1"].Representation.Representations
                if r.RepresentationIdentifier == "Axis")
    assert [p.Coordinates for p in axis.Items[0].Points] == [(0.0, 0.0), (6.0, 0.0)]


def test_acute_and_multiway_junctions():
    """An L corner at 67 degrees is mitred (both bodies end on one line, no overlap, outer corner
    closed); four walls meeting at a cross: the thicker pair runs through, the others stop on its faces."""
    from cloud2ifc.engine.ifc.walls import find_joins, wall_body_ends
    d67 = [math.cos(math.radians(67)), math.sin(math.radians(67))]
    walls = [Wall(id="a", start=[0, 0], end=[8, 0], thickness=0.24),
             Wall(id="b", start=[0, 0], end=[5 * d67[0], 5 * d67[1]], thickness=0.175)]
    ends, notes = wall_body_ends(walls, find_joins(walls))
    assert notes == []
    from cloud2ifc.engine.ifc.quantities import body_outline
    plans = [shapely.Polygon(np.array(body_outline(w, e)) @ np.array([w.direction, w.normal]) + w.start)
             for w, e in zip(walls, ends)]
    assert plans[0].intersection(plans[1]).area < 1e-12
    outer_corner = shapely.Point(plans[0].exterior.coords[0])  # a's start on its right face: the outside
    assert plans[1].distance(outer_corner) < 1e-9  # closed: b's body reaches it
    cross = [Wall(id="e", start=[0, 0], end=[2, 0], thickness=0.3), Wall(id="w", start=[0, 0], end=[-2, 0],
             thickness=0.3), Wall(id="n", start=[0, 0], end=[0, 2], thickness=0.1),
             Wall(id="s", start=[0, -2], end=[0, 0], thickness=0.1)]
    ends, notes = wall_body_ends(cross, find_joins(cross))
    assert notes == []
    assert ends[0, 0] == pytest.approx([0, 0]) and ends[1, 0] == pytest.approx([0, 0])  # through pair: square
    assert ends[2, 0] == pytest.approx([0.15, 0.15]) and ends[3, 1] == pytest.approx([1.85, 1.85])


@pytest.mark.parametrize("name", list(BUILDINGS))
def test_doors_and_windows_lie_within_their_wall(exported, name):
    """No lining, casing, leaf or handle sticks out of the host wall's faces (1 mm tolerance)."""
    _, kept, _, model = _model(exported, name)
    fillings = {**_by_name(model, "IfcDoor"), **_by_name(model, "IfcWindow")}
    for opening in kept.openings:
        wall = kept.wall(opening.wall_id)
        verts, _ = _verts(fillings[opening.id], _world_settings())
        across = (verts[:, :2] - wall.start) @ wall.normal
        assert np.abs(across).max() <= wall.thickness / 2 + 0.001, (opening.id, across.min(), across.max())
        along = (verts[:, :2] - wall.start) @ wall.direction
        assert along.min() >= opening.u_start_m - 0.001 and along.max() <= opening.u_start_m + opening.width_m + 0.001


def test_thin_walls_grid_is_valid_with_fillings_inside(tmp_path):
    """Doors and windows in 0.10-0.20 m walls meeting at crosses and T-junctions: the file is valid,
    no wall bodies overlap, and door handles fit inside the wall (thinner leaf)."""
    building = grid_building(12)
    model = write_ifc(building, tmp_path / "grid.ifc")
    assert validate_ifc(model) == []
    fillings = {**_by_name(model, "IfcDoor"), **_by_name(model, "IfcWindow")}
    assert len(fillings) == 12
    for opening in building.openings:
        wall = building.wall(opening.wall_id)
        verts, _ = _verts(fillings[opening.id], _world_settings())
        assert np.abs((verts[:, :2] - wall.start) @ wall.normal).max() <= wall.thickness / 2 + 0.001, opening.id
    plans = _wall_plans(model, building.walls)
    ids = sorted(plans)
    overlap = sum(plans[a][0].intersection(plans[b][0]).area for x, a in enumerate(ids) for b in ids[x + 1:])
    assert overlap < 1e-9


# -- structure, georeferencing, types, joins -----------------------------------------------------

def test_spatial_structure_units_header_owner(exported):
    building, kept, path, model = _model(exported, "box")
    project = model.by_type("IfcProject")[0]
    assert (project.Name, project.LongName, project.Phase) == ("Survey 42", "Office survey 42", "As-built survey")
    units = {u.UnitType: (u.Prefix, u.Name) for u in project.UnitsInContext.Units}
    assert units["LENGTHUNIT"] == (None, "METRE") and units["AREAUNIT"] == (None, "SQUARE_METRE")
    assert units["VOLUMEUNIT"] == (None, "CUBIC_METRE") and units["PLANEANGLEUNIT"] == (None, "RADIAN")
    sites = model.by_type("IfcSite")
    assert len(sites) == 1 and sites[0].Decomposes[0].RelatingObject == project
    assert sites[0].RefLatitude == (48, 8, 13, 754400) and sites[0].RefLongitude == (-11, -34, -34, -46400)
    assert sites[0].RefElevation == 519.0
    ifc_building = model.by_type("IfcBuilding")[0]
    assert (ifc_building.Name, ifc_building.ObjectType) == ("Main house", "Office")
    storeys = sorted(model.by_type("IfcBuildingStorey"), key=lambda s: s.Elevation)
    assert [s.Name for s in storeys] == ["Level 0", "Level 1"]
    assert [s.Elevation for s in storeys] == pytest.approx([0.0, 3.2])
    assert all(s.Decomposes[0].RelatingObject == ifc_building for s in storeys)
    # placements are relative to the parent, not absolute
    wall = _by_name(model, "IfcWall")["s1-ext0"]
    assert wall.ContainedInStructure[0].RelatingStructure == storeys[1]
    assert wall.ObjectPlacement.PlacementRelTo == storeys[1].ObjectPlacement
    assert wall.ObjectPlacement.RelativePlacement.Location.Coordinates == (0.0, 0.0, 0.0)
    assert storeys[1].ObjectPlacement.RelativePlacement.Location.Coordinates[2] == pytest.approx(3.2)
    void = _by_name(model, "IfcOpeningElement")["Opening s1-w0"]
    assert void.ObjectPlacement.PlacementRelTo == wall.ObjectPlacement
    # owner history and header identify cloud2ifc and the author
    history = wall.OwnerHistory
    assert history.OwningApplication.ApplicationIdentifier == "cloud2ifc"
    assert history.OwningApplication.Version == __import__("cloud2ifc.engine").engine.__version__
    assert history.OwningUser.ThePerson.FamilyName == "Lovelace"
    assert history.OwningUser.TheOrganization.Name == "Survey Ltd"
    assert all(r.OwnerHistory == history for r in model.by_type("IfcRoot"))
    text = path.read_text()
    assert "FILE_DESCRIPTION(('ViewDefinition [DesignTransferView]')" in text
    assert "cloud2ifc " + __import__("cloud2ifc.engine").engine.__version__ in text


@pytest.mark.parametrize("name", ["rotated", "synthetic", "edge"])
def test_map_conversion_holds_the_survey_origin(exported, name):
    building, _, _, model = _model(exported, name)
    conversion = model.by_type("IfcMapConversion")[0]
    datum = round(min(s.elevation for s in building.storeys if s.status != "rejected"), 3)  # ground floor top
    assert (conversion.Eastings, conversion.Northings) == tuple(building.origin[:2])
    assert conversion.OrthogonalHeight == pytest.approx(building.origin[2] + datum, abs=1e-9)
    assert conversion.SourceCRS.ContextType == "Model"
    expected_crs = "Unknown survey CRS" if name == "edge" else "EPSG:25832"
    assert conversion.TargetCRS.Name == expected_crs
    export = ifcopenshell.util.element.get_pset(model.by_type("IfcProject")[0], "Cloud2IFC_Export")
    warnings = export.get("Warnings", "")
    assert ("no CRS given" in warnings) == (name == "edge")
    # the model stays small: every coordinate in the file is local
    coordinates = np.array([c for p in model.by_type("IfcCartesianPoint") for c in p.Coordinates])
    assert np.abs(coordinates).max() < 1000


def test_wall_and_opening_types_and_materials(exported):
    _, kept, _, model = _model(exported, "box")
    types = {t.Name for t in model.by_type("IfcWallType")}
    assert types == {"Wall 300 mm", "Wall 120 mm"}
    for wall in kept.walls:
        ifc_wall = _by_name(model, "IfcWall")[wall.id]
        assert ifc_wall.IsTypedBy[0].RelatingType.Name == f"Wall {round(wall.thickness * 1000)} mm"
        usage = ifcopenshell.util.element.get_material(ifc_wall, should_skip_usage=False)
        assert usage.is_a("IfcMaterialLayerSetUsage")
        assert usage.OffsetFromReferenceLine == pytest.approx(-wall.thickness / 2)
        assert sum(layer.LayerThickness for layer in usage.ForLayerSet.MaterialLayers) == pytest.approx(wall.thickness)
        representations = {r.RepresentationIdentifier: r for r in ifc_wall.Representation.Representations}
        assert representations["Axis"].ContextOfItems.ContextIdentifier == "Axis"
        assert representations["Body"].ContextOfItems.ContextIdentifier == "Body"
    door_types = sorted(t.Name for t in model.by_type("IfcDoorType"))
    assert door_types == ["Door 1000 x 2200", "Door 800 x 2000", "Door 900 x 2100"]
    assert len(model.by_type("IfcWindowType")) == 2


def test_walls_joined_at_corners_and_t_junctions(exported):
    _, kept, _, model = _model(exported, "box")
    joins = {(r.RelatingElement.Name, r.RelatingConnectionType, r.RelatedElement.Name, r.RelatedConnectionType)
             for r in model.by_type("IfcRelConnectsPathElements")}
    for s in ("s0", "s1"):
        for i in range(4):  # each corner once: the end of one exterior wall on the start of the next
            a, b = sorted([i, (i + 1) % 4])
            end_a, end_b = ("ATEND", "ATSTART") if b == i + 1 else ("ATSTART", "ATEND")
            assert (f"{s}-ext{a}", end_a, f"{s}-ext{b}", end_b) in joins
        assert (f"{s}-int0", "ATSTART", f"{s}-ext0", "ATPATH") in joins
        assert (f"{s}-int0", "ATEND", f"{s}-ext2", "ATPATH") in joins
        assert (f"{s}-int1", "ATSTART", f"{s}-int0", "ATPATH") in joins
        assert (f"{s}-int1", "ATEND", f"{s}-ext1", "ATPATH") in joins
    assert len(joins) == 16
    _, _, _, edge = _model(exported, "edge")
    edge_joins = {(r.RelatingElement.Name, r.RelatedElement.Name) for r in edge.by_type("IfcRelConnectsPathElements")}
    assert edge_joins == {("long", "short"), ("long", "slant")}  # "lower" stands free


def test_spaces_slabs_and_pset_wall_common(exported):
    _, kept, _, model = _model(exported, "box")
    spaces = _by_element_id(model, "IfcSpace")
    assert sorted(s.Name for s in spaces.values()) == ["Room 2", "Room 2", "Room A", "Room A"]
    for space in kept.spaces:
        ifc_space = spaces[space.id]
        assert ifc_space.Decomposes[0].RelatingObject.Name == kept.storey(space.storey_id).name
        assert all(ifc_space not in r.RelatedElements for r in model.by_type("IfcRelContainedInSpatialStructure"))
        qto = ifcopenshell.util.element.get_pset(ifc_space, "Qto_SpaceBaseQuantities")
        assert qto["GrossFloorArea"] == pytest.approx(shapely.Polygon(space.outline).area)
        assert qto["Height"] == pytest.approx(space.height_m)
        verts, _ = _verts(ifc_space, _world_settings())
        elevation = kept.storey(space.storey_id).elevation
        assert (verts[:, 2].min(), verts[:, 2].max()) == pytest.approx((elevation, elevation + space.height_m))
    slabs = _by_name(model, "IfcSlab")
    assert [slabs[s].PredefinedType for s in ("slab0", "slab1", "roof")] == ["BASESLAB", "FLOOR", "ROOF"]
    for slab in kept.slabs:
        verts, _ = _verts(slabs[slab.id], _world_settings())
        assert verts[:, 2].max() == pytest.approx(slab.top_z, abs=1e-9)  # storey elevation = top of floor
        assert verts[:, 2].min() == pytest.approx(slab.top_z - slab.thickness, abs=1e-9)
        qto = ifcopenshell.util.element.get_pset(slabs[slab.id], "Qto_SlabBaseQuantities")
        assert qto["GrossArea"] == pytest.approx(shapely.Polygon(slab.outline).area)
    walls = _by_name(model, "IfcWall")
    external = {w.id: ifcopenshell.util.element.get_pset(walls[w.id], "Pset_WallCommon")["IsExternal"]
                for w in kept.walls}
    assert external["s0-ext0"] is True and external["s0-int0"] is False
    assert external["s0-int1"] is False  # unknown in the model: inferred from the footprint and flagged
    detection = ifcopenshell.util.element.get_pset(walls["s0-int1"], "Cloud2IFC_Detection")
    assert "is_external" in detection["AssumedValues"]
    assert "LoadBearing" not in ifcopenshell.util.element.get_pset(walls["s0-ext0"], "Pset_WallCommon")


def test_detection_properties_on_every_element(exported):
    building, kept, _, model = _model(exported, "box")
    by_id = {}
    for product in model.by_type("IfcProduct"):
        props = ifcopenshell.util.element.get_pset(product, "Cloud2IFC_Detection")
        if props:
            by_id[props["ElementId"]] = props
    for element in kept.walls + kept.openings + kept.slabs + kept.spaces + kept.storeys:
        props = by_id[element.id]
        assert props["Confidence"] == pytest.approx(element.confidence)
        assert props["PointSupport"] == element.point_support
        assert props["ReviewStatus"] == element.status
    assert by_id["s0-int0"]["AssumedValues"] == "thickness"
    assert by_id["s0-ext0"]["Confidence"] == pytest.approx(0.8) and by_id["s0-ext0"]["PointSupport"] == 3000


def test_rejected_elements_are_not_exported(exported):
    building, kept, path, model = _model(exported, "edge")
    names = {e.Name for e in model.by_type("IfcRoot")}
    ids = {ifcopenshell.util.element.get_pset(p, "Cloud2IFC_Detection").get("ElementId")
           for p in model.by_type("IfcProduct") if ifcopenshell.util.element.get_pset(p, "Cloud2IFC_Detection")}
    for gone in ("nope", "orphan", "o-rej", "o-nowall", "sp-rej", "gone"):
        assert gone not in ids
    assert "Rejected storey" not in names
    assert {w.Name for w in model.by_type("IfcWall")} == {"long", "short", "slant", "lower"}
    assert len(model.by_type("IfcOpeningElement")) == 5 and len(model.by_type("IfcBuildingStorey")) == 2
    long_wall = _by_name(model, "IfcWall")["long"]
    assert len(long_wall.HasOpenings) == 3


# -- round trip, IDS, determinism, files ---------------------------------------------------------

def _compare(written: Building, back: Building) -> None:
    """Exact-match scoring of `back` (read from the IFC) against `written` (what was exported)."""
    assert back.origin == pytest.approx(written.origin, abs=1e-9)
    for group in ("storeys", "walls", "openings", "slabs", "spaces"):
        assert sorted(e.id for e in getattr(back, group)) == sorted(e.id for e in getattr(written, group)), group
    for storey in written.storeys:
        got = back.storey(storey.id)
        assert (got.name, got.elevation, got.height) == (storey.name or got.name, pytest.approx(storey.elevation),
                                                         pytest.approx(storey.height))
    for wall in written.walls:
        got = back.wall(wall.id)
        assert got.storey_id == wall.storey_id
        assert np.abs(np.subtract(got.start, wall.start)).max() < 1e-4  # sub-millimetre
        assert np.abs(np.subtract(got.end, wall.end)).max() < 1e-4
        for attr in ("thickness", "base_z", "height"):
            assert abs(getattr(got, attr) - getattr(wall, attr)) < 1e-4, (wall.id, attr)
        assert (got.confidence, got.point_support, got.status) == (pytest.approx(wall.confidence),
                                                                   wall.point_support, wall.status)
        if wall.is_external is not None:
            assert got.is_external == wall.is_external
    for opening in written.openings:
        got = next(o for o in back.openings if o.id == opening.id)
        assert (got.wall_id, got.kind) == (opening.wall_id, opening.kind)
        for attr in ("u_start_m", "width_m", "height_m", "sill_m"):
            assert abs(getattr(got, attr) - getattr(opening, attr)) < 1e-4, (opening.id, attr)
        assert abs(back.opening_bottom_z(got) - written.opening_bottom_z(opening)) < 1e-4
        # the IFC adds the door's operation / the window's partitioning, which no scan shows
        assert got.assumed == opening.assumed + ["operation_type" if opening.kind == "door" else "partitioning_type"]
    for slab in written.slabs:
        got = next(s for s in back.slabs if s.id == slab.id)
        assert (got.kind, got.storey_id) == (slab.kind, slab.storey_id)
        assert abs(got.top_z - slab.top_z) < 1e-4 and abs(got.thickness - slab.thickness) < 1e-4
        assert shapely.Polygon(got.outline).symmetric_difference(shapely.Polygon(slab.outline)).area < 1e-4
    for space in written.spaces:
        got = next(s for s in back.spaces if s.id == space.id)
        assert shapely.Polygon(got.outline).symmetric_difference(shapely.Polygon(space.outline)).area < 1e-4
        assert abs(got.height_m - space.height_m) < 1e-4


@pytest.mark.parametrize("name", list(BUILDINGS))
def test_read_back_matches_what_was_written(exported, name):
    _, kept, path, _ = _model(exported, name)
    back = read_ifc(path)
    assert back.warnings == []
    _compare(kept, back)
    try:
        from cloud2ifc.engine.evaluate import evaluate
    except ImportError:
        return
    report = evaluate(back, kept)
    assert report.walls.f1 == 1.0 and report.openings.f1 == 1.0


@pytest.mark.parametrize("name", list(BUILDINGS))
def test_ids_passes(exported, name):
    ids_module = pytest.importorskip("ifctester.ids")
    _, _, _, model = _model(exported, name)
    ids = ids_module.open(str(RESOURCES / "cloud2ifc.ids"), validate=True)
    ids.validate(model)
    failed = [s.name for s in ids.specifications if not s.status]
    assert failed == []


def test_ids_fails_a_wall_without_is_external(exported, tmp_path):
    ids_module = pytest.importorskip("ifctester.ids")
    _, _, path, _ = _model(exported, "box")
    model = ifcopenshell.open(str(path))
    wall = model.by_type("IfcWall")[0]
    for rel in wall.IsDefinedBy:
        if rel.RelatingPropertyDefinition.Name == "Pset_WallCommon":  # shared by its type: this wall only
            others = [o for o in rel.RelatedObjects if o != wall]
            if others:
                rel.RelatedObjects = others
            else:
                model.remove(rel)
    ids = ids_module.open(str(RESOURCES / "cloud2ifc.ids"))
    ids.validate(model)
    failed = [s.name for s in ids.specifications if not s.status]
    assert failed == ["Walls say whether they are external and have a material layer set"]


def test_name_guid_is_ifcopenshells_compressed_uuid5():
    import uuid
    import ifcopenshell.guid
    from cloud2ifc.engine.ifc.guids import name_guid
    namespace = uuid.uuid5(uuid.NAMESPACE_URL, "test")
    rng = np.random.default_rng(3)
    keys = ["", "IfcWall:s0-ext0", "boundary|r1|w2#0", "Bürowand 240 mm"] + \
        ["".join(rng.choice(list("ab|:#$_é0"), size=n)) for n in rng.integers(0, 60, 500)]
    for key in keys:
        assert name_guid(namespace, key) == ifcopenshell.guid.compress(uuid.uuid5(namespace, key).hex)


def test_same_input_same_bytes_and_stable_guids(tmp_path):
    building = box_building(angle_deg=30.0, origin=SURVEY_ORIGIN)
    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir()
    for folder in ("a", "b"):
        write_ifc(box_building(angle_deg=30.0, origin=SURVEY_ORIGIN), tmp_path / folder / "m.ifc", project_params())
        write_ifc(building, tmp_path / folder / "m.ifczip", project_params())
    assert (tmp_path / "a" / "m.ifc").read_bytes() == (tmp_path / "b" / "m.ifc").read_bytes()
    assert (tmp_path / "a" / "m.ifczip").read_bytes() == (tmp_path / "b" / "m.ifczip").read_bytes()
    before = {e.GlobalId: e.is_a() for e in ifcopenshell.open(str(tmp_path / "a" / "m.ifc")).by_type("IfcRoot")}
    assert all(len(g) == 22 for g in before)
    assert len(before) == len(ifcopenshell.open(str(tmp_path / "a" / "m.ifc")).by_type("IfcRoot"))  # unique
    # the user moves one wall's end and deletes a window: everything else keeps its GlobalId
    building.wall("s1-int0").end = [building.wall("s1-int0").end[0] + 0.1, building.wall("s1-int0").end[1]]
    building.openings = [o for o in building.openings if o.id != "s1-w1"]
    after_model = write_ifc(building, tmp_path / "edited.ifc", project_params())
    after = {e.GlobalId for e in after_model.by_type("IfcProduct")}
    products_before = {g for g, cls in before.items() if cls in ("IfcWall", "IfcDoor", "IfcWindow", "IfcSlab",
                                                                 "IfcSpace", "IfcOpeningElement")}
    lost = products_before - after
    assert len(lost) == 2  # the deleted window and its opening
    assert before.keys() != {e.GlobalId for e in after_model.by_type("IfcRoot")}


def _product_guids(building, params):
    from cloud2ifc.engine.ifc.write import build_model
    return {e.Name: e.GlobalId for e in build_model(building, params).by_type("IfcProduct")}


def test_guids_differ_between_projects_with_the_same_element_ids():
    """Two projects that both call their walls "s0-ext0"... share no GlobalId; the same project
    re-registered a few centimetres off keeps all of them; a project_uid survives a rename."""
    first = _product_guids(box_building(n_storeys=1, origin=SURVEY_ORIGIN), project_params())
    other_site = _product_guids(box_building(n_storeys=1, origin=(600000.0, 5400000.0, 0.0)), project_params())
    renamed_params = project_params()
    renamed_params.project.project_name = "Survey 43"
    renamed = _product_guids(box_building(n_storeys=1, origin=SURVEY_ORIGIN), renamed_params)
    assert set(first) == set(other_site) == set(renamed)
    assert not set(first.values()) & set(other_site.values())
    assert not set(first.values()) & set(renamed.values())
    shifted = (SURVEY_ORIGIN[0] + 0.03, SURVEY_ORIGIN[1] - 0.04, SURVEY_ORIGIN[2] + 0.01)
    assert _product_guids(box_building(n_storeys=1, origin=shifted), project_params()) == first
    with_uid = project_params()
    with_uid.project.project_uid = "3f2b1c9e-8d1a-4c57-9a0e-2b6f4d3c1a10"
    kept_uid = _product_guids(box_building(n_storeys=1, origin=SURVEY_ORIGIN), with_uid)
    with_uid.project.project_name = "Renamed survey"
    assert _product_guids(box_building(n_storeys=1, origin=(0.0, 0.0, 0.0)), with_uid) == kept_uid
    assert not set(kept_uid.values()) & set(first.values())


def test_validator_works_without_the_rule_cache_internals(exported, monkeypatch):
    """After an ifcopenshell upgrade that removes the rule executor internals the cache hooks into,
    validation still runs (plain ifcopenshell.validate call) and still finds errors."""
    import types
    import cloud2ifc.engine.ifc.validate as validate_module
    assert validate_module.rules_cache_supported()  # this ifcopenshell: the cache is used
    monkeypatch.setattr(validate_module, "rule_executor", types.SimpleNamespace(run=None))  # no `ast`
    assert not validate_module.rules_cache_supported()
    monkeypatch.setattr(validate_module, "rule_executor", None)  # the module is gone
    assert not validate_module.rules_cache_supported()
    _, _, path, _ = _model(exported, "edge")
    model = ifcopenshell.open(str(path))  # valid (test_file_is_valid_ifc4) but for one broken where-rule:
    model.by_type("IfcOwnerHistory")[0].LastModifiedDate = None  # ADDED needs a date
    errors = validate_ifc(model)  # uncached: about 7 s
    assert len(errors) == 1 and "IfcOwnerHistory" in errors[0]


def test_ifczip_reads_back(tmp_path):
    building = edge_case_building()
    write_ifc(building, tmp_path / "edge.ifczip")
    with zipfile.ZipFile(tmp_path / "edge.ifczip") as archive:
        assert archive.namelist() == ["edge.ifc"]
        assert archive.read("edge.ifc").startswith(b"ISO-10303-21;")
    back = read_ifc(tmp_path / "edge.ifczip")
    assert sorted(w.id for w in back.walls) == ["long", "lower", "short", "slant"]


def test_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "model.ifc"
    path.write_text("old")
    def broken_replace(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr("os.replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_ifc(box_building(n_storeys=1), path)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["model.ifc"]  # no temporary file left behind


def test_bad_paths_raise_input_error(tmp_path):
    from cloud2ifc.engine.errors import InputError
    with pytest.raises(InputError, match="unknown extension"):
        write_ifc(box_building(n_storeys=1), tmp_path / "model.txt")
    with pytest.raises(InputError, match="folder does not exist"):
        write_ifc(box_building(n_storeys=1), tmp_path / "missing" / "model.ifc")
    with pytest.raises(InputError, match="not found"):
        read_ifc(tmp_path / "nothing.ifc")
    (tmp_path / "junk.ifc").write_text("this is not STEP")
    with pytest.raises(InputError, match="junk.ifc"):
        read_ifc(tmp_path / "junk.ifc")


@pytest.mark.slow
def test_reads_a_foreign_ifc4_file():
    from shared_data import IFC_MODELS
    path = IFC_MODELS / "AC20-FZK-Haus.ifc"
    if not path.exists():
        pytest.skip("sample IFC not available")
    back = read_ifc(path)
    assert [(s.name, round(s.elevation, 2)) for s in back.storeys] == [("Erdgeschoss", 0.0), ("Dachgeschoss", 2.7)]
    assert len(back.walls) == 13 and len(back.openings) >= 14
    assert {o.kind for o in back.openings} == {"door", "window"}
    assert all(0.05 < w.thickness < 0.5 for w in back.walls)


def test_500_walls_with_openings_are_all_written(tmp_path):
    """A large model is written whole (its time is measured by bench/bench_ifc_write.py, not here:
    a timed test fails on a loaded machine)."""
    building = grid_building(500)
    model = write_ifc(building, tmp_path / "grid.ifc")
    assert len(model.by_type("IfcWall")) == 500 and len(model.by_type("IfcOpeningElement")) == 500

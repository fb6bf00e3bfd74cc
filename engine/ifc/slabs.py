"""Slabs: IfcSlab BASESLAB (the lowest floor), FLOOR (between storeys) or ROOF, the outline extruded
downwards from the slab's top face, so a storey's floor slab has its top at the storey elevation;
an IfcSlabType with a one-layer IfcMaterialLayerSet per kind and modelled thickness; stairwells and
shafts (Slab.voids) as IfcOpeningElements voiding their slab."""
from __future__ import annotations

import numpy as np
import ifcopenshell
import shapely
from shapely.geometry.polygon import orient

from cloud2ifc.engine.ifc.entities import new, relationship
from cloud2ifc.engine.ifc.properties import SharedPropertySets, add_detection_properties, add_quantity_set
from cloud2ifc.engine.ifc.quantities import body_outline, slab_quantities
from cloud2ifc.engine.ifc.walls import find_joins, modelled_thickness_m, one_layer_set, wall_body_ends
from cloud2ifc.engine.model import Slab, Wall

PREDEFINED_TYPE = {"floor": "BASESLAB", "intermediate": "FLOOR", "roof": "ROOF"}
#: Pset_SlabCommon.IsExternal per kind: the base slab and the roof separate the inside from the
#: ground and the sky; a floor between storeys is inside.
IS_EXTERNAL = {"floor": True, "intermediate": False, "roof": True}
_TYPE_LABEL = {"floor": "Base slab", "intermediate": "Floor", "roof": "Roof"}


#: The walls enclose the storey when the holes inside their bodies (the rooms) are at least this
#: share of the area they enclose with them (a ring of walls with a gap has no hole at all) ...
MIN_ENCLOSED_SHARE = 0.5
#: ... and what they enclose covers at least this share of the slab's traced outline.
MIN_TRACED_COVER = 0.9


def outline_on_wall_faces(walls: list[Wall], traced_outline, join_tolerance_m: float = 0.05,
                          min_enclosed_share: float = MIN_ENCLOSED_SHARE,
                          min_traced_cover: float = MIN_TRACED_COVER) -> list[list[float]] | None:
    """The plan outline [[x, y], ...] (counter-clockwise, straight edges, no collinear vertices) on
    the outer faces of `walls` (one storey's, with their junctions as the IFC models them) for a slab
    traced as `traced_outline`, or None when the walls do not enclose the storey (no walls, or a gap
    in their ring: then they enclose nothing, or only a part of the traced slab)."""
    if len(walls) < 3:
        return None
    ends, _ = wall_body_ends(walls, find_joins(walls, join_tolerance_m))
    bodies = []
    for wall, wall_ends in zip(walls, ends):
        local = np.asarray(body_outline(wall, wall_ends))
        bodies.append(shapely.Polygon(wall.start + local @ np.array([wall.direction, wall.normal])))
    union = shapely.union_all(bodies, grid_size=1e-6)
    parts = list(union.geoms) if union.geom_type == "MultiPolygon" else [union]
    ring = max(parts, key=lambda p: shapely.Polygon(p.exterior).area)
    filled = shapely.Polygon(ring.exterior)
    if sum(shapely.Polygon(h).area for h in ring.interiors) < min_enclosed_share * filled.area:
        return None
    if filled.intersection(shapely.Polygon(traced_outline).buffer(0)).area < min_traced_cover * \
            shapely.Polygon(traced_outline).buffer(0).area:
        return None
    outline = orient(filled.simplify(1e-4), 1.0)
    return [[float(x), float(y)] for x, y in outline.exterior.coords[:-1]]


def slab_type_name(slab: Slab) -> str:
    """ "Floor 300 mm": the kind and the modelled thickness."""
    return f"{_TYPE_LABEL[slab.kind]} {round(modelled_thickness_m(slab.thickness) * 1000)} mm"


def create_slab_types(model: ifcopenshell.file, guids, slabs: list[Slab], material) -> dict[str, object]:
    """One IfcSlabType per kind and modelled thickness, each with a one-layer IfcMaterialLayerSet of
    that thickness in `material`. Returns {type name: IfcSlabType}."""
    types = {}
    for slab in sorted(slabs, key=lambda s: (s.kind, modelled_thickness_m(s.thickness))):
        name = slab_type_name(slab)
        if name in types:
            continue
        slab_type = new(model, "IfcSlabType", GlobalId=guids(f"IfcSlabType:{name}"), Name=name,
                        PredefinedType=PREDEFINED_TYPE[slab.kind])
        relationship(model, guids, "IfcRelAssociatesMaterial", [slab_type],
                     one_layer_set(model, name, material, modelled_thickness_m(slab.thickness)))
        types[name] = slab_type
    return types


def create_slab(model: ifcopenshell.file, guids, shapes, slab: Slab, storey_placement, storey_elevation: float,
                slab_types: dict, shared_psets: SharedPropertySets, measured: dict[str, float] | None = None):
    """IfcSlab placed relative to its storey at z = top_z (outline in local x, y), extruded down by
    its thickness, with its type, a layer set usage (the layer runs down from the top face),
    Pset_SlabCommon (from `shared_psets`: one per type), Qto_SlabBaseQuantities and detection properties (with the `measured`
    thickness when it was rounded). Returns the IfcSlab."""
    placement = shapes.placement(storey_placement, (0.0, 0.0, slab.top_z - storey_elevation))
    ifc_slab = new(model, "IfcSlab", GlobalId=guids(f"IfcSlab:{slab.id}"), Name=slab.id, ObjectType=slab.kind,
                   ObjectPlacement=placement, PredefinedType=PREDEFINED_TYPE[slab.kind],
                   Representation=shapes.product_shape(
                       shapes.outline_representation(slab.outline, slab.thickness, downwards=True)))
    slab_type = slab_types[slab_type_name(slab)]
    relationship(model, guids, "IfcRelDefinesByType", [ifc_slab], slab_type)
    usage = new(model, "IfcMaterialLayerSetUsage", ForLayerSet=slab_type.HasAssociations[0].RelatingMaterial,
                LayerSetDirection="AXIS3", DirectionSense="NEGATIVE", OffsetFromReferenceLine=0.0)
    relationship(model, guids, "IfcRelAssociatesMaterial", [ifc_slab], usage)
    shared_psets.add(ifc_slab, "Pset_SlabCommon", {
        "Reference": ("IfcIdentifier", slab_type_name(slab)),
        "IsExternal": ("IfcBoolean", IS_EXTERNAL[slab.kind]),
    })
    add_quantity_set(model, ifc_slab, "Qto_SlabBaseQuantities", {
        k: ("length" if k in ("Width", "Perimeter") else "area" if "Area" in k else "volume", v)
        for k, v in slab_quantities(slab).items()})
    add_detection_properties(model, ifc_slab, slab, measured=measured)
    create_slab_voids(model, guids, shapes, slab, ifc_slab, placement)
    return ifc_slab


#: How far a slab void's body sticks out of the slab's top and bottom faces, so it cuts cleanly (m).
VOID_MARGIN_M = 0.05


def create_slab_voids(model: ifcopenshell.file, guids, shapes, slab: Slab, ifc_slab, slab_placement) -> None:
    """An IfcOpeningElement (OPENING) per void of `slab` (a stairwell or shaft), its outline extruded
    down through the slab with VOID_MARGIN_M to spare on both faces, voiding it (IfcRelVoidsElement)."""
    for index, void in enumerate(slab.voids):
        opening = new(model, "IfcOpeningElement", GlobalId=guids(f"IfcOpeningElement:{slab.id}:void{index}"),
                      Name=f"Void {slab.id}-{index + 1}", ObjectType="stairwell or shaft",
                      ObjectPlacement=shapes.placement(slab_placement, (0.0, 0.0, VOID_MARGIN_M)),
                      Representation=shapes.product_shape(
                          shapes.outline_representation(void, slab.thickness + 2 * VOID_MARGIN_M, downwards=True)),
                      PredefinedType="OPENING")
        relationship(model, guids, "IfcRelVoidsElement", ifc_slab, opening)

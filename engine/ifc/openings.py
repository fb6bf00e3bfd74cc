"""Openings: IfcOpeningElement (deeper than its wall) voiding the wall, filled by an IfcDoor or
IfcWindow of an IfcDoorType / IfcWindowType per kind and size (sizes within SIZE_TOLERANCE_M share
one), whose bodies (a lining and a leaf or glazing) are the type's representation maps, one per host
wall depth."""
from __future__ import annotations

import numpy as np
import ifcopenshell

from cloud2ifc.engine.ifc.entities import new, relationship
from cloud2ifc.engine.ifc.properties import SharedPropertySets, add_detection_properties, add_quantity_set
from cloud2ifc.engine.ifc.quantities import opening_quantities
from cloud2ifc.engine.model import Opening, Wall

#: How far the void body sticks out of each wall face, so it cuts cleanly in every viewer (m).
OPENING_MARGIN_M = 0.05

_KIND = {"door": ("IfcDoor", "IfcDoorType", "DOOR", "Qto_DoorBaseQuantities"),
         "window": ("IfcWindow", "IfcWindowType", "WINDOW", "Qto_WindowBaseQuantities")}


#: Door/window bodies are as deep as their host wall, rounded down to this step (m), so that one
#: type serves walls of nearly the same thickness and no body sticks out of its wall.
FILLING_DEPTH_STEP_M = 0.005
#: Door lining (the jambs' width and the head's height) and window frame width, in the wall's plane (m).
LINING_WIDTH_M = 0.05
#: Door leaf depth, centred in the lining (m; the wall's depth where that is less).
LEAF_DEPTH_M = 0.04
#: Window glazing depth, centred in the frame (m; the wall's depth where that is less).
GLAZING_DEPTH_M = 0.024


#: Doors (windows) whose widths and heights differ by at most this share a type (m).
SIZE_TOLERANCE_M = 0.05
#: A type's width and height are rounded to this step (m).
TYPE_SIZE_STEP_M = 0.01


def size_name(kind: str, width_m: float, height_m: float) -> str:
    """Name of a door/window type of this size: "Door 900 x 2100" (millimetres)."""
    return f"{kind.capitalize()} {round(width_m * 1000)} x {round(height_m * 1000)}"


def _groups_within(values: np.ndarray, tolerance: float) -> list[np.ndarray]:
    """Indices of `values` in groups of consecutive sorted values spanning at most `tolerance`."""
    order = np.argsort(values, kind="stable")
    groups, first = [[]], None
    for index in order:
        if first is not None and values[index] - first > tolerance + 1e-9:
            groups.append([])
            first = None
        if first is None:
            first = values[index]
        groups[-1].append(index)
    return [np.array(g, int) for g in groups if g]


def type_sizes(openings: list[Opening], tolerance_m: float = SIZE_TOLERANCE_M,
               step_m: float = TYPE_SIZE_STEP_M) -> dict[str, tuple[float, float]]:
    """The (width, height) in m of each opening's type, by opening id: per kind, the openings are
    grouped by width (sorted, each group spanning at most tolerance_m), each width group by height
    the same way; a group's size is its median rounded to step_m. So there are only as many types
    as distinct sizes, and a door measured 0.89 m and one measured 0.91 m are both "Door 900 x ...". """
    result = {}
    for kind in ("door", "window"):
        members = [o for o in openings if o.kind == kind]
        if not members:
            continue
        widths = np.array([o.width_m for o in members])
        heights = np.array([o.height_m for o in members])
        for by_width in _groups_within(widths, tolerance_m):
            width = round(round(float(np.median(widths[by_width])) / step_m) * step_m, 6)
            for by_height in _groups_within(heights[by_width], tolerance_m):
                chosen = by_width[by_height]
                height = round(round(float(np.median(heights[chosen])) / step_m) * step_m, 6)
                for k in chosen:
                    result[members[k].id] = (width, height)
    return result


def filling_depth_m(wall_thickness_m: float, step_m: float = FILLING_DEPTH_STEP_M) -> float:
    """Depth (m) of the door/window body in a wall of this thickness: the thickness rounded down
    to step_m (never more than the wall, at least one step)."""
    return round(max(np.floor(wall_thickness_m / step_m + 1e-9), 1.0) * step_m, 6)


def filling_body(shapes, kind: str, width_m: float, height_m: float, depth_m: float):
    """Body of a door or window in a reveal width_m x height_m and depth_m deep, in x (along the wall)
    0..width_m, y (across) 0..depth_m, z 0..height_m: a lining (door: two jambs and a head; window:
    a frame all round) LINING_WIDTH_M wide filling the reveal's depth, and a leaf (LEAF_DEPTH_M) or
    glazing (GLAZING_DEPTH_M) centred in it. Plain boxes: nothing stands proud of the wall faces, and
    a body is 4-5 extrusions (ifcopenshell's parametric door and window helpers took 20-40 ms each,
    most of an export's time). Returns the Body representation."""
    lining = min(LINING_WIDTH_M, width_m / 4, height_m / 4)
    inner_w, inner_h = width_m - 2 * lining, height_m - lining
    solids = [shapes.box_solid(0.0, 0.0, lining, depth_m, height_m),                    # jambs
              shapes.box_solid(width_m - lining, 0.0, lining, depth_m, height_m),
              shapes.box_solid(lining, 0.0, inner_w, depth_m, lining, height_m - lining)]  # head
    if kind == "door":
        leaf = min(LEAF_DEPTH_M, depth_m)
        solids.append(shapes.box_solid(lining, (depth_m - leaf) / 2, inner_w, leaf, inner_h))
    else:
        inner_h -= lining
        solids.append(shapes.box_solid(lining, 0.0, inner_w, depth_m, lining))            # sill
        glazing = min(GLAZING_DEPTH_M, depth_m)
        solids.append(shapes.box_solid(lining, (depth_m - glazing) / 2, inner_w, glazing, inner_h, lining))
    return shapes.solids_representation(solids)


def create_filling_types(model: ifcopenshell.file, guids, shapes, openings: list[Opening],
                         wall_thickness_m: dict[str, float], materials: dict) -> tuple[dict, dict]:
    """One IfcDoorType / IfcWindowType per kind and size (the openings carry their type's size, see
    type_sizes), with an IfcRepresentationMap per host wall depth (filling_depth_m) holding a body from
    filling_body, and the door or window material of `materials` (engine.ifc.materials).
    wall_thickness_m: {wall id: thickness}. Returns ({type name: type entity},
    {(type name, depth m): (IfcRepresentationMap, y centre of its body in m)}); the y centre
    lets each occurrence sit in the middle of its wall."""
    types, bodies = {}, {}
    keyed = sorted(((size_name(o.kind, o.width_m, o.height_m), filling_depth_m(wall_thickness_m[o.wall_id]), o)
                    for o in openings), key=lambda x: (x[0], x[1]))
    by_kind: dict[str, list] = {}
    for name, depth, opening in keyed:
        _, type_class, predefined, _ = _KIND[opening.kind]
        if name not in types:
            attributes = ({"OperationType": "SINGLE_SWING_LEFT"} if opening.kind == "door"
                          else {"PartitioningType": "SINGLE_PANEL"})
            types[name] = new(model, type_class, GlobalId=guids(f"{type_class}:{name}"), Name=name,
                              PredefinedType=predefined, **attributes)
            by_kind.setdefault(opening.kind, []).append(types[name])
        if (name, depth) in bodies:
            continue
        body = filling_body(shapes, opening.kind, opening.width_m, opening.height_m, depth)
        representation_map = new(model, "IfcRepresentationMap", MappingOrigin=shapes.origin_3d,
                                 MappedRepresentation=body)
        types[name].RepresentationMaps = list(types[name].RepresentationMaps or ()) + [representation_map]
        bodies[(name, depth)] = (representation_map, depth / 2)
    for kind, kind_types in by_kind.items():
        relationship(model, guids, "IfcRelAssociatesMaterial", kind_types, materials[kind][0])
    return types, bodies


def _mapped_body(model: ifcopenshell.file, shapes, representation_map):
    """The occurrence's Body: its type's representation map, placed at the occurrence's origin (by
    the identity transformation all of them share)."""
    item = new(model, "IfcMappedItem", MappingSource=representation_map, MappingTarget=shapes.identity_transform)
    return shapes.product_shape(shapes.representation(shapes.body, "Body", "MappedRepresentation", [item]))


def create_openings(model: ifcopenshell.file, guids, shapes, wall: Wall, ifc_wall, openings: list[Opening],
                    storey_elevation: float, filling_types: tuple[dict, dict], is_external: bool,
                    measured: dict[str, dict[str, float]], containing_storey_products: list,
                    typed: dict[str, list], shared_psets: SharedPropertySets) -> None:
    """For each opening of `wall`: an IfcOpeningElement placed relative to the wall (u along the
    axis, z = storey elevation + sill, absolute), its body wall thickness + 2 * OPENING_MARGIN_M
    deep, IfcRelVoidsElement; an IfcDoor/IfcWindow placed in the opening, centred in the wall,
    with OverallWidth/OverallHeight, its type's body for this wall depth, Pset_DoorCommon /
    Pset_WindowCommon (IsExternal from the host wall; from `shared_psets`: one per type and
    IsExternal), quantities and detection properties (the
    type's operation / partitioning marked as assumed), filling the opening (IfcRelFillsElement).
    filling_types: (types, bodies) from create_filling_types; measured: the measured sizes that
    were rounded to the type's, by opening id (engine.ifc.write.as_modelled). The fillings are appended to
    `containing_storey_products` and to `typed[type name]` (for one IfcRelDefinesByType per type)."""
    types, bodies = filling_types
    depth = wall.thickness + 2 * OPENING_MARGIN_M
    wall_placement = ifc_wall.ObjectPlacement
    for opening in openings:
        ifc_class, _, predefined, qto_name = _KIND[opening.kind]
        z = storey_elevation + opening.sill_m - wall.base_z
        void_placement = shapes.placement(wall_placement, (opening.u_start_m, -wall.thickness / 2 - OPENING_MARGIN_M, z))
        void = new(model, "IfcOpeningElement", GlobalId=guids(f"IfcOpeningElement:{opening.id}"),
                   Name=f"Opening {opening.id}", PredefinedType="OPENING", ObjectPlacement=void_placement,
                   Representation=shapes.product_shape(
                       shapes.box_representation(0.0, 0.0, opening.width_m, depth, opening.height_m)))
        relationship(model, guids, "IfcRelVoidsElement", ifc_wall, void)
        add_quantity_set(model, void, "Qto_OpeningElementBaseQuantities", {
            k: ("area" if k == "Area" else "length", v) for k, v in opening_quantities(opening, depth).items()})

        name = size_name(opening.kind, opening.width_m, opening.height_m)
        representation_map, body_y_centre = bodies[(name, filling_depth_m(wall.thickness))]
        filling = new(model, ifc_class, GlobalId=guids(f"{ifc_class}:{opening.id}"), Name=opening.id, ObjectType=name,
                      ObjectPlacement=shapes.placement(
                          void_placement, (0.0, OPENING_MARGIN_M + wall.thickness / 2 - body_y_centre, 0.0)),
                      Representation=_mapped_body(model, shapes, representation_map), PredefinedType=predefined,
                      OverallWidth=float(opening.width_m), OverallHeight=float(opening.height_m))
        typed.setdefault(name, []).append(filling)
        relationship(model, guids, "IfcRelFillsElement", void, filling)
        shared_psets.add(filling, "Pset_DoorCommon" if opening.kind == "door" else "Pset_WindowCommon", {
            "Reference": ("IfcIdentifier", name),
            "IsExternal": ("IfcBoolean", bool(is_external)),
        })
        add_quantity_set(model, filling, qto_name, {"Width": ("length", opening.width_m),
                                                    "Height": ("length", opening.height_m),
                                                    "Area": ("area", opening.width_m * opening.height_m)})
        add_detection_properties(model, filling, opening,
                                 ["operation_type" if opening.kind == "door" else "partitioning_type"],
                                 measured.get(opening.id))
        containing_storey_products.append(filling)

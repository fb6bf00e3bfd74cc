"""Openings: IfcOpeningElement (deeper than its wall) voiding the wall, filled by an IfcDoor or
IfcWindow whose body comes from its IfcDoorType / IfcWindowType (one per distinct size and host wall depth)."""
from __future__ import annotations

import functools

import numpy as np
import ifcopenshell
import ifcopenshell.api.feature
import ifcopenshell.api.geometry
import ifcopenshell.api.type
import ifcopenshell.geom
import ifcopenshell.api.context
import ifcopenshell.api.project
import ifcopenshell.api.unit

from cloud2ifc.engine.ifc.properties import add_detection_properties, add_quantity_set
from cloud2ifc.engine.ifc.quantities import opening_quantities
from cloud2ifc.engine.model import Opening, Wall

#: How far the void body sticks out of each wall face, so it cuts cleanly in every viewer (m).
OPENING_MARGIN_M = 0.05

_GEOMETRY_SETTINGS = ifcopenshell.geom.settings()

_KIND = {"door": ("IfcDoor", "IfcDoorType", "DOOR", "Qto_DoorBaseQuantities"),
         "window": ("IfcWindow", "IfcWindowType", "WINDOW", "Qto_WindowBaseQuantities")}


#: Door/window bodies are as deep as their host wall, rounded down to this step (m), so that one
#: type serves walls of nearly the same thickness and no body sticks out of its wall.
FILLING_DEPTH_STEP_M = 0.005
#: Door leaf and window frame depth where the wall is deep enough (m): the helpers' defaults.
LEAF_DEPTH_M = 0.035
#: Thinnest door leaf / window frame (m), used in walls too thin for LEAF_DEPTH_M and the handles.
MIN_LEAF_DEPTH_M = 0.01


def size_name(opening: Opening) -> str:
    """Name of a door/window of this clear size, rounded to 1 cm: "Door 900 x 2100 mm"."""
    return (f"{opening.kind.capitalize()} {round(opening.width_m * 100) * 10} x "
            f"{round(opening.height_m * 100) * 10} mm")


def filling_depth_m(wall_thickness_m: float, step_m: float = FILLING_DEPTH_STEP_M) -> float:
    """Depth (m) of the door/window body in a wall of this thickness: the thickness rounded down
    to step_m (never more than the wall, at least one step)."""
    return max(np.floor(wall_thickness_m / step_m + 1e-9), 1.0) * step_m


def type_name(opening: Opening, wall_thickness_m: float) -> str:
    """Type name of a door/window of this size in a wall of this thickness: "Door 900 x 2100 mm, 120 mm deep"."""
    return f"{size_name(opening)}, {round(filling_depth_m(wall_thickness_m) * 1000)} mm deep"


def filling_body(model: ifcopenshell.file, body_context, kind: str, width_m: float, height_m: float,
                 depth_m: float):
    """Body of a door or window (ifcopenshell's representation helpers) whose lining fills the
    reveal of a wall depth_m thick: lining depth = depth_m, no casings (they would stand proud of
    the wall faces), the leaf / frame centred in the lining and made thinner (down to
    MIN_LEAF_DEPTH_M) where the door handles would otherwise stick out of the wall.
    Returns (representation, (y min, y max) of the body in m, note or None)."""
    def build(target_model, context, leaf):
        if kind == "door":
            body = ifcopenshell.api.geometry.add_door_representation(
                target_model, context=context, overall_width=width_m, overall_height=height_m, unit_scale=1.0,
                lining_properties={"LiningDepth": depth_m, "CasingThickness": 0.0, "LiningOffset": 0.0,
                                   "LiningToPanelOffsetY": (depth_m - leaf) / 2},
                panel_properties={"PanelDepth": leaf})
        else:
            body = ifcopenshell.api.geometry.add_window_representation(
                target_model, context=context, overall_width=width_m, overall_height=height_m, unit_scale=1.0,
                lining_properties={"LiningDepth": depth_m, "LiningOffset": 0.0,  # frame at depth + offset - leaf
                                   "LiningToPanelOffsetY": (leaf - depth_m) / 2},
                panel_properties=[{"FrameDepth": leaf}])
        y = np.asarray(ifcopenshell.geom.create_shape(_GEOMETRY_SETTINGS, body).verts).reshape(-1, 3)[:, 1]
        return body, y, float(np.ptp(y)) - depth_m

    leaf = min(LEAF_DEPTH_M, depth_m)
    _, _, excess = build(*_scratch_model(), leaf)  # try the default leaf in a scratch file first
    if excess > 1e-6:  # thinner leaf so that the handles fit in the wall
        leaf = max(leaf - excess, MIN_LEAF_DEPTH_M)
    body, y, excess = build(model, body_context, leaf)
    note = None
    if excess > 1e-6:
        note = (f"{kind} {width_m:.2f} x {height_m:.2f} m: its body is {excess * 1000:.0f} mm deeper than "
                f"its {depth_m * 1000:.0f} mm wall (handles)")
    return body, (float(y.min()), float(y.max())), note


@functools.lru_cache(maxsize=1)
def _scratch_model():
    """(an IFC4 file in metres, its Body context) for trying out door/window bodies."""
    model = ifcopenshell.api.project.create_file(version="IFC4")
    model.createIfcProject(GlobalId="0" * 22)
    ifcopenshell.api.unit.assign_unit(model, units=[ifcopenshell.api.unit.add_si_unit(model, unit_type="LENGTHUNIT")])
    parent = ifcopenshell.api.context.add_context(model, context_type="Model")
    return model, ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                                       target_view="MODEL_VIEW", parent=parent)


def create_filling_types(model: ifcopenshell.file, guids, body_context, openings: list[Opening],
                         wall_thickness_m: dict[str, float]) -> tuple[dict[str, object], list[str]]:
    """One IfcDoorType / IfcWindowType per distinct size (rounded to 1 cm) and host wall depth
    (filling_depth_m), each with a body from filling_body stored as a representation map that every
    occurrence uses. wall_thickness_m: {wall id: thickness}. Returns ({type name: (type entity,
    y centre of its body in m)}, notes); the y centre lets each occurrence sit in the middle of its wall."""
    types, notes = {}, []
    keyed = sorted(((type_name(o, wall_thickness_m[o.wall_id]), o) for o in openings), key=lambda x: x[0])
    for name, opening in keyed:
        if name in types:
            continue
        _, type_class, predefined, _ = _KIND[opening.kind]
        attributes = ({"OperationType": "SINGLE_SWING_LEFT"} if opening.kind == "door"
                      else {"PartitioningType": "SINGLE_PANEL"})
        filling_type = model.create_entity(type_class, GlobalId=guids(f"{type_class}:{name}"), Name=name,
                                           PredefinedType=predefined, **attributes)
        body, (y_min, y_max), note = filling_body(model, body_context, opening.kind, round(opening.width_m, 2),
                                                  round(opening.height_m, 2),
                                                  filling_depth_m(wall_thickness_m[opening.wall_id]))
        if note:
            notes.append(note)
        ifcopenshell.api.geometry.assign_representation(model, product=filling_type, representation=body)
        types[name] = (filling_type, (y_min + y_max) / 2)
    return types, notes


def create_openings(model: ifcopenshell.file, guids, shapes, wall: Wall, ifc_wall, openings: list[Opening],
                    storey_elevation: float, filling_types: dict, containing_storey_products: list) -> None:
    """For each opening of `wall`: an IfcOpeningElement placed relative to the wall (u along the
    axis, z = storey elevation + sill, absolute), its body wall thickness + 2 * OPENING_MARGIN_M
    deep, IfcRelVoidsElement; an IfcDoor/IfcWindow placed in the opening, centred in the wall,
    with OverallWidth/OverallHeight, its type, quantities and detection properties, filling the
    opening (IfcRelFillsElement). The fillings are appended to `containing_storey_products`."""
    depth = wall.thickness + 2 * OPENING_MARGIN_M
    for opening in openings:
        ifc_class, _, predefined, qto_name = _KIND[opening.kind]
        void = model.create_entity("IfcOpeningElement", GlobalId=guids(f"IfcOpeningElement:{opening.id}"),
                                   Name=f"Opening {opening.id}", PredefinedType="OPENING")
        void.Representation = shapes.product_shape(
            shapes.box_representation(0.0, 0.0, opening.width_m, depth, opening.height_m))
        ifcopenshell.api.feature.add_feature(model, feature=void, element=ifc_wall)
        z = storey_elevation + opening.sill_m - wall.base_z
        void.ObjectPlacement = shapes.placement(ifc_wall.ObjectPlacement,
                                                (opening.u_start_m, -wall.thickness / 2 - OPENING_MARGIN_M, z))
        add_quantity_set(model, void, "Qto_OpeningElementBaseQuantities", {
            k: ("area" if k == "Area" else "length", v) for k, v in opening_quantities(opening, depth).items()})

        filling = model.create_entity(ifc_class, GlobalId=guids(f"{ifc_class}:{opening.id}"), Name=opening.id,
                                      PredefinedType=predefined, OverallWidth=float(opening.width_m),
                                      OverallHeight=float(opening.height_m))
        filling_type, body_y_centre = filling_types[type_name(opening, wall.thickness)]
        ifcopenshell.api.type.assign_type(model, related_objects=[filling], relating_type=filling_type)
        ifcopenshell.api.feature.add_filling(model, opening=void, element=filling)
        filling.ObjectPlacement = shapes.placement(
            void.ObjectPlacement, (0.0, OPENING_MARGIN_M + wall.thickness / 2 - body_y_centre, 0.0))
        add_quantity_set(model, filling, qto_name, {"Width": ("length", opening.width_m),
                                                    "Height": ("length", opening.height_m),
                                                    "Area": ("area", opening.width_m * opening.height_m)})
        add_detection_properties(model, filling, opening)
        containing_storey_products.append(filling)

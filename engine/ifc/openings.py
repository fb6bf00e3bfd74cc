"""Openings: IfcOpeningElement (deeper than its wall) voiding the wall, filled by an IfcDoor or
IfcWindow whose body comes from its IfcDoorType / IfcWindowType (one per distinct size)."""
from __future__ import annotations

import numpy as np
import ifcopenshell
import ifcopenshell.api.feature
import ifcopenshell.api.geometry
import ifcopenshell.api.type
import ifcopenshell.geom

from engine.ifc.guids import guid_for
from engine.ifc.properties import add_detection_properties, add_quantity_set
from engine.ifc.quantities import opening_quantities
from engine.model import Opening, Wall

#: How far the void body sticks out of each wall face, so it cuts cleanly in every viewer (m).
OPENING_MARGIN_M = 0.05

_GEOMETRY_SETTINGS = ifcopenshell.geom.settings()

_KIND = {"door": ("IfcDoor", "IfcDoorType", "DOOR", "Qto_DoorBaseQuantities"),
         "window": ("IfcWindow", "IfcWindowType", "WINDOW", "Qto_WindowBaseQuantities")}


def size_name(opening: Opening) -> str:
    """Type name of a door/window of this clear size, rounded to 1 cm: "Door 900 x 2100 mm"."""
    return (f"{opening.kind.capitalize()} {round(opening.width_m * 100) * 10} x "
            f"{round(opening.height_m * 100) * 10} mm")


def create_filling_types(model: ifcopenshell.file, body_context, openings: list[Opening]) -> dict[str, object]:
    """One IfcDoorType / IfcWindowType per distinct size (rounded to 1 cm), each with a body
    (lining, panel or glass) from ifcopenshell's door/window representation helpers, stored as a
    representation map that every occurrence uses. Returns {type name: (type entity, y centre of
    its body in m)}; the y centre lets each occurrence sit in the middle of its wall."""
    types = {}
    for opening in sorted(openings, key=size_name):
        name = size_name(opening)
        if name in types:
            continue
        _, type_class, predefined, _ = _KIND[opening.kind]
        width, height = round(opening.width_m, 2), round(opening.height_m, 2)
        attributes = ({"OperationType": "SINGLE_SWING_LEFT"} if opening.kind == "door"
                      else {"PartitioningType": "SINGLE_PANEL"})
        filling_type = model.create_entity(type_class, GlobalId=guid_for(f"{type_class}:{name}"), Name=name,
                                           PredefinedType=predefined, **attributes)
        if opening.kind == "door":
            body = ifcopenshell.api.geometry.add_door_representation(
                model, context=body_context, overall_width=width, overall_height=height, unit_scale=1.0)
        else:
            body = ifcopenshell.api.geometry.add_window_representation(
                model, context=body_context, overall_width=width, overall_height=height, unit_scale=1.0)
        ifcopenshell.api.geometry.assign_representation(model, product=filling_type, representation=body)
        y = np.asarray(ifcopenshell.geom.create_shape(_GEOMETRY_SETTINGS, body).verts).reshape(-1, 3)[:, 1]
        types[name] = (filling_type, float(y.min() + y.max()) / 2)
    return types


def create_openings(model: ifcopenshell.file, shapes, wall: Wall, ifc_wall, openings: list[Opening],
                    storey_elevation: float, filling_types: dict, containing_storey_products: list) -> None:
    """For each opening of `wall`: an IfcOpeningElement placed relative to the wall (u along the
    axis, z = storey elevation + sill, absolute), its body wall thickness + 2 * OPENING_MARGIN_M
    deep, IfcRelVoidsElement; an IfcDoor/IfcWindow placed in the opening, centred in the wall,
    with OverallWidth/OverallHeight, its type, quantities and detection properties, filling the
    opening (IfcRelFillsElement). The fillings are appended to `containing_storey_products`."""
    depth = wall.thickness + 2 * OPENING_MARGIN_M
    for opening in openings:
        ifc_class, _, predefined, qto_name = _KIND[opening.kind]
        void = model.create_entity("IfcOpeningElement", GlobalId=guid_for(f"IfcOpeningElement:{opening.id}"),
                                   Name=f"Opening {opening.id}", PredefinedType="OPENING")
        void.Representation = shapes.product_shape(
            shapes.box_representation(0.0, 0.0, opening.width_m, depth, opening.height_m))
        ifcopenshell.api.feature.add_feature(model, feature=void, element=ifc_wall)
        z = storey_elevation + opening.sill_m - wall.base_z
        void.ObjectPlacement = shapes.placement(ifc_wall.ObjectPlacement,
                                                (opening.u_start_m, -wall.thickness / 2 - OPENING_MARGIN_M, z))
        add_quantity_set(model, void, "Qto_OpeningElementBaseQuantities", {
            k: ("area" if k == "Area" else "length", v) for k, v in opening_quantities(opening, depth).items()})

        filling = model.create_entity(ifc_class, GlobalId=guid_for(f"{ifc_class}:{opening.id}"), Name=opening.id,
                                      PredefinedType=predefined, OverallWidth=float(opening.width_m),
                                      OverallHeight=float(opening.height_m))
        filling_type, body_y_centre = filling_types[size_name(opening)]
        ifcopenshell.api.type.assign_type(model, related_objects=[filling], relating_type=filling_type)
        ifcopenshell.api.feature.add_filling(model, opening=void, element=filling)
        filling.ObjectPlacement = shapes.placement(
            void.ObjectPlacement, (0.0, OPENING_MARGIN_M + wall.thickness / 2 - body_y_centre, 0.0))
        add_quantity_set(model, filling, qto_name, {"Width": ("length", opening.width_m),
                                                    "Height": ("length", opening.height_m),
                                                    "Area": ("area", opening.width_m * opening.height_m)})
        add_detection_properties(model, filling, opening)
        containing_storey_products.append(filling)

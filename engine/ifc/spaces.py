"""Spaces: IfcSpace per room, aggregated under its storey, its footprint extruded to the room height."""
from __future__ import annotations

import ifcopenshell

from cloud2ifc.engine.ifc.entities import new
from cloud2ifc.engine.ifc.properties import add_detection_properties, add_property_set, add_quantity_set
from cloud2ifc.engine.ifc.quantities import space_quantities
from cloud2ifc.engine.model import Space


def create_space(model: ifcopenshell.file, guids, shapes, space: Space, ifc_storey, index: int, style):
    """IfcSpace (INTERNAL) placed on the floor of `ifc_storey` (relative to the storey), the
    outline extruded up by height_m and drawn in `style` (an IfcSurfaceStyle), with
    Pset_SpaceCommon, Qto_SpaceBaseQuantities and detection properties. The caller aggregates it
    under the storey. Returns the IfcSpace."""
    body = shapes.outline_representation(space.outline, space.height_m)
    new(model, "IfcStyledItem", Item=body.Items[0], Styles=[style], Name=style.Name)
    name = space.name or f"Room {index + 1}"
    ifc_space = new(model, "IfcSpace", GlobalId=guids(f"IfcSpace:{space.id}"), Name=name, LongName=space.name or None,
                    ObjectPlacement=shapes.placement(ifc_storey.ObjectPlacement, (0.0, 0.0, 0.0)),
                    Representation=shapes.product_shape(body), CompositionType="ELEMENT", PredefinedType="INTERNAL")
    add_property_set(model, ifc_space, "Pset_SpaceCommon", {
        "Reference": ("IfcIdentifier", name),
        "IsExternal": ("IfcBoolean", False),
    })
    add_quantity_set(model, ifc_space, "Qto_SpaceBaseQuantities", {
        k: ("length" if k in ("Height", "GrossPerimeter") else "area" if "Area" in k else "volume", v)
        for k, v in space_quantities(space).items()})
    add_detection_properties(model, ifc_space, space)
    return ifc_space

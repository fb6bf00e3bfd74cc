"""Spaces: IfcSpace per room, aggregated under its storey, its footprint extruded to the room height."""
from __future__ import annotations

import ifcopenshell
import ifcopenshell.api.aggregate

import ifcopenshell.api.style

from cloud2ifc.engine.ifc.properties import add_detection_properties, add_property_set, add_quantity_set
from cloud2ifc.engine.ifc.quantities import space_quantities
from cloud2ifc.engine.model import Space


def create_space(model: ifcopenshell.file, guids, shapes, space: Space, ifc_storey, index: int, style):
    """IfcSpace (INTERNAL) aggregated under `ifc_storey` and placed on its floor (relative to the
    storey), the outline extruded up by height_m and drawn in `style` (an IfcSurfaceStyle), with
    Pset_SpaceCommon, Qto_SpaceBaseQuantities and detection properties. Returns the IfcSpace."""
    ifc_space = model.create_entity("IfcSpace", GlobalId=guids(f"IfcSpace:{space.id}"),
                                    Name=space.name or f"Room {index + 1}", LongName=space.name or None,
                                    CompositionType="ELEMENT", PredefinedType="INTERNAL")
    body = shapes.outline_representation(space.outline, space.height_m)
    ifcopenshell.api.style.assign_representation_styles(model, shape_representation=body, styles=[style])
    ifc_space.Representation = shapes.product_shape(body)
    ifcopenshell.api.aggregate.assign_object(model, products=[ifc_space], relating_object=ifc_storey)
    ifc_space.ObjectPlacement = shapes.placement(ifc_storey.ObjectPlacement, (0.0, 0.0, 0.0))
    add_property_set(model, ifc_space, "Pset_SpaceCommon", {
        "Reference": ("IfcIdentifier", ifc_space.Name),
        "IsExternal": ("IfcBoolean", False),
    })
    add_quantity_set(model, ifc_space, "Qto_SpaceBaseQuantities", {
        k: ("length" if k in ("Height", "GrossPerimeter") else "area" if "Area" in k else "volume", v)
        for k, v in space_quantities(space).items()})
    add_detection_properties(model, ifc_space, space)
    return ifc_space

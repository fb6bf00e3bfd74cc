"""Slabs: IfcSlab FLOOR (lowest and intermediate) or ROOF, the outline extruded downwards from the
slab's top face, so a storey's floor slab has its top at the storey elevation."""
from __future__ import annotations

import ifcopenshell

from cloud2ifc.engine.ifc.properties import add_detection_properties, add_quantity_set
from cloud2ifc.engine.ifc.quantities import slab_quantities
from cloud2ifc.engine.model import Slab

PREDEFINED_TYPE = {"floor": "FLOOR", "intermediate": "FLOOR", "roof": "ROOF"}


def create_slab(model: ifcopenshell.file, guids, shapes, slab: Slab, storey_placement, storey_elevation: float):
    """IfcSlab placed relative to its storey at z = top_z (outline in local x, y), extruded down by
    its thickness, with Qto_SlabBaseQuantities and detection properties. Returns the IfcSlab."""
    ifc_slab = model.create_entity("IfcSlab", GlobalId=guids(f"IfcSlab:{slab.id}"), Name=slab.id,
                                   ObjectType=slab.kind, PredefinedType=PREDEFINED_TYPE[slab.kind])
    ifc_slab.Representation = shapes.product_shape(
        shapes.outline_representation(slab.outline, slab.thickness, downwards=True))
    ifc_slab.ObjectPlacement = shapes.placement(storey_placement, (0.0, 0.0, slab.top_z - storey_elevation))
    add_quantity_set(model, ifc_slab, "Qto_SlabBaseQuantities", {
        k: ("length" if k in ("Width", "Perimeter") else "area" if "Area" in k else "volume", v)
        for k, v in slab_quantities(slab).items()})
    add_detection_properties(model, ifc_slab, slab)
    return ifc_slab

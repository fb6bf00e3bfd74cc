"""Slabs: IfcSlab BASESLAB (the lowest floor), FLOOR (between storeys) or ROOF, the outline extruded
downwards from the slab's top face, so a storey's floor slab has its top at the storey elevation;
an IfcSlabType with a one-layer IfcMaterialLayerSet per kind and modelled thickness."""
from __future__ import annotations

import ifcopenshell
import ifcopenshell.api.material

from cloud2ifc.engine.ifc.properties import add_detection_properties, add_property_set, add_quantity_set
from cloud2ifc.engine.ifc.quantities import slab_quantities
from cloud2ifc.engine.ifc.walls import modelled_thickness_m
from cloud2ifc.engine.model import Slab

PREDEFINED_TYPE = {"floor": "BASESLAB", "intermediate": "FLOOR", "roof": "ROOF"}
#: Pset_SlabCommon.IsExternal per kind: the base slab and the roof separate the inside from the
#: ground and the sky; a floor between storeys is inside.
IS_EXTERNAL = {"floor": True, "intermediate": False, "roof": True}
_TYPE_LABEL = {"floor": "Base slab", "intermediate": "Floor", "roof": "Roof"}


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
        slab_type = model.create_entity("IfcSlabType", GlobalId=guids(f"IfcSlabType:{name}"), Name=name,
                                        PredefinedType=PREDEFINED_TYPE[slab.kind])
        layer_set = ifcopenshell.api.material.add_material_set(model, name=name, set_type="IfcMaterialLayerSet")
        layer = ifcopenshell.api.material.add_layer(model, layer_set=layer_set, material=material)
        ifcopenshell.api.material.edit_layer(model, layer=layer,
                                             attributes={"LayerThickness": modelled_thickness_m(slab.thickness)})
        ifcopenshell.api.material.assign_material(model, products=[slab_type], material=layer_set)
        types[name] = slab_type
    return types


def create_slab(model: ifcopenshell.file, guids, shapes, slab: Slab, storey_placement, storey_elevation: float,
                slab_types: dict, measured: dict[str, float] | None = None):
    """IfcSlab placed relative to its storey at z = top_z (outline in local x, y), extruded down by
    its thickness, with its type, a layer set usage (the layer runs down from the top face),
    Pset_SlabCommon, Qto_SlabBaseQuantities and detection properties (with the `measured`
    thickness when it was rounded). Returns the IfcSlab."""
    ifc_slab = model.create_entity("IfcSlab", GlobalId=guids(f"IfcSlab:{slab.id}"), Name=slab.id,
                                   ObjectType=slab.kind, PredefinedType=PREDEFINED_TYPE[slab.kind])
    ifc_slab.Representation = shapes.product_shape(
        shapes.outline_representation(slab.outline, slab.thickness, downwards=True))
    ifc_slab.ObjectPlacement = shapes.placement(storey_placement, (0.0, 0.0, slab.top_z - storey_elevation))
    slab_type = slab_types[slab_type_name(slab)]
    model.create_entity("IfcRelDefinesByType", GlobalId=guids(f"type|{slab.id}"), RelatedObjects=[ifc_slab],
                        RelatingType=slab_type)
    usage = model.create_entity("IfcMaterialLayerSetUsage",
                                ForLayerSet=slab_type.HasAssociations[0].RelatingMaterial,
                                LayerSetDirection="AXIS3", DirectionSense="NEGATIVE", OffsetFromReferenceLine=0.0)
    model.create_entity("IfcRelAssociatesMaterial", GlobalId=guids(f"material|{slab.id}"),
                        RelatedObjects=[ifc_slab], RelatingMaterial=usage)
    add_property_set(model, ifc_slab, "Pset_SlabCommon", {
        "Reference": ("IfcIdentifier", slab_type_name(slab)),
        "IsExternal": ("IfcBoolean", IS_EXTERNAL[slab.kind]),
    })
    add_quantity_set(model, ifc_slab, "Qto_SlabBaseQuantities", {
        k: ("length" if k in ("Width", "Perimeter") else "area" if "Area" in k else "volume", v)
        for k, v in slab_quantities(slab).items()})
    add_detection_properties(model, ifc_slab, slab, measured=measured)
    return ifc_slab

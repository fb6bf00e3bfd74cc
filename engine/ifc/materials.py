"""Presentation: materials with surface styles (what the scan cannot tell, the wall's build-up or
the slab's concrete, stays "unidentified", but every element gets a material and a colour, so BIM
tools draw and schedule it like a modelled one) and presentation layers per element class."""
from __future__ import annotations

import ifcopenshell
import ifcopenshell.api.material
import ifcopenshell.api.style

#: use -> (material name, IFC material category, RGB 0..1, transparency 0..1).
MATERIALS = {
    "wall": ("Unidentified wall material", "not classified", (0.80, 0.78, 0.74), 0.0),
    "slab": ("Unidentified slab material", "concrete", (0.66, 0.66, 0.66), 0.0),
    "door": ("Unidentified door material", "wood", (0.62, 0.45, 0.29), 0.0),
    "window": ("Window glazing", "glass", (0.60, 0.78, 0.90), 0.6),
}
#: Spaces have no material, only a see-through colour on their bodies: (name, RGB 0..1, transparency).
SPACE_STYLE = ("Space", (0.45, 0.70, 0.45), 0.85)


def create_style(model: ifcopenshell.file, name: str, rgb, transparency: float) -> ifcopenshell.entity_instance:
    """An IfcSurfaceStyle with one IfcSurfaceStyleShading (colour, transparency 0..1)."""
    style = ifcopenshell.api.style.add_style(model, name=name)
    colour = {"Name": None, "Red": rgb[0], "Green": rgb[1], "Blue": rgb[2]}
    ifcopenshell.api.style.add_surface_style(model, style=style, ifc_class="IfcSurfaceStyleShading",
                                             attributes={"SurfaceColour": colour, "Transparency": transparency})
    return style


def create_materials(model: ifcopenshell.file, body_context) -> dict[str, ifcopenshell.entity_instance]:
    """One IfcMaterial per entry of MATERIALS, each with an IfcSurfaceStyle (shading colour and
    transparency) assigned in the Body context. Returns {use: (IfcMaterial, IfcSurfaceStyle)}."""
    result = {}
    for use, (name, category, rgb, transparency) in MATERIALS.items():
        material = ifcopenshell.api.material.add_material(model, name=name, category=category)
        style = create_style(model, name, rgb, transparency)
        ifcopenshell.api.style.assign_material_style(model, material=material, style=style, context=body_context)
        result[use] = (material, style)
    return result


#: Presentation layer per element class (what a modeller switches on and off in a view).
LAYERS = {"IfcWall": "Walls", "IfcSlab": "Slabs", "IfcDoor": "Doors", "IfcWindow": "Windows",
          "IfcSpace": "Spaces", "IfcOpeningElement": "Openings"}


def assign_presentation_layers(model: ifcopenshell.file) -> None:
    """One IfcPresentationLayerAssignment per entry of LAYERS holding every representation of
    the products of that class (none for a class without products)."""
    for ifc_class, name in LAYERS.items():
        representations = [r for p in model.by_type(ifc_class, include_subtypes=False) if p.Representation
                            for r in p.Representation.Representations]
        if representations:
            model.create_entity("IfcPresentationLayerAssignment", Name=name, AssignedItems=representations)

"""Property sets and element quantities, created directly (one entity per value) because the
exporter writes thousands of them and ifcopenshell.api.pset is template-driven and slow."""
from __future__ import annotations

from typing import Any

import ifcopenshell

from cloud2ifc.engine.ifc.entities import new
from cloud2ifc.engine.ifc.guids import derived_guid
from cloud2ifc.engine.model import Element

#: Name of the property set carrying each element's detection provenance.
DETECTION_PSET = "Cloud2IFC_Detection"

_QUANTITY_CLASS = {"length": ("IfcQuantityLength", "LengthValue"),
                   "area": ("IfcQuantityArea", "AreaValue"),
                   "volume": ("IfcQuantityVolume", "VolumeValue"),
                   "count": ("IfcQuantityCount", "CountValue")}


def add_property_set(model: ifcopenshell.file, product: ifcopenshell.entity_instance, name: str,
                     values: dict[str, tuple[str, Any]]) -> ifcopenshell.entity_instance:
    """Attach IfcPropertySet `name` to `product`. values: property name -> (IFC value type such as
    "IfcBoolean", value); None values are left out (unknown). Returns the IfcPropertySet."""
    properties = [new(model, "IfcPropertySingleValue", Name=key, NominalValue=new(model, kind, wrappedValue=value))
                  for key, (kind, value) in values.items() if value is not None]
    pset = new(model, "IfcPropertySet", GlobalId=derived_guid(f"{product.GlobalId}|{name}"), Name=name,
               HasProperties=properties)
    _define_by(model, product, pset)
    return pset


def add_quantity_set(model: ifcopenshell.file, product: ifcopenshell.entity_instance, name: str,
                     values: dict[str, tuple[str, float]]) -> ifcopenshell.entity_instance:
    """Attach IfcElementQuantity `name` (e.g. "Qto_WallBaseQuantities") to `product`. values:
    quantity name -> ("length" | "area" | "volume" | "count", value in metres / m2 / m3).
    Returns the IfcElementQuantity."""
    quantities = []
    for key, (kind, value) in values.items():
        cls, attribute = _QUANTITY_CLASS[kind]
        quantities.append(new(model, cls, Name=key, **{attribute: float(value)}))
    qto = new(model, "IfcElementQuantity", GlobalId=derived_guid(f"{product.GlobalId}|{name}"), Name=name,
              MethodOfMeasurement="cloud2ifc: from the detected geometry", Quantities=quantities)
    _define_by(model, product, qto)
    return qto


def add_detection_properties(model: ifcopenshell.file, product: ifcopenshell.entity_instance,
                             element: Element, extra_assumed: list[str] | None = None,
                             measured: dict[str, float] | None = None) -> ifcopenshell.entity_instance:
    """The Cloud2IFC_Detection property set: the element's id, detection confidence, supporting
    point count, review status, the values that were assumed rather than measured, and the
    measured sizes (m) that the model rounded to its type's, e.g. {"MeasuredThickness": 0.238}."""
    assumed = list(element.assumed) + [a for a in (extra_assumed or []) if a not in element.assumed]
    values = {
        "ElementId": ("IfcIdentifier", element.id),
        "Confidence": ("IfcNormalisedRatioMeasure", float(min(max(element.confidence, 0.0), 1.0))),
        "PointSupport": ("IfcCountMeasure", int(element.point_support)),
        "ReviewStatus": ("IfcLabel", element.status),
        "AssumedValues": ("IfcText", ", ".join(assumed)),
    }
    for name, value in sorted((measured or {}).items()):
        values[name] = ("IfcPositiveLengthMeasure", float(value))
    return add_property_set(model, product, DETECTION_PSET, values)


def _define_by(model, product, definition) -> None:
    new(model, "IfcRelDefinesByProperties", GlobalId=derived_guid(f"rel|{definition.GlobalId}"),
        RelatedObjects=[product], RelatingPropertyDefinition=definition)

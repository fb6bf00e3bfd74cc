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
    pset = _property_set(model, derived_guid(f"{product.GlobalId}|{name}"), name, values)
    _define_by(model, [product], pset)
    return pset


def _property_set(model: ifcopenshell.file, guid: str, name: str, values: dict[str, tuple[str, Any]]):
    properties = [new(model, "IfcPropertySingleValue", Name=key, NominalValue=new(model, kind, wrappedValue=value))
                  for key, (kind, value) in values.items() if value is not None]
    return new(model, "IfcPropertySet", GlobalId=guid, Name=name, HasProperties=properties)


class SharedPropertySets:
    """Property sets whose values many elements have in common (a type's, such as Pset_WallCommon's
    Reference and IsExternal): one IfcPropertySet per name and values, related to all its
    elements by one IfcRelDefinesByProperties, as authoring tools share type-level values
    (ifcopenshell.api.pset.unshare_pset gives an element its own copy to edit). guids: the
    project's GuidSource; the set's GlobalId follows from its name and values."""

    def __init__(self, model: ifcopenshell.file, guids):
        self.model = model
        self.guids = guids
        self._sets: dict[tuple, tuple[ifcopenshell.entity_instance, list]] = {}

    def add(self, product: ifcopenshell.entity_instance, name: str,
            values: dict[str, tuple[str, Any]]) -> ifcopenshell.entity_instance:
        """Give `product` the property set `name` with these values (as in add_property_set), the
        one shared by every product given the same. relate_all relates them. Returns the IfcPropertySet."""
        key = (name, tuple(values.items()))
        if key not in self._sets:
            guid = self.guids("pset|" + "|".join([name] + [f"{k}={kind}:{v!r}" for k, (kind, v) in values.items()]))
            self._sets[key] = (_property_set(self.model, guid, name, values), [])
        self._sets[key][1].append(product)
        return self._sets[key][0]

    def relate_all(self) -> None:
        """One IfcRelDefinesByProperties per shared set, relating every product given it."""
        for pset, products in self._sets.values():
            _define_by(self.model, products, pset)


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
    _define_by(model, [product], qto)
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


def _define_by(model, products: list, definition) -> None:
    new(model, "IfcRelDefinesByProperties", GlobalId=derived_guid(f"rel|{definition.GlobalId}"),
        RelatedObjects=products, RelatingPropertyDefinition=definition)

"""Deterministic GlobalIds: the same element id always gets the same GlobalId, so re-exporting a
building after an edit keeps the GlobalIds of every unchanged element (and of its relationships)."""
from __future__ import annotations

import uuid

import ifcopenshell
import ifcopenshell.guid

#: Namespace of every cloud2ifc GlobalId (uuid5 of this namespace and an element key).
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "https://cloud2ifc/ifc/globalid")


def guid_for(key: str) -> str:
    """The 22-character IFC GlobalId of `key` (for example "IfcWall:w-12")."""
    return ifcopenshell.guid.compress(uuid.uuid5(GUID_NAMESPACE, key).hex)


#: Relationships that ifcopenshell.api helpers create with random GlobalIds.
API_RELATIONSHIPS = ("IfcRelAggregates", "IfcRelVoidsElement", "IfcRelFillsElement", "IfcRelDefinesByType",
                     "IfcRelAssociatesMaterial", "IfcRelContainedInSpatialStructure")


def stabilise_relationship_guids(model: ifcopenshell.file, classes=API_RELATIONSHIPS) -> None:
    """Give every relationship of `classes` a GlobalId derived from its class and the GlobalIds of
    the objects it relates (the ifcopenshell.api helpers create them with random ones). Elements
    must already carry their final GlobalIds. Returns nothing; edits `model` in place."""
    used: set[str] = set()
    for root in model.by_type("IfcRoot"):
        if root.is_a() not in classes:
            used.add(root.GlobalId)
    rels = sorted((r for c in classes for r in model.by_type(c)), key=lambda r: r.id())
    for rel in rels:
        parts = [rel.is_a()]
        for value in list(rel)[4:]:  # skip GlobalId, OwnerHistory, Name, Description
            parts.append(_reference_key(value))
        key = "|".join(parts)
        guid, n = guid_for(key), 1
        while guid in used:  # identical relationships twice: still deterministic (creation order)
            guid, n = guid_for(f"{key}#{n}"), n + 1
        used.add(guid)
        rel.GlobalId = guid


def _reference_key(value) -> str:
    if isinstance(value, ifcopenshell.entity_instance):
        return value.GlobalId if hasattr(value, "GlobalId") else value.is_a()
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(sorted(_reference_key(v) for v in value)) + "]"
    return str(value)

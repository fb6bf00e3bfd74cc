"""Direct entity creation for the exporter: ifcopenshell's create_entity and attribute assignment
look up the entity's file and its undo transaction in Python for every value (about 25 us an
entity, most of an export's time); setting the values on the new instance directly takes a
fifth of that. The exporter keeps no undo history, so nothing is lost by skipping it."""
from __future__ import annotations

from typing import Any

import ifcopenshell

from cloud2ifc.engine.ifc.guids import relationship_key

#: get_argument_index's answer for a name the class does not have.
_NO_ATTRIBUTE = 0xFFFFFFFF
#: {(schema, class, attribute name): attribute index}, filled on first use.
_INDEX: dict[tuple[str, str, str], int] = {}


def new(model: ifcopenshell.file, ifc_class: str, **attributes: Any) -> ifcopenshell.entity_instance:
    """A new `ifc_class` entity in `model` with these attributes by name (None values are left
    unset, as create_entity does). AttributeError names a class without such an attribute."""
    entity = model.create(ifc_class, -1)
    schema = model.schema_identifier
    for name, value in attributes.items():
        if value is None:
            continue
        index = _INDEX.get((schema, ifc_class, name))
        if index is None:
            index = entity.get_argument_index(name)
            if index == _NO_ATTRIBUTE:
                raise AttributeError(f"{ifc_class} has no attribute {name!r}")
            _INDEX[(schema, ifc_class, name)] = index
        entity.set_attribute_value_py(index, value)
    return entity


def relationship(model: ifcopenshell.file, guids, ifc_class: str, *related) -> ifcopenshell.entity_instance:
    """A new relationship of `ifc_class` whose attributes after Description are `related` (in the
    schema's order, e.g. RelatingBuildingElement, RelatedOpeningElement for IfcRelVoidsElement),
    with the GlobalId engine.ifc.guids.relationship_key derives from them. guids: the project's
    GuidSource."""
    entity = model.create(ifc_class, -1)
    entity.set_attribute_value_py(0, guids(relationship_key(ifc_class, *related)))
    for index, value in enumerate(related, start=4):
        entity.set_attribute_value_py(index, value)
    return entity


def assign_types(model: ifcopenshell.file, guids, types: dict, typed: dict[str, list]) -> None:
    """One IfcRelDefinesByType per type with all its occurrences: types {type name: type entity},
    typed {type name: [occurrences]}."""
    for name in sorted(typed):
        relationship(model, guids, "IfcRelDefinesByType", typed[name], types[name])

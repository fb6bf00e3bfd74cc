"""Checks of a .c2i project document before anything of it is used: a hand-edited or damaged file is
refused with one InputError naming the file and the field, never half opened.

`check_document(doc, path)` checks the JSON values the project keeps (sources, origin, the Building,
the edits and their anchors, stages, timings, warnings, the sidecar's name): types, finite numbers,
element fields, references between elements. Products and diagnostics are checked where they are
decoded (`Project.load`).
"""
from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from typing import Any

from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.edits import KINDS
from cloud2ifc.engine.model import STATUSES, Building, Opening, Slab, Space, Storey, Wall

_ELEMENTS = {"storeys": Storey, "slabs": Slab, "walls": Wall, "openings": Opening, "spaces": Space}
#: The fields that place an element: an element without one of them cannot be shown or exported.
_REQUIRED = {
    Storey: ("id", "elevation", "height"),
    Slab: ("id", "kind", "top_z", "thickness", "outline"),
    Wall: ("id", "start", "end", "thickness", "base_z", "height"),
    Opening: ("id", "wall_id", "kind", "u_start_m", "width_m", "height_m", "sill_m"),
    Space: ("id", "outline"),
}
_CHOICES = {(Opening, "kind"): ("door", "window"), (Slab, "kind"): ("floor", "intermediate", "roof")}


class _Bad(Exception):
    """A value at `where` is wrong; becomes InputError(path, "field <where>: <problem>")."""

    def __init__(self, where: str, problem: str):
        super().__init__(f"field {where}: {problem}")


def check_document(doc: dict, path: str) -> None:
    """Raise InputError(path, "field ...: ...") for the first value of `doc` that is not what a
    saved project holds."""
    try:
        _check(doc)
    except _Bad as bad:
        raise InputError(path, str(bad)) from None


def _check(doc: dict) -> None:
    _list_of(doc.get("sources", []), "sources", _text)
    _list_of(doc.get("sources_relative", []), "sources_relative", _text)
    _point(doc.get("origin", [0.0, 0.0, 0.0]), "origin", 3)
    _list_of(doc.get("completed", []), "completed", _text)
    _dict_of(doc.get("timings", {}), "timings", _number)
    _dict_of(doc.get("stage_warnings", {}), "stage_warnings",
             lambda v, where: _list_of(v, where, _text))
    _dict(doc.get("params", {}), "params")
    if doc.get("edited_s") is not None:
        _number(doc["edited_s"], "edited_s")
    name = doc.get("diagnostics_file", "")
    _text(name, "diagnostics_file")
    if name and (os.path.basename(name) != name or name in (".", "..") or "\\" in name):
        raise _Bad("diagnostics_file", f"{name!r} is not a file name beside the project (no folders)")
    building = doc.get("building")
    if building is not None:
        _check_building(building)
    _check_edits(doc.get("edits", {}), building or {})


def _check_building(data: Any) -> None:
    _dict(data, "building")
    known = {f.name for f in dataclasses.fields(Building)}
    unknown = set(data) - known
    if unknown:
        raise _Bad("building", f"unknown keys {sorted(unknown)}")
    _text(data.get("name", ""), "building.name")
    _point(data.get("origin", [0.0, 0.0, 0.0]), "building.origin", 3)
    _dict(data.get("params", {}), "building.params")
    _list_of(data.get("warnings", []), "building.warnings", _text)
    _text(data.get("software_version", ""), "building.software_version")
    ids: dict[str, set[str]] = {}
    for key, kind in _ELEMENTS.items():
        items = data.get(key, [])
        _list(items, f"building.{key}")
        ids[key] = set()
        for index, item in enumerate(items):
            where = f"building.{key}[{index}]"
            check_element(kind, item, where)
            if item["id"] in ids[key]:
                raise _Bad(f"{where}.id", f"{item['id']!r} is used twice")
            ids[key].add(item["id"])
    for index, item in enumerate(data.get("openings", [])):
        if item["wall_id"] not in ids["walls"]:
            raise _Bad(f"building.openings[{index}].wall_id", f"no wall {item['wall_id']!r}")
    for index, item in enumerate(data.get("walls", [])):
        if item.get("storey_id", "") not in ids["storeys"]:
            raise _Bad(f"building.walls[{index}].storey_id", f"no storey {item.get('storey_id', '')!r}")


def check_element(kind: type, item: Any, where: str) -> None:
    """An element's dict (as `dataclasses.asdict` makes it): known fields of the right type, the
    placing fields present."""
    _dict(item, where)
    fields = {f.name: f for f in dataclasses.fields(kind)}
    unknown = set(item) - set(fields)
    if unknown:
        raise _Bad(where, f"unknown fields {sorted(unknown)} for a {kind.__name__}")
    missing = [name for name in _REQUIRED[kind] if name not in item]
    if missing:
        raise _Bad(where, f"missing {', '.join(missing)}")
    hints = typing.get_type_hints(kind)
    for name, value in item.items():
        check_field(kind, name, hints[name], value, f"{where}.{name}")


def check_field(kind: type, name: str, hint: Any, value: Any, where: str) -> None:
    """One element field's value against its annotation (and its allowed values)."""
    if name == "status":
        if value not in STATUSES:
            raise _Bad(where, f"{value!r} is not one of {STATUSES}")
    elif (kind, name) in _CHOICES:
        if value not in _CHOICES[kind, name]:
            raise _Bad(where, f"{value!r} is not one of {_CHOICES[kind, name]}")
    elif hint is float:
        _number(value, where)
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Bad(where, f"{value!r} is not a whole number")
    elif hint is str:
        _text(value, where)
    elif hint == (bool | None):
        if value is not None and not isinstance(value, bool):
            raise _Bad(where, f"{value!r} is not true, false or null")
    elif hint == list[float]:
        _point(value, where, 2)
    elif hint == list[str]:
        _list_of(value, where, _text)
    elif hint == list[list[float]]:
        _list_of(value, where, lambda v, w: _point(v, w, 2))
    elif hint == list[list[list[float]]]:
        _list_of(value, where, lambda v, w: _list_of(v, w, lambda p, x: _point(p, x, 2)))
    else:   # a field type this check does not know: a new field must be added here
        raise _Bad(where, f"no check for fields of type {hint}")


_ANCHOR_FIELDS = {
    "wall": {"start": "point", "end": "point", "base_z": "number"},
    "opening": {"wall_id": "text", "wall": "wall", "storey_z": "number", "u_start_m": "number",
                "width_m": "number", "sill_m": "number", "height_m": "number"},
    "storey": {"elevation": "number"},
    "slab": {"slab_kind": "text", "top_z": "number"},
    "space": {"centre": "point", "storey_z": "number"},
}


def _check_anchor(anchor: Any, where: str, kind: str | None = None) -> None:
    _dict(anchor, where)
    kind = kind or anchor.get("kind")
    if anchor.get("kind") != kind or not isinstance(kind, str) or kind not in _ANCHOR_FIELDS:
        raise _Bad(f"{where}.kind", f"{anchor.get('kind')!r} is not one of {sorted(_ANCHOR_FIELDS)}")
    for name, what in _ANCHOR_FIELDS[kind].items():
        if name not in anchor:
            raise _Bad(where, f"missing {name}")
        value, at = anchor[name], f"{where}.{name}"
        if what == "point":
            _point(value, at, 2)
        elif what == "number":
            _number(value, at)
        elif what == "text":
            _text(value, at)
        else:
            _check_anchor(value, at, "wall")


def _check_edits(edits: Any, building: dict) -> None:
    _dict(edits, "edits")
    unknown = set(edits) - {"overrides", "deleted", "added", "anchors"}
    if unknown:
        raise _Bad("edits", f"unknown keys {sorted(unknown)}")
    _list_of(edits.get("deleted", []), "edits.deleted", _text)
    added = edits.get("added", {})
    _dict(added, "edits.added")
    for element_id, entry in added.items():
        where = f"edits.added[{element_id!r}]"
        _dict(entry, where)
        if not isinstance(entry.get("kind"), str) or entry["kind"] not in KINDS:
            raise _Bad(f"{where}.kind", f"{entry.get('kind')!r} is not one of {sorted(KINDS)}")
        check_element(KINDS[entry["kind"]], entry.get("data"), f"{where}.data")
    anchors = edits.get("anchors", {})
    _dict_of(anchors, "edits.anchors", _check_anchor)
    kind_of = {item["id"]: _ELEMENTS[key] for key in _ELEMENTS for item in building.get(key, [])}
    kind_of.update({i: KINDS[e["kind"]] for i, e in added.items()})
    kind_of.update({i: KINDS[a["kind"]] for i, a in anchors.items() if i not in kind_of})
    overrides = edits.get("overrides", {})
    _dict(overrides, "edits.overrides")
    for element_id, fields in overrides.items():
        where = f"edits.overrides[{element_id!r}]"
        _dict(fields, where)
        kinds = [kind_of[element_id]] if element_id in kind_of else list(KINDS.values())
        for name, value in fields.items():
            owner = next((k for k in kinds if name in {f.name for f in dataclasses.fields(k)}), None)
            if owner is None or name == "id":
                raise _Bad(f"{where}.{name}", "not a field an edit can change")
            check_field(owner, name, typing.get_type_hints(owner)[name], value, f"{where}.{name}")


#: The type of each saved product (engine/products.py); a dict type maps ids to values of the second.
_PRODUCT_TYPES = {"frame": "ScanFrame", "surfaces": "SlabSurfaces", "plan_rasters": ("dict", "PlanRaster"),
                  "elevation_rasters": ("dict", "ElevationRaster")}


def check_products(products: Any, path: str) -> None:
    """Decoded products: each known product of its type, every typed value's fields of their declared
    types (an array may be None: its sidecar is missing), grids with a positive cell and rasters of
    their grid's shape. InputError(path, "field products...: ...") otherwise."""
    from cloud2ifc.engine.products import TYPES
    try:
        _dict(products, "products")
        for name, value in products.items():
            expected = _PRODUCT_TYPES.get(name)
            if isinstance(expected, tuple):
                _dict_of(value, f"products.{name}", lambda v, w, t=TYPES[expected[1]]: _instance(v, w, t))
            elif expected is not None:
                _instance(value, f"products.{name}", TYPES[expected])
            _typed_fields(value, f"products.{name}", TYPES)
    except _Bad as bad:
        raise InputError(path, str(bad)) from None


def _members(hint: Any) -> tuple[type, ...]:
    """The classes a field annotation admits: the members of a union, the origin of a generic
    (dict[str, X] -> dict)."""
    members = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return tuple(typing.get_origin(m) or m for m in members)


def _instance(value: Any, where: str, kind: type) -> None:
    if not isinstance(value, kind):
        raise _Bad(where, f"must be a {kind.__name__}, not {type(value).__name__}")


def _typed_fields(value: Any, where: str, types: dict[str, type]) -> None:
    """Walk a decoded value; check the fields of every dataclass of `types` in it."""
    import numpy as np
    if isinstance(value, dict):
        for key, item in value.items():
            _typed_fields(item, f"{where}.{key}", types)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _typed_fields(item, f"{where}[{index}]", types)
    elif type(value).__name__ in types and dataclasses.is_dataclass(value):
        hints = typing.get_type_hints(type(value))
        for f in dataclasses.fields(value):
            item, at = getattr(value, f.name), f"{where}.{f.name}"
            allowed = _members(hints[f.name])
            if float in allowed:
                allowed += (int,)
            if np.ndarray in allowed:   # an array whose sidecar is missing comes back as None
                allowed += (type(None),)
            if not isinstance(item, allowed) or (isinstance(item, bool) and bool not in allowed):
                raise _Bad(at, f"{type(item).__name__} where a {hints[f.name]} belongs")
            _typed_fields(item, at, types)
        grid = getattr(value, "grid", None)
        if type(value).__name__ == "Grid" and not (value.cell_m > 0 and value.rows >= 0 and value.cols >= 0):
            raise _Bad(where, "a grid needs a positive cell and no negative size")
        for name in ("density", "mask"):
            array = getattr(value, name, None)
            if grid is not None and isinstance(array, np.ndarray) and array.shape != (grid.rows, grid.cols):
                raise _Bad(f"{where}.{name}", f"shape {array.shape} is not its grid's ({grid.rows}, {grid.cols})")


# -- value checks -------------------------------------------------------------------------------
def _dict(value: Any, where: str) -> None:
    if not isinstance(value, dict):
        raise _Bad(where, f"must be an object, not {type(value).__name__}")


def _list(value: Any, where: str) -> None:
    if not isinstance(value, list):
        raise _Bad(where, f"must be a list, not {type(value).__name__}")


def _list_of(value: Any, where: str, check) -> None:
    _list(value, where)
    for index, item in enumerate(value):
        check(item, f"{where}[{index}]")


def _dict_of(value: Any, where: str, check) -> None:
    _dict(value, where)
    for key, item in value.items():
        check(item, f"{where}[{key!r}]")


def _text(value: Any, where: str) -> None:
    if not isinstance(value, str):
        raise _Bad(where, f"must be text, not {type(value).__name__}")


def _number(value: Any, where: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Bad(where, f"must be a number, not {type(value).__name__}")
    if not math.isfinite(value):
        raise _Bad(where, f"{value} is not a finite number")


def _point(value: Any, where: str, size: int) -> None:
    _list(value, where)
    if len(value) != size:
        raise _Bad(where, f"must hold {size} numbers, not {len(value)}")
    for index, item in enumerate(value):
        _number(item, f"{where}[{index}]")


"""The open project: input paths, params, the pipeline state (results + diagnostics) and the user's edits.

Qt-free, so it can be tested and scripted without a display. The GUI changes the Building only
through the edit methods here (wrapped in QUndoCommands by gui/commands.py), which record every
change in `Edits`. After a re-run of some stages, `adopt_state` applies the recorded edits again to
every element whose id still exists, so corrections survive re-running later stages.

Files: `name.c2i` is JSON (format "cloud2ifc-project", version 1): sources, params, the Building
(with the edits applied), the edits themselves, completed stages and timings. The diagnostics the
views draw (z histogram, plan rasters, elevation rasters, opening thresholds) hold large arrays:
they go to a compressed sidecar `name.c2i.npz` (np.savez_compressed); the JSON references its arrays
by key. Both files are written atomically. Reopening a project restores the views without reading
the scan; the scan is read again only when a re-run needs the points.
"""
from __future__ import annotations

import copy
import dataclasses
import io
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine import __version__
from engine.errors import InputError
from engine.model import Building, Element, Opening, Slab, Space, Storey, Wall, write_atomically
from engine.params import Params
from engine.rasters import ElevationRaster, Grid, PlanRaster

FORMAT = "cloud2ifc-project"
FORMAT_VERSION = 1

#: Building list attribute per element class, for delete/add.
_LISTS = {Storey: "storeys", Slab: "slabs", Wall: "walls", Opening: "openings", Space: "spaces"}
_KINDS = {"storey": Storey, "slab": Slab, "wall": Wall, "opening": Opening, "space": Space}

#: Which pipeline stage to start from when a params group changes.
GROUP_START_STAGE = {"io": "read", "preprocess": "preprocess", "slabs": "slabs", "storeys": "storeys",
                     "plan": "plan", "walls": "walls", "elevation": "elevation", "openings": "openings",
                     "spaces": "spaces"}


def element_kind(element: Element) -> str:
    """"wall", "opening", ... for an element instance."""
    for name, cls in _KINDS.items():
        if isinstance(element, cls):
            return name
    raise TypeError(f"not a Building element: {element!r}")


@dataclass
class Edits:
    """The user's corrections, keyed by element id so they can be applied again after a re-run.

    overrides: {element id: {field name: value}} (review status is the field "status");
    deleted: ids removed by the user; added: {id: {"kind": "wall", "data": {...}}} elements the user drew.
    """

    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    deleted: list[str] = field(default_factory=list)
    added: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"overrides": self.overrides, "deleted": list(self.deleted), "added": self.added}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Edits":
        return cls(dict(data.get("overrides", {})), list(data.get("deleted", [])), dict(data.get("added", {})))

    def is_empty(self) -> bool:
        return not (self.overrides or self.deleted or self.added)


def apply_edits(building: Building, edits: Edits) -> list[str]:
    """Apply `edits` to `building` in place; returns the ids of edited elements that no longer exist
    (their edits are kept, in case a later re-run brings them back)."""
    missing = []
    for element_id, data in edits.added.items():
        if not _exists(building, element_id):
            element = _KINDS[data["kind"]](**copy.deepcopy(data["data"]))
            getattr(building, _LISTS[type(element)]).append(element)
    for element_id, fields in edits.overrides.items():
        try:
            element = building.element(element_id)
        except KeyError:
            missing.append(element_id)
            continue
        for name, value in fields.items():
            setattr(element, name, copy.deepcopy(value))
    for element_id in edits.deleted:
        _remove(building, element_id)
    return missing


def _exists(building: Building, element_id: str) -> bool:
    try:
        building.element(element_id)
        return True
    except KeyError:
        return False


def _remove(building: Building, element_id: str) -> list[tuple[str, int, Element]]:
    """Remove an element (a wall takes its openings with it); returns what was removed, for undo."""
    removed = []
    for attr in ("storeys", "slabs", "walls", "openings", "spaces"):
        items = getattr(building, attr)
        for index, item in enumerate(items):
            if item.id == element_id:
                removed.append((attr, index, items.pop(index)))
                break
    if removed and removed[0][0] == "walls":
        for index in range(len(building.openings) - 1, -1, -1):
            if building.openings[index].wall_id == element_id:
                removed.append(("openings", index, building.openings.pop(index)))
    return removed


def exportable_building(building: Building) -> Building:
    """A copy without rejected elements (and without openings of rejected or missing walls)."""
    out = copy.deepcopy(building)
    keep = lambda items: [e for e in items if e.status != "rejected"]  # noqa: E731
    out.storeys, out.slabs, out.walls, out.spaces = (keep(out.storeys), keep(out.slabs), keep(out.walls),
                                                     keep(out.spaces))
    wall_ids = {w.id for w in out.walls}
    out.openings = [o for o in keep(out.openings) if o.wall_id in wall_ids]
    return out


class Project:
    """One project: what was opened, with which params, what came out, and what the user changed."""

    def __init__(self) -> None:
        self.path: str | None = None
        self.params = Params()
        self.state = None              # engine.pipeline.PipelineState of the last run (or a restored one)
        self.edits = Edits()
        self.dirty = False

    # -- state ----------------------------------------------------------------------------
    @property
    def sources(self) -> list[str]:
        return list(self.state.sources) if self.state is not None else []

    @property
    def building(self) -> Building | None:
        return self.state.building if self.state is not None else None

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.state.diagnostics if self.state is not None else {}

    def adopt_state(self, state) -> list[str]:
        """Take the result of a run and re-apply the user's edits to it; returns ids of edited
        elements that the run no longer produced."""
        self.state = state
        return apply_edits(state.building, self.edits)

    def needs_points(self) -> bool:
        """True when a re-run must read the scan first (a reopened project holds no points)."""
        return self.state is None or (self.state.cloud is None and not self.state.streamed)

    # -- edits (each returns what its undo needs) ----------------------------------------
    def set_field(self, element_id: str, name: str, value: Any) -> tuple:
        """Set one field of one element and record it; returns a token for `restore_field`."""
        element = self.building.element(element_id)
        if not any(f.name == name for f in dataclasses.fields(element)):
            raise KeyError(f"{element_id} has no field {name!r}")
        overrides = self.edits.overrides.get(element_id, {})
        token = (element_id, name, copy.deepcopy(getattr(element, name)),
                 name in overrides, copy.deepcopy(overrides.get(name)))
        setattr(element, name, copy.deepcopy(value))
        self.edits.overrides.setdefault(element_id, {})[name] = copy.deepcopy(value)
        self._update_added(element_id)
        self.dirty = True
        return token

    def restore_field(self, token: tuple) -> None:
        element_id, name, old_value, had_override, old_override = token
        setattr(self.building.element(element_id), name, copy.deepcopy(old_value))
        overrides = self.edits.overrides.setdefault(element_id, {})
        if had_override:
            overrides[name] = old_override
        else:
            overrides.pop(name, None)
        if not overrides:
            del self.edits.overrides[element_id]
        self._update_added(element_id)
        self.dirty = True

    def delete_element(self, element_id: str) -> list[tuple[str, int, Element]]:
        removed = _remove(self.building, element_id)
        if not removed:
            raise KeyError(element_id)
        if element_id not in self.edits.deleted:
            self.edits.deleted.append(element_id)
        self.dirty = True
        return removed

    def undelete(self, removed: list[tuple[str, int, Element]]) -> None:
        for attr, index, element in reversed(removed):
            getattr(self.building, attr).insert(index, element)
        element_id = removed[0][2].id
        if element_id in self.edits.deleted:
            self.edits.deleted.remove(element_id)
        self.dirty = True

    def add_element(self, element: Element) -> None:
        getattr(self.building, _LISTS[type(element)]).append(element)
        self.edits.added[element.id] = {"kind": element_kind(element),
                                        "data": _plain(dataclasses.asdict(element))}
        self.dirty = True

    def remove_added(self, element_id: str) -> None:
        _remove(self.building, element_id)
        self.edits.added.pop(element_id, None)
        self.dirty = True

    def new_element_id(self, prefix: str) -> str:
        """An id not used in the building, e.g. "user-wall-3"."""
        used = {e.id for group in (self.building.walls, self.building.openings, self.building.slabs,
                                   self.building.spaces, self.building.storeys) for e in group}
        n = 1
        while f"{prefix}-{n}" in used:
            n += 1
        return f"{prefix}-{n}"

    def _update_added(self, element_id: str) -> None:
        """A user-drawn element is stored whole, so its latest values are what a re-run brings back."""
        if element_id in self.edits.added:
            element = self.building.element(element_id)
            self.edits.added[element_id]["data"] = _plain(dataclasses.asdict(element))

    # -- files ----------------------------------------------------------------------------
    def save(self, path: str) -> None:
        """Write `path` (.c2i JSON) and its diagnostics sidecar `path + '.npz'`, both atomically."""
        path = os.fspath(path)
        arrays: dict[str, np.ndarray] = {}
        skipped: list[str] = []
        diagnostics = _encode(self.diagnostics, "d", arrays, skipped)
        state = self.state
        doc = {
            "format": FORMAT, "version": FORMAT_VERSION, "software_version": __version__,
            "sources": self.sources,
            "params": self.params.to_dict(),
            "building": state.building.to_dict() if state is not None else None,
            "origin": [float(v) for v in state.origin] if state is not None else [0.0, 0.0, 0.0],
            "completed": list(state.completed) if state is not None else [],
            "timings": dict(state.timings) if state is not None else {},
            "edits": self.edits.to_dict(),
            "diagnostics": diagnostics,
            "diagnostics_file": os.path.basename(path) + ".npz",
            "diagnostics_not_saved": skipped,
        }
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        write_atomically(path + ".npz", buffer.getvalue())
        write_atomically(path, json.dumps(_plain(doc), indent=1))
        self.path = path
        self.dirty = False

    @classmethod
    def load(cls, path: str) -> "Project":
        """Read a .c2i project (and its sidecar); the scan itself is not read."""
        from engine.pipeline import PipelineState
        path = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as f:
                doc = json.load(f)
        except FileNotFoundError:
            raise InputError(path, "project file not found") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(path, f"not a cloud2ifc project (invalid JSON: {exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise InputError(path, "not a cloud2ifc project (missing format 'cloud2ifc-project')")
        if doc.get("version", 0) > FORMAT_VERSION:
            raise InputError(path, f"project format version {doc['version']} is newer than this "
                                   f"software reads ({FORMAT_VERSION})")
        project = cls()
        project.path = path
        project.params = Params.from_dict(doc.get("params", {}), source=path)
        project.edits = Edits.from_dict(doc.get("edits", {}))
        if doc.get("building") is not None:
            arrays = {}
            sidecar = os.path.join(os.path.dirname(os.path.abspath(path)), doc.get("diagnostics_file", ""))
            if doc.get("diagnostics") and os.path.isfile(sidecar):
                with np.load(sidecar, allow_pickle=False) as npz:
                    arrays = {k: npz[k] for k in npz.files}
            state = PipelineState(sources=list(doc.get("sources", [])))
            state.building = Building.from_dict(doc["building"])
            state.origin = np.asarray(doc.get("origin", state.building.origin), dtype=np.float64)
            state.completed = list(doc.get("completed", []))
            state.timings = dict(doc.get("timings", {}))
            # a missing sidecar leaves the arrays None: the views then say "not available"
            state.diagnostics = _decode(doc.get("diagnostics", {}), arrays)
            project.state = state
        return project


# -- diagnostics <-> JSON + arrays --------------------------------------------------------------
_RASTER_TYPES = {"Grid": Grid, "PlanRaster": PlanRaster, "ElevationRaster": ElevationRaster}


def _encode(value: Any, key: str, arrays: dict[str, np.ndarray], skipped: list[str]) -> Any:
    """JSON-able form of a diagnostics value; arrays go into `arrays` under a key path."""
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            skipped.append(key)
            return None
        arrays[key] = value
        return {"__array__": key}
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        name = type(value).__name__
        fields = {f.name: _encode(getattr(value, f.name), f"{key}.{f.name}", arrays, skipped)
                  for f in dataclasses.fields(value)}
        return {"__type__": name if name in _RASTER_TYPES else "dict", **fields}
    if isinstance(value, dict):
        return {str(k): _encode(v, f"{key}.{k}", arrays, skipped) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v, f"{key}.{i}", arrays, skipped) for i, v in enumerate(value)]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    skipped.append(key)
    return None


def _decode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, dict):
        if "__array__" in value:
            return arrays.get(value["__array__"])
        kind = value.get("__type__")
        items = {k: _decode(v, arrays) for k, v in value.items() if k != "__type__"}
        if kind in _RASTER_TYPES:
            return _RASTER_TYPES[kind](**items)
        return items
    if isinstance(value, list):
        return [_decode(v, arrays) for v in value]
    return value


def _plain(value: Any) -> Any:
    """numpy scalars/arrays and tuples -> plain JSON types."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value

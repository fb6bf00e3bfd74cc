"""The open project: input paths, params, the pipeline state (results + diagnostics) and the user's edits.

Qt-free, so it can be tested and scripted without a display. The GUI changes the Building only
through the edit methods here (wrapped in QUndoCommands by gui/commands.py); they are recorded in
`engine.edits.Edits`, and `adopt_state` applies them again after a re-run (see engine/edits.py).

Files: `name.c2i` is JSON (format "cloud2ifc-project", version 2): sources, params, the Building
(with the edits applied), the edits themselves, completed stages, timings, and every stage's
products except the point clouds, with their types (engine/products.py), so that a reopened project
re-runs from any stage. Products and diagnostics hold large arrays: they go to a compressed sidecar
`name.c2i.npz` (np.savez_compressed); the JSON references its arrays by key. Both files are written
atomically. Reopening a project restores the views without reading the scan; the scan is read again
only when a re-run needs the points.
"""
from __future__ import annotations

import copy
import dataclasses
import io
import json
import math
import os
import time
import uuid
import zipfile
import zlib
from typing import Any

import numpy as np

from cloud2ifc.engine import __version__
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.edits import (ELEMENT_LISTS, Edits, apply_edits, element_anchor, element_kind, find_element,
                                    remove_element)
from cloud2ifc.engine.io._common import check_fits_in_memory, one_line
from cloud2ifc.engine.model import Building, Element, write_atomically
from cloud2ifc.engine.params import Params, ParamsError, check_params
from cloud2ifc.engine.products import POINT_PRODUCTS, decode, encode
from cloud2ifc.engine.project_check import check_document, check_products

FORMAT = "cloud2ifc-project"
FORMAT_VERSION = 2   # 2: stage products saved with their types

class Project:
    """One project: what was opened, with which params, what came out, and what the user changed."""

    def __init__(self) -> None:
        self.path: str | None = None
        self.params = Params()
        # the project's own identifier, kept in its .c2i: its IFC GlobalIds derive from it, so they
        # survive renames, re-runs and re-exports, and no other project shares them
        self.params.project.project_uid = str(uuid.uuid4())
        self.state = None              # engine.pipeline.PipelineState of the last run (or a restored one)
        self.edits = Edits()
        self.dirty = False
        self.edited_s: int | None = None   # when the user last edited the building (s since 1970), kept in the .c2i
        self._renames: list[dict[str, str]] = []     # one {old id: new id} per adopted result

    # -- state ----------------------------------------------------------------------------
    @property
    def sources(self) -> list[str]:
        return list(self.state.sources) if self.state is not None else []

    @property
    def building(self) -> Building | None:
        return self.state.building if self.state is not None else None

    @property
    def products(self) -> dict[str, Any]:
        return self.state.products if self.state is not None else {}

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self.state.diagnostics if self.state is not None else {}

    def adopt_state(self, state) -> list[str]:
        """Take the result of a run and re-apply the user's edits to it (see `apply_edits`); returns
        the report lines (edits re-keyed to renumbered elements, edits that no longer apply)."""
        self.state = state
        report, renames = apply_edits(state.building, self.edits)
        self._renames.append(renames)
        return report

    @property
    def generation(self) -> int:
        """How many results this project has adopted; ids recorded at one generation are mapped to
        later ones with `current_id` (a re-run may renumber an edited element)."""
        return len(self._renames)

    def current_id(self, element_id: str, generation: int) -> str:
        """The id now carrying the edits of `element_id` as it was named at `generation`."""
        for renames in self._renames[generation:]:
            element_id = renames.get(element_id, element_id)
        return element_id

    def restart_stage(self, group: str) -> str:
        """Where "Re-run from here" on parameter `group` must start so that the result equals a full
        run with the current parameters: the first stage that reads `group`, or an earlier one that
        reads a group changed since the last run (`pipeline.first_stage_for`)."""
        from cloud2ifc.engine import pipeline
        candidates = [pipeline.first_stage_reading(group)]
        if self.state is not None and self.state.building.params:
            candidates.append(pipeline.first_stage_for(Params.from_dict(self.state.building.params), self.params))
        return min((s for s in candidates if s is not None), key=pipeline.STAGES.index)

    def needs_points(self) -> bool:
        """True when a re-run must read the scan first (a reopened project holds no points)."""
        return self.state is None or self.state.cloud is None

    def _anchor(self, element_id: str, element: Element) -> None:
        """Remember where a detected element was before the user's first edit to it."""
        if element_id not in self.edits.anchors and element_id not in self.edits.added:
            self.edits.anchors[element_id] = element_anchor(self.building, element, self.edits.anchors)

    def _drop_anchor_if_unedited(self, element_id: str) -> None:
        if element_id not in self.edits.overrides and element_id not in self.edits.deleted:
            self.edits.anchors.pop(element_id, None)

    def export_timestamp_s(self) -> int:
        """The date of this project's IFC (s since 1970): the newest of its scans' modification times,
        as on the command line, or the user's last edit when that is newer. So re-exporting an unchanged
        project gives the same bytes, and an edited one carries the day it was edited. Now when
        neither is known (no edit, the scans gone or never read)."""
        times = [int(os.stat(source).st_mtime) for source in self.sources if os.path.exists(source)]
        times += [self.edited_s] if self.edited_s is not None else []
        return max(times) if times else int(time.time())

    def _edited(self) -> None:
        self.dirty = True
        self.edited_s = int(time.time())

    # -- edits (each returns what its undo needs) ----------------------------------------
    def set_field(self, element_id: str, name: str, value: Any) -> tuple:
        """Set one field of one element and record it; returns a token for `restore_field`."""
        element = self.building.element(element_id)
        if not any(f.name == name for f in dataclasses.fields(element)):
            raise KeyError(f"{element_id} has no field {name!r}")
        self._anchor(element_id, element)
        overrides = self.edits.overrides.get(element_id, {})
        token = (self.generation, element_id, name, copy.deepcopy(getattr(element, name)),
                 name in overrides, copy.deepcopy(overrides.get(name)))
        setattr(element, name, copy.deepcopy(value))
        self.edits.overrides.setdefault(element_id, {})[name] = copy.deepcopy(value)
        self._update_added(element_id)
        self._edited()
        return token

    def restore_field(self, token: tuple) -> None:
        """Undo one `set_field`, also after a re-run renumbered the element (or lost it)."""
        generation, element_id, name, old_value, had_override, old_override = token
        element_id = self.current_id(element_id, generation)
        element = find_element(self.building, element_id)
        if element is not None:
            setattr(element, name, copy.deepcopy(old_value))
        overrides = self.edits.overrides.setdefault(element_id, {})
        if had_override:
            overrides[name] = old_override
        else:
            overrides.pop(name, None)
        if not overrides:
            del self.edits.overrides[element_id]
            self._drop_anchor_if_unedited(element_id)
        if element is not None:
            self._update_added(element_id)
        self._edited()

    def delete_element(self, element_id: str) -> tuple[int, list[tuple[str, int, Element]]]:
        element = find_element(self.building, element_id)
        if element is None:
            raise KeyError(element_id)
        self._anchor(element_id, element)
        removed = remove_element(self.building, element_id)
        if element_id not in self.edits.deleted:
            self.edits.deleted.append(element_id)
        self._edited()
        return self.generation, removed

    def undelete(self, token: tuple[int, list[tuple[str, int, Element]]]) -> None:
        generation, removed = token
        element_id = self.current_id(removed[0][2].id, generation)
        if generation == self.generation:
            for attr, index, element in reversed(removed):
                getattr(self.building, attr).insert(index, element)
        else:
            # a re-run since: the element (re-detected under `element_id`) was deleted again by
            # the edit; bring back the objects as they were, under their current id
            for attr, index, element in reversed(removed):
                if find_element(self.building, self.current_id(element.id, generation)) is None:
                    element.id = self.current_id(element.id, generation)
                    items = getattr(self.building, attr)
                    items.insert(min(index, len(items)), element)
        if element_id in self.edits.deleted:
            self.edits.deleted.remove(element_id)
        self._drop_anchor_if_unedited(element_id)
        self._edited()

    def add_element(self, element: Element) -> None:
        getattr(self.building, ELEMENT_LISTS[type(element)]).append(element)
        self.edits.added[element.id] = {"kind": element_kind(element),
                                        "data": _plain(dataclasses.asdict(element))}
        self._edited()

    def remove_added(self, element_id: str) -> None:
        remove_element(self.building, element_id)
        self.edits.added.pop(element_id, None)
        self._edited()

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
        diagnostics = encode(self.diagnostics, "d", arrays, skipped)
        state = self.state
        products = {} if state is None else encode(
            {k: v for k, v in state.products.items() if k not in POINT_PRODUCTS}, "p", arrays, skipped)
        doc = {
            "format": FORMAT, "version": FORMAT_VERSION, "software_version": __version__,
            "sources": [os.path.abspath(source) for source in self.sources],
            "sources_relative": [os.path.relpath(os.path.abspath(source), os.path.dirname(os.path.abspath(path)))
                                 for source in self.sources],
            "params": self.params.to_dict(),
            "building": state.building.to_dict() if state is not None else None,
            "origin": [float(v) for v in state.origin] if state is not None else [0.0, 0.0, 0.0],
            "completed": list(state.completed) if state is not None else [],
            "timings": dict(state.timings) if state is not None else {},
            "stage_warnings": dict(state.stage_warnings) if state is not None else {},
            "edits": self.edits.to_dict(),
            "edited_s": self.edited_s,
            "products": products,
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
        """Read a .c2i project (and its sidecar); the scan itself is not read. Any problem with the
        file raises one InputError naming the file and the field (`engine.project_check`)."""
        path = os.fspath(path)
        doc = _read_document(path)
        check_document(doc, path)
        project = cls()
        project.path = path
        try:
            project.params = Params.from_dict(doc.get("params", {}), source="params")
            check_params(project.params, "params")
        except ParamsError as exc:
            raise InputError(path, f"field {exc}") from None
        if not project.params.project.project_uid.strip():  # written before projects had one
            project.params.project.project_uid = str(uuid.uuid4())
            project.dirty = True
        try:   # the values of the last run: the GUI compares them with the current ones
            Params.from_dict((doc.get("building") or {}).get("params") or {}, source="building.params")
        except ParamsError as exc:
            raise InputError(path, f"field {exc}") from None
        project.edits = Edits.from_dict(doc.get("edits", {}))
        project.edited_s = doc.get("edited_s")
        if doc.get("building") is not None:
            project.state = _restore_state(doc, path)
        return project


def _read_document(path: str) -> dict:
    """The project's JSON document; InputError for a file that is missing, unreadable, not JSON or
    not a project of a version this software reads."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise InputError(path, "project file not found") from None
    except IsADirectoryError:
        raise InputError(path, "is a folder, not a project file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read the project file ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not a cloud2ifc project (invalid JSON: {exc})") from None
    except RecursionError:
        raise InputError(path, "not a cloud2ifc project (JSON nested too deeply)") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(path, "not a cloud2ifc project (missing format 'cloud2ifc-project')")
    version = doc.get("version", 0)
    if isinstance(version, bool) or not isinstance(version, int):
        raise InputError(path, f"field version: {version!r} is not a whole number")
    if version > FORMAT_VERSION:
        raise InputError(path, f"project format version {version} is newer than this "
                               f"software reads ({FORMAT_VERSION})")
    return doc


def _restore_state(doc: dict, path: str):
    """The PipelineState a checked project document describes (arrays from its sidecar)."""
    from cloud2ifc.engine.pipeline import PipelineState
    state = PipelineState(sources=resolve_sources(doc.get("sources", []), doc.get("sources_relative", []), path))
    state.building = Building.from_dict(doc["building"])
    state.origin = np.asarray(doc.get("origin", state.building.origin), dtype=np.float64)
    state.timings = dict(doc.get("timings", {}))
    state.stage_warnings = {k: list(v) for k, v in doc.get("stage_warnings", {}).items()}
    sidecar = os.path.join(os.path.dirname(os.path.abspath(path)), doc.get("diagnostics_file", ""))
    where = "diagnostics, products"
    try:
        referenced = _array_keys(doc.get("diagnostics", {})) | _array_keys(doc.get("products", {}))
        # a missing sidecar leaves the arrays None: the views then say "not available"
        arrays = read_sidecar(sidecar, referenced) if referenced and os.path.isfile(sidecar) else {}
        for where in ("diagnostics", "products"):
            setattr(state, where, decode(doc.get(where, {}), arrays))
    except (TypeError, ValueError, KeyError, AttributeError, RecursionError) as exc:
        raise InputError(path, f"field {where}: {one_line(exc)}") from None
    if not isinstance(state.diagnostics, dict):
        raise InputError(path, "field diagnostics: must be an object")
    check_products(state.products, path)
    state.completed = _restartable(list(doc.get("completed", [])), state.products)
    return state


def resolve_sources(absolute: list[str], relative: list[str], project_path: str) -> list[str]:
    """The scan files of a project, in this order of preference: the recorded absolute path, the
    path relative to the project's folder (a project moved together with its scans), and for a
    project that recorded a relative path only, that path from the project's folder. The first that
    exists is taken, else the first candidate (a re-run then says the file is not found)."""
    folder = os.path.dirname(os.path.abspath(project_path))
    out = []
    for index, source in enumerate(absolute):
        candidates = [source] if os.path.isabs(source) else []
        if index < len(relative):
            candidates.append(os.path.normpath(os.path.join(folder, relative[index])))
        if not os.path.isabs(source):
            candidates.append(os.path.normpath(os.path.join(folder, source)))
        out.append(next((c for c in candidates if os.path.exists(c)), candidates[0]))
    return out


def _array_keys(value: Any) -> set[str]:
    """The sidecar keys an encoded product or diagnostic refers to."""
    if isinstance(value, dict):
        if isinstance(value.get("__array__"), str):
            return {value["__array__"]}
        return set().union(*(_array_keys(v) for v in value.values())) if value else set()
    if isinstance(value, list):
        return set().union(*(_array_keys(v) for v in value)) if value else set()
    return set()


def read_sidecar(sidecar: str, keys: set[str], memory_bytes: int | None = None) -> dict[str, np.ndarray]:
    """The arrays `keys` of a project's .npz sidecar (others are not decompressed). The sizes the
    sidecar states must fit in memory together (`check_fits_in_memory`, `memory_bytes` default: the
    memory available now), and each array is decompressed to no more than its stated size.
    InputError naming the sidecar for a damaged file or one too large."""
    try:
        with zipfile.ZipFile(sidecar) as archive:
            members = {name[:-4]: info for info in archive.infolist()
                       for name in [info.filename] if name.endswith(".npy") and name[:-4] in keys}
            check_fits_in_memory(sidecar, sum(info.file_size for info in members.values()),
                                 "the project's arrays", memory_bytes=memory_bytes)
            arrays = {}
            for key, info in members.items():
                with archive.open(info) as member:   # reads at most info.file_size bytes
                    arrays[key] = _read_npy(member, info.file_size, sidecar, key)
            return arrays
    except InputError:
        raise
    except (OSError, zipfile.BadZipFile, ValueError, EOFError, zlib.error, NotImplementedError) as exc:
        raise InputError(sidecar, f"damaged project sidecar: {one_line(exc)}") from None


def _read_npy(member, stated_size: int, sidecar: str, key: str) -> np.ndarray:
    """One .npy member of the sidecar, its header checked before any memory is taken: the shape must
    fit in the size the zip directory states for the member, the dtype must hold no objects."""
    version = np.lib.format.read_magic(member)
    read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran_order, dtype = read_header(member)
    n_bytes = math.prod(shape) * dtype.itemsize
    if dtype.hasobject or n_bytes > stated_size:
        raise InputError(sidecar, f"array {key}: its header ({shape}, {dtype}) does not match its stored size")
    data = member.read(n_bytes)
    if len(data) != n_bytes:
        raise InputError(sidecar, f"array {key} is truncated")
    return np.frombuffer(data, dtype).reshape(shape, order="F" if fortran_order else "C").copy()


def _restartable(completed: list[str], products: dict[str, Any]) -> list[str]:
    """The completed stages a re-run can start after: every product they make is in `products`
    (point clouds come back by reading the scan again, element lists from the Building). A project
    saved before products were kept (format 1) has only the stages up to preprocess."""
    from cloud2ifc.engine import pipeline
    kept = []
    for stage in pipeline.STAGE_TABLE:
        available = all(name in products or name in POINT_PRODUCTS or name in pipeline.BUILDING_PRODUCTS
                        for name in stage.makes)
        if stage.name not in completed or not available:
            break
        kept.append(stage.name)
    return kept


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

"""The open project: input paths, params, the pipeline state (results + diagnostics) and the user's edits.

Qt-free, so it can be tested and scripted without a display. The GUI changes the Building only
through the edit methods here (wrapped in QUndoCommands by gui/commands.py), which record every
change in `Edits`, with where the element was before its first edit (its anchor). After a re-run of
some stages, `adopt_state` applies the recorded edits again to the same elements: by id when the
element at that id is still at its anchor, otherwise to the element found at the anchor (a re-run
may renumber a wall's openings), so corrections survive re-running later stages and never land on
a different element.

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
import zipfile
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cloud2ifc.engine import __version__
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.io._common import check_fits_in_memory, one_line
from cloud2ifc.engine.model import Building, Element, Opening, Slab, Space, Storey, Wall, write_atomically
from cloud2ifc.engine.params import Params, ParamsError, check_params
from cloud2ifc.engine.products import POINT_PRODUCTS, decode, encode
from cloud2ifc.engine.project_check import KINDS as _KINDS
from cloud2ifc.engine.project_check import check_document, check_products

FORMAT = "cloud2ifc-project"
FORMAT_VERSION = 2   # 2: stage products saved with their types

#: Building list attribute per element class, for delete/add.
_LISTS = {Storey: "storeys", Slab: "slabs", Wall: "walls", Opening: "openings", Space: "spaces"}



def element_kind(element: Element) -> str:
    """"wall", "opening", ... for an element instance."""
    for name, cls in _KINDS.items():
        if isinstance(element, cls):
            return name
    raise TypeError(f"not a Building element: {element!r}")


#: An edited element is the same element after a re-run when it lies within these limits of where
#: it was when edited: openings by their centre (and the same host wall), walls by their axis.
MATCH_DISTANCE_M = 0.15
MATCH_ANGLE_DEG = 5.0
#: Walls and rooms whose base differs by more than this are on another storey (storeys are >= 1 m apart).
STOREY_MATCH_M = 0.5
#: A room's centroid moves when any of its walls does: a looser limit than for walls and openings.
SPACE_MATCH_M = 0.5


@dataclass
class Edits:
    """The user's corrections, keyed by element id so they can be applied again after a re-run.

    overrides: {element id: {field name: value}} (review status is the field "status");
    deleted: ids removed by the user; added: {id: {"kind": "wall", "data": {...}}} elements the user drew;
    anchors: {element id: where the element was as detected, before the user's first edit to it}
    (see `element_anchor`), so that an edit is re-applied only to the same element even when a
    re-run renumbers elements.
    """

    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    deleted: list[str] = field(default_factory=list)
    added: dict[str, dict[str, Any]] = field(default_factory=dict)
    anchors: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"overrides": self.overrides, "deleted": list(self.deleted), "added": self.added,
                "anchors": self.anchors}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Edits":
        return cls(dict(data.get("overrides", {})), list(data.get("deleted", [])), dict(data.get("added", {})),
                   dict(data.get("anchors", {})))

    def is_empty(self) -> bool:
        return not (self.overrides or self.deleted or self.added)


def element_anchor(building: Building, element: Element, anchors: dict[str, dict] | None = None) -> dict:
    """The geometry that identifies `element` across re-runs, as plain JSON values in metres:
    wall {"kind", "start", "end", "base_z"}; opening {"kind", "wall_id", "wall" (its host's wall
    anchor: the host's own anchor from `anchors` when the host was edited first), "storey_z",
    "u_start_m", "width_m", "sill_m", "height_m"}; storey {"kind", "elevation"}; slab {"kind",
    "slab_kind", "top_z"}; space {"kind", "centre", "storey_z"}."""
    anchors = anchors or {}
    if isinstance(element, Wall):
        return {"kind": "wall", "start": [float(v) for v in element.start], "end": [float(v) for v in element.end],
                "base_z": float(element.base_z)}
    if isinstance(element, Opening):
        host = building.wall(element.wall_id)
        host_anchor = anchors.get(host.id) or element_anchor(building, host)
        return {"kind": "opening", "wall_id": host.id, "wall": host_anchor, "storey_z": _storey_z(building, host),
                "u_start_m": float(element.u_start_m), "width_m": float(element.width_m),
                "sill_m": float(element.sill_m), "height_m": float(element.height_m)}
    if isinstance(element, Storey):
        return {"kind": "storey", "elevation": float(element.elevation)}
    if isinstance(element, Slab):
        return {"kind": "slab", "slab_kind": element.kind, "top_z": float(element.top_z)}
    if isinstance(element, Space):
        centre = np.asarray(element.outline, float).mean(axis=0) if element.outline else np.zeros(2)
        try:
            storey_z = building.storey(element.storey_id).elevation
        except KeyError:
            storey_z = 0.0
        return {"kind": "space", "centre": [float(v) for v in centre], "storey_z": float(storey_z)}
    raise TypeError(f"not a Building element: {element!r}")


def _storey_z(building: Building, wall: Wall) -> float:
    try:
        return float(building.storey(wall.storey_id).elevation)
    except KeyError:
        return float(wall.base_z)


def _variants(anchor: dict, overrides: dict | None) -> list[dict]:
    """The anchor as detected, and as the user edited it (an element carried over from the last run
    by a re-run of later stages already has the edited values)."""
    if not overrides:
        return [anchor]
    edited = dict(anchor)
    edited.update({k: v for k, v in overrides.items() if k in anchor and k != "kind"})
    return [anchor, edited]


def wall_match_m(wall: Wall, anchor: dict) -> float | None:
    """Distance (m) from a wall anchor's axis midpoint to `wall`'s axis when they are the same wall:
    parallel within MATCH_ANGLE_DEG, the midpoint within MATCH_DISTANCE_M of the axis and along
    it, the base within STOREY_MATCH_M; None otherwise."""
    if abs(float(wall.base_z) - anchor["base_z"]) > STOREY_MATCH_M:
        return None
    a0, a1 = np.asarray(anchor["start"], float), np.asarray(anchor["end"], float)
    da = a1 - a0
    if np.hypot(*da) < 1e-9:
        return None
    da = da / np.hypot(*da)
    d = wall.direction
    if abs(float(da[0] * d[1] - da[1] * d[0])) > np.sin(np.radians(MATCH_ANGLE_DEG)):
        return None
    mid = (a0 + a1) / 2 - np.asarray(wall.start, float)
    along = float(np.dot(mid, d))
    across = abs(float(mid[0] * d[1] - mid[1] * d[0]))
    if across > MATCH_DISTANCE_M or not -MATCH_DISTANCE_M <= along <= wall.length + MATCH_DISTANCE_M:
        return None
    # of two pieces of a split wall, prefer the one whose ends are closest to the anchor's
    ends = min(np.hypot(*(a0 - wall.start)) + np.hypot(*(a1 - wall.end)),
               np.hypot(*(a0 - wall.end)) + np.hypot(*(a1 - wall.start)))
    return across + 1e-3 * float(ends)


def opening_match_m(building: Building, opening: Opening, anchor: dict, host_overrides: dict | None = None,
                    overrides: dict | None = None) -> float | None:
    """Distance (m) between an opening anchor's centre and `opening`'s when they are the same
    opening: the host walls match (`wall_match_m`) and the centres (along the wall and in height)
    lie within MATCH_DISTANCE_M; None otherwise. The centre is compared in plan position (survives
    a re-detected wall start) and along the wall (survives a user's move of the wall's ends)."""
    try:
        host = building.wall(opening.wall_id)
    except KeyError:
        return None
    if all(wall_match_m(host, v) is None for v in _variants(anchor["wall"], host_overrides)):
        return None
    u_c, z_c = opening.u_center_m, _storey_z(building, host) + opening.sill_m + opening.height_m / 2
    xy = np.asarray(host.start, float) + host.direction * u_c
    best = None
    for v in _variants(anchor, overrides):
        a_u = v["u_start_m"] + v["width_m"] / 2
        a_z = v["storey_z"] + v["sill_m"] + v["height_m"] / 2
        w0, w1 = np.asarray(v["wall"]["start"], float), np.asarray(v["wall"]["end"], float)
        a_xy = w0 + (w1 - w0) / max(np.hypot(*(w1 - w0)), 1e-12) * a_u
        for distance in (math.hypot(*(a_xy - xy), a_z - z_c), math.hypot(a_u - u_c, a_z - z_c)):
            if distance <= MATCH_DISTANCE_M and (best is None or distance < best):
                best = float(distance)
    return best


def match_m(building: Building, element: Element, anchor: dict, edits: Edits, edit_id: str) -> float | None:
    """How far `element` is from the edited element `edit_id` (whose anchor is `anchor`), or None
    when it is not the same element."""
    overrides = edits.overrides.get(edit_id)
    kind = anchor.get("kind")
    if kind == "wall" and isinstance(element, Wall):
        scores = [wall_match_m(element, v) for v in _variants(anchor, overrides)]
    elif kind == "opening" and isinstance(element, Opening):
        scores = [opening_match_m(building, element, anchor, edits.overrides.get(anchor["wall_id"]), overrides)]
    elif kind == "storey" and isinstance(element, Storey):
        scores = [abs(element.elevation - v["elevation"]) for v in _variants(anchor, overrides)]
        scores = [d for d in scores if d <= MATCH_DISTANCE_M]
    elif kind == "slab" and isinstance(element, Slab) and element.kind == anchor["slab_kind"]:
        scores = [d for d in [abs(element.top_z - anchor["top_z"])] if d <= MATCH_DISTANCE_M]
    elif kind == "space" and isinstance(element, Space) and element.outline:
        other = element_anchor(building, element)
        d = float(np.hypot(*np.subtract(other["centre"], anchor["centre"])))
        scores = [d] if d <= SPACE_MATCH_M and abs(other["storey_z"] - anchor["storey_z"]) <= STOREY_MATCH_M else []
    else:
        scores = []
    scores = [s for s in scores if s is not None]
    return min(scores) if scores else None


_ANCHOR_LISTS = {"wall": "walls", "opening": "openings", "storey": "storeys", "slab": "slabs", "space": "spaces"}


def apply_edits(building: Building, edits: Edits) -> tuple[list[str], dict[str, str]]:
    """Apply `edits` to `building` (a fresh run's result) in place.

    An edit goes to the element with its id only when that element is still the same element
    (`match_m` against the edit's anchor); otherwise to the unclaimed element of its kind that
    matches best, and the edit is re-keyed to that element's id (`edits` is updated). Edits whose
    element is gone are kept (a later re-run may bring it back) and reported.
    Returns (report lines for the Log, {old id: new id} of re-keyed edits)."""
    report: list[str] = []
    for element_id, data in edits.added.items():
        if not _exists(building, element_id):
            element = _KINDS[data["kind"]](**copy.deepcopy(data["data"]))
            getattr(building, _LISTS[type(element)]).append(element)
    edited = [i for i in dict.fromkeys(list(edits.overrides) + list(edits.deleted)) if i not in edits.added]
    target: dict[str, str] = {}
    pending = []
    for element_id in edited:
        anchor = edits.anchors.get(element_id)
        element = _find(building, element_id)
        if element is not None and (anchor is None or match_m(building, element, anchor, edits, element_id)
                                    is not None):
            target[element_id] = element_id
        elif anchor is not None:
            pending.append(element_id)
        else:
            report.append(f"edit to {element_id} no longer applies: the element was not found again")
    claimed = set(target.values())
    pairs = []
    for element_id in pending:
        anchor = edits.anchors[element_id]
        for candidate in getattr(building, _ANCHOR_LISTS.get(anchor.get("kind"), "walls")):
            if candidate.id not in claimed and candidate.id not in edits.added:
                score = match_m(building, candidate, anchor, edits, element_id)
                if score is not None:
                    pairs.append((score, element_id, candidate.id))
    renames: dict[str, str] = {}
    for score, element_id, candidate_id in sorted(pairs):
        if element_id not in target and candidate_id not in claimed:
            target[element_id] = renames[element_id] = candidate_id
            claimed.add(candidate_id)
    for element_id in pending:
        if element_id not in target:
            kind = edits.anchors[element_id].get("kind", "element")
            report.append(f"edit to {element_id} no longer applies: the {kind} was not found again")
    for old, new in renames.items():
        report.append(f"edit to {old} applied to {new}: the re-run renumbered it")
    _rekey(edits, renames, report)
    for element_id, fields in edits.overrides.items():
        element = _find(building, element_id) if element_id in target.values() else None
        if element is not None:
            for name, value in fields.items():
                setattr(element, name, copy.deepcopy(value))
    for element_id in edits.deleted:
        if element_id in target.values():
            _remove(building, element_id)
    return report, renames


def _rekey(edits: Edits, renames: dict[str, str], report: list[str]) -> None:
    """Move re-keyed edits to their new ids. An edit left behind whose old id now names another
    (re-keyed) element's edit is dropped: two edits cannot share an id."""
    if not renames:
        return
    moved = set(renames)
    taken = set(renames.values())
    overrides, anchors, deleted = {}, {}, []
    for old in list(dict.fromkeys(list(edits.overrides) + list(edits.deleted))):
        new = renames.get(old, old)
        if old not in moved and old in taken:
            report.append(f"edit to {old} dropped: its element is gone and the id now names another element")
            continue
        if old in edits.overrides:
            overrides[new] = edits.overrides[old]
        if old in edits.deleted:
            deleted.append(new)
        if old in edits.anchors:
            anchors[new] = edits.anchors[old]
    for key, anchor in edits.anchors.items():       # anchors of hosts referenced by opening anchors
        if key not in moved and key not in anchors and key not in taken:
            anchors[key] = anchor
    for anchor in anchors.values():
        if anchor.get("kind") == "opening" and anchor.get("wall_id") in renames:
            anchor["wall_id"] = renames[anchor["wall_id"]]
    edits.overrides, edits.anchors, edits.deleted = overrides, anchors, deleted


def _find(building: Building, element_id: str):
    try:
        return building.element(element_id)
    except KeyError:
        return None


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
        self.dirty = True
        return token

    def restore_field(self, token: tuple) -> None:
        """Undo one `set_field`, also after a re-run renumbered the element (or lost it)."""
        generation, element_id, name, old_value, had_override, old_override = token
        element_id = self.current_id(element_id, generation)
        element = _find(self.building, element_id)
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
        self.dirty = True

    def delete_element(self, element_id: str) -> tuple[int, list[tuple[str, int, Element]]]:
        element = _find(self.building, element_id)
        if element is None:
            raise KeyError(element_id)
        self._anchor(element_id, element)
        removed = _remove(self.building, element_id)
        if element_id not in self.edits.deleted:
            self.edits.deleted.append(element_id)
        self.dirty = True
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
                if _find(self.building, self.current_id(element.id, generation)) is None:
                    element.id = self.current_id(element.id, generation)
                    items = getattr(self.building, attr)
                    items.insert(min(index, len(items)), element)
        if element_id in self.edits.deleted:
            self.edits.deleted.remove(element_id)
        self._drop_anchor_if_unedited(element_id)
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
        try:   # the values of the last run: the GUI compares them with the current ones
            Params.from_dict((doc.get("building") or {}).get("params") or {}, source="building.params")
        except ParamsError as exc:
            raise InputError(path, f"field {exc}") from None
        project.edits = Edits.from_dict(doc.get("edits", {}))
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

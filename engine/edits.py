"""The user's edits and how they find their element again after a re-run.

The GUI changes the Building only through engine.project.Project's edit methods, which record every
change in `Edits`, with where the element was before its first edit (its anchor). After a re-run of
some stages, `apply_edits` applies the recorded edits again to the same elements: by id when the
element at that id is still at its anchor, otherwise to the element found at the anchor (a re-run
may renumber a wall's openings), so corrections survive re-running later stages and never land on
a different element.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cloud2ifc.engine.model import Building, Element, Opening, Slab, Space, Storey, Wall


#: Building list attribute per element class, for delete/add.
ELEMENT_LISTS = {Storey: "storeys", Slab: "slabs", Wall: "walls", Opening: "openings", Space: "spaces"}
KINDS = {"storey": Storey, "slab": Slab, "wall": Wall, "opening": Opening, "space": Space}



def element_kind(element: Element) -> str:
    """"wall", "opening", ... for an element instance."""
    for name, cls in KINDS.items():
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
        if not element_exists(building, element_id):
            element = KINDS[data["kind"]](**copy.deepcopy(data["data"]))
            getattr(building, ELEMENT_LISTS[type(element)]).append(element)
    edited = [i for i in dict.fromkeys(list(edits.overrides) + list(edits.deleted)) if i not in edits.added]
    target: dict[str, str] = {}
    pending = []
    for element_id in edited:
        anchor = edits.anchors.get(element_id)
        element = find_element(building, element_id)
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
        element = find_element(building, element_id) if element_id in target.values() else None
        if element is not None:
            for name, value in fields.items():
                setattr(element, name, copy.deepcopy(value))
    for element_id in edits.deleted:
        if element_id in target.values():
            remove_element(building, element_id)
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


def find_element(building: Building, element_id: str):
    try:
        return building.element(element_id)
    except KeyError:
        return None


def element_exists(building: Building, element_id: str) -> bool:
    try:
        building.element(element_id)
        return True
    except KeyError:
        return False


def remove_element(building: Building, element_id: str) -> list[tuple[str, int, Element]]:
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
    """A copy without rejected elements (and without openings of rejected or missing walls); a level
    the engine left out (`Storey.left_out`) stays, for the IFC writer to give its slabs to the storey below."""
    out = copy.deepcopy(building)
    keep = lambda items: [e for e in items if e.status != "rejected"]  # noqa: E731
    out.storeys = [s for s in out.storeys if s.status != "rejected" or s.left_out]
    out.slabs, out.walls, out.spaces = keep(out.slabs), keep(out.walls), keep(out.spaces)
    wall_ids = {w.id for w in out.walls}
    out.openings = [o for o in keep(out.openings) if o.wall_id in wall_ids]
    return out


#: Element lists a reviewer goes through (storeys are not reviewed one by one).
REVIEWED_LISTS = ("walls", "openings", "slabs", "spaces")


def storey_element_ids(building: Building, storey_id: str) -> list[str]:
    """Ids of the walls, their openings, the slabs and the spaces of storey `storey_id`, in that order."""
    walls = [w.id for w in building.walls_of(storey_id)]
    on_walls = set(walls)
    return (walls + [o.id for o in building.openings if o.wall_id in on_walls]
            + [s.id for s in building.slabs if s.storey_id == storey_id]
            + [s.id for s in building.spaces_of(storey_id)])


def review_counts(building: Building, storey_id: str | None = None) -> tuple[int, int]:
    """(reviewed, total): the walls, openings, slabs and spaces (of storey `storey_id`, or of the
    whole building) and how many of them are accepted or rejected, i.e. no longer "proposed"."""
    if storey_id is None:
        elements = [e for attr in REVIEWED_LISTS for e in getattr(building, attr)]
    else:
        ids = set(storey_element_ids(building, storey_id))
        elements = [e for attr in REVIEWED_LISTS for e in getattr(building, attr) if e.id in ids]
    return sum(e.status != "proposed" for e in elements), len(elements)

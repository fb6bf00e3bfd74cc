"""Rooms (IfcSpace) per storey: the regions enclosed by the wall axes, shrunk to the clear interior.

The axes of a storey's walls, each extended a little past its ends so that T-junctions and corners
that miss by a few centimetres still close, and a free end (no wall there) run on along its axis to
the next wall across a gap up to a doorway's width (the wall over a door not found) or to where it
crosses another free end's run-on (a corner both walls stop short of), are noded and polygonised
(shapely). Every bounded face of that arrangement is a room candidate; its clear floor outline is
the face minus the wall footprints (each wall's rectangle of its own thickness), so walls of
different thickness are handled exactly. Doors are part of their walls here, so rooms joined by a
door stay separate.
"""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.strtree import STRtree

from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.model import Building, Opening, Slab, Space, Storey, Wall
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import StageResult


def wall_footprint(wall: Wall, extend_m: float = 0.0) -> Polygon:
    """The wall's plan rectangle (its thickness about the axis), lengthened by half its thickness
    plus `extend_m` (m) at each end so that corners are covered."""
    d, n = wall.direction, wall.normal
    ext = wall.thickness / 2 + extend_m
    s = np.asarray(wall.start) - d * ext
    e = np.asarray(wall.end) + d * ext
    h = wall.thickness / 2
    return Polygon([s + n * h, e + n * h, e - n * h, s - n * h])


def closed_axis_lines(walls: list[Wall], axis_extension_m: float = 0.3, max_gap_m: float = 1.2) -> list[LineString]:
    """The walls' axes, each extended by its half thickness plus `axis_extension_m` (m) at both ends;
    an end with no other wall's axis that near (a free end) runs on along its axis, up to `max_gap_m`
    (m) farther, to the first other wall's axis it meets: walls that stop short of each other at a
    doorway whose lintel was not found still close the room across the gap. Two free ends of walls
    at an angle whose run-ons cross (a corner both walls stop short of: furniture or a thin scan hid
    it) both run on to the crossing. A free end meeting nothing within the gap keeps the plain
    extension."""
    d = np.array([w.direction for w in walls], float).reshape(-1, 2)
    ext = np.array([w.thickness / 2 + axis_extension_m for w in walls])
    starts, ends = np.array([w.start for w in walls], float), np.array([w.end for w in walls], float)
    plain = [LineString([s - u * e, t + u * e]) for s, t, u, e in zip(starts, ends, d, ext)]
    tree = STRtree(plain)
    free = {}      # (wall, 0 at its start or 1 at its end) -> the run-on line of that free end
    for k in range(len(walls)):
        for e, (point, outward) in enumerate(((starts[k], -d[k]), (ends[k], d[k]))):
            near = [j for j in tree.query(Point(point), predicate="dwithin", distance=ext[k]) if j != k]
            if not near and max_gap_m > 0:
                free[k, e] = LineString([point, point + outward * (ext[k] + max_gap_m)])
    runs = list(free.values())
    run_owner = np.array([k for k, _ in free], dtype=np.int64)
    run_tree = STRtree(runs) if runs else None
    lines = []
    for k in range(len(walls)):
        reach = [ext[k], ext[k]]
        for e, point in enumerate((starts[k], ends[k])):
            probe = free.get((k, e))
            if probe is None:
                continue
            hits = [Point(point).distance(probe.intersection(plain[j]))
                    for j in tree.query(probe, predicate="intersects") if j != k]
            # a crossing with another free end's run-on: a point (collinear run-ons are the gap above)
            crossings = [probe.intersection(runs[j]) for j in run_tree.query(probe, predicate="intersects")
                         if run_owner[j] != k]
            hits += [Point(point).distance(c) for c in crossings if c.geom_type == "Point"]
            if hits:
                reach[e] = max(ext[k], min(hits) + 0.01)   # a centimetre past the axis, so that they node
        lines.append(LineString([starts[k] - d[k] * reach[0], ends[k] + d[k] * reach[1]]))
    return lines


def room_polygons(walls: list[Wall], axis_extension_m: float = 0.3, min_area_m2: float = 1.0,
                  simplify_m: float = 0.01, max_gap_m: float = 1.2) -> list[Polygon]:
    """Clear-interior room outlines enclosed by `walls` (one storey).

    axis_extension_m: each axis is extended by its half thickness plus this (m) at both ends to
    close small gaps at junctions; max_gap_m: a free end runs on to the next wall up to this much
    farther (m; `closed_axis_lines`); min_area_m2: smaller regions are dropped (m2); simplify_m:
    outline simplification tolerance (m). Returns polygons sorted by (min y, min x) of their bounds.
    """
    if len(walls) < 3:
        return []
    noded = shapely.unary_union(closed_axis_lines(walls, axis_extension_m, max_gap_m))
    faces = shapely.get_parts(shapely.polygonize(shapely.get_parts(noded)))
    solid = shapely.unary_union([wall_footprint(w) for w in walls])
    rooms = []
    for face in faces:
        clear = face.difference(solid)
        for part in shapely.get_parts(clear):
            if part.area >= min_area_m2:
                rooms.append(part.simplify(simplify_m, preserve_topology=True))
    rooms.sort(key=lambda p: (round(p.bounds[1], 2), round(p.bounds[0], 2)))
    return rooms


def closing_walls(mine: list[Wall], walls: list[Wall], storey: Storey, reach_m: float = 0.3,
                  min_z_overlap_m: float = 0.5) -> list[Wall]:
    """The walls of other storeys that close a split level's rooms: standing beside its heights
    (their z spans overlap by `min_z_overlap_m`) with one of its walls `mine` ending within
    `reach_m` of their axis (a wing's walls end on the main building's facade)."""
    top = storey.elevation + storey.height
    ends = shapely.MultiPoint([p for w in mine for p in (w.start, w.end)]) if mine else None
    out = []
    for w in walls:
        if ends is None or w.storey_id == storey.id or w.status == "rejected":
            continue
        overlap = min(top, w.base_z + w.height) - max(storey.elevation, w.base_z)
        if overlap >= min_z_overlap_m and LineString([w.start, w.end]).distance(ends) <= reach_m:
            out.append(w)
    return out


def gallery_rooms(gallery: Storey, storeys: list[Storey], slabs: list[Slab], spaces: list[Space],
                  min_area_m2: float = 1.0, simplify_m: float = 0.01) -> list[Polygon]:
    """The rooms of a storey with no walls of its own that is a gallery over a double-height hall
    (`storeys.hall_under`): its floor slab's outline within each of the hall's rooms (`spaces`,
    the hall's already found), parts of at least `min_area_m2` (m2). [] for any other storey."""
    from cloud2ifc.engine.stages.storeys import hall_under
    hall = hall_under(gallery, storeys)
    floors = [Polygon(sl.outline) for sl in slabs if sl.storey_id == gallery.id and sl.kind != "roof"
              and len(sl.outline) >= 3]
    if hall is None or not floors:
        return []
    floor = shapely.make_valid(shapely.union_all(floors))
    rooms = []
    for space in spaces:
        if space.storey_id == hall.id and len(space.outline) >= 3:
            for part in shapely.get_parts(floor.intersection(shapely.make_valid(Polygon(space.outline)))):
                if isinstance(part, Polygon) and part.area >= min_area_m2:
                    rooms.append(part.simplify(simplify_m, preserve_topology=True))
    rooms.sort(key=lambda p: (round(p.bounds[1], 2), round(p.bounds[0], 2)))
    return rooms


def detect_spaces(walls: list[Wall], storeys: list[Storey], axis_extension_m: float = 0.3,
                  min_area_m2: float = 1.0, max_gap_m: float = 1.2,
                  slabs: list[Slab] = ()) -> tuple[list[Space], dict[str, dict]]:
    """Spaces of every storey. Returns (spaces, diagnostics per storey id). A storey with no walls
    of its own over a double-height hall (a gallery) has its floor `slabs` within the hall's rooms
    (`gallery_rooms`).

    Names are "Room <storey number>.<room number>" (storeys from 0 by elevation, rooms from 1);
    height_m is the storey height; outlines are counter-clockwise without the closing vertex.
    Only the outer ring is kept as the outline; the area is the clear area (inner rings subtracted).
    """
    spaces, diagnostics = [], {}
    for number, storey in enumerate(sorted(storeys, key=lambda s: s.elevation)):
        mine = [w for w in walls if w.storey_id == storey.id and w.status != "rejected"]
        rooms = room_polygons(mine + closing_walls(mine, walls, storey), axis_extension_m, min_area_m2,
                              max_gap_m=max_gap_m) if mine else gallery_rooms(storey, storeys, slabs, spaces,
                                                                              min_area_m2)
        for k, room in enumerate(rooms):
            ring = shapely.geometry.polygon.orient(room, sign=1.0).exterior.coords[:-1]
            spaces.append(Space(
                id=f"space-{storey.id}-{k}", storey_id=storey.id, name=f"Room {number}.{k + 1}",
                outline=[[float(x), float(y)] for x, y in ring], area_m2=float(room.area),
                height_m=float(storey.height), confidence=1.0))
        diagnostics[storey.id] = {"walls_used": len(mine), "rooms": len(rooms),
                                  "axis_extension_m": axis_extension_m, "max_gap_m": max_gap_m, "min_area_m2": min_area_m2,
                                  "areas_m2": [float(r.area) for r in rooms]}
    return spaces, diagnostics


def uncovered_floor_warnings(report, storeys: list[Storey], diagnostics: dict) -> list[str]:
    """One warning per storey whose floor the spaces do not cover (the model checks' uncovered_floor
    findings, summed), its area also put in that storey's `diagnostics` as "uncovered_floor_m2"."""
    area: dict[str, float] = {}
    for f in report.findings:
        if f.check == "uncovered_floor":
            area[f.element_ids[0]] = area.get(f.element_ids[0], 0.0) + f.value
    out = []
    for storey in storeys:
        if storey.id in area:
            diagnostics.setdefault(storey.id, {})["uncovered_floor_m2"] = area[storey.id]
            out.append(f"spaces: {area[storey.id]:.1f} m2 of the floor of {storey.name or storey.id} lie in no "
                       f"space (its walls do not close there): check its walls")
    return out


def run(walls: list[Wall], storeys: list[Storey], slabs: list[Slab], openings: list[Opening], params: Params,
        ctx: StageContext) -> StageResult:
    """Rooms per storey from the wall axes (parameters `spaces`), then the model checks of the whole
    result (engine.checks). Returns products {"spaces": [Space]}; diagnostics per storey id, and
    "checks": the CheckReport as a dict (what a modeller should look at); a warning per storey with
    floor in no space (`uncovered_floor_warnings`)."""
    if not params.spaces.enabled:
        spaces, diagnostics = [], {"skipped": "spaces.enabled is false"}
    else:
        spaces, diagnostics = detect_spaces(walls, storeys, axis_extension_m=params.spaces.axis_extension_m,
                                            min_area_m2=params.spaces.min_area_m2,
                                            max_gap_m=params.spaces.max_gap_m, slabs=slabs)
    model = Building(storeys=storeys, slabs=slabs, walls=walls, openings=openings, spaces=spaces)
    report = check_model(model)
    diagnostics["checks"] = report.to_dict()
    warnings = uncovered_floor_warnings(report, storeys, diagnostics) if params.spaces.enabled else []
    return StageResult({"spaces": spaces}, diagnostics, warnings)

"""Model checks: what a modeller should look at, computed from the detected model alone (no truth).

    report = check_model(building)
    report.findings          # [Finding(check, element_ids, message, value)]
    report.counts            # {check name: findings}
    report.to_dict()         # for the JSON report and the pipeline's spaces diagnostics

One function per check; each takes the Building and returns its findings. Rejected elements are
left out (they are not exported). The checks:
- `short_walls`: walls shorter than `min_length_m` (a stub, or a piece of a wall split in two);
- `close_parallel_walls`: parallel walls closer than `min_gap_m` face to face that overlap along
  their length (a duplicate copy of one wall, or a wall split into overlapping stubs);
- `overlapping_walls`: wall footprints that overlap beyond their joins (a wall through another);
- `walls_outside_slab`: walls standing beyond their storey's floor slab (hedges, vehicles, a
  neighbour's facade taken for walls);
- `overlapping_openings`: openings whose cut-outs overlap (the same door found in two walls);
- `uncovered_floor`: parts of a storey's floor slab, inside its walls, that no space covers.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from cloud2ifc.engine.model import Building, Opening, Wall


@dataclass
class Finding:
    """One thing to check: `check` names the rule, `element_ids` the elements concerned, `value` the
    measured quantity the message gives (m or m2)."""

    check: str
    element_ids: list[str]
    message: str
    value: float


@dataclass
class CheckReport:
    findings: list[Finding] = field(default_factory=list)
    walls_checked: int = 0

    @property
    def counts(self) -> dict[str, int]:
        return {name: sum(f.check == name for f in self.findings) for name in CHECKS}

    def to_dict(self) -> dict:
        return {"walls_checked": self.walls_checked, "counts": self.counts,
                "findings": [asdict(f) for f in self.findings]}


def _active(items):
    return [e for e in items if e.status != "rejected"]


def _footprint(wall: Wall) -> Polygon:
    """The wall's plan rectangle: its axis, its thickness about it (no extension at the ends)."""
    n, h = wall.normal, wall.thickness / 2
    s, e = np.asarray(wall.start, float), np.asarray(wall.end, float)
    return Polygon([s + n * h, e + n * h, e - n * h, s - n * h])


def _parallel(a: Wall, b: Wall, parallel_deg: float) -> bool:
    return abs(float(a.direction @ b.direction)) >= np.cos(np.radians(parallel_deg))


def _pairs_by_storey(walls: list[Wall], reach_m: float = np.inf):
    """Pairs of walls of one storey whose axes' bounding boxes come within `reach_m` (m) of each
    other (by default every pair)."""
    if not walls:
        return
    lo = np.array([np.minimum(w.start, w.end) for w in walls], float)
    hi = np.array([np.maximum(w.start, w.end) for w in walls], float)
    for i, a in enumerate(walls):
        near = np.all((lo[i + 1:] <= hi[i] + reach_m) & (hi[i + 1:] >= lo[i] - reach_m), axis=1)
        for j in np.nonzero(near)[0] + i + 1:
            if walls[j].storey_id == a.storey_id:
                yield a, walls[j]


def short_walls(building: Building, min_length_m: float = 0.6) -> list[Finding]:
    """Walls shorter than `min_length_m` (m)."""
    return [Finding("short_walls", [w.id], f"wall {w.id} is {w.length:.2f} m long (< {min_length_m} m)", w.length)
            for w in _active(building.walls) if w.length < min_length_m]


def close_parallel_walls(building: Building, min_gap_m: float = 0.6, min_overlap_m: float = 0.1,
                         parallel_deg: float = 5.0) -> list[Finding]:
    """Pairs of walls within `parallel_deg` of parallel whose facing faces are less than `min_gap_m`
    apart (m; overlapping bodies count as 0) over at least `min_overlap_m` (m) of their length."""
    out = []
    for a, b in _pairs_by_storey(_active(building.walls)):
        if not _parallel(a, b, parallel_deg):
            continue
        d = a.direction
        ta = sorted(float((np.asarray(p) - a.start) @ d) for p in (b.start, b.end))
        overlap = min(a.length, ta[1]) - max(0.0, ta[0])
        across = abs(float((np.add(b.start, b.end) / 2 - a.start) @ a.normal))
        gap = max(0.0, across - 0.5 * (a.thickness + b.thickness))
        if overlap >= min_overlap_m and gap < min_gap_m:
            out.append(Finding("close_parallel_walls", [a.id, b.id],
                               f"walls {a.id} and {b.id} run parallel {gap:.2f} m apart over {overlap:.2f} m", gap))
    return out


def overlapping_walls(building: Building, min_area_m2: float = 0.01, parallel_deg: float = 5.0) -> list[Finding]:
    """Non-parallel walls whose footprints overlap by more than `min_area_m2` (m2) beyond their joins:
    around every wall end, a square of the two walls' thickness is where a corner or a T-junction
    legitimately overlaps. Parallel overlaps are `close_parallel_walls`' findings."""
    out = []
    walls = _active(building.walls)
    # footprints reach half a thickness beyond the axes: farther apart, they cannot overlap
    reach = max((w.thickness for w in walls), default=0.0)
    for a, b in _pairs_by_storey(walls, reach):
        if _parallel(a, b, parallel_deg):
            continue
        overlap = _footprint(a).intersection(_footprint(b))
        if overlap.area <= min_area_m2:
            continue
        reach = a.thickness + b.thickness
        joints = shapely.union_all([shapely.Point(p).buffer(reach, cap_style="square")
                                    for p in (a.start, a.end, b.start, b.end)])
        beyond = overlap.difference(joints).area
        if beyond > min_area_m2:
            out.append(Finding("overlapping_walls", [a.id, b.id],
                               f"walls {a.id} and {b.id} overlap by {beyond:.2f} m2 beyond their joins", beyond))
    return out


def _floor_outlines(building: Building) -> dict[str, Polygon]:
    """Each storey's floor slab outline (the slab whose storey_id is the storey's, not the roof), as
    the IFC models it: on its storey walls' outer faces where they enclose the traced slab (a far
    end of a room scanned thinly leaves the traced floor short of its wall)."""
    from cloud2ifc.engine.ifc.slabs import outline_on_wall_faces
    out = {}
    for slab in _active(building.slabs):
        if slab.kind != "roof" and len(slab.outline) >= 3:
            walls = _active(building.walls_of(slab.storey_id))
            outline = outline_on_wall_faces(walls, slab.outline) or slab.outline
            poly = shapely.make_valid(Polygon(outline))
            out[slab.storey_id] = poly if slab.storey_id not in out else out[slab.storey_id].union(poly)
    return out


def walls_outside_slab(building: Building, tolerance_m: float = 0.1, min_outside_m: float = 0.3) -> list[Finding]:
    """Walls whose axis runs more than `min_outside_m` (m) outside their storey's floor slab grown by
    half the wall's thickness plus `tolerance_m` (m). Storeys without a floor slab are not checked."""
    floors = _floor_outlines(building)
    out = []
    for w in _active(building.walls):
        floor = floors.get(w.storey_id)
        if floor is None:
            continue
        outside = LineString([w.start, w.end]).difference(floor.buffer(w.thickness / 2 + tolerance_m)).length
        if outside > min_outside_m:
            out.append(Finding("walls_outside_slab", [w.id],
                               f"wall {w.id} stands {outside:.2f} m outside the floor slab of {w.storey_id}", outside))
    return out


def _opening_box(opening: Opening, wall: Wall) -> Polygon:
    """The opening's cut-out in plan: the wall's rectangle over the opening's width."""
    d, n, h = wall.direction, wall.normal, wall.thickness / 2
    s = np.asarray(wall.start, float) + d * opening.u_start_m
    e = s + d * opening.width_m
    return Polygon([s + n * h, e + n * h, e - n * h, s - n * h])


def overlapping_openings(building: Building, min_area_m2: float = 0.01) -> list[Finding]:
    """Openings (of one wall or of two) whose cut-outs overlap in plan by more than `min_area_m2` (m2)
    and in height."""
    walls = {w.id: w for w in _active(building.walls)}
    items = []
    for o in _active(building.openings):
        wall = walls.get(o.wall_id)
        if wall is not None:
            items.append((o, wall, _opening_box(o, wall), wall.base_z + o.sill_m))
    out = []
    for i, (a, wa, box_a, za) in enumerate(items):
        for b, wb, box_b, zb in items[i + 1:]:
            if wa.storey_id != wb.storey_id:
                continue
            dz = min(za + a.height_m, zb + b.height_m) - max(za, zb)
            area = box_a.intersection(box_b).area
            if dz > 0 and area > min_area_m2:
                out.append(Finding("overlapping_openings", [a.id, b.id],
                                   f"openings {a.id} ({wa.id}) and {b.id} ({wb.id}) overlap", area))
    return out


def uncovered_floor(building: Building, min_area_m2: float = 1.0, min_width_m: float = 0.5) -> list[Finding]:
    """Regions of a storey's floor slab, less the wall footprints, that no space covers: each one at
    least `min_area_m2` (m2) and `min_width_m` (m) wide (slivers along the slab's edge are not rooms).
    The walls are the storey's own and those of other storeys its rooms close on (a split level's
    on the main building's facade: spaces.closing_walls)."""
    from cloud2ifc.engine.stages.spaces import closing_walls
    floors = _floor_outlines(building)
    everything = _active(building.walls)
    out = []
    for storey in building.storeys:
        floor = floors.get(storey.id)
        if floor is None:
            continue
        mine = [w for w in everything if w.storey_id == storey.id]
        walls = [_footprint(w) for w in mine + closing_walls(mine, everything, storey) if w.length > 0]
        spaces = [shapely.make_valid(Polygon(s.outline)) for s in _active(building.spaces)
                  if s.storey_id == storey.id and len(s.outline) >= 3]
        left = floor.difference(shapely.union_all(walls + spaces)) if walls or spaces else floor
        left = left.buffer(-min_width_m / 2).buffer(min_width_m / 2)
        for part in shapely.get_parts(left):
            if part.area >= min_area_m2:
                x, y = part.representative_point().coords[0]
                out.append(Finding("uncovered_floor", [storey.id],
                                   f"{part.area:.1f} m2 of the floor of {storey.name or storey.id} around "
                                   f"({x:.1f}, {y:.1f}) is in no space", float(part.area)))
    return out


#: The checks in report order.
CHECKS = {f.__name__: f for f in (short_walls, close_parallel_walls, overlapping_walls, walls_outside_slab,
                                  overlapping_openings, uncovered_floor)}


def check_model(building: Building) -> CheckReport:
    """Every check of CHECKS on `building`, with default limits."""
    findings = [finding for check in CHECKS.values() for finding in check(building)]
    return CheckReport(findings, walls_checked=len(_active(building.walls)))

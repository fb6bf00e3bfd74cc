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

import dataclasses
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


class _WallArrays:
    """The walls' axes as arrays (m): start, end, unit direction, left normal, length, thickness,
    so that the checks measure all candidate pairs in one array operation."""

    def __init__(self, walls: list[Wall]) -> None:
        self.start = np.array([w.start for w in walls], float).reshape(-1, 2)
        self.end = np.array([w.end for w in walls], float).reshape(-1, 2)
        vector = self.end - self.start
        self.length = np.hypot(vector[:, 0], vector[:, 1])
        self.direction = vector / np.maximum(self.length, 1e-12)[:, None]
        self.normal = np.column_stack([-self.direction[:, 1], self.direction[:, 0]])
        self.thickness = np.array([w.thickness for w in walls], float)

    def footprints(self, index=slice(None)) -> np.ndarray:
        """The walls' plan rectangles (shapely polygons): the axis, the thickness about it, no
        extension at the ends."""
        offset = self.normal[index] * (self.thickness[index] / 2)[:, None]
        s, e = self.start[index], self.end[index]
        return shapely.polygons(np.stack([s + offset, e + offset, e - offset, s - offset], axis=1))


def _pairs_by_storey(walls: list[Wall], reach_m: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (i, j), i < j, in row order, of the pairs of walls of one storey whose axes'
    bounding boxes come within `reach_m` (m) of each other (by default every pair of the storey).
    Sort and sweep along x, then the y test, in array operations: a large office floor's walls
    are not compared pair by pair."""
    if not walls:
        return np.empty(0, int), np.empty(0, int)
    ends = np.array([[w.start, w.end] for w in walls], float)                      # (n, 2 ends, 2)
    lo, hi = ends.min(axis=1) - reach_m / 2, ends.max(axis=1) + reach_m / 2
    storey = np.unique([w.storey_id for w in walls], return_inverse=True)[1]
    order = np.argsort(lo[:, 0], kind="stable")
    lo, hi, storey = lo[order], hi[order], storey[order]
    # every wall after k in x order whose box starts before k's ends overlaps it in x
    stop = np.searchsorted(lo[:, 0], hi[:, 0], side="right")
    counts = np.maximum(stop - np.arange(len(walls)) - 1, 0)
    first = np.repeat(np.arange(len(walls)), counts)
    second = first + 1 + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    near = ((storey[first] == storey[second]) & (lo[second, 1] <= hi[first, 1]) & (hi[second, 1] >= lo[first, 1]))
    a, b = order[first[near]], order[second[near]]
    i, j = np.minimum(a, b), np.maximum(a, b)
    row = np.lexsort((j, i))
    return i[row], j[row]


def _parallel(a: _WallArrays, i: np.ndarray, j: np.ndarray, parallel_deg: float) -> np.ndarray:
    return np.abs(np.sum(a.direction[i] * a.direction[j], axis=1)) >= np.cos(np.radians(parallel_deg))


def short_walls(building: Building, min_length_m: float = 0.6) -> list[Finding]:
    """Walls shorter than `min_length_m` (m)."""
    return [Finding("short_walls", [w.id], f"wall {w.id} is {w.length:.2f} m long (< {min_length_m} m)", w.length)
            for w in _active(building.walls) if w.length < min_length_m]


def close_parallel_walls(building: Building, min_gap_m: float = 0.6, min_overlap_m: float = 0.1,
                         parallel_deg: float = 5.0) -> list[Finding]:
    """Pairs of walls within `parallel_deg` of parallel whose facing faces are less than `min_gap_m`
    apart (m; overlapping bodies count as 0) over at least `min_overlap_m` (m) of their length."""
    walls = _active(building.walls)
    w = _WallArrays(walls)
    # faces closer than min_gap_m: the axes are within min_gap_m plus the two half thicknesses
    i, j = _pairs_by_storey(walls, min_gap_m + (w.thickness.max() if walls else 0.0))
    keep = _parallel(w, i, j, parallel_deg)
    i, j = i[keep], j[keep]
    d, origin = w.direction[i], w.start[i]
    ta = np.sort(np.column_stack([np.sum((w.start[j] - origin) * d, axis=1),
                                  np.sum((w.end[j] - origin) * d, axis=1)]), axis=1)
    overlap = np.minimum(w.length[i], ta[:, 1]) - np.maximum(0.0, ta[:, 0])
    across = np.abs(np.sum(((w.start[j] + w.end[j]) / 2 - origin) * w.normal[i], axis=1))
    gap = np.maximum(0.0, across - 0.5 * (w.thickness[i] + w.thickness[j]))
    hit = (overlap >= min_overlap_m) & (gap < min_gap_m)
    return [Finding("close_parallel_walls", [walls[a].id, walls[b].id],
                    f"walls {walls[a].id} and {walls[b].id} run parallel {g:.2f} m apart over {o:.2f} m", float(g))
            for a, b, g, o in zip(i[hit], j[hit], gap[hit], overlap[hit])]


def overlapping_walls(building: Building, min_area_m2: float = 0.01, parallel_deg: float = 5.0) -> list[Finding]:
    """Non-parallel walls whose footprints overlap by more than `min_area_m2` (m2) beyond their joins:
    around every wall end, a square of the two walls' thickness is where a corner or a T-junction
    legitimately overlaps. Parallel overlaps are `close_parallel_walls`' findings."""
    walls = _active(building.walls)
    w = _WallArrays(walls)
    # footprints reach half a thickness beyond the axes: farther apart, they cannot overlap
    i, j = _pairs_by_storey(walls, w.thickness.max() if walls else 0.0)
    keep = ~_parallel(w, i, j, parallel_deg)
    i, j = i[keep], j[keep]
    overlap = shapely.intersection(w.footprints(i), w.footprints(j))
    keep = shapely.area(overlap) > min_area_m2
    i, j, overlap = i[keep], j[keep], overlap[keep]
    reach = (w.thickness[i] + w.thickness[j])[:, None]
    ends = np.stack([w.start[i], w.end[i], w.start[j], w.end[j]], axis=1)          # (pairs, 4, 2)
    joints = shapely.union_all(shapely.box(ends[..., 0] - reach, ends[..., 1] - reach,
                                           ends[..., 0] + reach, ends[..., 1] + reach), axis=1)
    beyond = shapely.area(shapely.difference(overlap, joints))
    hit = beyond > min_area_m2
    return [Finding("overlapping_walls", [walls[a].id, walls[b].id],
                    f"walls {walls[a].id} and {walls[b].id} overlap by {area:.2f} m2 beyond their joins", float(area))
            for a, b, area in zip(i[hit], j[hit], beyond[hit])]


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


def walls_outside_slab(building: Building, tolerance_m: float = 0.1, min_outside_m: float = 0.3,
                       floors: dict | None = None) -> list[Finding]:
    """Walls whose axis runs more than `min_outside_m` (m) outside their storey's floor slab grown by
    half the wall's thickness plus `tolerance_m` (m). Storeys without a floor slab are not checked.
    `floors`: the storeys' `_floor_outlines` when already traced."""
    floors = _floor_outlines(building) if floors is None else floors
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
    by_storey: dict[str, list] = {}
    for k, o in enumerate(_active(building.openings)):
        wall = walls.get(o.wall_id)
        if wall is not None:
            z = wall.base_z + o.sill_m
            by_storey.setdefault(wall.storey_id, []).append((o, wall, _opening_box(o, wall), z, z + o.height_m, k))
    out = []
    for items in by_storey.values():
        # only cut-outs whose plan boxes and heights overlap are intersected (one array operation)
        bounds = np.array([item[2].bounds for item in items])                  # x0, y0, x1, y1
        z = np.array([item[3:5] for item in items])
        near = ((bounds[:, None, 0] <= bounds[None, :, 2]) & (bounds[:, None, 2] >= bounds[None, :, 0])
                & (bounds[:, None, 1] <= bounds[None, :, 3]) & (bounds[:, None, 3] >= bounds[None, :, 1])
                & (z[:, None, 0] < z[None, :, 1]) & (z[:, None, 1] > z[None, :, 0]))
        for i, j in zip(*np.nonzero(np.triu(near, k=1))):
            (a, wa, box_a, _, _, ka), (b, wb, box_b, _, _, kb) = items[i], items[j]
            area = box_a.intersection(box_b).area
            if area > min_area_m2:
                out.append(((ka, kb), Finding("overlapping_openings", [a.id, b.id],
                                              f"openings {a.id} ({wa.id}) and {b.id} ({wb.id}) overlap", area)))
    return [finding for _, finding in sorted(out, key=lambda pair: pair[0])]      # in the openings' order


def uncovered_floor(building: Building, min_area_m2: float = 1.0, min_width_m: float = 0.5,
                    floors: dict | None = None) -> list[Finding]:
    """Regions of a storey's floor slab, less the wall footprints, that no space covers: each one at
    least `min_area_m2` (m2) and `min_width_m` (m) wide (slivers along the slab's edge are not rooms).
    The walls are the storey's own and those of other storeys its rooms close on (a split level's
    on the main building's facade: spaces.closing_walls). `floors`: the storeys' `_floor_outlines`
    when already traced."""
    from cloud2ifc.engine.stages.spaces import closing_walls
    floors = _floor_outlines(building) if floors is None else floors
    everything = _active(building.walls)
    out = []
    for storey in _active(building.storeys):   # a level left out has no rooms to cover its floor
        floor = floors.get(storey.id)
        if floor is None:
            continue
        mine = [w for w in everything if w.storey_id == storey.id]
        walls = [w for w in mine + closing_walls(mine, everything, storey) if w.length > 0]
        walls = list(_WallArrays(walls).footprints()) if walls else []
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


def storey_part(building: Building, storey_ids) -> Building:
    """The part of `building` on the storeys `storey_ids`: their storeys, slabs, walls, the walls'
    openings and spaces. Every check looks at one storey at a time, so checking the parts storey by
    storey finds what checking the whole finds (an edit needs only its storey checked again)."""
    keep = set(storey_ids)
    walls = [w for w in building.walls if w.storey_id in keep]
    wall_ids = {w.id for w in walls}
    return dataclasses.replace(building, storeys=[s for s in building.storeys if s.id in keep],
                               slabs=[s for s in building.slabs if s.storey_id in keep], walls=walls,
                               openings=[o for o in building.openings if o.wall_id in wall_ids],
                               spaces=[s for s in building.spaces if s.storey_id in keep])


def check_model(building: Building, storey_ids=None) -> CheckReport:
    """Every check of CHECKS on `building` (only on the storeys `storey_ids` when given), with
    default limits."""
    if storey_ids is not None:
        building = storey_part(building, storey_ids)
    floors = _floor_outlines(building)          # two checks use the slabs' outlines: traced once
    findings = [finding for check in CHECKS.values()
                for finding in (check(building, floors=floors) if check in (walls_outside_slab, uncovered_floor)
                                else check(building))]
    return CheckReport(findings, walls_checked=len(_active(building.walls)))

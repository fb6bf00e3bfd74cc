"""The storey decided at once: which of the candidate walls make the building, and rooms closed by them.

The faces, pairs and merges before this step judge each wall on its own, so clutter, a neighbour's
facade or a hedge seen from outside, and a duplicate copy of a wall beside it all come through as
candidates. Here, as in the arrangement methods of the literature (walls as the boundaries between
labelled cells of a plan arrangement), the storey is decided as a whole:

1. `arrangement_cells`: every candidate's axis line, extended across the storey, noded and
   polygonised: the cells of the plan that the candidates can bound. Before that, a candidate the
   stations' rays went through both just above the floor and just below the ceiling goes
   (`ray_crossings`: light passes a door low and a window in the middle, never a wall at both).
2. `label_rooms`: cells labelled room / outside by a minimum cut (`min_cut_labels`, in the spirit
   of the energy-minimising arrangements of Ochmann et al. and Mura et al.): a cell costs its
   area times the share of it that free-space evidence covers when labelled outside (floor or
   ceiling points seen over it, under the storey's ceiling: terrain beside the building has open
   sky above it; cells the storey's own stations' rays crossed at wall height inside the
   building's footprint) and times the rest when labelled room; neighbours labelled differently
   cost little per metre of their common edge lying in a candidate and much elsewhere. A cell
   holding a station of the storey is room, one holding a station outside the building (which
   sees the facade, not a room) or touching the arrangement's box is outside.
3. `select_walls`: a candidate is kept where it separates a room cell from an outside one over most
   of its length, or two room cells when both its faces were seen, both its ends stand on walls
   or no ray passed over it just below the ceiling (a partition, a closet's wall); a candidate with
   the same label on both sides is clutter in a room or something standing outside (a hedge, a
   vehicle, a fence, a neighbour's facade); one seen from one side only and short is furniture.
4. `drop_crossing`: of two kept candidates running through each other or meeting at a sliver of an
   angle, the one fewer points support goes (a rotated desk's face across or beside a wall), unless
   one runs only a little past the other (a T-junction run on too far: it ends there). `merge_duplicates`: of two
   parallel kept candidates lying on one another, the inner and outer face of one wall seen from
   opposite sides become one wall of the measured thickness; otherwise the one with less support
   (a stub of the same partition, a copy) goes; before that `drop_spanning`: a pair of faces
   whose body holds a thinner wall seen on both faces is no wall. `drop_beside_walls`: a one-sided candidate closer
   to a stronger parallel one than any room is wide is a tall cabinet's face. `run_on_to_walls`: a
   wall whose face was found only in part between clutter runs on to the next wall ahead where the
   wall band's points support it (metres per metre, no gap wider than a doorway) and no ray passed
   over the extension just below the ceiling. `bridge_doorways`: two pieces of one wall on one
   line, a doorway apart with its lintel in the wall band, become one wall.
5. `close_rooms`: the room region's boundary is walled: every kept wall runs on along its line as
   far as the boundary does, and a boundary stretch with no kept wall on it gets back the dropped
   candidate on that line, so the rooms close by construction. `close_corners`: two walls that
   both stop short of their corner (its room cells too little covered to be room) run on to it.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.strtree import STRtree

from cloud2ifc.engine.stages.walls.joining import WallDraft, _Axes, band_seen_samples, join_walls, walls_ahead
from cloud2ifc.engine.stages.walls.pairing import WallPiece


@dataclass
class Arrangement:
    """The cells of the candidates' axis lines (shapely polygons) and whether each one is room."""

    cells: list[Polygon]
    room: np.ndarray          # bool per cell
    free_fraction: np.ndarray  # share of each cell covered by free-space evidence

    def region(self) -> Polygon:
        """The union of the room cells (empty when there is none)."""
        rooms = [c for c, r in zip(self.cells, self.room) if r]
        return shapely.union_all(rooms) if rooms else Polygon()


def closed_mask(mask: np.ndarray, close_cells: int = 3) -> np.ndarray:
    """`mask` closed by a (2 close_cells + 1) square: gaps narrower than about twice `close_cells`
    filled, holes wider than that (an unscanned closet) kept."""
    kernel = np.ones((2 * close_cells + 1, 2 * close_cells + 1), np.uint8)
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, kernel, borderValue=0).astype(bool)


def _full_line(draft: WallDraft, bounds: Polygon) -> LineString | None:
    """The draft's axis line across `bounds` (None when it misses it)."""
    minx, miny, maxx, maxy = bounds.bounds
    reach = float(np.hypot(maxx - minx, maxy - miny)) + 1.0
    line = LineString([draft.start - draft.direction * reach, draft.end + draft.direction * reach])
    clipped = line.intersection(bounds)
    return clipped if not clipped.is_empty and clipped.length > 0 else None


def arrangement_cells(drafts: list[WallDraft], bounds: Polygon) -> list[Polygon]:
    """The cells of the arrangement of the drafts' axis lines inside `bounds` (its outline closes them)."""
    lines = [line for line in (_full_line(d, bounds) for d in drafts) if line is not None]
    noded = shapely.unary_union(lines + [bounds.exterior])
    return [c for c in shapely.get_parts(shapely.polygonize(shapely.get_parts(noded))) if c.area > 1e-6]


def cell_free_fractions(cells: list[Polygon], free: np.ndarray, grid, sample_m: float = 0.05) -> np.ndarray:
    """The share of each cell's area over which `free` (bool on `grid`) is set, from a lattice of
    `sample_m` spacing (at least one sample per cell: its representative point)."""
    out = np.zeros(len(cells))
    for i, cell in enumerate(cells):
        minx, miny, maxx, maxy = cell.bounds
        xs = np.arange(minx + sample_m / 2, maxx, sample_m)
        ys = np.arange(miny + sample_m / 2, maxy, sample_m)
        x, y = (a.ravel() for a in np.meshgrid(xs, ys))
        inside = shapely.contains_xy(cell, x, y)
        x, y = x[inside], y[inside]
        if not len(x):
            x, y = np.array(cell.representative_point().coords[0])[:, None]
        flat, ok = grid.cell_index(x, y)
        hit = np.zeros(len(x), bool)
        hit[ok] = free.ravel()[flat[ok]]
        out[i] = hit.mean()
    return out


@dataclass
class Evidence:
    """What a storey's scan says beyond its floor and ceiling (engine/stages/walls/evidence.py): the
    plan positions (k, 2) of the stations standing in its rooms and of those outside the building,
    and the counts (on the plan grid) of ray samples that crossed each cell just above the floor
    and just below the ceiling."""

    inside_stations: np.ndarray
    outside_stations: np.ndarray
    low_rays: np.ndarray | None = None
    top_rays: np.ndarray | None = None
    band_density: np.ndarray | None = None   # wall-band points per plan cell (the plan stage's raster)
    band_grid: object = None                 # the Grid of band_density


NO_EVIDENCE = Evidence(np.zeros((0, 2)), np.zeros((0, 2)))


def label_rooms(drafts: list[WallDraft], free: np.ndarray, grid, evidence: Evidence = NO_EVIDENCE,
                margin_m: float = 1.0, min_free_fraction: float = 0.5, open_cost_per_m: float = 1.0,
                wall_cost_per_m: float = 0.02) -> Arrangement:
    """The arrangement of `drafts` over the box of the free-space mask `free` (bool on `grid`), the
    drafts and the stations, grown by `margin_m`, its cells labelled room / outside by a minimum cut
    (`min_cut_labels`): a cell's data cost is its area times the share of it that is free (labelled
    outside) or not free (labelled room, weighted so that both cost the same at `min_free_fraction`);
    two neighbours labelled differently cost `wall_cost_per_m` per metre of their common edge lying in a
    candidate's body and `open_cost_per_m` per metre elsewhere (a room does not end in open space:
    the far end of a room, thinly scanned, joins the room it opens onto). A cell holding a station
    in the storey is room, one holding a station outside or touching the box is outside."""
    rows, cols = np.nonzero(free)
    xs, ys = grid.centres(rows, cols)
    ends = np.array([p for d in drafts for p in (d.start, d.end)]).reshape(-1, 2)
    seeds = np.concatenate([evidence.inside_stations, evidence.outside_stations]).reshape(-1, 2)
    allx = np.concatenate([xs, ends[:, 0], seeds[:, 0]])
    ally = np.concatenate([ys, ends[:, 1], seeds[:, 1]])
    if not len(xs) and not len(evidence.inside_stations):
        return Arrangement([], np.zeros(0, bool), np.zeros(0))
    bounds = box(allx.min() - margin_m, ally.min() - margin_m, allx.max() + margin_m, ally.max() + margin_m)
    cells = arrangement_cells(drafts, bounds)
    fractions = cell_free_fractions(cells, free, grid)
    areas = np.array([c.area for c in cells])
    weight = min_free_fraction / max(1.0 - min_free_fraction, 1e-6)
    cost_outside, cost_room = areas * fractions, areas * (1.0 - fractions) * weight
    pairs, open_m, wall_m = _cell_edges(cells, drafts)
    pair_cost = open_cost_per_m * open_m + wall_cost_per_m * wall_m
    tree = STRtree(cells)
    room_seed = np.zeros(len(cells), bool)
    out_seed = shapely.intersects(np.array(cells, dtype=object), bounds.exterior)
    for points, seed in ((evidence.inside_stations, room_seed), (evidence.outside_stations, out_seed)):
        if len(points):
            _, hit = tree.query(shapely.points(points), predicate="within")
            seed[hit] = True
    room_seed &= ~out_seed   # a station in a cell open to the box's edge stands in no closed room
    room = min_cut_labels(cost_outside, cost_room, pairs, pair_cost, room_seed, out_seed)
    return Arrangement(cells, room, fractions)


def _cell_edges(cells: list[Polygon], drafts: list[WallDraft], min_edge_m: float = 0.02
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs (m, 2) of cells sharing an edge of at least `min_edge_m`, and each edge's length
    (m) outside and inside the candidates' bodies."""
    if not cells:
        return np.zeros((0, 2), int), np.zeros(0), np.zeros(0)
    polygons = np.array(cells, dtype=object)
    i, j = STRtree(cells).query(polygons, predicate="touches")
    keep = i < j
    i, j = i[keep], j[keep]
    edges = shapely.intersection(shapely.boundary(polygons[i]), shapely.boundary(polygons[j]))
    length = shapely.length(edges)
    bodies = [LineString([d.start, d.end]).buffer(0.5 * d.thickness + 0.05, cap_style="flat")
              for d in drafts if d.length > 0]
    in_wall = shapely.length(shapely.intersection(edges, shapely.union_all(bodies))) if bodies else np.zeros(len(i))
    keep = length >= min_edge_m
    return np.column_stack([i, j])[keep], (length - in_wall)[keep], in_wall[keep]


def min_cut_labels(cost_outside: np.ndarray, cost_room: np.ndarray, pairs: np.ndarray, pair_cost: np.ndarray,
                   room_seed: np.ndarray, outside_seed: np.ndarray, scale: float = 1000.0) -> np.ndarray:
    """(n,) bool room labels minimising the sum of each cell's cost for its label plus `pair_cost` for
    every pair labelled differently, seeds fixed: the minimum s-t cut of the graph with the source
    (room) linked to every cell by its cost_outside and every cell to the sink by its cost_room
    (scipy's maximum flow on integer capacities, costs times `scale`; the room side is what the
    source still reaches in the residual graph)."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow
    n = len(cost_outside)
    if n == 0:
        return np.zeros(0, bool)
    source, sink = n, n + 1
    hard = int(4 * scale * (cost_outside.sum() + cost_room.sum() + pair_cost.sum()) + 1)
    hard = min(hard, 2 ** 30)
    to_source = np.where(room_seed, hard, np.rint(cost_outside * scale)).astype(np.int64)
    to_sink = np.where(outside_seed, hard, np.rint(cost_room * scale)).astype(np.int64)
    cells = np.arange(n)
    pc = np.rint(pair_cost * scale).astype(np.int64)
    rows = np.concatenate([np.full(n, source), cells, pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([cells, np.full(n, sink), pairs[:, 1], pairs[:, 0]])
    caps = np.minimum(np.concatenate([to_source, to_sink, pc, pc]), 2 ** 30).astype(np.int32)
    capacity = csr_array((caps, (rows, cols)), shape=(n + 2, n + 2))
    capacity.sum_duplicates()
    flow = maximum_flow(capacity, source, sink).flow
    residual = (capacity - flow).tocsr()
    residual.data[residual.data < 0] = 0
    residual.eliminate_zeros()
    reached = breadth_first_order(residual, source, directed=True, return_predecessors=False)
    room = np.zeros(n + 2, bool)
    room[reached] = True
    return room[:n]


def ray_crossings(drafts: list[WallDraft], evidence: Evidence, grid, min_rays: int = 3,
                  step_m: float = 0.1, beyond_m: float = 0.1) -> np.ndarray:
    """(n, 2): for every draft, the share of its axis (sampled every `step_m`) that rays crossed just
    above the floor and just below the ceiling (the evidence's counts on `grid`, at least `min_rays`
    samples in the cell on its axis and in the cells `beyond_m` outside both its faces: a ray that
    grazes one face is not through it); zeros without ray counts."""
    out = np.zeros((len(drafts), 2))
    if evidence.low_rays is None or evidence.top_rays is None:
        return out
    for k, d in enumerate(drafts):
        count = max(int(d.length / step_m), 1)
        t = (np.arange(count) + 0.5) / count
        along = d.start[None, :] + t[:, None] * (d.end - d.start)[None, :]
        n = np.array([-d.direction[1], d.direction[0]]) * (0.5 * d.thickness + beyond_m)
        probes = np.concatenate([along - n, along, along + n])
        flat, ok = grid.cell_index(probes[:, 0], probes[:, 1])
        for j, rays in enumerate((evidence.low_rays, evidence.top_rays)):
            hit = np.zeros(len(probes), bool)
            hit[ok] = rays.ravel()[flat[ok]] >= min_rays
            out[k, j] = hit.reshape(3, count).all(axis=0).mean()
    return out


def side_labels(drafts: list[WallDraft], arrangement: Arrangement, probe_m: float = 0.15,
                step_m: float = 0.2) -> list[np.ndarray]:
    """For every draft, (samples, 2) labels of the cells just beyond its two faces (`probe_m` past
    half its thickness), at samples every `step_m` along its middle: 1 room, 0 outside, -1 no cell."""
    tree = STRtree(arrangement.cells) if arrangement.cells else None
    out = []
    for d in drafts:
        n = np.array([-d.direction[1], d.direction[0]])
        count = max(int(d.length / step_m), 1)
        t = (np.arange(count) + 0.5) / count
        along = d.start[None, :] + t[:, None] * (d.end - d.start)[None, :]
        reach = d.thickness / 2 + probe_m
        probes = np.concatenate([along + n * reach, along - n * reach])
        labels = np.full(len(probes), -1)
        if tree is not None:
            which, cell = tree.query(shapely.points(probes), predicate="within")
            labels[which] = arrangement.room[cell].astype(int)
        out.append(labels.reshape(2, count).T)
    return out


def select_walls(drafts: list[WallDraft], arrangement: Arrangement, crossings: np.ndarray | None = None,
                 min_bounding: float = 0.5, max_over_top: float = 0.2,
                 min_one_sided_m: float = 1.5) -> tuple[list[WallDraft], list[dict]]:
    """The drafts that bound a room: room on one side and outside on the other over at least
    `min_bounding` of their length, or room on both sides there with both faces seen, or with one
    face seen when both its ends stand on walls (a partition beside an unscanned closet; furniture
    stands free or against one wall) or no ray passed over it below the ceiling (`crossings`, from
    `ray_crossings`: at most `max_over_top` of it; light passes over a cabinet, not over a wall).
    A draft seen from one side only and shorter than `min_one_sided_m` goes whatever its labels say:
    the face of a cabinet, a shelf or a door leaf; where a room needs it to close, `close_rooms`
    brings it back.
    Returns (kept drafts, one decision per draft: its labels' shares, its ray crossings and the reason)."""
    if crossings is None:
        crossings = np.zeros((len(drafts), 2))
    kept, decisions = [], []
    for d, labels, (low, top) in zip(drafts, side_labels(drafts, arrangement), crossings):
        room_out = float(np.mean((labels.max(axis=1) == 1) & (labels.min(axis=1) <= 0)))
        room_room = float(np.mean(labels.min(axis=1) == 1))
        two_sided = _measured(d)
        has_rays = bool(crossings.any())
        if not two_sided and d.length < min_one_sided_m:
            reason = f"dropped: one face seen and shorter than {min_one_sided_m:g} m (furniture)"
        elif room_out >= min_bounding:
            reason = "bounds a room"
        elif two_sided and room_out + room_room >= min_bounding:
            reason = "partition between rooms, both faces seen"
        elif room_out + room_room >= min_bounding and _ends_on_walls(d, drafts):
            reason = "partition between rooms, one face seen, both ends on walls (a closet's, a small room's)"
        elif room_out + room_room >= min_bounding and has_rays and top <= max_over_top:
            reason = "partition between rooms, one face seen, no ray passed over it (it reaches the ceiling)"
        elif room_room > room_out:
            reason = "dropped: inside a room, one face seen (clutter)"
        else:
            reason = "dropped: no room beside it (outside the building)"
        if not reason.startswith("dropped"):
            kept.append(d)
        decisions.append({"start": d.start.tolist(), "end": d.end.tolist(), "room_outside": room_out,
                          "room_room": room_room, "rays_low": float(low), "rays_top": float(top),
                          "reason": reason})
    return kept, decisions


def _strength(d: WallDraft) -> tuple:
    """How sure a draft is, for choosing between two that cannot both stand: both faces seen first,
    then the points that support it."""
    return (_measured(d), d.piece.support)


def drop_crossing(drafts: list[WallDraft], clear_m: float = 0.3, parallel_deg: float = 5.0,
                  acute_deg: float = 15.0, short_acute_deg: float = 20.0, short_m: float = 2.5,
                  max_overrun: float = 0.25) -> list[WallDraft]:
    """Of two drafts that cannot both be walls, the one fewer points support goes (a short panel seen
    from both sides leaning on a long wall seen from one is no surer than that wall): axes that cross each
    other's middle (farther than `clear_m` plus half the other's thickness from every end: not a
    corner or a T-junction), or that meet or nearly meet (within `clear_m` beyond their bodies) at
    less than `acute_deg` (`short_acute_deg` when the weaker is shorter than `short_m`) but more
    than `parallel_deg`. Walls do not run through walls nor meet at a sliver of an angle, while a
    rotated desk's or shelf's face, short, lies across or beside one. Where one of two crossing
    drafts runs past the other's axis by at most `max_overrun` of its own length, it is a T-junction
    run on too far (a merge across the junction, a room closed past it): that one ends at the
    crossing and both stay. Changes the drafts' ends in place."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    out = []
    for d in sorted(drafts, key=lambda d: d.piece.support, reverse=True):
        cos_acute = np.cos(np.radians(short_acute_deg if d.length < short_m else acute_deg))
        conflicts = [(k, _conflict(d, k, clear_m, cos_parallel, cos_acute)) for k in out]
        conflicts = [(k, hit) for k, hit in conflicts if hit is not None]
        overrun = [hit is not True and min(_overrun(k, hit) / k.length, _overrun(d, hit) / d.length) <= max_overrun
                   for k, hit in conflicts]
        if all(overrun):
            for k, hit in conflicts:   # the one running on less, as a share of its length, ends there
                _end_at(k if _overrun(k, hit) / k.length <= _overrun(d, hit) / d.length else d, hit)
            out.append(d)
    return out


def _conflict(d: WallDraft, k: WallDraft, clear_m: float, cos_parallel: float, cos_acute: float):
    """None when d and k can both stand; True when they meet at a sliver of an angle; the crossing
    point (2,) when their axes run through each other's middle."""
    cos = abs(float(d.direction @ k.direction))
    if cos >= cos_parallel:
        return None
    axis_d, axis_k = LineString([d.start, d.end]), LineString([k.start, k.end])
    if cos > cos_acute:
        return True if axis_d.distance(axis_k) <= clear_m + 0.5 * (d.thickness + k.thickness) else None
    hit = axis_d.intersection(axis_k)
    if hit.is_empty or hit.geom_type != "Point":
        return None
    p = np.array(hit.coords[0])
    td, tk = float((p - d.start) @ d.direction), float((p - k.start) @ k.direction)
    md, mk = clear_m + 0.5 * k.thickness, clear_m + 0.5 * d.thickness
    return p if md < td < d.length - md and mk < tk < k.length - mk else None


def _overrun(k: WallDraft, point: np.ndarray) -> float:
    """How far k runs past `point` on its axis, on the shorter side (m)."""
    t = float((point - k.start) @ k.direction)
    return min(t, k.length - t)


def _end_at(k: WallDraft, point: np.ndarray) -> None:
    """Cut k, in place, at `point` on its axis, keeping its longer side."""
    if float((point - k.start) @ k.direction) < 0.5 * k.length:
        k.start = point.copy()
    else:
        k.end = point.copy()


def _ends_on_walls(d: WallDraft, drafts: list[WallDraft], tolerance_m: float = 0.05) -> bool:
    """True when both of d's ends lie on another draft's axis (joined there): a partition spanning
    between walls, unlike a piece of furniture standing free or against one wall."""
    others = [LineString([o.start, o.end]) for o in drafts if o is not d and o.length > 0]
    return all(any(line.distance(shapely.Point(end)) <= tolerance_m for line in others) for end in (d.start, d.end))


def _seen_face(d: WallDraft) -> tuple[np.ndarray, int] | None:
    """(a point on the draft's one seen face, the side it was seen from along the draft's normal:
    +1 left, -1 right), or None for a two-sided draft."""
    p = d.piece
    if p.seen_lo == p.seen_hi:
        return None
    n_frame = d.frame.xy(0.0, 1.0)
    n = np.array([-d.direction[1], d.direction[0]])
    sign_v = 1 if float(n_frame @ n) > 0 else -1     # +v along the draft's normal?
    v, open_v = (p.v_lo, -1) if p.seen_lo else (p.v_hi, 1)
    mid = 0.5 * (d.start + d.end)
    return mid + n * sign_v * (v - p.axis_v), open_v * sign_v


def _on_one_another(a: WallDraft, b: WallDraft, gap_m: float, max_thickness_m: float) -> bool:
    """True when parallel drafts a and b stand for one wall across: their bodies closer than `gap_m`,
    or, both one-sided, their seen faces closer than `max_thickness_m` (the two faces of one wall, or
    a cabinet's, a panel's or a recess's face beside the wall's: an assumed thickness says nothing
    about where the body ends)."""
    n = np.array([-a.direction[1], a.direction[0]])
    fa, fb = _seen_face(a), _seen_face(b)
    if fa is not None and fb is not None:
        return abs(float((fb[0] - fa[0]) @ n)) <= max_thickness_m
    across = abs(float((0.5 * (b.start + b.end) - a.start) @ n))
    if _measured(a) and _measured(b) and across > 0.5 * min(a.thickness, b.thickness):
        return False   # two walls whose faces were all measured: a lining beside a masonry wall
    return across - 0.5 * (a.thickness + b.thickness) <= gap_m


def _measured(d: WallDraft) -> bool:
    return d.piece.seen_lo and d.piece.seen_hi


def _overlap_along(a: WallDraft, b: WallDraft) -> float:
    ta = sorted(float((q - a.start) @ a.direction) for q in (b.start, b.end))
    return min(a.length, ta[1]) - max(0.0, ta[0])


def merge_duplicates(drafts: list[WallDraft], thickness_range_m: tuple[float, float] = (0.06, 0.6),
                     parallel_deg: float = 5.0, touch_m: float = 0.05, gap_m: float = 0.1) -> list[WallDraft]:
    """One wall where two parallel drafts lie on one another (their bodies closer than `gap_m` across,
    overlapping along or their ends within `touch_m`: stubs of one wall, and two pieces of a façade
    that a room's closing ran on until they met): two one-sided drafts seen from
    opposite sides, their seen faces within `thickness_range_m` apart with the bodies between, are
    the two faces of one wall (the longer takes the measured thickness and the union of their
    lengths); otherwise the draft with the lower point support goes. Two drafts on the two sides of a
    wall crossing their line stay two (`_apart_across`)."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    alive = sorted(drafts, key=_strength, reverse=True)
    changed = True
    while changed:
        changed = False
        for i, a in enumerate(alive):
            for b in alive[i + 1:]:
                if abs(float(a.direction @ b.direction)) < cos_parallel:
                    continue
                if not _on_one_another(a, b, gap_m, thickness_range_m[1]):
                    continue
                if _overlap_along(a, b) < -touch_m or _apart_across(a, b, alive, cos_parallel, touch_m):
                    continue
                joined = _two_faces(a, b, thickness_range_m) if a.length >= b.length else _two_faces(b, a, thickness_range_m)
                if joined is not None:
                    alive = [d for d in alive if d is not a and d is not b] + [joined]
                else:   # the stronger one stands for both, over both their lengths
                    _cover(a, b)
                    alive = [d for d in alive if d is not b]
                changed = True
                break
            if changed:
                break
    return alive


def _apart_across(a: WallDraft, b: WallDraft, drafts: list[WallDraft], cos_parallel: float, touch_m: float) -> bool:
    """True when a draft of `drafts` crossing the line of parallel a and b stands between them: a and b
    lie on its two sides (neither runs past its axis by more than half its thickness and `touch_m`)
    and it reaches beyond both faces of a. Two walls meeting at a crossing wall from opposite
    sides are two walls even where their axes nearly line up (a partition's jog at a junction)."""
    for k in drafts:
        if k is a or k is b or abs(float(k.direction @ a.direction)) >= cos_parallel:
            continue
        n_k = np.array([-k.direction[1], k.direction[0]])
        side_a, side_b = ((np.array([d.start, d.end]) - k.start) @ n_k for d in (a, b))
        tolerance = 0.5 * k.thickness + touch_m
        if not ((side_a.min() >= -tolerance and side_b.max() <= tolerance)
                or (side_a.max() <= tolerance and side_b.min() >= -tolerance)):
            continue
        n_a = np.array([-a.direction[1], a.direction[0]])
        reach = (np.array([k.start, k.end]) - a.start) @ n_a
        beyond = 0.5 * a.thickness + touch_m
        if reach.min() < -beyond and reach.max() > beyond:
            return True
    return False


def drop_spanning(drafts: list[WallDraft], min_thinner_m: float = 0.1, tolerance_m: float = 0.02,
                  min_overlap: float = 0.5, parallel_deg: float = 5.0) -> list[WallDraft]:
    """The drafts less a two-sided one whose body holds the body of a thinner two-sided parallel one
    (its faces within `tolerance_m` of the thicker one's or inside them, at least `min_thinner_m`
    thinner) over at least `min_overlap` of its length: a face seen inside a wall's body shows
    that the body is no solid wall; the thicker pair is a wall's far face paired with a cabinet's
    or a shelf's front beyond its near face."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    two_sided = [d for d in drafts if _measured(d)]
    return [d for d in drafts if not (_measured(d) and any(
        _holds(d, k, min_thinner_m, tolerance_m, min_overlap, cos_parallel) for k in two_sided if k is not d))]


def _holds(d: WallDraft, k: WallDraft, min_thinner_m: float, tolerance_m: float, min_overlap: float,
           cos_parallel: float) -> bool:
    """True when parallel k's body lies within d's (see drop_spanning)."""
    if abs(float(d.direction @ k.direction)) < cos_parallel or k.thickness > d.thickness - min_thinner_m:
        return False
    n = np.array([-d.direction[1], d.direction[0]])
    across = float((0.5 * (k.start + k.end) - d.start) @ n)
    inside = abs(across) + 0.5 * k.thickness <= 0.5 * d.thickness + tolerance_m
    return inside and _overlap_along(d, k) >= min_overlap * d.length


def drop_beside_walls(drafts: list[WallDraft], min_gap_m: float = 0.6, min_overlap: float = 0.5,
                      parallel_deg: float = 5.0) -> list[WallDraft]:
    """The drafts less a one-sided one running beside a stronger parallel draft (`_strength`) closer
    than `min_gap_m` between their bodies, over at least `min_overlap` of its length: no room is that
    narrow, so it is the face of a tall cabinet or a shelf in front of the wall (the model checks
    flag such pairs as close parallel walls)."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    out = []
    for d in sorted(drafts, key=_strength, reverse=True):
        if not _measured(d) and any(_runs_beside(d, k, min_gap_m, min_overlap, cos_parallel) for k in out):
            continue
        out.append(d)
    return out


def _runs_beside(d: WallDraft, k: WallDraft, gap_m: float, min_overlap: float, cos_parallel: float) -> bool:
    if abs(float(d.direction @ k.direction)) < cos_parallel or d.length <= 0:
        return False
    n = np.array([-k.direction[1], k.direction[0]])
    across = abs(float((0.5 * (d.start + d.end) - k.start) @ n))
    return across - 0.5 * (d.thickness + k.thickness) < gap_m and _overlap_along(d, k) >= min_overlap * d.length


def _cover(a: WallDraft, b: WallDraft) -> None:
    """Lengthen a along its axis, in place, over b's extent projected onto it."""
    ta = sorted(float((q - a.start) @ a.direction) for q in (b.start, b.end))
    lo, hi = min(0.0, ta[0]), max(a.length, ta[1])
    start = a.start + a.direction * lo
    a.start, a.end = start, start + a.direction * (hi - lo)


def _two_faces(a: WallDraft, b: WallDraft, thickness_range_m: tuple[float, float]) -> WallDraft | None:
    """a's draft made two-sided with b's seen face as its other face, when a and b are one-sided,
    seen from opposite sides, and their faces lie `thickness_range_m` apart with both bodies between."""
    fa, fb = _seen_face(a), _seen_face(b)
    if fa is None or fb is None:
        return None
    n = np.array([-a.direction[1], a.direction[0]])
    (pa, side_a), (pb, side_b) = fa, fb
    if float(np.array([-b.direction[1], b.direction[0]]) @ n) < 0:
        side_b = -side_b
    if side_a == side_b:
        return None
    offset = float((pb - pa) @ n)     # b's face from a's, along a's normal
    thickness = abs(offset)
    if not (thickness_range_m[0] <= thickness <= thickness_range_m[1]) or np.sign(offset) != -side_a:
        return None
    ta = sorted(float((q - a.start) @ a.direction) for q in (b.start, b.end))
    lo, hi = min(0.0, ta[0]), max(a.length, ta[1])
    axis = pa + n * offset / 2
    start = axis + a.direction * (lo - float((axis - a.start) @ a.direction))
    end = start + a.direction * (hi - lo)
    p = a.piece
    piece = WallPiece(p.family, 0.0, thickness, 0.0, hi - lo, True, True, p.support + b.piece.support, p.external,
                      "inner and outer face seen from opposite sides", True)
    return WallDraft(start, end, thickness, _piece_in_frame(piece, a, start), a.frame, a.external)


def _piece_in_frame(piece: WallPiece, a: WallDraft, start: np.ndarray) -> WallPiece:
    """`piece` (u from 0 and v_lo 0 along the draft) placed in a's family frame."""
    u, v = a.frame.uv(np.float64(start[0]), np.float64(start[1]))
    sign = 1 if float(a.direction @ (a.frame.xy(1.0, 0.0) - a.frame.xy(0.0, 0.0))) > 0 else -1
    u0 = float(u) if sign > 0 else float(u) - piece.u1
    v_mid = float(v)
    t = piece.v_hi
    return WallPiece(piece.family, v_mid - t / 2, v_mid + t / 2, u0, u0 + piece.u1, True, True, piece.support,
                     piece.external, piece.side_evidence, True)


def run_on_to_walls(walls: list[WallDraft], evidence: Evidence, grid, max_run_m: float = 6.0,
                    min_support: float = 0.5, max_gap_m: float = 1.2, max_over_top: float = 0.2,
                    band_margin_m: float = 0.05, parallel_deg: float = 10.0) -> list[dict]:
    """Carry each wall's ends, in place, along its axis on to the next non-parallel wall ahead (to its
    near face, at most `max_run_m` away) where the scan says the wall goes on: the wall band holds
    points within half its thickness and `band_margin_m` across the line over at least
    `min_support` metres per metre of the extension (evidence.band_density), no stretch without
    them is longer than `max_gap_m` (a doorway's width: its lintel is in the band, an open passage
    is not), and the stations' rays crossed at most `max_over_top` of it just below the ceiling
    (they pass over furniture and through open space, never through a wall); never over another
    wall's body on the way (`_runs_into_another`: a collinear wall, a jog), and never from an end
    that stands in a wall's body already (a T-junction). A partition whose
    face was seen only in part between clutter thus runs on to the walls at its ends. Ends move one
    wall after the other. Returns one record per end carried (from, to, support, longest gap)."""
    if evidence.band_density is None or len(walls) < 2:
        return []
    axes = _Axes(walls)
    cos_parallel = np.cos(np.radians(parallel_deg))
    step_m = evidence.band_grid.cell_m
    moved_ends = []
    for i, a in enumerate(walls):
        for e in (0, 1):
            point, outward = (a.start, -a.direction) if e == 0 else (a.end, a.direction)
            if _in_another_body(walls, i, point, band_margin_m):
                continue   # it ends at a junction already
            others, gap = walls_ahead(axes, i, point, outward, cos_parallel)
            ahead = (gap > 0.05) & (gap <= max_run_m)
            if not ahead.any():
                continue
            nearest = int(np.argmin(np.where(ahead, gap, np.inf)))
            target = point + outward * float(gap[nearest])
            if _runs_into_another(walls, (i, int(others[nearest])), point, target, a.thickness):
                continue
            seen = band_seen_samples(evidence.band_density, evidence.band_grid, point, target,
                                     0.5 * a.thickness + band_margin_m)
            if not len(seen):
                continue
            support, longest_gap = float(seen.mean()), _longest_false_run(seen) * step_m
            extension = WallDraft(point.copy(), target, a.thickness, a.piece, a.frame)
            over_top = float(ray_crossings([extension], evidence, grid)[0, 1])
            if support < min_support or longest_gap > max_gap_m or over_top > max_over_top:
                continue
            moved_ends.append({"from": point.tolist(), "to": target.tolist(), "support": support,
                               "longest_gap_m": longest_gap, "rays_top": over_top})
            if e == 0:
                a.start = target
            else:
                a.end = target
            axes.update(i, a)
    return moved_ends


def bridge_doorways(walls: list[WallDraft], evidence: Evidence, grid, max_gap_m: float = 1.2,
                    min_support: float = 0.5, max_over_top: float = 0.2, band_margin_m: float = 0.05,
                    parallel_deg: float = 5.0) -> tuple[list[WallDraft], list[dict]]:
    """(the walls with two pieces of one wall split at a doorway made one, a record per bridge):
    two parallel walls on one line (each end of the weaker within half the thinner one's thickness
    of the stronger's axis) whose facing ends lie at most `max_gap_m` apart (a doorway's width),
    where the wall band holds points over at least `min_support` of the gap (the lintel above a
    door lies in the band, an open passage leaves it empty), the stations' rays crossed at most
    `max_over_top` of it just below the ceiling, and no other wall's body lies in the gap (a wall
    between them makes them two). The stronger one (`_strength`) runs over both, the other goes:
    a door is an opening in its wall, not a gap between two."""
    if evidence.band_density is None:
        return walls, []
    cos_parallel = np.cos(np.radians(parallel_deg))
    alive = sorted(walls, key=_strength, reverse=True)
    bridged = []
    changed = True
    while changed:
        changed = False
        for i, a in enumerate(alive):
            for j in range(i + 1, len(alive)):
                b = alive[j]
                gap = _doorway_between(a, b, max_gap_m, cos_parallel)
                if gap is None or _runs_into_another(alive, (i, j), gap[0], gap[1], min(a.thickness, b.thickness)):
                    continue
                seen = band_seen_samples(evidence.band_density, evidence.band_grid, gap[0], gap[1],
                                         0.5 * a.thickness + band_margin_m)
                over_top = float(ray_crossings([WallDraft(gap[0], gap[1], a.thickness, a.piece, a.frame)],
                                               evidence, grid)[0, 1])
                if not len(seen) or float(seen.mean()) < min_support or over_top > max_over_top:
                    continue
                bridged.append({"from": gap[0].tolist(), "to": gap[1].tolist(), "support": float(seen.mean()),
                                "rays_top": over_top})
                _cover(a, b)
                alive.pop(j)
                changed = True
                break
            if changed:
                break
    return alive, bridged


def _doorway_between(a: WallDraft, b: WallDraft, max_gap_m: float, cos_parallel: float
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """(a's end facing b, b's facing end on a's axis) when parallel a and b lie on one line (b's ends
    within half the thinner one's thickness of a's axis) apart along it by more than 5 cm and at
    most `max_gap_m`; None otherwise."""
    if abs(float(a.direction @ b.direction)) < cos_parallel or a.length <= 0 or b.length <= 0:
        return None
    n = np.array([-a.direction[1], a.direction[0]])
    if max(abs(float((q - a.start) @ n)) for q in (b.start, b.end)) > 0.5 * min(a.thickness, b.thickness):
        return None
    t = sorted(float((q - a.start) @ a.direction) for q in (b.start, b.end))
    if 0.05 < t[0] - a.length <= max_gap_m:
        return a.end.copy(), a.start + a.direction * t[0]
    if 0.05 < -t[1] <= max_gap_m:
        return a.start.copy(), a.start + a.direction * t[1]
    return None


def _in_another_body(walls: list[WallDraft], i: int, point: np.ndarray, margin_m: float) -> bool:
    """True when `point` lies within half its thickness and `margin_m` of the axis of a wall of
    `walls` other than the i-th."""
    return any(LineString([w.start, w.end]).distance(shapely.Point(point)) <= 0.5 * w.thickness + margin_m
               for j, w in enumerate(walls) if j != i and w.length > 0)


def _runs_into_another(walls: list[WallDraft], skip: tuple[int, int], p0: np.ndarray, p1: np.ndarray,
                      thickness: float, clear_m: float = 0.05, min_overlap_m2: float = 0.01) -> bool:
    """True when the body of thickness `thickness` from p0 to p1 (less `clear_m` at both ends)
    overlaps the body of a wall of `walls` other than those indexed in `skip` by more than
    `min_overlap_m2`: a collinear wall or one a little off the line (a jog) lies on the way, and
    the run would lay one wall over another."""
    along = (p1 - p0) / max(float(np.hypot(*(p1 - p0))), 1e-12)
    if float(np.hypot(*(p1 - p0))) <= 2 * clear_m:
        return False
    body = LineString([p0 + along * clear_m, p1 - along * clear_m]).buffer(0.5 * thickness, cap_style="flat")
    others = [LineString([w.start, w.end]).buffer(0.5 * w.thickness, cap_style="flat")
              for j, w in enumerate(walls) if j not in skip and w.length > 0]
    return bool(others) and bool((shapely.area(shapely.intersection(body, others)) > min_overlap_m2).any())


def _longest_false_run(flags: np.ndarray) -> int:
    """The length of the longest run of False in the bool array `flags`."""
    edges = np.diff(np.concatenate([[1], flags.astype(np.int8), [1]]))
    starts, ends = np.flatnonzero(edges == -1), np.flatnonzero(edges == 1)
    return int((ends - starts).max()) if len(starts) else 0


def close_rooms(kept: list[WallDraft], dropped: list[WallDraft], region: Polygon, reach_m: float = 0.6,
                min_revived: float = 0.5, tolerance_m: float = 0.02, min_stretch_m: float = 0.1) -> list[WallDraft]:
    """Walls around the room `region`: every stretch of its boundary lying on the axis line of a kept
    draft and reaching that draft's extent becomes part of it, so the draft runs on to the corners
    of the room. A boundary stretch farther than `reach_m` from every kept wall's body brings back a
    dropped draft on its line when it covers at least `min_revived` of that draft's length (the
    draft bounds the room after all), and runs on to the corners as a kept one does. A boundary
    stretch lies on a draft's line when it lies within `tolerance_m` of it (two candidates of one
    wall a few millimetres apart make the cells along it, and the boundary follows either) over at
    least `min_stretch_m`. Returns the walls."""
    if region.is_empty:
        return kept
    boundary = region.boundary
    walls = list(kept)
    uncovered = boundary

    def cover(d):
        return LineString([d.start, d.end]).buffer(0.5 * d.thickness + reach_m, cap_style="flat")

    def run_on(d, line, along):
        """(lo, hi) of d's extent grown over the stretches of `along` on its `line` that reach it,
        and how much of d those stretches cover (m)."""
        lo, hi, own = 0.0, d.length, 0.0
        for a, b in _intervals_along(d, along.intersection(line.buffer(tolerance_m))):
            if b >= lo - tolerance_m and a <= hi + tolerance_m and b - a > min_stretch_m:
                own += max(0.0, min(b, d.length) - max(a, 0.0))
                lo, hi = min(lo, a), max(hi, b)
        return lo, hi, own
    for d in kept + dropped:
        if uncovered.is_empty:
            break
        is_kept = any(d is k for k in kept)
        line = _full_line(d, region.envelope.buffer(1.0))
        if line is None:
            continue
        if not is_kept:
            if run_on(d, line, uncovered)[2] < min_revived * d.length:
                continue
            walls.append(d)
        lo, hi, _ = run_on(d, line, boundary)
        start = d.start + d.direction * lo
        d.start, d.end = start, start + d.direction * (hi - lo)
        uncovered = uncovered.difference(cover(d))
    return walls


def close_corners(walls: list[WallDraft], evidence: Evidence, grid, max_gap_m: float = 1.2,
                  max_over_top: float = 0.2, margin_m: float = 0.05, parallel_deg: float = 10.0) -> list[dict]:
    """Two walls at an angle that both stop short of the corner their axes make (furniture or a
    thinly scanned far end hid it, and the room cells there came out too little covered to be
    room) run on to it, in place: each free end (in no other wall's body, within `margin_m`) lies
    at most `max_gap_m` before the crossing, the run-ons lie over no other wall's body, and the
    stations' rays crossed at most `max_over_top` of each run-on just below the ceiling (an open
    passage at a corner is seen through). The nearest corners close first, each end once. Returns
    one record per corner closed (the two ends moved and the corner)."""
    ends = [(i, e) for i, w in enumerate(walls) if w.length > 0 for e in (0, 1)
            if not _in_another_body(walls, i, w.start if e == 0 else w.end, margin_m)]
    if len(ends) < 2:
        return []
    owner = np.array([i for i, _ in ends])
    point = np.array([walls[i].start if e == 0 else walls[i].end for i, e in ends], float)
    out = np.array([-walls[i].direction if e == 0 else walls[i].direction for i, e in ends], float)
    # every pair's crossing of the two axis lines: point_a + t_a out_a = point_b + t_b out_b
    gap = point[None, :, :] - point[:, None, :]
    det = out[:, None, 0] * out[None, :, 1] - out[:, None, 1] * out[None, :, 0]
    apart = np.abs(det) > np.sin(np.radians(parallel_deg))
    det = np.where(apart, det, 1.0)
    t_a = (gap[..., 0] * out[None, :, 1] - gap[..., 1] * out[None, :, 0]) / det
    t_b = (gap[..., 0] * out[:, None, 1] - gap[..., 1] * out[:, None, 0]) / det
    ok = apart & (owner[:, None] != owner[None, :]) & (t_a > 0) & (t_a <= max_gap_m) & (t_b > 0) & (t_b <= max_gap_m)
    a, b = np.nonzero(np.triu(ok))
    options = [(float(t_a[x, y] + t_b[x, y]), *ends[x], *ends[y], point[x] + t_a[x, y] * out[x])
               for x, y in zip(a, b)]
    closed, used = [], set()
    for _, i, ei, j, ej, corner in sorted(options, key=lambda o: o[0]):
        if (i, ei) in used or (j, ej) in used:
            continue
        runs = [WallDraft((walls[k].start if e == 0 else walls[k].end).copy(), corner.copy(), walls[k].thickness,
                          walls[k].piece, walls[k].frame) for k, e in ((i, ei), (j, ej))]
        if any(_runs_into_another(walls, (i, j), r.start, r.end, r.thickness) for r in runs) \
                or (ray_crossings(runs, evidence, grid)[:, 1] > max_over_top).any():
            continue
        closed.append({"ends": [runs[0].start.tolist(), runs[1].start.tolist()], "corner": corner.tolist()})
        for k, e in ((i, ei), (j, ej)):
            if e == 0:
                walls[k].start = corner.copy()
            else:
                walls[k].end = corner.copy()
            used.add((k, e))
    return closed


def _intervals_along(d: WallDraft, geometry) -> list[tuple[float, float]]:
    """The positions along d's axis (m from its start) that the parts of `geometry` span, merged."""
    spans = []
    for part in shapely.get_parts(geometry):
        if part.is_empty:
            continue
        coords = np.array(part.exterior.coords if part.geom_type == "Polygon" else part.coords)
        t = (coords - d.start) @ d.direction
        spans.append((float(t.min()), float(t.max())))
    spans.sort()
    merged = []
    for a, b in spans:
        if merged and a <= merged[-1][1] + 1e-3:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def decide_walls(drafts: list[WallDraft], free: np.ndarray, grid, min_free_fraction: float = 0.5,
                 thickness_range_m: tuple[float, float] = (0.06, 0.6), join_tolerance_m: float = 0.5,
                 evidence: Evidence = NO_EVIDENCE, max_crossed: float = 0.9) -> tuple[list[WallDraft], dict]:
    """The storey's walls from its candidate `drafts` (joined), its free-space mask `free` (bool on
    `grid`) and the stations' `evidence`: drafts the rays crossed both low and high over more than
    `max_crossed` of their length go (no door or window lets light through a wall so), then the steps 1-5 above,
    corners joined again at the end. Returns (walls, diagnostics: cells, room cells, room area, the
    drafts the rays crossed, one decision per candidate, the evidence used)."""
    crossings = ray_crossings(drafts, evidence, grid)
    crossed = (crossings > max_crossed).all(axis=1)
    solid = [d for d, c in zip(drafts, crossed) if not c]
    arrangement = label_rooms(solid, free, grid, evidence, min_free_fraction=min_free_fraction)
    kept, decisions = select_walls(solid, arrangement, crossings[~crossed])
    dropped = [d for d in solid if not any(d is k for k in kept)]   # may come back to close a room
    walls = drop_beside_walls(merge_duplicates(drop_spanning(drop_crossing(kept)), thickness_range_m))
    carried = run_on_to_walls(walls, evidence, grid)
    walls, bridged = bridge_doorways(walls, evidence, grid)
    region = arrangement.region()
    walls = close_rooms(walls, dropped, region)
    corners = close_corners(walls, evidence, grid)
    walls = merge_duplicates(walls, thickness_range_m)   # walls run on onto each other
    join_walls(walls, join_tolerance_m)
    return walls, {"cells": len(arrangement.cells), "room_cells": int(arrangement.room.sum()),
                   "room_area_m2": float(region.area), "candidates": decisions,
                   "run_on_to_walls": carried, "bridged_doorways": bridged, "corners_closed": corners,
                   "crossed_by_rays": [{"start": d.start.tolist(), "end": d.end.tolist()}
                                       for d, c in zip(drafts, crossed) if c],
                   "evidence": f"floor, ceiling and ray free space; {len(evidence.inside_stations)} station(s) "
                               f"in the storey, {len(evidence.outside_stations)} outside"}

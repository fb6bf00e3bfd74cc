"""The walls stage: for every storey, the steps of the package in order (directions -> accumulate ->
faces -> pairing -> merging -> joining).
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from cloud2ifc.engine.confidence import calibrate_wall_confidence
from cloud2ifc.engine.core.memory import MemoryBudget
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.rasters import PlanRaster, clipped_cell_index
from cloud2ifc.engine.core.spacing import count_scale
from cloud2ifc.engine.model import PointCloud, Storey
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import ScanFrame, SlabSurfaces, StageResult
from cloud2ifc.engine.stages.walls.accumulate import FaceAccumulator, occupied_points
from cloud2ifc.engine.stages.walls.directions import (
    direction_families,
    family_labels,
    orientations,
    refine_angle,
)
from cloud2ifc.engine.stages.walls.faces import (
    drop_furniture_faces,
    drop_smeared_faces,
    merge_doubled_faces,
    extract_faces,
    face_lines,
    top_slice_usable,
)
from cloud2ifc.engine.stages.walls.joining import (
    footprint_polygon,
    is_exterior,
    join_walls,
    make_walls,
    reach_across_doorways,
    to_drafts,
)
from cloud2ifc.engine.stages.walls.merging import (
    drop_doubtful,
    drop_enclosed,
    drop_returns,
    drop_reveals,
    extend_along_outline,
    gap_shows_wall,
    merge_collinear,
)
from cloud2ifc.engine.stages.preprocess import NOISY_SCAN_M
from cloud2ifc.engine.stages.walls.pairing import one_sided_pieces, pair_faces
from cloud2ifc.engine.stages.walls.evidence import ray_free_space, scan_stations, station_storeys
from cloud2ifc.engine.stages.walls.freespace import free_space_walls, onto_walls_above_or_below, station_reach
from cloud2ifc.engine.stages.walls.selection import Evidence, closed_mask, decide_walls
from shapely.geometry import Polygon


#: Bins along a face (m) at the plan stage's own cell; a sparse scan's coarser cell widens them alike.
FACE_U_BIN_M = 0.1
#: Bins across a face (m): FaceAccumulator's.
FACE_V_BIN_M = 0.01
#: How far beyond a family's faces its arrays reach (m), on top of half the merge gap: a merge or a
#: look behind a face must find its points there.
REGION_REACH_BEYOND_MERGE_M = 1.0
#: Douglas-Peucker tolerance of the storey's floor and ceiling outlines (m).
OUTLINE_SIMPLIFY_M = 0.05
#: Points per bin along a face line that make it a candidate, at the reference spacing (`core.spacing`).
LINE_POINTS_PER_BIN = 2.0
#: Points per band slice that make a face's column dense (extract_faces), at the reference spacing.
FACE_POINTS_PER_SLICE = 2.0
#: Station rays through a plan cell that show it free (a room), at the reference spacing.
FREE_SPACE_MIN_RAYS = 2.0
#: Points sampled to tell how far and in which directions each station saw (freespace.station_reach).
REACH_SAMPLE_POINTS = 400_000
#: A piece of a family other than the main directions runs on along the building's edge only where
#: the edge runs within this angle (deg) of it.
STRAY_EDGE_ANGLE_DEG = 10.0
#: How far below the ceiling (m) the slice showing walls reaching it ends, on a scan of a few mm of noise.
TOP_CLEAR_M = 0.04
#: How far beyond a one-sided face's unseen side (m) the storey's edge shows it exterior.
EXTERIOR_PROBE_M = 0.45
#: How far beyond the thickest wall (m) a face's sides are probed for the building's edge.
EDGE_PROBE_BEYOND_M = 0.15


def run(points: PointCloud, frame: ScanFrame, surfaces: SlabSurfaces, storeys: list[Storey],
        plan_rasters: dict[str, PlanRaster], params: Params, ctx: StageContext) -> StageResult:
    """Every storey's walls: direction families, faces, pairs, one-sided walls, merges and joins
    (parameters `walls`; `plan.cell_m` to follow a sparse scan's coarser plan cell).

    Returns products {"walls": [Wall]}; diagnostics {storey id: families_deg, direction_histogram,
    family_labels image, faces, pairings, one_sided (with side evidence), top_slice_used,
    histogram_cells, footprint polygon}, stations, count_scale (the point counts' factor,
    `core.spacing.count_scale` of the spacing preprocess measured)."""
    from cloud2ifc.engine.stages.slabs import (NOISE_TAIL_SIGMAS, STOREY_WALL_REACH_M, footprint_mask, mask_outline,
                                               storey_cover, storey_regions)
    p = params.walls
    plan = plan_rasters
    warnings: list[str] = []
    if not plan:  # no storeys (the slabs stage said why): no walls
        return StageResult({"walls": []}, {}, warnings)
    # a sparse scan puts fewer points on every face: the point counts below follow its spacing
    scale = count_scale(frame.point_spacing_m)
    noise_m = frame.surface_noise_m   # the scan's noise: tolerances that clear a surface's own points follow it
    noisy = noise_m >= NOISY_SCAN_M     # a handheld's cm, not a tripod's mm: each face's own spread is measurable
    dominant = frame.dominant_direction_deg
    labels, families, extents, occupied, diag = [], [], [], [], {}
    for storey in storeys:
        raster = plan[storey.id]
        line_deg, coherence = orientations(raster.mask)
        fams, fam_hist = direction_families(line_deg, coherence, raster.mask, raster.grid.cell_m, dominant,
                                            min_support_m=2 * p.min_length_m,
                                            tolerance_deg=p.angle_tolerance_deg)
        lab = family_labels(line_deg, coherence, raster.mask, fams)
        rows, cols = np.nonzero(lab >= 0)
        x, y = raster.grid.centres(rows, cols)
        weight = raster.density[rows, cols].astype(np.float64)
        which = lab[rows, cols]
        fams = [refine_angle(x[which == k], y[which == k], weight[which == k], f) for k, f in enumerate(fams)]
        rows, cols = np.nonzero(raster.density > 0)
        if len(rows):
            bx = np.array([cols.min(), cols.max() + 1, cols.max() + 1, cols.min()]) * raster.grid.cell_m + raster.grid.x0
            by = np.array([rows.min(), rows.min(), rows.max() + 1, rows.max() + 1]) * raster.grid.cell_m + raster.grid.y0
        else:
            bx = by = np.zeros(0)
        labels.append(lab)
        families.append(fams)
        extents.append((bx, by))
        occupied.append(occupied_points(raster.density > 0, raster.grid))
        diag[storey.id] = {"families_deg": fams, "direction_histogram": fam_hist,
                           "family_labels": lab, "faces": [], "pairings": [], "one_sided": []}
    diag["count_scale"] = scale
    grid = next(iter(plan.values())).grid if plan else None
    # each family's arrays cover its walls and what a merge or a look behind a face may reach; a
    # sparse scan's coarser plan cell (see the plan stage) coarsens the bins along the faces alike
    sparse_factor = max(1, int(round(grid.cell_m / params.plan.cell_m)))
    # the slice that shows a line reaching the ceiling lies below the ceiling's own points, which
    # reach NOISE_TAIL_SIGMAS of the scan's noise down (a handheld's few cm): else every line reaches it
    lowered = max(0.0, NOISE_TAIL_SIGMAS * noise_m - TOP_CLEAR_M)
    acc = FaceAccumulator(grid, surfaces.histogram, storeys, labels, families, extents,
                          u_bin_m=FACE_U_BIN_M * sparse_factor, top_below_ceiling_m=p.top_below_ceiling_m + lowered,
                          top_clear_m=TOP_CLEAR_M + lowered,
                          region_reach_m=0.5 * p.merge_gap_m + REGION_REACH_BEYOND_MERGE_M, occupied=occupied,
                          budget=MemoryBudget.of(params.io.memory_budget_gb), source=points.source)
    for chunk in points.chunks(params.io.chunk_points):
        acc.add(chunk)
        ctx.report(0.5)
    sgrid = surfaces.grid
    rays = _station_rays(points, storeys, surfaces, warnings, diag, FREE_SPACE_MIN_RAYS * scale) \
        if p.select_by_rooms else None
    on_plan = storey_regions(surfaces, STOREY_WALL_REACH_M)   # per storey, where its walls may stand
    decided = []   # per storey: (storey, its drafts, its room polygon, its drafts placed on the free space)
    for s_index, (storey, level) in enumerate(zip(storeys, surfaces.levels)):
        room = storey_cover(level)   # the floor under its ceiling: not the terrain or a terrace beside it
        inside = footprint_mask(room)
        outline = mask_outline(inside, sgrid, OUTLINE_SIMPLIFY_M)
        room_polygon = Polygon(outline) if len(outline) >= 3 else None
        # the building's edge: where the slab above ends (a porch or terrace at floor level has
        # none); the floor's edge where there is no slab above (an attic under a pitched roof)
        edge = (mask_outline(footprint_mask(level.ceiling.mask), sgrid, OUTLINE_SIMPLIFY_M)
                if level.ceiling is not None else outline)
        edge_polygon = Polygon(edge) if len(edge) >= 3 else None
        rows, cols = np.nonzero(inside)
        walked = _walked(rays)
        centre = np.array(sgrid.centres(rows, cols)).mean(axis=1) if len(rows) else np.zeros(2)
        per_family = []
        candidates = []   # per family, per region: (lines, faces)
        for k, regions in enumerate(acc.regions[s_index]):
            candidates.append([])
            for region in regions:
                arr, frame = region.arrays, region.frame
                lines = face_lines(arr.labelled, LINE_POINTS_PER_BIN * scale * p.min_face_length_m / frame.u_bin_m)
                candidates[k].append((lines, extract_faces(arr, frame, k, lines, p.min_face_length_m,
                                                           p.min_height_fraction, min_top_fraction=0.0,
                                                           points_per_slice=FACE_POINTS_PER_SLICE * scale,
                                                           reach_m=NOISE_TAIL_SIGMAS * noise_m,
                                                           spread_sigmas=NOISE_TAIL_SIGMAS if noisy else 0.0)))
        if noisy:
            candidates = drop_smeared_faces(candidates, FACE_V_BIN_M, noise_m, NOISE_TAIL_SIGMAS)
        # walls reach the ceiling, furniture does not; a scan whose faces are hardly ever seen just
        # below the ceiling (a sagging or unseen ceiling) cannot tell them apart that way
        use_top = top_slice_usable([f for per_region in candidates for _, faces in per_region for f in faces],
                                   p.min_top_fraction)
        if not use_top:
            warnings.append(
                f"storey {storey.id}: wall faces are rarely seen just below the ceiling: walls were not "
                f"required to reach it (furniture may be taken for walls)")
        diag[storey.id]["top_slice_used"] = use_top
        diag[storey.id]["histogram_cells"] = int(sum(g.nv * g.nu for regions in acc.regions[s_index] for g in regions))
        region_of = {}   # id(piece) -> its region index: pieces of different regions never merge
        for k, regions in enumerate(acc.regions[s_index]):
            per_family.append([])
            for r, (region, (lines, faces)) in enumerate(zip(regions, candidates[k])):
                arr, frame = region.arrays, region.frame
                if use_top:
                    faces = [f for f in faces if f.top_fraction >= p.min_top_fraction]
                faces = drop_furniture_faces(faces, arr, frame, lines)
                if walked and level.ceiling is not None:
                    faces = [_room_side_by_ceiling(f, frame, level.ceiling.mask, sgrid) for f in faces]
                # one surface doubled by the trajectory's drift is one face: the copies' noise tails meet
                faces = merge_doubled_faces(faces, frame, 2 * NOISE_TAIL_SIGMAS * noise_m)
                pieces, leftovers = pair_faces(faces, p.min_thickness_m, p.max_thickness_m, p.min_face_length_m,
                                               arr.counts, frame, arr.room, p.max_solid_thickness_m)

                def thickness_of(face, u0, u1, body_sign, frame=frame):
                    # beyond the body: outside just past an ordinary wall's thickness, or past the
                    # thickest wall's (a thick facade's body, closed over in the storey's cover,
                    # reaches past the first probe)
                    exterior = any(_beyond_is_outside_along(frame, u0, u1, face.v, body_sign, inside, sgrid, probe)
                                   for probe in (EXTERIOR_PROBE_M, p.max_thickness_m + EDGE_PROBE_BEYOND_M))
                    return p.default_exterior_thickness_m if exterior else p.default_interior_thickness_m

                def side_of(face, u0, u1, frame=frame):
                    u = 0.5 * (u0 + u1)
                    if walked:
                        # beyond the thickest wall on each side: outside the storey on one side only
                        # is the building's edge, which a scanner carried through the rooms saw from inside
                        out = [_beyond_is_outside_along(frame, u0, u1, face.v, sign, inside, sgrid,
                                                        p.max_thickness_m + EDGE_PROBE_BEYOND_M) for sign in (1, -1)]
                        if out[0] != out[1]:
                            return (-1 if out[0] else 1), "side not seen: a wall on the building's edge, seen " \
                                                          "from inside (a scan walked through the rooms)"
                    normal = frame.xy(0.0, 1.0) - frame.xy(0.0, 0.0)
                    towards_centre = float(np.dot(centre - frame.xy(u, face.v), normal))
                    return (-1 if towards_centre > 0 else 1), "side not seen: wall placed towards the building centre"

                one_sided = one_sided_pieces(leftovers, thickness_of, p.min_length_m, side_of)
                per_family[k] += pieces + one_sided
                region_of.update((id(q), r) for q in pieces + one_sided)
                d = diag[storey.id]
                d["faces"] += [f.as_dict(frame) for f in faces]
                d["pairings"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1}
                                  for q in pieces]
                d["one_sided"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1,
                                    "evidence": q.side_evidence} for q in one_sided]
        drafts = []
        frames = acc.frames[s_index]
        per_family = drop_reveals(per_family, frames, p.merge_gap_m)
        per_family = [drop_returns(pieces, p.max_thickness_m) for pieces in per_family]
        for k, pieces in enumerate(per_family):
            crossing = [q.body(frames[j]) for j, other in enumerate(per_family) if j != k for q in other]
            blocked = _crossing_test(frames[k], crossing)
            for r, region in enumerate(acc.regions[s_index][k]):
                def gap_is_wall(a, b, arr=region.arrays, frame=region.frame):
                    return gap_shows_wall(arr, frame, a, b, p.min_top_fraction)
                mine = [q for q in pieces if region_of[id(q)] == r]
                merged = drop_enclosed(merge_collinear(mine, p.merge_gap_m, blocked=blocked,
                                                       gap_is_wall=gap_is_wall if use_top else None,
                                                       thickness_range_m=(p.min_thickness_m, p.max_thickness_m)))
                # the building's edge carries a façade on across glazing and a gable down to its low ends
                merged = extend_along_outline(merged, frames[k], edge_polygon,
                                              max_angle_deg=None if _is_main(frames[k].angle_deg, dominant, p)
                                              else STRAY_EDGE_ANGLE_DEG)
                drafts += to_drafts(drop_doubtful(merged, p.min_length_m, p.min_unseen_side_length_m), frames[k])
        drafts = _standing_on(drafts, on_plan[s_index], sgrid)
        if p.select_by_rooms:
            below = surfaces.levels[s_index - 1] if s_index > 0 else None
            evidence, ray_free = rays.storey(s_index, sgrid)
            evidence = dataclasses.replace(evidence, band_density=plan[storey.id].density, band_grid=plan[storey.id].grid)
            free = _storey_free_space(level, below, (evidence, ray_free))
            found = []
            if free.mask is not None:   # walls no face was found for, where the free space ends
                main = [k for k, f in enumerate(frames) if _is_main(f.angle_deg, dominant, p)]
                found, diag[storey.id]["free_space"] = free_space_walls(
                    drafts, free.mask, sgrid, frames, main, rays.reach, rays.in_storey(s_index, sgrid),
                    p.default_exterior_thickness_m, cover=free.points,
                    ceiling=level.ceiling.mask if level.ceiling is not None else None)
                drafts += found
        reach_across_doorways(drafts, plan[storey.id].density, plan[storey.id].grid, p.doorway_reach_m)
        join_walls(drafts, p.join_tolerance_m)
        if p.select_by_rooms:
            drafts, diag[storey.id]["selection"] = _select_by_rooms(drafts, free, sgrid, p, evidence)
        kept = {id(d) for d in drafts}
        decided.append(_Decided(storey, drafts, room_polygon,
                                [d for d in found if id(d) in kept] if p.select_by_rooms else []))
    for s_index, moves in onto_walls_above_or_below([d.drafts for d in decided], [d.placed for d in decided]).items():
        diag[decided[s_index].storey.id]["free_space_stacked"] = moves
        join_walls(decided[s_index].drafts, p.join_tolerance_m)   # the crossing walls' ends follow the moved wall
    walls = []
    for storey, drafts, room_polygon, _ in decided:
        footprint = footprint_polygon(drafts, room_polygon)
        for w in drafts:
            w.external = is_exterior(w, footprint)
        diag[storey.id]["footprint"] = [list(c) for c in footprint.exterior.coords] if not footprint.is_empty else []
        walls += calibrate_wall_confidence(make_walls(drafts, storey.id, storey.elevation, storey.height, 0,
                                                      p.min_length_m), room_polygon)
    walls, copies = drop_copies_across_storeys(walls, p.max_thickness_m)
    if copies:
        warnings.append(f"{len(copies)} wall(s) of a split level lay on a wall of a storey beside its heights "
                        f"(the same wall seen from both): left out ({', '.join(copies)})")
    return StageResult({"walls": walls}, diag, warnings)


def drop_copies_across_storeys(walls: list, max_thickness_m: float = 0.6, min_z_overlap_m: float = 0.5,
                               min_covered: float = 0.9, parallel_deg: float = 5.0) -> tuple[list, list[str]]:
    """(the walls less those lying on a wall of another storey whose heights overlap theirs by
    `min_z_overlap_m`: parallel, the axis within half of `max_thickness_m` of the other's, the two
    overlapping along over `min_covered` of the shorter one; the ids left out). A split level's wing
    stands beside the main building's storeys, so the main building's facade it ends on is seen
    from the wing as well: one wall, which the main storey keeps and the wing's rooms close on.
    The wing is the storey beside the heights of more storeys than the other (it overlaps the one
    below and the one above); between storeys alike, the longer wall stays."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    spans = {}
    for w in walls:
        lo, hi = spans.get(w.storey_id, (np.inf, -np.inf))
        spans[w.storey_id] = (min(lo, w.base_z), max(hi, w.base_z + w.height))
    beside = {s: sum(min(hi, h) - max(lo, lo2) >= min_z_overlap_m for t, (lo2, h) in spans.items() if t != s)
              for s, (lo, hi) in spans.items()}
    order = sorted(walls, key=lambda w: (beside[w.storey_id], -w.length))
    dropped = set()
    for i, w in enumerate(order):
        for v in order[:i]:
            if v.storey_id == w.storey_id or v.id in dropped:
                continue
            z = min(w.base_z + w.height, v.base_z + v.height) - max(w.base_z, v.base_z)
            if z < min_z_overlap_m or abs(float(w.direction @ v.direction)) < cos_parallel:
                continue
            d = v.direction
            t = sorted(float((np.asarray(q) - v.start) @ d) for q in (w.start, w.end))
            across = abs(float((0.5 * np.add(w.start, w.end) - v.start) @ v.normal))
            covered = min(v.length, t[1]) - max(0.0, t[0])
            if across <= 0.5 * max_thickness_m and covered >= min_covered * min(w.length, v.length):
                dropped.add(w.id)
                break
    return [w for w in walls if w.id not in dropped], sorted(dropped)


class _StationRays:
    """The scanner stations and their rays' counts (evidence.py), handed to each storey's selection."""

    def __init__(self, stations, counts, inside, building, storeys, min_rays: float, reach):
        self.stations, self.counts, self.inside, self.building = stations, counts, inside, building
        self.storeys, self.min_rays, self.reach = storeys, min_rays, reach

    def in_storey(self, s: int, grid) -> np.ndarray:
        """(S,) bool: the scans whose station (known, one per scan) stands in storey s."""
        known = ~np.isnan(self.stations.positions[:, 0])
        home = np.full(len(known), -1)
        home[known] = station_storeys(self.stations.positions[known], self.storeys, grid, self.inside)
        return home == s

    def storey(self, s: int, grid) -> tuple[Evidence, np.ndarray]:
        """(the storey's Evidence, bool on `grid`: cells its own stations' rays crossed at wall height
        within the building's footprint; rays through a window light the garden, not a room)."""
        xy = self.stations.seeds[:, :2]
        flat, ok = grid.cell_index(xy[:, 0], xy[:, 1])
        in_building = np.zeros(len(xy), bool)
        in_building[ok] = self.building.ravel()[flat[ok]]
        inside = station_storeys(self.stations.seeds, self.storeys, grid, self.inside) == s
        evidence = Evidence(xy[inside], xy[~in_building], self.counts.low[s], self.counts.top[s])
        return evidence, (self.counts.band_room[s] >= self.min_rays) & self.building


def _station_rays(points, storeys, surfaces, warnings, diag, min_rays: float) -> _StationRays:
    """The stations (the file's, else estimated: said in the warnings) and their rays counted per
    storey on the slabs grid; a station stands in a storey on its footprint (floor and ceiling
    cover, holes filled); `min_rays` rays through a cell show it free."""
    from cloud2ifc.engine.stages.slabs import footprint_mask, storey_cover
    stations = scan_stations(points, storeys)
    warnings += stations.warnings
    inside = [footprint_mask(storey_cover(level)) for level in surfaces.levels]
    building = np.logical_or.reduce(inside) if inside else np.zeros((surfaces.grid.rows, surfaces.grid.cols), bool)
    counts = ray_free_space(points, stations, storeys, surfaces.grid, inside)
    diag["stations"] = {"positions": stations.seeds.tolist(), "estimated": stations.estimated.tolist(),
                        "rays": counts.rays}
    scans = points.scan_index if points.scan_index is not None else np.zeros(len(points), np.uint16)
    step = max(1, len(points) // REACH_SAMPLE_POINTS)
    reach = station_reach(points.xyz[::step], scans[::step], stations.positions)
    return _StationRays(stations, counts, inside, building, storeys, min_rays, reach)


class _Decided(NamedTuple):
    """A storey's walls after its selection: its drafts, its room polygon, and those of its drafts
    placed on its free space (free_space_walls), which the storeys beside may still move."""

    storey: Storey
    drafts: list
    room_polygon: Polygon | None
    placed: list


class _FreeSpace(NamedTuple):
    """A storey's free space (bool on the slabs grid) or None with why there is none, and whether
    its candidates stand without it (a ground storey with no ceiling) or go (a roof seen from outside)."""

    mask: np.ndarray | None
    why: str = ""
    candidates_stand: bool = True
    points: np.ndarray | None = None   # the cells of its floor and ceiling points alone (no rays, no closing)


def _storey_free_space(level, below, evidence) -> _FreeSpace:
    """The storey's _FreeSpace: the cells its floor and ceiling points show free, under its ceiling
    (terrain beside the building has open sky above), or, with no ceiling seen, its floor where it
    lies over the storey below (`below`, a Level, or None): terrain does not lie above a storey;
    and the cells its stations' rays crossed (`evidence`: the storey's Evidence and ray free-space
    mask). A ground storey without a ceiling
    has none: its floor alone cannot tell rooms from the terrain around them. A storey without a
    ceiling that no station stood on, in a survey with stations outside, is a roof seen from
    outside."""
    from cloud2ifc.engine.stages.slabs import footprint_mask, storey_cover
    stations, ray_free = evidence
    if level.ceiling is None and below is not None and not len(stations.inside_stations) \
            and len(stations.outside_stations):
        return _FreeSpace(None, "no ceiling and no station on it, stations outside: a roof seen from outside", False)
    if level.ceiling is not None:
        cover = storey_cover(level)
    elif below is not None:
        cover = level.floor.mask & footprint_mask(below.extent if below.extent is not None else below.footprint)
    else:
        return _FreeSpace(None, "no ceiling and no storey below: floor points alone do not tell rooms from terrain")
    # closed over the gaps between a far floor's scan lines, never filled: a closet or a stair core
    # that no station saw is a hole in it, not a room
    return _FreeSpace(closed_mask(cover) | ray_free, points=cover)


def _select_by_rooms(drafts, free: _FreeSpace, grid, p, stations) -> tuple[list, dict]:
    """The storey's walls decided at once (`decide_walls`) on its free space (`_storey_free_space`)
    and its stations' Evidence. With no free space, a ground storey without a ceiling keeps its
    candidates; a roof seen from outside gets no walls (its parapets and chimneys are none)."""
    if free.mask is None:
        if not free.candidates_stand:
            return [], {"skipped": f"{free.why}, its {len(drafts)} candidate(s) dropped"}
        return drafts, {"skipped": free.why}
    return decide_walls(drafts, free.mask, grid, p.room_free_fraction, (p.min_thickness_m, p.max_thickness_m),
                        p.join_tolerance_m, stations)


def _standing_on(drafts: list, region: np.ndarray, grid, min_inside: float = 0.8, min_run_m: float = 1.5) -> list:
    """The drafts whose axis lies at least `min_inside` (by length) in `region` (a bool mask on
    `grid`), their ends outside it cut off: a storey's walls stand on its own plan; the main
    building's walls passing through a split-level wing's heights belong to the storeys they stand
    on, and a wing's wall whose band runs on along a main storey's wall in line with it stops at
    the wing's plan. Of a draft lying less in it, its longest stretch in `region` of at least
    `min_run_m` is kept (the main facade a wing stands against is the wall on that side of the
    wing's room: without it the room lies open)."""
    keep = []
    for d in drafts:
        n = max(2, int(np.hypot(*(d.end - d.start)) / grid.cell_m) + 1)
        t = np.linspace(0.0, 1.0, n)
        xy = d.start + t[:, None] * (d.end - d.start)
        inside = region.ravel()[clipped_cell_index(grid, xy[:, 0], xy[:, 1])]
        if inside.all():
            keep.append(d)
            continue
        if inside.mean() >= min_inside:
            within = np.flatnonzero(inside)
            run = (int(within[0]), int(within[-1]))
        else:
            run = _longest_run(inside)
            if run is None or (t[run[1]] - t[run[0]]) * d.length < min_run_m:
                continue
        u0, u1 = d.piece.u0, d.piece.u1
        piece = dataclasses.replace(d.piece, u0=u0 + t[run[0]] * (u1 - u0), u1=u0 + t[run[1]] * (u1 - u0),
                                    support=int(round(d.piece.support * (t[run[1]] - t[run[0]]))))
        keep.append(dataclasses.replace(d, start=xy[run[0]], end=xy[run[1]], piece=piece, joins=[]))
    return keep


def _longest_run(flags: np.ndarray) -> tuple[int, int] | None:
    """(first, last) index of the longest run of True in `flags`, None when there is none."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    if not len(starts):
        return None
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def _crossing_test(frame, bodies, clearance_m: float = 0.03, beyond_m: float = 0.1):
    """blocked(a, b) for walls.merge_collinear: True when one of `bodies` (plan polygons of walls of
    other directions) runs across the gap between pieces a and b: it enters the gap (`clearance_m`
    inside their faces) and reaches `beyond_m` past both faces (a wall that passes through the line;
    a wall ending on it from one side, as at a T-junction, or a reveal does not split it)."""
    from shapely.strtree import STRtree
    tree = STRtree(bodies) if bodies else None

    def rect(u0, u1, v0, v1):
        return Polygon([frame.xy(u0, v0), frame.xy(u1, v0), frame.xy(u1, v1), frame.xy(u0, v1)])

    def blocked(a, b) -> bool:
        if tree is None:
            return False
        u0, u1 = min(a.u1, b.u1), max(a.u0, b.u0)
        lo, hi = max(a.v_lo, b.v_lo), min(a.v_hi, b.v_hi)
        v0, v1 = lo + clearance_m, hi - clearance_m
        if v1 <= v0:
            v0 = v1 = 0.5 * (lo + hi)
            v1 += 1e-3
        gap = rect(u0, u1, v0, v1)
        below, above = rect(u0, u1, lo - beyond_m - 1e-3, lo - beyond_m), rect(u0, u1, hi + beyond_m, hi + beyond_m + 1e-3)
        return any(bodies[i].intersects(below) and bodies[i].intersects(above)
                   for i in tree.query(gap, predicate="intersects"))
    return blocked


def _walked(rays) -> bool:
    """Whether a scan with no station in the file shows several (its floor density peaks more than
    once: a mobile scanner's walk, a merged export); False when every scan has one station, the
    file's (a TLS's own, which may stand outside too) or estimated, or there are no rays."""
    return rays is not None and bool((rays.stations.estimated & np.isnan(rays.stations.positions[:, 0])).any())


def _is_main(angle_deg: float, dominant_deg: float, p) -> bool:
    """Whether a family's direction is one of the building's two main ones (the dominant direction
    or square to it, within twice `p.angle_tolerance_deg`)."""
    return min(abs((angle_deg - dominant_deg - a + 90.0) % 180.0 - 90.0) for a in (0.0, 90.0)) <= 2 * p.angle_tolerance_deg


def _room_side_by_ceiling(face, frame, ceiling: np.ndarray, grid, probe_m: float = 0.15, step_m: float = 0.5,
                          min_share: float = 0.5):
    """`face` with its open side where the ceiling (`ceiling`, the storey's ceiling cells on
    `grid`) lies over one side only, `probe_m` beyond the face's own points, at `min_share` of the
    points every `step_m` along it and nowhere on the other side: a room lies under a ceiling,
    the terrain outside under the sky. On a walked scan the floor points cannot tell: the walk
    stands outside the entrance too, its terrain denser there than the floor inside."""
    us = np.linspace(face.u0, face.u1, max(1, int(round((face.u1 - face.u0) / step_m))) + 2)[1:-1]
    reach = face.clear_bins() * frame.v_bin_m + probe_m
    share = []
    for sign in (1, -1):
        x, y = frame.xy(us, np.full(len(us), face.v + sign * reach))
        share.append(float(ceiling.ravel()[clipped_cell_index(grid, x, y)].mean()))
    for sign, mine, other in ((1, share[0], share[1]), (-1, share[1], share[0])):
        if mine >= min_share and other == 0.0 and face.side != sign:
            return dataclasses.replace(face, side=sign)
    return face


def _beyond_is_outside_along(frame, u0: float, u1: float, v: float, sign: int, inside: np.ndarray, grid,
                             probe_m: float = 0.45, step_m: float = 0.5) -> bool:
    """`_beyond_is_outside` at points every `step_m` along a face part u0..u1, by majority: one
    probe can land where the floor runs on out of a doorway (a walked scan's entrance) or in a
    hole of the storey's cover."""
    us = np.linspace(u0, u1, max(1, int(round((u1 - u0) / step_m))) + 2)[1:-1]
    return 2 * sum(_beyond_is_outside(frame, float(u), v, sign, inside, grid, probe_m) for u in us) > len(us)


def _beyond_is_outside(frame, u: float, v: float, sign: int, inside: np.ndarray, grid, probe_m: float = 0.45) -> bool:
    """True when `probe_m` beyond a face on side `sign` (+1 towards +v) lies outside the scanned
    storey (`inside`: its floor and ceiling area on `grid`): the face's wall is exterior."""
    x, y = frame.xy(u, v + sign * probe_m)
    col, row = int((x - grid.x0) / grid.cell_m), int((y - grid.y0) / grid.cell_m)
    return not (0 <= row < grid.rows and 0 <= col < grid.cols) or not inside[row, col]

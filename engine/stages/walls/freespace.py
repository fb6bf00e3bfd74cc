"""Wall candidates where a storey's scanned free space ends and no face was found.

A wall seen only through a doorway at a grazing angle, behind clutter or from a far station
returns too few points for a face (faces.py), yet the scan shows where it stands: the storey's
free space (floor and ceiling cover, the cells the stations' rays crossed) ends there and nothing
is seen beyond it. The cover of such a wall's room seldom ends along the wall itself: seen through
a doorway, it stops on the doorway's shadow line, at a slant to the wall, touching the wall at one
end only. So the candidate is the envelope of the free space in one of the storey's directions
(the line through its farthest cell), not a line fitted to its boundary.

Free space also ends where a station's sight ends: at its range, or at the edge of what it
scanned (an unscanned side). That is no wall: the line must lie where a station of the storey
would have seen the floor beyond it had nothing stood there (`StationReach`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from cloud2ifc.engine.core.rasters import true_runs
from cloud2ifc.engine.stages.walls.accumulate import FamilyFrame
from cloud2ifc.engine.stages.walls.joining import WallDraft, to_drafts
from cloud2ifc.engine.stages.walls.pairing import WallPiece


@dataclass
class StationReach:
    """What each station saw: its plan position (S, 2), the horizontal range (m) within which lay
    `range_quantile` of its points, and which of `azimuth_bins` plan directions its points cover
    ((S, azimuth_bins) bool)."""

    xy: np.ndarray
    range_m: np.ndarray
    azimuths: np.ndarray

    def sees(self, xy: np.ndarray, which: np.ndarray) -> np.ndarray:
        """(n,) bool: whether one of the stations `which` (bool (S,)) looked in the direction of
        each point of `xy` (n, 2) and saw that far."""
        seen = np.zeros(len(xy), bool)
        bins = self.azimuths.shape[1]
        for k in np.flatnonzero(which):
            d = xy - self.xy[k]
            az = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi) * bins).astype(np.int64) % bins
            seen |= self.azimuths[k, az] & (np.hypot(d[:, 0], d[:, 1]) <= self.range_m[k])
        return seen


def station_reach(xyz: np.ndarray, scans: np.ndarray, positions: np.ndarray, range_quantile: float = 0.995,
                  azimuth_bins: int = 180, min_points_per_bin: int = 3) -> StationReach:
    """The StationReach of the stations `positions` (S, 3; NaN rows: unknown, they see nothing)
    from a sample of points `xyz` (n, 3) and the scan (station) each belongs to, `scans` (n,). A
    direction counts as scanned with at least `min_points_per_bin` points in its bin."""
    n = len(positions)
    range_m, azimuths = np.zeros(n), np.zeros((n, azimuth_bins), bool)
    known = ~np.isnan(positions[:, 0])
    for k in np.flatnonzero(known):
        d = xyz[scans == k, :2].astype(np.float64) - positions[k, :2]
        if not len(d):
            continue
        range_m[k] = float(np.quantile(np.hypot(d[:, 0], d[:, 1]), range_quantile))
        az = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi) * azimuth_bins).astype(np.int64) % azimuth_bins
        azimuths[k] = np.bincount(az, minlength=azimuth_bins) >= min_points_per_bin
    return StationReach(np.where(known[:, None], positions[:, :2], 0.0), range_m, azimuths)


def free_space_walls(drafts: list[WallDraft], free: np.ndarray, grid, frames: list[FamilyFrame],
                     directions: list[int], reach: StationReach, stations: np.ndarray, thickness_m: float = 0.30,
                     bin_m: float = 0.1, min_length_m: float = 1.5, max_recess_m: float = 2.5,
                     covered_within_m: tuple[float, float] = (0.5, 1.5), depth_m: float = 1.5,
                     min_seen: float = 0.6, bridge_m: float = 0.3, parallel_deg: float = 5.0,
                     max_step_m: float = 0.5, end_reach_m: float = 1.0, end_gap_m: float = 4.0,
                     cover: np.ndarray | None = None, ceiling: np.ndarray | None = None,
                     min_under_ceiling: float = 0.5) -> tuple[list[WallDraft], list[dict]]:
    """One-sided wall candidates (drafts, of the default exterior `thickness_m`, assumed) where the
    storey's free space (`free`, bool on `grid`) ends in one of the directions of `frames` and no
    candidate of `drafts` stands, with their evidence (one dict each). Only the families
    `directions` (indices into `frames`: the storey's main pair) are looked along: an oblique
    line meets walls of every other direction, so only a main direction's can close a room.

    Per direction and side, in `bin_m` bins of the direction's frame: the outermost free cell of
    every column across it; a column is open where no parallel draft stands from
    `covered_within_m[0]` before that cell to `covered_within_m[1]` beyond it; a run of open
    columns (gaps up to `bridge_m`), cut where the outermost free cell moves by over `max_step_m`
    from one column to the next, is a candidate on the envelope line through its farthest free
    cell, over the columns whose free space comes within `max_recess_m` of that line (the cover of
    a room seen through a doorway ends on a slant), at least `min_length_m` long, when no free
    cell lies beyond it within `depth_m` and a station of the storey (`stations`, bool per station
    of `reach`) would have seen over `min_seen` of the line had it been open (not beyond its range
    nor outside what it scanned), and both its ends meet crossing drafts (`_end_on_a_wall`): it
    closes a room's open side between two walls, and runs from one to the other (two missing walls
    meeting each other make none: on the tuning cases that added a false wall and found none).
    Its face is then placed where the floor and ceiling points (`cover`, bool on `grid`; None: `free`
    alone) end between the inner faces of those two walls (`_face_between`): rays cross a window or
    graze a face, and the free space at a corner runs on past the wall, so neither places it; where
    no such point lies near the line, the free space's edge does. Its position is marked assumed.
    With the storey's `ceiling` (bool on `grid`) given, the ceiling must have been seen within
    `max_recess_m` of the line over `min_under_ceiling` of it: free space that rays found under
    open sky (a terrace, the terrain over a basement's extent) is no room's."""
    rows, cols = np.nonzero(free)
    if not len(rows) or not stations.any():
        return [], []
    x, y = grid.centres(rows, cols)
    xc, yc = grid.centres(*np.nonzero(cover if cover is not None else free))
    xh, yh = grid.centres(*np.nonzero(ceiling)) if ceiling is not None else (None, None)
    cos_parallel = np.cos(np.radians(parallel_deg))
    pending, evidence = [], []   # (draft, its evidence) of the lines a station would have seen beyond
    for k in directions:
        family = frames[k]
        u, v = family.uv(x, y)
        uc, vc = family.uv(xc, yc)
        uh, vh = family.uv(xh, yh) if ceiling is not None else (None, None)
        u0, v0 = float(u.min()) - depth_m, float(v.min()) - depth_m
        nu = int((u.max() - u0 + depth_m) / bin_m) + 1
        nv = int((v.max() - v0 + depth_m) / bin_m) + 1
        frame = FamilyFrame(family.angle_deg, u0, v0, nu, nv, bin_m, bin_m)
        # the family frame sampled at its bin centres: no gaps where a plan cell falls between two bins
        cu, cv = np.meshgrid(u0 + (np.arange(nu) + 0.5) * bin_m, v0 + (np.arange(nv) + 0.5) * bin_m)
        c, s = np.cos(np.radians(family.angle_deg)), np.sin(np.radians(family.angle_deg))
        flat, ok = grid.cell_index((cu * c - cv * s).ravel(), (cu * s + cv * c).ravel())
        sampled = np.zeros(nu * nv, bool)
        sampled[ok] = free.ravel()[flat[ok]]
        sampled = sampled.reshape(nv, nu)
        parallel = [d for d in drafts if abs(float(d.direction @ frame.xy(1.0, 0.0))) >= cos_parallel]
        for side in (1, -1):
            image = sampled if side > 0 else sampled[::-1]
            cells = (u, side * v, 0.5 * grid.cell_m)
            for piece, found in _envelope_pieces(image, frame, side, parallel, k, thickness_m, min_length_m,
                                                 max_recess_m, covered_within_m, depth_m, bridge_m, max_step_m,
                                                 cells):
                draft = to_drafts([piece], family)[0]
                n = max(2, int(draft.length / 0.2))
                face_v = piece.v_lo if side > 0 else piece.v_hi
                t = piece.u0 + (np.arange(n) + 0.5) / n * (piece.u1 - piece.u0)
                along = np.array([family.xy(ti, face_v) for ti in t])
                beyond = along + side * 0.5 * depth_m * (family.xy(0.0, 1.0) - family.xy(0.0, 0.0))
                seen = float(reach.sees(beyond, stations).mean())
                found.update(start=draft.start.tolist(), end=draft.end.tolist(), seen_beyond=seen)
                evidence.append(found)
                if seen < min_seen:
                    found["kept"] = (f"not proposed: the stations would have seen {100 * seen:.0f} % of the "
                                     f"space beyond it (< {100 * min_seen:.0f} %): the edge of what they saw")
                else:
                    over = (uh, side * vh, cells[2]) if ceiling is not None else None
                    pending.append((draft, found, side, ((uc, side * vc, cells[2]), cells, over)))
    out = []
    for draft, found, side, (cover_cells, free_cells, ceiling_cells) in pending:
        family = draft.frame
        walls = [d for d in drafts if abs(float(d.direction @ draft.direction)) < cos_parallel]
        ends = [_end_on_a_wall(end, draft.direction, walls, end_reach_m, end_gap_m) for end in (draft.start, draft.end)]
        if any(end is None for end in ends):
            found["kept"] = ("not proposed: an end meets no wall (the free space's corner, not a room's "
                             "open side)")
            continue
        (a, wall_a), (b, wall_b) = sorted(((float(family.uv(*meet)[0]), wall) for meet, wall in ends),
                                          key=lambda end: end[0])
        if b - a < min_length_m:
            found["kept"] = "not proposed: both ends on one wall"
            continue
        piece = draft.piece
        inner = [0.5 * w.thickness / max(abs(float(np.array([-w.direction[1], w.direction[0]]) @ draft.direction)),
                                         0.5) for w in (wall_a, wall_b)]
        line = side * (piece.v_lo if side > 0 else piece.v_hi)
        if ceiling_cells is not None:
            under = _column_reach(ceiling_cells, a + inner[0], b - inner[1], line, max_recess_m, bin_m)
            share = float(np.isfinite(under).mean()) if under is not None else 0.0
            if share < min_under_ceiling:
                found["kept"] = (f"not proposed: the ceiling was seen beside {100 * share:.0f} % of it "
                                 f"(< {100 * min_under_ceiling:.0f} %): free space under open sky, no room's")
                continue
        face, source = _face_between(a + inner[0], b - inner[1], line, max_recess_m, bin_m, cover_cells, free_cells)
        lo, hi = (side * face, side * face + thickness_m) if side > 0 else (side * face - thickness_m, side * face)
        evidence_text = (f"free space ends here (floor, ceiling or rays on its {'-v' if side > 0 else '+v'} side, "
                         f"none beyond): no face seen, thickness assumed, face placed where {source} end")
        piece = replace(piece, v_lo=lo, v_hi=hi, u0=a, u1=b, side_evidence=evidence_text)
        draft = to_drafts([piece], family)[0]   # it runs from wall to wall
        draft.assumed = ("position",)
        found.update(kept="proposed", start=draft.start.tolist(), end=draft.end.tolist(), placed_by=source,
                     evidence=evidence_text)
        out.append(draft)
    return out, evidence


def _face_between(u_lo: float, u_hi: float, line: float, max_recess_m: float, bin_m: float,
                  cover_cells: tuple, free_cells: tuple, beyond_m: float = 0.1,
                  max_beyond: float = 0.5) -> tuple[float, str]:
    """(where a free-space wall's face stands, as side * v, and what placed it), from plan cells
    ((u, side * v, half a cell) of the floor and ceiling points, `cover_cells`, and of the whole
    free space, `free_cells`) within `max_recess_m` of its envelope `line` and not beyond it,
    in `bin_m` columns along it between `u_lo` and `u_hi` (the end walls' inner faces): the
    farthest reach towards the wall that two neighbouring columns share (one column alone reaching
    farther is a ray through a window or the closing of a corner; a room's cover stopping on a
    slant still reaches the wall over more than one column). The floor and ceiling points place
    it, unless the free space reaches over `beyond_m` past them in more than `max_beyond` of the
    columns (light crossed the space over most of the wall's length: furniture hid the floor);
    `line` itself when neither holds a cell there."""
    reaches = [_column_reach(cells, u_lo, u_hi, line, max_recess_m, bin_m) for cells in (cover_cells, free_cells)]
    faces = [_shared_reach(r) for r in reaches]
    cover, free = reaches
    if faces[0] is not None:
        rays_beyond = float(np.mean(free > faces[0] + beyond_m)) if free is not None else 0.0
        if rays_beyond <= max_beyond:
            return min(faces[0], line), "the floor and ceiling points"
    if faces[1] is not None:
        return min(faces[1], line), "the free space (rays crossed it)"
    return line, "the free space"


def _column_reach(cells: tuple, u_lo: float, u_hi: float, line: float, max_recess_m: float,
                  bin_m: float) -> np.ndarray | None:
    """Per `bin_m` column from u_lo to u_hi, the farthest face reached (side * v of its cells'
    far edges, -inf where none) by `cells` ((u, side * v, half a cell)) within `max_recess_m` of
    `line`; None when no cell lies there."""
    cu, cv, half = cells
    near = (cu > u_lo) & (cu < u_hi) & (cv <= line) & (cv >= line - max_recess_m)
    if not near.any():
        return None
    reach = np.full(max(int((u_hi - u_lo) / bin_m), 0) + 1, -np.inf)
    np.maximum.at(reach, ((cu[near] - u_lo) / bin_m).astype(np.int64), cv[near] + half)
    return reach


def _shared_reach(reach: np.ndarray | None) -> float | None:
    """The farthest reach two neighbouring non-empty columns share (the one column's own alone)."""
    if reach is None:
        return None
    reach = reach[np.isfinite(reach)]
    return float((np.minimum(reach[:-1], reach[1:]) if len(reach) > 1 else reach).max())



def _envelope_pieces(image: np.ndarray, frame: FamilyFrame, side: int, parallel: list[WallDraft], family: int,
                     thickness_m: float, min_length_m: float, max_recess_m: float,
                     covered_within_m: tuple[float, float], depth_m: float, bridge_m: float, max_step_m: float,
                     cells: tuple[np.ndarray, np.ndarray, float]):
    """(WallPiece, evidence dict) of every envelope candidate of `image` (free bins (nv, nu) of
    `frame`, rows flipped when `side` < 0, so that the free space ends towards higher rows); see
    free_space_walls. `cells`: (u, side * v, half their size) of the free plan cells, which place
    the face at the farthest one's edge (the bins only find it)."""
    nv, nu = image.shape
    bin_m = frame.v_bin_m
    has = image.any(axis=0)
    top = np.where(has, nv - 1 - np.argmax(image[::-1], axis=0), -1)   # outermost free row per column
    # a column's outermost free cell as v in the (unflipped) frame: its face side
    face_row = top + 1 if side > 0 else nv - 1 - top
    face_v = frame.v0 + face_row * bin_m
    u = frame.u0 + (np.arange(nu) + 0.5) * bin_m
    covered = ~has
    lo_m, hi_m = covered_within_m
    for d in parallel:
        a, b = (float(frame.uv(*p)[0]) for p in (d.start, d.end))
        va = float(frame.uv(*(0.5 * (d.start + d.end)))[1])
        near, far = va - side * (0.5 * d.thickness), va + side * (0.5 * d.thickness)
        beyond_lo, beyond_hi = (near - face_v) * side, (far - face_v) * side   # distances beyond each face
        on = (u >= min(a, b)) & (u <= max(a, b)) & (beyond_hi >= -lo_m) & (beyond_lo <= hi_m)
        covered |= on
    bridge = int(round(bridge_m / bin_m))
    min_bins = int(np.ceil(min_length_m / bin_m))
    recess = int(round(max_recess_m / bin_m))
    depth = int(round(depth_m / bin_m))
    jump = int(round(max_step_m / bin_m))
    open_runs = [(a, b) for a, b in true_runs(~covered, bridge) if b - a >= min_bins]
    # a run beside a crossing wall starts with columns of the room beyond it: cut where the outermost
    # free cell jumps (a slanted cover's edge moves a few cm per column)
    steps = [(a, b, np.flatnonzero(np.abs(np.diff(top[a:b])) > jump) + 1) for a, b in open_runs]
    for a, b in ((a + c0, a + c1) for a, b, cuts in steps
                 for c0, c1 in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [b - a]]))):
        if b - a < min_bins:
            continue
        line = int(top[a:b].max())
        near = (top[a:b] >= line - recess) & has[a:b]
        for c0, c1 in true_runs(near, bridge):
            c0, c1 = a + c0, a + c1
            if c1 - c0 < min_bins or image[line + 1:line + 1 + depth, c0:c1].any():
                continue
            # the face at the edge of the farthest free cell of the line's own bin (not a stray cell further out)
            binned = side * (frame.v0 + ((line + 1) if side > 0 else (nv - 1 - line)) * bin_m)
            cu, cv, half = cells
            run = (cu >= frame.u0 + c0 * bin_m) & (cu < frame.u0 + c1 * bin_m) & (cv <= binned) \
                & (cv >= binned - 2 * bin_m)
            v_face = side * (float(cv[run].max()) + half if run.any() else binned)
            lo, hi = (v_face, v_face + thickness_m) if side > 0 else (v_face - thickness_m, v_face)
            evidence = (f"free space ends here (floor, ceiling or rays on its {'-v' if side > 0 else '+v'} side, "
                        f"none beyond): no face seen, thickness assumed")
            piece = WallPiece(family, lo, hi, frame.u0 + c0 * bin_m, frame.u0 + c1 * bin_m, side > 0, side < 0, 0,
                              None, evidence, True)
            recessed = float(np.mean(line - top[c0:c1])) * bin_m
            yield piece, {"family": family, "length_m": float((c1 - c0) * bin_m), "mean_recess_m": recessed,
                          "evidence": evidence}


def _end_on_a_wall(point: np.ndarray, direction: np.ndarray, crossing: list[WallDraft], reach_m: float,
                   gap_m: float) -> tuple[np.ndarray, WallDraft] | None:
    """(where the line through `point` along `direction` meets the axis of the nearest of `crossing`
    (drafts of other directions) that passes within `reach_m` of `point`, at most `gap_m` beyond
    its ends along it (a wall seen in part, whose cover stopped short like the missing wall's,
    still stands on its line), that draft); None when none does."""
    best, best_distance = None, np.inf
    for d in crossing:
        normal = np.array([-d.direction[1], d.direction[0]])
        across = float((point - d.start) @ normal)
        if abs(across) > reach_m:
            continue
        meet = point - direction * across / float(direction @ normal)
        along = float((meet - d.start) @ d.direction)
        distance = float(np.hypot(*(meet - point)))
        if -gap_m <= along <= d.length + gap_m and distance < best_distance:
            best, best_distance = (meet, d), distance
    return best


def onto_walls_above_or_below(storeys: list[list[WallDraft]], placed: list[list[WallDraft]],
                              max_shift_m: float = 0.6, min_overlap: float = 0.5,
                              parallel_deg: float = 5.0) -> dict[int, list[dict]]:
    """Walls placed where their storey's free space ended (`placed[s]`, drafts of `storeys[s]`, from
    free_space_walls) moved, in place, onto the axis of the nearest parallel wall of the storey above
    or below with a face measured, within `max_shift_m` across and overlapping them along over
    `min_overlap` of their length; they take its thickness. Exterior walls stand on one another, and
    the edge of a room's free space seen at a grazing angle is a poor line: it stops short where
    furniture stands along the wall and runs on where rays and the mask's closing cross its face.
    A wall moved so stands where a face was measured: a placed wall of the next storey moves onto
    it in turn (a basement's measured facade places the ground floor's and then the upper floor's),
    and its position is no longer assumed.
    Returns, per storey index with a move, one dict per moved wall (its shift outwards, from its
    room, and thickness)."""
    cos_parallel = np.cos(np.radians(parallel_deg))
    moves: dict[int, list[dict]] = {}
    moved: set[int] = set()
    while True:
        before = len(moved)
        for s, mine in enumerate(placed):
            beside = [d for t in (s - 1, s + 1) if 0 <= t < len(storeys) for d in storeys[t]
                      if ((d.piece.seen_lo or d.piece.seen_hi) and d.piece.support > 0) or id(d) in moved]
            _move_onto(s, [d for d in mine if id(d) not in moved], beside, max_shift_m, min_overlap, cos_parallel,
                       moves, moved)
        if len(moved) == before:
            return moves


def _move_onto(s: int, mine: list[WallDraft], beside: list[WallDraft], max_shift_m: float, min_overlap: float,
               cos_parallel: float, moves: dict[int, list[dict]], moved: set[int]) -> None:
    """One pass of onto_walls_above_or_below over storey s's placed walls `mine` and the walls
    `beside` them that place them; records the moves in `moves` and the moved walls' ids in `moved`."""
    for draft in mine:
        # the room lies on the side of the face free space was seen from
        v_axis = draft.frame.xy(0.0, 1.0) - draft.frame.xy(0.0, 0.0)
        outward = v_axis if draft.piece.seen_lo else -v_axis
        best = None
        for other in beside:
            if abs(float(other.direction @ draft.direction)) < cos_parallel:
                continue
            shift = float((0.5 * (other.start + other.end) - draft.start) @ outward)
            t = sorted(float((q - draft.start) @ draft.direction) for q in (other.start, other.end))
            overlap = min(draft.length, t[1]) - max(0.0, t[0])
            if abs(shift) <= max_shift_m and overlap >= min_overlap * draft.length \
                    and (best is None or abs(shift) < abs(best[0])):
                best = (shift, other)
        if best is None:
            continue
        shift, other = best
        draft.start, draft.end = draft.start + shift * outward, draft.end + shift * outward
        axis_v = draft.piece.axis_v + (shift if draft.piece.seen_lo else -shift)
        draft.thickness = other.thickness
        draft.piece = replace(draft.piece, v_lo=axis_v - 0.5 * other.thickness, v_hi=axis_v + 0.5 * other.thickness)
        draft.assumed = tuple(a for a in draft.assumed if a != "position")
        moved.add(id(draft))
        moves.setdefault(s, []).append({"start": draft.start.tolist(), "end": draft.end.tolist(),
                                        "shift_m": shift, "thickness_m": other.thickness})

"""Doors and windows from a wall's elevation raster (engine.elevation), without touching points.

Per wall:
1. Each face's density is compared with the local density of that face's solid parts (a normalised
   box filter over `reference_window_m`), at a smoothing scale that holds a few points even where
   the scan is sparse. A cell is empty on a face when its density is below `empty_fraction` of that.
2. Evidence of an opening: a face that was scanned ("seen": enough of it holds points) must be empty.
   With both faces seen, a furniture shadow (empty on one face only) never qualifies. With one face
   seen, cells hidden behind something standing in front of that face (points in its front band)
   are no evidence: a shadow has its occluder in front, an opening has nothing in front of it.
3. Connected empty regions (after removing slivers narrower than half the minimum size) are cut
   where their bottom or top row jumps (a window merged with an unscanned stretch beside it) and
   give candidate rectangles; each edge is refined to sub-cell precision from the reveal / sill /
   head line inside the wall thickness when it stands out, else from the face's density step
   (summed counts over the solid level, which stays unbiased when scan lines are sparser than cells).
4. Candidates that are too small or too large, too close to the wall's ends, overlapping a better
   one, mostly occluded, or with low doors, are rejected; the reason is kept in the diagnostics.

The desktop app re-runs this stage alone when an opening param changes: each raster keeps its face
levels and its last evidence image in `extra` (face_levels, cached_opening_evidence), so a re-run
with only the size / door / rejection params changed redoes steps 3-4 alone. Opening ids come from
the position along the wall (opening_id), so an opening that stays put keeps its id.

Why this file is over 600 lines: it is one algorithm. The face tests, the runs along u and z and the
door-frame search all read the same normalised densities, computed once per wall; split into modules
they would pass those arrays between files for no reader's benefit.
"""
from __future__ import annotations

import copy

import cv2
import numpy as np
import shapely
from scipy import ndimage

from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.spacing import count_scale, scaled_counts
from cloud2ifc.engine.model import Opening, Wall
from cloud2ifc.engine.params import OpeningParams, Params
from cloud2ifc.engine.products import ScanFrame, StageResult
from cloud2ifc.engine.core.rasters import ElevationRaster, true_runs

#: Rows at the bottom of an elevation (floor returns) ignored when looking for occluders (m).
_FLOOR_BAND_M = 0.06

#: A line of inside points lower than this is a threshold, a skirting or floor returns, not a sill (m).
_LOWEST_SILL_M = 0.3

#: Height of the slices in which a frame's or sill's line of inside points is followed (m).
_SLICE_M = 0.1


def box_mean(counts: np.ndarray, window_cells: int) -> np.ndarray:
    """Mean of a non-negative whole-number image (counts, masks) in a square window of
    `window_cells` (odd) cells around each cell, edges repeated outwards (float32).

    OpenCV's box filter (several times faster than scipy's here) keeps running sums, which leave
    float residues of either sign where a window has emptied; a true mean is a multiple of
    1 / window_cells**2, so anything below half of that is exactly 0 (an empty window must read
    as empty, or a zero reference density makes a hole in an opening's evidence)."""
    mean = cv2.blur(np.asarray(counts, dtype=np.float32), (window_cells, window_cells),
                    borderType=cv2.BORDER_REPLICATE)
    mean[mean < 0.5 / window_cells ** 2] = 0.0
    return mean


def open_rectangle(mask: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Binary opening of `mask` by a rows x cols rectangle (same result as
    ndimage.binary_opening with np.ones((rows, cols))), with OpenCV's erode / dilate (outside = 0)."""
    kernel = np.ones((rows, cols), np.uint8)
    # the dilation's anchor mirrors the erosion's for even sizes, so the opening stays in place
    anchor = (cols // 2 - (cols % 2 == 0), rows // 2 - (rows % 2 == 0))
    eroded = cv2.erode(mask.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.dilate(eroded, kernel, anchor=anchor, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def grow_mask(mask: np.ndarray, radius_cells: int) -> np.ndarray:
    """`mask` dilated by a square of 2 * radius_cells + 1 cells (outside = False)."""
    kernel = np.ones((2 * radius_cells + 1, 2 * radius_cells + 1), np.uint8)
    return cv2.dilate(mask.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


def median_count(counts: np.ndarray, zeros_left_out: int = 0) -> float:
    """np.median of non-negative whole-number counts, from their histogram (no sort), leaving out
    `zeros_left_out` of their zeros."""
    hist = np.bincount(counts.ravel())
    hist[0] -= zeros_left_out
    hist = np.cumsum(hist)
    n = int(hist[-1])
    lower = int(np.searchsorted(hist, (n - 1) // 2, side="right"))
    upper = int(np.searchsorted(hist, n // 2, side="right"))
    return (lower + upper) / 2


def face_density(counts: np.ndarray, window_cells: int) -> np.ndarray:
    """Mean points per cell in a square window of `window_cells` cells around each cell (float32)."""
    return box_mean(counts, window_cells)


def reference_density(counts: np.ndarray, occupied: np.ndarray, window_cells: int,
                      fallback: float) -> np.ndarray:
    """Local density of a face's solid parts: mean count of the occupied cells in a window of
    `window_cells` cells (normalised box filter), `fallback` where the window holds (almost) none
    or none of them holds a point."""
    total = box_mean(np.where(occupied, counts, np.float32(0)), window_cells)
    share = box_mean(occupied.view(np.uint8), window_cells)
    # a window whose occupied cells hold no point (they are occupied through the smoothing of points
    # just outside it) says nothing about the solid level either
    unknown = (share <= 0.05) | (total <= 0)
    np.maximum(share, np.float32(1e-6), out=share)
    np.divide(total, share, out=total)
    total[unknown] = fallback
    return total


def face_levels(raster: ElevationRaster) -> dict[str, dict[str, float]]:
    """Per face ("left", "right"): the share of cells with a point within 10 cm ("occupied_fraction"),
    and the mean and median points per such cell ("mean_level", "median_level").

    They depend on the raster only, so they are kept in raster.extra["face_levels"] for re-runs."""
    if "face_levels" in raster.extra:
        return raster.extra["face_levels"]
    cell = raster.grid.cell_m
    out = {}
    for name in ("left", "right"):
        counts = raster.faces[name]
        occupied = face_density(counts, max(3, int(round(0.1 / cell)) | 1)) > 0
        n_occupied = int(np.count_nonzero(occupied))
        # every cell holding a point is occupied: the cells left out hold zeros only
        out[name] = {"occupied_fraction": n_occupied / occupied.size,
                     "mean_level": float(counts.sum() / max(n_occupied, 1)),
                     "median_level": median_count(counts, occupied.size - n_occupied) if n_occupied else 0.0}
    raster.extra["face_levels"] = out
    return out


#: The OpeningParams that opening_evidence depends on (a re-run with only others changed reuses it).
EVIDENCE_PARAMS = ("reference_window_m", "min_points_per_window", "seen_min_fraction", "empty_fraction",
                   "occluder_margin_m")


def cached_opening_evidence(raster: ElevationRaster, params: OpeningParams,
                            covered_u: list[tuple[float, float]] = ()) -> tuple[np.ndarray, np.ndarray, dict]:
    """opening_evidence, reused from raster.extra["opening_evidence"] when it was last computed with
    the same EVIDENCE_PARAMS and covered_u (the rasters outlive a re-run of the openings stage).
    The evidence and emptiness images are shared: do not modify them."""
    key = (tuple(getattr(params, name) for name in EVIDENCE_PARAMS),
           tuple((float(a), float(b)) for a, b in covered_u))
    cached = raster.extra.get("opening_evidence")
    if cached is None or cached[0] != key:
        cached = (key, *opening_evidence(raster, params, covered_u))
        raster.extra["opening_evidence"] = cached
    return cached[1], cached[2], copy.deepcopy(cached[3])


def opening_evidence(raster: ElevationRaster, params: OpeningParams,
                     covered_u: list[tuple[float, float]] = ()) -> tuple[np.ndarray, np.ndarray, dict]:
    """Boolean (rows, cols) images of cells that look like an opening and of cells where every seen
    face is empty (the same before what stands before a one-sided wall's face and the abutting walls
    are taken out, and a recess added), and what was decided on the way: which faces count as seen,
    the smoothing windows and reference densities used.
    covered_u: u intervals (m) where another wall abuts or crosses this one: its faces are hidden
    there by that wall, which is no evidence of an opening."""
    cell = raster.grid.cell_m
    ref_window = max(3, int(round(params.reference_window_m / cell)) | 1)
    faces = {}
    for name, level in face_levels(raster).items():
        # window holding about `params.min_points_per_window` points on this face's solid parts
        window = int(np.clip(np.ceil(np.sqrt(params.min_points_per_window / max(level["mean_level"], 1e-6))),
                             3, 25)) | 1
        faces[name] = {"seen": level["occupied_fraction"] >= params.seen_min_fraction,
                       "occupied_fraction": level["occupied_fraction"], "window_cells": window,
                       "mean_level": level["mean_level"], "median_level": level["median_level"]}
    seen = [n for n in faces if faces[n]["seen"]]
    info = {"faces": faces, "seen_faces": seen, "reference_window_cells": ref_window}
    if not seen:
        nothing = np.zeros(raster.faces["left"].shape, dtype=bool)
        return nothing, nothing, info
    evidence = np.ones(raster.faces["left"].shape, dtype=bool)
    faces_empty = np.ones_like(evidence)
    floor_rows = int(np.ceil(_FLOOR_BAND_M / cell))
    inside = raster.faces["inside"].astype(np.float32)
    recess = np.zeros_like(evidence)
    for name in seen:
        counts = raster.faces[name].astype(np.float32)
        f = faces[name]
        density = face_density(counts, f["window_cells"])
        ref = reference_density(counts, density > 0, ref_window, f["mean_level"])
        empty = density < params.empty_fraction * ref
        evidence &= empty
        faces_empty &= empty
        if len(seen) == 2:
            # seen behind this face's plane where the face is missing: a recess (a door closed flush
            # with the other face, glass): no shadow shows what lies behind the face
            recess |= empty & (face_density(inside, f["window_cells"]) > 0)
        if len(seen) == 1:
            front = raster.faces[f"{name}_front"].astype(np.float32)
            front[:floor_rows] = 0
            # at least one point in the window (box_mean reads an empty window as exactly 0)
            occluded = face_density(front, f["window_cells"]) > 0
            grow = int(round(params.occluder_margin_m / cell))
            if grow > 0:
                occluded = grow_mask(occluded, grow)
            evidence &= ~occluded
    evidence |= recess
    for u0, u1 in covered_u:
        evidence[:, max(int(np.floor(u0 / cell)), 0):max(int(np.ceil(u1 / cell)), 0)] = False
    info["covered_u_m"] = [[round(a, 3), round(b, 3)] for a, b in covered_u]
    return evidence, faces_empty, info


def _edge_from_profile(profile: np.ndarray, edge: int, outward: int, cell_m: float,
                       span: int, max_gap_cells: int = 3, run_cells: int = 20) -> float | None:
    """Sub-cell position (m) of a step in a 1D count profile near cell boundary `edge`.

    The solid side lies in direction `outward` (+1: higher indices). Looking outward from `span`
    cells inside the edge, the solid run starts at the first occupied cell that has an occupied
    neighbour within `max_gap_cells` (a lone point is noise) and ends at the first gap longer than
    that (a junction, a corner, the next opening) or after `run_cells` cells. Its mean count per cell,
    empty cells between scan lines included, is the solid level; the summed count / level up to the
    end of the run is, on average, the number of solid cells, so the step lies that many cells
    before the run's end. The level is measured after the run's first cell (which holds the step),
    up to its last occupied cell: between two scan lines that is exact. Unlike a per-cell fill fraction this is unbiased when the scan lines are
    sparser than the cells. Returns None when no solid run is found."""
    n = len(profile)
    if outward > 0:
        lo = max(edge - span, 0)
        q = profile[lo:min(edge + span + run_cells, n)]
    else:
        hi = min(edge + span, n)
        q = profile[max(edge - span - run_cells, 0):hi][::-1]
    occupied = np.flatnonzero(q > 0)
    if len(occupied) < 2:
        return None
    gaps = np.diff(occupied) - 1
    starts = np.flatnonzero(gaps <= max_gap_cells)
    if len(starts) == 0 or occupied[starts[0]] >= 2 * span:
        return None
    first = starts[0]
    breaks = np.flatnonzero(gaps[first:] > max_gap_cells)
    last = occupied[first + breaks[0]] if len(breaks) else occupied[-1]
    k = occupied[first]
    end = min(last + 1, k + run_cells)
    # the first cell holds the step itself: the level is measured after it
    level = q[k + 1:end].sum() / (end - k - 1)
    # Scan lines `spacing` cells apart: the first line lies on average half a spacing beyond the
    # step, so the first occupied cell counts for at most (spacing + 1) / 2 cells (a fill fraction
    # <= 1 on a dense face). That cap also stops the reveal's points next to the face, which pile
    # up in the edge cell, from moving the edge; elsewhere a cap well above the level keeps a frame
    # or clutter line from moving it far.
    spacing = (end - k - 1) / max(np.count_nonzero(q[k + 1:end]), 1)
    filled = np.minimum(q[:end] / level, 4.0)
    filled[k] = min(filled[k], (spacing + 1) / 2)
    solid_cells = filled.sum()
    position = end - solid_cells
    return (lo + position) * cell_m if outward > 0 else (hi - position) * cell_m


def _reveal_position(profile: np.ndarray, edge: int, cell_m: float, min_points: float,
                     span: int, background: float = 0.0, contrast: float = 3.0) -> float | None:
    """Sub-cell position (m) of a reveal (a dense line in the wall-thickness band) near boundary `edge`:
    the count-weighted centre of the densest cell within `span` cells and its two neighbours.

    The line needs `min_points` points and its densest cell at least `contrast` times `background`
    (the band's mean count per cell inside the opening, where glass and frames leave sparse points),
    else None."""
    lo, hi = max(edge - span, 0), min(edge + span, len(profile))
    if hi <= lo:
        return None
    k = lo + int(np.argmax(profile[lo:hi]))
    a, b = max(k - 1, 0), min(k + 2, len(profile))
    weights = profile[a:b].astype(np.float64)
    if weights.sum() < min_points or profile[k] < contrast * background:
        return None
    return float(((np.arange(a, b) + 0.5) * weights).sum() / weights.sum() * cell_m)


def refine_rectangle(raster: ElevationRaster, seen: list[str], box: tuple[int, int, int, int],
                     min_reveal_points: float, search_cells: int = 6, shrink_cells: int = 0) -> dict:
    """Sub-cell edges (m) of the candidate `box` = (col0, col1, row0, row1) (cell bounds, exclusive end),
    searching `search_cells` cells either side of each edge (the candidate is blurred by smoothing).
    shrink_cells: how far (cells) the candidate may have shrunk away from a true edge because cells
    near an occluder were taken as no evidence; an edge without a face step (the face is hidden
    there) looks that much further for its reveal.

    Returns {"u0", "u1", "z0", "z1", "sources": which evidence set each edge ("reveal" / "face")}."""
    cell = raster.grid.cell_m
    c0, c1, r0, r1 = box
    inside = raster.faces["inside"]
    # inner part of the candidate, clear of the corners; whole-number sums, as float for the edges
    rm0, rm1 = r0 + (r1 - r0) // 5, r1 - (r1 - r0) // 5
    cm0, cm1 = c0 + (c1 - c0) // 5, c1 - (c1 - c0) // 5
    col_inside = inside[rm0:rm1].sum(axis=0, dtype=np.int64).astype(np.float64)
    col_face = sum(raster.faces[n][rm0:rm1].sum(axis=0, dtype=np.int64) for n in seen).astype(np.float64)
    row_inside = inside[:, cm0:cm1].sum(axis=1, dtype=np.int64).astype(np.float64)
    row_face = sum(raster.faces[n][:, cm0:cm1].sum(axis=1, dtype=np.int64) for n in seen).astype(np.float64)

    # sparse returns from glass and frames inside the opening, which a reveal must stand out from
    margin = search_cells
    col_background = float(col_inside[c0 + margin:c1 - margin].mean()) if c1 - c0 > 2 * margin else 0.0
    row_background = float(row_inside[r0 + margin:r1 - margin].mean()) if r1 - r0 > 2 * margin else 0.0
    out, sources = {}, {}
    for key, prof_in, prof_face, edge, outward in (
            ("u0", col_inside, col_face, c0, -1), ("u1", col_inside, col_face, c1, +1),
            ("z0", row_inside, row_face, r0, -1), ("z1", row_inside, row_face, r1, +1)):
        step = _edge_from_profile(prof_face, edge, outward, cell, search_cells)
        # a reveal is looked for next to the density step (it is the face's corner), so glass or
        # clutter further in is not taken
        near = edge if step is None else int(round(step / cell))
        background = col_background if key[0] == "u" else row_background
        pos = _reveal_position(prof_in, near, cell, min_reveal_points,
                               2 if step is not None else search_cells + shrink_cells, background)
        if pos is not None:
            out[key], sources[key] = pos, "reveal"
        elif step is not None:
            out[key], sources[key] = step, "face"
        else:
            out[key], sources[key] = edge * cell, "cell"
    if r0 == 0:
        out["z0"], sources["z0"] = 0.0, "floor"
    out["sources"] = sources
    return out


def split_at_steps(region: np.ndarray, row0: int, col0: int, step_cells: int,
                   min_cols: int) -> list[tuple[int, int, int, int, np.ndarray]]:
    """Split one connected empty region (boolean image of its bounding box, whose corner is cell
    (row0, col0)) into column ranges of constant vertical extent.

    An opening is a rectangle: its columns all start at the sill and end at the head. Where a
    window's empty cells merge with a neighbouring empty area (an unscanned stretch of the wall,
    a shadow reaching the floor or the ceiling), the region's bottom or top row jumps by more than
    `step_cells` between neighbouring columns; the region is cut there. Pieces narrower than
    `min_cols` columns are dropped. Returns [(row0, row1, col0, col1, piece mask), ...] in cell
    bounds of the elevation raster (exclusive ends), the mask cropped to the piece's box."""
    rows = np.arange(region.shape[0])[:, None]
    # a median over `min_cols` columns ignores a stray line of points (a frame, noise) in one column
    size = min_cols | 1         # odd: centred on the column
    bottom = ndimage.median_filter(np.where(region, rows, region.shape[0]).min(axis=0), size, mode="nearest")
    top = ndimage.median_filter(np.where(region, rows, -1).max(axis=0), size, mode="nearest")
    cuts = np.flatnonzero((np.abs(np.diff(bottom)) > step_cells) | (np.abs(np.diff(top)) > step_cells)) + 1
    out = []
    for a, b in zip([0, *cuts], [*cuts, region.shape[1]]):
        part = region[:, a:b]
        filled = np.flatnonzero(part.any(axis=1))
        if b - a < min_cols or len(filled) == 0:
            continue
        r0, r1 = int(filled[0]), int(filled[-1]) + 1
        out.append((row0 + r0, row0 + r1, col0 + a, col0 + b, part[r0:r1]))
    return out


#: Pieces of one empty region whose refined sills and heads agree this closely are one opening (m).
_PIECES_AGREE_M = 0.05


def agreeing_pieces(pieces: list[tuple[int, int, int, int, int]], edges: list[dict], cell_m: float,
                    min_width_m: float, agree_m: float = _PIECES_AGREE_M) -> list[list[int]]:
    """Groups (indices, in order along the wall) of the pieces split_at_steps cut an empty region
    into that are one opening. pieces: (region label, row0, row1, col0, col1) in the order given by
    split_at_steps; edges: each piece's refine_rectangle result.

    A cut follows a jump of the region's raw bottom or top row, but a stray point before the face
    near a head, or sill returns missing in a few columns, make such jumps inside one window: the
    pieces' refined sills and heads then agree within `agree_m` (m). Neighbouring pieces of one
    region less than `min_width_m` apart whose edges agree are one group; a piece narrower than
    `min_width_m` between two agreeing ones (the bite of the stray point) joins them. A piece
    reaching the floor whose head agrees with a neighbour that has a sill is that window's lower
    part hidden on both faces (a shadow below it): it joins the window (see merged_rows)."""
    groups: list[list[int]] = []
    pending: list[int] = []          # narrow pieces after the last group's last member

    def agree(a: dict, b: dict) -> bool:
        heads = abs(a["z1"] - b["z1"]) <= agree_m
        one_on_floor = (a["sources"]["z0"] == "floor") != (b["sources"]["z0"] == "floor")
        return heads and (abs(a["z0"] - b["z0"]) <= agree_m or one_on_floor)

    for i, (label, _, _, c0, c1) in enumerate(pieces):
        last = groups[-1] if groups else None
        if (last is not None and pieces[last[-1]][0] == label
                and (c0 - pieces[(pending or last)[-1]][4]) * cell_m < min_width_m):
            if agree(edges[last[0]], edges[i]):
                last.extend([*pending, i])
                pending = []
                continue
            if edges[i]["u1"] - edges[i]["u0"] < min_width_m:
                pending.append(i)
                continue
        groups.extend([k] for k in pending)
        pending = []
        groups.append([i])
    groups.extend([k] for k in pending)
    # a shadow below a window joins it only when the window's own pieces agree on its sill
    out = []
    for group in groups:
        sills = [edges[i]["z0"] for i in group if edges[i]["sources"]["z0"] != "floor"]
        on_floor = len(sills) < len(group)
        out.extend([[i] for i in group] if on_floor and sills and max(sills) - min(sills) > agree_m else [group])
    return sorted(out)


#: Widest gap (m) between two pieces of one window that can be a mullion's shadow or a stray
#: point's mask rather than the wall between two windows.
_MULLION_M = 0.15

#: Share of a band's cells empty on every seen face above which the band looks like the hole.
_HOLE_LIKE_FRACTION = 0.5


def join_split_windows(pieces: list[tuple], faces_empty: np.ndarray, cell_m: float, door_max_sill_m: float,
                       refine, agree_m: float = _PIECES_AGREE_M, max_gap_m: float = _MULLION_M
                       ) -> tuple[list[tuple], int]:
    """Neighbouring window candidates that are one window cut in two, joined: pieces = [(row0, row1,
    col0, col1, region, open faces, refine_rectangle edges)], refine(row0, row1, col0, col1, region)
    -> (open faces, edges) of a joined box. Returns (the pieces with the joined ones replaced, how
    many joins).

    On a thinly scanned far wall seen from one side a stray point before the face (its occluder
    margin), or a line of points on a frame, takes cells out of a window's evidence: the window
    comes out as two pieces side by side, or touching with one's head or sill cut lower. Two
    window pieces (bottoms above door_max_sill_m) are one when they are at most `max_gap_m` (m,
    narrower than a mullion) apart, the outer sides of the two were seen (as a reveal or a face's
    step) and they share their sill and head: each within `agree_m` (m), or,
    for at most one of them, the band between the two pieces' values over the piece that stops
    short looks like the hole (empty on every seen face in most of its cells, `faces_empty`) rather
    than wall; so must the gap between them. Wall between two windows is scanned, a hole is not."""
    def hole_like(z_lo: float, z_hi: float, u_lo: float, u_hi: float) -> bool:
        band = faces_empty[max(int(round(z_lo / cell_m)), 0):int(round(z_hi / cell_m)),
                           max(int(round(u_lo / cell_m)), 0):int(round(u_hi / cell_m))]
        return band.size == 0 or float(band.mean()) >= _HOLE_LIKE_FRACTION

    def same_window(a: dict, b: dict) -> bool:
        gap = b["u0"] - a["u1"]
        if not -agree_m <= gap <= max_gap_m or min(a["z0"], b["z0"]) <= door_max_sill_m:
            return False
        if a["sources"]["u0"] not in ("reveal", "face") or b["sources"]["u1"] not in ("reveal", "face"):
            return False        # the joined window's own sides must be seen, or it is no hole
        agreeing = 0
        for key, short in (("z0", max), ("z1", min)):
            if abs(a[key] - b[key]) <= agree_m:
                agreeing += 1
                continue
            # the piece that stops short: the higher sill, the lower head
            e = a if short(a[key], b[key]) == a[key] else b
            if not hole_like(min(a[key], b[key]), max(a[key], b[key]), e["u0"], e["u1"]):
                return False
        return agreeing >= 1 and (gap <= 0 or hole_like(max(a["z0"], b["z0"]), min(a["z1"], b["z1"]),
                                                          a["u1"], b["u0"]))

    out, joins = [], 0
    for piece in sorted(pieces, key=lambda p: p[6]["u0"]):
        if out and same_window(out[-1][6], piece[6]):
            a = out.pop()
            r0, r1, c0, c1 = min(a[0], piece[0]), max(a[1], piece[1]), a[2], max(a[3], piece[3])
            region = faces_empty[r0:r1, c0:c1].copy()
            for p in (a, piece):
                region[p[0] - r0:p[1] - r0, p[2] - c0:p[3] - c0] |= p[4]
            out.append((r0, r1, c0, c1, region, *refine(r0, r1, c0, c1, region)))
            joins += 1
            continue
        out.append(piece)
    return out, joins


def merged_rows(rows: list[tuple[int, int]], edges: list[dict]) -> tuple[int, int]:
    """Row bounds (row0, row1) of a group of agreeing pieces ((row0, row1) each, and their
    refine_rectangle edges): from the lowest bottom of the pieces with a sill when any has one (the
    parts reaching the floor are a shadow below that window), else of all, to the highest top."""
    sills = [r for r, e in zip(rows, edges) if e["sources"]["z0"] != "floor"] or rows
    return min(r0 for r0, _ in sills), max(r1 for _, r1 in rows)


def _slice_presence(counts: np.ndarray, slice_rows: int, slice_cols: int = 1) -> np.ndarray:
    """(row slices, column slices) boolean: each block of slice_rows x slice_cols cells holds a
    point (cells left over at the top and right are dropped)."""
    rows = counts.shape[0] // slice_rows * slice_rows
    cols = counts.shape[1] // slice_cols * slice_cols
    blocks = counts[:rows, :cols].reshape(rows // slice_rows, slice_rows, cols // slice_cols, slice_cols)
    return blocks.any(axis=(1, 3))


def _widest_gap(occupied: np.ndarray) -> int:
    """Longest run of False in a 1D boolean array, the runs at both ends included (cells)."""
    idx = np.flatnonzero(occupied)
    if len(idx) == 0:
        return len(occupied)
    return int(max(idx[0], len(occupied) - 1 - idx[-1], (np.diff(idx) - 1).max(initial=0)))


def door_frames(raster: ElevationRaster, min_width_m: float = 0.4, max_width_m: float = 1.8,
                jamb_band_m: tuple[float, float] = (1.0, 1.8), head_band_m: tuple[float, float] = (1.8, 2.6),
                slice_m: float = _SLICE_M, min_line_fraction: float = 0.7, max_face_fraction: float = 0.1,
                min_line_points: float = 8.0, line_contrast: float = 3.0, max_hidden_m: float = 0.8) -> list[dict]:
    """Doorways outlined by their frame inside the wall's thickness, found from the frame alone.

    A door seen through, or a closed leaf set back in its frame, leaves a face of the wall empty
    over the doorway while the frame (the jambs, the head) stands in the "inside" band.
    - A jamb is a column line of inside points (one column either side pooled) holding points in
      `min_line_fraction` of the `slice_m` (m) slices of `jamb_band_m` (m above the storey floor: a
      band every door's jambs span, above desks), and `line_contrast` times the median count of
      the columns within 1 m (a reveal spans the wall's depth; a leaf or glass behind the face
      does not pile up like that).
    - Two neighbouring jambs `min_width_m` .. `max_width_m` (m) apart are a doorway when a row of
      `head_band_m` between them holds inside points with no gap wider than two slices and
      `line_contrast` times the median row below it (the head); one face at least holds points
      in at most `max_face_fraction` of the slice_m x slice_m cells between them from the floor
      up to the head, and `min_line_points` within 1 m beside the jambs (it was scanned there; a
      leaf closed flush with the other face fills that one); the part below the jambs was seen
      empty, or what stands before it (a desk) rises at most `max_hidden_m` (m, below window
      sills) and both jambs run down to it (`_hidden_sill`: a window whose sill may be hidden
      stays a window); and each jamb and the head hold at least `min_line_points` points
      (mullions seen through glass hold a few).

    Returns one record per pair of neighbouring jambs: {"u_start_m", "width_m"} (m, between the
    jambs' outer lines, the reveals, at their cells' centres; frame and leaf details lie inside
    them) and either "reason" (why it is no doorway) or "height_m" (floor to the head's
    underside: its row's centre), "jamb_points", "head_points", "hidden_below_m" (how high
    something stands before its lower part, 0 when nothing does), "jambs_to_floor" (how many
    jambs were seen down to the floor behind it), "one_jamb_to_floor" (only one was, see
    _hidden_sill) and "inside_below_fraction" (the share of cells between the jambs under the jamb
    band holding inside points within 10 cm)."""
    cell = raster.grid.cell_m
    step = max(1, int(round(slice_m / cell)))
    inside = raster.faces["inside"]
    pooled = inside.copy()
    pooled[:, 1:] += inside[:, :-1]
    pooled[:, :-1] += inside[:, 1:]
    rows = slice(int(jamb_band_m[0] / cell), int(np.ceil(jamb_band_m[1] / cell)))
    jamb_strength = _slice_presence(pooled[rows], step).mean(axis=0)
    # a reveal spans the wall's depth, so face-on its points pile up in one column: a jamb stands
    # out from the columns around it (a leaf or glass seen behind the face does not)
    column_points = pooled[rows].sum(axis=0).astype(np.float64)
    around = ndimage.median_filter(column_points, size=max(3, int(round(1.0 / cell)) | 1), mode="constant")
    is_jamb = (jamb_strength >= min_line_fraction) & (column_points >= line_contrast * around)
    # a run of pooled columns is one column wider on each side than the line of points itself
    jambs = [(a + 1, b - 1) if b - a >= 3 else (a, b) for a, b in true_runs(is_jamb)]
    floor_rows = int(np.ceil(_FLOOR_BAND_M / cell))
    head_lo, head_hi = int(head_band_m[0] / cell), min(int(np.ceil(head_band_m[1] / cell)), inside.shape[0])
    out = []
    for (c0, left_end), (right_start, c1) in zip(jambs, jambs[1:]):
        # a reveal's points pile up in one cell: the line lies at the centre of the outermost cells
        record = {"u_start_m": round((c0 + 0.5) * cell, 3), "width_m": round((c1 - c0 - 1) * cell, 3)}
        out.append(record)
        if not min_width_m <= record["width_m"] <= max_width_m:
            record["reason"] = f"jambs not {min_width_m}-{max_width_m} m apart"
            continue
        # head: the lowest row (two rows pooled) of the head band whose inside points cross the doorway
        # with no gap over two slices (the points of a sparse scan's line may fall in every other
        # slice) and stand out from the rows of the doorway below it (a soffit spans the depth too)
        doorway = inside[rows.start:head_hi + 1, left_end:right_start]
        pooled_rows = doorway[:-1] + doorway[1:]
        row_points = pooled_rows.sum(axis=1)
        head_rows = np.arange(head_lo - 1 - rows.start, len(pooled_rows))
        is_head = np.array([_widest_gap(pooled_rows[k] > 0) <= 2 * step
                            and row_points[k] >= line_contrast * np.median(row_points[:k]) for k in head_rows], bool)
        if not is_head.any():
            record["reason"] = "no head line across the jambs"
            continue
        k = int(head_rows[np.argmax(is_head)])
        head_row = rows.start + k + int(doorway[k + 1].sum() > doorway[k].sum())   # the denser of the pair
        inner = slice(left_end + 1, right_start - 1)      # clear of the jambs' own returns on the faces
        if right_start - left_end - 2 < step or head_row - floor_rows < step:
            record["reason"] = "no room between the jambs"
            continue
        # a leaf closed flush with one face fills that face: the other shows the recess. A face
        # counts when it was scanned beside the doorway (a face never scanned is empty everywhere)
        beside = max(1, int(round(1.0 / cell)))
        faces_hit = min((_slice_presence(raster.faces[f][floor_rows:head_row, inner], step, step).mean()
                         for f in ("left", "right")
                         if raster.faces[f][:, max(c0 - beside, 0):c0].sum()
                         + raster.faces[f][:, c1:c1 + beside].sum() >= min_line_points), default=1.0)
        below = slice(floor_rows, rows.start)
        if faces_hit > max_face_fraction:
            record["reason"] = (f"no face scanned beside the jambs is empty between them (at least "
                                f"{faces_hit:.0%} of cells hold points)")
        elif (hidden := _hidden_sill(raster, (c0, left_end, right_start, c1), below, rows.start, step,
                                     max_hidden_m, min_line_points))[0] is not None:
            record["reason"] = hidden[0]
        else:
            jamb_points = (int(inside[rows, c0:left_end].sum()), int(inside[rows, right_start:c1].sum()))
            head_points = int(inside[head_row:head_row + 2, c0:c1].sum())
            if min(*jamb_points, head_points) < min_line_points:
                record["reason"] = (f"jambs / head hold {jamb_points[0]}, {jamb_points[1]} / {head_points} points "
                                    f"(each needs {min_line_points:g})")
            else:
                # inside points filling the part below the jamb band between the jambs: a surface
                # there (the wall below a sill inside the thickness assumed) makes any column a line
                below_inside = face_density(inside[below, inner], max(3, int(round(0.1 / cell)) | 1)) > 0
                record.update(height_m=round((head_row + 0.5) * cell, 3), jamb_points=sum(jamb_points),
                              head_points=head_points, hidden_below_m=round(hidden[1], 3),
                              one_jamb_to_floor=hidden[2] == 1, jambs_to_floor=hidden[2],
                              inside_below_fraction=round(float(below_inside.mean()) if below_inside.size else 0.0, 3))
    return out


def _hidden_sill(raster: ElevationRaster, cols: tuple[int, int, int, int], below: slice, jamb_row: int,
                 step: int, max_hidden_m: float, min_line_points: float) -> tuple[str | None, float, int]:
    """Whether a door frame's lower part (rows `below`, under the jamb band that starts at row
    `jamb_row`) may hide a window's sill: (why, or None when it cannot; how high (m) something
    stands before it, 0 when nothing does; how many jambs were seen down to the floor behind it).
    cols: (c0, left_end, right_start, c1), the jambs' column runs (exclusive ends).

    It cannot when nothing stands in the front bands before the part between the jambs, or when
    that (a desk) rises at most `max_hidden_m` (m, below window sills) and each jamb's line of
    inside points runs on unbroken from the jamb band down to within `step` cells (a slice) of
    what stands before it: a window's jambs end at its sill. Within that slice a sill and the
    occluder's edge (its mixed returns) look alike: the door is then assumed, and says so. Nor can
    it, however high that stands (an open leaf before the doorway), when both jambs' lines are seen
    unbroken from the floor band up to the jamb band: no sill interrupts them; or when one is (the
    leaf hides the other, on its hinge side) and no sill line (see sill_line) crosses between them:
    a window's sill would end both. The third value counts the jambs seen so (0 when nothing
    stands before the part between them: they were not looked at)."""
    c0, left_end, right_start, c1 = cols
    inside = raster.faces["inside"]
    jambs = (("left", (c0, left_end)), ("right", (right_start, c1)))
    front = raster.faces["left_front"][below] + raster.faces["right_front"][below]

    def top_row(a: int, b: int) -> int:
        """First row above what stands before columns a..b (below.start when nothing does)."""
        filled = np.flatnonzero(front[:, max(a, 0):b].any(axis=1))
        return below.start + (int(filled[-1]) + 1 if len(filled) else 0)

    top = top_row(left_end, right_start)
    if top == below.start:
        return None, 0.0, 0
    cell = raster.grid.cell_m
    to_floor = [_line_bottom(inside, a, b, below.start, jamb_row, step) - below.start <= step for _, (a, b) in jambs]
    if all(to_floor):
        return None, top * cell, 2
    if any(to_floor) and sill_line(inside, (left_end + 1, right_start - 1), (int(np.ceil(_LOWEST_SILL_M / cell)), jamb_row),
                                   below.start, step, min_line_points) is None:
        return None, top * cell, 1
    if top * cell > max_hidden_m:
        return (f"something stands before its lower part up to {top * cell:.2f} m (above {max_hidden_m:g} m): "
                "a hidden sill cannot be ruled out"), top * cell, sum(to_floor)
    for side, (a, b) in jambs:
        # the jamb may be hidden higher up by something standing before the jamb itself
        lowest_visible = max(top, top_row(a - 1, b + 1))
        end = _line_bottom(inside, a, b, lowest_visible, jamb_row, step)
        if end - lowest_visible > step:
            return (f"its {side} jamb ends at {end * cell:.2f} m, above what stands before it (up to "
                    f"{lowest_visible * cell:.2f} m): a window's sill there cannot be ruled out"), top * cell, sum(to_floor)
    return None, top * cell, sum(to_floor)


def _line_bottom(inside: np.ndarray, a: int, b: int, lowest: int, jamb_row: int, step: int) -> int:
    """Lowest row (not below `lowest`) of a jamb's line of inside points (columns a..b, one more
    either side) that runs unbroken (gaps of at most `step` rows) up to row `jamb_row`."""
    seen = np.r_[np.flatnonzero(inside[lowest:jamb_row, max(a - 1, 0):b + 1].any(axis=1)), jamb_row - lowest]
    breaks = np.flatnonzero(np.diff(seen) > step)
    return lowest + int(seen[breaks[-1] + 1] if len(breaks) else seen[0])


def sill_line(inside: np.ndarray, cols: tuple[int, int], rows: tuple[int, int], floor_row: int, step: int,
              min_line_points: float, max_below_fraction: float = 0.1, line_contrast: float = 3.0) -> int | None:
    """Row of a window's sill line across columns `cols` = (c0, c1) of the "inside" band, looked for
    in rows `rows` = (lowest, highest) (exclusive end), or None when there is none; floor_row: the
    first row above the floor's returns.

    A window's sill is a line of inside points across the opening (its top surface, seen from the
    room) with the wall solid below it: the part under the line holds (almost) no inside points.
    A doorway has no such line: the floor runs on through it and its jambs run down to the floor.
    The line is the lowest row (two rows pooled) of the inner columns (a fifth of the width in from
    each side, clear of the jambs) whose points cross them with no gap wider than two `step`-cell
    slices and hold `min_line_points` and `line_contrast` times the median of the (pooled) rows of
    the two slices above it (a sill stands out from the glass over it; a leaf set back in its
    frame is a surface, not a line); under it, down to floor_row, the candidate's columns (the
    jambs' lines with them) hold per row at most `max_below_fraction` of the line's points per
    row (noise, a mixed pixel now and then)."""
    c0, c1 = cols
    lowest, highest = rows
    width = c1 - c0
    inner = inside[:, c0 + width // 5:c1 - width // 5]
    if inner.shape[1] < 2 or highest - lowest < 2:
        return None
    # pooled pairs of rows from `lowest` up to the top (the slices above a line are looked at too)
    pooled = inner[lowest:-1] + inner[lowest + 1:]
    points = pooled.sum(axis=1)
    for k in np.flatnonzero(points[:highest - lowest - 1] >= min_line_points):
        if (_widest_gap(pooled[k] > 0) > 2 * step
                or points[k] < line_contrast * np.median(points[k + 2:k + 2 + 2 * step])):
            continue
        below = inside[floor_row:lowest + k, max(c0 - 1, 0):c1 + 1].sum() / max(lowest + k - floor_row, 1)
        if below <= max_below_fraction * points[k] / 2:
            return lowest + k + int(inner[lowest + k + 1].sum() > inner[lowest + k].sum())
    return None


def _window_sill(raster: ElevationRaster, edges: dict, params: OpeningParams) -> tuple[int, float] | None:
    """(row, height in m) of the sill line (see sill_line) of a candidate reaching the floor whose
    refined edges are `edges` (refine_rectangle), between _LOWEST_SILL_M and min_height_m under
    its head; None when it has none (a door)."""
    cell = raster.grid.cell_m
    inside = raster.faces["inside"]
    c0, c1 = int(round(edges["u0"] / cell)), int(round(edges["u1"] / cell))
    lowest = int(np.ceil(_LOWEST_SILL_M / cell))
    highest = min(int((edges["z1"] - params.min_height_m) / cell), inside.shape[0])
    row = sill_line(inside, (c0, c1), (lowest, highest), int(np.ceil(_FLOOR_BAND_M / cell)),
                    max(1, int(round(_SLICE_M / cell))), params.min_reveal_points)
    if row is None:
        return None
    profile = inside[:, c0 + (c1 - c0) // 5:c1 - (c1 - c0) // 5].sum(axis=1, dtype=np.int64)
    return row, _reveal_position(profile, row, cell, params.min_reveal_points, 2) or (row + 0.5) * cell


def detect_openings(raster: ElevationRaster, wall: Wall, params: OpeningParams = OpeningParams(),
                    covered_u: list[tuple[float, float]] = ()) -> tuple[list[Opening], dict]:
    """Openings of one wall from its elevation raster; covered_u: u intervals (m) hidden by abutting
    walls (see junction_intervals).

    Returns (openings, diagnostics) where diagnostics holds the thresholds used, the seen faces and
    "rejected": [{"u_start_m", "width_m", "sill_m", "height_m", "reason"}]. Openings come in order
    along the wall, their ids from their position (see opening_id); sill_m is measured from the
    storey elevation.
    """
    cell = raster.grid.cell_m
    evidence, faces_empty, info = cached_opening_evidence(raster, params, covered_u)
    diag = {"thresholds": {"empty_fraction": params.empty_fraction, "min_width_m": params.min_width_m,
                           "max_width_m": params.max_width_m, "min_height_m": params.min_height_m,
                           "door_max_sill_m": params.door_max_sill_m,
                           "door_min_height_m": params.door_min_height_m,
                           "min_edge_distance_m": params.min_edge_distance_m,
                           "occluder_max_fraction": params.occluder_max_fraction,
                           "min_reveal_edges_one_sided": params.min_reveal_edges_one_sided,
                           "min_inside_points_per_m": params.min_inside_points_per_m},
            **info, "rejected": [], "candidates": 0}
    if not info["seen_faces"]:
        diag["note"] = "no face of this wall was scanned: openings cannot be found from empty faces, only doors from their frames"
    # drop slivers narrower than half the smallest opening, then fill specks of noise inside openings
    kw = max(1, int(params.min_width_m / 2 / cell))
    kh = max(1, int(params.min_height_m / 2 / cell))
    mask = open_rectangle(evidence, kh, kw)
    # most walls have no empty stretch at all: nothing to label
    labels, n = ndimage.label(mask) if mask.any() else (None, 0)
    diag["candidates"] = int(n)
    candidates = []
    length = raster.grid.cols * cell
    top = raster.grid.rows * cell
    pieces = [(k, *piece) for k, sl in enumerate(ndimage.find_objects(labels) if n else [])
              for piece in split_at_steps(labels[sl] == k + 1, sl[0].start, sl[1].start, kh, kw)]
    diag["pieces"] = len(pieces)
    search = max((info["faces"][f]["window_cells"] for f in info["seen_faces"]), default=3) // 2 + 3
    shrink = int(round(params.occluder_margin_m / cell)) if len(info["seen_faces"]) == 1 else 0

    def refine(r0: int, r1: int, c0: int, c1: int, region: np.ndarray) -> tuple[list[str], dict]:
        open_faces = _open_faces(raster, info, (c0, c1, r0, r1), region)
        return open_faces, refine_rectangle(raster, open_faces, (c0, c1, r0, r1), params.min_reveal_points,
                                            search, shrink)

    refined = [refine(*piece[1:]) for piece in pieces]
    merged = []
    for group in agreeing_pieces([p[:5] for p in pieces], [e for _, e in refined], cell, params.min_width_m):
        if len(group) == 1:
            merged.append((*pieces[group[0]][1:], *refined[group[0]]))
            continue
        k = pieces[group[0]][0]
        r0, r1 = merged_rows([pieces[i][1:3] for i in group], [refined[i][1] for i in group])
        c0, c1 = pieces[group[0]][3], pieces[group[-1]][4]
        region = labels[r0:r1, c0:c1] == k + 1
        merged.append((r0, r1, c0, c1, region, *refine(r0, r1, c0, c1, region)))
    diag["merged_pieces"] = len(pieces) - len(merged)
    merged, diag["joined_pieces"] = join_split_windows(merged, faces_empty, cell, params.door_max_sill_m, refine)
    for r0, r1, c0, c1, region, open_faces, e in merged:
        if (e["z0"] <= params.door_max_sill_m and e["z1"] >= params.door_min_height_m
                and (sill := _window_sill(raster, e, params)) is not None):
            # a window over a shadow reaching the floor (a desk before the wall below it)
            row, z = sill
            region, r0 = region[max(row - r0, 0):], max(row, r0)
            e = {**e, "z0": z, "sources": {**e["sources"], "z0": "reveal"}}
        u0, u1, z0, z1 = e["u0"], e["u1"], e["z0"], e["z1"]
        record = {"u_start_m": round(u0, 4), "width_m": round(u1 - u0, 4), "sill_m": round(z0, 4),
                  "height_m": round(z1 - z0, 4), "sources": e["sources"]}
        record["inside_points_per_m"] = round(inside_points_per_m(raster, u0, u1, z0, z1), 2)
        looked_into = record["inside_points_per_m"] >= params.min_inside_points_per_m
        fill = float(region.mean())
        reason = None
        if u1 - u0 < params.min_width_m:
            reason = f"narrower than {params.min_width_m} m"
        elif u1 - u0 > params.max_width_m:
            reason = f"wider than {params.max_width_m} m"
        elif z1 - z0 < params.min_height_m:
            reason = f"lower than {params.min_height_m} m"
        elif u0 < params.min_edge_distance_m or u1 > length - params.min_edge_distance_m:
            reason = f"closer than {params.min_edge_distance_m} m to the wall's end"
        elif z1 > top - 0.02:
            reason = "reaches the top of the wall"
        elif fill < 0.7:
            reason = f"not rectangular (fills {fill:.0%} of its bounding box)"
        door = z0 <= params.door_max_sill_m
        if reason is None and door and z1 - z0 < params.door_min_height_m:
            reason = f"at floor level but lower than a door ({params.door_min_height_m} m)"
        occluded = _occluded_fraction(raster, open_faces, (c0, c1, r0, r1))
        record["occluded_fraction"] = round(occluded, 3)
        reveal_edges = sum(s == "reveal" for s in e["sources"].values())
        record["reveal_edges"] = reveal_edges
        if reason is None and occluded > params.occluder_max_fraction:
            reason = f"something stands in front of it ({occluded:.0%} covered): a shadow"
        if (reason is None and len(info["seen_faces"]) == 1
                and reveal_edges < params.min_reveal_edges_one_sided and (door or not looked_into)):
            reason = (f"one-sided wall and only {reveal_edges} edge(s) seen as reveal/sill/head "
                      f"(needs {params.min_reveal_edges_one_sided}), "
                      + ("at floor level" if door else f"{record['inside_points_per_m']:g} points per metre of "
                         f"its outline inside the wall (a window needs {params.min_inside_points_per_m:g})")
                      + ": a shadow")
        # a face hidden by something standing before it is no evidence: the other face alone is
        # then as weak as a one-sided wall's, so the scan must have looked into the wall there
        hidden = [f for f in open_faces if len(info["seen_faces"]) == 2 and reveal_edges == 0
                  and _occluded_fraction(raster, [f], (c0, c1, r0, r1)) > params.occluder_max_fraction]
        if reason is None and hidden and not looked_into:
            reason = (f"its {hidden[0]} face hidden by something before it, no edge seen as reveal and "
                      f"{record['inside_points_per_m']:g} points per metre of its outline inside the wall "
                      f"(needs {params.min_inside_points_per_m:g}): a shadow")
        # two empty faces with (almost) nothing seen inside the wall: a hole must show its outline
        if (reason is None and len(open_faces) == 2 and reveal_edges == 0
                and record["inside_points_per_m"] < params.min_inside_points_per_m / 2):
            outline = min(outline_seen_fraction(raster, f, u0, u1, z0, z1, door) for f in open_faces)
            record["outline_seen_fraction"] = round(outline, 3)
            if outline < params.min_outline_seen_fraction:
                reason = (f"no edge seen as reveal, {record['inside_points_per_m']:g} points per metre of its "
                          f"outline inside the wall and a face seen around it in only {outline:.0%} of some "
                          f"side's ring (needs {params.min_outline_seen_fraction:.0%}): two shadows meeting")
        if reason is None and not door and reveal_edges == 0:
            inner, ring = inside_surface_fraction(raster, u0, u1, z0, z1)
            record["inside_surface_fraction"] = [round(inner, 3), round(ring, 3)]
            if min(inner, ring) > params.max_inside_surface_fraction:
                reason = (f"no edge seen as reveal and points inside the wall over {inner:.0%} of it and "
                          f"{ring:.0%} around it (at most {params.max_inside_surface_fraction:.0%} for glass, "
                          "a leaf ends at its outline): the wall's own surface")
        if reason is not None:
            diag["rejected"].append({**record, "reason": reason})
            continue
        two_faces = len(info["seen_faces"]) == 2
        confidence = min(1.0, 0.4 + 0.15 * reveal_edges + (0.2 if two_faces else 0.0)) * (1 - occluded)
        candidates.append((confidence, record, door, e, int(raster.faces["inside"][r0:r1, c0:c1][region].sum())))
    diag["frames"] = door_frames(raster, params.min_width_m, params.frame_max_width_m,
                                 min_line_points=params.min_reveal_points, max_hidden_m=params.frame_max_hidden_m)
    for frame in diag["frames"]:
        if "reason" in frame:
            continue
        u0, u1 = frame["u_start_m"], frame["u_start_m"] + frame["width_m"]
        if u0 < params.min_edge_distance_m or u1 > length - params.min_edge_distance_m:
            frame["reason"] = f"closer than {params.min_edge_distance_m} m to the wall's end"
        elif any(a < u1 and u0 < b for a, b in covered_u):
            frame["reason"] = "where another wall abuts this one"
        elif frame["hidden_below_m"] and (sill := _seen_sill(
                candidates, u0, u1, params.door_max_sill_m,
                frame["jambs_to_floor"] == 2 and frame["inside_below_fraction"] <= params.max_inside_surface_fraction)):
            frame["reason"] = (f"a window's sill is seen at {sill:.2f} m, above what stands before its lower "
                               f"part (up to {frame['hidden_below_m']:.2f} m)")
        else:
            record = {"u_start_m": round(u0, 4), "width_m": round(u1 - u0, 4), "sill_m": 0.0,
                      "height_m": frame["height_m"], "occluded_fraction": 0.0, "reveal_edges": 3, "frame": True,
                      "hidden_below_m": frame["hidden_below_m"], "one_jamb_to_floor": frame["one_jamb_to_floor"],
                      "jambs_to_floor": frame["jambs_to_floor"]}
            edges = {"u0": u0, "u1": u1, "z0": 0.0, "z1": frame["height_m"],
                     "sources": {"u0": "reveal", "u1": "reveal", "z0": "floor", "z1": "reveal"}}
            confidence = min(1.0, 0.85 + (0.2 if len(info["seen_faces"]) == 2 else 0.0))
            candidates.append((confidence, record, True, edges, frame["jamb_points"] + frame["head_points"]))
    # overlapping candidates: keep the more confident one; of equal ones a door's frame whose jambs
    # run down to the floor behind what stands before it first (no window's sill ends them), any
    # door's frame before a window whose bottom edge was not seen (an empty face above a hidden
    # lower part)
    candidates.sort(key=lambda c: (-c[0], -1 if c[1].get("jambs_to_floor") == 2 else 1 if c[1].get("frame")
                                   else 2 if not c[2] and c[3]["sources"]["z0"] not in ("reveal", "face") else 0))
    kept = []
    for cand in candidates:
        r = cand[1]
        if any(r["u_start_m"] < o[1]["u_start_m"] + o[1]["width_m"] and o[1]["u_start_m"] < r["u_start_m"] + r["width_m"]
               and r["sill_m"] < o[1]["sill_m"] + o[1]["height_m"] and o[1]["sill_m"] < r["sill_m"] + r["height_m"]
               for o in kept):
            diag["rejected"].append({**r, "reason": "overlaps a more confident opening"})
            continue
        kept.append(cand)
    # along the wall, lower first where two share a position (a window above a door): ids collide there
    kept.sort(key=lambda c: (c[1]["u_start_m"] + c[1]["width_m"] / 2, c[1]["sill_m"]))
    openings, taken = [], set()
    for confidence, r, door, e, support in kept:
        sill = 0.0 if door else r["sill_m"]
        height = r["height_m"] + (r["sill_m"] if door else 0.0)
        oid = opening_id(wall.id, r["u_start_m"] + r["width_m"] / 2, taken)
        taken.add(oid)
        openings.append(Opening(
            id=oid, wall_id=wall.id, kind="door" if door else "window",
            u_start_m=r["u_start_m"], width_m=r["width_m"], height_m=round(height, 4), sill_m=sill,
            confidence=round(confidence, 3), point_support=support,
            assumed=([] if len(info["seen_faces"]) == 2 else ["seen from one side only"])
            + (["found from its frame: sill taken at the floor"] if r.get("frame") else [])
            + ([f"no edge seen as a reveal: an opening from its empty faces and the {r['inside_points_per_m']:g} "
                "points per metre of its outline seen inside the wall"] if r["reveal_edges"] == 0 else [])
            + ([f"its lower part hidden up to {r['hidden_below_m']:.2f} m by something before it: a door, "
                "as its jambs run down to that"] if r.get("hidden_below_m") and not r.get("one_jamb_to_floor") else [])
            + ([f"its lower part hidden up to {r['hidden_below_m']:.2f} m by something before it (an open leaf): "
                "a door, as one jamb runs down to the floor and no sill line crosses it"]
               if r.get("one_jamb_to_floor") else [])))
    diag["accepted"] = [{"id": o.id, "sources": e["sources"], "reveal_edges": r["reveal_edges"],
                         "occluded_fraction": r["occluded_fraction"]} for o, (_, r, _, e, _) in zip(openings, kept)]
    return openings, diag


#: Points this far outside an opening's edges still lie on its reveals (the edges' uncertainty) (m).
_REVEAL_REACH_M = 0.06


def inside_points_per_m(raster: ElevationRaster, u0: float, u1: float, z0: float, z1: float) -> float:
    """Points inside the wall's thickness (the "inside" band) over an opening's rectangle u0..u1 x
    z0..z1 (m) grown by _REVEAL_REACH_M, per metre of its outline: a scan that looked into the
    opening saw its reveals, glass or frame there; a shadow on the faces shows nothing inside.
    The rows of the floor's and the ceiling's returns (_FLOOR_BAND_M at the bottom and the top of
    the raster) are left out: they lie beside the wall, not inside it."""
    cell = raster.grid.cell_m
    band = int(np.ceil(_FLOOR_BAND_M / cell))
    c0, c1 = max(int((u0 - _REVEAL_REACH_M) / cell), 0), int(np.ceil((u1 + _REVEAL_REACH_M) / cell))
    r0 = max(int((z0 - _REVEAL_REACH_M) / cell), band)
    r1 = min(int(np.ceil((z1 + _REVEAL_REACH_M) / cell)), raster.grid.rows - band)
    points = int(raster.faces["inside"][r0:r1, c0:c1].sum())
    return points / max(2 * (u1 - u0 + z1 - z0), 1e-6)


def inside_surface_fraction(raster: ElevationRaster, u0: float, u1: float, z0: float, z1: float,
                            ring_m: float = 0.3) -> tuple[float, float]:
    """Shares of cells holding a point of the "inside" band within 10 cm: over an opening's
    rectangle u0..u1 x z0..z1 (m) shrunk by _REVEAL_REACH_M (its reveals left out), and over the
    ring `ring_m` (m) wide around it beyond the reveals (within the raster). Glass leaves sparse
    returns inside; a leaf set back in its frame fills the rectangle and ends at its outline; the
    wall's own face lying inside the thickness assumed for it (a one-sided wall's default) fills
    both."""
    cell = raster.grid.cell_m
    occupied = face_density(raster.faces["inside"], max(3, int(round(0.1 / cell)) | 1)) > 0

    def box(grow_m: float) -> tuple[slice, slice]:
        return (slice(max(int(np.ceil((z0 - grow_m) / cell)), 0), max(int((z1 + grow_m) / cell), 0)),
                slice(max(int(np.ceil((u0 - grow_m) / cell)), 0), max(int((u1 + grow_m) / cell), 0)))

    inner = occupied[box(-_REVEAL_REACH_M)]
    near, outer = occupied[box(_REVEAL_REACH_M)], occupied[box(_REVEAL_REACH_M + ring_m)]
    ring_cells = outer.size - near.size
    ring = (int(outer.sum()) - int(near.sum())) / ring_cells if ring_cells > 0 else 0.0
    return (float(inner.mean()) if inner.size else 0.0), ring


def outline_seen_fraction(raster: ElevationRaster, face: str, u0: float, u1: float, z0: float, z1: float,
                          door: bool, ring_m: float = 0.15) -> float:
    """The least share, over the sides of an opening's rectangle u0..u1 x z0..z1 (m), of cells of
    `face` holding a point within 10 cm in a ring `ring_m` (m) wide beyond that side (past the
    edges' uncertainty, _REVEAL_REACH_M): beside both jambs (above the floor band), over the head
    and, for a window (not `door`), under the sill. A hole in the wall shows its outline on every
    face that was scanned around it; where two shadows (of things standing before either face)
    happen to overlap, at least one face stays empty past the overlap's edges. Sides lying
    outside the raster are left out (1.0 when none is left)."""
    cell = raster.grid.cell_m
    occupied = face_density(raster.faces[face], max(3, int(round(0.1 / cell)) | 1)) > 0
    rows, cols = occupied.shape

    def col(u: float) -> int:
        return int(np.clip(round(u / cell), 0, cols))

    def row(z: float) -> int:
        return int(np.clip(round(z / cell), 0, rows))

    gap = _REVEAL_REACH_M
    bottom = max(z0, _FLOOR_BAND_M) if door else z0
    sides = [occupied[row(bottom):row(z1), col(u0 - gap - ring_m):col(u0 - gap)],
             occupied[row(bottom):row(z1), col(u1 + gap):col(u1 + gap + ring_m)],
             occupied[row(z1 + gap):row(z1 + gap + ring_m), col(u0):col(u1)]]
    if not door:
        sides.append(occupied[row(z0 - gap - ring_m):row(z0 - gap), col(u0):col(u1)])
    return min((float(s.mean()) for s in sides if s.size), default=1.0)


def _seen_sill(candidates: list[tuple], u0: float, u1: float, door_max_sill_m: float,
               jambs_to_floor: bool = False) -> float | None:
    """The sill (m) of an empty-face window among `candidates` overlapping u0..u1 (m) whose bottom
    edge was seen (a sill line, or the face's step above the wall below it), else None. When the
    frame's jambs were both seen down to the floor with no surface between them inside the wall
    (`jambs_to_floor`) only a sill line inside the wall counts: a window's jambs end at its sill,
    and a face's step there is where something against that face ends."""
    sources = ("reveal",) if jambs_to_floor else ("reveal", "face")
    return next((r["sill_m"] for _, r, door, e, _ in candidates
                 if not door and r["sill_m"] > door_max_sill_m and e["sources"]["z0"] in sources
                 and r["u_start_m"] < u1 and u0 < r["u_start_m"] + r["width_m"]), None)


def opening_id(wall_id: str, u_centre_m: float, taken: set[str] = frozenset()) -> str:
    """Id of an opening of wall `wall_id` centred `u_centre_m` (m) along it: "<wall id>-O<dddd>", the
    centre in whole decimetres, so an opening that stays put keeps its id when others appear or
    disappear (user edits stay on the right element). When the id is in `taken` (two openings
    within one decimetre, a window above a door), "-2", "-3", ... is appended."""
    base = f"{wall_id}-O{max(int(round(u_centre_m * 10)), 0):04d}"
    oid, k = base, 2
    while oid in taken:
        oid, k = f"{base}-{k}", k + 1
    return oid


def _open_faces(raster: ElevationRaster, info: dict, box: tuple[int, int, int, int], region: np.ndarray) -> list[str]:
    """The seen faces that are missing over a candidate (cell bounds `box`, its cells `region`):
    all of them, except in a recess (a door closed flush with one face), where exactly one face
    holds points there at half the density it has beside the candidate (over its rows, half its
    width on each side) or more: only the other face has the opening's edges."""
    seen = info["seen_faces"]
    if len(seen) < 2:
        return seen
    c0, c1, r0, r1 = box
    reach = max((c1 - c0) // 2, 1)
    solid = []
    for f in seen:
        counts = raster.faces[f][r0:r1]
        beside = np.concatenate([counts[:, max(c0 - reach, 0):c0], counts[:, c1:c1 + reach]], axis=1)
        if beside.size and counts[:, c0:c1][region].mean() >= 0.5 * beside.mean() > 0:
            solid.append(f)
    return [f for f in seen if f not in solid] if len(solid) == 1 else seen


def _occluded_fraction(raster: ElevationRaster, seen: list[str], box: tuple[int, int, int, int]) -> float:
    """Share of the candidate's cells (above the floor band) with points in front of every seen face
    within 10 cm: something stands in front of it on all sides that were scanned."""
    c0, c1, r0, r1 = box
    cell = raster.grid.cell_m
    r0 = max(r0, int(np.ceil(_FLOOR_BAND_M / cell)))
    if r1 <= r0:
        return 0.0
    window = max(3, int(round(0.1 / cell)) | 1)
    covered = np.ones((r1 - r0, c1 - c0), dtype=bool)
    for name in seen:
        front = raster.faces[f"{name}_front"][r0:r1, c0:c1].astype(np.float32)
        covered &= face_density(front, window) > 0
    return float(covered.mean())


def detect_all_openings(rasters: dict[str, ElevationRaster], walls: list[Wall],
                        params: OpeningParams = OpeningParams(), report=None) -> tuple[list[Opening], dict]:
    """Openings of every wall that has a raster. report(fraction) is called per wall (may raise
    Cancelled). Returns (openings, {wall_id: diagnostics})."""
    openings, diagnostics = [], {}
    covered = junction_intervals(walls)
    for k, wall in enumerate(walls):
        raster = rasters.get(wall.id)
        if raster is None:
            diagnostics[wall.id] = {"note": "no elevation raster", "rejected": []}
            continue
        found, diag = detect_openings(raster, wall, params, covered[wall.id])
        openings.extend(found)
        diagnostics[wall.id] = diag
        if report is not None:
            report((k + 1) / len(walls))
    return openings, diagnostics


def junction_intervals(walls: list[Wall], margin_m: float = 0.02) -> dict[str, list[tuple[float, float]]]:
    """For each wall, the u intervals (m, along its axis) that other walls of its storey cover where
    they abut or cross it: the other wall's footprint (widened by `margin_m`) inside this wall's
    footprint widened by `margin_m`."""
    from cloud2ifc.engine.stages.spaces import wall_footprint
    out: dict[str, list[tuple[float, float]]] = {w.id: [] for w in walls}
    by_storey: dict[str, list[Wall]] = {}
    for w in walls:
        by_storey.setdefault(w.storey_id, []).append(w)
    for group in by_storey.values():
        feet = [wall_footprint(w).buffer(margin_m, join_style="mitre") for w in group]
        tree = shapely.STRtree(feet)
        for i, wall in enumerate(group):
            for j in tree.query(feet[i], predicate="intersects"):
                if j == i or abs(float(np.dot(group[j].direction, wall.direction))) > 0.97:
                    continue        # itself, or a collinear / parallel neighbour
                part = feet[i].intersection(feet[j])
                if part.is_empty:
                    continue
                xy = np.asarray(part.exterior.coords) - wall.start
                u = xy @ wall.direction
                out[wall.id].append((float(u.min()), float(u.max())))
    return out


def run(elevation_rasters: dict[str, ElevationRaster], walls: list[Wall], frame: ScanFrame, params: Params,
        ctx: StageContext) -> StageResult:
    """Doors and windows of the walls not rejected, from their elevation rasters only (never the
    points, so it re-runs fast; parameters `openings`, their point counts following the spacing
    preprocess measured, `frame.point_spacing_m`).

    Returns products {"openings": [Opening]}; diagnostics {wall id: thresholds, rejected candidates
    with their reasons}."""
    counts = scaled_counts(params.openings, ("min_points_per_window", "min_reveal_points",
                                            "min_inside_points_per_m"),
                           count_scale(frame.point_spacing_m))
    openings, diagnostics = detect_all_openings(elevation_rasters, [w for w in walls if w.status != "rejected"],
                                                counts, report=ctx.report)
    return StageResult({"openings": openings}, diagnostics, [])

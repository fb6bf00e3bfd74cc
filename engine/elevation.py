"""Per-wall elevation rasters: the points near each wall in the wall's own frame.

Frame of a wall: u along the axis from its start (m), d across it (m, positive on the side of
`Wall.normal`, the "left"), z up from its storey's elevation (m). Every point near a wall falls
into one band by its distance d from the axis (h = half the thickness):

    "inside"       |d| <  h - inside_margin           (reveals, window frames and glass)
    "left"/"right"  h - inside_margin <= |d| <= h + face_margin     (the two faces)
    "left_front"/"right_front"  up to front_depth further out       (occluders, points beyond openings)

Points are assigned to walls in one vectorised pass per chunk: a plan label raster (one image
per storey) holds, for every plan cell, the wall whose surface is nearest (within the face margin
plus `front_depth_m`). Counts are accumulated with one
np.bincount per group of walls, so rasters add up across chunks.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from engine.model import Storey, Wall
from engine.rasters import ElevationRaster, Grid

#: Band names, in the order of their codes in the accumulated rasters.
BANDS = ("left", "right", "inside", "left_front", "right_front")

#: Largest number of raster cells counted by one np.bincount (bounds the temporary memory).
_MAX_CELLS_PER_BINCOUNT = 8_000_000


@dataclass
class WallFrames:
    """Per-wall constants as arrays (index = position in the walls list), for vectorised transforms."""

    start: np.ndarray          # (W, 2) float64 axis start
    direction: np.ndarray      # (W, 2) float64 unit vector along the axis
    normal: np.ndarray         # (W, 2) float64 unit vector to the left
    half_thickness: np.ndarray  # (W,) float64
    z0: np.ndarray             # (W,) float64 storey elevation (z = 0 of the elevation)
    rows: np.ndarray           # (W,) int64 raster rows (z)
    cols: np.ndarray           # (W,) int64 raster columns (u)
    offset: np.ndarray         # (W + 1,) int64 start of each wall's cells in the flat accumulator


def wall_frames(walls: list[Wall], storey_elevation_m: dict[str, float], cell_m: float) -> WallFrames:
    """The frames and raster sizes of `walls`; `storey_elevation_m` maps storey id -> elevation (m).
    A wall whose storey is unknown uses its own base_z as z = 0."""
    start = np.array([w.start for w in walls], dtype=np.float64).reshape(-1, 2)
    direction = np.array([w.direction for w in walls], dtype=np.float64).reshape(-1, 2)
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    half = np.array([w.thickness / 2 for w in walls], dtype=np.float64)
    z0 = np.array([storey_elevation_m.get(w.storey_id, w.base_z) for w in walls], dtype=np.float64)
    top = np.array([w.base_z + w.height for w in walls], dtype=np.float64) - z0
    rows = np.maximum(np.ceil(top / cell_m), 1).astype(np.int64)
    cols = np.maximum(np.ceil(np.array([w.length for w in walls]) / cell_m), 1).astype(np.int64)
    offset = np.concatenate([[0], np.cumsum(rows * cols * len(BANDS))]).astype(np.int64)
    return WallFrames(start, direction, normal, half, z0, rows, cols, offset)


def wall_label_raster(walls: list[Wall], storey_ids: list[str], cell_m: float = 0.05,
                      face_margin_m: float = 0.08, front_depth_m: float = 0.8) -> tuple[Grid, np.ndarray]:
    """Plan label images that assign plan cells to walls.

    Returns (grid, labels) with labels (len(storey_ids), rows, cols) int32: 0 = no wall, k = walls[k-1].
    Each cell goes to the wall of its storey whose surface is nearest (distance to the axis segment
    minus half the thickness), when that is at most `face_margin_m` + `front_depth_m` (m) plus one
    cell. Nearest-surface wins where footprints overlap, so at a T-junction the through wall keeps
    its faces and the abutting wall keeps its own.
    """
    reach = face_margin_m + front_depth_m + cell_m
    ends = np.array([[w.start, w.end] for w in walls], dtype=np.float64).reshape(-1, 2)
    half = max((w.thickness for w in walls), default=0.0) / 2
    lo, hi = ends.min(axis=0) - half - reach, ends.max(axis=0) + half + reach
    grid = Grid.covering(lo[0], lo[1], hi[0], hi[1], cell_m)
    labels = np.zeros((len(storey_ids), grid.rows, grid.cols), dtype=np.int32)
    nearest = np.full(labels.shape, np.inf, dtype=np.float32)
    layer_of = {sid: i for i, sid in enumerate(storey_ids)}
    for k, wall in enumerate(walls):
        if wall.storey_id not in layer_of:
            continue
        layer = layer_of[wall.storey_id]
        a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
        r = wall.thickness / 2 + reach
        c0, r0 = np.floor((np.minimum(a, b) - r - [grid.x0, grid.y0]) / cell_m).astype(int)
        c1, r1 = np.ceil((np.maximum(a, b) + r - [grid.x0, grid.y0]) / cell_m).astype(int)
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, grid.cols), min(r1, grid.rows)
        xs, ys = grid.centres(np.arange(r0, r1)[:, None], np.arange(c0, c1)[None, :])
        length = max(wall.length, 1e-9)
        t = np.clip(((xs - a[0]) * wall.direction[0] + (ys - a[1]) * wall.direction[1]) / length, 0, 1)
        surface = np.hypot(xs - (a[0] + t * (b[0] - a[0])), ys - (a[1] + t * (b[1] - a[1]))) - wall.thickness / 2
        best = nearest[layer, r0:r1, c0:c1]
        win = (surface < best) & (surface <= reach)
        best[win] = surface[win]
        labels[layer, r0:r1, c0:c1][win] = k + 1
    return grid, labels


def point_bands(xyz: np.ndarray, frames: WallFrames, grid: Grid, labels: np.ndarray,
                storey_elevations_m: np.ndarray, cell_m: float, face_margin_m: float,
                inside_margin_m: float, front_depth_m: float) -> np.ndarray:
    """Flat accumulator indices (int64) of the points of `xyz` that fall in some wall's raster.

    storey_elevations_m: elevation of each label layer (ascending); a point belongs to the highest
    storey whose elevation minus 5 cm is below it. Index = offset[wall] + band * rows * cols
    + row * cols + col, with band codes in the order of BANDS.
    """
    z = xyz[:, 2]
    floor_tolerance_m = 0.05   # floor points measured slightly below the floor's top
    layer = np.searchsorted(storey_elevations_m - floor_tolerance_m, z, side="right") - 1
    flat_cell, inside_grid = grid.cell_index(xyz[:, 0], xyz[:, 1])
    keep = inside_grid & (layer >= 0)
    idx = np.flatnonzero(keep)
    label = labels.reshape(-1)[layer[idx].astype(np.int64) * (grid.rows * grid.cols) + flat_cell[idx]]
    hit = label > 0
    idx, w = idx[hit], label[hit] - 1
    rel_x = xyz[idx, 0] - frames.start[w, 0]
    rel_y = xyz[idx, 1] - frames.start[w, 1]
    u = rel_x * frames.direction[w, 0] + rel_y * frames.direction[w, 1]
    d = rel_x * frames.normal[w, 0] + rel_y * frames.normal[w, 1]
    zr = xyz[idx, 2] - frames.z0[w]
    col = np.floor(u / cell_m).astype(np.int64)
    row = np.floor(zr / cell_m).astype(np.int64)
    h = frames.half_thickness[w]
    ad = np.abs(d)
    left = d > 0
    band = np.full(len(idx), -1, dtype=np.int64)
    band[ad <= h + face_margin_m + front_depth_m] = 3
    band[ad <= h + face_margin_m] = 0
    band[ad < h - inside_margin_m] = 2
    band[~left & (band == 0)] = 1
    band[~left & (band == 3)] = 4
    cols, rows = frames.cols[w], frames.rows[w]
    valid = (band >= 0) & (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    cells = rows * cols
    flat = frames.offset[w] + band * cells + row * cols + col
    return flat[valid]


def elevation_rasters(chunks: Iterable[np.ndarray], walls: list[Wall], storeys: list[Storey],
                      cell_m: float = 0.02, face_margin_m: float = 0.08, inside_margin_m: float = 0.02,
                      front_depth_m: float = 0.8, label_cell_m: float = 0.05,
                      report: Callable[[int], None] | None = None) -> dict[str, ElevationRaster]:
    """Elevation rasters of every wall from a stream of (n, 3) float32 point chunks (local frame).

    cell_m: raster pixel (m); face_margin_m: points up to this far outside a face count for it (m);
    inside_margin_m: points this close inside a face still count for the face (m); front_depth_m:
    depth of the "front" bands beyond each face (m); label_cell_m: plan label raster pixel (m).
    report(points_done) is called after each chunk (it may raise Cancelled).
    Returns {wall_id: ElevationRaster} with int32 count images in `faces` (keys BANDS).
    """
    if not walls:
        return {}
    order = sorted(storeys, key=lambda s: s.elevation)
    storey_ids = [s.id for s in order]
    frames = wall_frames(walls, {s.id: s.elevation for s in order}, cell_m)
    grid, labels = wall_label_raster(walls, storey_ids, label_cell_m, face_margin_m, front_depth_m)
    elevations = np.array([s.elevation for s in order], dtype=np.float64)
    total = int(frames.offset[-1])
    groups = _cell_groups(frames.offset)
    acc = np.zeros(total, dtype=np.int32)
    done = 0
    for chunk in chunks:
        flat = point_bands(chunk, frames, grid, labels, elevations, cell_m, face_margin_m,
                           inside_margin_m, front_depth_m)
        if len(groups) == 1:
            acc += np.bincount(flat, minlength=total).astype(np.int32)
        else:
            for a, b in groups:
                part = flat[(flat >= a) & (flat < b)] - a
                acc[a:b] += np.bincount(part, minlength=b - a).astype(np.int32)
        done += len(chunk)
        if report is not None:
            report(done)
    out = {}
    for k, wall in enumerate(walls):
        rows, cols = int(frames.rows[k]), int(frames.cols[k])
        images = acc[frames.offset[k]:frames.offset[k + 1]].reshape(len(BANDS), rows, cols)
        faces = {name: images[i].copy() for i, name in enumerate(BANDS)}
        both = faces["left"] + faces["right"]
        out[wall.id] = ElevationRaster(
            wall_id=wall.id, grid=Grid(0.0, 0.0, cell_m, rows, cols), faces=faces,
            u_profile=both.sum(axis=0), z_profile=both.sum(axis=1),
            extra={"length_m": wall.length, "thickness_m": wall.thickness,
                   "storey_elevation_m": float(frames.z0[k]), "face_margin_m": face_margin_m,
                   "inside_margin_m": inside_margin_m, "front_depth_m": front_depth_m,
                   "point_count": int(images.sum()),
                   "face_point_counts": {name: int(faces[name].sum()) for name in BANDS}})
    return out


def _cell_groups(offset: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous ranges of whole walls' cells, each at most _MAX_CELLS_PER_BINCOUNT (or one wall)."""
    groups, a = [], 0
    for k in range(1, len(offset)):
        if offset[k] - offset[a] > _MAX_CELLS_PER_BINCOUNT and k - 1 > a:
            groups.append((int(offset[a]), int(offset[k - 1])))
            a = k - 1
    groups.append((int(offset[a]), int(offset[-1])))
    return groups

"""Per-wall elevation rasters: the points near each wall in the wall's own frame.

Frame of a wall: u along the axis from its start (m), d across it (m, positive on the side of
`Wall.normal`, the "left"), z up from its storey's elevation (m). Every point near a wall falls
into one band by its distance d from the axis (h = half the thickness):

    "inside"       |d| <  h - inside_margin           (reveals, window frames and glass)
    "left"/"right"  h - inside_margin <= |d| <= h + face_margin     (the two faces)
    "left_front"/"right_front"  up to front_depth further out       (occluders, points beyond openings)

Points are assigned to walls in one vectorised float32 pass per chunk: the storey and z row first
(floors, ceilings and slabs drop out), then a plan label raster (one image per storey) that holds,
for every plan cell, the wall whose surface is nearest (within the face margin plus
`front_depth_m`), then the wall's own frame from per-wall affine coefficients. Counts of the flat
(wall, band, row, col) indices of many chunks are held (int32) and counted with one np.bincount
(per group of walls when a huge building's accumulator would make the temporary too large), so
rasters add up across chunks.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from cloud2ifc.engine.core.extent import extent_summary
from cloud2ifc.engine.core.memory import MemoryBudget, fit_cell
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.errors import NoBuildingError
from cloud2ifc.engine.model import PointCloud, Storey, Wall
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import StageResult
from cloud2ifc.engine.core.rasters import ElevationRaster, Grid, HeldCounts, add_counts
from cloud2ifc.engine.core.parallel import default_jobs, in_order

#: Band names, in the order of their codes in the accumulated rasters.
BANDS = ("left", "right", "inside", "left_front", "right_front")

#: Largest number of raster cells counted by one np.bincount (bounds the temporary memory).
_MAX_CELLS_PER_BINCOUNT = 8_000_000

#: Accumulator indices held before they are counted (4 bytes each: bounds the memory they take).
_MAX_HELD_INDICES = 32_000_000


@dataclass
class WallFrames:
    """Per-wall constants as arrays (index = position in the walls list), for vectorised transforms.

    The transform of a plan point (x, y) into a wall's frame is affine, so it is stored as float32
    coefficients: u = x * u_coef[k, 0] + y * u_coef[k, 1] + u_coef[k, 2] (d likewise with d_coef).
    Local coordinates stay within a few hundred metres, where float32 keeps better than 0.1 mm.
    """

    start: np.ndarray          # (W, 2) float64 axis start
    direction: np.ndarray      # (W, 2) float64 unit vector along the axis
    normal: np.ndarray         # (W, 2) float64 unit vector to the left
    half_thickness: np.ndarray  # (W,) float64
    z0: np.ndarray             # (W,) float64 storey elevation (z = 0 of the elevation)
    rows: np.ndarray           # (W,) int64 raster rows (z)
    cols: np.ndarray           # (W,) int64 raster columns (u)
    offset: np.ndarray         # (W + 1,) int64 start of each wall's cells in the flat accumulator
    layer: np.ndarray          # (W,) int64 index of the wall's storey in the label layers, -1 if unknown
    u_coef: np.ndarray = field(init=False)   # (3, W) float32 affine coefficients of u (x, y, 1)
    d_coef: np.ndarray = field(init=False)   # (3, W) float32 affine coefficients of d
    half_thickness32: np.ndarray = field(init=False)   # (W,) float32
    rows32: np.ndarray = field(init=False)   # (W,) int32
    cols32: np.ndarray = field(init=False)   # (W,) int32
    band_start: np.ndarray = field(init=False)   # (W * len(BANDS),) int64 start of each (wall, band) image

    def __post_init__(self) -> None:
        shift_u = -(self.start * self.direction).sum(axis=1)
        shift_d = -(self.start * self.normal).sum(axis=1)
        self.u_coef = np.ascontiguousarray(np.c_[self.direction, shift_u].T, dtype=np.float32)
        self.d_coef = np.ascontiguousarray(np.c_[self.normal, shift_d].T, dtype=np.float32)
        self.half_thickness32 = self.half_thickness.astype(np.float32)
        self.rows32, self.cols32 = self.rows.astype(np.int32), self.cols.astype(np.int32)
        cells = self.rows * self.cols
        self.band_start = (self.offset[:-1, None] + np.arange(len(BANDS)) * cells[:, None]).reshape(-1)


def wall_frames(walls: list[Wall], storey_elevation_m: dict[str, float], cell_m: float,
                storey_ids: list[str] = ()) -> WallFrames:
    """The frames and raster sizes of `walls`; `storey_elevation_m` maps storey id -> elevation (m),
    `storey_ids` lists the label layers (see wall_label_raster) in order.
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
    layer_of = {sid: i for i, sid in enumerate(storey_ids)}
    layer = np.array([layer_of.get(w.storey_id, -1) for w in walls], dtype=np.int64)
    return WallFrames(start, direction, normal, half, z0, rows, cols, offset, layer)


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

    storey_elevations_m: elevation of each label layer (ascending); a point belongs to every storey
    whose walls' rows (from its elevation up) reach it. Index = offset[wall] + band * rows * cols
    + row * cols + col, with band codes in the order of BANDS.

    The work is ordered so that the cheap tests (storey and z row, then the plan label) discard
    floors, ceilings and points far from walls before any per-wall transform is computed; all
    coordinate maths is float32.
    """
    inv_cell = np.float32(1.0 / cell_m)
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    elevations = np.asarray(storey_elevations_m, dtype=np.float32)
    # z row in the storey's frame; the highest wall of each storey bounds the rows worth keeping
    layer_rows = np.zeros(len(elevations), dtype=np.float32)
    known = frames.layer >= 0
    np.maximum.at(layer_rows, frames.layer[known], frames.rows[known])
    plan_inv = np.float32(1.0 / grid.cell_m)
    px = (x - np.float32(grid.x0)) * plan_inv
    py = (y - np.float32(grid.y0)) * plan_inv
    in_plan = (px >= 0) & (px < grid.cols) & (py >= 0) & (py < grid.rows)
    # a point counts for every storey whose walls' rows reach it: a split level's storey spans
    # heights of the storeys beside it (storeys one above the other never share a row)
    parts, walls_hit, rows_f = [], [], []
    for layer, elevation in enumerate(elevations):
        row_f = (z - elevation) * inv_cell
        idx = np.flatnonzero((row_f >= 0) & (row_f < layer_rows[layer]) & in_plan)
        # int32 indices: the label image (int32) itself is far smaller than 2**31 cells
        plan_cell = (py[idx].astype(np.int32) * np.int32(grid.cols) + px[idx].astype(np.int32)
                     + np.int32(layer * grid.rows * grid.cols))
        wall = labels.reshape(-1)[plan_cell] - 1
        hit = wall >= 0
        parts.append(idx[hit])
        walls_hit.append(wall[hit])
        rows_f.append(row_f[idx[hit]])
    if not parts:
        return np.zeros(0, dtype=np.int64)
    idx, wall, row_f = np.concatenate(parts), np.concatenate(walls_hit), np.concatenate(rows_f)
    # the wall's own frame: u along the axis, d across it (float32 affine coefficients; 1D tables
    # gathered with np.take are much faster than rows of a 2D table)
    xs, ys = x[idx], y[idx]
    u_f = (xs * frames.u_coef[0].take(wall) + ys * frames.u_coef[1].take(wall)
           + frames.u_coef[2].take(wall)) * inv_cell
    d = xs * frames.d_coef[0].take(wall) + ys * frames.d_coef[1].take(wall) + frames.d_coef[2].take(wall)
    # band by the distance beyond the face: 0 inside, 1 face, 2 front, 3 too far
    beyond = np.abs(d) - frames.half_thickness32.take(wall)
    step = ((beyond >= np.float32(-inside_margin_m)).view(np.int8)
            + (beyond > np.float32(face_margin_m)).view(np.int8)
            + (beyond > np.float32(face_margin_m + front_depth_m)).view(np.int8))
    band = _BAND_CODE.take(2 * step + (d <= 0).view(np.int8))
    cols = frames.cols32.take(wall)
    col = u_f.astype(np.int32)
    row = row_f.astype(np.int32)
    valid = (band >= 0) & (u_f >= 0) & (col < cols) & (row < frames.rows32.take(wall))
    # start of (wall, band) in the accumulator, then row-major cells
    flat = frames.band_start.take(wall * len(BANDS) + band) + (row * cols + col)
    return flat[valid]


#: Band code (index in BANDS, -1 = none) by 2 * step + (point on the right side).
_BAND_CODE = np.array([2, 2, 0, 1, 3, 4, -1, -1], dtype=np.int32)


def elevation_rasters(chunks: Iterable[np.ndarray], walls: list[Wall], storeys: list[Storey],
                      cell_m: float = 0.02, face_margin_m: float = 0.08, inside_margin_m: float = 0.02,
                      front_depth_m: float = 0.8, label_cell_m: float = 0.05,
                      report: Callable[[int], None] | None = None, threads: int = 0) -> dict[str, ElevationRaster]:
    """Elevation rasters of every wall from a stream of (n, 3) float32 point chunks (local frame).

    cell_m: raster pixel (m); face_margin_m: points up to this far outside a face count for it (m);
    inside_margin_m: points this close inside a face still count for the face (m); front_depth_m:
    depth of the "front" bands beyond each face (m); label_cell_m: plan label raster pixel (m).
    report(points_done) is called after each chunk (it may raise Cancelled). threads: threads
    sorting the chunks' points into bands, chunks in order (0: one per core, at most 2).
    Returns {wall_id: ElevationRaster} with int32 count images in `faces` (keys BANDS).
    """
    if not walls:
        return {}
    order = sorted(storeys, key=lambda s: s.elevation)
    storey_ids = [s.id for s in order]
    frames = wall_frames(walls, {s.id: s.elevation for s in order}, cell_m, storey_ids)
    grid, labels = wall_label_raster(walls, storey_ids, label_cell_m, face_margin_m, front_depth_m)
    elevations = np.array([s.elevation for s in order], dtype=np.float64)
    total = int(frames.offset[-1])
    bounds = _cell_groups(frames.offset)
    acc = np.zeros(total, dtype=np.int32)
    # a chunk reaches parts of many long walls: each count spans most of the accumulator
    held = HeldCounts(acc, _MAX_HELD_INDICES, lambda out, flat: _accumulate(out, flat, bounds))
    done = 0

    def bands_of(chunk: np.ndarray) -> np.ndarray:
        flat = point_bands(chunk, frames, grid, labels, elevations, cell_m, face_margin_m,
                           inside_margin_m, front_depth_m)
        return flat.astype(np.int32) if total < 2**31 else flat

    for chunk, flat in in_order(bands_of, chunks, threads or default_jobs(max_jobs=2)):
        held.add(flat)
        done += len(chunk)
        if report is not None:
            report(done)
    held.flush()
    out = {}
    for k, wall in enumerate(walls):
        rows, cols = int(frames.rows[k]), int(frames.cols[k])
        images = acc[frames.offset[k]:frames.offset[k + 1]].reshape(len(BANDS), rows, cols)
        faces = {name: images[i].copy() for i, name in enumerate(BANDS)}
        both = faces["left"] + faces["right"]
        out[wall.id] = ElevationRaster(
            wall_id=wall.id, grid=Grid(0.0, 0.0, cell_m, rows, cols), faces=faces,
            u_profile=both.sum(axis=0), z_profile=both.sum(axis=1),
            extra={"length_m": wall.length, "thickness_m": wall.thickness, "axis_m": [list(wall.start), list(wall.end)],
                   "thickness_assumed": "thickness" in wall.assumed,
                   "storey_elevation_m": float(frames.z0[k]), "face_margin_m": face_margin_m,
                   "inside_margin_m": inside_margin_m, "front_depth_m": front_depth_m,
                   "point_count": int(images.sum()),
                   "face_point_counts": {name: int(faces[name].sum()) for name in BANDS}})
    return out


def _accumulate(acc: np.ndarray, flat: np.ndarray, bounds: list[tuple[int, int]]) -> None:
    """Add the counts of the flat indices to `acc`, one np.bincount (over the span of cells the
    chunk reaches) per group of cells `bounds`.

    With several groups the indices are split by group with a stable radix sort of the (small)
    group numbers, so the cost does not grow with the number of groups."""
    if len(bounds) == 1:
        add_counts(acc, flat)
        return
    starts = np.array([a for a, _ in bounds], dtype=np.int64)
    group = (np.searchsorted(starts, flat, side="right") - 1).astype(np.uint16)
    order = np.argsort(group, kind="stable")
    ends = np.cumsum(np.bincount(group, minlength=len(bounds)))
    flat = flat[order]
    first = 0
    for (a, b), last in zip(bounds, ends):
        add_counts(acc[a:b], flat[first:last] - a)
        first = last


def _cell_groups(offset: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous ranges of whole walls' cells, each at most _MAX_CELLS_PER_BINCOUNT (or one wall)."""
    groups, a = [], 0
    for k in range(1, len(offset)):
        if offset[k] - offset[a] > _MAX_CELLS_PER_BINCOUNT and k - 1 > a:
            groups.append((int(offset[a]), int(offset[k - 1])))
            a = k - 1
    groups.append((int(offset[a]), int(offset[-1])))
    return groups


def run(points: PointCloud, walls: list[Wall], storeys: list[Storey], params: Params,
        ctx: StageContext) -> StageResult:
    """Per-wall elevation rasters of the walls not rejected, from one pass over the points
    (parameters `elevation`; io.memory_budget_gb may coarsen the cell, said in the warnings).
    Returns products {"elevation_rasters": {wall id: ElevationRaster}}. A scan with no walls at
    all is no building: NoBuildingError."""
    if not walls:
        levels = ", ".join(f"{s.elevation:+.2f} m" for s in storeys)
        raise NoBuildingError(points.source, f"no building here: {extent_summary(points.xyz)}; no storey with walls "
                                             f"({len(storeys)} levels{f' at {levels}' if levels else ''})")
    total = max(len(points), 1)
    p = params.elevation
    kept = [w for w in walls if w.status != "rejected"]
    cell, budget_note = elevation_cell(kept, storeys, p.cell_m, p.max_cell_m, p.label_cell_m,
                                       MemoryBudget.of(params.io.memory_budget_gb), params.io.chunk_points,
                                       points.source)
    rasters = elevation_rasters(points.chunks(params.io.chunk_points), kept,
                                storeys, cell_m=cell, face_margin_m=p.face_margin_m,
                                inside_margin_m=p.inside_margin_m, front_depth_m=p.front_depth_m,
                                label_cell_m=p.label_cell_m, report=lambda done: ctx.report(done / total))
    return StageResult({"elevation_rasters": rasters}, {}, [budget_note] if budget_note else [])


#: Bytes per elevation cell: the int32 accumulator and the per-wall images copied out of it.
ELEVATION_BYTES_PER_CELL = 4 + 4
#: Bytes per plan label cell and storey: the int32 labels and the float32 nearest distances.
LABEL_BYTES_PER_CELL = 4 + 4
#: Bytes per point of a chunk being sorted into bands (float32 frame coordinates, indices), per
#: chunk in flight.
ELEVATION_BYTES_PER_POINT = 48


def elevation_cell(walls: list[Wall], storeys: list[Storey], cell_m: float, max_cell_m: float, label_cell_m: float,
                   budget: MemoryBudget, chunk_points: int, source: str = "") -> tuple[float, str | None]:
    """The elevation cell for the rasters of `walls`: `cell_m`, or the finest whole multiple up to
    `max_cell_m` whose accumulator, label raster, held indices and chunks in flight fit in the
    memory `budget`. Returns (cell, the warning when it was raised); MemoryBudgetError when nothing fits."""
    if not walls:
        return cell_m, None
    ends = np.array([[w.start, w.end] for w in walls], dtype=np.float64).reshape(-1, 2)
    width, height = ends.max(axis=0) - ends.min(axis=0) + 2
    labels = len(storeys) * (width / label_cell_m + 3) * (height / label_cell_m + 3) * LABEL_BYTES_PER_CELL
    elevations = {s.id: s.elevation for s in storeys}
    in_flight = (default_jobs(max_jobs=2) + 1) * chunk_points * ELEVATION_BYTES_PER_POINT

    def need(cell: float) -> int:
        cells = int(wall_frames(walls, elevations, cell).offset[-1])
        return int(cells * ELEVATION_BYTES_PER_CELL + labels + 2 * 4 * _MAX_HELD_INDICES + in_flight)

    return fit_cell(budget, f"elevation: rasters of {len(walls)} walls", need, cell_m, max(cell_m, max_cell_m),
                    (width, height), source, "elevation.max_cell_m")

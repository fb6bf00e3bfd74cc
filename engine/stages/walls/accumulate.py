"""Per storey and direction family, the points binned in the family's own frame (u along, v across).

Chunks add up; the arrays cover only the regions around the family's walls, so cost follows the
walls' area, not the site's extent.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from cloud2ifc.engine.core.memory import MemoryBudget
from cloud2ifc.engine.core.parallel import default_jobs, in_order
from cloud2ifc.engine.core.rasters import Grid, clipped_cell_index
from cloud2ifc.engine.core.zhist import ZHistogram, padded_table, z_bins
from cloud2ifc.engine.model import Storey
from scipy import ndimage


@dataclass
class FamilyFrame:
    """The frame of one direction family: u along angle_deg, v across (to the left); histogram
    cells of `v_bin_m` across and `u_bin_m` along, starting at (u0, v0)."""

    angle_deg: float
    u0: float
    v0: float
    nu: int
    nv: int
    u_bin_m: float = 0.1
    v_bin_m: float = 0.01

    def uv(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.float32(np.cos(np.radians(self.angle_deg))), np.float32(np.sin(np.radians(self.angle_deg)))
        return x * c + y * s, y * c - x * s

    def xy(self, u: float, v: float) -> np.ndarray:
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        return np.array([u * c - v * s, u * s + v * c])

    def row(self, v: float) -> int:
        return int(np.floor((v - self.v0) / self.v_bin_m))

    def col(self, u: float) -> int:
        return int(np.floor((u - self.u0) / self.u_bin_m))


@dataclass
class FamilyArrays:
    """(nv, nu) histograms of one storey and family (see FaceAccumulator)."""

    labelled: np.ndarray   # band points on plan pixels of this family's direction
    counts: np.ndarray     # all band points
    sum_v: np.ndarray      # summed v offset within the bin (m) of the band points
    bits: np.ndarray       # uint8: bit k set when z slice k of the band holds points
    room: np.ndarray       # points of the storey outside the band (floor, ceiling, terrain)
    n_slices: int
    top: np.ndarray | None = None   # points of the slice just below the ceiling (walls reach it, furniture not)


@dataclass
class FamilyRegion:
    """One part of a family's frame that holds its walls (a building of a site, a wing): its
    histogram cells are rows r0..r0+nv, columns c0..c0+nu of the family frame, stored at `offset`
    in the accumulator's flat buffers. `frame` is the region's own frame (same bins), `arrays`
    views of the buffers."""

    r0: int
    c0: int
    nv: int
    nu: int
    offset: int
    frame: FamilyFrame
    arrays: FamilyArrays


#: Memory of one FamilyArrays bin: labelled, counts, room, top (int32), sum_v (float64), bits (uint8).
BYTES_PER_BIN = 4 + 4 + 4 + 4 + 8 + 1


def _extent_text(grid: Grid) -> str:
    x0, y0, x1, y1 = grid.extent
    return f"{x1 - x0:.0f} x {y1 - y0:.0f} m"


class FaceAccumulator:
    """Per storey and family: `FamilyArrays` of the points in the family's frame, summed over chunks.

    grid: the plan grid of `labels`; hist: the z histogram (its bins label the points' z);
    storeys: their wall bands are cut into `n_slices` (<= 8) slices; the slice from
    `top_below_ceiling_m` to `top_clear_m` below each storey's ceiling is kept apart (`top`): a wall
    reaches its ceiling, furniture does not; the storey's other points from its floor (or
    `below_floor_m` lower on the lowest storey: terrain beside a façade) to just above its ceiling
    count as "room" evidence, within `near_wall_m` of a wall pixel (half the longest gap merged
    across: a floor seen through a gap shows it open, see gap_shows_wall); labels: per storey, the family
    index of each plan pixel (-1 for none); families: per storey, the family angles (deg).

    The arrays only cover the family's regions (`regions[storey][family]`): the family's labelled
    plan pixels grown by `region_reach_m` (at least half the longest gap merged across, plus the
    deepest look behind a face) in squares of `region_block_m`, overlapping boxes joined. A site of
    scattered buildings, or a direction found in one corner only, thus costs its walls' area, not
    the site's; `occupied` (per storey, x and y of the plan cells holding band points) trims each
    region to one block around them. `frames[storey][family]` is the family's whole frame (u0, v0
    anchor every region's bins). threads: threads sharing `add` (0: one per core, at most 2).
    budget: the arrays (BYTES_PER_BIN a bin) are planned against it before they are made, and
    MemoryBudgetError (naming `source`) stops the run when they would not fit."""

    def __init__(self, grid: Grid, hist: ZHistogram, storeys: list[Storey], labels: list[np.ndarray],
                 families: list[list[float]], extents: list[tuple[np.ndarray, np.ndarray]],
                 n_slices: int = 8, u_bin_m: float = 0.1, v_bin_m: float = 0.01, margin_m: float = 0.5,
                 below_floor_m: float = 0.6, near_wall_m: float = 2.0, top_below_ceiling_m: float = 0.15,
                 top_clear_m: float = 0.04, region_reach_m: float = 3.0, region_block_m: float = 1.0,
                 occupied: list[tuple[np.ndarray, np.ndarray]] | None = None, threads: int = 0,
                 budget: MemoryBudget | None = None, source: str = ""):
        if not 1 <= n_slices <= 8:
            raise ValueError(f"n_slices must be 1..8, got {n_slices}")
        self.threads = threads or default_jobs(max_jobs=2)
        self.grid, self.hist, self.n_slices = grid, hist, n_slices
        self.storeys = storeys
        lowest = min((s.elevation for s in storeys), default=0.0)
        c = hist.centres
        # one table per storey: a split level's storey spans heights of the storeys beside it
        self.tables = []
        for s in storeys:
            table = np.full(len(hist.counts), -1, np.int8)
            ceiling = s.elevation + s.height
            bottom = s.elevation - (below_floor_m if s.elevation == lowest else 0.05)
            # room ranges first: the band's slices and the top slice win where they touch
            for lo, hi in ((bottom, s.wall_band_bottom_m), (s.wall_band_top_m, ceiling + 0.05)):
                table[(c >= lo) & (c <= hi)] = n_slices
            table[(c >= ceiling - top_below_ceiling_m) & (c < ceiling - top_clear_m)] = n_slices + 1
            edges = np.linspace(s.wall_band_bottom_m, s.wall_band_top_m, n_slices + 1)
            for k in range(n_slices):
                table[(c >= edges[k]) & (c < edges[k + 1])] = k
            self.tables.append(padded_table(table))
        self.labels = [lab.ravel() for lab in labels]
        near_px = int(np.ceil(near_wall_m / grid.cell_m))
        kernel = np.ones((2 * near_px + 1,) * 2, np.uint8)
        self.near_walls = [cv2.dilate((lab >= 0).astype(np.uint8), kernel).astype(bool).ravel() for lab in labels]
        self.block = (max(1, int(round(region_block_m / v_bin_m))), max(1, int(round(region_block_m / u_bin_m))))
        self.frames: list[list[FamilyFrame]] = []
        self.regions: list[list[list[FamilyRegion]]] = []
        self._blocks: list[list[tuple[np.ndarray, np.ndarray]]] = []  # per family: _block_tables
        self._buffers: list[list[FamilyArrays]] = []  # per family: flat buffers of all its regions
        occupied = occupied if occupied is not None else [None] * len(labels)
        planned = []   # per storey, per family: (frame, its region boxes, their block lookup)
        for lab, fams, (x, y), held in zip(labels, families, extents, occupied):
            rows, cols = np.nonzero(lab >= 0)
            px, py = grid.centres(rows, cols)
            which = lab[rows, cols]
            planned.append([])
            for k, angle in enumerate(fams):
                frame = FamilyFrame(angle, 0, 0, 1, 1, u_bin_m, v_bin_m)
                if len(x):
                    u, v = frame.uv(x.astype(np.float32), y.astype(np.float32))
                    frame.u0, frame.v0 = float(u.min()) - margin_m, float(v.min()) - margin_m
                    frame.nu = int((u.max() - frame.u0 + margin_m) / u_bin_m) + 1
                    frame.nv = int((v.max() - frame.v0 + margin_m) / v_bin_m) + 1
                planned[-1].append((frame, *_region_boxes(frame, px[which == k], py[which == k], self.block,
                                                          region_reach_m + grid.cell_m, held)))
        if budget is not None:   # planned before any of it is allocated
            bins = sum(nv * nu for family in planned for _, boxes, _ in family for _, _, nv, nu in boxes)
            budget.require(f"wall face arrays ({len(planned)} storeys over {_extent_text(grid)} at "
                           f"{100 * u_bin_m:g} x {100 * v_bin_m:g} cm bins)", bins * BYTES_PER_BIN, source)
        for family_plans in planned:
            frames, regions, lookups, buffers = [], [], [], []
            for frame, boxes, lookup in family_plans:
                angle = frame.angle_deg
                frames.append(frame)
                size = sum(nv * nu for _, _, nv, nu in boxes)
                buf = FamilyArrays(np.zeros(size, np.int32), np.zeros(size, np.int32), np.zeros(size, np.float64),
                                   np.zeros(size, np.uint8), np.zeros(size, np.int32), n_slices, np.zeros(size, np.int32))
                fam_regions, offset = [], 0
                for r0, c0, nv, nu in boxes:
                    part = slice(offset, offset + nv * nu)
                    arrays = FamilyArrays(*(getattr(buf, name)[part].reshape(nv, nu) for name in
                                            ("labelled", "counts", "sum_v", "bits", "room")), n_slices,
                                          buf.top[part].reshape(nv, nu))
                    region_frame = FamilyFrame(angle, frame.u0 + c0 * u_bin_m, frame.v0 + r0 * v_bin_m, nu, nv,
                                               u_bin_m, v_bin_m)
                    fam_regions.append(FamilyRegion(r0, c0, nv, nu, offset, region_frame, arrays))
                    offset += nv * nu
                regions.append(fam_regions)
                lookups.append(_block_tables(lookup, fam_regions))
                buffers.append(buf)
            self.frames.append(frames)
            self.regions.append(regions)
            self._blocks.append(lookups)
            self._buffers.append(buffers)

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points.

        Storeys, then families, are independent (each family has its own arrays): they are
        processed on `threads` threads (numpy releases the GIL in most of the work)."""
        bins = z_bins(xyz[:, 2], self.hist.z0, self.hist.bin_m, len(self.hist.counts))
        storeys = [s for s in range(len(self.storeys)) if self.frames[s]]
        points = dict(in_order(lambda s: self._storey_points(xyz, bins, s), storeys, self.threads))
        work = [(s, k) for s in storeys if points[s] is not None
                for k in range(len(self.frames[s])) if self.regions[s][k]]
        # longest first (the most points in the frame), so that the threads finish together
        work.sort(key=lambda sk: -len(points[sk[0]][0]))
        for _ in in_order(lambda sk: self._add_family(*sk, *points[sk[0]]), work, self.threads):
            pass

    def _storey_points(self, xyz: np.ndarray, bins: np.ndarray, s: int) -> tuple[np.ndarray, ...] | None:
        """(x, y, kind, family label, slice bit, in-band flag) of the chunk's points of storey s
        (`bins`: the points' `z_bins`), as `_add_family` takes them; None when it has none."""
        label = self.tables[s][bins]
        pick = np.flatnonzero(label >= 0)
        if len(pick) == 0:
            return None
        cell = clipped_cell_index(self.grid, xyz[pick, 0], xyz[pick, 1])
        slice_ = label[pick]
        # points outside the band only matter beside walls: the rest of the floor and ceiling is skipped
        band = slice_ < self.n_slices
        keep = np.flatnonzero(band | self.near_walls[s][cell])
        pick, cell, slice_, band = pick[keep], cell[keep], slice_[keep], band[keep]
        x, y = xyz[pick, 0], xyz[pick, 1]
        fam = np.where(band, self.labels[s][cell], -1).astype(np.int8)
        # what each point adds to (see _add_family): its kind (0 band, 2 room, 3 top; a band point
        # of the family's own direction adds 1) and its slice bit
        kind = np.where(band, 0, slice_ - (self.n_slices - 2)).astype(np.int8)
        bit = np.left_shift(1, np.where(band, slice_, 0)).astype(np.uint8)
        return x, y, kind, fam, bit, band

    def _add_family(self, s: int, k: int, x: np.ndarray, y: np.ndarray, kind: np.ndarray, fam: np.ndarray,
                    bit: np.ndarray, band: np.ndarray) -> None:
        """Add the points (x, y) of storey s (kind, family label, slice bit, in-band flag per point,
        see `add`) to the arrays of its family k."""
        frame, (block_base, block_nu), buf = self.frames[s][k], self._blocks[s][k], self._buffers[s][k]
        bv, bu = self.block
        u, v = frame.uv(x, y)
        # int32 bins (a frame has far fewer than 2**31 bins each way): half the memory traffic;
        # viewed unsigned, one compare tests both ends of a range
        iu = ((u - np.float32(frame.u0)) * np.float32(1.0 / frame.u_bin_m)).astype(np.int32)
        fv = (v - np.float32(frame.v0)) * np.float32(1.0 / frame.v_bin_m)
        iv = fv.astype(np.int32)
        take = np.flatnonzero((iu.view(np.uint32) < frame.nu) & (iv.view(np.uint32) < frame.nv) & (fv >= 0))
        if len(take) < len(iu):   # most points of a storey lie in every family's frame: no copies then
            iu, iv = iu[take], iv[take]
        block = (iv // bv) * block_nu.shape[1] + iu // bu
        nu = block_nu.reshape(-1)[block]
        inside = np.flatnonzero(nu)
        if len(inside) == 0:
            return
        if len(inside) < len(nu):
            take, iu, iv, nu, block = take[inside], iu[inside], iv[inside], nu[inside], block[inside]
        flat = block_base.reshape(-1)[block] + iv * nu + iu
        cells, point_cell = _occupied_cells(flat)
        n_cells = _cell_count(cells)
        selected = len(take) < len(x)
        code = kind[take] if selected else kind.copy()
        code += (fam[take] if selected else fam) == k
        # one bincount for the four kinds: band, band on this family's pixels, room, top slice
        per_kind = np.bincount(code.astype(np.intp) * n_cells + point_cell, minlength=4 * n_cells).reshape(4, n_cells)
        _add_at(buf.counts, cells, per_kind[0] + per_kind[1])
        for image, counts in zip((buf.labelled, buf.room, buf.top), per_kind[1:]):
            _add_at(image, cells, counts)
        inband = np.flatnonzero(band[take] if selected else band)
        # which slices hold points, per cell: bit k for slice k (ufunc.at: no pass over every cell)
        band_points = take[inband]
        np.bitwise_or.at(buf.bits.reshape(-1), flat[inband], bit[band_points])
        frac = (fv[band_points] - iv[inband]) * frame.v_bin_m
        _add_at(buf.sum_v, cells, np.bincount(point_cell[inband], frac, n_cells))


def occupied_points(occupied: np.ndarray, grid: Grid, block_m: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) centres of the `block_m` squares of `grid` holding a True pixel of `occupied`: where
    points were seen, at a resolution fine enough to trim FaceAccumulator's regions."""
    step = max(1, int(round(block_m / grid.cell_m)))
    rows, cols = np.nonzero(occupied)
    held = np.zeros((-(-grid.rows // step), -(-grid.cols // step)), bool)
    held[rows // step, cols // step] = True
    r, c = np.nonzero(held)
    return grid.centres(np.minimum(r * step + step // 2, grid.rows - 1), np.minimum(c * step + step // 2, grid.cols - 1))


def _region_boxes(frame: FamilyFrame, x: np.ndarray, y: np.ndarray, block: tuple[int, int], reach_m: float,
                  occupied: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[list[tuple[int, int, int, int]], np.ndarray]:
    """Boxes (r0, c0, nv, nu) of histogram cells of `frame` holding the plan points (x, y) (one
    family's labelled pixels) and everything within `reach_m` of them, in whole blocks of
    `block` = (v bins, u bins), trimmed to the blocks within one block of the `occupied` plan
    points (x, y: where any point was seen), overlapping boxes joined; and the region index of
    every block ((frame.nv / block rows, frame.nu / block cols) int32, -1 outside every region)."""
    bv, bu = block
    shape = (-(-frame.nv // bv), -(-frame.nu // bu))
    lookup = np.full(shape, -1, np.int32)
    if len(x) == 0:
        return [], lookup

    def blocks_of(px, py):
        u, v = frame.uv(px.astype(np.float32), py.astype(np.float32))
        image = np.zeros(shape, np.uint8)
        image[np.clip(((v - frame.v0) / (frame.v_bin_m * bv)).astype(np.intp), 0, shape[0] - 1),
              np.clip(((u - frame.u0) / (frame.u_bin_m * bu)).astype(np.intp), 0, shape[1] - 1)] = 1
        return image
    grow_r = int(np.ceil(reach_m / (frame.v_bin_m * bv)))
    grow_c = int(np.ceil(reach_m / (frame.u_bin_m * bu)))
    reached = cv2.dilate(blocks_of(x, y), np.ones((2 * grow_r + 1, 2 * grow_c + 1), np.uint8))
    n, components = cv2.connectedComponents(reached, connectivity=8)
    if occupied is not None:
        components *= cv2.dilate(blocks_of(*occupied), np.ones((3, 3), np.uint8)) > 0
    boxes = [[s[0].start, s[1].start, s[0].stop, s[1].stop] for s in ndimage.find_objects(components) if s is not None]
    merged = True
    while merged:   # join overlapping boxes: every block belongs to one region
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    out = []
    for i, (top, left, bottom, right) in enumerate(sorted(boxes)):
        lookup[top:bottom, left:right] = i
        r0, c0 = top * bv, left * bu
        out.append((r0, c0, min(frame.nv, bottom * bv) - r0, min(frame.nu, right * bu) - c0))
    return out, lookup


def _block_tables(lookup: np.ndarray, regions: list[FamilyRegion]) -> tuple[np.ndarray, np.ndarray]:
    """(base, nu) per block of a family frame (`lookup`: region index per block, -1 for none): the
    histogram bin (iv, iu) of a block inside a region is element base + iv * nu + iu of the family's
    flat buffer; nu is 0 for blocks outside every region. One gather per point instead of one per
    region attribute."""
    base_of = np.array([g.offset - g.r0 * g.nu - g.c0 for g in regions] + [0], np.int64)
    nu_of = np.array([g.nu for g in regions] + [0], np.int64)
    return base_of[lookup], nu_of[lookup]


def _occupied_cells(flat: np.ndarray, dense_ratio: float = 4.0) -> tuple[slice | np.ndarray, np.ndarray]:
    """(cells, index of each point's cell in `cells`) of flat cell indices into an image. A chunk
    covers a small part of a storey, so counting is done over the span of cells it reaches (a
    slice: no sort needed) when that span is at most `dense_ratio` times the number of points, else
    over its occupied cells only (an array of distinct cells)."""
    lo, hi = int(flat.min()), int(flat.max()) + 1
    if hi - lo <= dense_ratio * len(flat):
        return slice(lo, hi), flat - lo
    return np.unique(flat, return_inverse=True)


def _cell_count(cells: slice | np.ndarray) -> int:
    """Number of cells of an `_occupied_cells` result."""
    return cells.stop - cells.start if isinstance(cells, slice) else len(cells)


def _add_at(image: np.ndarray, cells: slice | np.ndarray, values: np.ndarray) -> None:
    """image.flat[cells] += values (cells from `_occupied_cells`), in the image's own dtype."""
    flat = image.reshape(-1)
    if isinstance(cells, slice):
        part = flat[cells]
        np.add(part, values, out=part, casting="unsafe")
    else:
        np.add.at(flat, cells, values.astype(image.dtype, copy=False))   # faster than flat[cells] += ...

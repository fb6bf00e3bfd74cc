"""Plan rasters: per storey, the xy density of its wall band and the binary wall mask.

The band is cut into `n_slices` z slices; a cell's *coverage* is the number of slices holding points
in it or its 8 neighbours. A wall is occupied through the whole band, furniture only low down and
a lamp only near the ceiling, so the mask keeps the cells covered in at least `min_height_fraction`
of the slices. Each chunk is counted over its occupied cells only, so chunks add up and the
cost follows the points, not the site's extent.
"""
from __future__ import annotations

import cv2
import numpy as np

from cloud2ifc.engine.core.memory import MemoryBudget, fit_cell
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.rasters import Grid, PlanRaster, clipped_cell_index
from cloud2ifc.engine.model import PointCloud, Storey
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import SlabSurfaces, StageResult
from cloud2ifc.engine.core.zhist import ZHistogram, bin_labels


class BandAccumulator:
    """Per storey, point counts per (z slice, plan cell) of its wall band, summed over chunks."""

    def __init__(self, storeys: list[Storey], grid: Grid, hist: ZHistogram, n_slices: int = 6):
        self.storeys, self.grid, self.hist, self.n_slices = storeys, grid, hist, n_slices
        ranges = []
        for s in storeys:
            edges = np.linspace(s.wall_band_bottom_m, s.wall_band_top_m, n_slices + 1)
            ranges += list(zip(edges[:-1], edges[1:]))
        self.table = hist.table(ranges, dtype=np.int32)
        # one uint8 bit per slice (coverage) and a count image per storey
        self.bits = np.zeros((len(storeys), grid.rows, grid.cols), np.uint8)
        self.density = np.zeros((len(storeys), grid.rows, grid.cols), np.int32)

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points."""
        label = bin_labels(xyz[:, 2], self.hist.z0, self.hist.bin_m, self.table)
        inside = self._inside(xyz)
        pick = np.nonzero((label >= 0) & inside)[0]
        if len(pick) == 0:
            return
        cells = self.grid.rows * self.grid.cols
        # (storey, slice, cell) keys of the chunk's occupied cells: the grid spans the site, a
        # chunk holds a small part of it, so nothing is done per grid cell
        key = label[pick].astype(np.int64) * cells + clipped_cell_index(self.grid, xyz[pick, 0], xyz[pick, 1])
        key, count = np.unique(key, return_counts=True)
        storey_slice, cell = np.divmod(key, cells)
        storey, slice_ = np.divmod(storey_slice, self.n_slices)
        target = storey * cells + cell   # repeats over slices: ufunc.at sums them
        np.add.at(self.density.reshape(-1), target, count.astype(np.int32))
        np.bitwise_or.at(self.bits.reshape(-1), target, (1 << slice_).astype(np.uint8))

    def coarsened(self, factor: int) -> "BandAccumulator":
        """The same counts on a grid of `factor` x `factor` cells per cell (same corner): counts
        add up, slice bits are or-ed."""
        out = BandAccumulator.__new__(BandAccumulator)
        out.storeys, out.hist, out.n_slices, out.table = self.storeys, self.hist, self.n_slices, self.table
        g = self.grid
        rows, cols = -(-g.rows // factor), -(-g.cols // factor)
        out.grid = Grid(g.x0, g.y0, g.cell_m * factor, rows, cols)
        shape = (len(self.storeys), rows * factor, cols * factor)
        density, bits = np.zeros(shape, np.int32), np.zeros(shape, np.uint8)
        density[:, :g.rows, :g.cols], bits[:, :g.rows, :g.cols] = self.density, self.bits
        blocks = (len(self.storeys), rows, factor, cols, factor)
        out.density = density.reshape(blocks).sum(axis=(2, 4), dtype=np.int32)
        out.bits = np.bitwise_or.reduce(np.bitwise_or.reduce(bits.reshape(blocks), axis=4), axis=2)
        return out

    def keep_within(self, regions: list[np.ndarray], region_grid: Grid) -> None:
        """Drop, per storey, the counts outside its region (a bool mask on `region_grid`): a
        storey's walls stand on its own floor, not on a split-level wing's beside it."""
        x, y = self.grid.centres(np.arange(self.grid.rows), np.arange(self.grid.cols))
        col = np.clip(np.floor((x - region_grid.x0) / region_grid.cell_m).astype(np.int64), 0, region_grid.cols - 1)
        row = np.clip(np.floor((y - region_grid.y0) / region_grid.cell_m).astype(np.int64), 0, region_grid.rows - 1)
        for k, region in enumerate(regions):
            outside = ~region[np.ix_(row, col)]
            self.density[k][outside] = 0
            self.bits[k][outside] = 0

    def _inside(self, xyz: np.ndarray) -> np.ndarray:
        x0, y0, x1, y1 = self.grid.extent
        x, y = xyz[:, 0], xyz[:, 1]
        return (x >= x0) & (x < x1) & (y >= y0) & (y < y1)


def coverage(bits: np.ndarray, n_slices: int, neighbourhood_px: int = 1) -> np.ndarray:
    """Number of slices (0..n_slices) with points in each cell or its neighbours within
    `neighbourhood_px` (noise spreads one face over neighbouring cells), on the cells holding
    points (0 elsewhere: only those can be wall)."""
    rows, cols = np.nonzero(bits)
    out = np.zeros(bits.shape, np.uint8)
    out[rows, cols] = _slices_seen_around(bits, rows, cols, n_slices, neighbourhood_px)
    return out


def _slices_seen_around(bits: np.ndarray, rows: np.ndarray, cols: np.ndarray, n_slices: int,
                        neighbourhood_px: int = 1) -> np.ndarray:
    """Per pixel (rows, cols): the number of slices set in the union of its neighbourhood's bits."""
    grown = np.zeros(len(rows), np.uint8)
    for dr in range(-neighbourhood_px, neighbourhood_px + 1):
        for dc in range(-neighbourhood_px, neighbourhood_px + 1):
            r, c = rows + dr, cols + dc
            ok = (r >= 0) & (r < bits.shape[0]) & (c >= 0) & (c < bits.shape[1])
            grown[ok] |= bits[r[ok], c[ok]]
    mask = np.uint8((1 << n_slices) - 1)
    return np.unpackbits((grown & mask)[:, None], axis=1).sum(axis=1).astype(np.uint8)


def wall_mask(density: np.ndarray, covered: np.ndarray, n_slices: int, min_height_fraction: float = 0.6,
              min_points: int = 2, close_px: int = 1) -> np.ndarray:
    """Cells of full-height vertical surfaces: covered in at least `min_height_fraction` of the slices,
    holding at least `min_points` points (in the cell and its 8 neighbours), closed by `close_px`."""
    mask = (covered >= np.ceil(min_height_fraction * n_slices - 1e-9)) & (density > 0)
    rows, cols = np.nonzero(mask)
    mask[rows, cols] = _neighbourhood_sum(density, rows, cols) >= min_points
    if close_px > 0:
        k = np.ones((2 * close_px + 1,) * 2, np.uint8)
        mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, k).astype(bool) | mask
    return mask


def _neighbourhood_sum(image: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Sum of `image` over the 3 x 3 neighbourhood (zero outside the image) of the pixels (rows,
    cols): only candidate pixels are summed, a site's raster is mostly empty."""
    total = np.zeros(len(rows), np.int64)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = rows + dr, cols + dc
            ok = (r >= 0) & (r < image.shape[0]) & (c >= 0) & (c < image.shape[1])
            total[ok] += image[r[ok], c[ok]]
    return total


def full_height_share(acc: BandAccumulator, min_height_fraction: float = 0.6) -> float:
    """Share of the wall band points (all storeys) lying in cells that are covered, with their 8
    neighbours, in at least `min_height_fraction` of the slices (1.0 when there are none). Most
    band points lie on walls, so a low share means the cells are too small for the scan's point
    spacing: a wall's points then scatter over cells that each see a slice or two."""
    need = np.ceil(min_height_fraction * acc.n_slices - 1e-9)
    covered_points = total = 0
    for density, bits in zip(acc.density, acc.bits):
        rows, cols = np.nonzero(density)
        weight = density[rows, cols].astype(np.int64)
        covered_points += int(weight[_slices_seen_around(bits, rows, cols, acc.n_slices) >= need].sum())
        total += int(weight.sum())
    return covered_points / total if total else 1.0


def plan_rasters(acc: BandAccumulator, min_height_fraction: float = 0.6, close_px: int = 1) -> dict[str, PlanRaster]:
    """{storey id: PlanRaster} from a filled accumulator. PlanRaster.extra holds the per-cell
    `coverage` (slices occupied) and `n_slices`; `threshold` is the minimum number of slices."""
    out = {}
    for k, storey in enumerate(acc.storeys):
        covered = coverage(acc.bits[k], acc.n_slices)
        mask = wall_mask(acc.density[k], covered, acc.n_slices, min_height_fraction, close_px=close_px)
        out[storey.id] = PlanRaster(storey.id, acc.grid, acc.density[k], mask,
                                    threshold=float(np.ceil(min_height_fraction * acc.n_slices - 1e-9)),
                                    extra={"coverage": covered, "n_slices": acc.n_slices,
                                           "band_m": (storey.wall_band_bottom_m, storey.wall_band_top_m)})
    return out


#: Exterior faces lie outside the scanned floors by up to a wall thickness (m).
PLAN_MARGIN_M = 1.0

#: Bytes per plan cell and storey held from the plan stage through the walls stage: the density
#: (int32), the slice bits, the wall mask and the coverage.
PLAN_BYTES_PER_CELL_STOREY = 4 + 1 + 1 + 1
#: Bytes per plan cell of one storey's work at a time: the coverage and mask temporaries here, the
#: structure tensor, line directions and labels of the walls stage.
PLAN_WORK_BYTES_PER_CELL = 48
#: Bytes per point of a chunk being counted (band labels, cell keys, their unique counts).
PLAN_BYTES_PER_POINT = 40


def plan_cell(box: tuple[float, float, float, float], n_storeys: int, cell_m: float, max_cell_m: float,
              budget: MemoryBudget, chunk_points: int, source: str = "") -> tuple[float, str | None]:
    """The plan cell for rasters over `box` (xmin, ymin, xmax, ymax in m) of `n_storeys` storeys:
    `cell_m`, or the finest whole multiple up to `max_cell_m` that fits in the memory `budget`.
    Returns (cell, the warning when it was raised); MemoryBudgetError when nothing fits."""
    def need(cell: float) -> int:
        g = Grid.covering(*box, cell)
        return g.rows * g.cols * (n_storeys * PLAN_BYTES_PER_CELL_STOREY + PLAN_WORK_BYTES_PER_CELL) + \
            chunk_points * PLAN_BYTES_PER_POINT

    return fit_cell(budget, "plan: wall band rasters", need, cell_m, max(cell_m, max_cell_m),
                    (box[2] - box[0], box[3] - box[1]), source, "plan.max_cell_m")


def run(points: PointCloud, surfaces: SlabSurfaces, storeys: list[Storey], params: Params,
        ctx: StageContext) -> StageResult:
    """Per storey, the density of its wall band and the wall mask (parameters `plan`, and
    `walls.min_height_fraction`: how much of the band a wall cell must be seen over).

    Returns products {"plan_rasters": {storey id: PlanRaster}} (no diagnostics: the rasters are what
    the plan view shows); warnings when a sparse scan made the cell coarser."""
    if not surfaces.levels:  # no storeys (the slabs stage said why): nothing to rasterise
        return StageResult({"plan_rasters": {}}, {}, [])
    sgrid = surfaces.grid
    footprint = np.any([level.footprint for level in surfaces.levels], axis=0)
    rows, cols = np.nonzero(footprint)
    x0, y0 = sgrid.centres(rows.min(), cols.min())
    x1, y1 = sgrid.centres(rows.max(), cols.max())
    pp = params.plan
    min_height_fraction = params.walls.min_height_fraction
    box = (x0 - PLAN_MARGIN_M, y0 - PLAN_MARGIN_M, x1 + PLAN_MARGIN_M, y1 + PLAN_MARGIN_M)
    budget = MemoryBudget.of(params.io.memory_budget_gb)
    cell, budget_note = plan_cell(box, len(storeys), pp.cell_m, pp.max_cell_m, budget, params.io.chunk_points,
                                  points.source)
    acc = BandAccumulator(storeys, Grid.covering(*box, cell), surfaces.histogram, pp.n_slices)
    for chunk in points.chunks(params.io.chunk_points):
        acc.add(chunk)
        ctx.report(0.5)
    from cloud2ifc.engine.stages.slabs import STOREY_WALL_REACH_M, storey_regions
    acc.keep_within(storey_regions(surfaces, STOREY_WALL_REACH_M), sgrid)
    # a sparse scan's walls scatter over small cells that each see a slice or two of the band:
    # the cell grows (whole multiples: the counts just add up) until most band points lie on
    # cells seen over the band's height
    share = full_height_share(acc, min_height_fraction)
    best, best_share = acc, share
    for factor in range(2, int(pp.max_cell_m / cell + 1e-9) + 1):
        if best_share >= pp.min_full_height_share:
            break
        coarse = acc.coarsened(factor)
        coarse_share = full_height_share(coarse, min_height_fraction)
        if coarse_share > best_share:
            best, best_share = coarse, coarse_share
    warnings = [budget_note] if budget_note else []
    if best is not acc:
        warnings.append(
            f"plan: {100 * share:.0f}% of the wall band points lie on {100 * cell:.0f} cm cells seen over the "
            f"band's height (a sparse scan): plan cell raised to {100 * best.grid.cell_m:.0f} cm ({100 * best_share:.0f}%)")
    return StageResult({"plan_rasters": plan_rasters(best, min_height_fraction, pp.close_px)}, {}, warnings)

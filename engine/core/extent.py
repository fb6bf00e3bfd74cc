"""Where a cloud's points are: its dense part (far points out) and a one-line account of its extent.

A laser scan of a building always holds a few points far from it: reflections through windows,
a tree or a neighbour's roof hundreds of metres away, glitch returns at the survey origin. Sizing a
raster by the bounding box of all points makes memory follow those few points. `dense_part` keeps
the connected part of the cloud that holds the points (connected across gaps up to `gap_m`), so
that every raster can be sized by where the building is.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from cloud2ifc.engine.core.voxels import column_bounds

#: Occupancy rasters of `dense_part` hold at most this many cells (8 MB of counts): a cloud
#: spanning more is first judged on coarser cells, then again on the part kept.
MAX_OCCUPANCY_CELLS = 1 << 20


@dataclass
class FarPoints:
    """What `dense_part` left out: the number of points, the separate groups they formed and their
    distance (m, min and max) from the box of the points kept."""

    count: int = 0
    groups: int = 0
    distance_m: tuple[float, float] = (0.0, 0.0)
    kept_box: list[float] = field(default_factory=list)   # xmin, ymin, zmin, xmax, ymax, zmax of the kept points

    def warning(self, gap_m: float) -> str:
        """One line for the run's warnings."""
        near, far = self.distance_m
        x0, y0, z0, x1, y1, z1 = self.kept_box
        groups = f"{self.groups} group{'s' if self.groups != 1 else ''}"
        return (f"{self.count} far points ignored ({groups} more than {gap_m:g} m from the rest, "
                f"{_metres(near)} to {_metres(far)} from the scanned part of {x1 - x0:.0f} x {y1 - y0:.0f} x "
                f"{z1 - z0:.0f} m): reflections, stray returns or distant objects")


def dense_part(xyz: np.ndarray, cell_m: float = 1.0, gap_m: float = 10.0, min_share: float = 0.05,
               min_density_m2: float = 0.0, chunk_points: int = 1 << 20, max_cells: int = MAX_OCCUPANCY_CELLS
               ) -> tuple[np.ndarray, FarPoints]:
    """(keep: (N,) bool, what was left out) for (N, 3) points in metres.

    The points are counted on a plan occupancy raster of `cell_m` cells; occupied cells less than
    `gap_m` apart are one part (8-connected after growing each cell by half the gap). A part's
    weight is the number of its points in dense cells (at least `min_density_m2` points per m2;
    a building scan is dense where the building is, a tree or a glitch is not). The heaviest part
    is kept, sparse fringe and all, and with it every part weighing at least `min_share` of it (a
    second building, not a stray group); the other parts are far points. The same is then done
    along z (a glitch far below or above), where every point counts. A cloud spanning more than
    `max_cells` cells is judged on coarser cells first (coarser cells join more, so what they
    leave out is left out on `cell_m` cells too) and again on what was kept, until the cells are
    `cell_m`. Raises ValueError when no cell is dense (nothing looks like a building scan).
    Memory: the raster and one chunk of `chunk_points` at a time, whatever the cloud's extent.
    """
    keep = np.ones(len(xyz), dtype=bool)
    report = FarPoints()
    if len(xyz) == 0:
        return keep, report
    lo, hi = _bounds(xyz, keep, chunk_points)
    for axes, density in (([0, 1], min_density_m2), ([2], 0.0)):
        while True:
            cell, dropped, groups = _keep_connected(xyz, keep, axes, lo[axes], hi[axes], cell_m, gap_m, min_share,
                                                    density, chunk_points, max_cells)
            report.groups += groups
            if dropped:
                lo, hi = _bounds(xyz, keep, chunk_points)
            if cell <= cell_m or not dropped:
                break
    report.kept_box = [float(v) for v in (*lo, *hi)]
    report.count = int(len(xyz) - keep.sum())
    if report.count:
        near, far = np.inf, 0.0
        for start in range(0, len(xyz), chunk_points):
            part = xyz[start:start + chunk_points][~keep[start:start + chunk_points]].astype(np.float64)
            if len(part):  # distance to the kept box
                outside = np.maximum(np.maximum(lo - part, part - hi), 0.0)
                distance = np.sqrt((outside ** 2).sum(axis=1))
                near, far = min(near, float(distance.min())), max(far, float(distance.max()))
        report.distance_m = (near, far)
    return keep, report


def _keep_connected(xyz: np.ndarray, keep: np.ndarray, axes: list[int], lo: np.ndarray, hi: np.ndarray,
                    cell_m: float, gap_m: float, min_share: float, min_density_m2: float, chunk_points: int,
                    max_cells: int) -> tuple[float, int, int]:
    """One `dense_part` pass along `axes` over the points still kept (lo, hi: their bounds along
    `axes`); clears `keep` of the points of the parts left out. Returns (cell size used, points
    dropped, parts dropped)."""
    span = float((hi - lo).max())
    cell = max(cell_m, span / (max_cells ** (1.0 / len(axes))) * (1 + 1e-6))
    shape = tuple(int(s) for s in np.floor((hi - lo) / cell).astype(np.int64) + 1)
    counts = np.zeros(int(np.prod(shape)), np.int64)
    for start, index in _cell_indices(xyz, keep, axes, lo, cell, shape, chunk_points):
        counts += np.bincount(index, minlength=len(counts))
    occupied = (counts > 0).reshape(shape)
    reach = int(np.ceil(gap_m / cell / 2))
    grown = ndimage.maximum_filter(occupied, size=2 * reach + 1, mode="constant") if reach else occupied
    labels, n = ndimage.label(grown, structure=np.ones((3,) * len(axes), bool))
    labels = labels.reshape(-1)
    # a coarse cell (a cloud spanning kilometres) is dense when it holds what one dense `cell_m` cell does
    dense_counts = np.where(counts >= min_density_m2 * cell_m ** len(axes), counts, 0)
    per_part = np.bincount(labels, dense_counts, n + 1)
    per_part[0] = 0
    if per_part.max() == 0:
        raise ValueError(f"no part of the cloud holds {min_density_m2:g} points per m2")
    kept_part = per_part >= min_share * per_part.max()
    if kept_part[1:].all():
        return cell, 0, 0
    good = kept_part[labels]
    dropped = 0
    for start, index in _cell_indices(xyz, keep, axes, lo, cell, shape, chunk_points):
        out = start + np.flatnonzero(keep[start:start + chunk_points])[~good[index]]
        keep[out] = False
        dropped += len(out)
    return cell, dropped, int((~kept_part[1:]).sum())


def _cell_indices(xyz: np.ndarray, keep: np.ndarray, axes: list[int], lo: np.ndarray, cell: float,
                  shape: tuple[int, ...], chunk_points: int):
    """(chunk start, flat cell index of each kept point of the chunk) over the cloud, chunk by chunk
    (int32: the rasters are far smaller than 2**31 cells)."""
    inv = np.float32(1.0 / cell)
    for start, part in _kept_chunks(xyz, keep, chunk_points):
        index = np.zeros(len(part), np.int32)
        for k, (axis, size) in enumerate(zip(axes, shape)):
            column = ((part[:, axis] - np.float32(lo[k])) * inv).astype(np.int32)
            np.clip(column, 0, size - 1, out=column)
            index *= size
            index += column
        yield start, index


def _kept_chunks(xyz: np.ndarray, keep: np.ndarray, chunk_points: int):
    """(chunk start, the chunk's kept points) over the cloud; a view where every point is kept."""
    for start in range(0, len(xyz), chunk_points):
        mask = keep[start:start + chunk_points]
        part = xyz[start:start + chunk_points]
        yield start, part if mask.all() else part[mask]


def _bounds(xyz: np.ndarray, keep: np.ndarray, chunk_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(min (3,), max (3,)) float64 of the kept points, chunk by chunk."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for _, part in _kept_chunks(xyz, keep, chunk_points):
        if len(part):
            low, high = column_bounds(part)
            lo, hi = np.minimum(lo, low), np.maximum(hi, high)
    return lo, hi


def extent_summary(xyz: np.ndarray, cell_m: float = 10.0, chunk_points: int = 1 << 20) -> str:
    """'N points over X x Y x Z m, D points per m2 of plan (spacing S m)': what a cloud covers, for
    a message that says why nothing was found. The plan area is that of the occupied `cell_m`
    cells (coarse: a sparse cloud's points each fill a small cell, which would hide its spacing;
    coarser still for a cloud spanning more than `MAX_OCCUPANCY_CELLS` such cells)."""
    n = len(xyz)
    if n == 0:
        return "no points"
    keep = np.ones(n, dtype=bool)
    lo, hi = _bounds(xyz, keep, chunk_points)
    cell_m = max(cell_m, float((hi[:2] - lo[:2]).max()) / np.sqrt(MAX_OCCUPANCY_CELLS) * (1 + 1e-6))
    shape = tuple(int(s) for s in np.floor((hi[:2] - lo[:2]) / cell_m).astype(np.int64) + 1)
    cells = np.zeros(0, np.int32)   # the occupied plan cells, chunk by chunk (far fewer than the points)
    for _, index in _cell_indices(xyz, keep, [0, 1], lo[:2], cell_m, shape, chunk_points):
        cells = np.union1d(cells, index)
    density = n / (len(cells) * cell_m ** 2)
    size = hi - lo
    per_m2 = f"{density:.0f}" if density >= 10 else f"{density:.2g}"
    return (f"{n} points over {size[0]:.0f} x {size[1]:.0f} x {size[2]:.0f} m, {per_m2} points per m2 of plan "
            f"(spacing {1 / np.sqrt(density):.2g} m)")


def _metres(value: float) -> str:
    return f"{value / 1000:.1f} km" if value >= 1000 else f"{value:.0f} m"

"""Voxel grids over point clouds: which voxel each point falls in, and the points grouped by voxel.

The grid is anchored at the local frame's zero, not at a cloud's minimum, so that two chunks of one
cloud (or a chunk and the whole cloud) put a point in the same voxel: streaming relies on that.
Grouping packs the voxel index and the point index into one int64 and sorts that with `np.sort`
(SIMD quicksort, several times faster than a stable `argsort`); the point index in the low bits
makes the order within a voxel the file order, so "first point of each voxel" is the group's head.
"""
from __future__ import annotations

import numpy as np

_INT32_LIMIT = 2**31 - 1


def column_bounds(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of each column of an (N, k) array with N >= 1, in its dtype. Column by column:
    a reduction along axis 0 of an (N, 3) array is several times slower than three of a column."""
    columns = range(a.shape[1])
    return (np.array([a[:, k].min() for k in columns], a.dtype),
            np.array([a[:, k].max() for k in columns], a.dtype))


def voxel_cells(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N, 3) int32 voxel coordinates floor(xyz / voxel_m) of each point (xyz in metres, local frame).

    Raises ValueError when a coordinate lies more than 2**31 voxels from the origin."""
    xyz = np.asarray(xyz, dtype=np.float32)
    if len(xyz):
        mins, maxs = column_bounds(xyz)
        reach = max(-mins.min(), maxs.max())
        if reach / voxel_m >= _INT32_LIMIT:
            raise ValueError(f"coordinates reach {reach:.3g} m: more than 2**31 voxels of {voxel_m} m")
    scaled = xyz / np.float32(voxel_m)
    np.floor(scaled, out=scaled)
    return scaled.astype(np.int32)


def voxel_grid(xyz: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, dims): the lowest voxel (3,) int64 and the shape (3,) int64 of the bounding grid of the
    voxels of edge `voxel_m` metres that hold points of `xyz` (N >= 1 points).

    Raises ValueError when a coordinate lies more than 2**31 voxels from the origin."""
    xyz = np.asarray(xyz, dtype=np.float32)
    scale = np.float32(voxel_m)
    mins, maxs = column_bounds(xyz)
    reach = float(max(-mins.min(), maxs.max()))
    if reach / voxel_m >= _INT32_LIMIT:
        raise ValueError(f"coordinates reach {reach:.3g} m: more than 2**31 voxels of {voxel_m} m")
    # floor(x / voxel) is monotonic in x: the extreme points give the extreme voxels
    lo = np.floor(mins / scale).astype(np.int64)
    return lo, np.floor(maxs / scale).astype(np.int64) - lo + 1


def voxel_keys(xyz: np.ndarray, voxel_m: float, chunk_points: int = 262_144, narrow: bool = True,
               grid: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each point's voxel of edge `voxel_m` metres (the voxel of `voxel_cells`) as one linear index
    into the bounding grid of the occupied voxels (`voxel_grid`; pass it as `grid` when known).

    Returns (keys (N,): uint32 when `narrow` and that grid has fewer than 2**32 cells, else int64;
    dims (nx, ny, nz) int64 of the grid; key = (ix * ny + iy) * nz + iz from the grid's lowest
    corner). Computed `chunk_points` at a time into one array: no (N, 3) temporaries, and each
    block's stay in the CPU cache (several times faster than blocks of millions of points).
    Raises ValueError when a coordinate lies more than 2**31 voxels from the origin or the grid
    has 2**63 cells or more.
    """
    xyz = np.asarray(xyz, dtype=np.float32)   # the voxel of a point is that of its float32 coordinates
    n = len(xyz)
    if n == 0:
        return np.zeros(0, np.uint32 if narrow else np.int64), np.ones(3, np.int64)
    lo, dims = grid if grid is not None else voxel_grid(xyz, voxel_m)
    size = np.prod(dims, dtype=np.float64)
    if size >= 2.0**63:
        raise ValueError(f"the cloud spans more than 2**63 voxels of {voxel_m} m")
    scale = np.float32(voxel_m)
    keys = np.empty(n, np.uint32 if narrow and size < 2.0**32 else np.int64)
    # the key is linear in the voxel: the grid's corner comes off as one constant
    corner = int((lo[0] * dims[1] + lo[1]) * dims[2] + lo[2])
    for start in range(0, n, chunk_points):
        scaled = xyz[start:start + chunk_points] / scale
        np.floor(scaled, out=scaled)
        cells = scaled.astype(np.int64)
        key = cells[:, 0] * dims[1]
        key += cells[:, 1]
        key *= dims[2]
        key += cells[:, 2]
        key -= corner
        keys[start:start + chunk_points] = key
    return keys, dims


def sort_by_cell(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Order the rows of `cells` (N, 3) int by cell, and by row index within a cell.

    Returns (order: row indices in that order, linear: each ordered row's cell as a linear index
    into the cells' bounding grid, dims: (nx, ny, nz) int64 of that grid; linear is None when the
    grid has more than 2**63 cells, and then order comes from a lexicographic sort).
    """
    n = len(cells)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.ones(3, np.int64)
    lo, hi = (b.astype(np.int64) for b in column_bounds(cells))
    dims = hi - lo + 1
    if np.prod(dims, dtype=np.float64) >= 2.0**63:
        return np.lexsort((np.arange(n), cells[:, 2], cells[:, 1], cells[:, 0])), None, dims
    # one int64 array, updated in place: at 50 M points every temporary costs 400 MB
    linear = cells[:, 0].astype(np.int64)
    linear -= lo[0]
    for k in (1, 2):
        linear *= dims[k]
        linear += cells[:, k]
        linear -= lo[k]
    index_bits = max(1, int(n - 1).bit_length())
    voxel_bits = int(np.prod(dims, dtype=np.float64) - 1).bit_length()
    if index_bits + voxel_bits <= 63:
        linear <<= index_bits
        linear |= np.arange(n, dtype=np.int64)
        linear.sort()
        order = linear & ((1 << index_bits) - 1)
        linear >>= index_bits
        return order, linear, dims
    order = np.argsort(linear, kind="stable")
    return order, linear[order], dims


def group_starts(cells: np.ndarray, order: np.ndarray, linear: np.ndarray | None) -> np.ndarray:
    """Positions in `order` where a new cell begins (the output of `sort_by_cell`)."""
    if len(order) == 0:
        return np.zeros(0, np.int64)
    if linear is not None:
        change = linear[1:] != linear[:-1]
    else:
        ordered = cells[order]
        change = (ordered[1:] != ordered[:-1]).any(axis=1)
    return np.flatnonzero(np.concatenate([[True], change]))


def voxel_thin_indices(xyz: np.ndarray, voxel_m: float, chunk_points: int = 262_144) -> np.ndarray:
    """Indices (ascending) of the first point of each occupied voxel of edge `voxel_m` metres.

    One int64 per point: the voxel key (`voxel_keys`) with the point index in the low bits,
    sorted; a grid too large for that falls back to `sort_by_cell`."""
    n = len(xyz)
    if n == 0:
        return np.zeros(0, np.int64)
    grid = voxel_grid(xyz, voxel_m)
    index_bits = max(1, int(n - 1).bit_length())
    if int(np.prod(grid[1], dtype=np.float64) - 1).bit_length() + index_bits <= 63:
        keys, _ = voxel_keys(xyz, voxel_m, chunk_points, narrow=False, grid=grid)
        keys <<= index_bits
        for start in range(0, n, chunk_points):
            keys[start:start + chunk_points] |= np.arange(start, min(start + chunk_points, n), dtype=np.int64)
        keys.sort()
        first = [np.zeros(1, np.int64)]   # where a voxel begins, found block by block (in cache)
        for start in range(1, n, chunk_points):
            voxel = keys[start - 1:start + chunk_points] >> index_bits
            first.append(np.flatnonzero(voxel[1:] != voxel[:-1]) + start)
        heads = keys[np.concatenate(first)]
        heads &= (1 << index_bits) - 1
        heads.sort()
        return heads
    cells = voxel_cells(xyz, voxel_m)
    order, linear, _ = sort_by_cell(cells)
    if linear is not None:
        cells = None  # 12 bytes per point freed before the group starts are found
    return np.sort(order[group_starts(cells, order, linear)])


def voxel_groups(xyz: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The points grouped by voxel of edge `voxel_m` metres, with one sort.

    Returns (order: point indices sorted by voxel, voxel: the sorted voxels' linear indices in the
    occupied cells' bounding grid (unique, ascending), counts: points per voxel, dims: (nx, ny, nz)
    of that grid).
    """
    cells = voxel_cells(xyz, voxel_m)
    order, linear, dims = sort_by_cell(cells)
    if linear is None:
        raise ValueError(f"the cloud spans more than 2**63 voxels of {voxel_m} m")
    starts = group_starts(cells, order, linear)
    counts = np.diff(np.append(starts, len(order)))
    return order, linear[starts], counts, dims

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


def voxel_cells(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N, 3) int32 voxel coordinates floor(xyz / voxel_m) of each point (xyz in metres, local frame).

    Raises ValueError when a coordinate lies more than 2**31 voxels from the origin."""
    xyz = np.asarray(xyz, dtype=np.float32)
    if len(xyz):
        reach = max(max(-xyz[:, k].min(), xyz[:, k].max()) for k in range(3))  # columns: see sort_by_cell
        if reach / voxel_m >= _INT32_LIMIT:
            raise ValueError(f"coordinates reach {reach:.3g} m: more than 2**31 voxels of {voxel_m} m")
    scaled = xyz / np.float32(voxel_m)
    np.floor(scaled, out=scaled)
    return scaled.astype(np.int32)


def sort_by_cell(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Order the rows of `cells` (N, 3) int by cell, and by row index within a cell.

    Returns (order: row indices in that order, linear: each ordered row's cell as a linear index
    into the cells' bounding grid, dims: (nx, ny, nz) int64 of that grid; linear is None when the
    grid has more than 2**63 cells, and then order comes from a lexicographic sort).
    """
    n = len(cells)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.ones(3, np.int64)
    # column by column: a reduction along axis 0 of an (N, 3) array is several times slower
    lo = np.array([cells[:, k].min() for k in range(3)], dtype=np.int64)
    dims = np.array([cells[:, k].max() for k in range(3)], dtype=np.int64) - lo + 1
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


def voxel_thin_indices(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices (ascending) of the first point of each occupied voxel of edge `voxel_m` metres."""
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

"""Rasters that stages compute and the GUI shows (plan density per storey, elevation per wall).

Convention for every raster: `image[row, col]` with row = index along the second axis (y in a plan,
z in an elevation) increasing upwards, col = index along the first axis (x, or u along a wall).
Cell (row, col) covers [x0 + col*cell_m, x0 + (col+1)*cell_m) x [y0 + row*cell_m, ...).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class Grid:
    """A regular 2D grid: lower-left corner (x0, y0) in metres, cell size in metres, shape (rows, cols)."""

    x0: float
    y0: float
    cell_m: float
    rows: int
    cols: int

    @classmethod
    def covering(cls, xmin: float, ymin: float, xmax: float, ymax: float, cell_m: float,
                 margin_cells: int = 2) -> "Grid":
        """The grid of `cell_m` cells that covers the box with `margin_cells` cells to spare."""
        x0 = np.floor(xmin / cell_m) * cell_m - margin_cells * cell_m
        y0 = np.floor(ymin / cell_m) * cell_m - margin_cells * cell_m
        cols = int(np.ceil((xmax - x0) / cell_m)) + margin_cells
        rows = int(np.ceil((ymax - y0) / cell_m)) + margin_cells
        return cls(float(x0), float(y0), float(cell_m), max(rows, 1), max(cols, 1))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in metres."""
        return (self.x0, self.y0, self.x0 + self.cols * self.cell_m, self.y0 + self.rows * self.cell_m)

    def cell_index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flat cell index, inside mask) of coordinates; flat = row * cols + col."""
        col = np.floor((x - self.x0) / self.cell_m).astype(np.int64)
        row = np.floor((y - self.y0) / self.cell_m).astype(np.int64)
        inside = (col >= 0) & (col < self.cols) & (row >= 0) & (row < self.rows)
        return row * self.cols + col, inside

    def count(self, x: np.ndarray, y: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Point counts per cell as (rows, cols) int64, added to `out` when given (chunks add up)."""
        flat, inside = self.cell_index(x, y)
        counts = np.bincount(flat[inside], minlength=self.rows * self.cols).reshape(self.rows, self.cols)
        if out is None:
            return counts
        out += counts
        return out

    def centres(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of cell centres."""
        return self.x0 + (cols + 0.5) * self.cell_m, self.y0 + (rows + 0.5) * self.cell_m


def clipped_cell_index(grid: Grid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Flat cell index of coordinates inside `grid` (clipped to its border)."""
    inv = np.float32(1.0 / grid.cell_m)
    # int32 until the last step: half the memory traffic (local coordinates are far from 2**31 cells)
    col = ((x - np.float32(grid.x0)) * inv).astype(np.int32)
    row = ((y - np.float32(grid.y0)) * inv).astype(np.int32)
    np.clip(col, 0, grid.cols - 1, out=col)
    np.clip(row, 0, grid.rows - 1, out=row)
    flat = row.astype(np.intp)
    flat *= grid.cols
    flat += col
    return flat


def add_counts(out: np.ndarray, index: np.ndarray, weights: np.ndarray | None = None) -> None:
    """out.flat[index] += 1 (or += weights), in place and in out's own dtype (out: C-contiguous).

    One np.bincount over the span [index.min(), index.max()] only: a chunk of a scan usually covers
    a small part of a site's raster, so the cost follows the chunk, not the raster."""
    if len(index) == 0:
        return
    lo, hi = int(index.min()), int(index.max()) + 1
    part = out.reshape(-1)[lo:hi]
    np.add(part, np.bincount(index - lo if lo else index, weights, hi - lo), out=part, casting="unsafe")


def true_runs(flags: np.ndarray, bridge: int = 0) -> list[tuple[int, int]]:
    """[start, end) index runs of True in a 1D array, joining runs separated by at most `bridge`
    False entries."""
    idx = np.flatnonzero(flags)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > bridge + 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    return list(zip(starts.tolist(), ends.tolist()))


class HeldCounts:
    """Flat raster indices held, then counted into `out` all at once: when `max_held` are held, and
    on `flush`. A chunk of a scan reaches rows across a whole site, so counting each chunk alone
    costs the site's span every time; counting many together costs it once.
    count(out, index): how indices are counted (default `add_counts`)."""

    def __init__(self, out: np.ndarray, max_held: int = 32_000_000,
                 count: Callable[[np.ndarray, np.ndarray], None] | None = None):
        self.out, self.max_held, self.count = out, max_held, count or add_counts
        self.parts: list[np.ndarray] = []
        self.held = 0

    def add(self, index: np.ndarray) -> None:
        self.parts.append(index)
        self.held += len(index)
        if self.held >= self.max_held:
            self.flush()

    def flush(self) -> None:
        if self.parts:
            self.count(self.out, np.concatenate(self.parts))
            self.parts, self.held = [], 0


@dataclass
class PlanRaster:
    """A storey's plan: point density of its wall band and the binary wall mask (both (rows, cols))."""

    storey_id: str
    grid: Grid
    density: np.ndarray
    mask: np.ndarray
    threshold: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass
class ElevationRaster:
    """A wall seen face-on: u along the axis from its start (grid x), z up from the storey elevation
    (grid y). `faces` holds density images for "left" (the side of Wall.normal), "right" and "inside"
    (the space within the wall's thickness); profiles are densities summed over rows / columns."""

    wall_id: str
    grid: Grid
    faces: dict[str, np.ndarray]
    u_profile: np.ndarray
    z_profile: np.ndarray
    extra: dict = field(default_factory=dict)

"""The z histogram of a cloud and z-bin labels: the common currency of every pass over the points."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def bin_labels(z: np.ndarray, z0: float, bin_m: float, table: np.ndarray) -> np.ndarray:
    """Per point, `table[z bin]` (bins of `bin_m` from `z0`; points outside the table get -1).

    The z bins are the common currency of every pass: a label table built once per stage turns
    "is this point in band k" into one integer look-up per point."""
    return padded_table(table)[z_bins(z, z0, bin_m, len(table))]


def z_bins(z: np.ndarray, z0: float, bin_m: float, n_bins: int) -> np.ndarray:
    """(n,) int32 z bin of each point (bins of `bin_m` from `z0`) plus one, clipped to [0, n_bins + 1]:
    an index into a `padded_table`, so that one bin computation serves several tables."""
    b = ((z - np.float32(z0)) * np.float32(1.0 / bin_m)).astype(np.int32)
    np.clip(b, -1, n_bins, out=b)
    b += 1
    return b


def padded_table(table: np.ndarray) -> np.ndarray:
    """A `bin_labels` table with a -1 label on both sides, for indices from `z_bins`."""
    return np.concatenate([[-1], table, [-1]]).astype(table.dtype)


@dataclass
class ZHistogram:
    """Point counts per z bin of `bin_m` metres starting at `z0`, and the plan bounds of the points;
    grows as chunks are added."""

    bin_m: float
    z0: float = 0.0
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    xy_min: np.ndarray = field(default_factory=lambda: np.full(2, np.inf))
    xy_max: np.ndarray = field(default_factory=lambda: np.full(2, -np.inf))

    def add(self, xyz: np.ndarray) -> None:
        """Add a chunk of (n, 3) points."""
        if len(xyz) == 0:
            return
        z = xyz[:, 2]
        lo, hi = float(z.min()), float(z.max())
        if len(self.counts) == 0:
            self.z0 = float(np.floor(lo / self.bin_m) * self.bin_m)
        first = int(np.floor((lo - self.z0) / self.bin_m))
        if first < 0:  # grow downwards
            self.z0 += first * self.bin_m
            self.counts = np.concatenate([np.zeros(-first, np.int64), self.counts])
        idx = ((z - np.float32(self.z0)) * np.float32(1.0 / self.bin_m)).astype(np.intp)
        np.maximum(idx, 0, out=idx)
        n = max(int(np.floor((hi - self.z0) / self.bin_m)) + 2, len(self.counts))
        self.counts = np.pad(self.counts, (0, n - len(self.counts))) + np.bincount(idx, minlength=n)[:n]
        for axis in (0, 1):
            col = xyz[:, axis]
            self.xy_min[axis] = min(self.xy_min[axis], float(col.min()))
            self.xy_max[axis] = max(self.xy_max[axis], float(col.max()))

    @property
    def centres(self) -> np.ndarray:
        return self.z0 + (np.arange(len(self.counts)) + 0.5) * self.bin_m

    def table(self, ranges: list[tuple[float, float]], dtype=np.int16) -> np.ndarray:
        """A `bin_labels` table: label k for the bins whose centre lies in ranges[k] = (z_lo, z_hi),
        -1 elsewhere (later ranges win where ranges overlap)."""
        table = np.full(len(self.counts), -1, dtype=dtype)
        c = self.centres
        for k, (lo, hi) in enumerate(ranges):
            table[(c >= lo) & (c <= hi)] = k
        return table

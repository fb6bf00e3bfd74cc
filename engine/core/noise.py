"""How thick a scan's planar surfaces come out: its range noise (and drift, registration error) as
the data shows it, so that bands and tolerances follow the scanner instead of one scanner's figures.

`voxel_planes` fits a plane to the points of each voxel (covariance from bincount sums, O(N));
`surface_noise` takes the spread across the horizontal ones: a floor or a ceiling is flat within
millimetres, so what spreads it is the scanner (2-4 mm on a tripod TLS, 1-3 cm on a handheld SLAM
scanner, more where the trajectory drifted).
"""
from __future__ import annotations

import numpy as np

from cloud2ifc.engine.core.voxels import voxel_groups


def voxel_planes(xyz: np.ndarray, voxel_m: float, min_points: int, max_points: int = 2_000_000, seed: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The covariance of the points of each voxel of `voxel_m` metres holding at least `min_points`.

    At most `max_points` points (a reproducible random subsample) are used. Returns (eigenvalues
    (K, 3) ascending, m2; eigenvectors (K, 3, 3), column j the axis of eigenvalue j; counts (K,)
    points per voxel; centres (K, 3) mean point of each voxel in metres)."""
    if len(xyz) > max_points:
        # the picks are sorted below, so they need not be shuffled (the same set, 3x faster)
        pick = np.random.default_rng(seed).choice(len(xyz), max_points, replace=False, shuffle=False)
        xyz = xyz[np.sort(pick)]
    if len(xyz) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    order, _, counts, _ = voxel_groups(xyz, voxel_m)
    k = len(counts)
    inverse = np.empty(len(xyz), dtype=np.int64)
    inverse[order] = np.repeat(np.arange(k), counts)
    # centre per voxel first (sums of squares of large coordinates lose precision in float64 too)
    p = xyz.astype(np.float64)
    mean = np.stack([np.bincount(inverse, p[:, i], k) for i in range(3)], axis=1) / counts[:, None]
    d = p - mean[inverse]
    cov = np.empty((k, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.bincount(inverse, d[:, i] * d[:, j], k) / counts
    keep = counts >= min_points
    values, vectors = np.linalg.eigh(cov[keep])
    return values, vectors, counts[keep], mean[keep]


def surface_noise(xyz: np.ndarray, rows: np.ndarray | None = None, voxel_m: float = 0.5, min_points: int = 30, max_tilt_deg: float = 10.0,
                  max_flatness: float = 0.25, max_points: int = 300_000) -> float:
    """The typical spread (m, a standard deviation) of points across the horizontal surfaces of the
    scan: the median over the voxels of `voxel_m` whose plane (`voxel_planes`, at least
    `min_points` points) lies within `max_tilt_deg` of horizontal and is flat (smallest over middle
    eigenvalue at most `max_flatness`: no corner, no furniture edge) of the square root of the
    smallest eigenvalue, on at most `max_points` points (every k-th; only the points `rows`,
    indices, when given). Voxels of 0.5 m keep a plane spread by 3 cm of noise flat enough to be
    seen as one; the median leaves out the few voxels a surface shares with another. The points are
    counted on two grids half a voxel apart (the larger figure). 0.0 when no such voxel is seen."""
    spreads = []
    # every k-th point (a 50 M point cloud is not copied), shifted below on this sample only
    n = len(xyz) if rows is None else len(rows)
    step = max(1, -(-n // max_points))
    sample = xyz[::step] if rows is None else xyz[rows[::step]]
    # a surface lying on a voxel boundary is cut in two halves (each 0.6 as spread): on the grid
    # shifted by half a voxel it is whole, so the larger of the two grids' figures counts
    for shift in (0.0, 0.5 * voxel_m):
        values, vectors, _, _ = voxel_planes(sample + np.float32(shift), voxel_m, min_points, len(sample))
        if not len(values):
            continue
        up = np.abs(vectors[:, 2, 0]) >= np.cos(np.radians(max_tilt_deg))
        flat = values[:, 0] <= max_flatness * np.maximum(values[:, 1], 1e-12)
        if (up & flat).any():
            spreads.append(float(np.median(np.sqrt(np.maximum(values[up & flat, 0], 0.0)))))
    return max(spreads, default=0.0)

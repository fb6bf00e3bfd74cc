"""The point spacing a scan shows on its surfaces, and how point-count thresholds follow it.

A threshold in points (a face line needs so many, a voxel needs so many for a plane fit) holds for
scans as dense as the ones it was set on; a sparser scan (deduplicated, subsampled, a far or coarse
station) puts fewer points on the same surface. `count_scale` says by how much, from the measured
spacing, so such thresholds are densities (points per m2 at the reference spacing) in effect.
Exact repeats of points count as often as they occur, so a scan given twice measures half the
area per point and its thresholds double: the counts and their thresholds stay in step.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from cloud2ifc.engine.core.voxels import voxel_keys

#: The spacing (m) the engine's point-count thresholds were set at: that of the sparsest scans they
#: are known to work on unscaled, the real office scans as stored (every point twice: 2.5 and 2.8 cm
#: by `surface_spacing`; the simulated surveys measure 1.3-2.4 cm), taken between the two. Denser
#: scans keep the thresholds as they are; sparser ones scale them by `count_scale` (the demo scan,
#: 3.2 cm, runs at 67 % of them).
REFERENCE_SPACING_M = 0.0265


def surface_spacing(xyz: np.ndarray, rows: np.ndarray | None = None, voxel_m: float = 0.25,
                    max_points: int = 2_000_000) -> float:
    """The point spacing around the typical point of the scan (m): the points are counted per voxel
    of edge `voxel_m`, and the voxel holding the median point (voxels ordered by their count) holds
    n of them on a surface of about voxel_m**2, so the spacing is voxel_m / sqrt(n). Weighed by
    points, clutter, terrain and stray points (many voxels, few points each) hardly move it, and it
    hardly depends on `voxel_m` (real office scans: 2.5 cm at 0.25 m voxels, 2.6 cm at 0.5 m).
    Only the points `rows` (indices) count when given. At most `max_points` points (every k-th: a
    uniform thinning of the scan) are counted, the counts scaled back to the whole cloud. Raises
    ValueError on an empty cloud."""
    n = len(xyz) if rows is None else len(rows)
    if n == 0:
        raise ValueError("no points to measure a spacing on")
    step = -(-n // max_points)
    xyz = xyz[::step] if rows is None else xyz[rows[::step]]
    keys, _ = voxel_keys(xyz, voxel_m)
    keys.sort()
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    counts = np.sort(np.diff(np.append(starts, len(keys))))
    running = np.cumsum(counts)
    median_voxel = counts[np.searchsorted(running, 0.5 * running[-1])] * (n / len(xyz))
    return float(voxel_m / np.sqrt(median_voxel))


def count_scale(spacing_m: float, reference_spacing_m: float = REFERENCE_SPACING_M) -> float:
    """The factor (0, 1] by which a point-count threshold set at `reference_spacing_m` follows a
    scan of `spacing_m` (m, `surface_spacing`): the ratio of the two densities, (reference /
    spacing)**2, for a sparser scan; 1 for one as dense or denser (the thresholds then sit well
    below what a surface holds, and raising them would only drop small, far surfaces), and 1 for
    spacing 0: not measured (a project saved before the spacing was), the thresholds as set."""
    if spacing_m == 0:
        return 1.0
    if not spacing_m > 0:
        raise ValueError(f"point spacing must be a positive number of metres, got {spacing_m!r}")
    return float(min(1.0, (reference_spacing_m / spacing_m) ** 2))


def scaled_counts(group, names: tuple[str, ...], scale: float):
    """A copy of the parameter group `group` (a dataclass) with its point counts `names` times
    `scale` (`count_scale`)."""
    return dataclasses.replace(group, **{name: getattr(group, name) * scale for name in names})

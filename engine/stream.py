"""Clouds larger than memory: read the file(s) once, chunk by chunk, keeping one point per voxel.

A building scan of 200 million points holds far fewer distinct 1-2 cm voxels than points (stations
overlap, and near the scanner the points are much denser than the detection needs). Thinning while
reading gives an in-memory cloud that every stage then processes as usual. The rule is "the first
point in file order of each voxel", which does not depend on the chunk size: streaming a file gives
exactly `voxel_thin_indices` of the whole cloud read at once.
"""
from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from engine.model import PointCloud

_AXIS_BITS = 21
_AXIS_OFFSET = 1 << (_AXIS_BITS - 1)


def voxel_keys(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """One int64 key per point naming its voxel of edge `voxel_m` metres (local coordinates within
    +-1 048 576 voxels of the origin, i.e. +-10 km at 1 cm)."""
    idx = np.floor(xyz / np.float32(voxel_m)).astype(np.int64) + _AXIS_OFFSET
    if idx.size and (idx.min() < 0 or idx.max() >= (1 << _AXIS_BITS)):
        raise ValueError(f"coordinates span more than {(1 << _AXIS_BITS) * voxel_m:.0f} m at voxel {voxel_m} m")
    return (idx[:, 0] << (2 * _AXIS_BITS)) | (idx[:, 1] << _AXIS_BITS) | idx[:, 2]


def voxel_thin_indices(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices (ascending) of the first point of each occupied voxel."""
    _, first = np.unique(voxel_keys(xyz, voxel_m), return_index=True)
    first.sort()
    return first


def stream_thinned(chunks: Iterable[PointCloud], voxel_m: float = 0.01,
                   compact_every_points: int = 20_000_000,
                   on_chunk: Callable[[int], None] | None = None) -> PointCloud:
    """Thin a stream of chunks to one point per voxel (first in stream order) without holding the
    whole cloud.

    chunks: PointClouds in file order (their origins may differ: all are moved to the first one's).
    voxel_m: voxel edge in metres. compact_every_points: kept points buffered before the buffers are
    first merged; later merges wait until the buffer has doubled since the last one, so the merging
    costs O(n log n) in all however many chunks there are (memory: about 30 bytes per buffered
    point, at most twice the thinned cloud plus `compact_every_points`). on_chunk(points_read_so_far) is
    called after every chunk (progress; it may raise to cancel).
    Returns the thinned cloud with the attributes that every chunk carries.
    """
    origin = None
    kept: list[PointCloud] = []
    kept_keys: list[np.ndarray] = []
    buffered = read = 0
    compact_at = compact_every_points
    warnings: list[str] = []
    source = ""
    for chunk in chunks:
        if origin is None:
            origin, source = chunk.origin.copy(), chunk.source
        if not np.array_equal(chunk.origin, origin):
            shifted = chunk.xyz.astype(np.float64) + (chunk.origin - origin)
            chunk = PointCloud(shifted, origin, chunk.rgb, chunk.intensity, chunk.scan_index, chunk.source)
        warnings.extend(w for w in chunk.warnings if w not in warnings)
        keys = voxel_keys(chunk.xyz, voxel_m)
        _, first = np.unique(keys, return_index=True)
        first.sort()
        kept.append(chunk.subset(first))
        kept_keys.append(keys[first])
        buffered += len(first)
        read += len(chunk)
        if buffered > compact_at and len(kept) > 1:
            kept, kept_keys = _compact(kept, kept_keys)
            buffered = len(kept_keys[0])
            compact_at = max(compact_every_points, 2 * buffered)
        if on_chunk is not None:
            on_chunk(read)
    if origin is None:
        return PointCloud(np.zeros((0, 3), np.float32))
    kept, _ = _compact(kept, kept_keys)
    cloud = kept[0]
    cloud.source, cloud.warnings = source, warnings
    cloud.warnings.append(f"streamed {read:,} points, thinned to {len(cloud):,} (one per {voxel_m * 100:g} cm voxel)")
    return cloud


def _compact(clouds: list[PointCloud], keys: list[np.ndarray]) -> tuple[list[PointCloud], list[np.ndarray]]:
    """Merge buffered chunks into one, keeping the first point of each voxel in stream order."""
    all_keys = np.concatenate(keys)
    _, first = np.unique(all_keys, return_index=True)
    first.sort()
    merged = _concatenate(clouds).subset(first)
    return [merged], [all_keys[first]]


def _concatenate(clouds: list[PointCloud]) -> PointCloud:
    if len(clouds) == 1:
        return clouds[0]

    def cat(name):
        parts = [getattr(c, name) for c in clouds]
        return None if any(p is None for p in parts) else np.concatenate(parts)
    return PointCloud(np.concatenate([c.xyz for c in clouds]), clouds[0].origin, cat("rgb"), cat("intensity"),
                      cat("scan_index"), clouds[0].source)

"""Clouds larger than memory: read the file(s) once, chunk by chunk, keeping one point per voxel.

A building scan of 200 million points holds far fewer distinct 1-3 cm voxels than points (stations
overlap, and near the scanner the points are much denser than the detection needs). Thinning while
reading gives an in-memory cloud that every stage then processes as usual. The rule is "the first
point in file order of each voxel", which depends neither on the chunk size nor on how the file is
shared among processes: streaming gives exactly `voxel_thin_indices` of the whole cloud read at once.
"""
from __future__ import annotations

import collections
import itertools
import multiprocessing
import os
from typing import Callable, Iterable, Sequence

import numpy as np

from cloud2ifc.engine.core.parallel import default_jobs, small_pages
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.core.voxels import voxel_thin_indices


class _VoxelThinner:
    """Kept points (one per voxel, first in stream order) of the pieces added so far, in stream order.

    Pieces are buffered and merged when the buffer outgrows `compact_every_points`; later merges wait
    until the buffer has doubled since the last one, so merging costs O(n log n) in all however many
    pieces there are (memory: about 21 bytes per buffered point, at most twice the thinned cloud plus
    `compact_every_points`, and 28 bytes per point during a merge). A point's voxel is recomputed
    from its float32 coordinates whenever needed: the same values give the same voxel.
    """

    def __init__(self, voxel_m: float, compact_every_points: int):
        self.voxel_m = voxel_m
        self.compact_every_points = compact_every_points
        self.compact_at = compact_every_points
        self.clouds: list[PointCloud] = []
        self.buffered = 0
        self.points_read = 0
        self.origin: np.ndarray | None = None
        self.source = ""
        self.warnings: list[str] = []

    def add_chunk(self, chunk: PointCloud) -> None:
        """Thin one chunk of the stream and buffer what it keeps."""
        if self.origin is None:
            self.origin, self.source = chunk.origin.copy(), chunk.source
        if not np.array_equal(chunk.origin, self.origin):
            shifted = chunk.xyz.astype(np.float64) + (chunk.origin - self.origin)
            chunk = PointCloud(shifted, self.origin, chunk.rgb, chunk.intensity, chunk.scan_index, chunk.source,
                               chunk.warnings,
                               None if chunk.stations is None else chunk.stations + (chunk.origin - self.origin))
        self.add_thinned(chunk.subset(voxel_thin_indices(chunk.xyz, self.voxel_m)), len(chunk), chunk.warnings)

    def add_thinned(self, cloud: PointCloud, points_read: int, warnings: Sequence[str]) -> None:
        """Buffer a piece already thinned on its own."""
        if self.origin is None:
            self.origin, self.source = cloud.origin.copy(), cloud.source
        self.warnings.extend(w for w in warnings if w not in self.warnings)
        self.points_read += points_read
        if len(cloud) == 0:
            return
        self.clouds.append(cloud)
        self.buffered += len(cloud)
        if self.buffered > self.compact_at and len(self.clouds) > 1:
            self._compact()
            self.compact_at = max(self.compact_every_points, 2 * self.buffered)

    def _compact(self) -> None:
        merged = PointCloud.concatenate(self.clouds)
        self.clouds = []  # the pieces are copied: let them go before the sort's arrays are made
        merged = merged.subset(voxel_thin_indices(merged.xyz, self.voxel_m))
        self.clouds, self.buffered = [merged], len(merged)

    def result(self) -> PointCloud:
        """The thinned cloud (empty when nothing was added), with the warnings of every piece."""
        if not self.clouds:
            cloud = PointCloud(np.zeros((0, 3), np.float32), self.origin if self.origin is not None else np.zeros(3))
        else:
            self._compact()
            cloud = self.clouds[0]
        cloud.source, cloud.warnings = self.source, list(self.warnings)
        return cloud


def stream_thinned(chunks: Iterable[PointCloud], voxel_m: float = 0.01,
                   compact_every_points: int = 20_000_000,
                   on_chunk: Callable[[int], None] | None = None) -> PointCloud:
    """Thin a stream of chunks to one point per voxel (first in stream order) without holding the
    whole cloud.

    chunks: PointClouds in file order (their origins may differ: all are moved to the first one's).
    voxel_m: voxel edge in metres. compact_every_points: kept points buffered before the buffers are
    first merged (see _VoxelThinner). on_chunk(points_read_so_far) is called after every chunk
    (progress; it may raise to cancel).
    Returns the thinned cloud with the attributes that every chunk carries; its last warning says
    how many points were read and kept.
    """
    thinner = _VoxelThinner(voxel_m, compact_every_points)
    for chunk in chunks:
        thinner.add_chunk(chunk)
        if on_chunk is not None:
            on_chunk(thinner.points_read)
    return _finish(thinner)


def thinning_warning(points_read: int, points_kept: int, voxel_m: float) -> str:
    """What a thinned cloud's warnings say about it."""
    return f"read {points_read:,} points, thinned to {points_kept:,} (one per {voxel_m * 100:g} cm voxel)"


def _finish(thinner: _VoxelThinner) -> PointCloud:
    cloud = thinner.result()
    cloud.warnings.append(thinning_warning(thinner.points_read, len(cloud), thinner.voxel_m))
    return cloud


def stream_thinned_files(paths: Sequence[str], voxel_m: float = 0.01, *, chunk_points: int = 2_000_000,
                         unit_scale: float = 1.0, jobs: int = 1, compact_every_points: int = 20_000_000,
                         on_points: Callable[[int], None] | None = None) -> PointCloud:
    """Read point-cloud files once and thin them to one point per voxel (first in file order).

    jobs: processes sharing the work (0: `default_jobs()`). With jobs > 1 and every file of a
    seekable format (LAS/LAZ), each file is cut into point ranges that worker processes decode and
    thin on their own; the ranges are merged in file order, so the result is identical to jobs = 1
    (which reads in this process). Other formats are read here, chunk by chunk, whatever `jobs` says.
    voxel_m: voxel edge (m); chunk_points: points decoded at a time; unit_scale: metres per file
    unit. on_points(points_read_so_far) reports progress and may raise to cancel (the workers are
    then stopped). The workers are started with "spawn", so a script that calls this (or
    pipeline.run) with jobs != 1 needs the usual `if __name__ == "__main__":` guard.
    Returns the thinned cloud; its last warning says how many points were read and kept.
    """
    from cloud2ifc.engine.io import SEEKABLE_FORMATS, count_points, detect_format, iter_chunks
    paths = [os.fspath(p) for p in paths]
    jobs = jobs or default_jobs()
    if jobs <= 1 or any(detect_format(p) not in SEEKABLE_FORMATS for p in paths):
        return stream_thinned(iter_chunks(paths, chunk_points, unit_scale=unit_scale), voxel_m,
                              compact_every_points, on_points)
    # every range must use the origin that a sequential read takes from the first valid point
    origin = next(iter(iter_chunks(paths[0], 65536, unit_scale=unit_scale, with_colour=False))).origin
    ranges = []
    for scan_base, path in enumerate(paths):  # a LAS/LAZ file is one scan
        n = count_points(path)
        if n == 0:  # as a sequential read says
            raise InputError(path, "contains no points")
        step = max(chunk_points, -(-n // (4 * jobs)))  # 4 ranges per job: an even load and regular progress
        ranges += [(path, start, min(start + step, n), scan_base) for start in range(0, n, step)]
    thinner = _VoxelThinner(voxel_m, compact_every_points)
    worker_compact = max(1, compact_every_points // jobs)
    context = multiprocessing.get_context("spawn")  # no fork: the GUI calls this from a thread
    pool = context.Pool(jobs)
    submit = lambda path, start, stop, scan_base: pool.apply_async(   # noqa: E731
        _thin_range, (path, start, stop, scan_base, voxel_m, chunk_points, unit_scale, origin, worker_compact))
    try:
        # at most jobs + 1 ranges in flight: when this process merges slowly (a busy machine), the
        # workers' results must wait in the workers, not pile up here
        todo = iter(ranges)
        pending = collections.deque(submit(*r) for r in itertools.islice(todo, jobs + 1))
        while pending:  # in file order: the first point of a voxel stays the first
            result = pending.popleft()
            while on_points is not None and not result.ready():
                result.wait(0.25)
                on_points(thinner.points_read)  # a cancel is seen within a quarter second
            cloud, points_read = result.get()
            pending.extend(submit(*r) for r in itertools.islice(todo, 1))
            thinner.add_thinned(cloud, points_read, cloud.warnings)
            if on_points is not None:
                on_points(thinner.points_read)
        pool.close()
    except BaseException:
        pool.terminate()  # a cancel or an error must not wait for ranges still being decoded
        raise
    finally:
        pool.join()
    return _finish(thinner)


def _thin_range(path: str, start: int, stop: int, scan_base: int, voxel_m: float, chunk_points: int,
                unit_scale: float, origin: np.ndarray, compact_every_points: int
                ) -> tuple[PointCloud, int]:
    """Worker: (thinned cloud, points read) of points [start, stop) of one file."""
    from cloud2ifc.engine.io import iter_chunks
    thinner = _VoxelThinner(voxel_m, compact_every_points)
    with small_pages():
        for chunk in iter_chunks(path, chunk_points, unit_scale=unit_scale, origin=origin,
                                 point_range=(start, stop), scan_base=scan_base):
            thinner.add_chunk(chunk)
        cloud = thinner.result()
    if len(cloud) == 0:
        cloud.origin = np.asarray(origin, dtype=np.float64)
    return cloud, thinner.points_read

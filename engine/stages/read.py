"""Read: the scan file(s) -> one PointCloud in a local frame (product "cloud").

A file larger than `io.thin_above_points` is read once, chunk by chunk, and thinned to one point per
`io.thin_voxel_m` voxel while reading (engine/io/stream.py), so every later stage works on a cloud
in memory whatever the file's size. A cloud written in millimetres is recognised and scaled.
"""
from __future__ import annotations

import numpy as np

from cloud2ifc.engine.core.memory import MemoryBudget, fit_chunk_points
from cloud2ifc.engine.core.parallel import default_jobs
from cloud2ifc.engine.core.progress import StageContext
from cloud2ifc.engine.core.voxels import column_bounds, voxel_thin_indices
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import StageResult

#: No building is 300 m tall and 300 m wide: a cloud that spans more in both, in file units, is in mm.
MAX_BUILDING_SPAN_M = 300.0


def run(sources: list[str], given_cloud: PointCloud | None, params: Params, ctx: StageContext) -> StageResult:
    """Read `sources` (or take `given_cloud`, a cloud already in memory) with the `io` parameters.

    Returns products {"cloud": PointCloud}, diagnostics {"points_in_files": points the files hold
    (their headers' counts; for text, the valid points read) before any thinning}; warnings carry the
    reader's warnings (thinning, units)."""
    if given_cloud is not None:
        return StageResult({"cloud": given_cloud}, {"points_in_files": len(given_cloud)}, [])
    from cloud2ifc.engine.io import count_points, distinct_files, read_cloud
    if not sources:
        raise InputError("", "no input file given")
    sources, repeated = distinct_files(sources)   # the same scan given twice counts once
    io = params.io
    counts = [count_points(p) for p in sources]
    total = sum(c for c in counts if c is not None)
    if all(c is not None for c in counts) and total > io.thin_above_points:
        # Too large for memory: read once, chunk by chunk, keeping one point per voxel.
        from cloud2ifc.engine.io import header_bounds
        from cloud2ifc.engine.io.stream import stream_thinned_files
        unit_scale, unit_warning = io.unit_scale, None
        bounds = header_bounds(sources) if io.detect_millimetres and unit_scale == 1.0 else None
        if bounds is not None and looks_like_millimetres(bounds[1] - bounds[0]):
            # the voxel is in metres: a file in millimetres must be scaled while it is read
            unit_scale, unit_warning = 1e-3, millimetre_warning(sources[0], bounds[1] - bounds[0])
        jobs = io.jobs or default_jobs()
        chunk_points, chunk_warning = fit_chunk_points(MemoryBudget.of(io.memory_budget_gb), io.chunk_points,
                                                       jobs + 1, sources[0])
        cloud = stream_thinned_files(sources, io.thin_voxel_m, chunk_points=chunk_points,
                                     unit_scale=unit_scale, jobs=jobs,
                                     on_points=lambda read: ctx.report(read / max(total, 1)))
        cloud.warnings += [w for w in (unit_warning, chunk_warning) if w]
        points_in_files = total
    else:
        ctx.report(0.1)
        cloud = read_cloud(sources if len(sources) > 1 else sources[0], unit_scale=io.unit_scale)
        points_in_files = len(cloud)
        if len(cloud) > io.thin_above_points:  # a text file: its size was unknown before reading
            from cloud2ifc.engine.io.stream import thinning_warning
            n_read = len(cloud)
            cloud = cloud.subset(voxel_thin_indices(cloud.xyz, io.thin_voxel_m))
            cloud.warnings.append(thinning_warning(n_read, len(cloud), io.thin_voxel_m))
    if len(cloud) == 0:
        raise InputError(cloud.source or sources[0], "the file holds no valid points")
    if io.detect_millimetres and io.unit_scale == 1.0:
        cloud = rescale_if_millimetres(cloud)
    return StageResult({"cloud": cloud}, {"points_in_files": points_in_files}, repeated + list(cloud.warnings))


def rescale_if_millimetres(cloud: PointCloud) -> PointCloud:
    """The cloud in metres: scaled by 0.001 (and the scaling added to its warnings) when its spans
    look like millimetres (`looks_like_millimetres`), else `cloud` itself."""
    lo, hi = column_bounds(cloud.xyz)
    # the span of all but the outermost 0.1 % of the points: a few glitch returns at the survey
    # origin must not make a building in metres look like millimetres
    sample = cloud.xyz[::max(1, len(cloud) // 1_000_000)]
    inner = np.quantile(sample, [0.001, 0.999], axis=0)
    if not looks_like_millimetres(inner[1] - inner[0]):
        return cloud
    span = hi - lo
    scaled = PointCloud((cloud.xyz.astype(np.float64) - lo) * 1e-3, (cloud.origin + lo) * 1e-3, cloud.rgb,
                        cloud.intensity, cloud.scan_index, cloud.source, list(cloud.warnings),
                        None if cloud.stations is None else (cloud.stations - lo) * 1e-3)
    scaled.warnings.append(millimetre_warning(cloud.source, span))
    return scaled


def looks_like_millimetres(span: np.ndarray, max_building_span_m: float = MAX_BUILDING_SPAN_M) -> bool:
    """True for a cloud that spans (x, y, z in file units) more than a building can in metres, both
    in height and across."""
    return bool(span[2] > max_building_span_m and min(span[0], span[1]) > max_building_span_m)


def millimetre_warning(source: str, span: np.ndarray) -> str:
    return (f"{source or 'input'}: the cloud spans {span[0]:.0f} x {span[1]:.0f} x {span[2]:.0f} units, which "
            "looks like millimetres: scaled by 0.001 (set io.unit_scale to override)")

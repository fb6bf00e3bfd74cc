"""Runs the stages in order, reports progress, honours cancel, keeps every stage's diagnostics.

    state = run("scan.laz", Params(), progress=lambda fraction, stage: ..., cancel=lambda: False)
    state.building          # the Building
    state.diagnostics       # {stage name: what the stage computed along the way}
    state = run(state=state, params=new_params, start_stage="openings")   # re-run openings and later

A stage is a function `_stage_<name>(state, params, ctx)` that reads what earlier stages left in
`state` and stores its own results there. It never re-reads the file when it is not the first stage
to need points: the points come from `state.chunks()`, slices of the preprocessed cloud. A file
larger than `params.io.thin_above_points` is read once, chunk by chunk, and thinned to one point
per `params.io.thin_voxel_m` voxel while reading (engine/stream.py), so every stage after `read`
works on a cloud in memory whatever the file's size.

Diagnostics per stage (what the GUI draws):
  preprocess: dict (points_in, points_out, removed_by_crop/_thinning, removed_as_outliers, tilt_deg,
              levelling_rotation 3x3, dominant_direction_deg, direction_histogram, direction_bin_deg)
  slabs:      dict (z_hist_counts, z_hist_z0_m, z_bin_m, threshold (peak prominence), surfaces (list of
              dicts: z, role floor/ceiling/other, area_m2, points_above/below, reason), notes (rejected
              surfaces), surface_grid + surface_masks (plan occupancy per surface), levels, histogram)
  storeys:    dict (storeys: id, elevation, height, wall_band, assumed; warnings)
  plan:       {storey_id: engine.rasters.PlanRaster} (extra: coverage, n_slices, band_m)
  walls:      {storey_id: dict (families_deg, direction_histogram, family_labels image, faces (start,
              end, v, support), pairings, one_sided (with side evidence), footprint polygon)}
  elevation:  {wall_id: engine.rasters.ElevationRaster}
  openings:   {wall_id: dict (thresholds, rejected candidates with reasons)}
  spaces:     {storey_id: dict}
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from cloud2ifc.engine import __version__
from cloud2ifc.engine.errors import Cancelled, InputError
from cloud2ifc.engine.model import Building, PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.core.voxels import column_bounds

STAGES = ("read", "preprocess", "slabs", "storeys", "plan", "walls", "elevation", "openings", "spaces")

#: Rough share of the run time per stage, for a progress bar that moves evenly.
_STAGE_WEIGHT = {"read": 0.25, "preprocess": 0.1, "slabs": 0.1, "storeys": 0.01, "plan": 0.1,
                 "walls": 0.15, "elevation": 0.15, "openings": 0.1, "spaces": 0.04}

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


@dataclass
class PipelineState:
    """Everything a run produced; a later run can start from any stage of it."""

    sources: list[str] = field(default_factory=list)
    cloud: PointCloud | None = None          # preprocessed cloud when it fits in memory
    raw_cloud: PointCloud | None = None      # the cloud as read (preprocess always starts from it)
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    building: Building = field(default_factory=Building)
    diagnostics: dict[str, object] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    completed: list[str] = field(default_factory=list)

    def chunks(self, chunk_points: int = 2_000_000) -> Iterator[np.ndarray]:
        """The preprocessed points as (n, 3) float32 arrays in the local frame."""
        for start in range(0, len(self.cloud), chunk_points):
            yield self.cloud.xyz[start:start + chunk_points]


@dataclass
class _Context:
    progress: ProgressFn
    cancel: CancelFn
    stage: str = ""
    base: float = 0.0
    span: float = 0.0

    def report(self, fraction_of_stage: float) -> None:
        """Report progress inside the current stage and stop if the user cancelled."""
        if self.cancel():
            raise Cancelled(f"cancelled during {self.stage}")
        self.progress(min(1.0, self.base + self.span * max(0.0, min(1.0, fraction_of_stage))), self.stage)


def run(source: str | list[str] | PointCloud | None = None, params: Params | None = None,
        progress: ProgressFn | None = None, cancel: CancelFn | None = None, *,
        state: PipelineState | None = None, start_stage: str = "read",
        stop_after: str = "spaces") -> PipelineState:
    """Run the stages from `start_stage` to `stop_after` and return the new state.

    source: a path, several paths, or a PointCloud (ignored when re-running from `state`).
    params: stage parameters (defaults when None). progress(fraction 0..1, stage name) is called
    often; cancel() is polled at least once per chunk and raises `Cancelled` within about a second.
    The given `state` is never modified: a cancelled or failed run leaves no partial result.
    """
    params = params or Params()
    progress = progress or (lambda fraction, stage: None)
    cancel = cancel or (lambda: False)
    if start_stage not in STAGES or stop_after not in STAGES:
        raise ValueError(f"unknown stage {start_stage!r} or {stop_after!r}; stages are {STAGES}")
    first, last = STAGES.index(start_stage), STAGES.index(stop_after)
    if state is None:
        if first != 0:
            raise ValueError("re-running from a later stage needs the state of an earlier run")
        new = PipelineState()
        new.sources = _source_list(source)
        if isinstance(source, PointCloud):
            new.cloud = source
    else:
        missing = [s for s in STAGES[:first] if s not in state.completed]
        if missing:
            raise ValueError(f"cannot start at {start_stage}: stages {missing} have not run")
        new = _copy_state(state, keep=STAGES[:first])
    new.building.params = params.to_dict()
    new.building.software_version = __version__

    ctx = _Context(progress, cancel)
    todo = STAGES[first:last + 1]
    total_weight = sum(_STAGE_WEIGHT[s] for s in todo)
    done_weight = 0.0
    from cloud2ifc.engine.io.stream import small_pages
    with small_pages():   # every stage allocates large short-lived arrays
        for stage in todo:
            ctx.stage, ctx.base = stage, done_weight / total_weight
            ctx.span = _STAGE_WEIGHT[stage] / total_weight
            ctx.report(0.0)
            started = time.perf_counter()
            _STAGE_FUNCTIONS[stage](new, params, ctx)
            new.timings[stage] = time.perf_counter() - started
            new.completed.append(stage)
            done_weight += _STAGE_WEIGHT[stage]
    progress(1.0, "done")
    return new


def _source_list(source) -> list[str]:
    if source is None:
        raise ValueError("run() needs a source (path or PointCloud) or a state")
    if isinstance(source, PointCloud):
        return [source.source] if source.source else []
    if isinstance(source, (list, tuple)):
        return [str(s) for s in source]
    return [str(source)]


def _copy_state(state: PipelineState, keep: tuple[str, ...]) -> PipelineState:
    """A state holding only the results of the stages in `keep`; the point cloud is shared, not copied."""
    new = PipelineState(sources=list(state.sources), cloud=state.cloud, raw_cloud=state.raw_cloud,
                        origin=state.origin.copy())
    new.building = copy.deepcopy(state.building)
    new.diagnostics = {k: v for k, v in state.diagnostics.items() if k in keep}
    new.timings = {k: v for k, v in state.timings.items() if k in keep}
    new.completed = [s for s in state.completed if s in keep]
    for stage in STAGES[len(keep):]:
        for attr in _STAGE_OUTPUTS.get(stage, ()):
            setattr(new.building, attr, [])
    return new


#: Which Building lists each stage (re)creates, so a re-run from that stage starts them empty.
_STAGE_OUTPUTS = {"slabs": ("slabs",), "storeys": ("storeys",), "walls": ("walls",),
                  "openings": ("openings",), "spaces": ("spaces",)}


# ---------------------------------------------------------------------------------------------
# Stages. Each reads what earlier stages stored in `state` and stores its own results.
# ---------------------------------------------------------------------------------------------

def _stage_read(state: PipelineState, params: Params, ctx: _Context) -> None:
    if state.cloud is not None:
        state.raw_cloud = state.raw_cloud if state.raw_cloud is not None else state.cloud
        state.origin = state.cloud.origin.copy()
        state.building.origin = [float(v) for v in state.origin]
        return
    from cloud2ifc.engine.io import count_points, read_cloud
    if not state.sources:
        raise InputError("", "no input file given")
    counts = [count_points(p) for p in state.sources]
    total = sum(c for c in counts if c is not None)
    if all(c is not None for c in counts) and total > params.io.thin_above_points:
        # Too large for memory: read once, chunk by chunk, keeping one point per voxel.
        from cloud2ifc.engine.io import header_bounds
        from cloud2ifc.engine.io.stream import stream_thinned_files
        unit_scale, unit_warning = params.io.unit_scale, None
        bounds = header_bounds(state.sources) if params.io.detect_millimetres and unit_scale == 1.0 else None
        if bounds is not None and _looks_like_millimetres(bounds[1] - bounds[0]):
            # the voxel is in metres: a file in millimetres must be scaled while it is read
            unit_scale, unit_warning = 1e-3, _millimetre_warning(state.sources[0], bounds[1] - bounds[0])
        cloud = stream_thinned_files(state.sources, params.io.thin_voxel_m, chunk_points=params.io.chunk_points,
                                     unit_scale=unit_scale, jobs=params.io.jobs,
                                     on_points=lambda read: ctx.report(read / max(total, 1)))
        if unit_warning:
            cloud.warnings.append(unit_warning)
    else:
        ctx.report(0.1)
        cloud = read_cloud(state.sources if len(state.sources) > 1 else state.sources[0],
                           unit_scale=params.io.unit_scale)
        if len(cloud) > params.io.thin_above_points:  # a text file: its size was unknown before reading
            from cloud2ifc.engine.io.stream import thinning_warning
            from cloud2ifc.engine.core.voxels import voxel_thin_indices
            n_read = len(cloud)
            cloud = cloud.subset(voxel_thin_indices(cloud.xyz, params.io.thin_voxel_m))
            cloud.warnings.append(thinning_warning(n_read, len(cloud), params.io.thin_voxel_m))
    if len(cloud) == 0:
        raise InputError(cloud.source or state.sources[0], "the file holds no valid points")
    if params.io.detect_millimetres and params.io.unit_scale == 1.0:
        cloud = _rescale_if_millimetres(cloud)
    state.cloud = state.raw_cloud = cloud
    state.origin = cloud.origin.copy()
    state.building.warnings.extend(cloud.warnings)
    state.building.origin = [float(v) for v in state.origin]


def _rescale_if_millimetres(cloud: PointCloud, max_building_height_m: float = 300.0) -> PointCloud:
    """A building is not 300 m tall and 300 m wide; a cloud that is, with millimetre-like spans, was
    written in millimetres: scale it to metres and say so in its warnings."""
    lo, hi = column_bounds(cloud.xyz)
    span = hi - lo
    if not _looks_like_millimetres(span, max_building_height_m):
        return cloud
    scaled = PointCloud((cloud.xyz.astype(np.float64) - lo) * 1e-3, (cloud.origin + lo) * 1e-3, cloud.rgb,
                        cloud.intensity, cloud.scan_index, cloud.source, list(cloud.warnings))
    scaled.warnings.append(_millimetre_warning(cloud.source, span))
    return scaled


def _looks_like_millimetres(span: np.ndarray, max_building_height_m: float = 300.0) -> bool:
    """True for a cloud that spans (x, y, z file units) more than a building can in metres, both
    in height and across."""
    return bool(span[2] > max_building_height_m and min(span[0], span[1]) > max_building_height_m)


def _millimetre_warning(source: str, span: np.ndarray) -> str:
    return (f"{source or 'input'}: the cloud spans {span[0]:.0f} x {span[1]:.0f} x {span[2]:.0f} units, which "
            "looks like millimetres: scaled by 0.001 (set io.unit_scale to override)")


def _stage_preprocess(state: PipelineState, params: Params, ctx: _Context) -> None:
    """Crop, thin, drop outliers, level and find the dominant direction, always starting from the
    cloud as read (`state.raw_cloud`), so that re-running this stage never applies it twice."""
    from cloud2ifc.engine.stages import preprocess as pre
    p = params.preprocess
    diag: dict = {"points_in": None, "removed_by_crop": 0, "removed_by_thinning": 0,
                  "removed_as_outliers": 0, "levelling_rotation": np.eye(3).tolist(), "tilt_deg": 0.0}
    box_min = (p.crop_min_x, p.crop_min_y, p.crop_min_z)
    box_max = (p.crop_max_x, p.crop_max_y, p.crop_max_z)
    source = state.sources[0] if state.sources else ""
    cloud = state.raw_cloud if state.raw_cloud is not None else state.cloud
    diag["points_in"] = len(cloud)
    if p.crop_enabled:
        keep = pre.crop_mask(cloud.xyz, box_min, box_max)
        diag["removed_by_crop"] = int(len(cloud) - keep.sum())
        cloud = cloud.subset(keep)
    ctx.report(0.1)
    if p.voxel_m > 0:
        keep = pre.voxel_thin(cloud.xyz, p.voxel_m)
        diag["removed_by_thinning"] = int(len(cloud) - len(keep))
        cloud = cloud.subset(keep)
    ctx.report(0.3)
    if p.outlier_removal:
        keep = pre.outlier_mask(cloud.xyz, p.outlier_voxel_m, p.outlier_min_neighbours)
        diag["removed_as_outliers"] = int(len(cloud) - keep.sum())
        if not keep.all():
            cloud = cloud.subset(keep)
    ctx.report(0.6)
    sample = cloud.xyz
    if len(sample) == 0:
        raise InputError(source, f"no points left after preprocessing: {diag['points_in']} read, "
                                 f"{diag['removed_by_crop']} outside the crop box, {diag['removed_as_outliers']} "
                                 f"isolated (fewer than {p.outlier_min_neighbours} points in their 3x3x3 "
                                 f"neighbourhood of {p.outlier_voxel_m} m voxels)")
    normals, planarity, _, centres = pre.voxel_normals(sample, p.normal_voxel_m)
    rotation = np.eye(3)
    if p.level_frame:
        try:
            rotation, tilt, floor_z = pre.levelling_rotation(normals, planarity, centres)
        except ValueError:
            tilt, floor_z = 0.0, None
            state.building.warnings.append("no horizontal surface found to level the scan: frame left as read")
        diag["tilt_deg"], diag["floor_z_m"] = tilt, floor_z
        if tilt < p.level_min_tilt_deg:
            rotation = np.eye(3)
        else:
            normals = normals @ rotation.T
            state.building.warnings.append(f"scan levelled: its floor was tilted by {tilt:.3f} deg")
    diag["levelling_rotation"] = rotation.tolist()
    try:
        angle, direction_hist = pre.dominant_direction(normals, planarity, p.direction_bin_deg)
    except ValueError:
        angle, direction_hist = 0.0, np.zeros(int(round(90 / p.direction_bin_deg)))
        state.building.warnings.append("no walls seen by the direction estimate: building frame = local axes")
    diag["dominant_direction_deg"] = angle
    diag["direction_histogram"] = direction_hist
    diag["direction_bin_deg"] = p.direction_bin_deg
    if not np.allclose(rotation, np.eye(3)):
        cloud = PointCloud(cloud.xyz @ rotation.T.astype(np.float32), cloud.origin, cloud.rgb, cloud.intensity,
                           cloud.scan_index, cloud.source, list(cloud.warnings))
    state.cloud = cloud
    diag["points_out"] = len(cloud)
    state.diagnostics["preprocess"] = diag


def _stage_slabs(state: PipelineState, params: Params, ctx: _Context) -> None:
    from cloud2ifc.engine.stages import slabs as sl
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.stages.storeys import build_storeys
    p = params.slabs
    n = params.io.chunk_points
    source = state.sources[0] if state.sources else ""
    hist = sl.ZHistogram(p.z_bin_m)
    for chunk in state.chunks(n):
        hist.add(chunk)
        ctx.report(0.2)
    if hist.counts.sum() == 0:
        raise InputError(source, "the cloud has no points")
    surfaces, threshold = sl.find_surfaces(hist, p.min_surface_fraction, p.surface_half_width_m,
                                           p.max_surface_half_width_m)
    grid = Grid.covering(*hist.xy_min, *hist.xy_max, p.plan_cell_m)
    rasters = sl.SurfaceRasters.empty(surfaces, hist, grid, p.probe_m)
    from cloud2ifc.engine.io.stream import default_jobs, in_order
    for _, prepared in in_order(rasters.indices, state.chunks(n), default_jobs(max_jobs=2)):
        rasters.hold(prepared)
        ctx.report(0.6)
    rasters.refine(surfaces)
    sl.classify_surfaces(surfaces, rasters, p.min_surface_area_m2)
    levels, notes = sl.pair_levels(surfaces, params.storeys.min_height_m, params.storeys.max_height_m,
                                   p.min_thickness_m, p.max_thickness_m)
    reach = max(1, int(round(p.outline_reach_m / grid.cell_m)))
    index = {id(s): i for i, s in enumerate(surfaces)}
    for level in levels:
        level.extent = sl.building_extent(sl.storey_cover(level), rasters.above[index[id(level.floor)]] > 0, reach)
        if level.ceiling is not None:
            level.ceiling_extent = sl.building_extent(level.ceiling.mask, rasters.below[index[id(level.ceiling)]] > 0,
                                                      reach)
    warnings = []
    if not levels:
        largest = sorted(surfaces, key=lambda s: -s.count)[:5]
        found = "; ".join(f"z={s.z:.2f} m: {s.reason}" for s in largest) or "none"
        more = f" and {len(surfaces) - len(largest)} smaller ones" if len(surfaces) > len(largest) else ""
        warnings.append(f"{source or 'input'}: no floor found: no storeys (horizontal surfaces: {found}{more})")
    slabs = build_storeys(levels, hist, grid, default_slab_thickness_m=p.default_thickness_m,
                          outline_simplify_m=p.outline_simplify_m)[1] if levels else []
    state.building.slabs = slabs
    state.building.warnings.extend(warnings)
    state.diagnostics["slabs"] = {
        "z_hist_counts": hist.counts, "z_hist_z0_m": hist.z0, "z_bin_m": hist.bin_m,
        "threshold": threshold, "surfaces": [s.summary() for s in surfaces], "notes": notes,
        "surface_grid": grid, "surface_masks": [s.mask for s in surfaces],
        "levels": levels, "histogram": hist, "warnings": warnings}


def _stage_storeys(state: PipelineState, params: Params, ctx: _Context) -> None:
    from cloud2ifc.engine.stages.storeys import build_storeys
    d = state.diagnostics["slabs"]
    p = params.storeys
    storeys, _, warnings = build_storeys(d["levels"], d["histogram"], d["surface_grid"],
                                         bottom_above_floor_m=p.wall_band_bottom_m,
                                         below_ceiling_m=p.wall_band_below_ceiling_m,
                                         default_slab_thickness_m=params.slabs.default_thickness_m,
                                         outline_simplify_m=params.slabs.outline_simplify_m)
    state.building.storeys = storeys
    state.building.warnings.extend(warnings)
    state.diagnostics["storeys"] = {
        "storeys": [{"id": s.id, "elevation": s.elevation, "height": s.height,
                     "wall_band": (s.wall_band_bottom_m, s.wall_band_top_m), "assumed": list(s.assumed)}
                    for s in storeys], "warnings": warnings}


def _stage_plan(state: PipelineState, params: Params, ctx: _Context) -> None:
    from cloud2ifc.engine.stages.plan import BandAccumulator, full_height_share, plan_rasters
    from cloud2ifc.engine.core.rasters import Grid
    d = state.diagnostics["slabs"]
    if not d["levels"]:  # no storeys: nothing to rasterise (the slabs stage said why)
        state.diagnostics["plan"] = {}
        return
    sgrid = d["surface_grid"]
    footprint = np.any([level.footprint for level in d["levels"]], axis=0)
    rows, cols = np.nonzero(footprint)
    margin = 1.0  # exterior faces lie outside the scanned floors by up to a wall thickness
    x0, y0 = sgrid.centres(rows.min(), cols.min())
    x1, y1 = sgrid.centres(rows.max(), cols.max())
    pp = params.plan
    grid = Grid.covering(x0 - margin, y0 - margin, x1 + margin, y1 + margin, pp.cell_m)
    acc = BandAccumulator(state.building.storeys, grid, d["histogram"], pp.n_slices)
    for chunk in state.chunks(params.io.chunk_points):
        acc.add(chunk)
        ctx.report(0.5)
    # a sparse scan's walls scatter over small cells that each see a slice or two of the band:
    # the cell grows (whole multiples: the counts just add up) until most band points lie on
    # cells seen over the band's height
    share = full_height_share(acc, params.walls.min_height_fraction)
    best, best_share = acc, share
    for factor in range(2, int(pp.max_cell_m / pp.cell_m + 1e-9) + 1):
        if best_share >= pp.min_full_height_share:
            break
        coarse = acc.coarsened(factor)
        coarse_share = full_height_share(coarse, params.walls.min_height_fraction)
        if coarse_share > best_share:
            best, best_share = coarse, coarse_share
    if best is not acc:
        state.building.warnings.append(
            f"plan: {100 * share:.0f}% of the wall band points lie on {100 * pp.cell_m:.0f} cm cells seen over the "
            f"band's height (a sparse scan): plan cell raised to {100 * best.grid.cell_m:.0f} cm ({100 * best_share:.0f}%)")
    state.diagnostics["plan"] = plan_rasters(best, params.walls.min_height_fraction, pp.close_px)


def _stage_walls(state: PipelineState, params: Params, ctx: _Context) -> None:
    from shapely.geometry import Polygon
    from cloud2ifc.engine.stages import walls as wl
    from cloud2ifc.engine.stages.slabs import footprint_mask, mask_outline
    p = params.walls
    plan = state.diagnostics["plan"]
    if not plan:  # no storeys (the slabs stage said why): no walls
        state.building.walls, state.diagnostics["walls"] = [], {}
        return
    slabs_d = state.diagnostics["slabs"]
    dominant = float(state.diagnostics.get("preprocess", {}).get("dominant_direction_deg", 0.0))
    storeys = state.building.storeys
    labels, families, extents, occupied, diag = [], [], [], [], {}
    for storey in storeys:
        raster = plan[storey.id]
        line_deg, coherence = wl.orientations(raster.mask)
        fams, fam_hist = wl.direction_families(line_deg, coherence, raster.mask, raster.grid.cell_m, dominant,
                                               min_support_m=2 * p.min_length_m,
                                               tolerance_deg=p.angle_tolerance_deg)
        lab = wl.family_labels(line_deg, coherence, raster.mask, fams)
        rows, cols = np.nonzero(lab >= 0)
        x, y = raster.grid.centres(rows, cols)
        weight = raster.density[rows, cols].astype(np.float64)
        which = lab[rows, cols]
        fams = [wl.refine_angle(x[which == k], y[which == k], weight[which == k], f) for k, f in enumerate(fams)]
        rows, cols = np.nonzero(raster.density > 0)
        if len(rows):
            bx = np.array([cols.min(), cols.max() + 1, cols.max() + 1, cols.min()]) * raster.grid.cell_m + raster.grid.x0
            by = np.array([rows.min(), rows.min(), rows.max() + 1, rows.max() + 1]) * raster.grid.cell_m + raster.grid.y0
        else:
            bx = by = np.zeros(0)
        labels.append(lab)
        families.append(fams)
        extents.append((bx, by))
        occupied.append(wl.occupied_points(raster.density > 0, raster.grid))
        diag[storey.id] = {"families_deg": fams, "direction_histogram": fam_hist,
                           "family_labels": lab, "faces": [], "pairings": [], "one_sided": []}
    grid = next(iter(plan.values())).grid if plan else None
    # each family's arrays cover its walls and what a merge or a look behind a face may reach; a
    # sparse scan's coarser plan cell (see _stage_plan) coarsens the bins along the faces alike
    sparse_factor = max(1, int(round(grid.cell_m / params.plan.cell_m)))
    acc = wl.FaceAccumulator(grid, slabs_d["histogram"], storeys, labels, families, extents,
                             u_bin_m=0.1 * sparse_factor, top_below_ceiling_m=p.top_below_ceiling_m,
                             region_reach_m=0.5 * p.merge_gap_m + 1.0, occupied=occupied)
    for chunk in state.chunks(params.io.chunk_points):
        acc.add(chunk)
        ctx.report(0.5)
    sgrid = slabs_d["surface_grid"]
    walls = []
    for s_index, (storey, level) in enumerate(zip(storeys, slabs_d["levels"])):
        room = level.floor.mask | (level.ceiling.mask if level.ceiling is not None else False)
        inside = footprint_mask(room)
        outline = mask_outline(inside, sgrid, 0.05)
        room_polygon = Polygon(outline) if len(outline) >= 3 else None
        # the building's edge: where the slab above ends (a porch or terrace at floor level has
        # none); the floor's edge where there is no slab above (an attic under a pitched roof)
        edge = mask_outline(footprint_mask(level.ceiling.mask), sgrid, 0.05) if level.ceiling is not None else outline
        edge_polygon = Polygon(edge) if len(edge) >= 3 else None
        rows, cols = np.nonzero(inside)
        centre = np.array(sgrid.centres(rows, cols)).mean(axis=1) if len(rows) else np.zeros(2)
        per_family = []
        candidates = []   # per family, per region: (lines, faces)
        for k, regions in enumerate(acc.regions[s_index]):
            candidates.append([])
            for region in regions:
                arr, frame = region.arrays, region.frame
                lines = wl.face_lines(arr.labelled, min_points=2 * p.min_face_length_m / frame.u_bin_m)
                candidates[k].append((lines, wl.extract_faces(arr, frame, k, lines, p.min_face_length_m,
                                                              p.min_height_fraction, min_top_fraction=0.0)))
        # walls reach the ceiling, furniture does not; a scan whose faces are hardly ever seen just
        # below the ceiling (a sagging or unseen ceiling) cannot tell them apart that way
        use_top = wl.top_slice_usable([f for per_region in candidates for _, faces in per_region for f in faces],
                                      p.min_top_fraction)
        if not use_top:
            state.building.warnings.append(
                f"storey {storey.id}: wall faces are rarely seen just below the ceiling: walls were not "
                f"required to reach it (furniture may be taken for walls)")
        diag[storey.id]["top_slice_used"] = use_top
        diag[storey.id]["histogram_cells"] = int(sum(g.nv * g.nu for regions in acc.regions[s_index] for g in regions))
        region_of = {}   # id(piece) -> its region index: pieces of different regions never merge
        for k, regions in enumerate(acc.regions[s_index]):
            per_family.append([])
            for r, (region, (lines, faces)) in enumerate(zip(regions, candidates[k])):
                arr, frame = region.arrays, region.frame
                if use_top:
                    faces = [f for f in faces if f.top_fraction >= p.min_top_fraction]
                faces = wl.drop_furniture_faces(faces, arr, frame, lines)
                pieces, leftovers = wl.pair_faces(faces, p.min_thickness_m, p.max_thickness_m, p.min_face_length_m,
                                                  arr.counts, frame, arr.room, p.max_solid_thickness_m)

                def thickness_of(face, u0, u1, body_sign, frame=frame):
                    exterior = _beyond_is_outside(frame, 0.5 * (u0 + u1), face.v, body_sign, inside, sgrid)
                    return p.default_exterior_thickness_m if exterior else p.default_interior_thickness_m

                def side_of(face, u0, u1, frame=frame):
                    normal = frame.xy(0.0, 1.0) - frame.xy(0.0, 0.0)
                    towards_centre = float(np.dot(centre - frame.xy(0.5 * (u0 + u1), face.v), normal))
                    return (-1 if towards_centre > 0 else 1), "side not seen: wall placed towards the building centre"

                one_sided = wl.one_sided_pieces(leftovers, thickness_of, p.min_length_m, side_of)
                per_family[k] += pieces + one_sided
                region_of.update((id(q), r) for q in pieces + one_sided)
                d = diag[storey.id]
                d["faces"] += [f.as_dict(frame) for f in faces]
                d["pairings"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1}
                                  for q in pieces]
                d["one_sided"] += [{"family": k, "v_lo": q.v_lo, "v_hi": q.v_hi, "u0": q.u0, "u1": q.u1,
                                    "evidence": q.side_evidence} for q in one_sided]
        drafts = []
        frames = acc.frames[s_index]
        per_family = wl.drop_reveals(per_family, frames, p.merge_gap_m)
        per_family = [wl.drop_returns(pieces, p.max_thickness_m) for pieces in per_family]
        for k, pieces in enumerate(per_family):
            crossing = [q.body(frames[j]) for j, other in enumerate(per_family) if j != k for q in other]
            blocked = _crossing_test(frames[k], crossing)
            for r, region in enumerate(acc.regions[s_index][k]):
                def gap_is_wall(a, b, arr=region.arrays, frame=region.frame):
                    return wl.gap_shows_wall(arr, frame, a, b, p.min_top_fraction)
                mine = [q for q in pieces if region_of[id(q)] == r]
                merged = wl.drop_enclosed(wl.merge_collinear(mine, p.merge_gap_m, blocked=blocked,
                                                             gap_is_wall=gap_is_wall if use_top else None,
                                                             thickness_range_m=(p.min_thickness_m, p.max_thickness_m)))
                # the building's edge carries a façade on across glazing and a gable down to its low ends
                merged = wl.extend_along_outline(merged, frames[k], edge_polygon)
                drafts += wl.to_drafts(wl.drop_doubtful(merged, p.min_length_m, p.min_unseen_side_length_m), frames[k])
        wl.reach_across_doorways(drafts, plan[storey.id].density, plan[storey.id].grid, p.doorway_reach_m)
        wl.join_walls(drafts, p.join_tolerance_m)
        footprint = wl.footprint_polygon(drafts, room_polygon)
        for w in drafts:
            w.external = wl.is_exterior(w, footprint)
        diag[storey.id]["footprint"] = [list(c) for c in footprint.exterior.coords] if not footprint.is_empty else []
        walls += wl.make_walls(drafts, storey.id, storey.elevation, storey.height, 0, p.min_length_m)
    state.building.walls = walls
    state.diagnostics["walls"] = diag


def _crossing_test(frame, bodies, clearance_m: float = 0.03, beyond_m: float = 0.1):
    """blocked(a, b) for walls.merge_collinear: True when one of `bodies` (plan polygons of walls of
    other directions) runs across the gap between pieces a and b: it enters the gap (`clearance_m`
    inside their faces) and reaches `beyond_m` past both faces (a wall that passes through the line;
    a wall ending on it from one side, as at a T-junction, or a reveal does not split it)."""
    from shapely.geometry import Polygon
    from shapely.strtree import STRtree
    tree = STRtree(bodies) if bodies else None

    def rect(u0, u1, v0, v1):
        return Polygon([frame.xy(u0, v0), frame.xy(u1, v0), frame.xy(u1, v1), frame.xy(u0, v1)])

    def blocked(a, b) -> bool:
        if tree is None:
            return False
        u0, u1 = min(a.u1, b.u1), max(a.u0, b.u0)
        lo, hi = max(a.v_lo, b.v_lo), min(a.v_hi, b.v_hi)
        v0, v1 = lo + clearance_m, hi - clearance_m
        if v1 <= v0:
            v0 = v1 = 0.5 * (lo + hi)
            v1 += 1e-3
        gap = rect(u0, u1, v0, v1)
        below, above = rect(u0, u1, lo - beyond_m - 1e-3, lo - beyond_m), rect(u0, u1, hi + beyond_m, hi + beyond_m + 1e-3)
        return any(bodies[i].intersects(below) and bodies[i].intersects(above)
                   for i in tree.query(gap, predicate="intersects"))
    return blocked


def _beyond_is_outside(frame, u: float, v: float, sign: int, inside: np.ndarray, grid, probe_m: float = 0.45) -> bool:
    """True when `probe_m` beyond a face on side `sign` (+1 towards +v) lies outside the scanned
    storey (`inside`: its floor and ceiling area on `grid`): the face's wall is exterior."""
    x, y = frame.xy(u, v + sign * probe_m)
    col, row = int((x - grid.x0) / grid.cell_m), int((y - grid.y0) / grid.cell_m)
    return not (0 <= row < grid.rows and 0 <= col < grid.cols) or not inside[row, col]


def _stage_elevation(state: PipelineState, params: Params, ctx: _Context) -> None:
    """Per-wall elevation rasters from one pass over the points (chunks add up)."""
    from cloud2ifc.engine.stages.elevation import elevation_rasters
    walls = [w for w in state.building.walls if w.status != "rejected"]
    total = max(len(state.cloud), 1)

    def report(points_done: int) -> None:
        ctx.report(points_done / total)

    p = params.elevation
    rasters = elevation_rasters(state.chunks(params.io.chunk_points), walls, state.building.storeys,
                                cell_m=p.cell_m, face_margin_m=p.face_margin_m,
                                inside_margin_m=p.inside_margin_m, front_depth_m=p.front_depth_m,
                                label_cell_m=p.label_cell_m, report=report)
    state.diagnostics["elevation"] = rasters


def _stage_openings(state: PipelineState, params: Params, ctx: _Context) -> None:
    """Doors and windows from the elevation rasters only (never touches points, so it re-runs fast)."""
    from cloud2ifc.engine.stages.openings import detect_all_openings
    rasters = state.diagnostics.get("elevation")
    if rasters is None:
        raise ValueError("the openings stage needs the elevation stage's rasters")
    walls = [w for w in state.building.walls if w.status != "rejected"]
    openings, diagnostics = detect_all_openings(rasters, walls, params.openings, report=ctx.report)
    state.building.openings = openings
    state.diagnostics["openings"] = diagnostics


def _stage_spaces(state: PipelineState, params: Params, ctx: _Context) -> None:
    """Rooms per storey from the wall axes."""
    from cloud2ifc.engine.stages.spaces import detect_spaces
    if not params.spaces.enabled:
        state.building.spaces = []
        state.diagnostics["spaces"] = {"skipped": "spaces.enabled is false"}
        return
    spaces, diagnostics = detect_spaces(state.building.walls, state.building.storeys,
                                        axis_extension_m=params.spaces.axis_extension_m,
                                        min_area_m2=params.spaces.min_area_m2)
    state.building.spaces = spaces
    state.diagnostics["spaces"] = diagnostics


_STAGE_FUNCTIONS: dict[str, Callable[[PipelineState, Params, _Context], None]] = {
    "read": _stage_read, "preprocess": _stage_preprocess, "slabs": _stage_slabs, "storeys": _stage_storeys,
    "plan": _stage_plan, "walls": _stage_walls, "elevation": _stage_elevation, "openings": _stage_openings,
    "spaces": _stage_spaces,
}

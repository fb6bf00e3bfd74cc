"""Runs the stages in order, reports progress, honours cancel, keeps every stage's diagnostics.

    state = run("scan.laz", Params(), progress=lambda fraction, stage: ..., cancel=lambda: False)
    state.building          # the Building
    state.diagnostics       # {stage name: what the stage computed along the way}
    state = run(state=state, params=new_params, start_stage="openings")   # re-run openings and later

A stage is a function `_stage_<name>(state, params, ctx)` that reads what earlier stages left in
`state` and stores its own results there. It never re-reads the file when it is not the first stage
to need points: the points come from `state.chunks()` (the preprocessed cloud in memory, or the
file streamed chunk by chunk when it is larger than `params.io.max_in_memory_points`).

Diagnostics per stage (what the GUI draws):
  preprocess: dict (dominant_directions_deg, levelling rotation, points removed, ...)
  slabs:      dict (z_hist_counts, z_hist_z0_m, z_bin_m, threshold, surfaces, ...)
  storeys:    dict
  plan:       {storey_id: engine.rasters.PlanRaster}
  walls:      {storey_id: dict (face segments, pairings, ...)}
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

from engine import __version__
from engine.errors import Cancelled, InputError
from engine.model import Building, PointCloud
from engine.params import Params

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
    streamed: bool = False                    # True when points are streamed from `sources`
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    building: Building = field(default_factory=Building)
    diagnostics: dict[str, object] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    completed: list[str] = field(default_factory=list)
    chunk_transform: Callable[[np.ndarray], np.ndarray] | None = None  # set by preprocess when streaming

    def chunks(self, chunk_points: int = 2_000_000) -> Iterator[np.ndarray]:
        """The preprocessed points as (n, 3) float32 arrays in the local frame."""
        if self.cloud is not None:
            for start in range(0, len(self.cloud), chunk_points):
                yield self.cloud.xyz[start:start + chunk_points]
            return
        from engine.io import iter_chunks
        for path in self.sources:
            for chunk in iter_chunks(path, chunk_points):
                xyz = chunk.xyz.astype(np.float64) + (chunk.origin - self.origin)
                xyz = xyz.astype(np.float32)
                yield self.chunk_transform(xyz) if self.chunk_transform else xyz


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
    new = PipelineState(sources=list(state.sources), cloud=state.cloud, streamed=state.streamed,
                        origin=state.origin.copy(), chunk_transform=state.chunk_transform)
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
        state.origin = state.cloud.origin.copy()
        state.building.origin = [float(v) for v in state.origin]
        return
    from engine.io import count_points, read_cloud
    if not state.sources:
        raise InputError("", "no input file given")
    counts = [count_points(p) for p in state.sources]
    total = sum(c for c in counts if c is not None)
    if all(c is not None for c in counts) and total > params.io.max_in_memory_points:
        # Too large for memory: read once, chunk by chunk, keeping one point per voxel.
        from engine.io import iter_chunks
        from engine.stream import stream_thinned

        def all_chunks():
            for path in state.sources:
                yield from iter_chunks(path, params.io.chunk_points)
        cloud = stream_thinned(all_chunks(), params.io.stream_voxel_m,
                               on_chunk=lambda read: ctx.report(read / max(total, 1)))
    else:
        ctx.report(0.1)
        cloud = read_cloud(state.sources if len(state.sources) > 1 else state.sources[0],
                           unit_scale=params.io.text_unit_scale)
    state.cloud = cloud
    state.origin = cloud.origin.copy()
    state.building.warnings.extend(cloud.warnings)
    state.building.origin = [float(v) for v in state.origin]


# --- segmentation stages: preprocess, slabs, storeys, plan, walls (owned by the walls work) ---


# --- end of segmentation stages ---

# --- opening stages: elevation, openings, spaces (owned by the openings work) ---


# --- end of opening stages ---


def _not_built(stage: str):
    def stage_fn(state: PipelineState, params: Params, ctx: _Context) -> None:
        state.building.warnings.append(f"stage '{stage}' is not built yet: skipped")
        state.diagnostics[stage] = {"skipped": True}
    return stage_fn


_STAGE_FUNCTIONS: dict[str, Callable[[PipelineState, Params, _Context], None]] = {
    "read": _stage_read,
    **{name: _not_built(name) for name in STAGES[1:]},
}
# Segmentation stage registrations (one line per stage, e.g. _STAGE_FUNCTIONS["slabs"] = _stage_slabs):

# Opening stage registrations:


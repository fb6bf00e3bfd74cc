"""The one table of stages, and `run`: the stages in order, with progress, cancel and re-runs.

    state = run("scan.laz", Params(), progress=lambda fraction, stage: ..., cancel=lambda: False)
    state.building          # the Building
    state.products          # {product name: typed result} (engine/products.py)
    state.diagnostics       # {stage name: what the stage computed along the way, for display}
    state = run(state=state, params=new_params, start_stage=first_stage_for(old_params, new_params))

Each stage is one entry point `engine.stages.<name>.run(<products it needs>, params, ctx)` that
returns a `StageResult` (products, diagnostics, warnings). `STAGES` says, for every stage, which
parameter groups it reads and which products it takes and makes; the stage sees only the parameter
groups the table declares (reading another raises), so the table is the truth `first_stage_for`
relies on: a changed group re-runs every stage from the first one that reads it.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cloud2ifc.engine import __version__
from cloud2ifc.engine.core.memory import peak_resident_bytes
from cloud2ifc.engine.core.parallel import small_pages
from cloud2ifc.engine.core.progress import CancelFn, ProgressFn, StageContext
from cloud2ifc.engine.model import Building, PointCloud
from cloud2ifc.engine.params import Params
from cloud2ifc.engine.products import POINT_PRODUCTS
from cloud2ifc.engine.stages import elevation, openings, plan, preprocess, read, reveals, slabs, spaces, storeys, walls


@dataclass(frozen=True)
class Stage:
    """One row of the table: the stage's entry point, the parameter groups it reads, the products it
    takes (passed by name) and the products it makes; weight is its rough share of a run's time."""

    name: str
    function: Callable
    reads: tuple[str, ...]
    needs: tuple[str, ...]
    makes: tuple[str, ...]
    weight: float


#: The stages in run order. io.chunk_points only sizes the passes (results do not depend on it),
#: but it is read by every stage that passes over the points, and so listed.
STAGE_TABLE: tuple[Stage, ...] = (
    Stage("read", read.run, ("io",), ("sources", "given_cloud"), ("cloud",), 0.25),
    Stage("preprocess", preprocess.run, ("preprocess",), ("cloud",), ("points", "frame"), 0.1),
    Stage("slabs", slabs.run, ("slabs", "storeys", "io"), ("points",), ("surfaces", "slabs"), 0.1),
    Stage("storeys", storeys.run, ("storeys", "slabs"), ("surfaces",), ("storeys",), 0.01),
    Stage("plan", plan.run, ("plan", "walls", "io"), ("points", "surfaces", "storeys"), ("plan_rasters",), 0.1),
    Stage("walls", walls.run, ("walls", "plan", "io"), ("points", "frame", "surfaces", "storeys", "plan_rasters"),
          ("walls",), 0.15),
    Stage("elevation", elevation.run, ("elevation", "io"), ("points", "walls", "storeys"), ("elevation_rasters",),
          0.15),
    Stage("openings", openings.run, ("openings",), ("elevation_rasters", "walls", "frame"), ("openings",), 0.1),
    Stage("reveals", reveals.run, ("openings", "io"), ("points", "walls", "openings", "elevation_rasters"), ("walls",),
          0.05),
    Stage("spaces", spaces.run, ("spaces",), ("walls", "storeys", "slabs", "openings"), ("spaces",), 0.04),
)
STAGES = tuple(s.name for s in STAGE_TABLE)
#: Parameter groups no stage reads: the IFC writer's (a change needs a new export, not a re-run).
EXPORT_GROUPS = ("project",)
_BY_NAME = {s.name: s for s in STAGE_TABLE}

#: Products that are the Building's element lists: stored there, so that the user's edits (a rejected
#: wall, a moved opening) are what the later stages of a re-run see.
BUILDING_PRODUCTS = ("slabs", "storeys", "walls", "openings", "spaces")


def first_stage_for(old: Params, new: Params) -> str | None:
    """The first stage a re-run must start from after the parameters changed from `old` to `new`:
    the earliest stage that reads a changed group (None when nothing changed)."""
    before, after = old.to_dict(), new.to_dict()
    changed = {group for group in set(before) | set(after) if before.get(group) != after.get(group)}
    for stage in STAGE_TABLE:
        if changed & set(stage.reads):
            return stage.name
    return None


def first_stage_reading(group: str) -> str | None:
    """The first stage that reads parameter group `group` (None for a group no stage reads)."""
    return next((stage.name for stage in STAGE_TABLE if group in stage.reads), None)



@dataclass
class PipelineState:
    """Everything a run produced; a later run can start from any stage of it."""

    sources: list[str] = field(default_factory=list)
    given_cloud: PointCloud | None = None    # a cloud handed to run() instead of files
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    building: Building = field(default_factory=Building)
    products: dict[str, object] = field(default_factory=dict)
    diagnostics: dict[str, object] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    peak_memory_mb: dict[str, float] = field(default_factory=dict)   # the process's peak at each stage's end
    completed: list[str] = field(default_factory=list)
    stage_warnings: dict[str, list[str]] = field(default_factory=dict)   # Building.warnings, by stage

    @property
    def raw_cloud(self) -> PointCloud | None:
        """The cloud as read (preprocess always starts from it)."""
        return self.products.get("cloud")

    @property
    def cloud(self) -> PointCloud | None:
        """The preprocessed cloud, or None when the points are not in memory (a reopened project)."""
        return self.products.get("points")

    def product(self, name: str):
        if name in BUILDING_PRODUCTS:
            return getattr(self.building, name)
        if name in ("sources", "given_cloud"):
            return getattr(self, name)
        if name not in self.products:
            raise ValueError(f"no {name!r} from an earlier stage: run all")
        return self.products[name]

    def store(self, name: str, value) -> None:
        if name in BUILDING_PRODUCTS:
            setattr(self.building, name, value)
        else:
            self.products[name] = value


class DeclaredParams:
    """The parameter groups a stage declared in the table; any other group raises AttributeError,
    so a stage cannot depend on a parameter `first_stage_for` does not know it reads."""

    def __init__(self, params: Params, stage: Stage):
        self._params, self._stage = params, stage

    def __getattr__(self, group: str):
        if group.startswith("_") or group in self._stage.reads:
            return getattr(self._params, group)
        raise AttributeError(f"stage {self._stage.name!r} reads params.{group}, which STAGE_TABLE does not list "
                             f"(it lists {self._stage.reads})")


def run(source: str | list[str] | PointCloud | None = None, params: Params | None = None,
        progress: ProgressFn | None = None, cancel: CancelFn | None = None, *,
        state: PipelineState | None = None, start_stage: str = "read",
        stop_after: str = "spaces") -> PipelineState:
    """Run the stages from `start_stage` to `stop_after` and return the new state.

    source: a path, several paths, or a PointCloud (ignored when re-running from `state`).
    params: stage parameters (defaults when None). progress(fraction 0..1, stage name) is called
    often; cancel() is polled at least once per chunk and raises `Cancelled` within about a second.
    The given `state` is never modified: a cancelled or failed run leaves no partial result.
    A state without its points (a reopened project) has its scan read and preprocessed again first,
    when a stage to run needs them.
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
        new = PipelineState(sources=_source_list(source))
        if isinstance(source, PointCloud):
            new.given_cloud = source
    else:
        missing = [s for s in STAGES[:first] if s not in state.completed]
        if missing:
            raise ValueError(f"cannot start at {start_stage}: stages {missing} have not run")
        new = _copy_state(state, keep=STAGES[:first])
        made_here = {name for stage in STAGE_TABLE[first:last + 1] for name in stage.makes}
        missing_points = {name for stage in STAGE_TABLE[first:last + 1] for name in stage.needs
                          if name in POINT_PRODUCTS and name not in new.products and name not in made_here}
        if missing_points:
            upto = STAGES[min(first - 1, STAGES.index("preprocess"))]
            points = run(new.sources or new.given_cloud, params, progress, cancel, stop_after=upto)
            new.products.update({name: points.products[name] for name in POINT_PRODUCTS if name in points.products})
    new.building.params = params.to_dict()
    new.building.software_version = __version__

    todo = STAGE_TABLE[first:last + 1]
    total_weight = sum(s.weight for s in todo)
    ctx = StageContext(progress, cancel)
    done_weight = 0.0
    with small_pages():   # every stage allocates large short-lived arrays
        for stage in todo:
            ctx.stage, ctx.base, ctx.span = stage.name, done_weight / total_weight, stage.weight / total_weight
            ctx.report(0.0)
            started = time.perf_counter()
            inputs = {name: new.product(name) for name in stage.needs}
            result = stage.function(**inputs, params=DeclaredParams(params, stage), ctx=ctx)
            missing = set(stage.makes) - set(result.products)
            if missing:
                raise RuntimeError(f"stage {stage.name} did not make {sorted(missing)}")
            for name in stage.makes:
                new.store(name, result.products[name])
            new.diagnostics[stage.name] = result.diagnostics
            new.stage_warnings[stage.name] = list(result.warnings)
            if stage.name == "read":
                new.origin = new.raw_cloud.origin.copy()
                new.building.origin = [float(v) for v in new.origin]
            if stage.name == "walls":   # only now is it known which levels have walls and rooms
                new.building.storeys, left_out = storeys.leave_out_empty_levels(new.building.storeys,
                                                                                new.building.walls)
                new.stage_warnings[stage.name] += left_out
            new.timings[stage.name] = time.perf_counter() - started
            peak = peak_resident_bytes()
            if peak is not None:
                new.peak_memory_mb[stage.name] = peak / 2**20
            new.completed.append(stage.name)
            new.building.warnings = [w for name in new.completed for w in new.stage_warnings.get(name, [])]
            done_weight += stage.weight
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
    """A state holding only the results of the stages in `keep`; point clouds are shared, not copied."""
    new = PipelineState(sources=list(state.sources), given_cloud=state.given_cloud, origin=state.origin.copy())
    new.building = copy.deepcopy(state.building)
    kept = {name for stage in keep for name in _BY_NAME[stage].makes}
    new.products = {k: v for k, v in state.products.items() if k in kept}
    new.diagnostics = {k: v for k, v in state.diagnostics.items() if k in keep}
    new.timings = {k: v for k, v in state.timings.items() if k in keep}
    new.peak_memory_mb = {k: v for k, v in state.peak_memory_mb.items() if k in keep}
    new.stage_warnings = {k: list(v) for k, v in state.stage_warnings.items() if k in keep}
    new.completed = [s for s in state.completed if s in keep]
    for stage in STAGE_TABLE[len(keep):]:
        for name in stage.makes:
            # a list a kept stage made (the walls, which the reveals stage refines) stays
            if name in BUILDING_PRODUCTS and name not in kept:
                setattr(new.building, name, [])
    return new

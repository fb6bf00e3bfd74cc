"""Typed results passed between stages, and their lossless JSON + arrays form for project files.

A stage takes products by name and returns products by name (engine/pipeline.py's table says which).
The element lists (slabs, storeys, walls, openings, spaces) are products too; they live in the
Building so that the user's edits between runs are what later stages see. Diagnostics, by contrast,
are display-only: no stage reads another stage's diagnostics.

    name               type                            made by      read by
    cloud              engine.model.PointCloud         read         preprocess
    points             engine.model.PointCloud         preprocess   slabs, plan, walls, elevation, reveals
    frame              ScanFrame                       preprocess   walls
    surfaces           SlabSurfaces                    slabs        storeys, plan, walls
    plan_rasters       {storey id: PlanRaster}         plan         walls (and the plan view)
    elevation_rasters  {wall id: ElevationRaster}      elevation    openings, reveals (and the elevation view)

`encode` / `decode` turn products (and diagnostics) into JSON values with the arrays kept aside for a
compressed sidecar; every dataclass in `TYPES` comes back as itself, so a reopened project can re-run
from any stage. Point clouds are never saved: the scan is read again when a stage needs points.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from cloud2ifc.engine.core.rasters import ElevationRaster, Grid, PlanRaster
from cloud2ifc.engine.core.zhist import ZHistogram
from cloud2ifc.engine.model import PointCloud


@dataclass
class ScanFrame:
    """How the preprocessed cloud sits: the levelling applied (3x3 rotation, identity when none),
    the dominant wall direction in plan (deg, in [0, 90)) and the point spacing measured on it (m,
    `core.spacing.surface_spacing`; the stages' point-count thresholds follow it; 0 in a project
    saved before it was measured: the thresholds then stay as set) and the spread of its points
    across flat surfaces (m, a standard deviation, `core.noise.surface_noise`: the scanner's noise
    and drift; the tolerances that must clear a surface's own points follow it; 0 when unmeasured)."""

    levelling_rotation: np.ndarray
    dominant_direction_deg: float
    point_spacing_m: float = 0.0
    surface_noise_m: float = 0.0


#: Surface.role values.
FLOOR, CEILING, OTHER = "floor", "ceiling", "other"


@dataclass
class Surface:
    """A horizontal surface: a peak of the z histogram.

    z: mean z of its points (m); z_lo, z_hi: the z band counted as the surface (m);
    half_width_m: the larger distance from the peak to the band's ends;
    count: points in the band; role: floor / ceiling / other after classification;
    area_m2, above, below (points in the cells voting for each side), cells_above, cells_below,
    cells_through (cells with points on both sides, left out), walled: the fraction of its outer
    edge with walls standing along it, reason: why it has its role;
    mask: its plan occupancy (bool, on SlabSurfaces.grid); flat: the cells of `mask` not passed
    through by vertical structure (None: not judged).
    """

    z: float
    half_width_m: float
    count: int
    prominence: float
    z_lo: float = np.nan
    z_hi: float = np.nan
    role: str = OTHER
    area_m2: float = 0.0
    above: int = 0
    below: int = 0
    cells_above: int = 0
    cells_below: int = 0
    cells_through: int = 0
    walled: float = 0.0
    reason: str = ""
    mask: np.ndarray | None = None
    flat: np.ndarray | None = None

    def summary(self) -> dict:
        return {"z": self.z, "z_lo": self.z_lo, "z_hi": self.z_hi, "half_width_m": self.half_width_m,
                "count": self.count, "role": self.role,
                "area_m2": self.area_m2, "points_above": self.above, "points_below": self.below,
                "cells_above": self.cells_above, "cells_below": self.cells_below,
                "cells_through": self.cells_through, "walled": self.walled, "reason": self.reason}


@dataclass
class Level:
    """A storey found from the surfaces: its floor, the ceiling above it (or None) and the slab pairing."""

    floor: Surface
    ceiling: Surface | None
    floor_underside: Surface | None     # the ceiling of the storey below, paired with this floor
    footprint: np.ndarray               # plan mask of floor (and ceiling)
    extent: np.ndarray | None = None    # floor grown to the outer face of the walls (`building_extent`)
    ceiling_extent: np.ndarray | None = None  # ceiling grown likewise (the roof's outline on the top level)


@dataclass
class SlabSurfaces:
    """What the slabs stage found: the z histogram of the whole cloud, the horizontal surfaces with
    their plan masks on `grid`, and the levels (floor + ceiling pairs) that become storeys."""

    histogram: ZHistogram
    grid: Grid
    surfaces: list[Surface]
    levels: list[Level]


#: Every dataclass a product or a diagnostic may hold, by name, for `decode`.
TYPES: dict[str, type] = {cls.__name__: cls for cls in (
    Grid, PlanRaster, ElevationRaster, ZHistogram, Surface, Level, SlabSurfaces, ScanFrame)}

#: Products that are point clouds: never written to a project file (the scan is read again).
POINT_PRODUCTS = ("cloud", "points")


def encode(value: Any, key: str, arrays: dict[str, np.ndarray], skipped: list[str]) -> Any:
    """JSON-able form of a product or diagnostic; arrays go into `arrays` under their key path, values
    that cannot be saved (object arrays, point clouds, other objects) are listed in `skipped`."""
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            skipped.append(key)
            return None
        arrays[key] = value
        return {"__array__": key}
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, PointCloud):
        skipped.append(key)
        return None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        name = type(value).__name__
        fields = {f.name: encode(getattr(value, f.name), f"{key}.{f.name}", arrays, skipped)
                  for f in dataclasses.fields(value)}
        return {"__type__": name if name in TYPES else "dict", **fields}
    if isinstance(value, dict):
        return {str(k): encode(v, f"{key}.{k}", arrays, skipped) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [encode(v, f"{key}.{i}", arrays, skipped) for i, v in enumerate(value)]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    skipped.append(key)
    return None


def decode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """The inverse of `encode`: typed dataclasses come back as their type; a missing array is None."""
    if isinstance(value, dict):
        if "__array__" in value:
            return arrays.get(value["__array__"])
        kind = value.get("__type__")
        items = {k: decode(v, arrays) for k, v in value.items() if k != "__type__"}
        if kind in TYPES:
            return TYPES[kind](**items)
        return items
    if isinstance(value, list):
        return [decode(v, arrays) for v in value]
    return value


@dataclass
class StageResult:
    """What a stage entry point returns: its products by name (the table's `makes`), display-only
    diagnostics for the GUI and the report, and warnings for the Building."""

    products: dict[str, Any]
    diagnostics: Any = None
    warnings: list[str] = dataclasses.field(default_factory=list)

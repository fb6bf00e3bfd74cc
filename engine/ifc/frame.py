"""The model frame of the IFC: the frame a modeller would have drawn the building in.

- Plan axes square to the building: the dominant wall direction becomes local +x (a rotation about
  the local zero), so every plan view in a BIM tool shows the walls horizontal and vertical.
- Level datum: the ground floor's top (the lowest storey's elevation, rounded to the millimetre) is
  +-0.00, or a height the user chose (params.project.datum); storey elevations are rounded to the
  millimetre.
- The real position stays in IfcMapConversion: Eastings/Northings = Building.origin x/y,
  OrthogonalHeight = Building.origin z + the datum, XAxisAbscissa/XAxisOrdinate = the direction of
  local +x in the survey grid, and the Model context's TrueNorth.

"Has survey coordinates" is Building.origin non-zero: the readers (engine.io) move a coordinate into
the origin only when it is 1 km or more from zero, which a scan in the scanner's own frame never
reaches. Such a scan gets no map conversion at all; its rotation and datum are still written to
the Cloud2IFC_Export property set so the model can be laid back over the scan.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from cloud2ifc.engine.model import Building, Wall

#: Storey elevations and the level datum are rounded to this step (m).
ELEVATION_STEP_M = 0.001


@dataclass(frozen=True)
class ModelFrame:
    """rotation_rad: angle from the scan's local +x to the model's +x (the dominant wall
    direction), counter-clockwise; datum_z_m: local z of the model's +-0.00; origin: survey
    coordinates (m) of the scan's local zero (Building.origin)."""

    rotation_rad: float = 0.0
    datum_z_m: float = 0.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def has_survey_coordinates(self) -> bool:
        return any(v != 0.0 for v in self.origin)

    @property
    def x_axis(self) -> tuple[float, float]:
        """The model's +x in the scan's (survey-parallel) frame: IfcMapConversion XAxisAbscissa/Ordinate."""
        return math.cos(self.rotation_rad), math.sin(self.rotation_rad)

    @property
    def true_north(self) -> tuple[float, float]:
        """The survey grid's +y (grid north) in the model frame: the Model context's TrueNorth."""
        return math.sin(self.rotation_rad), math.cos(self.rotation_rad)

    @property
    def orthogonal_height_m(self) -> float:
        """Absolute height of the model's +-0.00."""
        return round(self.origin[2] + self.datum_z_m, 6)

    def to_model_xy(self, points) -> list[list[float]]:
        """Scan-frame plan points [[x, y], ...] -> model frame."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        xy = np.asarray(points, float).reshape(-1, 2)
        rotated = np.column_stack([c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]])
        return rotated.tolist()


#: Walls within this angle (modulo 90 degrees) of the main axis count towards it.
AXIS_TOLERANCE_DEG = 5.0


def dominant_direction_rad(walls: list[Wall], tolerance_deg: float = AXIS_TOLERANCE_DEG) -> float:
    """The building's main axis (rad, in (-pi/4, pi/4]), from the wall directions modulo 90 degrees:
    the direction whose walls within tolerance_deg (square to it or along it) are longest in total,
    refined to their length-weighted mean. Walls at other angles (a bay, a slanted facade) do not
    pull it. 0 without walls."""
    if not walls:
        return 0.0
    d = np.array([np.subtract(w.end, w.start) for w in walls], float)
    length = np.hypot(d[:, 0], d[:, 1])
    angle4 = 4 * np.arctan2(d[:, 1], d[:, 0])  # times four: 0, 90, 180 and 270 degrees coincide
    gap = np.abs(np.angle(np.exp(1j * (angle4[:, None] - angle4[None, :]))))  # (candidate, wall), rad
    near = gap <= 4 * math.radians(tolerance_deg)
    best = int(np.argmax(near.astype(float) @ length))
    members = near[best]
    mean = np.sum(length[members] * np.exp(1j * angle4[members]))
    angle = float(np.angle(mean)) / 4
    return 0.0 if abs(angle) < 1e-12 else angle


def model_frame(building: Building, datum_height_m: float | None = None) -> ModelFrame:
    """The model frame of `building` (see the module doc): rotation from its walls; datum at
    `datum_height_m` (a height in the survey's frame: Building.origin z + local z) when given, else
    at its lowest storey's elevation (0 without storeys), rounded to ELEVATION_STEP_M."""
    if datum_height_m is not None:
        datum = datum_height_m - float(building.origin[2])
    else:
        datum = min((s.elevation for s in building.storeys), default=0.0)
    return ModelFrame(dominant_direction_rad(building.walls),
                      round(round(datum / ELEVATION_STEP_M) * ELEVATION_STEP_M, 6),
                      tuple(float(v) for v in building.origin))


def in_model_frame(building: Building, frame: ModelFrame) -> Building:
    """A copy of `building` in `frame`: plan coordinates rotated, z measured from the datum, storey
    elevations rounded to ELEVATION_STEP_M (each storey's walls and slabs move with it, so they keep
    their place relative to it), origin = the survey position of the model's zero (origin + datum).
    Openings are relative to their walls and storeys: unchanged."""
    out = copy.deepcopy(building)
    dz = frame.datum_z_m
    step = ELEVATION_STEP_M
    shift = {}  # storey id -> how far its contents move: from the datum and the rounding of its elevation
    for storey in out.storeys:
        elevation = round(round((storey.elevation - dz) / step) * step, 6)
        shift[storey.id] = elevation - storey.elevation
        storey.elevation = elevation
        storey.wall_band_bottom_m += shift[storey.id]
        storey.wall_band_top_m += shift[storey.id]
    for wall in out.walls:
        wall.start, wall.end = frame.to_model_xy([wall.start, wall.end])
        wall.base_z += shift.get(wall.storey_id, -dz)
    for slab in out.slabs:
        slab.outline = frame.to_model_xy(slab.outline)
        slab.voids = [frame.to_model_xy(void) for void in slab.voids]
        slab.top_z += shift.get(slab.storey_id, -dz)
    for space in out.spaces:
        space.outline = frame.to_model_xy(space.outline)
    out.origin = [frame.origin[0], frame.origin[1], frame.orthogonal_height_m]
    return out

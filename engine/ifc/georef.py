"""Georeferencing: the model frame (engine.ifc.frame) -> IfcMapConversion and IfcProjectedCRS, so
local coordinates stay small, plans stay square to the building and the model lands at its survey
position. Only for a scan with survey coordinates (ModelFrame.has_survey_coordinates)."""
from __future__ import annotations

import ifcopenshell

from cloud2ifc.engine.ifc.frame import ModelFrame

#: IfcProjectedCRS name written when params.project.crs_name is empty (IFC4 requires a TargetCRS).
UNKNOWN_CRS_NAME = "Unknown survey CRS"


def add_map_conversion(model: ifcopenshell.file, model_context, frame: ModelFrame, crs_name: str = ""):
    """IfcMapConversion from the Model context to an IfcProjectedCRS named `crs_name` (or
    UNKNOWN_CRS_NAME when empty): Eastings, Northings = the survey origin, OrthogonalHeight = the
    absolute height of the model's +-0.00, XAxisAbscissa/XAxisOrdinate = the model's +x in the
    survey grid, scale 1; the context's TrueNorth = grid north in the model frame. Returns the
    IfcMapConversion, or None (and writes nothing) for a scan without survey coordinates."""
    if not frame.has_survey_coordinates:
        return None
    length_unit = next(u for u in model.by_type("IfcSIUnit") if u.UnitType == "LENGTHUNIT")
    name = crs_name.strip() or UNKNOWN_CRS_NAME
    description = None if crs_name.strip() else "The survey's coordinate reference system was not given"
    crs = model.create_entity("IfcProjectedCRS", Name=name, Description=description, MapUnit=length_unit)
    abscissa, ordinate = frame.x_axis
    if frame.rotation_rad != 0.0:
        model_context.TrueNorth = model.createIfcDirection(frame.true_north)
    return model.create_entity("IfcMapConversion", SourceCRS=model_context, TargetCRS=crs,
                               Eastings=float(frame.origin[0]), Northings=float(frame.origin[1]),
                               OrthogonalHeight=frame.orthogonal_height_m, XAxisAbscissa=abscissa,
                               XAxisOrdinate=ordinate, Scale=1.0)

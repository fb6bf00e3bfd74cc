"""Georeferencing: Building.origin (survey coordinates of the local zero) -> IfcMapConversion and
IfcProjectedCRS, so local coordinates stay small and the model lands at its survey position."""
from __future__ import annotations

import ifcopenshell

#: IfcProjectedCRS name written when params.project.crs_name is empty (IFC4 requires a TargetCRS).
UNKNOWN_CRS_NAME = "Unknown survey CRS"


def add_map_conversion(model: ifcopenshell.file, model_context, origin, crs_name: str = ""):
    """IfcMapConversion from the Model context to an IfcProjectedCRS named `crs_name` (or
    UNKNOWN_CRS_NAME when empty): Eastings, Northings, OrthogonalHeight = origin (m), no rotation,
    scale 1. Returns the IfcMapConversion."""
    length_unit = next(u for u in model.by_type("IfcSIUnit") if u.UnitType == "LENGTHUNIT")
    name = crs_name.strip() or UNKNOWN_CRS_NAME
    description = None if crs_name.strip() else "The survey's coordinate reference system was not given"
    crs = model.create_entity("IfcProjectedCRS", Name=name, Description=description, MapUnit=length_unit)
    east, north, height = (float(v) for v in origin)
    return model.create_entity("IfcMapConversion", SourceCRS=model_context, TargetCRS=crs, Eastings=east,
                               Northings=north, OrthogonalHeight=height, XAxisAbscissa=1.0, XAxisOrdinate=0.0,
                               Scale=1.0)

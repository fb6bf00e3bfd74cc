"""Small geometry builders (placements, polylines, extrusions) shared by the element modules.
Lengths are metres (the exporter's project unit)."""
from __future__ import annotations

from typing import Sequence

import ifcopenshell


class ShapeBuilder:
    """Creates placement and geometry entities in `model`, sharing the constant ones (the origin
    axis placement, the up and down directions) between all elements."""

    def __init__(self, model: ifcopenshell.file, body, axis):
        self.model = model
        self.body = body
        self.axis = axis
        self.up = model.createIfcDirection((0.0, 0.0, 1.0))
        self.down = model.createIfcDirection((0.0, 0.0, -1.0))
        self.origin_3d = model.createIfcAxis2Placement3D(model.createIfcCartesianPoint((0.0, 0.0, 0.0)))

    def placement(self, relative_to, location: Sequence[float], x_axis: Sequence[float] | None = None):
        """IfcLocalPlacement at `location` (x, y, z) relative to `relative_to` (an IfcLocalPlacement
        or None for absolute), with its x axis along `x_axis` (x, y) when given (z stays up)."""
        m = self.model
        point = m.createIfcCartesianPoint(tuple(float(v) for v in location))
        if x_axis is None:
            axes = m.createIfcAxis2Placement3D(point)
        else:
            axes = m.createIfcAxis2Placement3D(point, self.up,
                                               m.createIfcDirection((float(x_axis[0]), float(x_axis[1]), 0.0)))
        return m.createIfcLocalPlacement(relative_to, axes)

    def axis_representation(self, length_m: float):
        """Axis/Curve2D representation: a polyline from (0, 0) to (length, 0)."""
        m = self.model
        line = m.createIfcPolyline([m.createIfcCartesianPoint((0.0, 0.0)),
                                    m.createIfcCartesianPoint((float(length_m), 0.0))])
        return m.createIfcShapeRepresentation(self.axis, "Axis", "Curve2D", [line])

    def box_representation(self, x0: float, y0: float, x_size: float, y_size: float, height_m: float,
                           z0: float = 0.0):
        """Body/SweptSolid: the rectangle [x0, x0+x_size] x [y0, y0+y_size] extruded up by height_m
        from z0."""
        return self.solids_representation([self.box_solid(x0, y0, x_size, y_size, height_m, z0)])

    def box_solid(self, x0: float, y0: float, x_size: float, y_size: float, height_m: float, z0: float = 0.0):
        """IfcExtrudedAreaSolid: the rectangle [x0, x0+x_size] x [y0, y0+y_size] extruded up by
        height_m from z0."""
        m = self.model
        profile = m.createIfcRectangleProfileDef(
            "AREA", None,
            m.createIfcAxis2Placement2D(m.createIfcCartesianPoint((float(x0 + x_size / 2), float(y0 + y_size / 2)))),
            float(x_size), float(y_size))
        position = self.origin_3d if z0 == 0 else m.createIfcAxis2Placement3D(
            m.createIfcCartesianPoint((0.0, 0.0, float(z0))))
        return m.createIfcExtrudedAreaSolid(profile, position, self.up, float(height_m))

    def solids_representation(self, solids: list):
        """Body/SweptSolid of these extruded solids."""
        return self.model.createIfcShapeRepresentation(self.body, "Body", "SweptSolid", list(solids))

    def outline_representation(self, outline: Sequence[Sequence[float]], depth_m: float, downwards: bool = False):
        """Body/SweptSolid: the closed polygon `outline` [[x, y], ...] (first vertex not repeated)
        extruded by depth_m, up or (downwards=True) down from z = 0."""
        m = self.model
        points = [m.createIfcCartesianPoint((float(x), float(y))) for x, y in outline]
        curve = m.createIfcPolyline(points + [points[0]])
        profile = m.createIfcArbitraryClosedProfileDef("AREA", None, curve)
        solid = m.createIfcExtrudedAreaSolid(profile, self.origin_3d, self.down if downwards else self.up,
                                             float(depth_m))
        return m.createIfcShapeRepresentation(self.body, "Body", "SweptSolid", [solid])

    def product_shape(self, *representations):
        return self.model.createIfcProductDefinitionShape(None, None, list(representations))

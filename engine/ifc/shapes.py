"""Small geometry builders (placements, polylines, extrusions) shared by the element modules.
Lengths are metres (the exporter's project unit)."""
from __future__ import annotations

from typing import Sequence

import ifcopenshell

from cloud2ifc.engine.ifc.entities import new


class ShapeBuilder:
    """Creates placement and geometry entities in `model`, sharing the constant ones (the origin
    axis placement, the identity transformation, every direction of the same value) between all
    elements."""

    def __init__(self, model: ifcopenshell.file, body, axis):
        self.model = model
        self.body = body
        self.axis = axis
        self._directions: dict[tuple[float, ...], ifcopenshell.entity_instance] = {}
        self.up = self.direction((0.0, 0.0, 1.0))
        self.down = self.direction((0.0, 0.0, -1.0))
        self.origin_3d = new(model, "IfcAxis2Placement3D", Location=self.point((0.0, 0.0, 0.0)))
        #: maps a type's representation onto an occurrence where the occurrence stands (IfcMappedItem)
        self.identity_transform = new(model, "IfcCartesianTransformationOperator3D",
                                      LocalOrigin=self.point((0.0, 0.0, 0.0)))

    def point(self, coordinates: Sequence[float]):
        """IfcCartesianPoint (2D or 3D)."""
        return new(self.model, "IfcCartesianPoint", Coordinates=tuple(float(v) for v in coordinates))

    def direction(self, ratios: Sequence[float]):
        """IfcDirection of these ratios, one entity per distinct value (walls square to the model's
        axes share a handful)."""
        key = tuple(float(v) for v in ratios)
        if key not in self._directions:
            self._directions[key] = new(self.model, "IfcDirection", DirectionRatios=key)
        return self._directions[key]

    def axes(self, location: Sequence[float], axis: Sequence[float] | None = None,
             ref_direction: Sequence[float] | None = None):
        """IfcAxis2Placement3D at `location`, its z along `axis` and x along `ref_direction` when given."""
        return new(self.model, "IfcAxis2Placement3D", Location=self.point(location),
                   Axis=None if axis is None else self.direction(axis),
                   RefDirection=None if ref_direction is None else self.direction(ref_direction))

    def placement(self, relative_to, location: Sequence[float], x_axis: Sequence[float] | None = None):
        """IfcLocalPlacement at `location` (x, y, z) relative to `relative_to` (an IfcLocalPlacement
        or None for absolute), with its x axis along `x_axis` (x, y) when given (z stays up)."""
        axes = self.axes(location) if x_axis is None else \
            self.axes(location, (0.0, 0.0, 1.0), (x_axis[0], x_axis[1], 0.0))
        return new(self.model, "IfcLocalPlacement", PlacementRelTo=relative_to, RelativePlacement=axes)

    def polyline(self, points_2d: Sequence[Sequence[float]], closed: bool = False):
        """IfcPolyline through these points (back to the first one when `closed`)."""
        points = [self.point(p) for p in points_2d]
        return new(self.model, "IfcPolyline", Points=points + points[:1] if closed else points)

    def axis_representation(self, length_m: float):
        """Axis/Curve2D representation: a polyline from (0, 0) to (length, 0)."""
        return self.representation(self.axis, "Axis", "Curve2D",
                                   [self.polyline([(0.0, 0.0), (float(length_m), 0.0)])])

    def representation(self, context, identifier: str, kind: str, items: list):
        """IfcShapeRepresentation of `items` in `context`."""
        return new(self.model, "IfcShapeRepresentation", ContextOfItems=context, RepresentationIdentifier=identifier,
                   RepresentationType=kind, Items=items)

    def box_representation(self, x0: float, y0: float, x_size: float, y_size: float, height_m: float,
                           z0: float = 0.0):
        """Body/SweptSolid: the rectangle [x0, x0+x_size] x [y0, y0+y_size] extruded up by height_m
        from z0."""
        return self.solids_representation([self.box_solid(x0, y0, x_size, y_size, height_m, z0)])

    def box_solid(self, x0: float, y0: float, x_size: float, y_size: float, height_m: float, z0: float = 0.0):
        """IfcExtrudedAreaSolid: the rectangle [x0, x0+x_size] x [y0, y0+y_size] extruded up by
        height_m from z0."""
        m = self.model
        centre = new(m, "IfcAxis2Placement2D", Location=self.point((x0 + x_size / 2, y0 + y_size / 2)))
        profile = new(m, "IfcRectangleProfileDef", ProfileType="AREA", Position=centre,
                      XDim=float(x_size), YDim=float(y_size))
        position = self.origin_3d if z0 == 0 else self.axes((0.0, 0.0, z0))
        return new(m, "IfcExtrudedAreaSolid", SweptArea=profile, Position=position, ExtrudedDirection=self.up,
                   Depth=float(height_m))

    def solids_representation(self, solids: list):
        """Body/SweptSolid of these extruded solids."""
        return self.representation(self.body, "Body", "SweptSolid", list(solids))

    def outline_representation(self, outline: Sequence[Sequence[float]], depth_m: float, downwards: bool = False):
        """Body/SweptSolid: the closed polygon `outline` [[x, y], ...] (first vertex not repeated)
        extruded by depth_m, up or (downwards=True) down from z = 0."""
        m = self.model
        profile = new(m, "IfcArbitraryClosedProfileDef", ProfileType="AREA",
                      OuterCurve=self.polyline(outline, closed=True))
        solid = new(m, "IfcExtrudedAreaSolid", SweptArea=profile, Position=self.origin_3d,
                    ExtrudedDirection=self.down if downwards else self.up, Depth=float(depth_m))
        return self.solids_representation([solid])

    def product_shape(self, *representations):
        return new(self.model, "IfcProductDefinitionShape", Representations=list(representations))

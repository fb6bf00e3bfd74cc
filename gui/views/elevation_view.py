"""Elevation view of one wall: its face density image in the wall's frame (u along the axis from its
start, z up from the storey elevation) with the opening rectangles, the density along the wall
below and the density in height at the side, each with the thresholds the openings stage used.
"""
from __future__ import annotations

import numbers

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QFont
from PySide6.QtWidgets import (QComboBox, QGraphicsRectItem, QHBoxLayout, QLabel, QStackedWidget, QVBoxLayout,
                               QWidget)

from cloud2ifc.gui.views import style

SMALL_FONT = QFont()
SMALL_FONT.setPointSize(7)



def empty_fraction_of(openings_diag, default: float | None = None) -> float | None:
    """The openings stage's empty fraction (a column/row is empty below this fraction of the median)."""
    thresholds = openings_diag.get("thresholds") if isinstance(openings_diag, dict) else None
    value = thresholds.get("empty_fraction") if isinstance(thresholds, dict) else None
    return float(value) if isinstance(value, numbers.Real) else default


def _rectangle(candidate) -> tuple[float, float, float, float] | None:
    """(u0, z0, width, height) of a rejected candidate dict, or None when its keys are unknown."""
    if not isinstance(candidate, dict):
        return None
    keys = ("u_start_m", "sill_m", "width_m", "height_m")
    if all(k in candidate for k in keys):
        return tuple(float(candidate[k]) for k in keys)
    if all(k in candidate for k in ("u0", "u1", "z0", "z1")):
        u0, u1, z0, z1 = (float(candidate[k]) for k in ("u0", "u1", "z0", "z1"))
        return u0, z0, u1 - u0, z1 - z0
    return None


class ElevationView(QWidget):
    """The selected wall seen face-on."""

    openingClicked = Signal(str)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("elevationView")
        self.title = QLabel("No wall selected")
        self.title.setTextFormat(Qt.RichText)
        self.title.setWordWrap(True)          # a long title must not widen the panel and squeeze the plan
        self.title.setMinimumWidth(50)
        self.face_box = QComboBox()
        self.face_box.addItems(["all"])
        self.face_box.setToolTip("Which face's points the image shows: left is the side of the wall's normal; "
                                 "all = left + right + inside")
        self.face_box.currentTextChanged.connect(lambda _: self._draw())
        head = QHBoxLayout()
        head.addWidget(self.title, 1)
        head.addWidget(QLabel("Face:"))
        head.addWidget(self.face_box)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground(QColor(18, 18, 24))
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addLayout(head)
        self.placeholder = QLabel("Select a wall in the plan or in the Building tree\nto see its elevation: "
                                  "the face density with its openings\nand the density profiles along and up the wall.")
        self.placeholder.setAlignment(Qt.AlignCenter)
        self.placeholder.setStyleSheet("QLabel { color: #a0a0a8; background: #121218; }")
        self.stack = QStackedWidget()
        self.stack.addWidget(self.placeholder)
        self.stack.addWidget(self.graphics)
        layout.addWidget(self.stack, 1)
        self.legend = QLabel("")
        self.legend.setWordWrap(True)
        self.legend.setTextFormat(Qt.RichText)
        self.legend.setStyleSheet("QLabel { color: #b0b0b8; font-size: 8pt; }")
        layout.addWidget(self.legend)

        self.image_plot = self.graphics.addPlot(row=0, col=0)
        self.image_plot.setAspectLocked(True)
        self.image_plot.setLabel("left", "z above storey", units="m")
        self.image_plot.hideButtons()
        self.z_plot = self.graphics.addPlot(row=0, col=1)
        self.z_plot.setLabel("bottom", "density")
        self.z_plot.setYLink(self.image_plot)
        self.z_plot.setMinimumWidth(90)        # the aspect-locked image must not squeeze it away
        self.z_plot.setMaximumWidth(150)
        self.z_plot.hideButtons()
        self.u_plot = self.graphics.addPlot(row=1, col=0)
        self.u_plot.setLabel("bottom", "u along wall", units="m")
        self.u_plot.setLabel("left", "density")
        self.u_plot.setXLink(self.image_plot)
        self.u_plot.hideButtons()
        for plot in (self.image_plot, self.z_plot, self.u_plot):
            for axis in ("left", "bottom"):
                plot.getAxis(axis).enableAutoSIPrefix(False)     # metres stay metres
        self.graphics.ci.layout.setColumnStretchFactor(0, 5)
        self.graphics.ci.layout.setColumnStretchFactor(1, 1)
        self.graphics.ci.layout.setRowStretchFactor(0, 3)
        self.graphics.ci.layout.setRowStretchFactor(1, 1)
        self.image = pg.ImageItem()
        self.image_plot.addItem(self.image)
        self.message = pg.TextItem("", color=(220, 220, 220), anchor=(0.5, 0.5))
        self.image_plot.addItem(self.message, ignoreBounds=True)
        self._items: list = []
        self.building = self.wall = self.raster = None
        self.openings_diag: dict = {}
        self.selected_id = ""

    def set_wall(self, building, wall, raster, openings_diag=None, selected_id: str = "") -> None:
        """Show `wall` (None: nothing) with its ElevationRaster (None: "not available")."""
        self.building, self.wall, self.raster = building, wall, raster
        self.openings_diag = openings_diag if isinstance(openings_diag, dict) else {}
        self.selected_id = selected_id
        faces = getattr(raster, "faces", None)
        names = ["all"] + (list(faces) if isinstance(faces, dict) else [])
        if names != [self.face_box.itemText(i) for i in range(self.face_box.count())]:
            current = self.face_box.currentText()
            self.face_box.blockSignals(True)
            self.face_box.clear()
            self.face_box.addItems(names)
            self.face_box.setCurrentIndex(max(names.index(current) if current in names else 0, 0))
            self.face_box.blockSignals(False)
        self._draw()
        self.image_plot.autoRange(padding=0.03)
        # the plots may have just been shown (placeholder before): fit again once laid out
        QTimer.singleShot(0, lambda: self.image_plot.autoRange(padding=0.03))

    def current_face_image(self) -> np.ndarray | None:
        faces = getattr(self.raster, "faces", None)
        if not isinstance(faces, dict) or not faces:
            return None
        face = self.face_box.currentText()
        if face == "all":
            images = [np.asarray(faces[k], dtype=np.float32) for k in ("left", "right", "inside")
                      if faces.get(k) is not None]
            shapes = {im.shape for im in images}
            return sum(images) if images and len(shapes) == 1 else None
        image = faces.get(face)
        return None if image is None else np.asarray(image, dtype=np.float32)

    def _clear(self) -> None:
        for plot, item in self._items:
            plot.removeItem(item)
        self._items = []

    def _add(self, plot, item, bounds: bool = False):
        plot.addItem(item, ignoreBounds=not bounds)
        self._items.append((plot, item))
        return item

    def _draw(self) -> None:
        self._clear()
        wall = self.wall
        if wall is None:
            self.title.setText("No wall selected")
            self.image.clear()
            self.message.setText("")
            self.stack.setCurrentWidget(self.placeholder)
            self.legend.setText("")
            return
        self.stack.setCurrentWidget(self.graphics)
        n_open = len(self.building.openings_of(wall.id)) if self.building is not None else 0
        side = {True: "exterior", False: "interior"}.get(wall.is_external, "unknown side")
        self.title.setText(f"<b>{wall.id}</b> &nbsp; length {wall.length:.2f} m, thickness "
                           f"{wall.thickness * 100:.0f} cm, height {wall.height:.2f} m, {side}, "
                           f"{n_open} opening(s), confidence {wall.confidence:.2f}")
        image = self.current_face_image()
        grid = getattr(self.raster, "grid", None)
        if image is None or grid is None:
            self.image.clear()
            self.message.setText("elevation raster not available")
            self.message.setPos(wall.length / 2, wall.height / 2)
            outline = QGraphicsRectItem(QRectF(0, 0, wall.length, wall.height))
            outline.setPen(pg.mkPen(style.KIND_COLOURS[style.wall_colour_key(wall.is_external)], width=1))
            self._add(self.image_plot, outline, bounds=True)
        else:
            self.message.setText("")
            self.image.setColorMap(style.density_colormap())
            self.image.setImage(style.density_display(image, 99.5).T, levels=(0, 255), autoLevels=False)
            x0, y0, x1, y1 = grid.extent
            self.image.setRect(QRectF(x0, y0, x1 - x0, y1 - y0))
        self._draw_openings()
        self._draw_profiles(grid)

    def _draw_openings(self) -> None:
        if self.building is None:
            return
        ordered = sorted(self.building.openings_of(self.wall.id), key=lambda o: o.u_start_m)
        for index, opening in enumerate(ordered):
            colour = QColor(style.KIND_COLOURS["door" if opening.kind == "door" else "window"])
            selected = opening.id == self.selected_id
            rect = QGraphicsRectItem(QRectF(opening.u_start_m, opening.sill_m, opening.width_m, opening.height_m))
            pen = pg.mkPen(style.KIND_COLOURS["selected"] if selected else colour, width=3 if selected else 2,
                           style=Qt.DashLine if opening.status == "rejected" else Qt.SolidLine)
            rect.setPen(pen)
            fill = QColor(colour)
            fill.setAlpha(35)
            rect.setBrush(QBrush(fill))
            self._add(self.image_plot, rect, bounds=True)
            # neighbours' labels alternate above and below their openings, so they never overlap
            above = index % 2 == 0
            label = pg.TextItem(f"{'D' if opening.kind == 'door' else 'W'} {opening.width_m * 100:.0f}\u00d7"
                                f"{opening.height_m * 100:.0f}", color=colour, anchor=(0.5, 1.0 if above else 0.0))
            label.setFont(SMALL_FONT)
            label.setPos(opening.u_center_m, opening.sill_m + opening.height_m if above else opening.sill_m)
            self._add(self.image_plot, label)
        for candidate in self.openings_diag.get("rejected", []) or []:
            box = _rectangle(candidate)
            if box is None:
                continue
            rect = QGraphicsRectItem(QRectF(*box))
            rect.setPen(pg.mkPen(150, 150, 150, width=1, style=Qt.DotLine))
            reason = candidate.get("reason", "") if isinstance(candidate, dict) else ""
            rect.setToolTip(f"rejected candidate: {reason}")
            self._add(self.image_plot, rect)
            label = pg.TextItem(f"rejected: {reason}", color=(170, 170, 170), anchor=(0.0, 0.0))
            label.setFont(SMALL_FONT)
            label.setPos(box[0], box[1] + box[3])
            self._add(self.image_plot, label)

    def _draw_profiles(self, grid) -> None:
        u_profile = getattr(self.raster, "u_profile", None)
        z_profile = getattr(self.raster, "z_profile", None)
        pen = pg.mkPen(200, 200, 200, width=1)
        brush = pg.mkBrush(120, 170, 230, 110)
        if grid is not None and u_profile is not None and np.size(u_profile):
            u = grid.x0 + grid.cell_m * np.arange(len(u_profile) + 1)
            self._add(self.u_plot, pg.PlotDataItem(u, np.asarray(u_profile, float), stepMode="center",
                                                   fillLevel=0, pen=pen, brush=brush), bounds=True)
        else:
            self._add(self.u_plot, pg.TextItem("u profile not available", color=(200, 200, 200)))
        if grid is not None and z_profile is not None and np.size(z_profile):
            z = grid.y0 + grid.cell_m * (np.arange(len(z_profile)) + 0.5)
            curve = pg.PlotDataItem(np.asarray(z_profile, float), z, pen=pen)
            base = pg.PlotDataItem(np.zeros_like(z), z, pen=pg.mkPen(None))
            self._add(self.z_plot, curve, bounds=True)
            self._add(self.z_plot, base)
            self._add(self.z_plot, pg.FillBetweenItem(curve, base, brush=brush))
        else:
            self._add(self.z_plot, pg.TextItem("z profile\nnot available", color=(200, 200, 200)))
        fraction = empty_fraction_of(self.openings_diag)
        for profile, plot, angle in ((u_profile, self.u_plot, 0), (z_profile, self.z_plot, 90)):
            if fraction is None or profile is None or not np.size(profile):
                continue
            level = fraction * float(np.median(np.asarray(profile, float)))
            line = pg.InfiniteLine(level, angle=angle, pen=pg.mkPen(255, 90, 90, width=1, style=Qt.DashLine))
            self._add(plot, line)
        # in a QLabel, not a plot title: a title's width would squeeze the z profile out of the layout
        self.legend.setText("Profiles: points per column along the wall (below) and per row in height (right)" + (
            f"; <span style='color:#ff8080'>dashed: empty below {fraction:.0%} of the median</span>"
            if fraction is not None else ""))
        # the opening extents on the profiles, so a reader sees which dip became which opening
        if self.building is not None:
            for opening in self.building.openings_of(self.wall.id):
                colour = QColor(style.KIND_COLOURS["door" if opening.kind == "door" else "window"])
                colour.setAlpha(50)
                region = pg.LinearRegionItem((opening.u_start_m, opening.u_start_m + opening.width_m),
                                             movable=False, brush=pg.mkBrush(colour), pen=pg.mkPen(None))
                self._add(self.u_plot, region)

"""Elevation view of one wall: its face density image in the wall's frame (u along the axis from its
start, z up from the storey elevation) with the opening rectangles, the density along the wall
below and the density in height at the side, each with the thresholds the openings stage used.

The view is fitted to the wall (not to a locked aspect, which made a long wall a strip); the
openings' labels are set in rows above the wall so that none covers another at the current zoom,
and the candidates the openings stage rejected are drawn (with their reason on hover) only when
asked.
"""
from __future__ import annotations

import numbers

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QFont
from PySide6.QtWidgets import (QCheckBox, QComboBox, QGraphicsRectItem, QHBoxLayout, QLabel, QStackedWidget,
                               QVBoxLayout, QWidget)

from cloud2ifc.gui.views import style

SMALL_FONT = QFont()
SMALL_FONT.setPointSize(7)
#: Empty space around the wall when the view is fitted, as a fraction of its length and height.
FIT_MARGIN = 0.04
#: Screen pixels between two labels of one row, and between the wall's top and the first row.
LABEL_GAP_PX = 6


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
        self.rejected_box = QCheckBox("Rejected")
        self.rejected_box.setObjectName("showRejectedCandidates")
        self.rejected_box.setToolTip("Also draw the candidates the openings stage rejected (the reason on hover)")
        self.rejected_box.toggled.connect(lambda _: self._draw())
        self.aspect_box = QCheckBox("1:1")
        self.aspect_box.setToolTip("Keep metres equal in both directions (off: the wall fills the pane)")
        self.aspect_box.toggled.connect(lambda _: self.fit())
        head = QHBoxLayout()
        head.addWidget(self.title, 1)
        head.addWidget(self.rejected_box)
        head.addWidget(self.aspect_box)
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
        # a low pane (the elevation dock under the plan) goes to the image: the profile below stays
        # small, and its u axis serves the image too
        self.u_plot.setMaximumHeight(90)
        self.image_plot.hideAxis("bottom")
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
        self._labels: list = []     # (TextItem, u centre in m, width and height in px) of the openings
        self._label_rows = 0
        self.image_plot.getViewBox().sigRangeChanged.connect(lambda *_: self._place_labels())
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
        self.fit()
        # the plots may have just been shown (placeholder before): fit again once laid out
        QTimer.singleShot(0, self.fit)

    def wall_top(self) -> float:
        """Top of the wall in the view's z (above its storey's elevation), m."""
        storey = next((s for s in self.building.storeys if s.id == self.wall.storey_id), None) \
            if self.building is not None else None
        return self.wall.base_z + self.wall.height - (storey.elevation if storey is not None else self.wall.base_z)

    def fit(self) -> None:
        """Show the whole wall with a small margin, and room above it for the label rows."""
        if self.wall is None:
            return
        box = self.image_plot.getViewBox()
        box.setAspectLocked(self.aspect_box.isChecked())
        length, top = self.wall.length, self.wall_top()
        margin_u, margin_z = FIT_MARGIN * length + 0.1, FIT_MARGIN * top + 0.1
        rows = self._rows(length + 2 * margin_u, -margin_u)
        # z range: the wall, its margins and `rows` label lines of the pane's height
        height_px = max(box.height(), 1.0)
        share = min((rows * self._line_px() + LABEL_GAP_PX) / height_px, 0.5)
        span = (top + 2 * margin_z) / (1.0 - share)
        box.setRange(xRange=(-margin_u, length + margin_u), yRange=(-margin_z, -margin_z + span), padding=0)
        self._place_labels()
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
        self._labels = []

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
        self._place_labels()

    def _draw_openings(self) -> None:
        if self.building is None:
            return
        ordered = sorted(self.building.openings_of(self.wall.id), key=lambda o: o.u_start_m)
        for opening in ordered:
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
            rect.setToolTip(f"{opening.id}: {opening.kind} {opening.width_m:.2f} \u00d7 {opening.height_m:.2f} m, "
                            f"sill {opening.sill_m:.2f} m, confidence {opening.confidence:.2f}, {opening.status}")
            label = pg.TextItem(style.opening_tag(opening, with_height=True), color=colour, anchor=(0.5, 1.0))
            label.setFont(SMALL_FONT)
            self._add(self.image_plot, label)
            size = label.textItem.boundingRect()
            self._labels.append((label, opening.u_center_m, size.width(), size.height()))
        if not self.rejected_box.isChecked():
            return
        for candidate in self.openings_diag.get("rejected", []) or []:
            box = _rectangle(candidate)
            if box is None:
                continue
            rect = QGraphicsRectItem(QRectF(*box))
            rect.setPen(pg.mkPen(150, 150, 150, width=1, style=Qt.DotLine))
            reason = candidate.get("reason", "") if isinstance(candidate, dict) else ""
            rect.setToolTip(f"rejected candidate: {reason}")
            self._add(self.image_plot, rect)

    def _rows(self, span_m: float, left_m: float) -> int:
        """Label rows needed when `span_m` metres of wall from `left_m` fill the pane's width."""
        return max((row for row, _ in self._label_layout(span_m, left_m).values()), default=-1) + 1

    def _label_layout(self, span_m: float, left_m: float) -> dict[int, tuple[int, float]]:
        """{label index: (row, centre u in m)} for a pane showing `span_m` metres from `left_m`: each
        label over its opening, kept inside the pane, in the lowest row where it overlaps no other."""
        pane = max(self.image_plot.getViewBox().width(), 1.0)
        scale = pane / max(span_m, 1e-6)                      # px per m
        ends: list[float] = []                                # per row: right end (px) of its last label
        layout = {}
        for index in sorted(range(len(self._labels)), key=lambda k: self._labels[k][1]):
            _, centre, width, _ = self._labels[index]
            middle = min(max((centre - left_m) * scale, width / 2), max(pane - width / 2, width / 2))
            left = middle - width / 2
            row = next((r for r, end in enumerate(ends) if left >= end + LABEL_GAP_PX), len(ends))
            if row == len(ends):
                ends.append(-np.inf)
            ends[row] = left + width
            layout[index] = (row, left_m + middle / scale)
        return layout

    def _line_px(self) -> float:
        """Height of one label row in pixels."""
        return max((height for *_, height in self._labels), default=0.0) + 1.0

    def _place_labels(self) -> None:
        """Put the opening labels in their rows above the wall, for the current zoom."""
        if not self._labels or self.wall is None:
            return
        box = self.image_plot.getViewBox()
        (u0, u1), (z0, z1) = box.viewRange()
        metres_per_px = (z1 - z0) / max(box.height(), 1.0)
        line = self._line_px() * metres_per_px
        base = self.wall_top() + LABEL_GAP_PX * metres_per_px
        for index, (row, centre) in self._label_layout(u1 - u0, u0).items():
            self._labels[index][0].setPos(centre, base + row * line)       # the label's bottom centre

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

"""Z histogram: point density in height (z up, density to the right) with the detected horizontal
surfaces, the slabs (top to underside) and each storey's wall band marked."""
from __future__ import annotations

import numbers

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor

from gui.views import style


class ZHistogramView(pg.PlotWidget):
    def __init__(self, parent=None) -> None:
        super().__init__(parent, background=QColor(18, 18, 24))
        self.setObjectName("zHistogramView")
        self.setLabel("left", "z", units="m")
        self.setLabel("bottom", "points per bin")
        self.getPlotItem().hideButtons()
        self._items: list = []
        self.current_storey_id = ""

    def set_content(self, building, slabs_diag, current_storey_id: str = "") -> None:
        """Draw the histogram of the slabs stage (a dict; anything else: "not available")."""
        for item in self._items:
            self.removeItem(item)
        self._items = []
        self.current_storey_id = current_storey_id
        diag = slabs_diag if isinstance(slabs_diag, dict) else {}
        counts = diag.get("z_hist_counts")
        z0, dz = diag.get("z_hist_z0_m"), diag.get("z_bin_m")
        has_hist = counts is not None and np.size(counts) and isinstance(z0, numbers.Real) \
            and isinstance(dz, numbers.Real)
        top = 1.0
        if has_hist:
            counts = np.asarray(counts, dtype=float)
            edges = z0 + dz * np.arange(len(counts) + 1)
            top = float(counts.max()) or 1.0
            # z up, density to the right, as in a section through the building
            z = edges[:-1] + dz / 2
            curve = pg.PlotDataItem(counts, z, pen=pg.mkPen(150, 200, 255, width=1.5))
            curve.setZValue(20)           # the peaks sit exactly on the surface lines: draw them on top
            base = pg.PlotDataItem(np.zeros_like(z), z, pen=pg.mkPen(None))
            self._keep(base)
            self._keep(pg.FillBetweenItem(curve, base, brush=pg.mkBrush(120, 170, 230, 110)))
            self._keep(curve, bounds=True)
            threshold = diag.get("threshold")
            if isinstance(threshold, numbers.Real):
                self._keep(pg.InfiniteLine(float(threshold), angle=90, label="threshold",
                                           pen=pg.mkPen(255, 90, 90, style=Qt.DashLine),
                                           labelOpts={"color": (255, 140, 140), "position": 0.95}))
        else:
            self._keep(pg.TextItem("z histogram not available", color=(220, 220, 220)))
        if building is not None:
            for storey in building.storeys:
                colour = QColor(style.KIND_COLOURS["storey"])
                colour.setAlpha(70 if storey.id == current_storey_id else 25)
                if storey.wall_band_top_m > storey.wall_band_bottom_m:
                    band = pg.LinearRegionItem((storey.wall_band_bottom_m, storey.wall_band_top_m),
                                               orientation="horizontal", movable=False,
                                               brush=pg.mkBrush(colour), pen=pg.mkPen(None))
                    band.setZValue(-5)
                    self._keep(band)
                label = pg.TextItem(f"{storey.name or storey.id}  {storey.elevation:+.2f} m",
                                    color=(240, 240, 240), anchor=(0.0, 0.5))
                label.setPos(0.35 * top, storey.elevation + storey.height / 2)
                self._keep(label)
            for slab in building.slabs:
                colour = QColor(style.KIND_COLOURS["slab"])
                colour.setAlpha(90)
                region = pg.LinearRegionItem((slab.bottom_z, slab.top_z), orientation="horizontal",
                                             movable=False, brush=pg.mkBrush(colour),
                                             pen=pg.mkPen(style.KIND_COLOURS["slab"]))
                self._keep(region)
                label = pg.TextItem(f"{slab.kind} slab {slab.thickness * 100:.0f} cm",
                                    color=style.KIND_COLOURS["slab"], anchor=(0.0, 0.5))
                label.setPos(0.35 * top, (slab.top_z + slab.bottom_z) / 2)
                self._keep(label)
        for surface in diag.get("surfaces", []) or []:
            z = surface.get("z") if isinstance(surface, dict) else None
            if isinstance(z, numbers.Real):
                tag = str(surface.get("role") or "surface")
                self._keep(pg.InfiniteLine(float(z), angle=0, pen=pg.mkPen(240, 228, 66, width=1),
                                           label=f"{tag} {z:.2f}",
                                           labelOpts={"color": (240, 228, 66), "position": 0.8, "anchors": [(0, 1), (0, 1)]}))
        self.autoRange(padding=0.03)

    def _keep(self, item, bounds: bool = False):
        self.addItem(item, ignoreBounds=not bounds)
        self._items.append(item)
        return item

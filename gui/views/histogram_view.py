"""Z histogram: point density in height (z up, points per bin to the right on a log scale, so the
walls' plateau shows next to the floor and ceiling peaks) with the detected horizontal surfaces,
the slabs (top to underside) and each storey's wall band marked."""
from __future__ import annotations

import numbers

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor, QFont

from cloud2ifc.gui.views import style

LABEL_FONT = QFont()
LABEL_FONT.setPointSize(8)
#: Labels in one column closer than this fraction of the z range are pushed apart (about one text line).
LABEL_GAP_FRACTION = 0.045
#: Opacity (0-255) of a storey's wall band in the histogram: (other storeys, the current one).
STOREY_BAND_ALPHA = (25, 70)


def spread_labels(z: np.ndarray, gap: float) -> np.ndarray:
    """Label heights moved apart so that consecutive ones (in z order) are at least `gap` apart,
    keeping the group centred where the labels wanted to be. Returns the new heights (same order)."""
    z = np.asarray(z, dtype=float)
    if len(z) < 2:
        return z.copy()
    order = np.argsort(z)
    placed = z[order].copy()
    for i in range(1, len(placed)):
        placed[i] = max(placed[i], placed[i - 1] + gap)
    placed -= max(0.0, (placed - z[order]).mean())   # share the shift up and down
    for i in range(1, len(placed)):
        placed[i] = max(placed[i], placed[i - 1] + gap)
    out = np.empty_like(placed)
    out[order] = placed
    return out


class ZHistogramView(pg.PlotWidget):
    def __init__(self, parent=None) -> None:
        super().__init__(parent, background=QColor(18, 18, 24))
        self.setObjectName("zHistogramView")
        self.setLabel("left", "z", units="m")
        self.getAxis("left").enableAutoSIPrefix(False)
        self.setLogMode(x=True, y=False)
        self.getPlotItem().hideButtons()
        self._items: list = []
        self.current_storey_id = ""
        self._drawn_key = None
        self._storey_bands: dict = {}          # storey id -> its wall band

    def set_content(self, building, slabs_diag, current_storey_id: str = "") -> None:
        """Draw the histogram of the slabs stage (a dict; anything else: "not available").
        Nothing is redrawn when neither the histogram nor the storeys and slabs changed (a re-run
        of later stages, an edit of a wall)."""
        key = (id(slabs_diag), None if building is None else (
            tuple((s.id, s.name, s.elevation, s.height, s.wall_band_bottom_m, s.wall_band_top_m)
                  for s in building.storeys),
            tuple((s.kind, s.top_z, s.thickness) for s in building.slabs)))
        if key == self._drawn_key:
            self._mark_current_storey(current_storey_id)      # a storey step: the bands' shade only
            return
        self._drawn_key = key
        self._storey_bands = {}
        for item in self._items:
            self.removeItem(item)
        self._items = []
        self.current_storey_id = current_storey_id
        diag = slabs_diag if isinstance(slabs_diag, dict) else {}
        counts = diag.get("z_hist_counts")
        z0, dz = diag.get("z_hist_z0_m"), diag.get("z_bin_m")
        has_hist = counts is not None and np.size(counts) and isinstance(z0, numbers.Real) \
            and isinstance(dz, numbers.Real)
        threshold = diag.get("threshold")
        title = "points per bin (log)"
        if isinstance(threshold, numbers.Real) and threshold > 0:
            title += ", <span style='color:#ff8080'>dashed: threshold</span>"
        self.setLabel("bottom", title)
        log_top = 1.0
        z_range = [0.0, 1.0]
        if has_hist:
            counts = np.asarray(counts, dtype=float)
            z = z0 + dz * (np.arange(len(counts)) + 0.5)
            log_top = float(np.log10(max(counts.max(), 10.0)))
            z_range = [float(z[0]), float(z[-1])]
            # z up, density to the right, as in a section through the building; empty bins drawn as 1
            curve = pg.PlotDataItem(np.maximum(counts, 1.0), z, pen=pg.mkPen(150, 200, 255, width=1.5))
            curve.setZValue(20)           # the peaks sit exactly on the surface lines: draw them on top
            self._keep(curve, bounds=True)
            if isinstance(threshold, numbers.Real) and threshold > 0:
                self._keep(pg.InfiniteLine(float(np.log10(threshold)), angle=90,
                                           pen=pg.mkPen(255, 90, 90, style=Qt.DashLine)))
        else:
            self._keep(pg.TextItem("z histogram not available", color=(220, 220, 220)))
        gap = LABEL_GAP_FRACTION * max(z_range[1] - z_range[0], 1.0)
        left: list[tuple[float, str, QColor]] = []       # storey and slab names, at the left
        right: list[tuple[float, str, QColor]] = []      # detected surfaces, at the right
        if building is not None:
            for storey in building.storeys:
                colour = QColor(style.KIND_COLOURS["storey"])
                colour.setAlpha(STOREY_BAND_ALPHA[storey.id == current_storey_id])
                if storey.wall_band_top_m > storey.wall_band_bottom_m:
                    band = pg.LinearRegionItem((storey.wall_band_bottom_m, storey.wall_band_top_m),
                                               orientation="horizontal", movable=False,
                                               brush=pg.mkBrush(colour), pen=pg.mkPen(None))
                    band.setZValue(-5)
                    self._keep(band)
                    self._storey_bands[storey.id] = band
                left.append((storey.elevation + storey.height / 2,
                             f"{storey.name or storey.id}  {storey.elevation:+.2f} m", QColor(240, 240, 240)))
            for slab in building.slabs:
                colour = QColor(style.KIND_COLOURS["slab"])
                colour.setAlpha(90)
                self._keep(pg.LinearRegionItem((slab.bottom_z, slab.top_z), orientation="horizontal",
                                               movable=False, brush=pg.mkBrush(colour),
                                               pen=pg.mkPen(style.KIND_COLOURS["slab"])))
                left.append(((slab.top_z + slab.bottom_z) / 2, f"{slab.kind} slab {slab.thickness * 100:.0f} cm",
                             QColor(style.KIND_COLOURS["slab"]).lighter(130)))
        for surface in diag.get("surfaces", []) or []:
            z = surface.get("z") if isinstance(surface, dict) else None
            if isinstance(z, numbers.Real):
                self._keep(pg.InfiniteLine(float(z), angle=0, pen=pg.mkPen(240, 228, 66, width=1)))
                right.append((float(z), f"{surface.get('role') or 'surface'} {z:.2f}", QColor(240, 228, 66)))
        for labels, x, anchor in ((left, 0.03 * log_top, (0.0, 0.5)), (right, 0.99 * log_top, (1.0, 0.5))):
            heights = spread_labels(np.array([z for z, _, _ in labels]), gap)
            for (_, text, colour), z in zip(labels, heights):
                label = pg.TextItem(text, color=colour, anchor=anchor, fill=pg.mkBrush(18, 18, 24, 170))
                label.setFont(LABEL_FONT)
                label.setPos(x, z)
                label.setZValue(30)
                self._keep(label)
        self.autoRange(padding=0.03)

    def _mark_current_storey(self, current_storey_id: str) -> None:
        """Shade the current storey's wall band darker than the others'."""
        self.current_storey_id = current_storey_id
        for storey_id, band in self._storey_bands.items():
            colour = QColor(style.KIND_COLOURS["storey"])
            colour.setAlpha(STOREY_BAND_ALPHA[storey_id == current_storey_id])
            band.setBrush(pg.mkBrush(colour))
            band.update()

    def _keep(self, item, bounds: bool = False):
        self.addItem(item, ignoreBounds=not bounds)
        self._items.append(item)
        return item

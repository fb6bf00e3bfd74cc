"""Colours and small drawing helpers shared by the views and the tree (one look across the app)."""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor, QIcon, QPainter, QPixmap

#: Kind colours (colour-blind friendly, Okabe-Ito).
KIND_COLOURS = {
    "wall_external": QColor(230, 159, 0),
    "wall_internal": QColor(86, 180, 233),
    "wall_unknown": QColor(200, 200, 200),
    "door": QColor(0, 158, 115),
    "window": QColor(240, 228, 66),
    "slab": QColor(204, 121, 167),
    "space": QColor(213, 94, 0),
    "storey": QColor(160, 160, 160),
    "selected": QColor(255, 40, 40),
    "user": QColor(255, 255, 255),
}
STATUS_COLOURS = {"proposed": QColor(120, 160, 255), "accepted": QColor(40, 190, 90),
                  "rejected": QColor(220, 60, 60)}


def confidence_colour(confidence: float) -> QColor:
    """Red (0) -> yellow (0.5) -> green (1)."""
    c = float(np.clip(confidence, 0.0, 1.0))
    if c < 0.5:
        return QColor(215, int(48 + 2 * c * (200 - 48)), 39)
    t = 2 * (c - 0.5)
    return QColor(int(215 - t * 189), int(200 - t * 50), int(39 + t * 40))


def wall_colour_key(is_external) -> str:
    return {True: "wall_external", False: "wall_internal"}.get(is_external, "wall_unknown")


def density_colormap(first_visible: float = 0.3) -> pg.ColorMap:
    """A perceptual colour map for densities: empty cells black, and the part of "inferno" from
    `first_visible` (0..1) up for the densities, so that cells holding one or two points of a
    sparse scan still show instead of vanishing in inferno's near-black start."""
    stops = np.linspace(first_visible, 1.0, 32)
    colours = pg.colormap.get("inferno").map(stops, mode="byte")
    positions = np.concatenate([[0.0], 1e-3 + (1 - 1e-3) * np.linspace(0.0, 1.0, len(stops))])
    return pg.ColorMap(positions, np.vstack([[0, 0, 0, 255], colours]))


def log_density(image: np.ndarray) -> np.ndarray:
    """log(1 + density) as float32, for display."""
    return np.log1p(np.asarray(image, dtype=np.float32).clip(min=0))


def display_top(data: np.ndarray, percentile: float, max_samples: int = 1_000_000) -> float:
    """The `percentile` of the positive values of `data`, from an even sample of at most
    `max_samples` of them (a 20-million-pixel plan needs no exact percentile for its colour scale);
    1.0 when nothing is positive."""
    values = data[data > 0]
    if not len(values):
        return 1.0
    step = max(1, len(values) // max_samples)
    return float(np.percentile(values[::step], percentile))


def status_icon(kind_key: str, status: str, size: int = 14) -> QIcon:
    """A square of the kind's colour with a status dot (proposed blue, accepted green, rejected red)."""
    pixmap = QPixmap(size, size)
    pixmap.fill(Qt.transparent)
    painter = QPainter(pixmap)
    painter.setRenderHint(QPainter.Antialiasing)
    painter.setBrush(KIND_COLOURS.get(kind_key, QColor(180, 180, 180)))
    painter.setPen(QColor(40, 40, 40))
    painter.drawRect(1, 1, size - 3, size - 3)
    painter.setBrush(STATUS_COLOURS.get(status, QColor(150, 150, 150)))
    r = size // 2
    painter.drawEllipse(size - r - 1, size - r - 1, r, r)
    painter.end()
    return QIcon(pixmap)

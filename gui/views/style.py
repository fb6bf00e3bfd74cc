"""Colours and small drawing helpers shared by the views and the tree (one look across the app)."""
from __future__ import annotations

import functools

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
#: Elements a model check flagged ("to check"): a colour no element kind uses.
TO_CHECK_COLOUR = QColor(236, 64, 236)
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


def opening_tag(opening, with_height: bool = False) -> str:
    """A door's or window's label: "D 90" or "Win 120" (its width in cm; "Win 120×150" with the
    height). Not "W ...": the walls' ids ("W0-2") start with W."""
    tag = f"{'D' if opening.kind == 'door' else 'Win'} {opening.width_m * 100:.0f}"
    return tag + (f"\u00d7{opening.height_m * 100:.0f}" if with_height else "")


def density_colormap(first_visible: float = 0.3) -> pg.ColorMap:
    """A perceptual colour map for densities: empty cells black, and the part of "inferno" from
    `first_visible` (0..1) up for the densities, so that cells holding one or two points of a
    sparse scan still show instead of vanishing in inferno's near-black start."""
    stops = np.linspace(first_visible, 1.0, 32)
    colours = pg.colormap.get("inferno").map(stops, mode="byte")
    positions = np.concatenate([[0.0], 1e-3 + (1 - 1e-3) * np.linspace(0.0, 1.0, len(stops))])
    return pg.ColorMap(positions, np.vstack([[0, 0, 0, 255], colours]))


def density_display(counts: np.ndarray, percentile: float = 98.0) -> np.ndarray:
    """A density image of whole-number counts for display: uint8, 0 for empty cells, log(1 + count)
    scaled so that the `percentile` of the non-empty cells' counts is 255 (brighter ones saturate).

    Through a lookup table of the counts and their histogram: a 70-million-pixel plan takes a
    fraction of a second this way, where a float log image and a sorted percentile took seconds
    of the window's time."""
    counts = np.asarray(counts)
    if not np.issubdtype(counts.dtype, np.integer):
        counts = np.rint(counts).astype(np.int64)
    out = np.zeros(counts.shape, np.uint8)
    # a plan is mostly empty: only its filled cells are counted and looked up
    filled = counts > 0
    values = counts[filled]
    if len(values) == 0:
        return out
    histogram = np.cumsum(np.bincount(values))
    top = int(np.searchsorted(histogram, percentile / 100.0 * histogram[-1]))
    table = np.log1p(np.arange(len(histogram), dtype=np.float64)) * (255.0 / np.log1p(max(top, 1)))
    table = np.clip(table, 1.0, 255.0).astype(np.uint8)     # a filled cell never shows as empty
    out[filled] = table[values]
    return out


def image_pyramid(image: np.ndarray, smallest_px: int = 512) -> list[np.ndarray]:
    """`image` and its halvings, each cell the brightest of the 2 x 2 it covers (a one-cell wall line
    stays visible, where an average would fade it), until the larger side is at most `smallest_px`.
    An odd side's last cell covers one cell, so every level spans the plan and at most one of its own
    cells more. Halved by strided views in the image's own memory order (fast for a transposed one)."""
    levels = [image]
    while max(levels[-1].shape) > smallest_px:
        a = levels[-1]
        h, w = a.shape[0] // 2, a.shape[1] // 2
        half = a[0::2, 0::2].copy(order="K")
        np.maximum(half[:, :w], a[0::2, 1::2], out=half[:, :w])
        np.maximum(half[:h], a[1::2, 0::2], out=half[:h])
        np.maximum(half[:h, :w], a[1::2, 1::2], out=half[:h, :w])
        levels.append(half)
    return levels


@functools.lru_cache(maxsize=None)
def status_icon(kind_key: str, status: str, size: int = 14) -> QIcon:
    """A square of the kind's colour with a status dot (proposed blue, accepted green, rejected red);
    made once per kind and status (a tree of thousands of rows asks for the same few)."""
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

"""Plan view of one storey: density image (or mask) with walls, openings, slab outline and spaces.

World coordinates are the Building's local metres, x right, y up (the raster's rows run along y
upwards, so the image is transposed for pyqtgraph's [x, y] image axis order and placed by its extent).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pyqtgraph as pg
import shapely
from PySide6.QtCore import QPoint, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QFont, QPainterPath, QPolygonF, QTransform
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPathItem, QGraphicsSimpleTextItem

from cloud2ifc.gui.drafting import parse_length_angle, snap_point
from cloud2ifc.gui.views import style

MASK_COLOURS = pg.ColorMap([0.0, 1.0], [(10, 10, 14), (225, 225, 225)])
LABEL_FONT = QFont()
LABEL_FONT.setPointSize(7)
SPACE_NAME_FONT, SPACE_AREA_FONT = QFont(), QFont()
SPACE_NAME_FONT.setBold(True)

#: Display images kept for quick storey stepping (uint8, a byte a cell: a 9 M-point building's two
#: storeys hold 2 x 73 MB), oldest dropped first beyond this many MB.
IMAGE_CACHE_MB = 600
#: How far (m) the "to check" outline stands off an element, so it shows beside the selection's.
TO_CHECK_MARGIN_M = 0.08
#: How far (m) inside its outline a selected space's outline is drawn (its outline runs on wall faces).
SELECTED_SPACE_INSET_M = 0.15
#: The signature of a layer being drawn ahead, part by part (it matches no content).
_PARTIAL = object()
#: Hit tolerance of a click, in screen pixels.
CLICK_TOLERANCE_PX = 6
#: How near (screen pixels) a drawn point must come to a wall end, face or axis to snap to it.
SNAP_TOLERANCE_PX = 10
#: The Add Wall tool's prompts in the status bar.
FIRST_POINT_PROMPT = ("Add wall: click its first end (snaps to wall ends, faces and axes; Shift: no snap; "
                      "Esc ends the tool)")
SECOND_POINT_PROMPT = ("Add wall: click its second end, or type its length [<angle] and Enter; "
                       "now {length:.2f} m at {angle:.0f}\u00b0{snap}{typed}")
#: The Move tool's prompts.
MOVE_PICK_PROMPT = ("Move {wall}: click one of its ends to move that end, or the wall to move it whole; or type "
                    "a distance<angle (e.g. 1,2<0) and Enter to move it whole; Esc ends the tool{typed}")
MOVE_TO_PROMPT = ("Move {what}: click where it goes (snaps; Shift: no snap), or type a distance [<angle] and "
                  "Enter; now {length:.2f} m at {angle:.0f}\u00b0{snap}{typed}")


def wall_outline(wall, margin_m: float = 0.0) -> np.ndarray:
    """(4, 2) corners of a wall's footprint: its axis offset by half the thickness on both sides,
    grown by `margin_m` (m) all round."""
    d = wall.direction * margin_m
    start, end = np.asarray(wall.start, float) - d, np.asarray(wall.end, float) + d
    offset = wall.normal * (wall.thickness / 2 + margin_m)
    return np.array([start + offset, end + offset, end - offset, start - offset])


def opening_span(wall, opening) -> tuple[np.ndarray, np.ndarray]:
    """World points of an opening's two edges on its wall's axis."""
    start, d = np.asarray(wall.start, float), wall.direction
    return start + d * opening.u_start_m, start + d * (opening.u_start_m + opening.width_m)


def label_point(outline) -> np.ndarray:
    """A point well inside a polygon (its pole of inaccessibility, within 5 cm), where a label does
    not sit on the walls the way a vertex mean can in an L-shaped room."""
    from shapely.geometry import Polygon
    from shapely.ops import polylabel
    polygon = Polygon(outline)
    if not polygon.is_valid or polygon.area <= 0:
        return np.asarray(outline, float).mean(axis=0)
    p = polylabel(polygon, tolerance=0.05)
    return np.array([p.x, p.y])


def _polygon(points) -> QPolygonF:
    return QPolygonF([QPointF(float(x), float(y)) for x, y in points])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(distance from p to segment ab, position along ab in metres from a)."""
    ab = b - a
    length = float(np.hypot(*ab))
    if length < 1e-9:
        return float(np.hypot(*(p - a))), 0.0
    u = float(np.dot(p - a, ab) / length)
    closest = a + ab * (np.clip(u, 0.0, length) / length)
    return float(np.hypot(*(p - closest))), u


class _PlanViewBox(pg.ViewBox):
    """The plan's view box: a right-click on an element asks `element_menu(event)` for the element's
    own menu (Accept, Reject, ...); elsewhere it opens pyqtgraph's view menu. Shift+drag draws a
    selection box and calls `box_selected(world rect, additive)` when released (Ctrl too: added to
    the selection); a plain drag pans."""

    def __init__(self, element_menu, box_selected) -> None:
        super().__init__()
        self._element_menu = element_menu
        self._box_selected = box_selected

    def mouseClickEvent(self, ev) -> None:
        if ev.button() == Qt.RightButton and self._element_menu(ev):
            ev.accept()
            return
        super().mouseClickEvent(ev)

    def mouseDragEvent(self, ev, axis=None) -> None:
        if ev.button() != Qt.LeftButton or not ev.modifiers() & Qt.ShiftModifier:
            super().mouseDragEvent(ev, axis)
            return
        ev.accept()
        self.updateScaleBox(ev.buttonDownPos(), ev.pos())       # pyqtgraph's rubber band, in view coords
        if ev.isFinish():
            self.rbScaleBox.hide()
            rect = self.childGroup.mapRectFromParent(QRectF(ev.buttonDownPos(), ev.pos())).normalized()
            self._box_selected(rect, bool(ev.modifiers() & Qt.ControlModifier))


class PlanView(pg.PlotWidget):
    """The storey plan. Signals carry element ids and world coordinates in metres."""

    elementClicked = Signal(str)                      # "" when the click hit nothing
    elementToggled = Signal(str)                      # Ctrl+click: add to or take from the selection
    boxSelected = Signal(list, bool)                  # ids inside a Shift+drag box, added (Ctrl) or not
    cursorMoved = Signal(float, float)
    wallEndMoved = Signal(str, str, float, float)     # wall id, "start" | "end", x, y
    wallDrawn = Signal(float, float, float, float)    # x0, y0, x1, y1
    wallMoved = Signal(str, str, float, float)        # the Move tool: wall id, "wall" | "start" | "end", dx, dy
    elementMenuRequested = Signal(str, QPoint)        # element id, global screen position
    promptChanged = Signal(str)                       # what the active tool asks for, for the status bar

    def __init__(self, parent=None) -> None:
        super().__init__(parent, background=QColor(18, 18, 24), viewBox=_PlanViewBox(self._element_menu, self._on_box))
        self.setObjectName("planView")
        self.setAspectLocked(True)
        self.showGrid(x=False, y=False)
        self.setLabel("bottom", "x", units="m")
        self.setLabel("left", "y", units="m")
        self.getPlotItem().hideButtons()
        # a large plan is shown from a pyramid of halved images (`image_pyramid`), the level that
        # matches the screen's pixels picked as the view zooms; pyqtgraph's own downsampling would
        # average the whole plan again at every storey step and zoom (0.7 s for 73 M cells)
        self._image = pg.ImageItem(autoDownsample=False)
        self._pyramid: list[np.ndarray] = []
        self._pyramid_levels = (0, 255)
        self._image.setZValue(-10)
        self.addItem(self._image)
        self._layers: dict[tuple, list] = {}    # (storey id, layer name) -> its items (see redraw_overlay)
        self._layer_keys: dict[tuple, object] = {}
        self._building_layer: list = []
        self._paths: dict = {}
        self._label_parent = None
        self._handles: list = []
        self._message = pg.TextItem("", color=(220, 220, 220), anchor=(0.5, 0.5))
        self.addItem(self._message, ignoreBounds=True)
        self._scale = pg.ScaleBar(1.0, suffix="m", brush=pg.mkBrush(240, 240, 240), pen=pg.mkPen(None))
        self._scale.setParentItem(self.getViewBox())
        self._scale.anchor((1, 1), (1, 1), offset=(-30, -30))
        self.legend = self._build_legend()
        self.building = None
        self.storey = None
        self.raster = None
        self.hidden: set[str] = set()
        self.selected_id = ""                    # the primary selection: handles, properties
        self.selected_ids: set[str] = set()      # every selected element, the primary one included
        self.to_check: set[str] = set()          # ids a model check flagged
        self.colour_mode = "kind"
        self._fill_legend()
        self.show_mask = False
        self.add_wall_mode = False
        self._first_click = None
        self.move_wall_id = ""            # the Move tool's wall ("" when the tool is off)
        self._move_which = ""             # what it moves once a base point is picked: "wall", "start", "end"
        self._move_base = None            # the picked base point
        self._typed = ""                  # a length [<angle] typed while drawing
        self._cursor = None               # the last snapped cursor point while drawing
        self._draft = pg.PlotDataItem([], [], pen=pg.mkPen(style.KIND_COLOURS["user"], width=2, style=Qt.DashLine))
        self._snap_marker = pg.ScatterPlotItem([], [], size=12, symbol="o", pen=pg.mkPen(style.TO_CHECK_COLOUR, width=2),
                                               brush=pg.mkBrush(None))
        for item in (self._draft, self._snap_marker):
            item.setZValue(12)
            self.addItem(item, ignoreBounds=True)
        self._drawn_key = None
        self._image_cache: dict = {}
        self._image_jobs: dict = {}            # cache key -> Future of a display image made in a thread
        self._image_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="plan-image")
        self.scene().sigMouseClicked.connect(self._on_click)
        self.scene().sigMouseMoved.connect(self._on_move)
        self.getViewBox().sigTransformChanged.connect(self._show_pyramid_level)

    def _build_legend(self) -> pg.LegendItem:
        """The key to the plan, in its top-left corner (filled by `_fill_legend`)."""
        legend = pg.LegendItem(offset=(8, 8), labelTextSize="8pt", labelTextColor=(230, 230, 230),
                               brush=pg.mkBrush(18, 18, 24, 210), pen=pg.mkPen(90, 90, 100))
        legend.setParentItem(self.getViewBox())
        return legend

    def _fill_legend(self) -> None:
        """The legend's entries for the colour mode: element kinds by colour, or the confidence
        scale when elements are coloured by confidence; then review states and "to check" by line."""
        legend = self.legend
        legend.clear()
        if self.colour_mode == "confidence":
            swatches = [(style.confidence_colour(c), f"confidence {c:.2f}" + note)
                        for c, note in ((1.0, " (high)"), (0.75, ""), (0.5, ""), (0.25, ""), (0.0, " (low)"))]
        else:
            swatches = [(style.KIND_COLOURS[key], name) for key, name in (
                ("wall_external", "exterior wall"), ("wall_internal", "interior wall"),
                ("wall_unknown", "wall, side unknown"), ("door", "door"), ("window", "window"),
                ("slab", "slab edge"), ("space", "space"))]
        for colour, name in swatches:
            legend.addItem(pg.ScatterPlotItem(symbol="s", size=10, brush=pg.mkBrush(colour), pen=pg.mkPen(colour)),
                           name)
        grey = QColor(200, 200, 200)
        for pen, name in ((pg.mkPen(grey, width=1.2), "proposed"), (pg.mkPen(grey, width=2.5), "accepted"),
                          (pg.mkPen(style.STATUS_COLOURS["rejected"], width=1.5, style=Qt.DashLine), "rejected (crossed)"),
                          (pg.mkPen(style.TO_CHECK_COLOUR, width=3, style=Qt.DashLine), "to check"),
                          (pg.mkPen(style.KIND_COLOURS["selected"], width=3), "selected")):
            legend.addItem(pg.PlotDataItem([], [], pen=pen), name)

    def legend_entries(self) -> list[str]:
        """The legend's labels, top to bottom."""
        return [label.text for _, label in self.legend.items]

    # -- content -------------------------------------------------------------------------
    def set_content(self, building, storey, raster, hidden: set[str] | None = None,
                    zoom: bool = False) -> None:
        """Show `storey` of `building` over `raster` (a PlanRaster, or None: "not available")."""
        self.building, self.storey, self.raster = building, storey, raster
        if hidden is not None:
            self.hidden = set(hidden)
        self._draw_image()
        self.redraw_overlay()
        if zoom:
            self.zoom_to_extent()

    def set_colour_mode(self, mode: str) -> None:
        """"kind" or "confidence" (the legend follows)."""
        self.colour_mode = mode
        self._fill_legend()
        self.redraw_overlay()

    def set_show_mask(self, show: bool) -> None:
        self.show_mask = bool(show)
        self._draw_image()

    def set_selected(self, element_id: str, others=()) -> None:
        """Select `element_id` (the primary selection, "" for none) and the ids in `others`."""
        self.selected_id = element_id or ""
        self.selected_ids = ({self.selected_id} if self.selected_id else set()) | set(others)
        self.redraw_overlay()

    def set_to_check(self, element_ids) -> None:
        """Mark the elements a model check flagged."""
        self.to_check = set(element_ids)
        self.redraw_overlay()

    def set_add_wall_mode(self, on: bool) -> None:
        self.add_wall_mode = bool(on)
        self._start_tool(on)
        if on:
            self.promptChanged.emit(FIRST_POINT_PROMPT)

    def set_move_wall(self, wall_id: str) -> None:
        """Start the Move tool on wall `wall_id` ("" ends it): the user picks an end or the wall
        (the base point), then clicks where it goes or types a distance and angle."""
        self.move_wall_id = wall_id or ""
        self._start_tool(bool(wall_id))
        if wall_id:
            self.promptChanged.emit(MOVE_PICK_PROMPT.format(wall=wall_id, typed=""))

    def _start_tool(self, on: bool) -> None:
        """Clear what a drawing tool held (first point, base point, typed text, rubber band)."""
        self._first_click = self._move_base = None
        self._move_which = ""
        self._typed = ""
        self._draft.setData([], [])
        self._snap_marker.setData([], [])
        self.setCursor(Qt.CrossCursor if on else Qt.ArrowCursor)
        self.redraw_overlay()

    def snap(self, x: float, y: float, anchor=None, exclude=()) -> tuple[np.ndarray, str]:
        """(x, y) snapped to the shown walls of the storey (gui.drafting.snap_point) within
        SNAP_TOLERANCE_PX on screen."""
        walls = [w for w in self.building.walls_of(self.storey.id) if w.id not in self.hidden] \
            if self.building is not None and self.storey is not None else []
        tolerance = SNAP_TOLERANCE_PX * abs(self.getViewBox().viewPixelSize()[0])
        return snap_point(walls, (x, y), tolerance, anchor=anchor, exclude=exclude)

    def _anchor(self):
        """The point the active tool measures from (a drawn wall's first end, a moved element's
        base point), or None."""
        return self._first_click if self.add_wall_mode else self._move_base

    def _move_target(self) -> str:
        """What the Move tool moves, for the prompt: "W0-3", "the start of W0-3"."""
        return self.move_wall_id if self._move_which in ("", "wall") else f"the {self._move_which} of {self.move_wall_id}"

    def _update_draft(self, x: float, y: float, snapping: bool = True) -> None:
        """Move the drawing tool's cursor: snap it, draw the rubber band from the first (or base)
        point, and say the length and angle in the prompt."""
        anchor = self._anchor()
        exclude = (self.move_wall_id,) if self.move_wall_id else ()
        other = self._moved_end_anchor()
        point, kind = self.snap(x, y, anchor=anchor if other is None else other, exclude=exclude) if snapping \
            else (np.array([x, y]), "")
        self._cursor = point
        self._snap_marker.setData([point[0]], [point[1]]) if kind else self._snap_marker.setData([], [])
        typed = f"; typed: {self._typed}" if self._typed else ""
        if anchor is None:
            self.promptChanged.emit(FIRST_POINT_PROMPT + (f" [{kind}]" if kind else "") if self.add_wall_mode
                                    else MOVE_PICK_PROMPT.format(wall=self.move_wall_id, typed=typed))
            return
        a = np.asarray(anchor, float)
        self._draft.setData([a[0], point[0]], [a[1], point[1]])
        v = point - a
        prompt = SECOND_POINT_PROMPT if self.add_wall_mode else MOVE_TO_PROMPT
        self.promptChanged.emit(prompt.format(
            what=self._move_target(), length=float(np.hypot(*v)), angle=float(np.degrees(np.arctan2(v[1], v[0]))),
            snap=f" [{kind}]" if kind else "", typed=typed))

    def _moved_end_anchor(self):
        """Moving one end of a wall: its other end (a snap squares the wall up from there)."""
        if self.move_wall_id and self._move_which in ("start", "end") and self.building is not None:
            wall = self.building.wall(self.move_wall_id)
            return wall.end if self._move_which == "start" else wall.start
        return None

    def keyPressEvent(self, event) -> None:
        """While drawing a wall from its first point, or moving a wall or a wall end: digits, a
        decimal point or comma, "<" or a space and an angle, then Enter draw it that long or move
        it that far (along the cursor's direction when no angle is typed); Backspace edits what was
        typed."""
        text = event.text()
        if not self.move_wall_id and (not self.add_wall_mode or self._first_click is None):
            super().keyPressEvent(event)
            return
        if event.key() in (Qt.Key_Return, Qt.Key_Enter) and self._typed:
            self._finish_typed()
        elif event.key() == Qt.Key_Backspace:
            self._typed = self._typed[:-1]
        elif text and (text.isdigit() or text in ".,< -"):
            self._typed += text
        else:
            super().keyPressEvent(event)
            return
        event.accept()
        if self._cursor is not None:
            self._update_draft(*self._cursor, snapping=False)
        elif self.move_wall_id:
            self.promptChanged.emit(MOVE_PICK_PROMPT.format(wall=self.move_wall_id, typed=f"; typed: {self._typed}"))

    def _finish_typed(self) -> None:
        tool = "Add wall" if self.add_wall_mode else f"Move {self.move_wall_id}"
        try:
            length, angle = parse_length_angle(self._typed)
            a = self._anchor()
            if angle is None and (a is None or self._cursor is None):
                raise ValueError("type an angle too (e.g. 1,2<0: 1.2 m towards +x), or click a base point first")
        except ValueError as exc:
            self._typed = ""
            self.promptChanged.emit(f"{tool}: {exc}")
            return
        a = np.zeros(2) if a is None else np.asarray(a, float)
        if angle is None:
            v = np.asarray(self._cursor, float) - a
            angle = float(np.degrees(np.arctan2(v[1], v[0]))) if np.hypot(*v) > 1e-9 else 0.0
        step = length * np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
        self._finish(a, a + step)

    def _finish(self, a: np.ndarray, b: np.ndarray) -> None:
        """The active tool's second point is `b`: draw the wall a-b, or move by b - a."""
        wall_id, which = self.move_wall_id, self._move_which or "wall"
        self._first_click = self._move_base = None
        self._typed = ""
        self._draft.setData([], [])
        if self.add_wall_mode:
            self.wallDrawn.emit(float(a[0]), float(a[1]), float(b[0]), float(b[1]))
        else:
            self.wallMoved.emit(wall_id, which, float(b[0] - a[0]), float(b[1] - a[1]))

    def zoom_to_extent(self, padding: float = 0.04) -> None:
        """Show the storey whole (`_extent`, `padding` of its size around), right of the legend when
        it is shown: a legend over the building would hide part of it on a small screen."""
        box = self._extent()
        if box is None:
            return
        x0, y0, x1, y1 = box
        w, h = (x1 - x0) * (1 + 2 * padding), (y1 - y0) * (1 + 2 * padding)
        x0, y0 = x0 - padding * (x1 - x0), y0 - padding * (y1 - y0)
        view = self.getViewBox().size()
        legend = self.legend.mapRectToParent(self.legend.boundingRect()).right() if self.legend.isVisible() else 0.0
        free = view.width() - legend
        if free > 0.3 * view.width() and view.height() > 0:
            scale = min(free / w, view.height() / h)          # pixels per metre with the legend's strip kept free
            x0 -= legend / scale
            w += legend / scale
        self.getViewBox().setRange(QRectF(x0, y0, w, h), padding=0.0)

    def zoom_to_element(self, element_id: str, margin_m: float = 1.0) -> bool:
        """Show a wall, or an opening with its wall's thickness around it, with `margin_m` around;
        False when `element_id` is neither on this storey."""
        if self.building is None or not element_id:
            return False
        try:
            element = self.building.element(element_id)
        except KeyError:
            return False
        wall_id = getattr(element, "wall_id", None)
        try:
            wall = self.building.wall(wall_id or element_id)
        except KeyError:
            return False
        points = wall_outline(wall) if wall_id is None else np.vstack(opening_span(wall, element))
        x0, y0 = points.min(axis=0) - margin_m
        x1, y1 = points.max(axis=0) + margin_m
        self.getViewBox().setRange(QRectF(x0, y0, x1 - x0, y1 - y0), padding=0.0)
        return True

    def _element_menu(self, event) -> bool:
        """Right-click: ask for the menu of the element under the cursor; False over nothing."""
        element_id = self.element_at(*self.world_pos(event.scenePos()))
        if element_id:
            self.elementMenuRequested.emit(element_id, event.screenPos().toPoint())
        return bool(element_id)

    def _extent(self, margin_m: float = 1.0):
        """(x0, y0, x1, y1) to show: the storey's walls and slab outline with `margin_m` around them
        (points seen through windows can lie far outside), else the whole plan raster."""
        if self.building is not None and self.storey is not None:
            pts = [p for w in self.building.walls_of(self.storey.id) for p in (w.start, w.end)]
            pts += [p for s in self.building.slabs if s.storey_id == self.storey.id for p in s.outline]
            if pts:
                arr = np.asarray(pts, float)
                return (*(arr.min(axis=0) - margin_m), *(arr.max(axis=0) + margin_m))
        if self.raster is not None and getattr(self.raster, "grid", None) is not None:
            return self.raster.grid.extent
        return None

    def _draw_image(self) -> None:
        raster = self.raster
        key = (id(raster), id(getattr(raster, "density", None)), self.show_mask)
        if raster is not None and key == self._drawn_key:
            return                       # same raster as shown: an edit or re-run of later stages
        self._drawn_key = key
        image = None
        if raster is not None:
            image = getattr(raster, "mask" if self.show_mask else "density", None)
        if image is None or getattr(raster, "grid", None) is None or np.size(image) == 0:
            self._image.clear()
            self._image.setVisible(False)
            self._message.setText("" if self.storey is None else "plan raster not available")
            return
        self._image.setVisible(True)
        self._message.setText("")
        self._pyramid, self._pyramid_levels, colours = self._display_image(raster, image)
        self._image.setColorMap(colours)
        self._image.clear()
        self._show_pyramid_level()

    def _show_pyramid_level(self, *_) -> None:
        """Show the pyramid's level whose cells are as near a screen pixel as possible without being
        larger (the full plan when zoomed in): max-pooled, so a thin wall stays visible."""
        if not self._pyramid or self.raster is None:
            return
        x0, y0, x1, y1 = self.raster.grid.extent
        metres_per_pixel = abs(self.getViewBox().viewPixelSize()[0])
        cells_per_pixel = metres_per_pixel * self._pyramid[0].shape[0] / max(x1 - x0, 1e-9)
        level = int(np.clip(np.floor(np.log2(max(cells_per_pixel, 1.0))), 0, len(self._pyramid) - 1))
        data = self._pyramid[level]
        if self._image.image is not data:
            self._image.setImage(data, levels=self._pyramid_levels, autoLevels=False)
            # a padded level reaches up to a cell of its own past the plan's far sides
            grow = np.array(data.shape, float) * 2 ** level / self._pyramid[0].shape
            self._image.setRect(QRectF(x0, y0, (x1 - x0) * grow[0], (y1 - y0) * grow[1]))

    def _display_image(self, raster, image):
        """(data, levels, colour map) to show; cached per raster, so stepping back to a storey does
        not recompute a many-million-pixel log image (nor to one `start_display_image` made ahead)."""
        key = (id(raster), id(image), self.show_mask)
        cached = self._image_cache.get(key)
        if cached is not None and cached[3] is raster:
            return cached[:3]
        job = self._image_jobs.pop(key, None)
        data = job.result() if job is not None and job.raster is raster else self._image_data(image, self.show_mask)
        cached = (data, (0, 1), MASK_COLOURS) if self.show_mask else (data, (0, 255), style.density_colormap())
        self._image_cache[key] = (*cached, raster)     # holding the raster keeps its id unique
        megabytes = lambda: sum(a.nbytes for c in self._image_cache.values() for a in c[0]) / 2**20  # noqa: E731
        while len(self._image_cache) > 1 and megabytes() > IMAGE_CACHE_MB:
            self._image_cache.pop(next(iter(self._image_cache)))
        return cached

    @staticmethod
    def _image_data(image, show_mask: bool) -> list[np.ndarray]:
        """The pyramid (`image_pyramid`) an ImageItem shows of a plan raster's density (log-scaled
        uint8) or mask, in pyqtgraph's [x, y] order."""
        shown = np.asarray(image, dtype=np.uint8) if show_mask else style.density_display(image, 98.0)
        return style.image_pyramid(shown.T)

    def start_display_image(self, raster):
        """Start making `raster`'s display image in a thread (numpy lets the window run meanwhile);
        returns a step that is False until the image is made, then caches it (None: nothing to make)."""
        image = getattr(raster, "mask" if self.show_mask else "density", None) if raster is not None else None
        if image is None or getattr(raster, "grid", None) is None or np.size(image) == 0:
            return None
        key = (id(raster), id(image), self.show_mask)
        if key not in self._image_cache and key not in self._image_jobs:
            job = self._image_pool.submit(self._image_data, image, self.show_mask)
            job.raster = raster
            self._image_jobs[key] = job

        def collect() -> bool:
            job = self._image_jobs.get(key)
            if job is not None and not job.done():
                return False
            if job is not None and job.raster is raster and key[2] == self.show_mask:
                self._display_image(raster, image)
            return True
        return collect

    # -- overlay -------------------------------------------------------------------------
    @property
    def _overlay(self) -> list:
        """Every overlay item of the storey shown, all layers."""
        shown = self.storey.id if self.storey is not None else None
        return [item for (storey_id, _), items in self._layers.items() if storey_id == shown for item in items]

    def _shown(self, storey=None) -> tuple[list, list, list, list]:
        """`storey`'s (default: the storey shown) walls, (wall, opening) pairs, spaces and floor
        slabs not hidden in the tree; the openings grouped by wall once, not looked up wall by wall."""
        building, storey = self.building, storey or self.storey
        walls = [w for w in building.walls if w.storey_id == storey.id and w.id not in self.hidden]
        by_wall: dict[str, list] = {}
        for o in building.openings:
            if o.id not in self.hidden:
                by_wall.setdefault(o.wall_id, []).append(o)
        openings = [(w, o) for w in walls for o in by_wall.get(w.id, ())]
        spaces = [s for s in building.spaces if s.storey_id == storey.id and len(s.outline) >= 3
                  and s.id not in self.hidden]
        slabs = [s for s in building.slabs if s.storey_id == storey.id and s.kind != "roof"
                 and len(s.outline) >= 3 and s.id not in self.hidden]
        return walls, openings, spaces, slabs

    def _element_layers(self, storey) -> list[tuple[str, object, list, object]]:
        """(name, signature, elements, draw one element) of `storey`'s element layers: slabs, spaces,
        walls, openings and the selection's marks. A layer whose signature is unchanged (e.g. the
        walls after a re-run of the openings stage) keeps its items, since adding many items is what
        takes time."""
        shown = self._shown(storey)
        walls, openings, spaces, slabs = shown
        wall_key = tuple((w.id, tuple(w.start), tuple(w.end), w.thickness, w.is_external, w.status, w.confidence)
                         for w in walls)
        mode = self.colour_mode
        slab_key = tuple((s.id, s.confidence, tuple(map(tuple, s.outline))) for s in slabs)
        space_key = tuple((s.id, s.name, s.area_m2, s.confidence, tuple(map(tuple, s.outline))) for s in spaces)
        # the openings are drawn from their walls' geometry only (not the walls' status or colour)
        geometry = tuple((w.id, tuple(w.start), tuple(w.end), w.thickness) for w in walls)
        opening_key = tuple((o.id, o.kind, o.u_start_m, o.width_m, o.status, o.confidence) for _, o in openings)
        # the selection's marks are a layer of their own: selecting redraws only them
        ids = {e.id for e in walls + spaces + slabs} | {o.id for _, o in openings}
        return [
            ("slabs", (mode, slab_key), slabs, self._add_slab),
            ("spaces", (mode, space_key), spaces, self._add_space),
            ("walls", (mode, wall_key, tuple(sorted(self.to_check & {w.id for w in walls}))), walls, self._add_wall),
            ("openings", (mode, geometry, tuple(sorted(self.to_check & {o.id for _, o in openings})), opening_key),
             openings, lambda pair: self._add_opening(*pair)),
            ("selection", (tuple(sorted(self.selected_ids & ids)), geometry, opening_key, slab_key, space_key),
             [shown], lambda all_shown: self._add_selection(*all_shown))]

    def redraw_overlay(self) -> None:
        """Draw the storey's layers (`_element_layers`), the first point of a wall being drawn and
        the selected wall's handles. Other storeys' layers are hidden, not removed: stepping back
        to a storey (or to one drawn ahead, `storey_steps`) shows them again."""
        building, storey = self.building, self.storey
        for item in self._handles:
            self.removeItem(item)
        self._handles = []
        if building is None or storey is None:
            for name in list(self._layers):
                self._set_layer(name, None, lambda: None)
            return
        for (storey_id, _), items in self._layers.items():
            for item in items:
                item.setVisible(storey_id == storey.id)
        for name, key, elements, draw in self._element_layers(storey):
            self._set_layer((storey.id, name), key, lambda elements=elements, draw=draw: [draw(e) for e in elements])
        self._set_layer("marker", self._first_click, self._add_first_click)
        if self.selected_id and len(self.selected_ids) <= 1:
            self._add_selection_handles()

    def storey_steps(self, storey, elements_per_step: int = 40) -> list:
        """What showing `storey` the first time would draw, as steps that each take a fraction of
        the time (callables): its element layers, `elements_per_step` elements a step, drawn hidden.
        The window runs them in idle time after a result is shown (with `start_display_image` for
        its plan), so that stepping to a storey later only shows what is ready."""
        return [lambda name=name, start=start: self._prepare_layer(storey, name, start, start + elements_per_step)
                for name, _, elements, _ in self._element_layers(storey)
                for start in range(0, max(len(elements), 1), elements_per_step)]

    def _prepare_layer(self, storey, name: str, start: int, stop: int) -> None:
        """Draw elements [start, stop) of layer `name` of `storey`, hidden, into the layer begun by
        the step that drew its first ones; the layer takes its signature with its last element (till
        then it matches none, so a storey shown before it is done is drawn afresh). Nothing when the
        storey went or is the one shown, or the layer is already drawn."""
        if self.building is None or storey not in self.building.storeys or storey is self.storey:
            return
        full = (storey.id, name)
        for layer, key, elements, draw in self._element_layers(storey):
            if layer != name or self._layer_keys.get(full) == key:
                continue
            if start == 0:
                for item in self._layers.pop(full, []):
                    self.removeItem(item)
                self._layers[full], self._layer_keys[full] = [], _PARTIAL
            elif self._layer_keys.get(full) is not _PARTIAL:
                return                          # redrawn meanwhile (shown and left): the next start redoes it
            self._building_layer, self._paths, self._label_parent = self._layers[full], {}, None
            for element in elements[start:stop]:
                draw(element)
            self._flush_paths()
            for item in self._layers[full]:
                item.setVisible(False)
            if stop >= len(elements):
                self._layer_keys[full] = key

    def _set_layer(self, name, key, build) -> None:
        """Rebuild layer `name` of the storey shown (or the layer (storey id, name)) with `build()`
        unless it already shows `key`."""
        if isinstance(name, str):
            name = (self.storey.id, name)
        if name in self._layers and self._layer_keys.get(name) == key:
            return
        for item in self._layers.pop(name, []):
            self.removeItem(item)
        self._layers[name] = self._building_layer = []
        self._layer_keys[name] = key
        if key is not None:
            self._paths = {}
            self._label_parent = None
            build()
            self._flush_paths()

    def _path(self, pen_colour: QColor, width: float, line_style, brush: QColor | None, z: float) -> QPainterPath:
        """The shared path of the layer being built for one drawing style: elements of one style
        become one item (hundreds of items are slow to add to a plot)."""
        key = (pen_colour.rgba(), width, int(line_style.value) if hasattr(line_style, "value") else int(line_style),
               None if brush is None else brush.rgba(), z)
        if key not in self._paths:
            self._paths[key] = (QPainterPath(), pen_colour, width, line_style, brush, z)
        return self._paths[key][0]

    def _label(self, text: str, colour, pos, anchor: tuple[float, float], font: QFont = LABEL_FONT) -> None:
        """A fixed-size label at world point `pos`; `anchor` (0..1, 0..1) is the point of the text
        placed there, (0.5, 0) = top centre. A plain QGraphicsSimpleTextItem under one container per
        layer: far cheaper than a pyqtgraph TextItem when there are hundreds."""
        if self._label_parent is None:
            self._label_parent = QGraphicsPathItem()        # an empty item that only carries labels
            self._label_parent.setZValue(6)
            self._keep(self._label_parent)
        item = QGraphicsSimpleTextItem(text, self._label_parent)
        item.setFont(font)
        item.setBrush(QBrush(QColor(*colour) if isinstance(colour, tuple) else QColor(colour)))
        item.setFlag(QGraphicsItem.ItemIgnoresTransformations)
        box = item.boundingRect()
        item.setTransform(QTransform.fromTranslate(-anchor[0] * box.width(), -anchor[1] * box.height()))
        item.setPos(float(pos[0]), float(pos[1]))

    def labels(self) -> list[str]:
        """The texts of the labels shown (walls, openings, rooms) on the storey shown."""
        return [child.text() for item in self._overlay if item.isVisible() for child in item.childItems()
                if isinstance(child, QGraphicsSimpleTextItem)]

    def _flush_paths(self) -> None:
        for path, colour, width, line_style, brush, z in self._paths.values():
            item = QGraphicsPathItem(path)
            item.setPen(pg.mkPen(colour, width=width, style=line_style))
            item.setBrush(QBrush(brush) if brush is not None else QBrush(Qt.NoBrush))
            item.setZValue(z)
            self._keep(item)
        self._paths = {}

    def _add_first_click(self) -> None:
        if self._first_click is not None:
            self._keep(pg.ScatterPlotItem([self._first_click[0]], [self._first_click[1]], size=10,
                                          brush=pg.mkBrush(style.KIND_COLOURS["user"]), symbol="+"))

    def _keep(self, item, bounds: bool = False):
        self.addItem(item, ignoreBounds=not bounds)
        self._building_layer.append(item)
        return item

    def _element_colour(self, element, kind_key: str) -> QColor:
        if self.colour_mode == "confidence":
            return style.confidence_colour(element.confidence)
        return QColor(style.KIND_COLOURS[kind_key])

    def _add_wall(self, wall) -> None:
        colour = self._element_colour(wall, style.wall_colour_key(wall.is_external))
        outline = wall_outline(wall)
        if wall.status == "rejected":
            # rejected: no fill, a dashed outline and a cross in the rejected colour, whatever its length
            rejected = style.STATUS_COLOURS["rejected"]
            face = self._path(rejected, 1.5, Qt.DashLine, None, 0)
            face.addPolygon(_polygon(outline))
            face.closeSubpath()
            for a, b in ((0, 2), (1, 3)):
                face.moveTo(*outline[a])
                face.lineTo(*outline[b])
        else:
            fill = QColor(colour)
            fill.setAlpha(55)   # the density must show through
            # accepted walls get a heavier outline than proposed ones
            face = self._path(colour, 2.5 if wall.status == "accepted" else 1.2, Qt.SolidLine, fill, 0)
            face.addPolygon(_polygon(outline))
            face.closeSubpath()
            axis = self._path(colour.lighter(150), 1, Qt.DashLine, None, 0)
            axis.moveTo(*wall.start)
            axis.lineTo(*wall.end)
        if wall.id in self.to_check:
            self._halo(wall_outline(wall, TO_CHECK_MARGIN_M), style.TO_CHECK_COLOUR, Qt.DashLine)
        mid = (np.asarray(wall.start) + np.asarray(wall.end)) / 2 + wall.normal * (wall.thickness / 2 + 0.05)
        self._label(wall.id, (225, 225, 225, 190), mid, (0.5, 1.0))

    def _halo(self, outline: np.ndarray, colour: QColor, line_style) -> None:
        """A 3-pixel outline along the polygon `outline` (world points)."""
        path = self._path(colour, 3, line_style, None, 5)
        path.addPolygon(_polygon(outline))
        path.closeSubpath()

    def _add_opening(self, wall, opening) -> None:
        d, n, half = wall.direction, wall.normal, wall.thickness / 2
        a, b = opening_span(wall, opening)
        kind_key = "door" if opening.kind == "door" else "window"
        colour = self._element_colour(opening, kind_key)
        # the opening cuts the wall: paint its footprint in the canvas colour
        gap = self._path(colour, 1, Qt.SolidLine, QColor(18, 18, 24, 230), 2)
        gap.addPolygon(_polygon([a + n * half, b + n * half, b - n * half, a - n * half]))
        gap.closeSubpath()
        if opening.id in self.to_check:
            m, e = half + TO_CHECK_MARGIN_M, d * TO_CHECK_MARGIN_M
            self._halo(np.array([a - e + n * m, b + e + n * m, b + e - n * m, a - e - n * m]), style.TO_CHECK_COLOUR,
                       Qt.DashLine)
        rejected = opening.status == "rejected"
        if rejected:
            colour = style.STATUS_COLOURS["rejected"]
        self._opening_symbol(self._path(colour, 2, Qt.DashLine if rejected else Qt.SolidLine, None, 3), wall, opening,
                             (a, b, d, n))
        self._label(style.opening_tag(opening), colour, (a + b) / 2 - n * (half + 0.05), (0.5, 0.0))

    #: The angles of a door's swing arc, drawn as a polyline.
    _SWING = np.linspace(0, np.pi / 2, 24)

    @classmethod
    def _opening_symbol(cls, path: QPainterPath, wall, opening, frame=None) -> None:
        """Add an opening's plan symbol to `path`: a door's leaf and swing, a window's frame and glass.
        `frame`: (its edges a and b on the axis, the wall's direction and normal), when known."""
        a, b, d, n = frame if frame is not None else (*opening_span(wall, opening), wall.direction, wall.normal)
        half = wall.thickness / 2
        if opening.kind == "door":
            # leaf drawn open at 90 degrees from the hinge `a`, then the swing arc to `b`
            swing = a + opening.width_m * (np.cos(cls._SWING)[:, None] * n + np.sin(cls._SWING)[:, None] * d)
            path.addPolygon(_polygon(np.vstack([a, swing])))
        else:
            # window: frame lines on both faces and the glass on the axis
            for offset in (half, 0.0, -half):
                path.moveTo(*(a + n * offset))
                path.lineTo(*(b + n * offset))
            path.moveTo(*(a + n * half))
            path.lineTo(*(a - n * half))
            path.moveTo(*(b + n * half))
            path.lineTo(*(b - n * half))

    def _add_slab(self, slab) -> None:
        colour = self._element_colour(slab, "slab")
        outline = list(slab.outline) + [slab.outline[0]]
        xs, ys = zip(*outline)
        self._keep(pg.PlotDataItem(xs, ys, pen=pg.mkPen(colour, width=1.5, style=Qt.DashDotLine)), bounds=True)

    def _add_space(self, space) -> None:
        """A room's tinted floor (one path per colour for all rooms) and its name and area."""
        fill = QColor(self._element_colour(space, "space"))
        fill.setAlpha(28)
        floor = self._path(fill, 0, Qt.NoPen, fill, -5)
        floor.addPolygon(_polygon(space.outline))
        floor.closeSubpath()
        centre = label_point(space.outline)
        self._label(space.name or space.id, (240, 240, 240), centre, (0.5, 1.0), SPACE_NAME_FONT)
        self._label(f"{space.area_m2:.1f} m²", (240, 240, 240), centre, (0.5, 0.0), SPACE_AREA_FONT)

    def _add_selection(self, walls, openings, spaces, slabs) -> None:
        """The selected elements' marks: a wall's and a slab's outline, an opening's symbol, a room's
        outline just inside its walls (its own outline runs on their faces), in the selected colour."""
        colour, ids = style.KIND_COLOURS["selected"], self.selected_ids
        for wall in walls:
            if wall.id in ids:
                self._halo(wall_outline(wall), colour, Qt.SolidLine)
        symbols = self._path(colour, 3, Qt.SolidLine, None, 4)
        for wall, opening in openings:
            if opening.id in ids:
                self._opening_symbol(symbols, wall, opening)
        for slab in slabs:
            if slab.id in ids:
                self._halo(np.asarray(slab.outline, float), colour, Qt.SolidLine)
        rooms = [s for s in spaces if s.id in ids]
        for inner in shapely.buffer([shapely.Polygon(s.outline) for s in rooms], -SELECTED_SPACE_INSET_M,
                                    join_style="mitre") if rooms else ():
            for part in shapely.get_parts(inner):
                self._halo(np.asarray(part.exterior.coords[:-1]), colour, Qt.DashLine)

    def _add_selection_handles(self) -> None:
        try:
            wall = self.building.wall(self.selected_id)
        except KeyError:
            return
        for which in ("start", "end"):
            handle = pg.TargetItem(pos=tuple(getattr(wall, which)), size=12, symbol="s", movable=True,
                                   pen=pg.mkPen(style.KIND_COLOURS["selected"], width=2),
                                   brush=pg.mkBrush(255, 255, 255, 120))
            handle.setZValue(10)
            other = getattr(wall, "end" if which == "start" else "start")
            handle.sigPositionChanged.connect(
                lambda item, w=wall.id: self.promptChanged.emit(
                    f"Moving an end of {w}: drop it on a wall end, face or axis to snap; the ends joined "
                    "to it follow"))
            handle.sigPositionChangeFinished.connect(
                lambda item, w=wall.id, end=which, other=other: self.wallEndMoved.emit(
                    w, end, *map(float, self.snap(item.pos().x(), item.pos().y(), anchor=other, exclude=(w,))[0])))
            self.addItem(handle, ignoreBounds=True)
            self._handles.append(handle)

    # -- mouse ---------------------------------------------------------------------------
    def world_pos(self, scene_pos) -> tuple[float, float]:
        p = self.getViewBox().mapSceneToView(scene_pos)
        return float(p.x()), float(p.y())

    def _on_move(self, scene_pos) -> None:
        if self.getViewBox().sceneBoundingRect().contains(scene_pos):
            x, y = self.world_pos(scene_pos)
            self.cursorMoved.emit(x, y)
            if self.add_wall_mode or self.move_wall_id:
                from PySide6.QtWidgets import QApplication
                self._update_draft(x, y, snapping=not QApplication.keyboardModifiers() & Qt.ShiftModifier)

    def _on_click(self, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        if not self.getViewBox().sceneBoundingRect().contains(event.scenePos()):
            return
        x, y = self.world_pos(event.scenePos())
        if self.move_wall_id:
            self._move_click(x, y, snapping=not event.modifiers() & Qt.ShiftModifier)
            return
        if not self.add_wall_mode and event.modifiers() & Qt.ControlModifier:
            element_id = self.element_at(x, y)
            if element_id:
                self.elementToggled.emit(element_id)
            return
        if self.add_wall_mode:
            snapping = not event.modifiers() & Qt.ShiftModifier
            point = self.snap(x, y, anchor=self._first_click)[0] if snapping else np.array([x, y])
            if self._first_click is None:
                self._first_click = (float(point[0]), float(point[1]))
                self._typed = ""
                self.redraw_overlay()
                self._update_draft(x, y, snapping)
            else:
                self._finish(np.asarray(self._first_click, float), point)
            return
        self.elementClicked.emit(self.element_at(x, y))

    def _move_click(self, x: float, y: float, snapping: bool) -> None:
        """A click of the Move tool: first the base point (an end of the wall, within the snap
        distance, moves that end; a point on the wall moves it whole), then where it goes."""
        wall = self.building.wall(self.move_wall_id)
        if self._move_base is None:
            tolerance = SNAP_TOLERANCE_PX * abs(self.getViewBox().viewPixelSize()[0])
            near = [(float(np.hypot(x - p[0], y - p[1])), end, p) for end, p in (("start", wall.start), ("end", wall.end))]
            distance, end, p = min(near)
            if distance <= tolerance:
                self._move_which, self._move_base = end, np.asarray(p, float)
            elif self.element_at(x, y) == wall.id:
                self._move_which = "wall"
                self._move_base = self.snap(x, y)[0] if snapping else np.array([x, y])
            else:
                self.promptChanged.emit(f"Move {wall.id}: click on {wall.id} or on one of its ends (Esc ends the tool)")
                return
            self._typed = ""
            self._update_draft(x, y, snapping)
            return
        point = self.snap(x, y, anchor=self._moved_end_anchor(), exclude=(wall.id,))[0] if snapping \
            else np.array([x, y])
        self._finish(self._move_base, point)

    def _on_box(self, rect: QRectF, additive: bool) -> None:
        self.boxSelected.emit(self.elements_in(rect.left(), rect.top(), rect.right(), rect.bottom()), additive)

    def elements_in(self, x0: float, y0: float, x1: float, y1: float) -> list[str]:
        """Ids of the shown elements wholly inside the world box (x0, y0)-(x1, y1) (CAD's window
        selection): walls with both ends inside, openings with their centre, spaces and the floor
        slab with their whole outline."""
        if self.building is None or self.storey is None:
            return []
        lo, hi = np.minimum([x0, y0], [x1, y1]), np.maximum([x0, y0], [x1, y1])
        inside = lambda points: bool(np.all((lo <= points) & (points <= hi)))  # noqa: E731
        walls, openings, spaces, slabs = self._shown()
        ids = [w.id for w in walls if inside(np.array([w.start, w.end], float))]
        ids += [o.id for w, o in openings if inside(np.mean(opening_span(w, o), axis=0))]
        ids += [e.id for e in spaces + slabs if inside(np.asarray(e.outline, float))]
        return ids

    def element_at(self, x: float, y: float) -> str:
        """Id of the opening or wall under the world point (openings win), or ""."""
        if self.building is None or self.storey is None:
            return ""
        tolerance = CLICK_TOLERANCE_PX * abs(self.getViewBox().viewPixelSize()[0])
        p = np.array([x, y])
        best, best_d = "", np.inf
        walls = [w for w in self.building.walls_of(self.storey.id) if w.id not in self.hidden]
        for wall in walls:
            d, u = _segment_distance(p, np.asarray(wall.start, float), np.asarray(wall.end, float))
            if d > wall.thickness / 2 + tolerance:
                continue
            for opening in self.building.openings_of(wall.id):
                if opening.id not in self.hidden and opening.u_start_m <= u <= opening.u_start_m + opening.width_m:
                    return opening.id
            if d < best_d:
                best, best_d = wall.id, d
        return best

"""Properties of the selected element: position, size, confidence, point support and which values
were assumed. Editable values are checked where they are typed (numbers with a decimal point or
comma, ranges from the params and the element's geometry); an accepted one emits `editRequested`,
which the window turns into an undoable command, a refused one is put back and the reason shown
under the table."""
from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QLocale, Qt, QTimer, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (QAbstractItemView, QHeaderView, QLabel, QTableWidget, QTableWidgetItem, QVBoxLayout,
                               QWidget)

from cloud2ifc.engine.edits import element_kind

#: Editable numeric fields per kind: (label, field, index into a list field or None, unit).
EDITABLE = {
    "wall": [("start x", "start", 0, "m"), ("start y", "start", 1, "m"), ("end x", "end", 0, "m"),
             ("end y", "end", 1, "m"), ("thickness", "thickness", None, "m"), ("base z", "base_z", None, "m"),
             ("height", "height", None, "m")],
    "opening": [("distance from wall start", "u_start_m", None, "m"), ("width", "width_m", None, "m"),
                ("height", "height_m", None, "m"), ("sill", "sill_m", None, "m")],
    "slab": [("top z", "top_z", None, "m"), ("thickness", "thickness", None, "m")],
    "storey": [("elevation", "elevation", None, "m"), ("height", "height", None, "m")],
    "space": [("height", "height_m", None, "m")],
}
TEXT_FIELDS = {"storey": ["name"], "space": ["name"], "opening": ["kind"]}
FIELD_ROLE = Qt.UserRole
LABELS = {field: label for rows in EDITABLE.values() for label, field, index, _ in rows if index is None}


def number_locale() -> QLocale:
    """The user's locale for numbers, without group separators (1234.5 m, not 1,234.5 m)."""
    locale = QLocale()
    locale.setNumberOptions(QLocale.OmitGroupSeparator)
    return locale


def parse_number(text: str, locale: QLocale | None = None) -> float:
    """A length typed as "2.9", "2,9" or in the locale's own way, optionally followed by "m".
    Raises ValueError with a message for the user."""
    locale = locale or number_locale()
    cleaned = text.strip().removesuffix("m").strip().replace(" ", "").replace("\u00a0", "")
    cleaned = cleaned.replace(locale.decimalPoint(), ".").replace(",", ".")
    try:
        value = float(cleaned)
    except ValueError:
        raise ValueError(f"{text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{text.strip()!r} is not a finite number")
    return value


def _range_problem(label: str, value: float, low: float | None, high: float | None, why: str = "") -> str:
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = (f"between {low:.3f} and {high:.3f} m" if low is not None and high is not None else
                  f"at least {low:.3f} m" if low is not None else f"at most {high:.3f} m")
        return f"{label} {value:.3f} m refused: it must be {bounds}{why}"
    return ""


def edit_problem(building, element, field: str, value, params=None, area=None) -> str:
    """Why setting `field` of `element` to `value` makes no sense ("" when it does).

    params: the project's Params (the wall and slab thickness limits); area: (x0, y0, x1, y1) of the
    storey's scanned area in metres, where wall ends must lie."""
    kind = element_kind(element)
    label = LABELS.get(field, field)
    if kind == "wall":
        if field == "thickness":
            low, high = ((params.walls.min_thickness_m, params.walls.max_solid_thickness_m) if params is not None
                         else (1e-3, None))
            return _range_problem("thickness", value, low, high, " (the walls' thickness limits in Parameters)"
                                  if params is not None else "")
        if field == "height":
            return _range_problem("height", value, 1e-3, None)
        if field in ("start", "end"):
            if area is not None:
                x0, y0, x1, y1 = area
                for axis, (v, low, high) in zip("xy", ((value[0], x0, x1), (value[1], y0, y1))):
                    problem = _range_problem(f"{field} {axis}", v, low, high, " (the storey's scanned area)")
                    if problem:
                        return problem
            other = np.asarray(element.end if field == "start" else element.start, float)
            length = float(np.hypot(*(np.asarray(value, float) - other)))
            openings = building.openings_of(element.id) if building is not None else []
            reach = max((o.u_start_m + o.width_m for o in openings), default=0.0)
            if length < 1e-3:
                return f"{field} refused: the wall would have no length"
            if length < reach:
                return (f"{field} refused: the wall would be {length:.3f} m long, shorter than its openings "
                        f"reach ({reach:.3f} m)")
        return ""
    if kind == "opening":
        if field == "kind":
            return "" if value in ("door", "window") else f"kind {value!r} refused: it must be door or window"
        try:
            wall = building.wall(element.wall_id)
        except (KeyError, AttributeError):
            return ""
        u0 = value if field == "u_start_m" else element.u_start_m
        width = value if field == "width_m" else element.width_m
        sill = value if field == "sill_m" else element.sill_m
        height = value if field == "height_m" else element.height_m
        if field in ("width_m", "height_m"):
            problem = _range_problem(label, value, 1e-3, None)
            if problem:
                return problem
        if field in ("u_start_m", "width_m") and (u0 < 0 or u0 + width > wall.length + 1e-6):
            return (f"{label} {value:.3f} m refused: the opening would reach from {u0:.3f} to {u0 + width:.3f} m "
                    f"along its wall, which runs from 0 to {wall.length:.3f} m")
        storey = next((s for s in building.storeys if s.id == wall.storey_id), None)
        top = wall.base_z + wall.height - (storey.elevation if storey is not None else wall.base_z)
        if field in ("sill_m", "height_m") and (sill < 0 or sill + height > top + 1e-6):
            return (f"{label} {value:.3f} m refused: the opening would reach from {sill:.3f} to "
                    f"{sill + height:.3f} m above the floor, and its wall from 0 to {top:.3f} m")
        return ""
    if field == "thickness" and kind == "slab" and params is not None:
        return _range_problem("thickness", value, params.slabs.min_thickness_m, params.slabs.max_thickness_m,
                              " (the slabs' thickness limits in Parameters)")
    if field in ("height", "height_m", "thickness"):
        return _range_problem(label, value, 1e-3, None)
    return ""


class PropertiesTable(QTableWidget):
    """The property rows; see PropertiesPanel."""

    def __init__(self, parent=None) -> None:
        super().__init__(0, 3, parent)
        self.setObjectName("propertiesTable")
        self.setHorizontalHeaderLabels(["Property", "Value", "Note"])
        self.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeToContents)
        self.horizontalHeader().setSectionResizeMode(1, QHeaderView.Stretch)
        self.horizontalHeader().setSectionResizeMode(2, QHeaderView.ResizeToContents)
        self.verticalHeader().setVisible(False)
        self.setSelectionMode(QAbstractItemView.SingleSelection)
        self.setEditTriggers(QAbstractItemView.DoubleClicked | QAbstractItemView.EditKeyPressed
                             | QAbstractItemView.AnyKeyPressed)
        self.setTabKeyNavigation(False)      # Tab leaves the table for the next panel


class PropertiesPanel(QWidget):
    editRequested = Signal(str, str, object)      # element id, field name, new value
    editRefused = Signal(str)                     # why a typed value was put back

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("propertiesPanel")
        self.table = PropertiesTable()
        self.message = QLabel("")
        self.message.setObjectName("propertiesMessage")
        self.message.setWordWrap(True)
        self.message.setStyleSheet("QLabel { color: #ff6060; }")
        self.message.setVisible(False)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.table, 1)
        layout.addWidget(self.message)
        self.element = None
        self.building = None
        self.params = None
        self.area = None
        self._filling = False
        self.table.itemChanged.connect(self._on_changed)

    # the table's rows, for the window and scripts
    def item(self, row: int, column: int) -> QTableWidgetItem:
        return self.table.item(row, column)

    def rowCount(self) -> int:
        return self.table.rowCount()

    def show_element(self, building, element, params=None, area=None) -> None:
        """Fill the table for `element` (None clears it); params and area bound what may be typed
        (see edit_problem)."""
        if element is not self.element:
            self.message.setVisible(False)
        self.building, self.element, self.params, self.area = building, element, params, area
        self._filling = True
        self.table.setRowCount(0)
        if element is not None:
            kind = element_kind(element)
            assumed = set(element.assumed)
            self._row("id", element.id)
            self._row("kind", getattr(element, "kind", kind), field="kind" if kind == "opening" else None,
                      editable=kind == "opening")
            self._row("status", element.status)
            for name in TEXT_FIELDS.get(kind, []):
                if name != "kind":
                    self._row(name, getattr(element, name), field=name, editable=True)
            for label, name, index, unit in EDITABLE.get(kind, []):
                value = getattr(element, name)
                value = value[index] if index is not None else value
                self._row(f"{label} [{unit}]", number_locale().toString(float(value), "f", 3), field=name,
                          index=index, editable=True,
                          note="assumed" if name in assumed else "")
            self._derived(building, element, kind)
            self._row("confidence", f"{element.confidence:.2f}")
            self._row("point support", f"{element.point_support:,} points")
            self._row("assumed values", ", ".join(element.assumed) or "none (all measured)")
        self._filling = False

    def _derived(self, building, element, kind: str) -> None:
        if kind == "wall":
            self._row("length [m]", f"{element.length:.3f}")
            self._row("storey", element.storey_id)
            self._row("external", {True: "yes", False: "no"}.get(element.is_external, "unknown"),
                      note="assumed" if "is_external" in element.assumed else "")
        elif kind == "opening" and building is not None:
            try:
                wall = building.wall(element.wall_id)
            except KeyError:
                return
            centre = np.asarray(wall.start, float) + wall.direction * element.u_center_m
            self._row("host wall", wall.id)
            self._row("centre x, y [m]", f"{centre[0]:.3f}, {centre[1]:.3f}")
            try:
                self._row("bottom z [m]", f"{building.opening_bottom_z(element):.3f}")
            except KeyError:
                pass
        elif kind == "space":
            self._row("area [m²]", f"{element.area_m2:.2f}")
        elif kind == "slab":
            self._row("outline vertices", str(len(element.outline)))

    def _row(self, label: str, value, field: str | None = None, index: int | None = None,
             editable: bool = False, note: str = "") -> None:
        row = self.table.rowCount()
        self.table.insertRow(row)
        name_item = QTableWidgetItem(label)
        name_item.setFlags(Qt.ItemIsEnabled)
        value_item = QTableWidgetItem(str(value))
        value_item.setData(FIELD_ROLE, (field, index))
        if not editable:
            value_item.setFlags(Qt.ItemIsEnabled | Qt.ItemIsSelectable)
            value_item.setForeground(QColor(150, 150, 150))
        else:
            value_item.setToolTip("double-click to edit")
        note_item = QTableWidgetItem(note)
        note_item.setFlags(Qt.ItemIsEnabled)
        if note:
            note_item.setForeground(QColor(230, 159, 0))
        self.table.setItem(row, 0, name_item)
        self.table.setItem(row, 1, value_item)
        self.table.setItem(row, 2, note_item)

    def value_row(self, label_prefix: str) -> int:
        """Row whose property label starts with `label_prefix` (-1 when absent)."""
        for row in range(self.table.rowCount()):
            if self.table.item(row, 0).text().startswith(label_prefix):
                return row
        return -1

    def _on_changed(self, item: QTableWidgetItem) -> None:
        if self._filling or item.column() != 1 or self.element is None:
            return
        field, index = item.data(FIELD_ROLE) or (None, None)
        if field is None:
            return
        text = item.text().strip()
        current = getattr(self.element, field)
        try:
            if field == "name":
                value = text
            elif field == "kind":
                value = text.lower()
            elif index is not None:
                value = list(current)
                value[index] = parse_number(text)
            else:
                value = parse_number(text)
            problem = edit_problem(self.building, self.element, field, value, self.params, self.area)
        except ValueError as exc:
            problem = f"{LABELS.get(field, field)}: {exc}"
        if problem:
            self.show_element(self.building, self.element, self.params, self.area)   # put the valid value back
            self.message.setText(problem)
            self.message.setVisible(True)
            self.editRefused.emit(problem)
            return
        self.message.setVisible(False)
        if value != current:
            # deferred: the receiver rebuilds this table, which must not happen inside its own signal
            element_id = self.element.id
            QTimer.singleShot(0, lambda: self.editRequested.emit(element_id, field, value))

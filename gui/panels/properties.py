"""Properties of the selected element: position, size, confidence, point support and which values
were assumed. Editable values emit `editRequested`; the window turns that into an undoable command."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget, QTableWidgetItem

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


class PropertiesPanel(QTableWidget):
    editRequested = Signal(str, str, object)      # element id, field name, new value

    def __init__(self, parent=None) -> None:
        super().__init__(0, 3, parent)
        self.setObjectName("propertiesPanel")
        self.setHorizontalHeaderLabels(["Property", "Value", "Note"])
        self.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeToContents)
        self.horizontalHeader().setSectionResizeMode(1, QHeaderView.Stretch)
        self.horizontalHeader().setSectionResizeMode(2, QHeaderView.ResizeToContents)
        self.verticalHeader().setVisible(False)
        self.setSelectionMode(QAbstractItemView.SingleSelection)
        self.setEditTriggers(QAbstractItemView.DoubleClicked | QAbstractItemView.EditKeyPressed
                             | QAbstractItemView.AnyKeyPressed)
        self.element = None
        self.building = None
        self._filling = False
        self.itemChanged.connect(self._on_changed)

    def show_element(self, building, element) -> None:
        """Fill the table for `element` (None clears it)."""
        self.building, self.element = building, element
        self._filling = True
        self.setRowCount(0)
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
                self._row(f"{label} [{unit}]", f"{float(value):.3f}", field=name, index=index, editable=True,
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
        row = self.rowCount()
        self.insertRow(row)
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
        self.setItem(row, 0, name_item)
        self.setItem(row, 1, value_item)
        self.setItem(row, 2, note_item)

    def value_row(self, label_prefix: str) -> int:
        """Row whose property label starts with `label_prefix` (-1 when absent)."""
        for row in range(self.rowCount()):
            if self.item(row, 0).text().startswith(label_prefix):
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
            if field in ("name",):
                value = text
            elif field == "kind":
                if text not in ("door", "window"):
                    raise ValueError("kind must be door or window")
                value = text
            elif index is not None:
                value = list(current)
                value[index] = float(text)
            else:
                value = float(text)
        except ValueError:
            self.show_element(self.building, self.element)     # put the valid value back
            return
        if value != current:
            # deferred: the receiver rebuilds this table, which must not happen inside its own signal
            element_id = self.element.id
            QTimer.singleShot(0, lambda: self.editRequested.emit(element_id, field, value))

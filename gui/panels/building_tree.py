"""Building tree: Storeys > Walls > Openings, Slabs, Spaces, with counts, visibility check boxes and
an icon per kind and review status. Selecting elements (Ctrl/Shift for several) emits their ids.
Elements a model check flagged are marked "to check" (with the findings in their tooltip), and the
tree can show only those, or only low-confidence ones."""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTreeWidget, QTreeWidgetItem

from cloud2ifc.gui.views import style

ID_ROLE = Qt.UserRole
COLUMNS = ("Element", "Status", "Conf.", "Points")
#: Put before the name of an element a model check flagged.
TO_CHECK_MARK = "\u26a0 "


class BuildingTree(QTreeWidget):
    elementSelected = Signal(str)          # element id ("" for a group row)
    elementsSelected = Signal(list)        # the ids of every selected element row, current first
    visibilityChanged = Signal()

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("buildingTree")
        self.setHeaderLabels(COLUMNS)
        header = self.header()
        # the names first: as wide as they need, and the numbers after them (scrolled to when narrow)
        header.setStretchLastSection(False)
        for column in range(len(COLUMNS)):
            header.setSectionResizeMode(column, QHeaderView.ResizeToContents)
        self.setSelectionMode(QAbstractItemView.ExtendedSelection)
        self.setContextMenuPolicy(Qt.ActionsContextMenu)
        self.low_confidence_only = False
        self.low_confidence_below = 0.5
        self.to_check_only = False
        self.findings: dict[str, list[str]] = {}     # element id -> the model checks' messages on it
        self._items: dict[str, QTreeWidgetItem] = {}
        self._shown_rows: list[tuple] = []          # what the rows show (see _rows)
        self._filling = False
        self.itemSelectionChanged.connect(self._on_selection)
        self.itemChanged.connect(self._on_item_changed)

    # -- content -------------------------------------------------------------------------
    def set_building(self, building, hidden: set[str], selected_id: str = "") -> None:
        """Show `building`, keeping which groups were expanded. When the rows are the same elements
        in the same places as shown (an accept, a moved wall), only the rows whose text, status or
        findings changed are rewritten: rebuilding every row of a large building took most of an
        edit's time."""
        rows = self._rows(building) if building is not None else []
        header = self.header()
        # columns sized to their contents re-measure every row on each change: once, at the end
        for column in range(len(COLUMNS)):
            header.setSectionResizeMode(column, QHeaderView.Interactive)
        try:
            self._show_rows(rows, hidden)
        finally:
            for column in range(len(COLUMNS)):
                header.setSectionResizeMode(column, QHeaderView.ResizeToContents)
        self.select_id(selected_id)

    def _show_rows(self, rows: list[tuple], hidden: set[str]) -> None:
        if [row[:2] for row in rows] == [row[:2] for row in self._shown_rows]:
            self._filling = True          # a rewritten row is not a user's tick (itemChanged)
            for row, old in zip(rows, self._shown_rows):
                if row[2:] != old[2:]:
                    self._fill(self._items[row[0]], *row[2:])
            self._filling = False
            self._shown_rows = rows
            return
        expanded = {item.data(0, ID_ROLE) for item in self._items.values() if item.isExpanded()}
        first_fill = not self._items
        self._filling = True
        self.blockSignals(True)           # a rebuild is not a user's selection
        self.clear()
        self._items = {}
        for key, parent, element, kind_key, text, _ in rows:
            item = QTreeWidgetItem(self._items[parent] if parent else self.invisibleRootItem())
            item.setData(0, ID_ROLE, key)
            item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
            item.setCheckState(0, Qt.Unchecked if key in hidden else Qt.Checked)
            self._items[key] = item
            self._fill(item, element, kind_key, text, _)
        for key, item in self._items.items():
            if key.startswith("#") and key != "#storeys":
                self._sync_group_check(item)
        if "#storeys" in self._items:
            self._items["#storeys"].setExpanded(True)
        # the first time: every storey open on its walls
        opened = {row[0] for row in rows if row[1] == "#storeys" or row[0].startswith("#walls:")} if first_fill \
            else set()
        for key in expanded | opened:
            if key in self._items and self._items[key].childCount():
                self._items[key].setExpanded(True)
        self._shown_rows = rows
        self._filling = False
        self.blockSignals(False)

    def _rows(self, building) -> list[tuple]:
        """The rows to show, parents first: (key, parent key or "", element or None for a group row,
        kind key, text, what else the row shows: status, confidence, points, findings, assumed)."""
        by_wall: dict[str, list] = {}
        for o in building.openings:
            by_wall.setdefault(o.wall_id, []).append(o)

        def row(element, parent, kind_key, text):
            return (element.id, parent, element, kind_key, text,
                    (element.status, round(element.confidence, 2), element.point_support,
                     tuple(self.findings.get(element.id, ())), tuple(element.assumed)))
        rows = [("#storeys", "", None, "", f"Storeys ({len(building.storeys)})", ())]
        for storey in building.storeys:
            walls = [w for w in building.walls if w.storey_id == storey.id]
            slabs = [s for s in building.slabs if s.storey_id == storey.id]
            spaces = [s for s in building.spaces if s.storey_id == storey.id]
            left_out = f"  (left out: {storey.left_out})" if storey.left_out else ""
            rows.append(row(storey, "#storeys", "storey", f"{storey.name or storey.id}  {storey.elevation:+.2f} m{left_out}"))
            rows.append((f"#walls:{storey.id}", storey.id, None, "", f"Walls ({len(walls)})", ()))
            for wall in walls:
                openings = by_wall.get(wall.id, [])
                if not self._shown(wall) and not any(self._shown(o) for o in openings):
                    continue
                rows.append(row(wall, f"#walls:{storey.id}", style.wall_colour_key(wall.is_external),
                                f"{wall.id}  {wall.length:.2f} m \u00d7 {wall.thickness * 100:.0f} cm"
                                + (f"  ({len(openings)})" if openings else "")))
                rows += [row(o, wall.id, "door" if o.kind == "door" else "window",
                             f"{o.id}  {o.kind} {o.width_m * 100:.0f} x {o.height_m * 100:.0f}")
                         for o in openings if self._shown(o)]
            rows.append((f"#slabs:{storey.id}", storey.id, None, "", f"Slabs ({len(slabs)})", ()))
            rows += [row(s, f"#slabs:{storey.id}", "slab", f"{s.id}  {s.kind} {s.thickness * 100:.0f} cm")
                     for s in slabs if self._shown(s)]
            rows.append((f"#spaces:{storey.id}", storey.id, None, "", f"Spaces ({len(spaces)})", ()))
            rows += [row(s, f"#spaces:{storey.id}", "space", f"{s.name or s.id}  {s.area_m2:.1f} m²")
                     for s in spaces if self._shown(s)]
        return rows

    def _shown(self, element) -> bool:
        return ((not self.low_confidence_only or element.confidence < self.low_confidence_below)
                and (not self.to_check_only or element.id in self.findings))

    def _fill(self, item: QTreeWidgetItem, element, kind_key: str, text: str, shown: tuple) -> None:
        """Write a row: a group's text, or an element's name, status, confidence, points, icon and
        tooltip (assumed values, the model checks' findings)."""
        if element is None:
            item.setText(0, text)
            return
        status, confidence, points, findings, assumed = shown
        for column, value in enumerate((TO_CHECK_MARK + text if findings else text, status, f"{confidence:.2f}",
                                        f"{points:,}")):
            item.setText(column, value)
        item.setIcon(0, style.status_icon(kind_key, status))
        item.setForeground(1, style.STATUS_COLOURS.get(status, style.STATUS_COLOURS["proposed"]))
        item.setForeground(0, style.TO_CHECK_COLOUR if findings else self.palette().text())
        tips = (["assumed: " + ", ".join(assumed)] if assumed else []) + (["to check:", *findings] if findings else [])
        item.setToolTip(0, "\n".join(tips))

    def _sync_group_check(self, group: QTreeWidgetItem) -> None:
        states = {group.child(i).checkState(0) for i in range(group.childCount())}
        if states == {Qt.Unchecked}:
            group.setCheckState(0, Qt.Unchecked)
        elif len(states) > 1:
            group.setCheckState(0, Qt.PartiallyChecked)

    # -- selection / visibility ------------------------------------------------------------
    def select_id(self, element_id: str) -> None:
        self.select_ids([element_id] if element_id else [])

    def select_ids(self, element_ids: list[str]) -> None:
        """Select the rows of `element_ids` (the first one current), without emitting a selection."""
        items = [self._items[i] for i in element_ids if i in self._items]
        self.blockSignals(True)
        self.clearSelection()
        if items:
            self.setCurrentItem(items[0])
            for item in items:
                item.setSelected(True)
            self.scrollToItem(items[0])
        self.blockSignals(False)

    def item_for(self, element_id: str) -> QTreeWidgetItem | None:
        return self._items.get(element_id)

    def selected_id(self) -> str:
        ids = self.selected_ids()
        return ids[0] if ids else ""

    def selected_ids(self) -> list[str]:
        """Ids of the selected element rows (not group rows), the current row first."""
        current = self.currentItem()
        items = sorted(self.selectedItems(), key=lambda item: item is not current)
        return [key for key in (item.data(0, ID_ROLE) for item in items) if key and not key.startswith("#")]

    def hidden_ids(self) -> set[str]:
        return {key for key, item in self._items.items()
                if not key.startswith("#") and item.checkState(0) == Qt.Unchecked}

    def _on_selection(self) -> None:
        ids = self.selected_ids()
        if len(ids) > 1:
            self.elementsSelected.emit(ids)
        else:
            self.elementSelected.emit(ids[0] if ids else "")

    def _on_item_changed(self, item: QTreeWidgetItem, column: int) -> None:
        if self._filling or column != 0:
            return
        state = item.checkState(0)
        if state != Qt.PartiallyChecked and item.childCount():
            self._filling = True
            stack = [item.child(i) for i in range(item.childCount())]
            while stack:
                child = stack.pop()
                child.setCheckState(0, state)
                stack.extend(child.child(i) for i in range(child.childCount()))
            self._filling = False
        self.visibilityChanged.emit()

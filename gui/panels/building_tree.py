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
        self._filling = False
        self.itemSelectionChanged.connect(self._on_selection)
        self.itemChanged.connect(self._on_item_changed)

    # -- content -------------------------------------------------------------------------
    def set_building(self, building, hidden: set[str], selected_id: str = "") -> None:
        """Rebuild the tree, keeping which groups were expanded."""
        expanded = {item.data(0, ID_ROLE) for item in self._items.values() if item.isExpanded()}
        first_fill = not self._items
        self._filling = True
        self.blockSignals(True)           # a rebuild is not a user's selection
        self.clear()
        self._items = {}
        if building is not None:
            root = self._group(self.invisibleRootItem(), f"Storeys ({len(building.storeys)})", "#storeys", hidden)
            root.setExpanded(True)
            for storey in building.storeys:
                walls = building.walls_of(storey.id)
                slabs = [s for s in building.slabs if s.storey_id == storey.id]
                spaces = building.spaces_of(storey.id)
                s_item = self._element(root, storey, "storey",
                                       f"{storey.name or storey.id}  {storey.elevation:+.2f} m", hidden)
                w_group = self._group(s_item, f"Walls ({len(walls)})", f"#walls:{storey.id}", hidden)
                for wall in walls:
                    openings = building.openings_of(wall.id)
                    if not self._shown(wall) and not any(self._shown(o) for o in openings):
                        continue
                    w_item = self._element(w_group, wall, style.wall_colour_key(wall.is_external),
                                           f"{wall.id}  {wall.length:.2f} m \u00d7 {wall.thickness * 100:.0f} cm"
                                           + (f"  ({len(openings)})" if openings else ""), hidden)
                    for opening in openings:
                        if self._shown(opening):
                            self._element(w_item, opening, "door" if opening.kind == "door" else "window",
                                          f"{opening.id}  {opening.kind} {opening.width_m * 100:.0f} x "
                                          f"{opening.height_m * 100:.0f}", hidden)
                sl_group = self._group(s_item, f"Slabs ({len(slabs)})", f"#slabs:{storey.id}", hidden)
                for slab in slabs:
                    if self._shown(slab):
                        self._element(sl_group, slab, "slab", f"{slab.id}  {slab.kind} "
                                                              f"{slab.thickness * 100:.0f} cm", hidden)
                sp_group = self._group(s_item, f"Spaces ({len(spaces)})", f"#spaces:{storey.id}", hidden)
                for space in spaces:
                    if self._shown(space):
                        self._element(sp_group, space, "space", f"{space.name or space.id}  "
                                                                f"{space.area_m2:.1f} m²", hidden)
                for group in (w_group, sl_group, sp_group):
                    self._sync_group_check(group)
                if first_fill:
                    s_item.setExpanded(True)
                    w_group.setExpanded(True)
        for key in expanded:
            if key in self._items:
                self._items[key].setExpanded(True)
        self._filling = False
        self.blockSignals(False)
        self.select_id(selected_id)

    def _shown(self, element) -> bool:
        return ((not self.low_confidence_only or element.confidence < self.low_confidence_below)
                and (not self.to_check_only or element.id in self.findings))

    def _group(self, parent, text: str, key: str, hidden: set[str]) -> QTreeWidgetItem:
        item = QTreeWidgetItem(parent, [text])
        item.setData(0, ID_ROLE, key)
        item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
        item.setCheckState(0, Qt.Checked)
        self._items[key] = item
        return item

    def _element(self, parent, element, kind_key: str, text: str, hidden: set[str]) -> QTreeWidgetItem:
        item = QTreeWidgetItem(parent, [text, element.status, f"{element.confidence:.2f}",
                                        f"{element.point_support:,}"])
        item.setData(0, ID_ROLE, element.id)
        item.setIcon(0, style.status_icon(kind_key, element.status))
        item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
        item.setCheckState(0, Qt.Unchecked if element.id in hidden else Qt.Checked)
        item.setForeground(1, style.STATUS_COLOURS.get(element.status, style.STATUS_COLOURS["proposed"]))
        tips = (["assumed: " + ", ".join(element.assumed)] if element.assumed else [])
        if element.id in self.findings:
            item.setText(0, TO_CHECK_MARK + text)
            item.setForeground(0, style.TO_CHECK_COLOUR)
            tips += ["to check:"] + self.findings[element.id]
        if tips:
            item.setToolTip(0, "\n".join(tips))
        self._items[element.id] = item
        return item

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

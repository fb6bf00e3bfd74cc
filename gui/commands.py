"""Undoable edits. Each command changes the project through gui.project.Project (which records the
edit so it survives re-runs, and maps ids a re-run renumbered) and then asks the window to refresh."""
from __future__ import annotations

from typing import Any, Callable

from PySide6.QtGui import QUndoCommand

from cloud2ifc.engine.project import Project


class DeleteElementCommand(QUndoCommand):
    def __init__(self, project: Project, element_id: str, refresh: Callable[[], None]) -> None:
        super().__init__(f"Delete {element_id}")
        self.project, self.element_id, self.refresh = project, element_id, refresh
        self.generation = project.generation
        self._removed: tuple = ()

    def redo(self) -> None:
        self._removed = self.project.delete_element(self.project.current_id(self.element_id, self.generation))
        self.refresh()

    def undo(self) -> None:
        self.project.undelete(self._removed)
        self.refresh()


class AddElementCommand(QUndoCommand):
    def __init__(self, project: Project, element, refresh: Callable[[], None]) -> None:
        super().__init__(f"Add {element.id}")
        self.project, self.element, self.refresh = project, element, refresh

    def redo(self) -> None:
        self.project.add_element(self.element)
        self.refresh()

    def undo(self) -> None:
        self.project.remove_added(self.element.id)
        self.refresh()


class SetEachFieldsCommand(QUndoCommand):
    """Set fields of many elements, each its own values ([(element id, {field name: value})]), as one
    undo step; the window is refreshed once, not per element (e.g. a moved wall and the ends joined
    to it)."""

    def __init__(self, project: Project, changes: list[tuple[str, dict[str, Any]]], text: str,
                 refresh: Callable[[], None]) -> None:
        super().__init__(text)
        self.project, self.changes, self.refresh = project, [(i, dict(v)) for i, v in changes], refresh
        self.generation = project.generation
        self._tokens: list[tuple] = []

    def redo(self) -> None:
        # a re-run since the edit may have renumbered the elements
        self._tokens = [self.project.set_field(self.project.current_id(element_id, self.generation), name, value)
                        for element_id, values in self.changes for name, value in values.items()]
        self.refresh()

    def undo(self) -> None:
        for token in reversed(self._tokens):
            self.project.restore_field(token)
        self.refresh()


class SetManyFieldsCommand(SetEachFieldsCommand):
    """Set the same fields on many elements as one undo step, e.g. {"status": "accepted"} on the
    selection or on the rest of a storey."""

    def __init__(self, project: Project, element_ids: list[str], values: dict[str, Any], text: str,
                 refresh: Callable[[], None]) -> None:
        super().__init__(project, [(element_id, values) for element_id in element_ids], text, refresh)


class SetFieldsCommand(SetManyFieldsCommand):
    """Set one or more fields of one element, e.g. {"status": "rejected"} or {"kind": "door", "sill_m": 0}."""

    def __init__(self, project: Project, element_id: str, values: dict[str, Any], text: str,
                 refresh: Callable[[], None]) -> None:
        super().__init__(project, [element_id], values, text, refresh)

"""Review at scale: several elements selected at once (Ctrl+click, Shift+drag box, Ctrl/Shift in the
tree), accept/reject/delete on the whole selection as one undo step, "accept the rest of this
storey", the review counter in the status bar, the model checks' "to check" marks (tree filter, plan
outline, Log after a run) and the plan's legend.

The window keeps `selection` (every selected id, the primary one first) and `selected_id` (the
primary one: properties, elevation, end handles); `Review` changes both and redraws what shows them.
"""
from __future__ import annotations

from PySide6.QtWidgets import QCheckBox, QLabel

from cloud2ifc.engine.checks import CheckReport, check_model
from cloud2ifc.engine.edits import REVIEWED_LISTS, review_counts, storey_element_ids
from cloud2ifc.gui.commands import DeleteElementCommand, SetManyFieldsCommand

#: The prompt of the select tool (the default one), in the status bar.
#: (short enough for the status bar of a 1366-pixel screen; F1 lists the rest)
SELECT_PROMPT = ("Click selects (Ctrl toggles); Shift+drag boxes walls, openings, rooms and slab wholly inside; "
                 "A accepts, R rejects, Shift+A the rest")


class Review:
    """The window's review tools: actions, the counter label and the to-check filter box."""

    def __init__(self, window) -> None:
        self.window = window
        self.findings: dict[str, list[str]] = {}
        self.report = None                  # the model checks' last CheckReport
        self._checked: dict = {}            # storey id: (what it was checked on, its CheckReport)
        a = window._action
        self.actionAcceptRest = a("actionAcceptRest", "Accept Rest of &Storey", self.accept_rest_of_storey,
                                  "Shift+A", "Accept every element of this storey still proposed (Shift+A)")
        self.actionSelectStorey = a("actionSelectStorey", "Select All on Storey", self.select_storey, "Ctrl+A",
                                    "Select every wall, opening, space and slab of this storey (Ctrl+A)")
        self.actionLegend = a("actionLegend", "&Legend", window.plan_view.legend.setVisible, "L",
                              "Show the plan's legend: element kinds, review states, to check (L)", checkable=True)
        self.actionLegend.setChecked(True)
        self.counter_label = QLabel("")
        self.counter_label.setObjectName("reviewCounter")
        self.counter_label.setToolTip("Elements accepted or rejected: whole building (this storey)")
        self.to_check_box = QCheckBox("Only to check")
        self.to_check_box.setObjectName("toCheckBox")
        self.to_check_box.setToolTip("Show only elements a model check flagged: short walls, close parallel "
                                     "walls, overlaps, walls outside the slab, overlapping openings, floor "
                                     "in no space")
        self.to_check_box.toggled.connect(self._on_to_check)
        window.plan_view.elementToggled.connect(self.toggle)
        window.plan_view.boxSelected.connect(self.box_selected)
        window.tree.elementsSelected.connect(self.select)

    # -- selection -------------------------------------------------------------------------
    def select(self, element_ids: list[str]) -> None:
        """Select `element_ids` (existing ones; the first is the primary selection) everywhere."""
        w = self.window
        ids = [i for i in dict.fromkeys(element_ids) if w._element_or_none(i) is not None]
        if len(ids) <= 1:
            w.select_element(ids[0] if ids else "")
            return
        w.selection, w.selected_id = ids, ids[0]
        w.tree.select_ids(ids)
        w.plan_view.set_selected(w.selected_id, ids)
        w._show_selection_details()
        w.stage_label.setText(f"{len(ids)} elements selected: A accepts, R rejects, Del deletes them all")

    def toggle(self, element_id: str) -> None:
        """Ctrl+click: add `element_id` to the selection, or take it out."""
        ids = list(self.window.selection)
        self.select([i for i in ids if i != element_id] if element_id in ids else ids + [element_id])

    def box_selected(self, element_ids: list[str], additive: bool) -> None:
        self.select((list(self.window.selection) if additive else []) + element_ids)

    def select_storey(self) -> None:
        w = self.window
        storey = w.current_storey()
        if storey is not None:
            hidden = w.tree.hidden_ids()
            self.select([i for i in storey_element_ids(w.project.building, storey.id) if i not in hidden])

    # -- batch edits -----------------------------------------------------------------------
    def set_status(self, element_ids: list[str], status: str) -> None:
        """Give every element of `element_ids` `status`, as one undo step."""
        w = self.window
        ids = [i for i in element_ids if getattr(w._element_or_none(i), "status", status) != status]
        if ids:
            w.undo_stack.push(SetManyFieldsCommand(w.project, ids, {"status": status},
                                                   f"{status.capitalize()} {len(ids)} elements", w.refresh))

    def accept_rest_of_storey(self) -> None:
        """Accept every element of the current storey that is still proposed."""
        w = self.window
        storey = w.current_storey()
        if storey is None:
            return
        building = w.project.building
        status = {e.id: e.status for attr in REVIEWED_LISTS for e in getattr(building, attr)}
        proposed = [i for i in storey_element_ids(building, storey.id) if status[i] == "proposed"]
        if not proposed:
            w.log_panel.log(f"every element of {storey.name or storey.id} is reviewed already")
            return
        w.undo_stack.push(SetManyFieldsCommand(w.project, proposed, {"status": "accepted"},
                                               f"Accept the rest of {storey.name or storey.id} ({len(proposed)})",
                                               w.refresh))
        w.log_panel.log(f"accepted the {len(proposed)} proposed elements of {storey.name or storey.id}", "ok")

    def delete(self, element_ids: list[str]) -> None:
        """Delete every element of `element_ids` as one undo step."""
        w = self.window
        w.undo_stack.beginMacro(f"Delete {len(element_ids)} elements")
        for element_id in element_ids:
            if w._element_or_none(element_id) is not None:      # a wall took its openings with it
                w.undo_stack.push(DeleteElementCommand(w.project, element_id, w.refresh))
        w.undo_stack.endMacro()

    # -- what the window shows -------------------------------------------------------------
    def update_findings(self) -> None:
        """Run the model checks on the building as it is now (after the user's edits) and mark what
        they flag in the tree and the plan. The checks look at one storey at a time, at geometry and
        at which elements are rejected only, so only the storeys where one of those changed are
        checked again (an edit re-checks its storey; an accept re-checks nothing)."""
        building = self.window.project.building
        contents = _checked_content(building)
        if contents != {sid: key for sid, (key, _) in self._checked.items()}:
            self._checked = {sid: self._checked[sid] if self._checked.get(sid, (None,))[0] == key
                             else (key, check_model(building, [sid])) for sid, key in contents.items()}
            reports = [report for _, report in self._checked.values()]
            self.report = CheckReport([f for r in reports for f in r.findings],
                                      walls_checked=sum(r.walls_checked for r in reports)) \
                if building is not None else None
            self.findings = {}
            for finding in (self.report.findings if self.report is not None else []):
                for element_id in finding.element_ids:
                    self.findings.setdefault(element_id, []).append(finding.message)
        self.window.tree.findings = self.findings
        self.window.plan_view.to_check = set(self.findings)

    def log_findings(self) -> None:
        """The model checks' findings in the Log (after a run)."""
        self.update_findings()
        report = self.report
        if report is None:
            return
        log = self.window.log_panel.log
        if not report.findings:
            log(f"model checks: nothing to check ({report.walls_checked} walls checked)", "ok")
            return
        counts = ", ".join(f"{n} {name.replace('_', ' ')}" for name, n in report.counts.items() if n)
        log(f"model checks: {len(report.findings)} to check ({counts}); tick 'Only to check' in the "
            "Building tree to list them", "warning")
        for finding in report.findings:
            log(finding.message, "warning")

    def update_counter(self) -> None:
        w = self.window
        building, storey = w.project.building, w.current_storey()
        if building is None:
            self.counter_label.setText("")
            return
        done, total = review_counts(building)
        text = f"{done} of {total} reviewed"
        if storey is not None:
            s_done, s_total = review_counts(building, storey.id)
            text += f" (this storey {s_done} of {s_total})"
        self.counter_label.setText(text)

    def _on_to_check(self, on: bool) -> None:
        self.window.tree.to_check_only = on
        self.window.refresh()


def _checked_content(building) -> dict[str, tuple]:
    """What the model checks depend on, per storey id: every element's geometry and whether it is
    rejected (an accept changes nothing they see)."""
    if building is None:
        return {}
    storey_of_wall = {w.id: w.storey_id for w in building.walls}
    keys: dict[str, list] = {s.id: [] for s in building.storeys}
    for attr in ("storeys", "walls", "openings", "slabs", "spaces"):
        for e in getattr(building, attr):
            storey_id = e.id if attr == "storeys" else storey_of_wall.get(e.wall_id, "") if attr == "openings" \
                else e.storey_id
            keys.setdefault(storey_id, []).append(
                (attr, e.id, e.status == "rejected",
                 repr({k: v for k, v in vars(e).items() if k not in ("status", "confidence", "point_support")})))
    return {storey_id: tuple(key) for storey_id, key in keys.items()}

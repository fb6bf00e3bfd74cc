"""The main window: menus, toolbar, docks (building tree, properties, parameters, log), the plan /
elevation / z-histogram views, the status bar with progress and cancel, review and editing.

The window owns a cloud2ifc.engine.project.Project. Engine work runs in gui.worker.PipelineWorker;
when a run ends the window adopts its state (re-applying the user's edits) and redraws. Every edit
goes through the QUndoStack (gui.commands).

Why this file is over 600 lines: it wires every menu action, dock and view to the project, and Qt
wants those slots on the window. The views, panels, workers and commands already live in their own
modules; the action table and the dialogs are the next to move out (gui/actions.py, gui/dialogs.py).
"""
from __future__ import annotations

import html
import os
import time
import traceback
import uuid
from pathlib import Path

from PySide6.QtCore import QSettings, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QFontMetrics, QKeySequence, QUndoStack
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDialog, QDialogButtonBox, QDockWidget, QFileDialog,
                               QFormLayout, QLabel, QLineEdit, QDoubleSpinBox, QMainWindow, QMenu, QMessageBox,
                               QProgressBar, QStyle, QToolButton, QVBoxLayout, QWidget)

from cloud2ifc.engine import __version__
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.model import Opening, Storey, Wall
from cloud2ifc.engine.params import ParamsError, describe, set_value
from cloud2ifc.gui.drafting import follow_t_junctions, joined_ends, t_junction_ends
from cloud2ifc.gui.commands import AddElementCommand, DeleteElementCommand, SetEachFieldsCommand, SetFieldsCommand
from cloud2ifc.gui.export_process import export_summary, shared_export_service
from cloud2ifc.gui.panels.building_tree import BuildingTree
from cloud2ifc.gui.panels.log import LogPanel
from cloud2ifc.gui.panels.parameters import ParametersPanel
from cloud2ifc.gui.panels.properties import PropertiesPanel
from cloud2ifc.gui.review import SELECT_PROMPT, Review
from cloud2ifc.gui.session import remember_view, restore_view
from cloud2ifc.engine.edits import element_kind, exportable_building
from cloud2ifc.engine.project import Project
from cloud2ifc.gui.views.elevation_view import ElevationView
from cloud2ifc.gui.views.histogram_view import ZHistogramView
from cloud2ifc.gui.views.plan_view import PlanView
from cloud2ifc.gui.worker import BackgroundTask, ExportWorker, PipelineWorker

SCAN_FILTER = "Point clouds (*.e57 *.las *.laz *.ply *.pcd *.xyz *.pts *.txt *.csv);;All files (*)"
PROJECT_FILTER = "cloud2ifc project (*.c2i)"
PROJECT_SUFFIX = ".c2i"
MAX_RECENT = 10
#: Version of the dock layout kept in the settings: a layout saved by another version is not restored.
LAYOUT_VERSION = 2


#: How long (ms) drawing storeys ahead waits when a step is not ready (an image made in a thread).
PREPARE_POLL_MS = 50


class MainWindow(QMainWindow):
    pipelineFinished = Signal(str)          # "finished", "error" or "cancelled"
    exportFinished = Signal(str)            # the same, for an IFC export
    exportWritten = Signal(str)             # the IFC's path, once it is in place (validation follows)

    def __init__(self, settings: QSettings | None = None) -> None:
        super().__init__()
        self.setObjectName("MainWindow")
        self.settings = settings or QSettings("cloud2ifc", "cloud2ifc")
        self.project = Project()
        self.undo_stack = QUndoStack(self)
        self.export_service = shared_export_service()
        self.worker: BackgroundTask | None = None
        self._export_context: tuple = ()
        self._outcome: tuple = ()
        self._storey_index = 0
        self.selected_id = ""
        self.selection: list[str] = []      # every selected element, the primary one (selected_id) first
        self.last_message: QMessageBox | None = None
        self.last_menu: QMenu | None = None
        self.last_export: dict | None = None
        self.timings: dict[str, float] = {}
        self._run_started = 0.0
        self._run_kind = ""
        # drawing the storeys not shown ahead, one short step per turn of the event loop
        self._prepare_steps: list = []
        self._prepare_timer = QTimer(self)
        self._prepare_timer.setInterval(0)
        self._prepare_timer.timeout.connect(self._prepare_next)
        self.setAcceptDrops(True)
        self.resize(1600, 1000)
        self._build_views()
        self._build_docks()
        self._build_actions()
        self._build_menus()
        self._build_toolbar()
        self._build_status_bar()
        self._connect()
        self.parameters.set_params(self.project.params)
        self._default_state = self.saveState(LAYOUT_VERSION)
        self._restore_settings()
        self._update_title()
        self._update_enabled()

    # ------------------------------------------------------------------------------------
    # construction
    # ------------------------------------------------------------------------------------
    def _build_views(self) -> None:
        self.plan_view = PlanView()
        self.elevation_view = ElevationView()
        self.histogram_view = ZHistogramView()
        # the plan gets the centre; the elevation (walls are long and low) a wide dock below it
        self.plan_view.setMinimumSize(320, 220)
        self.setCentralWidget(self.plan_view)

    def _dock(self, title: str, name: str, widget: QWidget, area) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(name)
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        return dock

    def _build_docks(self) -> None:
        self.tree = BuildingTree()
        self.low_confidence_box = QCheckBox("Only low confidence (< 0.5)")
        self.low_confidence_box.setToolTip("Show only elements whose confidence is below 0.5, to review them first")
        tree_box = QWidget()
        layout = QVBoxLayout(tree_box)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.low_confidence_box)
        self.to_check_slot = layout.count()            # the review tools' "Only to check" box goes here
        layout.addWidget(self.tree, 1)
        self.properties = PropertiesPanel()
        self.parameters = ParametersPanel()
        self.log_panel = LogPanel()
        # the side columns run to the bottom; the bottom area sits under the plan only
        self.setCorner(Qt.BottomLeftCorner, Qt.LeftDockWidgetArea)
        self.setCorner(Qt.BottomRightCorner, Qt.RightDockWidgetArea)
        self.setDockOptions(QMainWindow.AnimatedDocks | QMainWindow.AllowTabbedDocks | QMainWindow.AllowNestedDocks)
        self.tree_dock = self._dock("Building", "buildingDock", tree_box, Qt.LeftDockWidgetArea)
        self.properties_dock = self._dock("Properties", "propertiesDock", self.properties, Qt.LeftDockWidgetArea)
        self.histogram_dock = self._dock("Z Histogram", "histogramDock", self.histogram_view, Qt.RightDockWidgetArea)
        self.parameters_dock = self._dock("Parameters", "parametersDock", self.parameters, Qt.RightDockWidgetArea)
        self.tabifyDockWidget(self.histogram_dock, self.parameters_dock)
        self.elevation_dock = self._dock("Elevation", "elevationDock", self.elevation_view, Qt.BottomDockWidgetArea)
        self.log_dock = self._dock("Log", "logDock", self.log_panel, Qt.BottomDockWidgetArea)
        self.tabifyDockWidget(self.elevation_dock, self.log_dock)
        self.histogram_dock.raise_()
        self.elevation_dock.raise_()
        self.resizeDocks([self.tree_dock, self.histogram_dock], [340, 330], Qt.Horizontal)
        self.resizeDocks([self.tree_dock, self.properties_dock], [560, 300], Qt.Vertical)
        self.resizeDocks([self.elevation_dock], [320], Qt.Vertical)

    def _action(self, name: str, text: str, slot=None, shortcut=None, tip: str = "",
                checkable: bool = False) -> QAction:
        action = QAction(text, self)
        action.setObjectName(name)
        if shortcut is not None:
            if isinstance(shortcut, (list, tuple)):
                action.setShortcuts([QKeySequence(s) for s in shortcut])
            else:
                action.setShortcut(QKeySequence(shortcut))
        action.setToolTip(tip or text.replace("...", ""))
        action.setStatusTip(tip or text.replace("...", ""))
        action.setCheckable(checkable)
        if slot is not None:
            (action.toggled if checkable else action.triggered).connect(slot)
        self.addAction(action)            # shortcuts work even when the toolbar is hidden
        return action

    def _build_actions(self) -> None:
        a = self._action
        self.actionOpenScan = a("actionOpenScan", "&Open Scan...", self._open_scan_dialog, QKeySequence.Open,
                                "Open a point cloud (E57, LAS/LAZ, PLY, PCD, XYZ) and detect the building")
        self.actionOpenProject = a("actionOpenProject", "Open &Project...", self._open_project_dialog,
                                   tip="Open a cloud2ifc project (.c2i)")
        self.actionSaveProject = a("actionSaveProject", "&Save Project", self.save_project, QKeySequence.Save)
        self.actionSaveProjectAs = a("actionSaveProjectAs", "Save Project &As...", self._save_as_dialog,
                                     QKeySequence.SaveAs)
        self.actionExportIfc = a("actionExportIfc", "&Export IFC...", self._export_dialog, "Ctrl+E",
                                 "Write the accepted and proposed elements as IFC4")
        self.actionProjectProperties = a("actionProjectProperties", "Project P&roperties...",
                                         self.edit_project_properties)
        # explicit keys, not QKeySequence.Quit / .Redo: those are empty or Ctrl+Y on some platforms,
        # and [Redo, "Ctrl+Y"] gave Ctrl+Y twice ("Ambiguous shortcut overload") and no Ctrl+Shift+Z
        self.actionQuit = a("actionQuit", "&Quit", self.close, "Ctrl+Q")
        self.actionUndo = self.undo_stack.createUndoAction(self, "&Undo")
        self.actionUndo.setObjectName("actionUndo")
        self.actionUndo.setShortcut(QKeySequence("Ctrl+Z"))
        self.actionRedo = self.undo_stack.createRedoAction(self, "&Redo")
        self.actionRedo.setObjectName("actionRedo")
        self.actionRedo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        self.addAction(self.actionUndo)
        self.addAction(self.actionRedo)
        self.actionDelete = a("actionDelete", "&Delete Element", self.delete_selected, QKeySequence.Delete)
        self.actionAccept = a("actionAccept", "&Accept", lambda: self.set_selected_status("accepted"), "A",
                              "Accept the selected element (A)")
        self.actionReject = a("actionReject", "&Reject", lambda: self.set_selected_status("rejected"), "R",
                              "Reject the selected element: it is not exported (R)")
        self.actionToggleKind = a("actionToggleKind", "Door \u2194 &Window", self.toggle_opening_kind, "K",
                                  "Change the selected opening from door to window or back (K)")
        self.actionAddWall = a("actionAddWall", "Add &Wall", self._on_add_wall_tool, "W",
                               "Add a wall: click its two end points in the plan (W)", checkable=True)
        self.actionMoveWall = a("actionMoveWall", "&Move Wall or End", self._on_move_tool, "G",
                                "Move the selected wall or one of its ends: click a base point, then where it "
                                "goes, or type a distance<angle such as 1,2<0 (G)", checkable=True)
        self.actionRunAll = a("actionRunAll", "&Run All", self.run_all, "F5", "Run every stage on the scan (F5)")
        self.actionCancel = a("actionCancel", "&Cancel", self.cancel_run, tip="Cancel the running stage (Esc)")
        # Esc ends whatever is going on: a drawing tool first, else a running task (one action: two
        # actions on one key would be ambiguous)
        self.actionEscape = a("actionEscape", "End Tool or Cancel", self.escape, "Esc",
                              "End the drawing tool, or cancel the running task (Esc)")
        self.actionNextStorey = a("actionNextStorey", "Storey Up", self.next_storey, "PgUp",
                                  "Next storey up (Page Up)")
        self.actionPreviousStorey = a("actionPreviousStorey", "Storey Down", self.previous_storey, "PgDown",
                                      "Previous storey down (Page Down)")
        self.actionZoomExtent = a("actionZoomExtent", "Zoom to &Extent", self.plan_view.zoom_to_extent, "Home")
        self.actionZoomSelected = a("actionZoomSelected", "&Zoom to Element", self.zoom_to_selected, "Z",
                                    "Zoom the plan to the selected element (Z)")
        self.actionShortcuts = a("actionShortcuts", "&Keyboard Shortcuts", self.show_shortcuts, "F1",
                                 "List the keyboard shortcuts (F1)")
        self.actionShowMask = a("actionShowMask", "Show &Mask",
                                lambda on: (self.plan_view.set_show_mask(on), self.prepare_storeys()), "M",
                                "Show the binary wall mask instead of the density image (M)", checkable=True)
        self.actionColourConfidence = a("actionColourConfidence", "Colour by &Confidence",
                                        lambda on: (self.plan_view.set_colour_mode("confidence" if on else "kind"),
                                                   self.prepare_storeys()),
                                        "C", "Colour elements by confidence (red low, green high) instead of kind",
                                        checkable=True)
        self.actionResetLayout = a("actionResetLayout", "&Reset Layout", self.reset_layout)
        self.actionAbout = a("actionAbout", "&About cloud2ifc", self.about)
        self.review = Review(self)
        self.tree_dock.widget().layout().insertWidget(self.to_check_slot, self.review.to_check_box)

    def _build_menus(self) -> None:
        bar = self.menuBar()
        file_menu = bar.addMenu("&File")
        for action in (self.actionOpenScan, self.actionOpenProject):
            file_menu.addAction(action)
        self.recent_menu = file_menu.addMenu("Recent")
        file_menu.addSeparator()
        for action in (self.actionSaveProject, self.actionSaveProjectAs, self.actionProjectProperties):
            file_menu.addAction(action)
        file_menu.addSeparator()
        file_menu.addAction(self.actionExportIfc)
        file_menu.addSeparator()
        file_menu.addAction(self.actionQuit)
        edit = bar.addMenu("&Edit")
        for action in (self.actionUndo, self.actionRedo, None, self.actionAccept, self.actionReject,
                       self.review.actionAcceptRest, self.review.actionSelectStorey, None,
                       self.actionDelete, self.actionToggleKind, self.actionAddWall, self.actionMoveWall):
            edit.addSeparator() if action is None else edit.addAction(action)
        view = bar.addMenu("&View")
        for dock in self.docks():
            view.addAction(dock.toggleViewAction())
        view.addSeparator()
        for action in (self.actionShowMask, self.actionColourConfidence, self.review.actionLegend, self.actionZoomExtent,
                       self.actionZoomSelected, self.actionNextStorey, self.actionPreviousStorey, None,
                       self.actionResetLayout):
            view.addSeparator() if action is None else view.addAction(action)
        process = bar.addMenu("&Process")
        process.addAction(self.actionRunAll)
        process.addAction(self.actionCancel)
        help_menu = bar.addMenu("&Help")
        help_menu.addAction(self.actionShortcuts)
        help_menu.addAction(self.actionAbout)
        for action in self.element_actions():
            self.tree.addAction(action)

    def _build_toolbar(self) -> None:
        bar = self.addToolBar("Main")
        bar.setObjectName("mainToolBar")
        # icons where the style has a fitting one, short words elsewhere (an action without an icon
        # shows its icon text): the whole bar fits a 1366-pixel screen; the tooltips say the rest
        bar.setToolButtonStyle(Qt.ToolButtonIconOnly)
        standard = {self.actionOpenScan: QStyle.SP_DialogOpenButton, self.actionSaveProject: QStyle.SP_DialogSaveButton,
                    self.actionRunAll: QStyle.SP_MediaPlay, self.actionCancel: QStyle.SP_MediaStop,
                    self.actionPreviousStorey: QStyle.SP_ArrowDown, self.actionNextStorey: QStyle.SP_ArrowUp,
                    self.actionAccept: QStyle.SP_DialogApplyButton, self.actionReject: QStyle.SP_DialogCancelButton,
                    self.actionUndo: QStyle.SP_ArrowBack, self.actionRedo: QStyle.SP_ArrowForward}
        for action, pixmap in standard.items():
            action.setIcon(self.style().standardIcon(pixmap))
        for action, words in ((self.actionExportIfc, "Export IFC"), (self.actionToggleKind, "Door\u2194Window"),
                              (self.actionAddWall, "+ Wall"), (self.actionMoveWall, "Move"), (self.actionShowMask, "Mask"),
                              (self.actionColourConfidence, "Confidence"), (self.actionZoomExtent, "Extent"),
                              (self.actionZoomSelected, "Zoom to"), (self.actionShortcuts, "?")):
            action.setIconText(words)
        for action in (self.actionOpenScan, self.actionSaveProject, self.actionExportIfc, None,
                       self.actionRunAll, self.actionCancel, None, self.actionPreviousStorey):
            bar.addSeparator() if action is None else bar.addAction(action)
        self.storey_combo = QComboBox()
        self.storey_combo.setObjectName("storeyCombo")
        self.storey_combo.setMinimumWidth(160)
        self.storey_combo.setToolTip("Current storey")
        bar.addWidget(self.storey_combo)
        bar.addAction(self.actionNextStorey)
        self.storey_label = QLabel("No storey")
        self.storey_label.setObjectName("storeyLabel")
        self.storey_label.setStyleSheet("QLabel { font-weight: bold; padding: 0 10px; }")
        bold = self.storey_label.font()
        bold.setBold(True)
        # never clipped by the toolbar: wide enough for "Storey 12 of 12, +1234.56 m"
        self.storey_label.setMinimumWidth(QFontMetrics(bold).horizontalAdvance("Storey 12 of 12, +1234.56 m") + 24)
        bar.addWidget(self.storey_label)
        bar.addSeparator()
        for action in (self.actionAccept, self.actionReject, self.actionToggleKind, self.actionAddWall,
                       self.actionMoveWall, None,
                       self.actionShowMask, self.actionColourConfidence, self.actionZoomExtent, self.actionZoomSelected,
                       None, self.actionUndo, self.actionRedo, self.actionShortcuts):
            bar.addSeparator() if action is None else bar.addAction(action)

    def _build_status_bar(self) -> None:
        status = self.statusBar()
        self.stage_label = QLabel(SELECT_PROMPT)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setMaximumWidth(240)
        self.progress.setTextVisible(True)
        self.progress.setVisible(False)
        self.cancel_button = QToolButton()
        self.cancel_button.setDefaultAction(self.actionCancel)
        self.cancel_button.setVisible(False)
        self.coords_label = QLabel("x -, y - m")
        self.coords_label.setMinimumWidth(200)
        status.addWidget(self.stage_label, 1)
        status.addPermanentWidget(self.review.counter_label)
        status.addPermanentWidget(self.progress)
        status.addPermanentWidget(self.cancel_button)
        status.addPermanentWidget(self.coords_label)

    def _connect(self) -> None:
        self.tree.elementSelected.connect(self.select_element)
        self.tree.visibilityChanged.connect(self._on_visibility)
        self.low_confidence_box.toggled.connect(self._on_low_confidence)
        self.plan_view.elementClicked.connect(self.select_element)
        self.plan_view.cursorMoved.connect(
            lambda x, y: self.coords_label.setText(f"x {x:.3f} m, y {y:.3f} m"))
        self.plan_view.wallEndMoved.connect(self._on_wall_end_moved)
        self.plan_view.wallDrawn.connect(self._on_wall_drawn)
        self.plan_view.wallMoved.connect(self._on_wall_moved)
        self.plan_view.elementMenuRequested.connect(self.show_element_menu)
        self.plan_view.promptChanged.connect(self.stage_label.setText)
        self.properties.editRequested.connect(self._on_property_edit)
        self.properties.editRefused.connect(lambda text: self.log_panel.log(text, "warning"))
        self.parameters.rerunRequested.connect(self.rerun_from_group)
        self.parameters.message.connect(lambda text: self.log_panel.log(text, "warning"))
        self.parameters.loadFailed.connect(lambda text: self.show_error("Cannot load parameters", text, ""))
        self.storey_combo.currentIndexChanged.connect(self._on_storey_combo)
        self.undo_stack.cleanChanged.connect(self._update_title)
        self.undo_stack.indexChanged.connect(self._update_title)

    # ------------------------------------------------------------------------------------
    # settings, title
    # ------------------------------------------------------------------------------------
    def _restore_settings(self) -> None:
        geometry = self.settings.value("window/geometry")
        state = self.settings.value("window/state")
        if geometry is not None:
            self.restoreGeometry(geometry)
        if state is not None:
            self.restoreState(state, LAYOUT_VERSION)
        self._fill_recent_menu()

    def _save_settings(self) -> None:
        self.settings.setValue("window/geometry", self.saveGeometry())
        self.settings.setValue("window/state", self.saveState(LAYOUT_VERSION))
        self.settings.sync()

    def docks(self) -> list[QDockWidget]:
        return [self.tree_dock, self.properties_dock, self.histogram_dock, self.parameters_dock,
                self.elevation_dock, self.log_dock]

    def reset_layout(self) -> None:
        for dock in self.docks():
            dock.setVisible(True)
        self.restoreState(self._default_state, LAYOUT_VERSION)

    def recent_files(self) -> list[str]:
        value = self.settings.value("recent", [])
        if isinstance(value, str):
            value = [value]
        return [str(v) for v in (value or [])]

    def _remember(self, path: str) -> None:
        path = os.path.abspath(path)
        recent = [path] + [p for p in self.recent_files() if p != path]
        self.settings.setValue("recent", recent[:MAX_RECENT])
        self.settings.setValue("lastFolder", os.path.dirname(path))
        self._fill_recent_menu()

    def _fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        for path in self.recent_files():
            action = self.recent_menu.addAction(path)
            action.triggered.connect(lambda _=False, p=path: self.open_path(p))
        self.recent_menu.setEnabled(bool(self.recent_files()))

    def _last_folder(self) -> str:
        return str(self.settings.value("lastFolder", str(Path.home())))

    def is_modified(self) -> bool:
        return self.project.dirty

    def _update_title(self, *_) -> None:
        name = os.path.basename(self.project.path) if self.project.path else (
            os.path.basename(self.project.sources[0]) if self.project.sources else "untitled")
        self.setWindowTitle(f"{name}{' *' if self.is_modified() else ''} - cloud2ifc {__version__}")

    def _update_enabled(self) -> None:
        running = self.worker is not None
        has_result = self.project.building is not None
        self.actionCancel.setEnabled(running)
        self.actionRunAll.setEnabled(not running and bool(self.project.sources))
        self.actionExportIfc.setEnabled(not running and has_result)
        self.actionSaveProject.setEnabled(has_result)
        self.actionSaveProjectAs.setEnabled(has_result)
        for action in (self.actionOpenScan, self.actionOpenProject):
            action.setEnabled(not running)
        self.parameters.setEnabled(not running)
        n = len(self.project.building.storeys) if has_result else 0
        self.actionNextStorey.setEnabled(self._storey_index < n - 1)
        self.actionPreviousStorey.setEnabled(self._storey_index > 0)

    # ------------------------------------------------------------------------------------
    # opening, running
    # ------------------------------------------------------------------------------------
    def _open_scan_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open scan", self._last_folder(), SCAN_FILTER)
        if path:
            self.open_path(path)

    def _open_project_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", self._last_folder(), PROJECT_FILTER)
        if path:
            self.open_path(path)

    def open_path(self, path) -> bool:
        """Open a scan (starts loading and processing in the background) or a .c2i project.
        Returns False when nothing was started (a run is going, or the user kept unsaved edits)."""
        path = os.fspath(path)
        if self.worker is not None:
            self.log_panel.log("a run is in progress: cancel it first (Esc)", "warning")
            return False
        if not self._confirm_discard():
            return False
        remember_view(self)
        if path.lower().endswith(PROJECT_SUFFIX):
            return self.open_project(path)
        self._remember(path)
        self.project = Project()
        self.project.params = self.parameters.params
        # a new project gets its own identifier: its IFC GlobalIds then survive renames and re-runs
        self.project.params.project.project_uid = str(uuid.uuid4())
        self.parameters.set_params(self.project.params)
        self.undo_stack.clear()
        self.selected_id = ""
        self._storey_index = 0
        self.show_state(None)
        self.log_panel.log(f"opening {path}")
        self._start(PipelineWorker(self.project.params, source=path), "open")
        return True

    def open_project(self, path: str) -> bool:
        try:
            project = Project.load(path)
        except (InputError, ParamsError, OSError, ValueError, KeyError, TypeError) as exc:
            self.show_error("Cannot open project", str(exc), "")
            return False
        remember_view(self)
        previous = self.project, self.selected_id, self._storey_index
        self.project = project
        self.selected_id = ""
        self._storey_index = 0
        try:
            self.parameters.set_params(project.params)
            self.show_state(project.state, zoom=True)
        except Exception as exc:  # a project the views cannot show: the open project stays as it was
            self.project, self.selected_id, self._storey_index = previous
            self.parameters.set_params(self.project.params)
            self.show_state(self.project.state, zoom=True)
            self.show_error("Cannot open project", f"{path}: cannot be shown ({type(exc).__name__}: {exc})",
                            traceback.format_exc())
            return False
        self._remember(path)
        self.undo_stack.clear()
        restore_view(self)
        self.export_service.start()
        self.log_panel.log(f"project {path} opened ({self._counts_text()}); the scan is read again only "
                           "when a re-run needs it", "ok")
        self._update_title()
        self.pipelineFinished.emit("finished")
        return True

    def run_all(self) -> None:
        if not self.project.sources:
            self.log_panel.log("open a scan first", "warning")
            return
        self._start(PipelineWorker(self.project.params, source=self.project.sources), "run all")

    def rerun_from_group(self, group: str) -> None:
        """Re-run the stage of params `group` and the stages after it from the cached results (from an
        earlier stage when that one reads a parameter changed since the last run)."""
        state = self.project.state
        if state is None:
            self.log_panel.log("nothing to re-run: open a scan first", "warning")
            return
        stage = self.project.restart_stage(group)
        if stage == "read" or not state.completed:
            self.run_all()
            return
        if self.project.needs_points():
            self.log_panel.log("this project holds no points: reading the scan again first")
        self._start(PipelineWorker(self.project.params, state=state, start_stage=stage), f"re-run from {stage}")

    def _start(self, worker: BackgroundTask, kind: str) -> bool:
        """Start a background task (pipeline run or export); progress and Cancel in the status bar."""
        if self.worker is not None:
            self.log_panel.log("a task is already running: wait for it or cancel it (Esc)", "warning")
            return False
        self.worker = worker
        self._outcome = ()
        self._run_kind = kind
        self._run_started = time.perf_counter()
        worker.progressChanged.connect(self._on_progress)
        worker.succeeded.connect(lambda result: setattr(self, "_outcome", ("finished", result)))
        worker.failed.connect(lambda message, details: setattr(self, "_outcome", ("error", message, details)))
        worker.cancelled.connect(lambda message: setattr(self, "_outcome", ("cancelled", message)))
        worker.finished.connect(self._on_worker_finished)
        self.progress.setValue(0)
        self.progress.setVisible(True)
        self.cancel_button.setVisible(True)
        self.stage_label.setText(f"{kind}: starting")
        self._update_enabled()
        worker.start()
        return True

    def cancel_run(self) -> None:
        if self.worker is not None:
            self.worker.cancel()
            self.stage_label.setText("cancelling...")
            self.log_panel.log(f"cancel of {self._run_kind} requested")

    def _on_progress(self, fraction: float, stage: str) -> None:
        self.progress.setValue(int(fraction * 1000))
        self.progress.setFormat(f"{stage} %p%")
        self.stage_label.setText(f"{self._run_kind}: {stage}")

    def _on_worker_finished(self) -> None:
        """The worker thread has ended: adopt or show its result, report, and tell listeners."""
        worker, self.worker = self.worker, None
        outcome = self._outcome or ("error", "the task ended without a result", "")
        self.progress.setVisible(False)
        self.cancel_button.setVisible(False)
        try:
            if worker is not None and worker.kind == "export":
                self._export_finished(worker, outcome)
            else:
                self._pipeline_finished(outcome)
        except Exception as exc:  # a bug in showing the result must not leave the window half-updated
            import traceback
            self.show_error("Cannot show the result", f"{type(exc).__name__}: {exc}", traceback.format_exc())
            outcome = ("error",)
        self._update_enabled()
        self._update_title()
        if worker is not None:
            worker.deleteLater()
        if worker is not None and worker.kind == "export":
            self.exportFinished.emit(outcome[0])
        else:
            self.pipelineFinished.emit(outcome[0])

    def _pipeline_finished(self, outcome: tuple) -> None:
        status = outcome[0]
        seconds = time.perf_counter() - self._run_started
        if status == "finished":
            state = outcome[1]
            report = self.project.adopt_state(state)
            for line in report:
                self.log_panel.log(line, "warning")
            self.show_state(state, zoom=self._run_kind in ("open", "run all"))
            if self._run_kind == "open":
                restore_view(self)
            self.export_service.start()        # ready before the user asks for an export
            seconds = time.perf_counter() - self._run_started
            self.timings[self._run_kind] = seconds
            stage_times = ", ".join(f"{k} {v:.2f}s" for k, v in state.timings.items())
            self.log_panel.log(f"{self._run_kind} done in {seconds:.2f} s ({self._counts_text()}); {stage_times}",
                               "ok")
            for warning in state.building.warnings:
                self.log_panel.log(warning, "warning")
            self.review.log_findings()
            self.stage_label.setText(f"{self._run_kind} done in {seconds:.2f} s")
        elif status == "cancelled":
            self.log_panel.log(f"{self._run_kind} cancelled after {seconds:.1f} s; the previous result is kept",
                               "warning")
            self.stage_label.setText("Cancelled")
        else:
            self.show_error(f"{self._run_kind.capitalize()} failed", outcome[1], outcome[2])
            self.stage_label.setText("Failed: " + outcome[1])

    def show_error(self, title: str, message: str, details: str) -> None:
        """Log the error and show it in a non-modal message box (the window stays usable)."""
        self.log_panel.log(f"{title}: {message}", "error")
        box = QMessageBox(QMessageBox.Warning, title, message, QMessageBox.Ok, self)
        if details:
            box.setDetailedText(details)
        box.setWindowModality(Qt.NonModal)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.show()
        self.last_message = box

    def _info(self, title: str, message: str) -> None:
        box = QMessageBox(QMessageBox.Information, title, message, QMessageBox.Ok, self)
        box.setWindowModality(Qt.NonModal)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.show()
        self.last_message = box

    # ------------------------------------------------------------------------------------
    # showing results
    # ------------------------------------------------------------------------------------
    def show_state(self, state, zoom: bool = True) -> None:
        """Show a PipelineState (or None to clear). Also usable directly with a state made elsewhere."""
        if state is not None and state is not self.project.state:
            for line in self.project.adopt_state(state):
                self.log_panel.log(line, "warning")
        building = self.project.building
        n = len(building.storeys) if building is not None else 0
        self._storey_index = min(self._storey_index, max(n - 1, 0))
        self.storey_combo.blockSignals(True)
        self.storey_combo.clear()
        if building is not None:
            for storey in building.storeys:
                left_out = f"  (left out: {storey.left_out})" if storey.left_out else ""
                self.storey_combo.addItem(f"{storey.name or storey.id}  {storey.elevation:+.2f} m{left_out}", storey.id)
        self.storey_combo.setCurrentIndex(self._storey_index if n else -1)
        self.storey_combo.blockSignals(False)
        if building is not None:
            self.selection = [i for i in self.selection if self._exists(i)]
        if self.selected_id and building is not None and not self._exists(self.selected_id):
            self.selected_id = ""
        if self.selected_id not in self.selection:
            self.selection = [self.selected_id] if self.selected_id else []
        self.refresh(zoom=zoom)
        if building is not None:
            self.log_panel.log(f"showing {self._counts_text()}")
        self.prepare_storeys()

    def prepare_storeys(self) -> None:
        """Draw every storey not shown ahead, hidden, in idle time (its plan image, then each of its
        layers, one per turn of the event loop, so the window never stalls for long): the first step
        to a storey then only shows what is ready. Restarted by each new result."""
        building, shown = self.project.building, self.current_storey()
        plans = self.project.products.get("plan_rasters") or {}
        others = [] if building is None else [storey for storey in building.storeys if storey is not shown]
        images = [self.plan_view.start_display_image(plans.get(storey.id)) for storey in others]
        self._prepare_steps = [step for storey in others for step in self.plan_view.storey_steps(storey)]
        self._prepare_steps += [step for step in images if step is not None]
        if self._prepare_steps:
            self._prepare_timer.start()
        else:
            self._prepare_timer.stop()

    def _prepare_next(self) -> None:
        """One step of `prepare_storeys`; a step not done yet (an image still made in its thread)
        goes to the back of the queue and the next step waits PREPARE_POLL_MS."""
        done = True
        if self._prepare_steps:
            step = self._prepare_steps.pop(0)
            done = step() is not False
            if not done:
                self._prepare_steps.append(step)
        self._prepare_timer.setInterval(0 if done else PREPARE_POLL_MS)
        if not self._prepare_steps:
            self._prepare_timer.stop()

    def _exists(self, element_id: str) -> bool:
        try:
            self.project.building.element(element_id)
            return True
        except KeyError:
            return False

    def current_storey_index(self) -> int:
        return self._storey_index

    def current_storey(self):
        building = self.project.building
        if building is None or not building.storeys:
            return None
        return building.storeys[self._storey_index]

    def set_current_storey(self, index: int) -> None:
        building = self.project.building
        if building is None or not building.storeys:
            return
        index = max(0, min(index, len(building.storeys) - 1))
        if index == self._storey_index and self.storey_combo.currentIndex() == index:
            return
        started = time.perf_counter()
        self._storey_index = index
        self.storey_combo.blockSignals(True)
        self.storey_combo.setCurrentIndex(index)
        self.storey_combo.blockSignals(False)
        selected = self._element_or_none(self.selected_id)
        if selected is not None and self._storey_of(selected) not in ("", self.current_storey().id):
            self.selected_id = ""
        self.refresh(zoom=False, tree=False)
        self.timings["storey step"] = time.perf_counter() - started

    def next_storey(self) -> None:
        self.set_current_storey(self._storey_index + 1)

    def previous_storey(self) -> None:
        self.set_current_storey(self._storey_index - 1)

    def _on_storey_combo(self, index: int) -> None:
        if index >= 0:
            self.set_current_storey(index)

    def _storey_text(self) -> str:
        storey = self.current_storey()
        if storey is None:
            return "No storey"
        n = len(self.project.building.storeys)
        # the engine's names count from 0 ("Level 0"): the position is what a user steps through
        return f"Storey {self._storey_index + 1} of {n}, {storey.elevation:+.2f} m"

    def _counts_text(self) -> str:
        b = self.project.building
        if b is None:
            return "no result"
        doors = sum(o.kind == "door" for o in b.openings)
        return (f"{len(b.storeys)} storeys, {len(b.slabs)} slabs, {len(b.walls)} walls, {doors} doors, "
                f"{len(b.openings) - doors} windows, {len(b.spaces)} spaces")

    def refresh(self, zoom: bool = False, tree: bool = True) -> None:
        """Redraw the views and panels from the project (after a run, an edit or a storey step);
        tree=False keeps the Building tree as it is (a storey step changes only the selection)."""
        building = self.project.building
        storey = self.current_storey()
        diagnostics = self.project.diagnostics
        hidden = self.tree.hidden_ids()
        self.selection = [i for i in self.selection if self._element_or_none(i) is not None]
        if self.selected_id not in self.selection:
            self.selection = [self.selected_id] if self.selected_id else []
        if tree:
            self.review.update_findings()
            self.tree.set_building(building, hidden, self.selected_id)
        self.tree.select_ids(self.selection)
        plans = self.project.products.get("plan_rasters") or {}
        raster = plans.get(storey.id) if storey is not None else None
        self.plan_view.selected_id = self.selected_id
        self.plan_view.selected_ids = set(self.selection)
        self.plan_view.set_content(building, storey, raster, hidden, zoom=zoom)
        self.histogram_view.set_content(building, diagnostics.get("slabs"), storey.id if storey else "")
        self.storey_label.setText(self._storey_text())
        self.review.update_counter()
        self._show_selection_details()
        self._update_enabled()
        self._update_title()

    def _show_selection_details(self) -> None:
        building = self.project.building
        element = self._element_or_none(self.selected_id)
        self.properties.show_element(building, element, self.project.params, self._scanned_area(element))
        wall = None
        if isinstance(element, Wall):
            wall = element
        elif isinstance(element, Opening):
            wall = self._element_or_none(element.wall_id)
        elevations = self.project.products.get("elevation_rasters") or {}
        openings = self.project.diagnostics.get("openings") or {}
        raster = elevations.get(wall.id) if wall is not None else None
        diag = openings.get(wall.id) if wall is not None else None
        if wall is not None and wall is not self.elevation_view.wall and self.elevation_dock.isVisible():
            self.elevation_dock.raise_()            # the elevation tab, in front of the Log, shows the wall
        self.elevation_view.set_wall(building, wall, raster, diag, self.selected_id)

    def _scanned_area(self, element):
        """(x0, y0, x1, y1) of the plan raster of `element`'s storey: where its points were, so where
        a wall end may be typed; None when there is no raster."""
        plans = self.project.products.get("plan_rasters") or {}
        raster = plans.get(self._storey_of(element)) if element is not None else None
        grid = getattr(raster, "grid", None)
        return tuple(grid.extent) if grid is not None else None

    def _element_or_none(self, element_id: str):
        if not element_id or self.project.building is None:
            return None
        try:
            return self.project.building.element(element_id)
        except KeyError:
            return None

    def _storey_of(self, element) -> str:
        if isinstance(element, Opening):
            wall = self._element_or_none(element.wall_id)
            return wall.storey_id if wall is not None else ""
        return getattr(element, "storey_id", "") or ""

    def select_element(self, element_id: str) -> None:
        """Select an element everywhere (tree, plan, properties, elevation); switches storey if needed."""
        element = self._element_or_none(element_id)
        self.selected_id = element.id if element is not None else ""
        self.selection = [self.selected_id] if self.selected_id else []
        storey_id = element.id if isinstance(element, Storey) else self._storey_of(element) if element else ""
        building = self.project.building
        if storey_id and building is not None:
            index = next((i for i, s in enumerate(building.storeys) if s.id == storey_id), self._storey_index)
            if index != self._storey_index:
                self.set_current_storey(index)
        self.tree.select_id(self.selected_id)
        self.plan_view.set_selected(self.selected_id)
        self._show_selection_details()

    def _on_visibility(self) -> None:
        self.plan_view.hidden = self.tree.hidden_ids()
        self.plan_view.redraw_overlay()

    def _on_low_confidence(self, on: bool) -> None:
        self.tree.low_confidence_only = on
        self.refresh()

    # ------------------------------------------------------------------------------------
    # editing (always through the undo stack)
    # ------------------------------------------------------------------------------------
    def _edit(self, element_id: str, values: dict, text: str) -> None:
        self.undo_stack.push(SetFieldsCommand(self.project, element_id, values, text, self.refresh))

    def set_selected_status(self, status: str) -> None:
        if len(self.selection) > 1:
            self.review.set_status(self.selection, status)
            return
        element = self._element_or_none(self.selected_id)
        if element is None:
            self.log_panel.log("select an element first", "warning")
            return
        if element.status != status:
            self._edit(element.id, {"status": status}, f"{status.capitalize()} {element.id}")

    def element_actions(self) -> list[QAction]:
        """What can be done to the selected element (the tree's and the plan's context menu)."""
        return [self.actionAccept, self.actionReject, self.actionDelete, self.actionToggleKind,
                self.actionZoomSelected]

    def show_element_menu(self, element_id: str, screen_pos) -> None:
        """Select `element_id` and pop up its menu at `screen_pos` (global pixels)."""
        self.select_element(element_id)
        element = self._element_or_none(element_id)
        if element is None:
            return
        menu = QMenu(self)
        menu.setObjectName("elementMenu")
        menu.setAttribute(Qt.WA_DeleteOnClose)
        title = menu.addAction(f"{element_kind(element).capitalize()} {element.id}")
        title.setEnabled(False)
        menu.addSeparator()
        for action in self.element_actions():
            if action is not self.actionToggleKind or isinstance(element, Opening):
                menu.addAction(action)
        self.last_menu = menu
        menu.popup(screen_pos)

    def zoom_to_selected(self) -> None:
        if not self.plan_view.zoom_to_element(self.selected_id):
            self.log_panel.log("select a wall or an opening to zoom to", "warning")

    def escape(self) -> None:
        """Esc: end the drawing tool if one is active, else cancel the running task."""
        if self.actionAddWall.isChecked() or self.actionMoveWall.isChecked():
            self.actionAddWall.setChecked(False)
            self.actionMoveWall.setChecked(False)
        elif self.worker is not None:
            self.cancel_run()

    def _on_add_wall_tool(self, on: bool) -> None:
        if on:
            self.actionMoveWall.setChecked(False)
        self.plan_view.set_add_wall_mode(on)        # the plan gives the tool's prompts
        if not on:
            self.stage_label.setText(SELECT_PROMPT)

    def _on_move_tool(self, on: bool) -> None:
        wall = self._element_or_none(self.selected_id)
        if on and not isinstance(wall, Wall):
            self.actionMoveWall.setChecked(False)
            self.stage_label.setText("Move: select a wall first, then press G")
            return
        if on:
            self.actionAddWall.setChecked(False)
        self.plan_view.set_move_wall(wall.id if on else "")
        if not on:
            self.stage_label.setText(SELECT_PROMPT)

    def shortcut_list(self) -> list[tuple[str, str]]:
        """(keys, what they do) of every action with a shortcut, in the order they were made."""
        rows = []
        for action in self.findChildren(QAction):
            keys = ", ".join(k.toString(QKeySequence.NativeText) for k in action.shortcuts())
            if keys:
                rows.append((keys, (action.toolTip() or action.text()).split(" (")[0].replace("&", "")))
        return rows

    def show_shortcuts(self) -> None:
        rows = "".join(f"<tr><td><b>{html.escape(keys)}</b></td><td>&nbsp;&nbsp;{html.escape(what)}</td></tr>"
                       for keys, what in self.shortcut_list())
        box = QMessageBox(QMessageBox.NoIcon, "Keyboard shortcuts", "", QMessageBox.Ok, self)
        box.setTextFormat(Qt.RichText)
        box.setText("<table>" + rows + "</table><p>In the plan: click to select, drag a selected wall's end "
                    "points, right-click an element for its menu, wheel to zoom, drag to pan.</p>")
        box.setWindowModality(Qt.NonModal)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.show()
        self.last_message = box

    def delete_selected(self) -> None:
        if len(self.selection) > 1:
            ids, self.selection, self.selected_id = self.selection, [], ""
            self.review.delete(ids)
            return
        element = self._element_or_none(self.selected_id)
        if element is None:
            return
        self.selected_id = ""
        self.selection = []
        self.undo_stack.push(DeleteElementCommand(self.project, element.id, self.refresh))

    def toggle_opening_kind(self) -> None:
        element = self._element_or_none(self.selected_id)
        if not isinstance(element, Opening):
            self.log_panel.log("select a door or window first", "warning")
            return
        self._set_opening_kind(element, "window" if element.kind == "door" else "door")

    def _set_opening_kind(self, opening: Opening, kind: str) -> None:
        if kind == "window":
            self._edit(opening.id, {"kind": "window"}, f"{opening.id}: door to window")
        else:
            # a door stands on the floor: keep its top where the window's top was
            self._edit(opening.id, {"kind": "door", "sill_m": 0.0, "height_m": opening.height_m + opening.sill_m},
                       f"{opening.id}: window to door")

    def _on_property_edit(self, element_id: str, field: str, value) -> None:
        element = self._element_or_none(element_id)
        if field == "kind" and isinstance(element, Opening):
            self._set_opening_kind(element, value)
        else:
            self._edit(element_id, {field: value}, f"Edit {element_id}.{field}")

    def _on_wall_end_moved(self, wall_id: str, which: str, x: float, y: float) -> None:
        """A dragged wall end (snapped by the plan)."""
        self.move_wall(wall_id, {which: [x, y]})

    def _on_wall_moved(self, wall_id: str, which: str, dx: float, dy: float) -> None:
        """The Move tool: wall `wall_id` ("wall") or one of its ends ("start", "end") moved by (dx, dy) m."""
        self.actionMoveWall.setChecked(False)           # one move, as CAD's Move command
        wall = self._element_or_none(wall_id)
        if wall is not None:
            ends = ("start", "end") if which == "wall" else (which,)
            self.move_wall(wall_id, {end: [getattr(wall, end)[0] + dx, getattr(wall, end)[1] + dy] for end in ends})

    def move_wall(self, wall_id: str, moves: dict[str, list[float]]) -> None:
        """Move wall `wall_id`'s ends ({"start" | "end": [x, y]}) as one undo step, with what is joined
        to it: the other walls' ends at a moved end move with it (a corner stays closed), and the
        walls ending on its faces (T-junctions) slide along their own axes to stay on the face."""
        wall = self._element_or_none(wall_id)
        if not isinstance(wall, Wall):
            return
        walls = self.project.building.walls_of(wall.storey_id)
        joined = [(other, end, moves[which]) for which in moves for other, end in joined_ends(walls, wall_id, which)]
        new_start, new_end = moves.get("start", wall.start), moves.get("end", wall.end)
        tees = follow_t_junctions(walls, t_junction_ends(walls, wall_id), new_start, new_end)
        what = f"{wall_id} " + ("" if len(moves) == 2 else next(iter(moves)))
        followers = [i for i, _, _ in joined + tees]
        changes = [(element_id, {end: [float(v) for v in point]}) for element_id, end, point in
                   [(wall_id, which, point) for which, point in moves.items()] + joined + tees]
        self.undo_stack.push(SetEachFieldsCommand(
            self.project, changes, f"Move {what.strip()}" + (f" and {len(followers)} joined end(s)" if followers else ""),
            self.refresh))
        x, y = moves.get("end", moves.get("start"))
        self.stage_label.setText(f"moved {what.strip()}" + (f" and the joined {', '.join(dict.fromkeys(followers))}"
                                                             if followers else "") +
                                 (f" to ({x:.3f}, {y:.3f})" if len(moves) == 1 else ""))

    def _on_wall_drawn(self, x0: float, y0: float, x1: float, y1: float) -> None:
        storey = self.current_storey()
        if storey is None or (abs(x1 - x0) < 1e-3 and abs(y1 - y0) < 1e-3):
            return
        thickness = self.project.params.walls.default_interior_thickness_m
        wall = Wall(id=self.project.new_element_id("user-wall"), confidence=1.0, point_support=0,
                    status="accepted", assumed=["thickness", "height"], storey_id=storey.id,
                    start=[x0, y0], end=[x1, y1], thickness=thickness, base_z=storey.elevation,
                    height=storey.height, is_external=None)
        self.undo_stack.push(AddElementCommand(self.project, wall, self.refresh))
        self.actionAddWall.setChecked(False)
        self.select_element(wall.id)

    # ------------------------------------------------------------------------------------
    # files: project, IFC
    # ------------------------------------------------------------------------------------
    def save_project(self, path: str | None = None) -> bool:
        path = path or self.project.path
        if not path:
            return self._save_as_dialog()
        if not path.lower().endswith(PROJECT_SUFFIX):
            path += PROJECT_SUFFIX
        try:
            self.project.save(path)
        except OSError as exc:
            self.show_error("Cannot save project", f"{path}: {exc}", "")
            return False
        self.undo_stack.setClean()
        remember_view(self)
        self._remember(path)
        self.log_panel.log(f"project saved to {path}", "ok")
        self._update_title()
        return True

    def _save_as_dialog(self) -> bool:
        default = os.path.join(self._last_folder(), "project.c2i")
        path, _ = QFileDialog.getSaveFileName(self, "Save project", default, PROJECT_FILTER)
        return self.save_project(path) if path else False

    def _export_dialog(self) -> None:
        default = os.path.join(self._last_folder(), "model.ifc")
        path, _ = QFileDialog.getSaveFileName(self, "Export IFC", default, "IFC (*.ifc *.ifczip)")
        if path:
            self.export_ifc(path)

    def export_ifc(self, path) -> bool:
        """Start writing the reviewed building (rejected elements left out) as IFC4 to `path` and
        validating it, in the background (progress and Cancel in the status bar). When it ends,
        The summary, counted in the written file, is shown in a non-modal message and the Log as soon
        as the file is in place (`timings["export"]`), the validation's outcome added when it ends.
        Then `exportFinished` is emitted ("finished", "error" or "cancelled") and `last_export` holds
        {"path", "per_storey", "errors", "seconds", "validate_s", "left_out"} (None unless finished). Returns
        False when nothing was started."""
        path = os.path.abspath(os.fspath(path))
        if self.project.building is None:
            self.show_error("Nothing to export", "open a scan or a project first", "")
            return False
        self.last_export = None
        # a copy made here, in the GUI thread: edits made during the export do not race with the writer
        building = exportable_building(self.project.building)
        rejected = sum(e.status == "rejected" for g in (self.project.building.walls, self.project.building.openings,
                                                         self.project.building.slabs, self.project.building.spaces)
                       for e in g)
        worker = ExportWorker(building, path, self.project.params, self.export_service,
                              self.project.export_timestamp_s())
        worker.written.connect(self._export_written)
        self._export_context = (building, rejected)
        self.log_panel.log(f"exporting IFC to {path}")
        return self._start(worker, "export")

    def _export_written(self, info: dict) -> None:
        """The IFC is in place: show what it holds (counted in the file, what was left out named),
        with the validation still running; `_export_finished` adds its result."""
        building, rejected = self._export_context
        per_storey, left_out = export_summary(building, info["written"], info["notes"])
        lines = [f"{name}: {c['walls']} walls, {c['doors']} doors, {c['windows']} windows, {c['slabs']} slabs, "
                 f"{c['spaces']} spaces" for name, c in per_storey.items()]
        seconds = time.perf_counter() - self._run_started
        summary = (f"Wrote {info['path']}\n(in {seconds:.1f} s, {info['write_s']:.1f} s of it writing)\n\n"
                   + "\n".join(lines) + f"\n\n{rejected} rejected element(s) left out.")
        if left_out:
            summary += f"\n\nNot written ({len(left_out)}):\n" + "\n".join(left_out[:12]) + (
                f"\n... and {len(left_out) - 12} more, see the Log" if len(left_out) > 12 else "")
        self.log_panel.log(summary.split("\n\nNot written")[0].replace("\n\n", "\n"), "ok" if not left_out else "warning")
        for line in left_out:
            self.log_panel.log(line, "warning")
        self._info("IFC exported", summary + "\n\nValidation: running...")
        self._export_context = (building, rejected, summary, per_storey, left_out)
        self.timings["export"] = seconds
        self.stage_label.setText(f"wrote {os.path.basename(info['path'])}; validating it")
        self.exportWritten.emit(info["path"])

    def _export_finished(self, worker: "ExportWorker", outcome: tuple) -> None:
        status = outcome[0]
        if status == "cancelled":
            if worker.written_path:
                self.log_panel.log(f"IFC validation cancelled: {worker.written_path} was written but not "
                                   "validated", "warning")
                self._set_export_message("Validation: cancelled (the file is written, not validated)")
            else:
                self.log_panel.log(f"IFC export cancelled: {worker.path} was not written", "warning")
            self.stage_label.setText("Export cancelled")
            return
        if status != "finished":
            self.show_error("IFC export failed", outcome[1], outcome[2])
            self.stage_label.setText("Export failed")
            return
        result = outcome[1]
        _, _, summary, per_storey, left_out = self._export_context
        errors = result["errors"]
        validity = "valid (no schema or rule errors)" if not errors else f"{len(errors)} validation error(s), see the Log"
        self._set_export_message(f"Validation: {validity} ({result['validate_s']:.1f} s)")
        self.log_panel.log(f"IFC validation of {result['path']}: {validity}, in {result['validate_s']:.1f} s",
                           "ok" if not errors else "warning")
        for error in errors[:20]:
            self.log_panel.log(error, "error")
        self._remember_folder(result["path"])
        self.timings["export validation"] = result["validate_s"]
        self.stage_label.setText(f"exported {os.path.basename(result['path'])}")
        self.last_export = {"path": result["path"], "per_storey": per_storey, "errors": errors,
                            "seconds": self.timings["export"], "validate_s": result["validate_s"],
                            "left_out": left_out}

    def _set_export_message(self, validation: str) -> None:
        """Put the validation's outcome under the export summary, in its message box when still open."""
        summary = self._export_context[2]
        box = self.last_message
        if box is not None and box.windowTitle() == "IFC exported" and box.isVisible():
            box.setText(summary + "\n\n" + validation)
        else:
            self._info("IFC exported", summary + "\n\n" + validation)

    def _remember_folder(self, path: str) -> None:
        self.settings.setValue("lastFolder", os.path.dirname(os.path.abspath(path)))

    def edit_project_properties(self) -> None:
        dialog = ProjectPropertiesDialog(self.project.params.project, self)
        if dialog.exec() == QDialog.Accepted:
            if dialog.apply():
                self.project.dirty = True
                self.log_panel.log("project properties changed")
                self._update_title()

    def about(self) -> None:
        self._info("About cloud2ifc",
                   f"cloud2ifc {__version__}\n\nScan-to-BIM: finds slabs, storeys, walls, doors, windows and "
                   "rooms in laser scans by point density, lets you review them storey by storey, and writes "
                   "IFC4.")

    # ------------------------------------------------------------------------------------
    # window events
    # ------------------------------------------------------------------------------------
    def _ask_save_changes(self) -> str:
        """"save", "discard" or "cancel" (a method so scripts can answer it)."""
        answer = QMessageBox.question(self, "Unsaved edits", "The project has unsaved edits. Save them?",
                                      QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel,
                                      QMessageBox.Save)
        return {QMessageBox.Save: "save", QMessageBox.Discard: "discard"}.get(answer, "cancel")

    def _confirm_discard(self) -> bool:
        if not self.is_modified():
            return True
        answer = self._ask_save_changes()
        if answer == "save":
            return self.save_project()
        return answer == "discard"

    def closeEvent(self, event) -> None:
        if not self._confirm_discard():
            event.ignore()
            return
        if self.worker is not None:
            self.worker.cancel()
            self.worker.wait(5000)
        remember_view(self)
        self._save_settings()
        event.accept()

    def dragEnterEvent(self, event) -> None:
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:
        urls = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        if urls:
            event.acceptProposedAction()
            self.open_path(urls[0])


class ProjectPropertiesDialog(QDialog):
    """Project and building names, phase, author, organisation, site and CRS, as written to the IFC."""

    def __init__(self, project_params, parent=None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Project properties")
        self.project_params = project_params
        self.editors = {}
        form = QFormLayout(self)
        for info in describe("project"):
            value = getattr(project_params, info["name"])
            if info["choices"]:
                editor = QComboBox()
                editor.addItems(list(info["choices"]))
                editor.setCurrentText(value)
            elif info["type"] is float:
                editor = QDoubleSpinBox()
                editor.setDecimals(6 if info["unit"] == "deg" else 3)
                editor.setRange(info["min"] if info["min"] is not None else -1e9,
                                info["max"] if info["max"] is not None else 1e9)
                editor.setValue(value)
            else:
                editor = QLineEdit(str(value))
            editor.setToolTip(info["doc"])
            unit = f" [{info['unit']}]" if info["unit"] else ""
            form.addRow(info["name"].replace("_", " ").capitalize() + unit, editor)
            self.editors[info["name"]] = editor
        buttons = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def apply(self) -> bool:
        """Copy the editors into the params; returns True when something changed."""
        changed = False
        for name, editor in self.editors.items():
            value = (editor.value() if isinstance(editor, QDoubleSpinBox) else
                     editor.currentText() if isinstance(editor, QComboBox) else editor.text())
            if getattr(self.project_params, name) != value:
                set_value(self.project_params, "project", name, value, source="Project properties")
                changed = True
        return changed

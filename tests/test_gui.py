"""The desktop app driven like a user would (pytest-qt, offscreen).

The scan is the bundled demo (resources/demo/demo_scan.laz). It is opened once per module through
the window (`demo_run`); tests that review, edit or export start from a copy of that run's result.

Screenshots: set CLOUD2IFC_SCREENSHOTS=/some/folder to keep PNGs of each step (after open, a
selected wall's elevation, the z histogram, storey 2, confidence colouring, the mask).

Why this file is over 600 lines: the GUI tests share one demo run and one review window (module
fixtures), which is what keeps them fast; splitting the file would run the demo once per file.
"""
from __future__ import annotations

import copy
import dataclasses
import os
import time
import warnings

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import shared_data  # noqa: E402

pytest.importorskip("pytestqt")

from PySide6.QtCore import QCoreApplication, QEventLoop, QMimeData, QPoint, QPointF, QSettings, Qt, QTimer, QUrl  # noqa: E402

from cloud2ifc.engine import RESOURCES, pipeline  # noqa: E402
from cloud2ifc.engine.model import Building  # noqa: E402

DEMO_SCAN = RESOURCES / "demo" / "demo_scan.laz"
REAL_SCANS = [str(shared_data.REAL_SCANS / f"room_scan{i}.pcd") for i in (1, 2)]
RUN_TIMEOUT_MS = 240_000


def _new_window(settings_path):
    from cloud2ifc.gui.app import create_main_window
    win = create_main_window(QSettings(str(settings_path), QSettings.IniFormat))
    win._ask_save_changes = lambda: "discard"      # no modal question when a test closes it
    win.resize(1800, 1100)
    return win


def wait_for(signal, start, timeout_ms: int = RUN_TIMEOUT_MS):
    """Call start(), spin the event loop until `signal` fires; returns (its args, seconds)."""
    loop, got = QEventLoop(), []
    signal.connect(lambda *args: (got.append(args), loop.quit()))
    QTimer.singleShot(timeout_ms, loop.quit)
    started = time.perf_counter()
    start()
    if not got:
        loop.exec()
    assert got, f"no signal within {timeout_ms} ms"
    return got[0], time.perf_counter() - started


@pytest.fixture(scope="module")
def demo_run(qapp, tmp_path_factory):
    """The demo scan opened through a window (the same path a user takes), once per module:
    {"status", "seconds", "started_in_background", "state", "image_visible", "log"}."""
    win = _new_window(tmp_path_factory.mktemp("demo") / "settings.ini")
    win.show()
    running = []
    (status,), seconds = wait_for(win.pipelineFinished,
                                  lambda: (win.open_path(str(DEMO_SCAN)), running.append(win.worker.isRunning())))
    result = {"status": status, "seconds": seconds, "started_in_background": running == [True],
              "state": win.project.state, "image_visible": win.plan_view._image.isVisible(),
              "log": win.log_panel.text(), "uid": win.project.params.project.project_uid, "combo": win.storey_combo.count(), "index": win.current_storey_index()}
    win.close()
    win.deleteLater()
    return result


@pytest.fixture
def reference_state(demo_run):
    assert demo_run["status"] == "finished", demo_run["log"]
    return demo_run["state"]


def fresh_copy(state):
    """A copy a test may edit (the point cloud is shared: nothing changes it)."""
    return dataclasses.replace(state, building=copy.deepcopy(state.building), diagnostics=dict(state.diagnostics),
                               products=dict(state.products),
                               timings=dict(state.timings), completed=list(state.completed))


# -- the window -------------------------------------------------------------------------------
@pytest.fixture
def window(qtbot, tmp_path):
    win = _new_window(tmp_path / "settings.ini")
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    yield win
    if win.worker is not None:
        win.worker.cancel()
        win.worker.wait(10_000)


@pytest.fixture
def review(window, reference_state):
    """The window showing a finished run (as after opening the scan)."""
    window.show_state(fresh_copy(reference_state))
    return window


def run_and_wait(qtbot, window, start, signal=None) -> tuple[str, float]:
    started = time.perf_counter()
    with qtbot.waitSignal(signal or window.pipelineFinished, timeout=RUN_TIMEOUT_MS) as blocker:
        start()
    return blocker.args[0], time.perf_counter() - started


def wall_with_most_openings(building):
    return max(building.walls, key=lambda w: (len(building.openings_of(w.id)), w.length))


def reject_with_key(qtbot, window):
    """Select the wall with most openings and press R in the plan; returns (building, wall)."""
    building = window.project.building
    wall = wall_with_most_openings(building)
    window.select_element(wall.id)
    window.activateWindow()
    window.plan_view.setFocus()
    qtbot.keyClick(window.plan_view, Qt.Key_R)
    assert building.wall(wall.id).status == "rejected"
    return building, wall


def save_shot(widget, name: str) -> None:
    folder = os.environ.get("CLOUD2IFC_SCREENSHOTS")
    if folder:
        os.makedirs(folder, exist_ok=True)
        assert widget.grab().save(os.path.join(folder, f"gui_{name}.png"))


# -- tests ------------------------------------------------------------------------------------
def test_open_scan_runs_in_background_and_shows_the_first_storey(demo_run):
    assert demo_run["status"] == "finished", demo_run["log"]
    assert demo_run["started_in_background"]          # open_path returned while the worker was running
    building = demo_run["state"].building
    assert demo_run["combo"] == len(building.storeys) >= 2
    assert demo_run["index"] == 0
    assert building.walls and building.openings
    assert demo_run["image_visible"]
    assert "open done" in demo_run["log"]
    assert len(demo_run["uid"]) == 36                 # a new project's identifier: its GlobalIds derive from it
    print(f"\nscan open to first plan view: {demo_run['seconds']:.2f} s ({DEMO_SCAN.name})")


def test_step_through_storeys_with_actions_and_keys(qtbot, review):
    window = review
    n = len(window.project.building.storeys)
    assert n >= 2
    labels = [window.storey_label.text()]
    steps = []
    for expected in range(1, n):
        window.findChild(type(window.actionNextStorey), "actionNextStorey").trigger()
        steps.append(window.timings["storey step"])
        assert window.current_storey_index() == expected
        labels.append(window.storey_label.text())
    assert not window.actionNextStorey.isEnabled()
    window.actionNextStorey.trigger()                        # at the top: stays
    assert window.current_storey_index() == n - 1
    assert f"Storey {n} of {n}" in labels[-1] and "Storey 1 of" in labels[0]
    elevations = [s.elevation for s in window.project.building.storeys]
    assert f"{elevations[-1]:+.2f} m" in labels[-1]
    window.activateWindow()
    window.plan_view.setFocus()
    qtbot.keyClick(window.plan_view, Qt.Key_PageDown)             # Page Down goes down a storey
    assert window.current_storey_index() == n - 2
    qtbot.keyClick(window.plan_view, Qt.Key_PageUp)               # and Page Up up
    assert window.current_storey_index() == n - 1
    window.storey_combo.setCurrentIndex(0)
    assert window.current_storey_index() == 0
    # the plan shows the walls of the current storey only
    storey = window.project.building.storeys[0]
    assert window.plan_view.storey.id == storey.id
    print(f"\nstorey step: {max(steps) * 1000:.0f} ms (slowest of {len(steps)})")


def test_select_wall_in_tree_shows_its_elevation_and_properties(qtbot, review):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    item = window.tree.item_for(wall.id)
    assert item is not None
    window.tree.setCurrentItem(item)
    assert window.selected_id == wall.id
    assert window.elevation_view.wall is wall
    assert wall.id in window.elevation_view.title.text()
    storey_index = [s.id for s in building.storeys].index(wall.storey_id)
    assert window.current_storey_index() == storey_index
    rects = [i for p, i in window.elevation_view._items if type(i).__name__ == "QGraphicsRectItem"
             and p is window.elevation_view.image_plot]
    assert len(rects) >= len(building.openings_of(wall.id))
    if wall.id in window.project.products.get("elevation_rasters", {}):
        assert window.elevation_view.image.image is not None
    row = window.properties.value_row("thickness")
    assert float(window.properties.item(row, 1).text()) == pytest.approx(wall.thickness, abs=1e-3)
    # editing the thickness in Properties is one undoable step
    measured = wall.thickness
    window.properties.item(row, 1).setText(f"{measured + 0.05:.3f}")
    qtbot.waitUntil(lambda: abs(building.wall(wall.id).thickness - (measured + 0.05)) < 1e-6, timeout=2000)
    assert window.project.edits.overrides[wall.id]["thickness"] == pytest.approx(measured + 0.05)
    window.actionUndo.trigger()
    assert building.wall(wall.id).thickness == pytest.approx(measured)
    row = window.properties.value_row("thickness")
    assert float(window.properties.item(row, 1).text()) == pytest.approx(measured, abs=1e-3)
    assert wall.id not in window.project.edits.overrides
    # a click on the wall in the plan selects it too
    window.select_element("")
    mid = (np.asarray(wall.start) + np.asarray(wall.end)) / 2
    assert window.plan_view.element_at(*mid) in {wall.id} | {o.id for o in building.openings_of(wall.id)}


def test_reject_wall_undo_and_export_ifc_without_it(qtbot, review, tmp_path):
    ifcopenshell = pytest.importorskip("ifcopenshell")
    window = review
    building, wall = reject_with_key(qtbot, window)
    assert window.tree.item_for(wall.id).text(1) == "rejected"
    window.actionUndo.trigger()
    assert building.wall(wall.id).status == "proposed"
    window.actionRedo.trigger()
    assert building.wall(wall.id).status == "rejected"
    assert window.windowTitle().split(" - ")[0].endswith("*")
    from cloud2ifc.gui.main_window import ProjectPropertiesDialog
    dialog = ProjectPropertiesDialog(window.project.params.project, window)
    dialog.editors["project_name"].setText("Survey of Demo House")
    dialog.editors["organisation"].setText("Example Surveys Ltd")
    assert dialog.apply()
    path = tmp_path / "model.ifc"
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start(20)
    running = []
    status, seconds = run_and_wait(qtbot, window, lambda: (window.export_ifc(path),
                                                            running.append(window.worker is not None and
                                                                           window.worker.isRunning())),
                                   signal=window.exportFinished)
    timer.stop()
    assert status == "finished", window.log_panel.text()
    assert running == [True]                          # export_ifc returned while writing went on
    assert len(ticks) >= seconds / 0.02 * 0.3         # the GUI thread kept running during the export
    summary = window.last_export
    assert summary is not None and summary["errors"] == [], summary
    assert not window.last_message.isModal()
    assert "Validation: valid" in window.last_message.text()
    model = ifcopenshell.open(str(path))
    names = {w.Name for w in model.by_type("IfcWall")}
    assert wall.id not in names
    assert len(names) == len(building.walls) - 1
    exported_openings = len(model.by_type("IfcDoor")) + len(model.by_type("IfcWindow"))
    assert exported_openings == len(building.openings) - len(building.openings_of(wall.id))
    assert len(model.by_type("IfcBuildingStorey")) == len(building.storeys)
    assert model.by_type("IfcProject")[0].Name == "Survey of Demo House"
    # dated like the command line, or by the edit (the rejection) when newer: never 1970
    assert model.by_type("IfcOwnerHistory")[0].CreationDate == window.project.export_timestamp_s()
    assert "Example Surveys Ltd" in {o.Name for o in model.by_type("IfcOrganization")}
    assert window.last_message is not None and "model.ifc" in window.last_message.text()


def test_change_an_opening_param_reruns_only_openings_and_keeps_edits(qtbot, review):
    window = review
    building = window.project.building
    before = list(building.openings)
    assert before, "the scan has openings"
    rejected_wall = building.walls[0]
    window.select_element(rejected_wall.id)
    window.actionReject.trigger()
    plan_before = window.project.products.get("plan_rasters")
    narrow = min(before, key=lambda o: o.width_m)
    new_min = round(narrow.width_m + 0.02, 3)
    window.parameters.set_value("openings", "min_width_m", new_min)
    assert window.project.params.openings.min_width_m == pytest.approx(new_min)
    from PySide6.QtWidgets import QPushButton
    button = window.parameters.findChild(QPushButton, "rerun_openings")
    status, seconds = run_and_wait(qtbot, window, button.click)
    assert status == "finished", window.log_panel.text()
    after = window.project.building.openings
    assert all(o.width_m >= new_min - 1e-9 for o in after)
    assert not any(o.wall_id == narrow.wall_id and abs(o.u_start_m - narrow.u_start_m) < 0.05 for o in after)
    assert window.project.products.get("plan_rasters") is plan_before          # earlier stages not re-run
    assert window.project.building.wall(rejected_wall.id).status == "rejected"   # edit survived
    print(f"\nopening re-run: {window.timings['re-run from openings']:.2f} s to the redrawn views, "
          f"{seconds:.2f} s to the signal ({len(before)} -> {len(after)} openings)")


def test_save_and_reopen_project_shows_the_same_state(qtbot, review, tmp_path):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    opening = building.openings_of(wall.id)[0]
    window.select_element(wall.id)
    window.actionReject.trigger()
    window.select_element(opening.id)
    window.actionToggleKind.trigger()
    toggled_kind = building.element(opening.id).kind
    window.next_storey()
    path = tmp_path / "project.c2i"
    assert window.save_project(str(path))
    assert path.is_file() and (tmp_path / "project.c2i.npz").is_file()
    assert not window.windowTitle().split(" - ")[0].endswith("*")

    from cloud2ifc.gui.app import create_main_window
    other = create_main_window(QSettings(str(tmp_path / "other.ini"), QSettings.IniFormat))
    other._ask_save_changes = lambda: "discard"
    qtbot.addWidget(other)
    status, _ = run_and_wait(qtbot, other, lambda: other.open_path(str(path)))
    assert status == "finished"
    reopened = other.project.building
    assert reopened.to_dict() == building.to_dict()
    assert reopened.wall(wall.id).status == "rejected"
    assert reopened.element(opening.id).kind == toggled_kind
    assert other.project.edits.to_dict() == window.project.edits.to_dict()
    assert other.project.state.cloud is None            # the scan was not read
    plans, plans_back = window.project.products.get("plan_rasters"), other.project.products.get("plan_rasters")
    for storey_id, raster in plans.items():
        np.testing.assert_array_equal(plans_back[storey_id].density, raster.density)
    assert other.storey_combo.count() == window.storey_combo.count()
    assert other.tree.item_for(wall.id).text(1) == "rejected"


def test_a_project_the_views_cannot_show_leaves_the_open_project_as_it_was(qtbot, review, tmp_path,
                                                                           monkeypatch):
    window = review
    before = window.project
    path = tmp_path / "project.c2i"
    assert window.save_project(str(path))
    shown = window.plan_view.set_content

    def refuse_other_projects(building, *args, **kwargs):
        if window.project is not before:
            raise ValueError("a storey the plan cannot draw")
        return shown(building, *args, **kwargs)

    monkeypatch.setattr(window.plan_view, "set_content", refuse_other_projects)
    assert not window.open_project(str(path))
    assert window.project is before and window.project.building is before.building
    assert f"Cannot open project: {path}: cannot be shown (ValueError" in window.log_panel.text()
    window.refresh()                                   # later redraws work on the project kept


def test_a_parameters_file_that_cannot_be_used_is_a_dialog_and_changes_nothing(window, tmp_path):
    before = window.parameters.params.to_dict()
    bad = tmp_path / "p.toml"
    bad.write_text("[storeys]\nmin_height_m = 4.0\nmax_height_m = 3.0\n")   # min above max
    for path in (bad, tmp_path):                                            # and a folder
        assert not window.parameters.load_file(str(path))
        assert window.last_message.windowTitle() == "Cannot load parameters"
        assert str(path) in window.last_message.text()
        assert f"Cannot load parameters: {path}" in window.log_panel.text()
    assert window.parameters.params.to_dict() == before


def test_cancel_a_run_keeps_the_window_usable(qtbot, window):
    status, seconds = run_and_wait(qtbot, window, lambda: (window.open_path(str(DEMO_SCAN)), window.cancel_run()))
    assert status == "cancelled"
    assert window.project.building is None                 # no partial result
    assert "cancelled" in window.log_panel.text()
    assert window.actionOpenScan.isEnabled() and not window.actionCancel.isEnabled()
    assert not window.progress.isVisible()
    assert seconds < 10


def _bad_files(folder):
    """(path, words the message must contain): a truncated LAS, a LAS with no points, random bytes
    named .xyz."""
    from cloud2ifc.engine.io.las import write_las
    from cloud2ifc.engine.model import PointCloud
    rng = np.random.default_rng(0)
    full = folder / "full.las"
    write_las(full, PointCloud(rng.random((20_000, 3)).astype(np.float32)))
    data = full.read_bytes()
    (folder / "truncated.las").write_bytes(data[:len(data) // 2])
    write_las(folder / "empty.las", PointCloud(np.zeros((0, 3), np.float32)))
    (folder / "binary.xyz").write_bytes(rng.bytes(5000))
    return [(folder / "truncated.las", "truncated"), (folder / "empty.las", "no points"),
            (folder / "binary.xyz", "binary")]


def test_bad_files_show_the_engine_message_and_the_window_still_opens_the_demo(qtbot, window, tmp_path):
    for path, problem in _bad_files(tmp_path):
        status, _ = run_and_wait(qtbot, window, lambda p=path: window.open_path(str(p)))
        assert status == "error"
        box = window.last_message
        assert box is not None and box.isVisible() and not box.isModal()
        assert path.name in box.text() and problem in box.text(), box.text()
        assert f"{path.name}: " in window.log_panel.text() and problem in window.log_panel.text()
        assert window.project.building is None and window.actionOpenScan.isEnabled()
        status, _ = run_and_wait(qtbot, window, lambda: window.open_path(str(DEMO_SCAN)))
        assert status == "finished", window.log_panel.text()
        assert len(window.project.building.storeys) >= 2 and window.project.building.walls
        assert window.plan_view._image.isVisible()
    missing = tmp_path / "nothing_here.e57"
    status, _ = run_and_wait(qtbot, window, lambda: window.open_path(str(missing)))
    assert status == "error" and "nothing_here.e57" in window.last_message.text()


@pytest.mark.parametrize("scan", REAL_SCANS, ids=["room_scan1", "room_scan2"])
def test_real_pcd_scan_opens_and_shows_its_plan(qtbot, window, scan):
    if not os.path.isfile(scan):
        pytest.skip(f"{scan} not on this machine")
    status, seconds = run_and_wait(qtbot, window, lambda: window.open_path(scan))
    assert status == "finished", window.log_panel.text()
    image = window.plan_view._image
    assert image.isVisible() and image.image is not None
    assert np.count_nonzero(image.image) > 1000              # a density image, not an empty raster
    storeys_item = window.tree.topLevelItem(0)
    assert storeys_item.text(0) == "Storeys (1)" and storeys_item.childCount() == 1
    assert window.storey_label.text().endswith("Storey 1 of 1, " + f"{window.current_storey().elevation:+.2f} m")
    # the view shows the room, not the far points seen through its windows
    (x0, x1), (y0, y1) = window.plan_view.getViewBox().viewRange()
    walls = np.array([p for w in window.project.building.walls for p in (w.start, w.end)])
    assert (x0 <= walls[:, 0].min() and walls[:, 0].max() <= x1 and y0 <= walls[:, 1].min()
            and walls[:, 1].max() <= y1)
    assert max(x1 - x0, y1 - y0) < 2.0 * max(np.ptp(walls[:, 0]), np.ptp(walls[:, 1])) + 3.0
    save_shot(window, f"7_{os.path.basename(scan)[:-4]}")
    print(f"\n{os.path.basename(scan)}: {seconds:.2f} s, {len(window.project.building.walls)} walls")


def test_dropping_a_file_on_the_window_starts_loading_it(qtbot, window):
    from PySide6.QtGui import QDragEnterEvent, QDropEvent
    scan = REAL_SCANS[0] if os.path.isfile(REAL_SCANS[0]) else str(DEMO_SCAN)
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(scan)])
    centre = QPoint(window.width() // 2, window.height() // 2)
    with warnings.catch_warnings():          # PySide6 marks the QPoint constructor deprecated, with no other
        warnings.simplefilter("ignore", DeprecationWarning)
        enter = QDragEnterEvent(centre, Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    enter.ignore()
    QCoreApplication.sendEvent(window, enter)
    assert enter.isAccepted()
    drop = QDropEvent(QPointF(centre), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    drop.ignore()
    with qtbot.waitSignal(window.pipelineFinished, timeout=RUN_TIMEOUT_MS) as blocker:
        QCoreApplication.sendEvent(window, drop)
        assert drop.isAccepted()
        assert window.worker is not None and window.worker.isRunning()   # loading started
        assert window.progress.isVisible()
    assert blocker.args[0] == "finished", window.log_panel.text()
    assert window.project.sources == [scan]


def test_export_errors_and_cancel_leave_the_window_usable(qtbot, review, tmp_path):
    window = review
    status, _ = run_and_wait(qtbot, window, lambda: window.export_ifc(tmp_path / "no_such_folder" / "m.ifc"),
                             signal=window.exportFinished)
    assert status == "error"
    assert "no_such_folder" in window.last_message.text() and "folder does not exist" in window.last_message.text()
    assert "IFC export failed" in window.log_panel.text()
    target = tmp_path / "cancelled.ifc"
    status, _ = run_and_wait(qtbot, window, lambda: (window.export_ifc(target), window.cancel_run()),
                             signal=window.exportFinished)
    assert status == "cancelled" and not target.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".cloud2ifc-export")]   # no scratch left
    assert window.last_export is None and window.actionExportIfc.isEnabled()
    assert not window.progress.isVisible()
    # cancelled while the writer runs: stops at once, the file is not written
    with qtbot.waitSignal(window.exportFinished, timeout=RUN_TIMEOUT_MS) as blocker:
        window.export_ifc(target)
        qtbot.waitUntil(lambda: "writing IFC" in window.stage_label.text(), timeout=60_000)
        started = time.perf_counter()
        window.actionCancel.trigger()
    assert blocker.args[0] == "cancelled" and time.perf_counter() - started < 2.0
    assert not target.exists() and "was not written" in window.log_panel.text()


def _renumbering_openings_stage(wall_id):
    """The stage table with the real openings stage followed by the wall's first opening lost and the
    others renumbered, as a re-run with other params can do."""
    real = next(s for s in pipeline.STAGE_TABLE if s.name == "openings")

    def stage(**inputs):
        result = real.function(**inputs)
        openings = result.products["openings"]
        own = [o for o in openings if o.wall_id == wall_id]
        ids = [o.id for o in own]
        openings.remove(own[0])
        for opening, new_id in zip(own[1:], ids):
            opening.id = new_id
        return result
    return tuple(dataclasses.replace(s, function=stage) if s is real else s for s in pipeline.STAGE_TABLE)


def test_edits_follow_renumbered_openings_and_report_lost_ones(qtbot, review, monkeypatch):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    first, second = building.openings_of(wall.id)[:2]
    second_kind = second.kind
    window.select_element(first.id)
    window.actionReject.trigger()                      # its opening is lost in the re-run
    window.select_element(second.id)
    window.actionToggleKind.trigger()                  # it is renumbered to the first one's id
    centre_before = second.u_center_m
    monkeypatch.setattr(pipeline, "STAGE_TABLE", _renumbering_openings_stage(wall.id))
    status, _ = run_and_wait(qtbot, window, lambda: window.rerun_from_group("openings"))
    assert status == "finished", window.log_panel.text()
    after = window.project.building
    moved = after.element(first.id)                    # the former second opening now has this id
    assert moved.u_center_m == pytest.approx(centre_before, abs=1e-6)
    assert moved.kind != second_kind                   # the kind change went with the opening
    assert moved.status != "rejected"                  # the lost opening's rejection did not land here
    log = window.log_panel.text()
    assert f"edit to {first.id} no longer applies: the opening was not found again" in log
    assert f"edit to {second.id} applied to {first.id}" in log
    assert first.id in window.project.edits.overrides and second.id not in window.project.edits.overrides
    window.actionUndo.trigger()                        # undo the kind change: on the renumbered opening
    assert after.element(first.id).kind == second_kind
    assert first.id not in window.project.edits.overrides


def test_wall_edits_are_matched_by_geometry_not_by_id(reference_state):
    from cloud2ifc.engine.project import Project
    project = Project()
    project.adopt_state(fresh_copy(reference_state))
    walls = project.building.walls
    target, other = walls[0], walls[1]
    project.set_field(target.id, "status", "rejected")
    project.set_field(other.id, "thickness", 0.5)
    doomed = walls[2]
    project.delete_element(doomed.id)
    # a re-run that renumbers every wall, nudges target by 5 cm and 2 deg, and moves `other` 30 cm
    rerun = fresh_copy(reference_state)
    ids = [w.id for w in rerun.building.walls]
    rerun.building.walls = rerun.building.walls[::-1]
    for wall, new_id in zip(rerun.building.walls, ids):
        wall.id = new_id
    same = lambda a, b: np.allclose(a.start, b.start) and np.allclose(a.end, b.end)  # noqa: E731
    moved_target = next(w for w in rerun.building.walls if same(w, target))
    centre = (np.asarray(moved_target.start) + moved_target.end) / 2
    turn = np.radians(2)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    for key in ("start", "end"):
        p = (rot @ (np.asarray(getattr(moved_target, key)) - centre) + centre + moved_target.normal * 0.05)
        setattr(moved_target, key, [float(v) for v in p])
    moved_other = next(w for w in rerun.building.walls if same(w, other))
    for key in ("start", "end"):
        setattr(moved_other, key, [float(v) for v in np.asarray(getattr(moved_other, key)) + moved_other.normal * 0.3])
    deleted_twin = next(w for w in rerun.building.walls if same(w, doomed))
    report = project.adopt_state(rerun)
    b = project.building
    assert b.element(moved_target.id).status == "rejected"
    assert [w.id for w in b.walls if w.status == "rejected"] == [moved_target.id]
    assert all(w.thickness != 0.5 for w in b.walls)               # 30 cm away: not the same wall
    assert f"edit to {other.id} no longer applies: the wall was not found again" in report
    assert deleted_twin.id not in {w.id for w in b.walls}
    assert len(b.walls) == len(reference_state.building.walls) - 1


def test_space_labels_show_name_and_area(review):
    window = review
    building = window.project.building
    if not building.spaces:                                      # an engine result without rooms
        truth = Building.from_json((DEMO_SCAN.with_name("demo_truth.json")).read_text())
        building.spaces = truth.spaces
        window.refresh()
    storey = window.current_storey()
    spaces = building.spaces_of(storey.id)
    assert spaces, "the demo's ground floor has rooms"
    labels = window.plan_view.labels()
    assert len([t for t in labels if t.endswith(" m²")]) == len(spaces)
    for space in spaces:
        assert space.name in labels and f"{space.area_m2:.1f} m²" in labels


def test_walls_lie_on_the_dense_lines_of_the_plan_image(review):
    """The drawn walls and the displayed density image line up: the image (read through the image
    item's mapping, as on screen) is much brighter on each wall's faces than half a metre off them."""
    window = review
    image = window.plan_view._image
    density = image.image.astype(np.float32)         # 0 empty, 1..255: log(1 + points per cell)

    def densest_near(p) -> float:
        local = image.mapFromView(QPointF(*p))
        i, j = int(local.x()), int(local.y())
        patch = density[max(i - 2, 0):i + 3, max(j - 2, 0):j + 3]
        return float(patch.max()) if patch.size else 0.0

    on, off = [], []
    for wall in window.project.building.walls_of(window.current_storey().id):
        for t in (0.25, 0.5, 0.75):
            for side in (-1, 1):
                face = np.asarray(wall.start) + (np.asarray(wall.end) - wall.start) * t \
                    + side * wall.normal * wall.thickness / 2
                on.append(densest_near(face))
                off.append(densest_near(face + side * wall.normal * 0.5))
    print(f"\nbrightness on faces {np.median(on):.0f}, half a metre off {np.median(off):.0f}")
    assert np.median(on) > 4 * max(np.median(off), 1.0), (np.median(on), np.median(off))


def test_screenshots_of_each_step(qtbot, review):
    window = review
    building = window.project.building
    shots = {}

    def shot(widget, name):
        qtbot.wait(50)
        shots[name] = widget.grab()
        save_shot(widget, name)

    window.plan_view.zoom_to_extent()
    shot(window, "1_after_open")
    wall = wall_with_most_openings(building)
    window.select_element(wall.id)
    shot(window, "2_selected_wall")
    shot(window.elevation_view, "2_elevation")
    shot(window.histogram_view, "3_zhistogram")
    window.select_element("")
    window.set_current_storey(1)
    window.plan_view.zoom_to_extent()
    shot(window, "4_storey2")
    window.actionColourConfidence.setChecked(True)
    shot(window.plan_view, "5_confidence")
    window.actionColourConfidence.setChecked(False)
    window.actionShowMask.setChecked(True)
    shot(window.plan_view, "6_mask")
    for name, pixmap in shots.items():
        assert not pixmap.isNull() and pixmap.width() > 200
        image = pixmap.toImage()
        colours = {image.pixel(x, y) for x in range(0, image.width(), 17) for y in range(0, image.height(), 17)}
        assert len(colours) > 8, f"{name} looks blank"


def test_density_display_keeps_every_scanned_cell_visible_and_scales_by_log():
    from cloud2ifc.gui.views.style import density_display
    counts = np.zeros((50, 40), np.int32)
    counts[0, :20] = np.arange(1, 21)          # 20 filled cells: 1..20 points
    counts[1, 0] = 10_000                      # one very dense cell
    shown = density_display(counts, percentile=95.0)
    assert shown.dtype == np.uint8
    assert (shown[counts == 0] == 0).all() and (shown[counts > 0] >= 1).all()
    assert shown[1, 0] == 255 and shown[0, 19] == 255      # 20 is the 95th percentile of 21 cells
    assert np.all(np.diff(shown[0, :20].astype(int)) >= 0)  # brighter with more points
    assert abs(int(shown[0, 4]) - round(255 * np.log1p(5) / np.log1p(20))) <= 1
    assert density_display(np.zeros((3, 3))).max() == 0


# -- review like a professional (issue 16) ----------------------------------------------------
def test_shortcuts_are_unique_and_follow_cad_conventions(qtbot, review):
    from PySide6.QtGui import QAction, QKeySequence
    window = review
    owners = {}
    for action in window.findChildren(QAction):
        for keys in action.shortcuts():
            owners.setdefault(keys.toString(), []).append(action.objectName() or action.text())
    assert {k: v for k, v in owners.items() if len(v) > 1} == {}     # no "Ambiguous shortcut overload"
    redo = {k.toString() for k in window.actionRedo.shortcuts()}
    assert redo == {"Ctrl+Shift+Z", "Ctrl+Y"}
    assert window.actionUndo.shortcut() == QKeySequence("Ctrl+Z")
    assert window.actionQuit.shortcut() == QKeySequence("Ctrl+Q")
    building, wall = reject_with_key(qtbot, window)
    qtbot.keyClick(window.plan_view, Qt.Key_Z, Qt.ControlModifier)
    assert building.wall(wall.id).status == "proposed"
    qtbot.keyClick(window.plan_view, Qt.Key_Z, Qt.ControlModifier | Qt.ShiftModifier)
    assert building.wall(wall.id).status == "rejected"
    qtbot.keyClick(window.plan_view, Qt.Key_Z, Qt.ControlModifier)
    qtbot.keyClick(window.plan_view, Qt.Key_Y, Qt.ControlModifier)
    assert building.wall(wall.id).status == "rejected"
    # Esc ends the drawing tool
    qtbot.keyClick(window.plan_view, Qt.Key_W)
    assert window.actionAddWall.isChecked() and window.plan_view.add_wall_mode
    assert "Esc" in window.stage_label.text()
    qtbot.keyClick(window.plan_view, Qt.Key_Escape)
    assert not window.actionAddWall.isChecked() and not window.plan_view.add_wall_mode
    # F1: the shortcut list, built from the actions themselves
    qtbot.keyClick(window.plan_view, Qt.Key_F1)
    text = window.last_message.text()
    assert window.last_message.windowTitle() == "Keyboard shortcuts" and window.last_message.isVisible()
    for keys in ("Ctrl+Shift+Z, Ctrl+Y", "Ctrl+Z", "PgUp", "Esc", "Ctrl+Q", "F1"):
        assert f"<b>{keys}</b>" in text, keys
    save_shot(window.last_message, "8_shortcuts")


def test_properties_refuse_impossible_values_and_read_a_decimal_comma(qtbot, review):
    from PySide6.QtCore import QLocale
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    opening = max(building.openings_of(wall.id), key=lambda o: o.u_start_m)
    window.select_element(wall.id)
    panel = window.properties

    def type_value(label: str, text: str) -> None:
        panel.item(panel.value_row(label), 1).setText(text)
        qtbot.wait(10)                                   # the accepted edit is applied on the next turn

    measured = wall.thickness
    limits = window.project.params.walls
    for text in ("0", "-0.2", f"{limits.max_solid_thickness_m + 0.5:.2f}", "thick"):
        type_value("thickness", text)
        assert building.wall(wall.id).thickness == measured, text
        assert panel.message.isVisible() and "thickness" in panel.message.text(), text
        assert float(panel.item(panel.value_row("thickness"), 1).text()) == pytest.approx(measured, abs=1e-3)
    assert "between" in panel.message.text() or "not a number" in panel.message.text()
    assert "refused" in window.log_panel.text()
    type_value("start x", "1000")
    assert building.wall(wall.id).start[0] != 1000 and "scanned area" in panel.message.text()
    save_shot(window.properties_dock, "9_property_refused")
    assert window.undo_stack.count() == 0                # nothing refused reached the project
    type_value("thickness", "0,29")                      # a decimal comma, as most of Europe types it
    qtbot.waitUntil(lambda: building.wall(wall.id).thickness == pytest.approx(0.29), timeout=2000)
    assert not panel.message.isVisible()
    # an opening stays inside its wall
    window.select_element(opening.id)
    type_value("width", f"{wall.length:.2f}")
    assert building.element(opening.id).width_m == pytest.approx(opening.width_m)
    assert "along its wall" in panel.message.text()
    type_value("distance from wall start", f"{wall.length + 4.6:.2f}")
    assert building.element(opening.id).u_start_m == pytest.approx(opening.u_start_m)
    # the kind in any case; a window made a door stands on the floor
    before_kind = opening.kind
    type_value("kind", "Door" if before_kind == "window" else "WINDOW")
    qtbot.waitUntil(lambda: building.element(opening.id).kind != before_kind, timeout=2000)
    if before_kind == "window":
        assert building.element(opening.id).sill_m == 0.0
    # in a German locale the panel shows and reads commas, and still reads points
    QLocale.setDefault(QLocale(QLocale.German, QLocale.Germany))
    try:
        window.select_element(wall.id)
        assert panel.item(panel.value_row("thickness"), 1).text() == "0,290"
        type_value("thickness", "0.31")
        qtbot.waitUntil(lambda: building.wall(wall.id).thickness == pytest.approx(0.31), timeout=2000)
    finally:
        QLocale.setDefault(QLocale.c())


def test_export_summary_counts_what_the_writer_wrote_and_names_what_it_left_out(qtbot, review, tmp_path):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    storey = next(s for s in building.storeys if s.id == wall.storey_id)
    own = building.openings_of(wall.id)
    # a thickness of 0 (as the panel refuses, but a project may hold): the writer leaves the wall out
    window.project.set_field(wall.id, "thickness", 0.0)
    status, _ = run_and_wait(qtbot, window, lambda: window.export_ifc(tmp_path / "m.ifc"), signal=window.exportFinished)
    assert status == "finished", window.log_panel.text()
    counts = window.last_export["per_storey"][storey.name or storey.id]
    walls = building.walls_of(storey.id)
    openings = [o for w in walls for o in building.openings_of(w.id)]
    assert counts["walls"] == len(walls) - 1
    assert counts["doors"] + counts["windows"] == len(openings) - len(own)
    left_out = window.last_export["left_out"]
    assert f"wall {wall.id} left out: degenerate" in left_out[0]
    assert all(any(f"opening {o.id} left out: its wall {wall.id} was left out" == line for line in left_out)
               for o in own)
    message = window.last_message.text()
    assert f"wall {wall.id} left out" in message and f"Not written ({1 + len(own)})" in message
    assert f"{storey.name or storey.id}: {len(walls) - 1} walls" in message
    assert f"wall {wall.id} left out" in window.log_panel.text()
    save_shot(window.last_message, "10_export_left_out")


def test_right_click_on_an_element_opens_its_menu(qtbot, review):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    window.select_element(wall.id)
    window.plan_view.zoom_to_extent()
    qtbot.wait(50)
    openings = building.openings_of(wall.id)
    free = next(u for u in np.linspace(0.05, 0.95, 37) * wall.length
                if not any(o.u_start_m - 0.1 <= u <= o.u_start_m + o.width_m + 0.1 for o in openings))
    point = np.asarray(wall.start) + wall.direction * free
    view = window.plan_view
    pos = view.mapFromScene(view.getViewBox().mapViewToScene(QPointF(*point)))
    qtbot.mouseClick(view.viewport(), Qt.RightButton, pos=pos)
    qtbot.waitUntil(lambda: window.last_menu is not None and window.last_menu.isVisible(), timeout=2000)
    texts = [a.text().replace("&", "") for a in window.last_menu.actions() if not a.isSeparator()]
    assert texts[0] == f"Wall {wall.id}" and window.selected_id == wall.id
    assert {"Accept", "Reject", "Delete Element", "Zoom to Element"} <= set(texts)
    assert "Door \u2194 Window" not in texts                 # a wall has no kind to change
    save_shot(window, "11_context_menu")
    window.last_menu.close()
    window.actionZoomSelected.trigger()
    (x0, x1), (y0, y1) = view.getViewBox().viewRange()
    for p in (wall.start, wall.end):
        assert x0 <= p[0] <= x1 and y0 <= p[1] <= y1
    width, height = np.abs(np.asarray(wall.end) - wall.start)
    assert min(x1 - x0 - width, y1 - y0 - height) < 2.5        # fitted to the wall (1 m margin) one way
    opening = building.openings_of(wall.id)[0]
    window.show_element_menu(opening.id, view.mapToGlobal(pos))
    assert "Door \u2194 Window" in [a.text().replace("&", "") for a in window.last_menu.actions()]
    window.last_menu.close()


def test_elevation_is_fitted_to_the_wall_with_labels_apart_and_rejected_candidates_on_request(qtbot, review):
    window = review
    building = window.project.building
    view = window.elevation_view
    diagnostics = window.project.diagnostics["openings"]
    wall = max(building.walls, key=lambda w: (len(diagnostics.get(w.id, {}).get("rejected", [])),
                                              len(building.openings_of(w.id))))
    candidates = diagnostics[wall.id]["rejected"]
    assert candidates, "the demo has walls with rejected opening candidates"
    window.select_element(wall.id)
    qtbot.wait(100)                                       # the fit once laid out
    box = view.image_plot.getViewBox()
    (u0, u1), (z0, z1) = box.viewRange()
    top = view.wall_top()
    assert u0 <= 0 and u1 >= wall.length and u1 - u0 < 1.2 * wall.length + 0.3
    assert z0 <= 0 and z1 >= top
    # the wall fills the pane, not a strip of it
    assert top / (z1 - z0) * box.height() > 0.45 * box.height()
    assert wall.length / (u1 - u0) * box.width() > 0.85 * box.width()
    labels = [label.sceneBoundingRect() for label, *_ in view._labels]
    assert len(labels) == len(building.openings_of(wall.id))
    inside = box.sceneBoundingRect()
    for i, a in enumerate(labels):
        assert inside.contains(a), "a label is cut off"
        for b in labels[i + 1:]:
            assert not a.intersects(b), "two labels overlap"
    rejected = lambda: [i for _, i in view._items if i.toolTip().startswith("rejected candidate")]  # noqa: E731
    assert rejected() == []
    save_shot(view, "12_elevation_fitted")
    view.rejected_box.setChecked(True)
    assert len(rejected()) == len(candidates)
    assert len(view._labels) == len(building.openings_of(wall.id))          # their reasons are on hover only
    save_shot(view, "12_elevation_rejected_shown")


@pytest.mark.parametrize("size", [(1366, 768), (1920, 1080)], ids=["1366x768", "1920x1080"])
def test_layout_fits_a_laptop_screen(qtbot, review, size):
    from PySide6.QtWidgets import QToolBar, QToolButton
    window = review
    window.resize(*size)
    wall = wall_with_most_openings(window.project.building)
    window.select_element(wall.id)
    qtbot.wait(100)
    assert (window.width(), window.height()) == size
    toolbar = window.findChild(QToolBar, "mainToolBar")
    extension = toolbar.findChild(QToolButton, "qt_toolbar_ext_button")
    assert extension is None or not extension.isVisible(), "the toolbar hides some of its buttons"
    plan, elevation = window.plan_view, window.elevation_view
    assert plan.width() >= 0.45 * size[0] and plan.height() >= 0.4 * size[1], plan.size()
    assert elevation.isVisible() and elevation.width() >= 0.45 * size[0], elevation.size()
    # the element names first: as wide as they need, the numbers after them
    assert window.tree.columnWidth(0) >= window.tree.sizeHintForColumn(0)
    assert window.log_dock in window.tabifiedDockWidgets(window.elevation_dock)
    assert window.parameters_dock in window.tabifiedDockWidgets(window.histogram_dock)
    save_shot(window, f"13_layout_{size[0]}x{size[1]}")


def test_parameter_labels_say_their_unit_once():
    from cloud2ifc.engine.params import GROUPS, describe
    from cloud2ifc.gui.panels.parameters import parameter_label
    assert parameter_label("min_width_m", "m") == "min width [m]"
    assert parameter_label("empty_fraction", "ratio") == "empty fraction [ratio]"
    for group in GROUPS:
        for info in describe(group):
            label = parameter_label(info["name"], info["unit"])
            assert not info["unit"] or f" {info['unit']} [{info['unit']}]" not in label, label


# -- review at scale (issue 16) ----------------------------------------------------------------
def _world_to_port(view, point):
    return view.mapFromScene(view.getViewBox().mapViewToScene(QPointF(*point)))


def _drag(view, world_from, world_to, modifiers) -> None:
    """A left-button drag in the plan from one world point to another, holding `modifiers`."""
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtTest import QTest
    port = view.viewport()
    steps = [_world_to_port(view, np.asarray(world_from) + t * np.subtract(world_to, world_from))
             for t in np.linspace(0, 1, 8)]

    def send(kind, pos, button, buttons):
        event = QMouseEvent(kind, QPointF(pos), QPointF(port.mapToGlobal(pos)), button, buttons, modifiers)
        QCoreApplication.sendEvent(port, event)
        QTest.qWait(25)                # pyqtgraph drops mouse moves closer than 10 ms apart
    send(QEvent.MouseMove, steps[0], Qt.NoButton, Qt.NoButton)            # hover first, as a hand does
    send(QEvent.MouseButtonPress, steps[0], Qt.LeftButton, Qt.LeftButton)
    for pos in steps[1:]:
        send(QEvent.MouseMove, pos, Qt.NoButton, Qt.LeftButton)
    send(QEvent.MouseButtonRelease, steps[-1], Qt.LeftButton, Qt.NoButton)


def test_box_select_then_accept_all_is_one_undo_step_and_the_counter_follows(qtbot, review):
    from cloud2ifc.engine.edits import review_counts
    window = review
    building = window.project.building
    storey = building.storeys[0]
    walls = building.walls_of(storey.id)
    floor = next(s for s in building.slabs if s.storey_id == storey.id and s.kind != "roof")
    ends = np.array([p for w in walls for p in (w.start, w.end)] + list(floor.outline))
    lo, hi = ends.min(axis=0) - 0.3, ends.max(axis=0) + 0.3
    # a box round the storey takes its walls, openings, rooms and the floor slab inside it
    enclosed = [e for e in building.spaces + building.slabs if e.storey_id == storey.id
                and np.all((lo <= np.asarray(e.outline)) & (np.asarray(e.outline) <= hi))]
    assert len([e for e in enclosed if e in building.spaces]) >= 5 and any(e in building.slabs for e in enclosed)
    expected = ({w.id for w in walls} | {o.id for w in walls for o in building.openings_of(w.id)}
                | {e.id for e in enclosed})
    assert "rooms and slab wholly inside" in window.stage_label.text()       # the prompt says what a box takes
    total = review_counts(building)[1]
    storey_total = review_counts(building, storey.id)[1]
    assert total == len(building.walls) + len(building.openings) + len(building.slabs) + len(building.spaces)
    assert window.review.counter_label.text() == f"0 of {total} reviewed (this storey 0 of {storey_total})"
    window.plan_view.zoom_to_extent()
    qtbot.wait(50)
    range_before = window.plan_view.getViewBox().viewRange()
    _drag(window.plan_view, lo, hi, Qt.ShiftModifier)
    assert set(window.selection) == expected                   # every wall and opening of the storey
    assert window.plan_view.getViewBox().viewRange() == range_before          # a box, not a pan
    assert window.plan_view.selected_ids == expected
    assert len(window.tree.selected_ids()) == len(expected)
    save_shot(window.plan_view, "14_box_selected")
    # Ctrl+click takes one wall out of the selection, and puts it back
    wall = max(walls, key=lambda w: w.length)
    free = next(u for u in np.linspace(0.05, 0.95, 37) * wall.length
                if not any(o.u_start_m - 0.1 <= u <= o.u_start_m + o.width_m + 0.1
                           for o in building.openings_of(wall.id)))
    pos = _world_to_port(window.plan_view, np.asarray(wall.start) + wall.direction * free)
    qtbot.mouseClick(window.plan_view.viewport(), Qt.LeftButton, Qt.ControlModifier, pos)
    assert wall.id not in window.selection and len(window.selection) == len(expected) - 1
    qtbot.mouseClick(window.plan_view.viewport(), Qt.LeftButton, Qt.ControlModifier, pos)
    assert set(window.selection) == expected
    window.activateWindow()
    window.plan_view.setFocus()
    started = time.perf_counter()
    qtbot.keyClick(window.plan_view, Qt.Key_A)
    seconds = time.perf_counter() - started
    assert all(building.element(i).status == "accepted" for i in expected)
    assert window.review.counter_label.text() == (f"{len(expected)} of {total} reviewed "
                                                 f"(this storey {len(expected)} of {storey_total})")
    window.undo_stack.undo()                                   # one step undoes the whole batch
    assert all(building.element(i).status == "proposed" for i in expected)
    assert window.review.counter_label.text().startswith(f"0 of {total}")
    print(f"\naccept {len(expected)} selected: {seconds * 1000:.0f} ms")


def test_accept_the_rest_of_a_storey_and_review_several_rows_of_the_tree(qtbot, review):
    from cloud2ifc.engine.edits import review_counts, storey_element_ids
    window = review
    building = window.project.building
    storey = building.storeys[0]
    walls = building.walls_of(storey.id)
    window.select_element(walls[0].id)
    window.actionReject.trigger()
    window.activateWindow()
    window.plan_view.setFocus()
    qtbot.keyClick(window.plan_view, Qt.Key_A, Qt.ShiftModifier)
    ids = storey_element_ids(building, storey.id)
    assert building.wall(walls[0].id).status == "rejected"                  # reviewed already: kept
    assert all(building.element(i).status == "accepted" for i in ids if i != walls[0].id)
    assert review_counts(building, storey.id) == (len(ids), len(ids))
    assert f"(this storey {len(ids)} of {len(ids)})" in window.review.counter_label.text()
    other = building.walls_of(building.storeys[1].id)[:3]
    window.set_current_storey(1)
    tree = window.tree
    first = tree.item_for(other[0].id)
    tree.scrollToItem(first)
    qtbot.mouseClick(tree.viewport(), Qt.LeftButton, pos=tree.visualItemRect(first).center())
    for wall in other[1:]:
        item = tree.item_for(wall.id)
        tree.scrollToItem(item)
        qtbot.mouseClick(tree.viewport(), Qt.LeftButton, Qt.ControlModifier, tree.visualItemRect(item).center())
    assert set(window.selection) == {w.id for w in other}
    window.actionReject.trigger()
    assert [building.wall(w.id).status for w in other] == ["rejected"] * 3
    window.undo_stack.undo()
    assert [building.wall(w.id).status for w in other] == ["proposed"] * 3


def _with_junk(state):
    """A copy of the demo's result with a 0.4 m stub and a duplicate 0.1 m off a wall, on storey 0."""
    state = fresh_copy(state)
    building = state.building
    wall = max(building.walls_of(building.storeys[0].id), key=lambda w: w.length)
    offset = wall.normal * (wall.thickness + 0.1)
    mid = (np.asarray(wall.start) + wall.end) / 2 - wall.normal * 1.5
    building.walls += [
        dataclasses.replace(wall, id="W0-stub", start=list(mid), end=list(mid + wall.direction * 0.4)),
        dataclasses.replace(wall, id="W0-dup", start=list(np.asarray(wall.start) + offset),
                            end=list(np.asarray(wall.end) + offset), point_support=wall.point_support // 4)]
    return state, wall


def test_to_check_filter_lists_what_the_model_checks_flag_with_a_legend(qtbot, window, reference_state, demo_run):
    from cloud2ifc.engine.checks import check_model
    from cloud2ifc.gui.panels.building_tree import ID_ROLE, TO_CHECK_MARK
    assert "model checks: nothing to check (17 walls checked)" in demo_run["log"]
    state, wall = _with_junk(reference_state)
    window.show_state(state)
    flagged = {i for f in check_model(window.project.building).findings for i in f.element_ids}
    assert {"W0-stub", "W0-dup", wall.id} <= flagged
    assert window.plan_view.to_check == flagged
    assert window.tree.item_for("W0-stub").text(0).startswith(TO_CHECK_MARK)
    assert "is 0.40 m long" in window.tree.item_for("W0-stub").toolTip(0)
    window.review.to_check_box.setChecked(True)

    def listed():
        out, stack = set(), [window.tree.topLevelItem(i) for i in range(window.tree.topLevelItemCount())]
        while stack:
            item = stack.pop()
            key = item.data(0, ID_ROLE)
            if key and not key.startswith("#") and item.parent() is not None and item.parent().data(0, ID_ROLE) \
                    not in (None, "#storeys"):
                out.add(key)
            stack.extend(item.child(i) for i in range(item.childCount()))
        return out
    assert listed() == flagged
    # the legend names the kinds, the review states and "to check"
    entries = window.plan_view.legend_entries()
    assert {"exterior wall", "interior wall", "door", "window", "proposed", "accepted", "rejected (crossed)",
            "to check"} <= set(entries)
    assert window.plan_view.legend.isVisible()
    save_shot(window, "15_to_check")
    window.activateWindow()
    window.plan_view.setFocus()
    qtbot.keyClick(window.plan_view, Qt.Key_L)
    assert not window.plan_view.legend.isVisible()
    qtbot.keyClick(window.plan_view, Qt.Key_L)
    window.review.to_check_box.setChecked(False)
    assert "W0-stub" in listed() and len(listed()) > len(flagged)


def _pixels_of_colour(qtbot, widget, colour, tolerance: int) -> int:
    """How many of every other pixel (in x and y) of `widget` as shown are within `tolerance` (sum
    of the RGB differences) of `colour`."""
    from PySide6.QtGui import QColor
    qtbot.wait(50)
    image = widget.grab().toImage()
    pixels = np.array([[QColor(image.pixel(x, y)).getRgb()[:3] for x in range(0, image.width(), 2)]
                       for y in range(0, image.height(), 2)])
    return int((np.abs(pixels - [colour.red(), colour.green(), colour.blue()]).sum(axis=2) < tolerance).sum())


def test_a_rejected_stub_is_drawn_clearly(qtbot, review):
    from cloud2ifc.gui.views import style
    window = review
    state, _ = _with_junk(window.project.state)
    window.show_state(state)
    window.plan_view.zoom_to_element("W0-stub", margin_m=1.0)

    def rejected_pixels() -> int:
        return _pixels_of_colour(qtbot, window.plan_view, style.STATUS_COLOURS["rejected"], 40)
    before = rejected_pixels()
    window.select_element("W0-stub")
    window.actionReject.trigger()
    window.select_element("")
    window.plan_view.zoom_to_element("W0-stub", margin_m=1.0)
    after = rejected_pixels()
    save_shot(window.plan_view, "16_rejected_stub")
    assert after - before >= 20, f"the rejected stub is not drawn in the rejected colour ({before} -> {after})"


def test_storey_zoom_and_layout_come_back_when_a_project_is_reopened(qtbot, review, tmp_path):
    from PySide6.QtCore import QRectF
    window = review
    path = tmp_path / "view.c2i"
    assert window.save_project(str(path))
    window.set_current_storey(1)
    wall = window.project.building.walls_of(window.project.building.storeys[1].id)[0]
    window.plan_view.zoom_to_element(wall.id, margin_m=0.5)
    window.resizeDocks([window.tree_dock], [420], Qt.Horizontal)
    qtbot.wait(50)
    view_range = window.plan_view.getViewBox().viewRange()
    tree_width, geometry = window.tree_dock.width(), window.geometry()
    window.close()
    again = _new_window(tmp_path / "settings.ini")
    qtbot.addWidget(again)
    again.show()
    qtbot.waitExposed(again)
    assert again.tree_dock.width() == tree_width and again.geometry().size() == geometry.size()
    assert again.open_project(str(path))
    assert again.current_storey_index() == 1
    qtbot.wait(50)
    got = again.plan_view.getViewBox().viewRange()
    # the same part of the plan (the aspect lock may widen one axis to the new pane)
    shown = QRectF(got[0][0], got[1][0], got[0][1] - got[0][0], got[1][1] - got[1][0])
    for x, y in ((view_range[0][0] + view_range[0][1]) / 2, (view_range[1][0] + view_range[1][1]) / 2), \
            tuple(wall.start), tuple(wall.end):
        assert shown.contains(QPointF(x, y))
    w0, h0 = view_range[0][1] - view_range[0][0], view_range[1][1] - view_range[1][0]
    assert min(abs(shown.width() - w0) / w0, abs(shown.height() - h0) / h0) < 0.05, (shown, view_range)
    assert shown.width() < 1.5 * w0 and shown.height() < 1.5 * h0


def test_export_puts_the_file_in_place_before_validating_it_and_reports_both(qtbot, review, tmp_path):
    window = review
    path = tmp_path / "first.ifc"
    seen = []
    window.exportWritten.connect(lambda p: seen.append((os.path.isfile(p), window.last_message.text(),
                                                        window.worker is not None)))
    status, seconds = run_and_wait(qtbot, window, lambda: window.export_ifc(path), signal=window.exportFinished)
    assert status == "finished", window.log_panel.text()
    in_place, text, validating = seen[0]
    assert in_place and validating and "Validation: running" in text and "Level 0:" in text
    assert "Validation: valid" in window.last_message.text()
    assert "IFC validation of" in window.log_panel.text()
    first = window.timings["export"]
    # the second export finds the export process warm (ifcopenshell imported, the rules compiled)
    status, _ = run_and_wait(qtbot, window, lambda: window.export_ifc(tmp_path / "second.ifc"),
                             signal=window.exportFinished)
    assert status == "finished"
    print(f"\ndemo export, file in place: first {first:.1f} s, second {window.timings['export']:.1f} s; "
          f"validation {window.last_export['validate_s']:.1f} s")
    assert window.timings["export"] < seconds


# -- drafting (issue 16) -----------------------------------------------------------------------
def test_drawing_a_wall_snaps_to_wall_ends_and_faces_and_takes_a_typed_length(qtbot, review):
    window = review
    building = window.project.building
    view = window.plan_view
    wall = max(building.walls_of(building.storeys[0].id), key=lambda w: w.length)
    window.select_element(wall.id)
    window.actionZoomSelected.trigger()
    qtbot.wait(50)
    window.activateWindow()
    view.setFocus()
    qtbot.keyClick(view, Qt.Key_W)
    assert "first end" in window.stage_label.text()
    pixel = abs(view.getViewBox().viewPixelSize()[0])
    near_start = np.asarray(wall.start) + np.array([4, -3]) * pixel           # 5 pixels off the wall's end
    pos = _world_to_port(view, near_start)
    qtbot.wait(30)                 # pyqtgraph drops mouse moves closer than 10 ms apart
    qtbot.mouseMove(view.viewport(), pos)
    assert "[end]" in window.stage_label.text()
    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=pos)
    assert view._first_click == pytest.approx(tuple(wall.start), abs=1e-9)
    qtbot.wait(30)                 # pyqtgraph drops mouse moves closer than 10 ms apart
    qtbot.mouseMove(view.viewport(), _world_to_port(view, np.asarray(wall.start) + [0.7, 2.0]))
    assert " m at " in window.stage_label.text()
    before = {w.id for w in building.walls}
    qtbot.keyClicks(view, "3,5<90")
    assert "typed: 3,5<90" in window.stage_label.text()
    qtbot.keyClick(view, Qt.Key_Return)
    (new,) = [w for w in building.walls if w.id not in before]
    assert new.start == pytest.approx(list(wall.start), abs=1e-9)
    assert new.end == pytest.approx([wall.start[0], wall.start[1] + 3.5], abs=1e-9)
    # a point clicked 3 pixels off a wall's face lands on the face
    window.actionAddWall.setChecked(True)
    u = 0.37 * wall.length
    face = np.asarray(wall.start) + wall.direction * u + wall.normal * wall.thickness / 2
    pos = _world_to_port(view, face + wall.normal * 3 * pixel)
    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=pos)
    first = np.asarray(view._first_click)
    assert abs(float((first - wall.start) @ wall.normal)) == pytest.approx(wall.thickness / 2, abs=1e-6)
    assert float((first - wall.start) @ wall.direction) == pytest.approx(u, abs=5 * pixel)
    qtbot.keyClick(view, Qt.Key_Escape)
    assert not view.add_wall_mode and "Click selects" in window.stage_label.text()


def test_dragging_a_wall_end_moves_the_ends_joined_to_it(qtbot, review):
    from cloud2ifc.gui.drafting import joined_ends
    window = review
    building = window.project.building
    walls = building.walls_of(building.storeys[0].id)
    wall, which, joined = min(((w, end, joined_ends(walls, w.id, end)) for w in walls for end in ("start", "end")
                               if joined_ends(walls, w.id, end)), key=lambda t: t[0].length)
    window.select_element(wall.id)
    window.plan_view.zoom_to_element(wall.id)
    qtbot.wait(200)
    corner = np.asarray(getattr(wall, which), float)
    outwards = wall.direction * (1 if which == "end" else -1)
    target = corner - 0.3 * wall.length * outwards + 0.45 * wall.normal
    # where the plan's snapping puts a point dropped there (it may square the wall up again)
    expected, _ = window.plan_view.snap(*target, anchor=getattr(wall, "end" if which == "start" else "start"),
                                        exclude=(wall.id,))
    _drag(window.plan_view, corner, target, Qt.NoModifier)
    moved = np.asarray(getattr(wall, which))
    assert np.hypot(*(moved - expected)) < 0.02 and np.hypot(*(moved - corner)) > 0.2, (moved, expected, corner)
    for other_id, end in joined:
        assert getattr(building.wall(other_id), end) == pytest.approx(list(moved), abs=1e-9)
    assert "joined" in window.stage_label.text()
    window.undo_stack.undo()                            # one step puts the joint back
    assert getattr(wall, which) == pytest.approx(list(corner), abs=1e-9)
    for other_id, end in joined:
        assert getattr(building.wall(other_id), end) == pytest.approx(list(corner), abs=0.051)


def test_snapping_and_typed_lengths_by_themselves():
    from cloud2ifc.engine.model import Wall
    from cloud2ifc.gui.drafting import parse_length_angle, snap_point
    walls = [Wall(id="a", start=[0.0, 0.0], end=[5.0, 0.0], thickness=0.2),
             Wall(id="b", start=[5.0, 0.0], end=[5.0, 4.0], thickness=0.2)]
    assert snap_point(walls, (5.03, 0.02), 0.05) == (pytest.approx([5.0, 0.0]), "end")
    assert snap_point(walls, (2.0, 0.13), 0.05) == (pytest.approx([2.0, 0.1]), "face")
    assert snap_point(walls, (2.0, 0.02), 0.05) == (pytest.approx([2.0, 0.0]), "axis")
    point, kind = snap_point(walls, (1.0, 3.1), 0.05, anchor=(1.0, 1.0))          # 0 deg off square: parallel
    assert kind == "parallel" and point == pytest.approx([1.0, 3.1])
    point, kind = snap_point(walls, (1.1, 3.0), 0.05, anchor=(1.0, 1.0))          # 2.9 deg off: made square
    assert kind == "parallel" and point[0] == pytest.approx(1.0)
    assert snap_point(walls, (2.0, 2.0), 0.05, anchor=(1.0, 1.0))[1] == ""        # 45 deg: left alone
    assert snap_point(walls, (5.03, 0.02), 0.05, exclude=("a", "b"))[1] == ""
    assert parse_length_angle("3,20") == (3.2, None) and parse_length_angle("2.5<90") == (2.5, 90.0)
    assert parse_length_angle("4 -45") == (4.0, -45.0)
    for bad in ("", "abc", "0", "3<<9"):
        with pytest.raises(ValueError):
            parse_length_angle(bad)


def _t_junction(building):
    """The longest wall with another wall's end on its body (a T-junction): (wall, its T ends)."""
    from cloud2ifc.gui.drafting import t_junction_ends
    found = [(w, t_junction_ends(building.walls_of(w.storey_id), w.id)) for w in building.walls]
    return max(((w, tees) for w, tees in found if tees), key=lambda pair: pair[0].length)


def _type(qtbot, view, text: str) -> None:
    for char in text:                  # keyClicks sends "<" without its Shift on some platforms
        qtbot.keyClick(view, char)


def test_a_wall_moved_by_a_typed_distance_keeps_its_t_junctions_on_its_face(qtbot, review):
    window = review
    building = window.project.building
    view = window.plan_view
    wall, tees = _t_junction(building)
    before = {w.id: (list(w.start), list(w.end)) for w in building.walls}
    window.select_element(wall.id)
    window.actionZoomSelected.trigger()
    window.activateWindow()
    view.setFocus()
    qtbot.keyClick(view, Qt.Key_G)
    assert window.actionMoveWall.isChecked() and f"Move {wall.id}: click one of its ends" in window.stage_label.text()
    angle = float(np.degrees(np.arctan2(wall.normal[1], wall.normal[0])))
    angle = round(angle, 3)
    text = f"0,25<{angle:.3f}".replace(".", ",")
    _type(qtbot, view, text)
    assert f"typed: {text}" in window.stage_label.text()
    qtbot.keyClick(view, Qt.Key_Return)
    step = 0.25 * np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    moved = building.wall(wall.id)
    assert moved.start == pytest.approx(list(np.add(before[wall.id][0], step)), abs=1e-9)
    assert moved.end == pytest.approx(list(np.add(before[wall.id][1], step)), abs=1e-9)
    for other_id, end, offset in tees:                    # each T end is on the same face of the moved wall
        other = building.wall(other_id)
        p = np.asarray(getattr(other, end))
        assert float((p - moved.start) @ moved.normal) == pytest.approx(offset, abs=1e-6)
        fixed = "end" if end == "start" else "start"
        assert getattr(other, fixed) == pytest.approx(before[other_id][0 if fixed == "start" else 1], abs=1e-12)
        old = np.subtract(*before[other_id][::-1])
        new = np.subtract(other.end, other.start)
        assert abs(old[0] * new[1] - old[1] * new[0]) / np.hypot(*old) < 1e-6      # still the same direction
        assert np.hypot(*(p - before[other_id][0 if end == "start" else 1])) == pytest.approx(0.25, abs=0.02)
    assert not window.actionMoveWall.isChecked() and "joined" in window.stage_label.text()
    save_shot(view, "17_moved_wall_t_junctions")
    window.undo_stack.undo()                              # one step puts the wall and its T ends back
    assert {w.id: (list(w.start), list(w.end)) for w in building.walls} == before


def test_a_wall_end_moved_by_a_typed_distance_takes_its_corner_along(qtbot, review):
    from cloud2ifc.gui.drafting import joined_ends
    window = review
    building = window.project.building
    view = window.plan_view
    walls = building.walls_of(building.storeys[0].id)
    wall, which, joined = max(((w, end, joined_ends(walls, w.id, end)) for w in walls for end in ("start", "end")
                               if joined_ends(walls, w.id, end)), key=lambda t: t[0].length)
    corner = np.asarray(getattr(wall, which), float)
    window.select_element(wall.id)
    window.plan_view.zoom_to_element(wall.id)
    qtbot.wait(50)
    window.activateWindow()
    view.setFocus()
    window.actionMoveWall.trigger()
    pixel = abs(view.getViewBox().viewPixelSize()[0])
    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=_world_to_port(view, corner + [3 * pixel, 2 * pixel]))
    assert f"Move the {which} of {wall.id}" in window.stage_label.text()
    outwards = wall.direction * (1 if which == "end" else -1)
    angle = round(float(np.degrees(np.arctan2(outwards[1], outwards[0]))), 4)
    _type(qtbot, view, f"0.4<{angle:.4f}")
    qtbot.keyClick(view, Qt.Key_Return)
    moved = np.asarray(getattr(wall, which))
    assert np.hypot(*(moved - corner - 0.4 * outwards)) < 1e-5
    for other_id, end in joined:
        assert getattr(building.wall(other_id), end) == pytest.approx(list(moved), abs=1e-9)
    window.undo_stack.undo()
    assert getattr(wall, which) == pytest.approx(list(corner), abs=1e-9)
    # without a wall selected the tool says what it needs
    window.select_element("")
    window.actionMoveWall.trigger()
    assert not window.actionMoveWall.isChecked() and "select a wall first" in window.stage_label.text()


def test_the_legend_explains_colour_by_confidence(qtbot, review):
    window = review
    view = window.plan_view
    assert "exterior wall" in view.legend_entries()
    window.activateWindow()
    view.setFocus()
    qtbot.keyClick(view, Qt.Key_C)
    entries = view.legend_entries()
    assert entries[:5] == ["confidence 1.00 (high)", "confidence 0.75", "confidence 0.50", "confidence 0.25",
                           "confidence 0.00 (low)"]
    assert "exterior wall" not in entries and "to check" in entries
    qtbot.wait(50)
    save_shot(view, "18_confidence_legend")
    qtbot.keyClick(view, Qt.Key_C)
    assert "exterior wall" in view.legend_entries() and "confidence 0.50" not in view.legend_entries()


def test_an_edit_checks_only_its_storey_again(qtbot, review, monkeypatch):
    import cloud2ifc.gui.review as review_module
    window = review
    building = window.project.building
    calls = []
    real = review_module.check_model
    monkeypatch.setattr(review_module, "check_model", lambda b, storey_ids=None: (calls.append(list(storey_ids)),
                                                                                  real(b, storey_ids))[1])
    wall = building.walls_of(building.storeys[1].id)[0]
    window.select_element(wall.id)
    window.actionReject.trigger()
    assert calls == [[building.storeys[1].id]]
    assert window.review.report.walls_checked == len(building.walls) - 1
    window.actionAccept.trigger()                       # back from rejected: its storey again
    window.undo_stack.undo()
    window.undo_stack.undo()
    assert calls == [[building.storeys[1].id]] * 4 and wall.status == "proposed"
    calls.clear()
    window.set_selected_status("accepted")              # the checks see no difference: nothing re-runs
    assert calls == [] and wall.status == "accepted"
    assert window.review.report.walls_checked == len(building.walls)


def test_a_selected_room_and_slab_are_drawn_selected(qtbot, review):
    from cloud2ifc.gui.views import style
    window = review
    building = window.project.building
    storey = building.storeys[0]
    room = max(building.spaces_of(storey.id), key=lambda s: s.area_m2)
    floor = next(s for s in building.slabs if s.storey_id == storey.id and s.kind != "roof")
    window.plan_view.zoom_to_extent()

    def selected_pixels() -> int:
        return _pixels_of_colour(qtbot, window.plan_view, style.KIND_COLOURS["selected"], 60)
    window.select_element("")
    nothing = selected_pixels()
    window.select_element(room.id)
    one_room = selected_pixels()
    save_shot(window.plan_view, "19_selected_room")
    window.review.select([room.id, floor.id])
    room_and_floor = selected_pixels()
    assert one_room - nothing > 100 and room_and_floor - one_room > 100, (nothing, one_room, room_and_floor)


def test_image_pyramid_halves_by_the_brightest_cell_and_keeps_the_extent():
    from cloud2ifc.gui.views.style import image_pyramid
    image = np.zeros((1001, 700), np.uint8)
    image[:, 333] = 200                         # a wall one cell thick
    image[1000, 0] = 7                          # the odd last row's cell
    levels = image_pyramid(image.T, smallest_px=130)       # as the plan shows it, transposed
    assert [lv.shape for lv in levels] == [(700, 1001), (350, 501), (175, 251), (88, 126)]
    for k, level in enumerate(levels):
        assert (level[333 >> k, :] == 200).all() and level.max() == 200     # the line is never averaged away
        assert level[0, -1] == 7                                             # nor the odd side's last cell


def _wait_drawn_ahead(qtbot, window):
    qtbot.waitUntil(lambda: not window._prepare_timer.isActive(), timeout=60_000)


def test_storeys_are_drawn_ahead_so_a_first_step_adds_nothing_to_the_plan(qtbot, review):
    window = review
    _wait_drawn_ahead(qtbot, window)
    scene = window.plan_view.scene()
    items = len(scene.items())
    window.next_storey()
    storey = window.current_storey()
    assert len(scene.items()) == items, "the step drew the storey (it was not drawn ahead)"
    labels = window.plan_view.labels()
    walls = window.project.building.walls_of(storey.id)
    assert walls and {w.id for w in walls} <= set(labels)
    assert not {w.id for w in window.project.building.walls_of(window.project.building.storeys[0].id)} & set(labels)
    assert window.timings["storey step"] < 0.2
    save_shot(window.plan_view, "20_second_storey_drawn_ahead")


def test_a_large_plan_is_shown_at_the_screen_resolution_without_losing_thin_walls(qtbot, window, reference_state):
    """A plan of 67 M cells (a large building's storey at 2.5 mm): the image item holds a level of the
    pyramid about the screen's size, not the whole plan (which pyqtgraph would average down at every
    paint); the walls still lie on its bright lines."""
    from cloud2ifc.engine.core.rasters import Grid, PlanRaster
    state = fresh_copy(reference_state)
    storey = state.building.storeys[0]
    small = state.products["plan_rasters"][storey.id]
    k = max(1, int(np.ceil(np.sqrt(67e6 / small.density.size))))
    grid = Grid(small.grid.x0, small.grid.y0, small.grid.cell_m / k, small.grid.rows * k, small.grid.cols * k)
    big = PlanRaster(storey.id, grid, np.kron(small.density, np.ones((k, k), small.density.dtype)),
                     np.kron(small.mask, np.ones((k, k), small.mask.dtype)))
    state.products["plan_rasters"] = {**state.products["plan_rasters"], storey.id: big}
    window.show_state(state)
    qtbot.wait(50)
    view = window.plan_view
    shown = view._image.image
    pixels = view.viewport().width() * view.viewport().height()
    assert big.density.size > 50 * pixels
    assert pixels / 4 <= shown.size <= 4 * pixels, (shown.shape, view.viewport().size())
    t0 = time.perf_counter()
    view.grab()
    painted = time.perf_counter() - t0
    density = shown.astype(np.float32)
    on = []
    for wall in window.project.building.walls_of(storey.id):
        for side in (-1, 1):
            face = (np.asarray(wall.start) + wall.end) / 2 + side * wall.normal * wall.thickness / 2
            local = view._image.mapFromView(QPointF(*face))
            i, j = int(local.x()), int(local.y())
            on.append(density[max(i - 2, 0):i + 3, max(j - 2, 0):j + 3].max())
    assert np.median(on) > 100, np.median(on)
    view.zoom_to_element(wall.id)             # zoomed in: a finer level
    qtbot.wait(20)
    assert view._image.image.size > shown.size
    print(f"\nplan {big.density.shape} shown as {shown.shape}; painted in {painted * 1000:.0f} ms")
    save_shot(view, "21_large_plan")


def test_plan_labels_tell_wall_ids_from_window_tags(review):
    """Wall ids ("W0-2") and window tags once both began with W and read alike."""
    window = review
    building, storey = window.project.building, window.current_storey()
    labels = window.plan_view.labels()
    walls = {w.id for w in building.walls_of(storey.id)}
    openings = [o for w in building.walls_of(storey.id) for o in building.openings_of(w.id)]
    tags = [t for t in labels if t not in walls and not t.endswith(" m²") and t not in {s.name for s in building.spaces}]
    assert len(tags) == len(openings) and walls <= set(labels)
    assert all(t.startswith("D ") or t.startswith("Win ") for t in tags), tags
    assert sorted(t.startswith("D ") for t in tags) == sorted(o.kind == "door" for o in openings)


def test_the_ifc_library_is_loaded_with_the_window_not_when_the_first_result_shows(tmp_path):
    """The model checks of a shown result need the IFC package; loading it then stalled the window
    for 0.4-2 s just as the first result appeared (a fresh process: this one has loaded it already)."""
    import subprocess
    import sys
    code = ("import os, sys; os.environ['QT_QPA_PLATFORM'] = 'offscreen'\n"
            "from PySide6.QtCore import QSettings\n"
            "from cloud2ifc.gui.app import create_main_window\n"
            f"window = create_main_window(QSettings({str(tmp_path / 's.ini')!r}, QSettings.IniFormat))\n"
            "print('ifcopenshell' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip().splitlines()[-1] == "True", out.stdout + out.stderr


@pytest.mark.parametrize("size", [(1366, 768), (960, 700)], ids=["laptop", "half_screen"])
def test_the_legend_covers_none_of_the_building(qtbot, review, size):
    window = review
    window.resize(*size)
    qtbot.wait(50)
    window.plan_view.zoom_to_extent()
    view, legend = window.plan_view, window.plan_view.legend
    box = view.getViewBox()
    walls = window.project.building.walls_of(window.current_storey().id)
    corners = np.vstack([np.array([w.start, w.end]) for w in walls])
    on_screen = [box.mapViewToScene(QPointF(*p)) for p in corners]
    legend_rect = legend.mapRectToScene(legend.boundingRect())
    assert legend.isVisible() and not any(legend_rect.contains(p) for p in on_screen)
    assert min(p.x() for p in on_screen) > legend_rect.right()
    save_shot(window, f"22_legend_beside_the_building_{size[0]}x{size[1]}")

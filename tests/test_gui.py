"""The desktop app driven like a user would (pytest-qt, offscreen).

The scan is the bundled demo (resources/demo/demo_scan.laz) when it exists, else a small simulated
two-storey scan written as LAZ. Stages of the engine that are not built yet are stood in for by the
simulator's truth (marked in each test that needs it), so the window is tested either way; once
the engine is complete every test runs on real detections.

Screenshots: set CLOUD2IFC_SCREENSHOTS=/some/folder to keep PNGs of the window, plan and elevation.
"""
from __future__ import annotations

import copy
import dataclasses
import os
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, Qt  # noqa: E402

from engine import RESOURCES, pipeline  # noqa: E402
from engine.params import Params  # noqa: E402
from engine.rasters import ElevationRaster, Grid, PlanRaster  # noqa: E402

DEMO_SCAN = RESOURCES / "demo" / "demo_scan.laz"
RUN_TIMEOUT_MS = 240_000


def stage_built(stage: str) -> bool:
    return "_not_built" not in pipeline._STAGE_FUNCTIONS[stage].__qualname__


ENGINE_COMPLETE = all(stage_built(s) for s in pipeline.STAGES if s != "spaces")


# -- test data --------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def scan_and_truth(tmp_path_factory):
    """(scan path, truth Building or None)."""
    if DEMO_SCAN.is_file():
        truth_file = DEMO_SCAN.with_name("demo_truth.json")
        from engine.model import Building
        truth = Building.from_json(truth_file.read_text()) if truth_file.is_file() else None
        return str(DEMO_SCAN), truth
    from engine.io.las import write_las
    from engine.synthetic import BuildingSpec, ScanSpec, simulate
    cloud, truth = simulate(BuildingSpec(storeys=2, seed=1, length_range_m=(7, 8), depth_range_m=(6, 7)),
                            ScanSpec(angular_step_deg=1.0))
    path = tmp_path_factory.mktemp("scan") / "small_scan.laz"
    write_las(path, cloud)
    return str(path), truth


@pytest.fixture(scope="session")
def reference_state(scan_and_truth):
    """One pipeline run on the scan, outside the GUI; missing engine stages filled from the truth."""
    path, truth = scan_and_truth
    state = pipeline.run(path, Params())
    if not state.building.walls and truth is not None:
        fill_from_truth(state, truth)
    return state


def fresh_copy(state):
    """A copy a test may edit (the point cloud is shared: nothing changes it)."""
    return dataclasses.replace(state, building=copy.deepcopy(state.building), diagnostics=dict(state.diagnostics),
                               timings=dict(state.timings), completed=list(state.completed))


def fill_from_truth(state, truth) -> None:
    """Stand-in for stages not built yet: the truth elements and rasters drawn from their geometry."""
    building = state.building
    for name in ("storeys", "slabs", "walls", "openings", "spaces"):
        if not getattr(building, name):
            setattr(building, name, copy.deepcopy(getattr(truth, name)))
    rng = np.random.default_rng(0)
    for i, wall in enumerate(building.walls):
        wall.confidence = float(0.3 + 0.7 * ((i * 37) % 10) / 10)
        wall.point_support = int(wall.length * 4000)
    if not isinstance(state.diagnostics.get("plan"), dict) or "skipped" in state.diagnostics["plan"]:
        state.diagnostics["plan"] = {s.id: _plan_raster(building, s, rng) for s in building.storeys}
    if not isinstance(state.diagnostics.get("elevation"), dict) or "skipped" in state.diagnostics["elevation"]:
        state.diagnostics["elevation"] = {w.id: _elevation_raster(building, w, rng) for w in building.walls}
    if not isinstance(state.diagnostics.get("slabs"), dict) or "z_hist_counts" not in state.diagnostics["slabs"]:
        z0, dz = -1.0, 0.01
        z = z0 + dz * (np.arange(int((max(s.top_z for s in building.slabs) + 1 - z0) / dz)) + 0.5)
        counts = np.full(len(z), 200.0)
        for slab in building.slabs:
            counts += 20000 * np.exp(-0.5 * ((z - slab.top_z) / 0.01) ** 2)
            counts += 9000 * np.exp(-0.5 * ((z - slab.bottom_z) / 0.01) ** 2)
        state.diagnostics["slabs"] = {"z_hist_counts": rng.poisson(counts), "z_hist_z0_m": z0, "z_bin_m": dz,
                                      "threshold": 5000.0,
                                      "surfaces": [{"z": s.top_z} for s in building.slabs]}
    for stage in pipeline.STAGES:
        if stage not in state.completed:
            state.completed.append(stage)


def _plan_raster(building, storey, rng) -> PlanRaster:
    from skimage.draw import polygon
    from gui.views.plan_view import opening_span, wall_outline
    walls = building.walls_of(storey.id)
    ends = np.array([p for w in walls for p in (w.start, w.end)])
    grid = Grid.covering(*(ends.min(axis=0) - 0.5), *(ends.max(axis=0) + 0.5), 0.03)
    density = np.zeros((grid.rows, grid.cols))
    for wall in walls:
        corners = (wall_outline(wall) - [grid.x0, grid.y0]) / grid.cell_m
        rr, cc = polygon(corners[:, 1], corners[:, 0], density.shape)
        density[rr, cc] += rng.poisson(60, len(rr))
        for opening in building.openings_of(wall.id):
            a, b = opening_span(wall, opening)
            n = wall.normal * wall.thickness
            box = (np.array([a + n, b + n, b - n, a - n]) - [grid.x0, grid.y0]) / grid.cell_m
            rr, cc = polygon(box[:, 1], box[:, 0], density.shape)
            density[rr, cc] *= 0.05 if opening.kind == "door" else 0.4
    return PlanRaster(storey.id, grid, density, density > 20, threshold=20.0)


def _elevation_raster(building, wall, rng) -> ElevationRaster:
    grid = Grid(0.0, 0.0, 0.04, int(np.ceil(wall.height / 0.04)), int(np.ceil(wall.length / 0.04)))
    u = (np.arange(grid.cols) + 0.5) * grid.cell_m
    z = (np.arange(grid.rows) + 0.5) * grid.cell_m
    expected = np.full((grid.rows, grid.cols), 40.0)
    for opening in building.openings_of(wall.id):
        inside = ((u >= opening.u_start_m) & (u <= opening.u_start_m + opening.width_m))[None, :] & \
                 ((z >= opening.sill_m) & (z <= opening.sill_m + opening.height_m))[:, None]
        expected[inside] = 0.5
    left, right = rng.poisson(expected), rng.poisson(expected * 0.7)
    both = left + right
    return ElevationRaster(wall.id, grid, {"left": left, "right": right, "inside": np.zeros_like(left)},
                           both.sum(axis=0), both.sum(axis=1),
                           extra={"u_threshold": float(0.15 * np.median(both.sum(axis=0)))})


# -- the window -------------------------------------------------------------------------------
@pytest.fixture
def window(qtbot, tmp_path):
    from gui.app import create_main_window
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
    win = create_main_window(settings)
    win._ask_save_changes = lambda: "discard"      # no modal question when the test closes it
    win.resize(1800, 1100)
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


def run_and_wait(qtbot, window, start) -> tuple[str, float]:
    started = time.perf_counter()
    with qtbot.waitSignal(window.pipelineFinished, timeout=RUN_TIMEOUT_MS) as blocker:
        start()
    return blocker.args[0], time.perf_counter() - started


def wall_with_most_openings(building):
    return max(building.walls, key=lambda w: (len(building.openings_of(w.id)), w.length))


# -- tests ------------------------------------------------------------------------------------
def test_open_scan_runs_in_background_and_shows_the_first_storey(qtbot, window, scan_and_truth):
    path, _ = scan_and_truth
    repaints = []
    status, seconds = run_and_wait(qtbot, window, lambda: (window.open_path(path),
                                                            repaints.append(window.worker.isRunning())))
    assert status == "finished", window.log_panel.text()
    assert repaints == [True]                    # open_path returned while the worker was running
    building = window.project.building
    assert window.storey_combo.count() == len(building.storeys)
    assert window.current_storey_index() == 0
    assert "done" in window.log_panel.text()
    if ENGINE_COMPLETE:
        assert len(building.storeys) >= 2 and building.walls
        assert window.plan_view._image.isVisible()
    print(f"\nscan open to first plan view: {seconds:.2f} s ({path})")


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
    qtbot.keyClick(window.plan_view, Qt.Key_PageUp)
    assert window.current_storey_index() == n - 2
    qtbot.keyClick(window.plan_view, Qt.Key_PageDown)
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
    if isinstance(window.project.diagnostics.get("elevation"), dict) and \
            wall.id in window.project.diagnostics["elevation"]:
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
    building = window.project.building
    wall = wall_with_most_openings(building)
    window.select_element(wall.id)
    window.activateWindow()
    window.plan_view.setFocus()
    qtbot.keyClick(window.plan_view, Qt.Key_R)
    assert building.wall(wall.id).status == "rejected"
    assert window.tree.item_for(wall.id).text(1) == "rejected"
    window.actionUndo.trigger()
    assert building.wall(wall.id).status == "proposed"
    window.actionRedo.trigger()
    assert building.wall(wall.id).status == "rejected"
    assert window.windowTitle().split(" - ")[0].endswith("*")
    from gui.main_window import ProjectPropertiesDialog
    dialog = ProjectPropertiesDialog(window.project.params.project, window)
    dialog.editors["project_name"].setText("Survey of Demo House")
    dialog.editors["organisation"].setText("Example Surveys Ltd")
    assert dialog.apply()
    path = tmp_path / "model.ifc"
    summary = window.export_ifc(path)
    assert summary is not None and summary["errors"] == [], summary
    model = ifcopenshell.open(str(path))
    names = {w.Name for w in model.by_type("IfcWall")}
    assert wall.id not in names
    assert len(names) == len(building.walls) - 1
    exported_openings = len(model.by_type("IfcDoor")) + len(model.by_type("IfcWindow"))
    assert exported_openings == len(building.openings) - len(building.openings_of(wall.id))
    assert len(model.by_type("IfcBuildingStorey")) == len(building.storeys)
    assert model.by_type("IfcProject")[0].Name == "Survey of Demo House"
    assert "Example Surveys Ltd" in {o.Name for o in model.by_type("IfcOrganization")}
    assert window.last_message is not None and "model.ifc" in window.last_message.text()


def test_change_an_opening_param_reruns_only_openings_and_keeps_edits(qtbot, review, monkeypatch):
    window = review
    if not stage_built("openings"):
        truth_openings = copy.deepcopy(window.project.building.openings)

        def stand_in(state, params, ctx):           # the openings stage, until it is built
            state.building.openings = [copy.deepcopy(o) for o in truth_openings
                                       if o.width_m >= params.openings.min_width_m]
            state.diagnostics["openings"] = {}
        monkeypatch.setitem(pipeline._STAGE_FUNCTIONS, "openings", stand_in)
    building = window.project.building
    before = list(building.openings)
    assert before, "the scan has openings"
    rejected_wall = building.walls[0]
    window.select_element(rejected_wall.id)
    window.actionReject.trigger()
    plan_before = window.project.diagnostics.get("plan")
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
    assert window.project.diagnostics.get("plan") is plan_before          # earlier stages not re-run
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

    from gui.app import create_main_window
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
    plans, plans_back = window.project.diagnostics.get("plan"), other.project.diagnostics.get("plan")
    for storey_id, raster in plans.items():
        np.testing.assert_array_equal(plans_back[storey_id].density, raster.density)
    assert other.storey_combo.count() == window.storey_combo.count()
    assert other.tree.item_for(wall.id).text(1) == "rejected"


def test_cancel_a_run_keeps_the_window_usable(qtbot, window, scan_and_truth):
    path, _ = scan_and_truth
    status, seconds = run_and_wait(qtbot, window, lambda: (window.open_path(path), window.cancel_run()))
    assert status == "cancelled"
    assert window.project.building is None                 # no partial result
    assert "cancelled" in window.log_panel.text()
    assert window.actionOpenScan.isEnabled() and not window.actionCancel.isEnabled()
    assert not window.progress.isVisible()
    assert seconds < 10


def test_broken_file_shows_a_message_and_the_window_still_works(qtbot, window, tmp_path, reference_state):
    broken = tmp_path / "broken.laz"
    broken.write_bytes(b"LASF" + b"\x00" * 50)
    status, _ = run_and_wait(qtbot, window, lambda: window.open_path(str(broken)))
    assert status == "error"
    box = window.last_message
    assert box is not None and box.isVisible() and not box.isModal()
    assert "broken.laz" in box.text()
    assert "broken.laz" in window.log_panel.text()
    missing = tmp_path / "nothing_here.e57"
    status, _ = run_and_wait(qtbot, window, lambda: window.open_path(str(missing)))
    assert status == "error" and "nothing_here.e57" in window.last_message.text()
    window.show_state(fresh_copy(reference_state))
    window.next_storey()
    assert window.current_storey_index() == 1
    assert window.actionExportIfc.isEnabled()


def test_add_wall_by_two_clicks_and_delete_are_undoable(qtbot, review):
    window = review
    building = window.project.building
    n = len(building.walls)
    window.actionAddWall.setChecked(True)
    window.plan_view.wallDrawn.emit(1.0, 1.0, 3.0, 1.0)
    assert len(building.walls) == n + 1
    added = building.walls[-1]
    assert added.length == pytest.approx(2.0) and "thickness" in added.assumed
    assert window.selected_id == added.id
    window.actionDelete.trigger()
    assert len(building.walls) == n
    window.actionUndo.trigger()
    window.actionUndo.trigger()
    assert len(building.walls) == n
    # moving a wall end point by dragging its handle
    wall = building.walls_of(window.current_storey().id)[0]
    start = list(wall.start)
    window.plan_view.wallEndMoved.emit(wall.id, "start", start[0] + 0.1, start[1])
    assert wall.start[0] == pytest.approx(start[0] + 0.1)
    window.actionUndo.trigger()
    assert wall.start == pytest.approx(start)


def test_screenshots_of_plan_and_elevation(qtbot, review):
    window = review
    building = window.project.building
    wall = wall_with_most_openings(building)
    window.select_element(wall.id)
    window.plan_view.zoom_to_extent()
    qtbot.wait(200)
    shots = {"window": window.grab(), "plan": window.plan_view.grab(), "elevation": window.elevation_view.grab(),
             "zhistogram": window.histogram_view.grab()}
    for name, pixmap in shots.items():
        assert not pixmap.isNull() and pixmap.width() > 200
        image = pixmap.toImage()
        colours = {image.pixel(x, y) for x in range(0, image.width(), 17) for y in range(0, image.height(), 17)}
        assert len(colours) > 8, f"{name} looks blank"
    folder = os.environ.get("CLOUD2IFC_SCREENSHOTS")
    if folder:
        os.makedirs(folder, exist_ok=True)
        for name, pixmap in shots.items():
            assert pixmap.save(os.path.join(folder, f"gui_{name}.png"))
        window.actionShowMask.setChecked(True)
        window.actionColourConfidence.setChecked(True)
        qtbot.wait(100)
        window.plan_view.grab().save(os.path.join(folder, "gui_plan_mask_confidence.png"))

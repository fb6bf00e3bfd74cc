"""CI smoke test of the desktop app on a real display server: `python .ci/gui_smoke.py OUT_FOLDER`
under an X server (Xvfb) with QT_QPA_PLATFORM=xcb.

Runs the app's own entry point (`cloud2ifc --demo`: command line, platform check, QApplication,
main window, event loop), waits for the demo scan's run, steps up a storey, selects the wall with
most openings, saves a capture of the
whole X screen and of the window to OUT_FOLDER, closes the window and checks that the app ended
with exit code 0. Prints one line per step; exits 1 on the first failure.
"""
from __future__ import annotations

import os
import sys
import time

from cloud2ifc.gui import app

RUN_TIMEOUT_S = 300


def main(folder: str) -> int:
    os.makedirs(folder, exist_ok=True)
    failures: list[str] = []
    started = time.perf_counter()

    def fail(message: str, window=None) -> None:
        from PySide6.QtCore import QTimer
        from PySide6.QtWidgets import QApplication
        failures.append(message)
        print(f"FAIL: {message}", flush=True)
        if window is not None:           # closing cancels a run and waits for its thread
            window._ask_save_changes = lambda: "discard"
            window.close()
        # deferred: this may be called before the event loop runs
        QTimer.singleShot(0, lambda: QApplication.instance().exit(1))

    def drive(window) -> None:
        from PySide6.QtCore import QTimer
        from PySide6.QtGui import QGuiApplication
        platform = QGuiApplication.platformName()
        print(f"window shown on Qt platform {platform!r} after {time.perf_counter() - started:.1f} s", flush=True)
        if platform != "xcb":
            fail(f"the app runs on {platform!r}, not on the X server (xcb)", window)
            return
        QTimer.singleShot(RUN_TIMEOUT_S * 1000,
                          lambda: fail(f"the demo run did not end within {RUN_TIMEOUT_S} s", window))
        window.pipelineFinished.connect(lambda status: finished(window, status))

    def finished(window, status: str) -> None:
        from PySide6.QtCore import QTimer
        print(f"demo run {status} after {time.perf_counter() - started:.1f} s", flush=True)
        if status != "finished":
            fail(f"the demo run ended {status!r}: {window.log_panel.text()[-2000:]}", window)
            return
        n = len(window.project.building.storeys)
        window.actionNextStorey.trigger()
        if n < 2 or window.current_storey_index() != 1:
            fail(f"stepping up from the first of {n} storeys gave storey index {window.current_storey_index()}", window)
            return
        print(f"stepped to {window.storey_label.text()!r}", flush=True)
        building = window.project.building
        wall = max(building.walls_of(window.current_storey().id), key=lambda w: len(building.openings_of(w.id)))
        window.select_element(wall.id)                     # its elevation in the capture too
        QTimer.singleShot(500, lambda: capture(window))      # let the X server show the repaint

    def capture(window) -> None:
        from PySide6.QtWidgets import QApplication
        window.repaint()                                     # every pending paint sent to the X server
        QApplication.processEvents()
        screen = window.screen().grabWindow(0)               # what the X server shows, not a widget render
        shots = {"gui_xvfb_screen.png": screen, "gui_xvfb_window.png": window.grab()}
        for name, pixmap in shots.items():
            path = os.path.join(folder, name)
            image = pixmap.toImage()
            colours = {image.pixel(x, y) for x in range(0, image.width(), 23) for y in range(0, image.height(), 23)}
            if pixmap.isNull() or not pixmap.save(path) or len(colours) < 16:
                fail(f"{path}: the capture is missing or blank ({len(colours)} colours)", window)
                return
            print(f"saved {path} ({pixmap.width()} x {pixmap.height()}, {len(colours)} colours sampled)", flush=True)
        if window.is_modified():
            fail("opening the demo and stepping a storey left unsaved edits: closing would ask a question", window)
            return
        window.close()

    code = app.main(["--demo"], on_shown=drive)
    if failures:
        return 1
    if code != 0:
        print(f"FAIL: the app ended with exit code {code}", flush=True)
        return 1
    print(f"the app quit cleanly (exit code 0) after {time.perf_counter() - started:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else ".ci/artifacts"))

"""Entry point of the desktop app: `cloud2ifc [scan-or-project]`."""
from __future__ import annotations

import argparse
import logging
import sys

from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QApplication

import pyqtgraph as pg

from cloud2ifc.engine import __version__


def _application(argv: list[str] | None = None) -> QApplication:
    app = QApplication.instance()
    if app is None:
        app = QApplication(argv if argv is not None else sys.argv[:1])
    app.setApplicationName("cloud2ifc")
    app.setOrganizationName("cloud2ifc")
    app.setApplicationVersion(__version__)
    pg.setConfigOptions(antialias=True, imageAxisOrder="col-major")
    return app


def create_main_window(settings: QSettings | None = None):
    """The main window (created, not shown), without entering the event loop.

    settings: where the window keeps its layout and recent files (default: the user's QSettings)."""
    _application()
    from cloud2ifc.gui.main_window import MainWindow
    from cloud2ifc.gui.panels.log import QtLogHandler
    window = MainWindow(settings)
    handler = QtLogHandler(window.log_panel)
    engine_log = logging.getLogger("engine")
    engine_log.addHandler(handler)
    engine_log.setLevel(min(engine_log.level or logging.INFO, logging.INFO))
    window.destroyed.connect(lambda *_: engine_log.removeHandler(handler))
    return window


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cloud2ifc", description="cloud2ifc desktop app: scan to IFC4")
    parser.add_argument("path", nargs="?", help="a scan (E57, LAS/LAZ, PLY, PCD, XYZ...) or a .c2i project")
    parser.add_argument("--version", action="version", version=f"cloud2ifc {__version__}")
    args = parser.parse_args(argv)
    app = _application(sys.argv[:1])
    window = create_main_window()
    window.show()
    if args.path:
        window.open_path(args.path)
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())

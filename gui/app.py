"""Entry point of the desktop app: `cloud2ifc [scan-or-project]`.

Qt's widget modules are imported only once the command line is read and the platform check passed,
so `cloud2ifc --version` and `--help` work without a display or Qt's system libraries."""
from __future__ import annotations

import argparse
import logging
import sys

from cloud2ifc.engine import RESOURCES, __version__

#: Exit code when the window cannot open (a missing system library, no display), as for bad input.
EXIT_CANNOT_START = 2


def _application(argv: list[str] | None = None):
    from PySide6.QtWidgets import QApplication
    import pyqtgraph as pg
    app = QApplication.instance()
    if app is None:
        app = QApplication(argv if argv is not None else sys.argv[:1])
    app.setApplicationName("cloud2ifc")
    app.setOrganizationName("cloud2ifc")
    app.setApplicationVersion(__version__)
    pg.setConfigOptions(antialias=True, imageAxisOrder="col-major")
    return app


def create_main_window(settings=None):
    """The main window (created, not shown), without entering the event loop.

    settings: a QSettings where the window keeps its layout and recent files (default: the user's)."""
    _application()
    # the model checks shown with every result trace floors as the IFC writer does: its library takes
    # 0.4-2 s to load, which the window would otherwise stall for when it shows the first result
    import cloud2ifc.engine.ifc  # noqa: F401
    from cloud2ifc.gui.main_window import MainWindow
    from cloud2ifc.gui.panels.log import QtLogHandler
    window = MainWindow(settings)
    handler = QtLogHandler(window.log_panel)
    engine_log = logging.getLogger("engine")
    engine_log.addHandler(handler)
    engine_log.setLevel(min(engine_log.level or logging.INFO, logging.INFO))
    window.destroyed.connect(lambda *_: engine_log.removeHandler(handler))
    return window


def main(argv: list[str] | None = None, on_shown=None) -> int:
    """Run the app; returns its exit code. on_shown(window), when given, is called once the window
    is shown and the path given is opening (a script driving the real app, such as CI's smoke test)."""
    parser = argparse.ArgumentParser(prog="cloud2ifc", description="cloud2ifc desktop app: laser scan to IFC4")
    parser.add_argument("path", nargs="?", help="a scan (E57, LAS/LAZ, PLY, PCD, XYZ...) or a .c2i project")
    parser.add_argument("--demo", action="store_true", help="open the bundled demo scan")
    parser.add_argument("--version", action="version", version=f"cloud2ifc {__version__}")
    args = parser.parse_args(argv)
    if args.demo and args.path:
        parser.error("give a path or --demo, not both")
    from cloud2ifc.gui.platform_check import startup_problem
    try:
        problem = startup_problem()
    except (OSError, ValueError, ImportError) as exc:      # an unreadable plugin: Qt will say more
        print(f"cloud2ifc: could not check Qt's platform plugin ({exc}); starting anyway", file=sys.stderr)
        problem = ""
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_CANNOT_START
    app = _application(sys.argv[:1])
    window = create_main_window()
    window.show()
    path = str(RESOURCES / "demo" / "demo_scan.laz") if args.demo else args.path
    if path:
        window.open_path(path)
    if on_shown is not None:
        on_shown(window)
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())

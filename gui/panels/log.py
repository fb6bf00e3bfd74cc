"""Processing log: timestamped messages from the window, the worker and the engine's `logging`."""
from __future__ import annotations

import logging
import time

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import QPlainTextEdit

LEVEL_COLOURS = {"info": "#d0d0d0", "warning": "#e69f00", "error": "#ff5050", "ok": "#40c070"}


class LogPanel(QPlainTextEdit):
    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("logPanel")
        self.setReadOnly(True)
        self.setMaximumBlockCount(5000)
        self.setStyleSheet("QPlainTextEdit { background: #141418; font-family: monospace; }")
        self.lines: list[str] = []

    def log(self, message: str, level: str = "info") -> None:
        line = f"{time.strftime('%H:%M:%S')}  {message}"
        self.lines.append(f"[{level}] {line}")
        colour = LEVEL_COLOURS.get(level, LEVEL_COLOURS["info"])
        html = line.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("\n", "<br>")
        self.appendHtml(f"<span style='color:{colour}'>{html}</span>")

    def text(self) -> str:
        return "\n".join(self.lines)


class _Bridge(QObject):
    record = Signal(str, str)


class QtLogHandler(logging.Handler):
    """A logging handler that forwards records (from any thread) to a LogPanel via a queued signal."""

    def __init__(self, panel: LogPanel) -> None:
        super().__init__(logging.INFO)
        self._bridge = _Bridge()
        self._bridge.record.connect(panel.log)

    def emit(self, record: logging.LogRecord) -> None:
        level = "error" if record.levelno >= logging.ERROR else "warning" if record.levelno >= logging.WARNING \
            else "info"
        self._bridge.record.emit(f"{record.name}: {record.getMessage()}", level)

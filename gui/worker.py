"""Background tasks off the GUI thread: the pipeline (load, run, re-run) and the IFC export.

The window starts a task (a QThread) and listens to its signals, which Qt delivers in the GUI thread
(queued connections), so the window keeps repainting while the task runs. Every task emits exactly
one of succeeded / failed / cancelled, then QThread.finished.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
import traceback

from PySide6.QtCore import QThread, Signal

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.errors import Cancelled, InputError
from cloud2ifc.engine.params import Params, ParamsError


class BackgroundTask(QThread):
    """A cancellable piece of work; subclasses implement `work()` and call `report()` / `check()`."""

    progressChanged = Signal(float, str)      # fraction 0..1, step name
    succeeded = Signal(object)                # what work() returned
    failed = Signal(str, str)                 # one-line message, details (traceback)
    cancelled = Signal(str)

    #: Shortest interval between two progress signals: the engine reports very often.
    PROGRESS_INTERVAL_S = 0.05
    #: What the window does with the result: "pipeline" or "export".
    kind = ""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self._cancel = threading.Event()
        self._last_progress = 0.0
        self._last_step = ""
        self.seconds = 0.0

    def cancel(self) -> None:
        """Ask the task to stop at its next check (the engine polls at least once per chunk)."""
        self._cancel.set()

    def is_cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def report(self, fraction: float, step: str) -> None:
        """Emit progress at most every PROGRESS_INTERVAL_S, but always when the step changes (a quick
        step must not hide the next one's name)."""
        now = time.perf_counter()
        if now - self._last_progress >= self.PROGRESS_INTERVAL_S or fraction >= 1.0 or step != self._last_step:
            self._last_progress, self._last_step = now, step
            self.progressChanged.emit(float(fraction), step)

    def check(self, where: str) -> None:
        """Raise Cancelled when the user asked to stop."""
        if self._cancel.is_set():
            raise Cancelled(f"cancelled during {where}")

    def work(self):
        raise NotImplementedError

    def run(self) -> None:  # runs in the worker thread
        started = time.perf_counter()
        try:
            result = self.work()
        except Cancelled as exc:
            self.seconds = time.perf_counter() - started
            self.cancelled.emit(str(exc) or "cancelled")
        except (InputError, ParamsError) as exc:
            self.seconds = time.perf_counter() - started
            self.failed.emit(str(exc), traceback.format_exc())
        except Exception as exc:  # an engine bug must not take the window down: report it
            self.seconds = time.perf_counter() - started
            self.failed.emit(f"{type(exc).__name__}: {exc}", traceback.format_exc())
        else:
            self.seconds = time.perf_counter() - started
            self.succeeded.emit(result)


class PipelineWorker(BackgroundTask):
    """One run of the pipeline; succeeded carries the new PipelineState.

    source: path(s) for a fresh run; state: a previous PipelineState for a re-run from `start_stage`
    (a reopened project's state has no points: the pipeline reads the scan again when it needs them).
    """

    kind = "pipeline"

    def __init__(self, params: Params, source=None, state=None, start_stage: str = "read", parent=None) -> None:
        super().__init__(parent)
        self.params = params.copy()
        self.source = source
        self.state = state
        self.start_stage = start_stage

    def work(self):
        cancel = self._cancel.is_set
        if self.state is None or self.start_stage == "read":
            source = self.source if self.state is None else self.state.sources
            return pipeline.run(source, self.params, self.report, cancel)
        return pipeline.run(params=self.params, progress=self.report, cancel=cancel,
                            state=self.state, start_stage=self.start_stage)


class ExportWorker(BackgroundTask):
    """Write `building` (already stripped of rejected elements) as IFC4 to `path`, then validate it,
    in the session's export process (gui.export_process.ExportService: the IFC library holds the
    GIL, and Cancel can stop it).

    The file is written into a temporary folder next to `path` and moved over `path` as soon as it is
    written, before the validation: `written` is emitted then with {"path", "write_s", "written",
    "notes"}. A cancel or failure before that leaves any earlier file at `path` untouched; a cancel
    during the validation leaves the new file, not validated (`written_path` says so).
    succeeded carries {"path", "errors", "write_s", "validate_s", "written", "notes"}.
    """

    kind = "export"
    written = Signal(object)
    #: How often the worker looks at the process and the cancel flag.
    POLL_S = 0.05

    def __init__(self, building, path: str, params: Params, service, timestamp_s: int | None = None,
                 parent=None) -> None:
        super().__init__(parent)
        self.building_dict = building.to_dict()
        self.params_dict = params.to_dict()
        self.timestamp_s = timestamp_s     # the file's date (engine.project.Project.export_timestamp_s)
        self.path = os.path.abspath(os.fspath(path))
        self.service = service
        self.written_path = ""

    def work(self):
        folder = os.path.dirname(self.path)
        if not os.path.isdir(folder):
            raise InputError(self.path, "cannot write IFC: the folder does not exist")
        self.check("IFC export")
        self.report(0.02, "starting IFC export")
        try:
            scratch = tempfile.mkdtemp(prefix=".cloud2ifc-export-", dir=folder)
        except OSError as exc:
            raise InputError(self.path, f"cannot write IFC: {exc.strerror or exc}") from exc
        try:
            # same file name inside the scratch folder: the name written in the IFC header stays right
            draft = os.path.join(scratch, os.path.basename(self.path))
            result = self._run_export(draft)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
        self.report(1.0, "exported")
        return {"path": self.path, **result}

    def _run_export(self, draft: str) -> dict:
        import queue
        self.service.submit(self.building_dict, self.params_dict, draft, self.timestamp_s)
        result = {}
        try:
            while True:
                if self._cancel.is_set():
                    raise Cancelled("cancelled during IFC validation" if self.written_path
                                    else "cancelled during IFC export")
                try:
                    message = self.service.get(self.POLL_S)
                except queue.Empty:
                    if not self.service.alive():
                        raise RuntimeError(f"the export process ended without a result "
                                           f"(exit code {self.service.exit_code()})") from None
                    continue
                if message[0] == "progress":
                    self.report(message[1], message[2])
                elif message[0] == "written":
                    os.replace(draft, self.path)
                    self.written_path = self.path
                    result.update(message[1])
                    self.written.emit({"path": self.path, **message[1]})
                elif message[0] == "validated":
                    return {**result, **message[1]}
                else:       # the process's one-line message, naming the file the user chose
                    raise InputError("", message[1].replace(draft, self.path))
        except (Cancelled, RuntimeError):
            self.service.stop()          # stopped or lost mid-task: a new process serves the next export
            raise

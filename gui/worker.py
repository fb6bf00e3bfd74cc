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

from engine import pipeline
from engine.errors import Cancelled, InputError
from engine.params import Params, ParamsError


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
        self.seconds = 0.0

    def cancel(self) -> None:
        """Ask the task to stop at its next check (the engine polls at least once per chunk)."""
        self._cancel.set()

    def is_cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def report(self, fraction: float, step: str) -> None:
        now = time.perf_counter()
        if now - self._last_progress >= self.PROGRESS_INTERVAL_S or fraction >= 1.0:
            self._last_progress = now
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

    source: path(s) for a fresh run; state: a previous PipelineState for a re-run from `start_stage`.
    When `reload_points` is True (a reopened project has results but no points) the scan is read and
    preprocessed first, and the saved results of the stages before `start_stage` are kept.
    """

    kind = "pipeline"

    def __init__(self, params: Params, source=None, state=None, start_stage: str = "read",
                 reload_points: bool = False, parent=None) -> None:
        super().__init__(parent)
        self.params = params.copy()
        self.source = source
        self.state = state
        self.start_stage = start_stage
        self.reload_points = reload_points

    def work(self):
        cancel = self._cancel.is_set
        first = pipeline.STAGES.index(self.start_stage)
        if self.state is None or (self.reload_points and first <= pipeline.STAGES.index("preprocess")):
            source = self.source if self.state is None else self.state.sources
            return pipeline.run(source, self.params, self.report, cancel)
        if self.reload_points:
            return self._reload_then(first)
        return pipeline.run(params=self.params, progress=self.report, cancel=cancel,
                            state=self.state, start_stage=self.start_stage)

    def _reload_then(self, first: int):
        """Read + preprocess the scan again, graft the saved results before `start_stage`, run the rest."""
        cancel = self._cancel.is_set
        points = pipeline.run(self.state.sources, self.params, self.report, cancel,
                              stop_after="preprocess")
        saved, keep = self.state, pipeline.STAGES[:first]
        missing = [s for s in keep if s not in saved.completed and s not in points.completed]
        if missing:
            raise ValueError(f"the project has no results for stages {missing}: run all (F5)")
        points.building = saved.building
        points.building.origin = [float(v) for v in points.origin]
        points.diagnostics.update({k: v for k, v in saved.diagnostics.items()
                                   if k in keep and k not in ("read", "preprocess")})
        points.completed = list(keep)
        return pipeline.run(params=self.params, progress=self.report, cancel=cancel, state=points,
                            start_stage=self.start_stage)


class ExportWorker(BackgroundTask):
    """Write `building` (already stripped of rejected elements) as IFC4 to `path`, then validate it.

    The file is written into a temporary folder next to `path` and moved over `path` only when
    writing and validation finished without a cancel, so a cancelled export leaves any earlier
    file at `path` untouched. succeeded carries {"path", "errors", "write_s", "validate_s"}.
    The engine's writer has no progress or cancel hooks: a cancel takes effect after the write.
    """

    kind = "export"

    def __init__(self, building, path: str, params: Params, parent=None) -> None:
        super().__init__(parent)
        self.building = building
        self.path = os.path.abspath(os.fspath(path))
        self.params = params.copy()

    def work(self):
        folder = os.path.dirname(self.path)
        if not os.path.isdir(folder):
            raise InputError(self.path, "cannot write IFC: the folder does not exist")
        self.check("IFC export")
        self.report(0.02, "writing IFC")
        try:
            return self._write_validate(folder)
        except OSError as exc:
            raise InputError(self.path, f"cannot write IFC: {exc.strerror or exc}") from exc

    def _write_validate(self, folder: str) -> dict:
        from engine.ifc import validate_ifc, write_ifc
        scratch = tempfile.mkdtemp(prefix=".cloud2ifc-export-", dir=folder)
        try:
            # same file name inside the scratch folder: the name written in the IFC header stays right
            draft = os.path.join(scratch, os.path.basename(self.path))
            started = time.perf_counter()
            model = write_ifc(self.building, draft, self.params)
            write_s = time.perf_counter() - started
            self.check("IFC export (after writing)")
            self.report(0.5, "validating IFC")
            started = time.perf_counter()
            errors = validate_ifc(model)
            validate_s = time.perf_counter() - started
            self.check("IFC validation")
            os.replace(draft, self.path)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
        self.report(1.0, "exported")
        return {"path": self.path, "errors": errors, "write_s": write_s, "validate_s": validate_s}

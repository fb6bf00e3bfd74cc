"""Runs engine.pipeline off the GUI thread; reports progress and honours a thread-safe cancel flag.

The window starts a `PipelineWorker` (a QThread) and listens to its signals, which Qt delivers in the
GUI thread (queued connections), so the window keeps repainting while a stage runs.
"""
from __future__ import annotations

import threading
import time
import traceback

from PySide6.QtCore import QThread, Signal

from engine import pipeline
from engine.errors import Cancelled, InputError
from engine.params import Params, ParamsError


class PipelineWorker(QThread):
    """One run of the pipeline. Emits exactly one of succeeded / failed / cancelled, then finished.

    source: path(s) for a fresh run; state: a previous PipelineState for a re-run from `start_stage`.
    When `reload_points` is True (a reopened project has results but no points) the scan is read and
    preprocessed first, and the saved results of the stages before `start_stage` are kept.
    """

    progressChanged = Signal(float, str)      # fraction 0..1, stage name
    succeeded = Signal(object)                # PipelineState
    failed = Signal(str, str)                 # one-line message, details (traceback)
    cancelled = Signal(str)

    #: Shortest interval between two progress signals: the engine reports very often.
    PROGRESS_INTERVAL_S = 0.05

    def __init__(self, params: Params, source=None, state=None, start_stage: str = "read",
                 reload_points: bool = False, parent=None) -> None:
        super().__init__(parent)
        self.params = params.copy()
        self.source = source
        self.state = state
        self.start_stage = start_stage
        self.reload_points = reload_points
        self._cancel = threading.Event()
        self._last_progress = 0.0
        self.seconds = 0.0

    def cancel(self) -> None:
        """Ask the run to stop; the engine polls this at least once per chunk."""
        self._cancel.set()

    def is_cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def _progress(self, fraction: float, stage: str) -> None:
        now = time.perf_counter()
        if now - self._last_progress >= self.PROGRESS_INTERVAL_S or fraction >= 1.0:
            self._last_progress = now
            self.progressChanged.emit(float(fraction), stage)

    def run(self) -> None:  # runs in the worker thread
        started = time.perf_counter()
        try:
            state = self._run()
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
            self.succeeded.emit(state)

    def _run(self):
        cancel = self._cancel.is_set
        first = pipeline.STAGES.index(self.start_stage)
        if self.state is None or (self.reload_points and first <= pipeline.STAGES.index("preprocess")):
            source = self.source if self.state is None else self.state.sources
            return pipeline.run(source, self.params, self._progress, cancel)
        if self.reload_points:
            return self._reload_then(first)
        return pipeline.run(params=self.params, progress=self._progress, cancel=cancel,
                            state=self.state, start_stage=self.start_stage)

    def _reload_then(self, first: int):
        """Read + preprocess the scan again, graft the saved results before `start_stage`, run the rest."""
        cancel = self._cancel.is_set
        points = pipeline.run(self.state.sources, self.params, self._progress, cancel,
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
        return pipeline.run(params=self.params, progress=self._progress, cancel=cancel, state=points,
                            start_stage=self.start_stage)

"""Progress and cancel for a stage: what every stage entry point receives as `ctx`."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from cloud2ifc.engine.errors import Cancelled

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


@dataclass
class StageContext:
    """progress(fraction of the whole run 0..1, stage name) and cancel() of the caller, scaled to the
    share of the run (`base`, `span`) that the current stage takes."""

    progress: ProgressFn
    cancel: CancelFn
    stage: str = ""
    base: float = 0.0
    span: float = 1.0

    def report(self, fraction_of_stage: float) -> None:
        """Report progress inside the current stage and stop (raise Cancelled) if the user cancelled."""
        if self.cancel():
            raise Cancelled(f"cancelled during {self.stage}")
        self.progress(min(1.0, self.base + self.span * max(0.0, min(1.0, fraction_of_stage))), self.stage)


def silent() -> StageContext:
    """A context that reports nowhere and never cancels (scripts and tests calling one stage)."""
    return StageContext(lambda fraction, stage: None, lambda: False)

"""The one error type for bad input. Its message always names the file and what is wrong."""


class InputError(Exception):
    """Bad input: a missing, empty, truncated or malformed file, or data that cannot be processed.

    `path` is the offending file ("" when the input was not a file); str(error) is one line that
    starts with the path.
    """

    def __init__(self, path, problem: str):
        self.path = str(path) if path else ""
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)

    def __reduce__(self):  # so that an error raised in a worker process arrives whole, as its own type
        return type(self), (self.path, self.problem)


class NoBuildingError(InputError):
    """The scan shows no building: no storey with walls (an airborne tile, a terrain, one object).
    The message says what was found instead: extent, point spacing, levels."""


class MemoryBudgetError(InputError):
    """A stage would need more memory than io.memory_budget_gb leaves, even at the coarsest cell it
    may use; the message gives the extent, the cell, the memory needed and the budget."""


class Cancelled(Exception):
    """Raised inside a stage when the user's cancel flag is set; the pipeline leaves no partial result."""

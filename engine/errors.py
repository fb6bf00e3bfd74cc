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

    def __reduce__(self):  # so that an error raised in a worker process arrives whole
        return InputError, (self.path, self.problem)


class Cancelled(Exception):
    """Raised inside a stage when the user's cancel flag is set; the pipeline leaves no partial result."""

"""Writers' shared helper: write to a temporary file beside the target, rename on success."""
from __future__ import annotations

import contextlib
import os
import tempfile

from cloud2ifc.engine.errors import InputError


@contextlib.contextmanager
def atomic_output(path):
    """Yield a temporary path in the target's folder (same extension); on success it replaces `path`,
    on failure it is removed, so a failed write never leaves a half-written file. OSError -> InputError."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
        os.close(fd)
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)

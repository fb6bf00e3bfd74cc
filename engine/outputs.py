"""Output paths checked before any work: a run must never destroy a scan, another output or a device.

    targets = check_outputs({"-o": "model.ifc", "--report": "r.json"}, inputs=["scan.las"])

`check_outputs` returns, per option, the path to write (a symbolic link's target) and a note for each
link followed; it raises InputError naming the path and the problem for anything that would lose data
or fail only at the end of a run: an output that is an input or another output, a folder, a device
node or FIFO, a read-only file, a wrong extension, a missing or unwritable folder, a name too long.
"""
from __future__ import annotations

import os
import stat
import tempfile

from cloud2ifc.engine.errors import InputError

#: Longest file name (bytes) of the file systems in use (ext4, NTFS, APFS, XFS: 255).
NAME_MAX_BYTES = 255
#: What `tempfile.mkstemp` adds to its prefix and suffix: 8 random characters.
_RANDOM_CHARS = 8
TEMPORARY_PREFIX = ".tmp-"


def temporary_suffix(path: str) -> str:
    """The suffix of the temporary file written beside `path`: its file name, shortened at the front
    so that the temporary name (prefix + 8 random characters + suffix) fits NAME_MAX_BYTES; the
    extension is always kept."""
    name = os.path.basename(path).encode("utf-8", "surrogateescape")
    room = NAME_MAX_BYTES - len(TEMPORARY_PREFIX) - _RANDOM_CHARS
    if len(name) <= room:
        return os.path.basename(path)
    # cut whole characters: never split a multi-byte UTF-8 sequence
    return name[-room:].decode("utf-8", "ignore")


def check_outputs(outputs: dict[str, str | None], inputs: list[str],
                  extensions: dict[str, tuple[str, ...]]) -> tuple[dict[str, str], list[str]]:
    """Check every output path before a run; returns ({option: path to write}, notes).

    outputs: {option name: path or None}; inputs: the input files (never overwritten);
    extensions: {option name: accepted extensions, lower case}. A symbolic link is followed to its
    target (said in a note); the target must then pass every check."""
    targets: dict[str, str] = {}
    notes: list[str] = []
    input_ids = {_file_id(p) for p in inputs} - {None}
    input_paths = {os.path.realpath(p) for p in inputs}
    for option, path in outputs.items():
        if not path:
            continue
        target = os.path.realpath(path)
        if os.path.islink(path):
            notes.append(f"{path} is a symbolic link: writing to its target {target}")
        if target in input_paths or _file_id(target) in input_ids:
            raise InputError(path, f"{option} names an input file: refusing to overwrite it")
        for other, other_target in targets.items():
            if other_target == target or _file_id(target) in {_file_id(other_target)} - {None}:
                raise InputError(path, f"{option} and {other} name the same file: give each its own path")
        _check_one(path, target, extensions[option])
        targets[option] = target
    return targets, notes


def _check_one(path: str, target: str, extensions: tuple[str, ...]) -> None:
    name_bytes = len(os.path.basename(target).encode("utf-8", "surrogateescape"))
    if name_bytes > NAME_MAX_BYTES:
        raise InputError(path, f"file name is {name_bytes} bytes long, the limit is {NAME_MAX_BYTES}")
    folder = os.path.dirname(target)
    if not os.path.isdir(folder):
        raise InputError(path, f"the folder {folder} does not exist")
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError(path, "is a folder, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise InputError(path, f"is a {_kind(st.st_mode)}, not a regular file: refusing to replace it")
        # mode bits as well as access(): root may write anything, but a read-only file says "keep me"
        if not st.st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH) or not os.access(target, os.W_OK):
            raise InputError(path, "is read-only: refusing to replace it (make it writable or choose "
                                   "another name)")
    for name in dict.fromkeys((path, target)):   # the name given, and a link's target
        ext = os.path.splitext(name)[1].lower()
        if ext not in extensions:
            raise InputError(path, f"wrong extension {ext or 'none'!r}"
                                   f"{f' (of the link target {target})' if name != path else ''}: "
                                   f"use {' or '.join(extensions)}")
    _probe_folder(path, target)


def _probe_folder(path: str, target: str) -> None:
    """Create and remove the temporary file the write will use: the only sure test that the folder
    takes a new file (permissions, read-only or virtual file systems, name length)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=TEMPORARY_PREFIX, suffix=temporary_suffix(target),
                                     dir=os.path.dirname(target))
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(path, f"cannot write in {os.path.dirname(target)}: {err.strerror or err}") from None


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                       (stat.S_ISFIFO, "FIFO (named pipe)"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


def _file_id(path: str) -> tuple[int, int] | None:
    """(device, inode) of an existing file (hard links and other spellings of one file agree)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino

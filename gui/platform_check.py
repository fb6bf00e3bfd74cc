"""Can Qt start a window here? Checked before the QApplication exists, so that a machine without a
system library gets one paragraph naming it and the command that installs it, instead of Qt's
"Could not load the Qt platform plugin ... Reinstalling the application may fix this problem"
(it does not) followed by an abort.

Qt-free: it reads the PySide6 package's files, never imports its Qt modules. On Linux the check
reads the shared libraries each platform plugin (and the QtWidgets module) links against from their
ELF dynamic sections (DT_NEEDED), follows the ones inside the PySide6 package through their RUNPATH,
and asks the system's dynamic loader (dlopen) for the others, which is what Qt's plugin loader does
when it meets them. On Windows and macOS the PySide6 wheels carry every library they need.
"""
from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
import re
import struct
import sys
from dataclasses import dataclass, field

#: A test hook: sonames listed here (space or comma separated) count as missing, to show and test
#: the message a machine without them gets.
HIDE_LIBRARIES_ENV = "CLOUD2IFC_QT_HIDE_LIBRARIES"

#: soname -> (Debian/Ubuntu package, Fedora package) for the libraries Qt's xcb and wayland plugins,
#: QtGui and QtWidgets link against outside the PySide6 wheel.
PACKAGES = {
    "libxcb-icccm.so.4": ("libxcb-icccm4", "xcb-util-wm"),
    "libxcb-keysyms.so.1": ("libxcb-keysyms1", "xcb-util-keysyms"),
    "libxcb-cursor.so.0": ("libxcb-cursor0", "xcb-util-cursor"),
    "libxcb-image.so.0": ("libxcb-image0", "xcb-util-image"),
    "libxcb-render-util.so.0": ("libxcb-render-util0", "xcb-util-renderutil"),
    "libxcb-util.so.1": ("libxcb-util1", "xcb-util"),
    "libxcb-randr.so.0": ("libxcb-randr0", "libxcb"),
    "libxcb-shape.so.0": ("libxcb-shape0", "libxcb"),
    "libxcb-shm.so.0": ("libxcb-shm0", "libxcb"),
    "libxcb-sync.so.1": ("libxcb-sync1", "libxcb"),
    "libxcb-xfixes.so.0": ("libxcb-xfixes0", "libxcb"),
    "libxcb-render.so.0": ("libxcb-render0", "libxcb"),
    "libxcb-xkb.so.1": ("libxcb-xkb1", "libxcb"),
    "libxcb-xinput.so.0": ("libxcb-xinput0", "libxcb"),
    "libxcb-glx.so.0": ("libxcb-glx0", "libxcb"),
    "libxcb.so.1": ("libxcb1", "libxcb"),
    "libX11-xcb.so.1": ("libx11-xcb1", "libX11-xcb"),
    "libX11.so.6": ("libx11-6", "libX11"),
    "libxkbcommon-x11.so.0": ("libxkbcommon-x11-0", "libxkbcommon-x11"),
    "libxkbcommon.so.0": ("libxkbcommon0", "libxkbcommon"),
    "libwayland-client.so.0": ("libwayland-client0", "libwayland-client"),
    "libwayland-cursor.so.0": ("libwayland-cursor0", "libwayland-cursor"),
    "libwayland-egl.so.1": ("libwayland-egl1", "libwayland-egl"),
    "libEGL.so.1": ("libegl1", "libglvnd-egl"),
    "libGL.so.1": ("libgl1", "libglvnd-glx"),
    "libOpenGL.so.0": ("libopengl0", "libglvnd-opengl"),
    "libfontconfig.so.1": ("libfontconfig1", "fontconfig"),
    "libfreetype.so.6": ("libfreetype6", "freetype"),
    "libglib-2.0.so.0": ("libglib2.0-0", "glib2"),
    "libgthread-2.0.so.0": ("libglib2.0-0", "glib2"),
    "libdbus-1.so.3": ("libdbus-1-3", "dbus-libs"),
    "libz.so.1": ("zlib1g", "zlib"),
    "libzstd.so.1": ("libzstd1", "libzstd"),
}

#: The environment variable that tells a platform plugin where its display server is.
DISPLAY_VARIABLES = {"xcb": "DISPLAY", "wayland": "WAYLAND_DISPLAY"}

_SHT_DYNAMIC, _DT_NEEDED, _DT_RPATH, _DT_RUNPATH = 6, 1, 15, 29


def elf_dependencies(path: str) -> tuple[list[str], list[str]]:
    """(DT_NEEDED sonames, RUNPATH or RPATH folders with $ORIGIN expanded) of an ELF shared object.

    Raises ValueError naming the file when it is not an ELF file with a dynamic section."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF":
        raise ValueError(f"{path}: not an ELF file")
    is64, order = data[4] == 2, "<" if data[5] == 1 else ">"
    if is64:
        shoff, = struct.unpack_from(order + "Q", data, 0x28)
        shentsize, shnum = struct.unpack_from(order + "HH", data, 0x3A)
        section, entry = order + "IIQQQQIIQQ", order + "qQ"
    else:
        shoff, = struct.unpack_from(order + "I", data, 0x20)
        shentsize, shnum = struct.unpack_from(order + "HH", data, 0x2E)
        section, entry = order + "IIIIIIIIII", order + "iI"
    sections = [struct.unpack_from(section, data, shoff + i * shentsize) for i in range(shnum)]
    dynamic = next((s for s in sections if s[1] == _SHT_DYNAMIC), None)
    if dynamic is None:
        raise ValueError(f"{path}: no dynamic section (not a shared library)")
    offset, size, link = dynamic[4], dynamic[5], dynamic[6]
    strings = sections[link][4]

    def string(at: int) -> str:
        return data[strings + at:data.index(b"\0", strings + at)].decode()

    needed, search = [], {}
    step = struct.calcsize(entry)
    for at in range(offset, offset + size, step):
        tag, value = struct.unpack_from(entry, data, at)
        if tag == 0:
            break
        if tag == _DT_NEEDED:
            needed.append(string(value))
        elif tag in (_DT_RPATH, _DT_RUNPATH):
            search[tag] = string(value)
    origin = os.path.dirname(os.path.abspath(path))
    # the loader ignores RPATH when RUNPATH is present
    folders = search.get(_DT_RUNPATH, search.get(_DT_RPATH, ""))
    return needed, [f.replace("$ORIGIN", origin).replace("${ORIGIN}", origin) for f in folders.split(":") if f]


def _hidden_libraries() -> set[str]:
    return set(re.split(r"[\s,]+", os.environ.get(HIDE_LIBRARIES_ENV, "").strip())) - {""}


def _system_library_problem(soname: str) -> str:
    """"" when the system's loader finds `soname` and its own libraries, else the missing soname."""
    if soname in _hidden_libraries():
        return soname
    try:
        ctypes.CDLL(soname)
    except OSError as exc:
        # "libfoo.so.1: cannot open shared object file: ...": the missing one may be a dependency
        match = re.match(r"(\S+?): cannot open shared object file", str(exc))
        return match.group(1) if match else soname
    return ""


def missing_libraries(path: str, system_problem=_system_library_problem) -> list[str]:
    """Sonames that `path` (a plugin or Qt module) needs, directly or through the PySide6 libraries
    it links against, and that cannot be loaded, in the order met.

    system_problem(soname) -> "" or the missing soname: how a library outside the package is looked
    up (by default the system's dynamic loader)."""
    missing: list[str] = []
    seen: set[str] = set()
    stack = [path]
    while stack:
        current = stack.pop()
        needed, folders = elf_dependencies(current)
        for soname in needed:
            if soname in seen:
                continue
            seen.add(soname)
            bundled = next((os.path.join(f, soname) for f in folders if os.path.isfile(os.path.join(f, soname))),
                           None)
            if bundled is not None and soname not in _hidden_libraries():
                stack.append(bundled)          # a library of the wheel: its own needs count too
                continue
            problem = system_problem(soname)
            if problem and problem not in missing:
                missing.append(problem)
    return missing


def pyside_folder() -> str:
    spec = importlib.util.find_spec("PySide6")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("PySide6 is not installed: pip install PySide6-Essentials")
    return list(spec.submodule_search_locations)[0]


def requested_platforms(environ=os.environ) -> list[str]:
    """The platform plugins Qt will try, in order: QT_QPA_PLATFORM ("xcb", "wayland;xcb",
    "offscreen", arguments after ':' ignored), else on Linux wayland in a Wayland session (then xcb
    as Qt's fallback) and xcb otherwise."""
    value = environ.get("QT_QPA_PLATFORM", "").strip()
    if value:
        return [p.split(":")[0].strip() for p in value.split(";") if p.split(":")[0].strip()]
    if environ.get("XDG_SESSION_TYPE") == "wayland" and environ.get("WAYLAND_DISPLAY"):
        return ["wayland", "xcb"]
    return ["xcb"]


@dataclass
class PlatformProblem:
    """Why one platform plugin cannot start: missing libraries, no plugin file, or no display."""
    platform: str
    missing: list[str] = field(default_factory=list)
    detail: str = ""


def platform_problem(platform: str, plugin_folders: list[str], environ=os.environ,
                     system_problem=_system_library_problem) -> PlatformProblem | None:
    """None when the plugin `platform` can load and has its display server, else what is wrong."""
    plugins = (os.path.join(folder, f"libq{platform}.so") for folder in plugin_folders)
    plugin = next((p for p in plugins if os.path.isfile(p)), None)
    if plugin is None:
        names = sorted({os.path.basename(p)[4:-3] for folder in plugin_folders
                        for p in glob.glob(os.path.join(folder, "libq*.so"))})
        return PlatformProblem(platform, detail=f"there is no Qt platform plugin \"{platform}\" (available: "
                                                f"{', '.join(names) or 'none'})")
    missing = missing_libraries(plugin, system_problem)
    if missing:
        return PlatformProblem(platform, missing=missing)
    variable = DISPLAY_VARIABLES.get(platform)
    if variable and not environ.get(variable):
        return PlatformProblem(platform, detail=f"{variable} is not set: there is no display to open the window "
                                                f"on (log in to a desktop, or use ssh -X)")
    return None


def install_commands(missing: list[str]) -> str:
    """The Debian/Ubuntu and Fedora commands that install the packages holding `missing`."""
    debian = [PACKAGES[s][0] for s in missing if s in PACKAGES]
    fedora = [PACKAGES[s][1] for s in missing if s in PACKAGES]
    unknown = [s for s in missing if s not in PACKAGES]
    text = ""
    if debian:
        text = (f"On Debian/Ubuntu: sudo apt-get install {' '.join(dict.fromkeys(debian))}; "
                f"on Fedora: sudo dnf install {' '.join(dict.fromkeys(fedora))}.")
    if unknown:
        text += (" " if text else "") + (f"Find the package of {', '.join(unknown)} with `apt-file search NAME` "
                                         "(Debian/Ubuntu) or `dnf provides '*/NAME'` (Fedora).")
    return text


def startup_problem(environ=os.environ, platform_name: str = sys.platform,
                    system_problem=_system_library_problem) -> str:
    """"" when Qt can open a window here, else one paragraph saying what is missing and how to
    install it."""
    if not platform_name.startswith("linux"):
        return ""
    folder = pyside_folder()
    plugin_folders = [f for f in (environ.get("QT_QPA_PLATFORM_PLUGIN_PATH", ""),
                                  os.path.join(folder, "Qt", "plugins", "platforms")) if f]
    modules = sorted(glob.glob(os.path.join(folder, "QtWidgets*.so")))
    missing = missing_libraries(modules[0], system_problem) if modules else []
    if missing:
        return (f"cloud2ifc cannot start its window: Qt's widget library needs the system libraries "
                f"{', '.join(missing)}, which are not installed. {install_commands(missing)}")
    problems = []
    for platform in requested_platforms(environ):
        problem = platform_problem(platform, plugin_folders, environ, system_problem)
        if problem is None:
            return ""
        problems.append(problem)
    parts = []
    for problem in problems:
        if problem.missing:
            parts.append(f"the Qt platform plugin \"{problem.platform}\" needs the system libraries "
                         f"{', '.join(problem.missing)}, which are not installed. {install_commands(problem.missing)} "
                         "Reinstalling cloud2ifc or PySide6 does not help")
        else:
            parts.append(f"for the Qt platform \"{problem.platform}\": {problem.detail}")
    return ("cloud2ifc cannot start its window: " + "; ".join(parts) + ". Then start cloud2ifc again "
            "(QT_QPA_PLATFORM=offscreen runs it without a display, for tests; cloud2ifc-run needs no display).")

"""Starting the desktop app: `cloud2ifc --version` / `--help` need no display, and a machine that lacks
a system library of Qt's platform plugin gets a paragraph naming it and the command that installs
it (exit code 2) instead of Qt's "Could not load the Qt platform plugin" abort."""
from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from cloud2ifc.gui import platform_check
from cloud2ifc.gui.platform_check import (PACKAGES, elf_dependencies, missing_libraries, pyside_folder,
                                          requested_platforms, startup_problem)

ROOT = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the check reads ELF libraries")


def _app(*args, env_changes=None):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    env.update(env_changes or {})
    return subprocess.run([sys.executable, "-m", "cloud2ifc.gui.app", *args], capture_output=True, text=True,
                          timeout=120, env=env)


def _fake_shared_object(path: Path, needed: list[str], runpath: str = "") -> None:
    """A minimal ELF64 shared object: a dynamic section with DT_NEEDED entries (and a RUNPATH)."""
    names = needed + ([runpath] if runpath else [])
    strings, offsets = b"\0", []
    for name in names:
        offsets.append(len(strings))
        strings += name.encode() + b"\0"
    entries = [(1, o) for o in offsets[:len(needed)]] + ([(29, offsets[-1])] if runpath else []) + [(0, 0)]
    dynamic = b"".join(struct.pack("<qQ", tag, value) for tag, value in entries)
    strings_at, dynamic_at = 64, 64 + len(strings)
    sections_at = dynamic_at + len(dynamic)
    header = struct.pack("<4sBBBBB7sHHIQQQIHHHHHH", b"\x7fELF", 2, 1, 1, 0, 0, b"\0" * 7, 3, 62, 1, 0, 0,
                         sections_at, 0, 64, 0, 0, 64, 3, 0)
    sections = (struct.pack("<IIQQQQIIQQ", *[0] * 10)
                + struct.pack("<IIQQQQIIQQ", 0, 3, 0, 0, strings_at, len(strings), 0, 0, 1, 0)
                + struct.pack("<IIQQQQIIQQ", 0, 6, 0, 0, dynamic_at, len(dynamic), 1, 0, 8, 16))
    path.write_bytes(header + strings + dynamic + sections)


def test_version_and_help_work_without_a_display():
    version = _app("--version")
    assert version.returncode == 0 and version.stdout.strip().startswith("cloud2ifc "), version.stderr
    helped = _app("--help")
    assert helped.returncode == 0 and "--demo" in helped.stdout and "usage: cloud2ifc" in helped.stdout
    # and without loading Qt's widget libraries at all (they are what a bare machine lacks)
    probe = subprocess.run([sys.executable, "-c", "import sys, cloud2ifc.gui.app; "
                            "print([m for m in sys.modules if m.startswith(('PySide6.Qt', 'pyqtgraph'))])"],
                           capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0 and probe.stdout.strip() == "[]", probe.stdout + probe.stderr


@linux_only
def test_a_missing_xcb_library_is_named_with_its_install_command_and_exit_code_2():
    run = _app(env_changes={"QT_QPA_PLATFORM": "xcb", "DISPLAY": ":97",
                            platform_check.HIDE_LIBRARIES_ENV: "libxcb-icccm.so.4 libxcb-keysyms.so.1"})
    assert run.returncode == 2, run.stderr
    message = run.stderr.strip()
    assert "libxcb-icccm.so.4" in message and "libxcb-keysyms.so.1" in message
    assert "sudo apt-get install libxcb-icccm4 libxcb-keysyms1" in message
    assert "sudo dnf install xcb-util-wm xcb-util-keysyms" in message
    assert "Could not load the Qt platform plugin" not in message and "\n" not in message   # one paragraph


@linux_only
def test_the_real_xcb_plugin_is_read_through_its_runpath():
    plugin = Path(pyside_folder()) / "Qt" / "plugins" / "platforms" / "libqxcb.so"
    needed, folders = elf_dependencies(str(plugin))
    assert {"libQt6XcbQpa.so.6", "libQt6Gui.so.6", "libxcb-icccm.so.4", "libX11.so.6"} <= set(needed)
    assert any((Path(f) / "libQt6XcbQpa.so.6").is_file() for f in folders)
    everything_missing = missing_libraries(str(plugin), system_problem=lambda soname: soname)
    # what the plugin needs from the system, also through the wheel's own Qt libraries
    assert "libglib-2.0.so.0" not in needed and "libglib-2.0.so.0" in everything_missing
    assert not any(s.startswith("libQt6") for s in everything_missing)
    assert missing_libraries(str(plugin), system_problem=lambda s: s if s == "libxcb-cursor.so.0" else "") \
        == ["libxcb-cursor.so.0"]


def test_a_fake_plugin_needing_unknown_and_known_libraries(tmp_path):
    platforms, lib = tmp_path / "platforms", tmp_path / "lib"
    platforms.mkdir()
    lib.mkdir()
    _fake_shared_object(platforms / "libqxcb.so", ["libQt6Fake.so.6", "libc.so.6"], runpath="$ORIGIN/../lib")
    _fake_shared_object(lib / "libQt6Fake.so.6", ["libxcb-icccm.so.4", "libfrobnicate.so.3", "libc.so.6"])
    absent = {"libxcb-icccm.so.4", "libfrobnicate.so.3"}
    problem = platform_check.platform_problem("xcb", [str(platforms)], {"DISPLAY": ":0"},
                                              system_problem=lambda s: s if s in absent else "")
    assert problem.missing == ["libxcb-icccm.so.4", "libfrobnicate.so.3"]
    commands = platform_check.install_commands(problem.missing)
    assert "apt-get install libxcb-icccm4;" in commands and "dnf install xcb-util-wm." in commands
    assert "libfrobnicate.so.3" in commands and "apt-file search" in commands
    found = platform_check.platform_problem("xcb", [str(platforms)], {"DISPLAY": ":0"}, system_problem=lambda s: "")
    assert found is None
    no_display = platform_check.platform_problem("xcb", [str(platforms)], {}, system_problem=lambda s: "")
    assert "DISPLAY is not set" in no_display.detail
    unknown = platform_check.platform_problem("cocoa", [str(platforms)], {}, system_problem=lambda s: "")
    assert "no Qt platform plugin \"cocoa\" (available: xcb)" in unknown.detail
    (tmp_path / "text.so").write_text("not a library")
    with pytest.raises(ValueError, match="text.so: not an ELF file"):
        elf_dependencies(str(tmp_path / "text.so"))


@linux_only
def test_startup_problem_reads_the_platform_from_the_environment():
    nothing_missing = lambda soname: ""  # noqa: E731
    assert startup_problem({"QT_QPA_PLATFORM": "offscreen"}, system_problem=nothing_missing) == ""
    assert startup_problem({"QT_QPA_PLATFORM": "xcb", "DISPLAY": ":0"}, system_problem=nothing_missing) == ""
    message = startup_problem({"QT_QPA_PLATFORM": "xcb"}, system_problem=nothing_missing)
    assert "DISPLAY is not set" in message
    # Qt falls back to the next platform of the list: one that can load is enough
    assert startup_problem({"QT_QPA_PLATFORM": "wayland;xcb", "DISPLAY": ":0"},
                           system_problem=lambda s: s if "wayland" in s else "") == ""
    assert startup_problem({}, platform_name="win32") == ""
    assert requested_platforms({"QT_QPA_PLATFORM": "xcb:nograb;offscreen"}) == ["xcb", "offscreen"]
    assert requested_platforms({"XDG_SESSION_TYPE": "wayland", "WAYLAND_DISPLAY": "wayland-0"}) == ["wayland", "xcb"]
    assert requested_platforms({}) == ["xcb"]


def _apt_packages(text: str) -> set[str]:
    return {p for line in re.findall(r"apt-get install ((?:[^\n`\\]|\\\n)*)", text)
            for p in line.replace("\\\n", " ").split() if not p.startswith("-") and p not in (">", "/dev/null")}


@linux_only
def test_readme_and_ci_install_every_library_the_xcb_plugin_needs():
    plugin = Path(pyside_folder()) / "Qt" / "plugins" / "platforms" / "libqxcb.so"
    sonames = missing_libraries(str(plugin), system_problem=lambda soname: soname)
    # the C and C++ runtimes and the compression libraries that every Linux install has (Debian "required")
    base = {"libc.so.6", "libm.so.6", "libstdc++.so.6", "libgcc_s.so.1", "libpthread.so.0", "libdl.so.2",
            "librt.so.1", "ld-linux-x86-64.so.2", "ld-linux-aarch64.so.1", "libz.so.1", "libzstd.so.1"}
    assert not [s for s in sonames if s not in base and s not in PACKAGES], "a soname without a package"
    needed = {PACKAGES[s][0] for s in sonames if s not in base}
    readme = (ROOT / "README.md").read_text()
    desktop = readme[readme.index("## Desktop app"):]
    assert needed <= _apt_packages(desktop), needed - _apt_packages(desktop)
    ci = (ROOT / ".ci" / "run").read_text()
    assert needed | {"xvfb"} <= _apt_packages(ci), needed - _apt_packages(ci)
    fedora = {PACKAGES[s][1] for s in sonames if s not in base}
    assert all(name in desktop for name in fedora), [n for n in fedora if n not in desktop]

"""The installed package: one import name, every subpackage and resource in the wheel."""
from __future__ import annotations

import fnmatch
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOP = {"engine": "cloud2ifc.engine", "gui": "cloud2ifc.gui", "resources": "cloud2ifc.resources"}


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_folder_is_listed_for_the_wheel():
    setuptools = _pyproject()["tool"]["setuptools"]
    assert setuptools["package-dir"] == {v: k for k, v in TOP.items()}
    found = set()
    for folder, name in TOP.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *relative)))
    assert set(setuptools["packages"]) == found


def test_every_resource_file_is_package_data():
    patterns = _pyproject()["tool"]["setuptools"]["package-data"]["cloud2ifc.resources"]
    files = [p.relative_to(ROOT / "resources").as_posix() for p in (ROOT / "resources").rglob("*")
             if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".py"]
    assert files and all(any(fnmatch.fnmatch(f, pattern) for pattern in patterns) for f in files), files


def test_only_cloud2ifc_is_importable_and_resources_resolve_from_another_folder(tmp_path):
    code = ("import importlib.util, cloud2ifc.engine as e; "
            "print(importlib.util.find_spec('engine') is None, importlib.util.find_spec('gui') is None, "
            "(e.RESOURCES / 'demo' / 'demo_scan.laz').is_file(), (e.RESOURCES / 'default_params.toml').is_file())")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True", "True", "True"]

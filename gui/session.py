"""What the window shows of a project, kept between sessions: the storey and the plan's zoom per
project (or per scan, for a scan opened without a project), in the window's QSettings. The window
geometry and the dock layout (the splitters between the docks) are the window's own, global settings.

    remember_view(window)     # before the project is closed or replaced, and when it is saved
    restore_view(window)      # after a project or scan is shown
"""
from __future__ import annotations

import hashlib
import json
import os

#: Most projects whose view is kept (the oldest is forgotten first).
MAX_REMEMBERED = 50
SETTINGS_KEY = "projectViews"


def _project_key(window) -> str:
    """The key of the open project's view: its .c2i path, else its first scan; "" when neither."""
    project = window.project
    path = project.path or (project.sources[0] if project.sources else "")
    return hashlib.sha1(os.path.abspath(path).encode()).hexdigest()[:16] if path else ""


def _views(settings) -> dict:
    try:
        views = json.loads(str(settings.value(SETTINGS_KEY, "{}")))
    except ValueError:                  # a hand-edited or damaged entry: start again
        return {}
    return views if isinstance(views, dict) else {}


def remember_view(window) -> None:
    """Keep the open project's storey and plan view range in the window's settings."""
    key = _project_key(window)
    if not key or window.project.building is None:
        return
    (x0, x1), (y0, y1) = window.plan_view.getViewBox().viewRange()
    views = _views(window.settings)
    views.pop(key, None)
    views[key] = {"storey": window.current_storey_index(), "range": [x0, y0, x1, y1]}
    while len(views) > MAX_REMEMBERED:
        views.pop(next(iter(views)))
    window.settings.setValue(SETTINGS_KEY, json.dumps(views))


def restore_view(window) -> bool:
    """Show the storey and plan range kept for the open project; False when none was kept (or
    the kept storey no longer exists)."""
    from PySide6.QtCore import QRectF
    view = _views(window.settings).get(_project_key(window))
    building = window.project.building
    if not view or building is None or not 0 <= int(view.get("storey", -1)) < len(building.storeys):
        return False
    window.set_current_storey(int(view["storey"]))
    x0, y0, x1, y1 = (float(v) for v in view["range"])
    window.plan_view.getViewBox().setRange(QRectF(x0, y0, x1 - x0, y1 - y0), padding=0.0)
    return True

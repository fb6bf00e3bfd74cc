"""The IFC export as a child process (Qt-free): ifcopenshell's writer and validator hold Python's
GIL for seconds at a time, which would freeze the window even from a worker thread; a process
also makes Cancel immediate (it is terminated).

`export_in_child(building_dict, params_dict, path, messages)` is the process target: it writes
the IFC to `path`, validates it and puts ("progress", fraction, step), then ("done", summary) or
("failed", message, details) on the `messages` queue.
"""
from __future__ import annotations

import time
import traceback


def export_in_child(building_dict: dict, params_dict: dict, path: str, messages) -> None:
    try:
        from cloud2ifc.engine.errors import InputError
        from cloud2ifc.engine.ifc import validate_ifc, write_ifc
        from cloud2ifc.engine.model import Building
        from cloud2ifc.engine.params import Params
        building, params = Building.from_dict(building_dict), Params.from_dict(params_dict)
        messages.put(("progress", 0.1, "writing IFC"))
        started = time.perf_counter()
        model = write_ifc(building, path, params)
        write_s = time.perf_counter() - started
        messages.put(("progress", 0.5, "validating IFC"))
        started = time.perf_counter()
        errors = validate_ifc(model)
        messages.put(("done", {"errors": errors, "write_s": write_s, "validate_s": time.perf_counter() - started}))
    except InputError as exc:
        messages.put(("failed", str(exc), traceback.format_exc()))
    except OSError as exc:
        messages.put(("failed", f"{path}: cannot write IFC: {exc.strerror or exc}", traceback.format_exc()))
    except Exception as exc:  # an engine bug: report it to the window, never hang it
        messages.put(("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))

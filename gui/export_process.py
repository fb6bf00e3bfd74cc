"""The IFC export as a child process (Qt-free): ifcopenshell's writer and validator hold Python's
GIL for seconds at a time, which would freeze the window even from a worker thread; a process
also makes Cancel immediate (it is terminated).

`export_in_child(building_dict, params_dict, path, messages, timestamp_s)` is the process target: it
writes the IFC to `path` (dated timestamp_s, see engine.ifc.write.file_timestamp_s), validates it
and puts ("progress", fraction, step), then ("done", summary) or ("failed", message, details) on the
`messages` queue. The summary says what the file holds, read
back from the written model, and the writer's notes on what it left out.
"""
from __future__ import annotations

import re
import time
import traceback

#: The IFC classes of the elements a summary counts.
COUNTED_CLASSES = ("IfcBuildingStorey", "IfcWall", "IfcDoor", "IfcWindow", "IfcSlab", "IfcSpace")


def written_elements(model) -> dict[str, str]:
    """{element id: IFC class} of the storeys, walls, doors, windows, slabs and spaces in a written
    model, by the element id each one carries in its detection property set."""
    import ifcopenshell.util.element
    from cloud2ifc.engine.ifc.properties import DETECTION_PSET
    written = {}
    for ifc_class in COUNTED_CLASSES:
        for product in model.by_type(ifc_class):
            element_id = (ifcopenshell.util.element.get_pset(product, DETECTION_PSET) or {}).get("ElementId")
            if element_id:
                written[str(element_id)] = ifc_class
    return written


def export_in_child(building_dict: dict, params_dict: dict, path: str, messages, timestamp_s: int | None = None) -> None:
    try:
        from cloud2ifc.engine.errors import InputError
        from cloud2ifc.engine.ifc import validate_ifc, write_ifc
        from cloud2ifc.engine.ifc.write import export_notes
        from cloud2ifc.engine.model import Building
        from cloud2ifc.engine.params import Params
        building, params = Building.from_dict(building_dict), Params.from_dict(params_dict)
        messages.put(("progress", 0.1, "writing IFC"))
        started = time.perf_counter()
        model = write_ifc(building, path, params, timestamp_s=timestamp_s)
        write_s = time.perf_counter() - started
        written, notes = written_elements(model), export_notes(building, params)
        messages.put(("progress", 0.5, "validating IFC"))
        started = time.perf_counter()
        errors = validate_ifc(model)
        messages.put(("done", {"errors": errors, "write_s": write_s, "validate_s": time.perf_counter() - started,
                               "written": written, "notes": notes}))
    except InputError as exc:
        messages.put(("failed", str(exc), traceback.format_exc()))
    except OSError as exc:
        messages.put(("failed", f"{path}: cannot write IFC: {exc.strerror or exc}", traceback.format_exc()))
    except Exception as exc:  # an engine bug: report it to the window, never hang it
        messages.put(("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))


def export_summary(building, written: dict[str, str], notes: list[str]) -> tuple[dict, list[str]]:
    """What an export wrote, per storey, and what it left out of `building` (the building given to
    the writer, rejected elements already removed).

    Returns ({storey name: {"walls", "doors", "windows", "slabs", "spaces"}}, lines naming each
    element of `building` that is not in the file, with the writer's reason where it gave one)."""
    per_storey = {}
    for storey in building.storeys:
        walls = [w for w in building.walls_of(storey.id) if w.id in written]
        kinds = [written.get(o.id) for w in building.walls_of(storey.id) for o in building.openings_of(w.id)]
        per_storey[storey.name or storey.id] = {
            "walls": len(walls), "doors": kinds.count("IfcDoor"), "windows": kinds.count("IfcWindow"),
            "slabs": sum(s.storey_id == storey.id and s.id in written for s in building.slabs),
            "spaces": sum(s.id in written for s in building.spaces_of(storey.id))}
    # the writer's notes read "wall W0-2 left out: degenerate (...)"
    reasons = {m.group(1): m.group(2) for m in (re.match(r"\w+ (\S+) left out: (.*)", n) for n in notes) if m}
    left_out = []
    groups = (("storey", building.storeys), ("wall", building.walls), ("opening", building.openings),
              ("slab", building.slabs), ("space", building.spaces))
    for what, elements in groups:
        for element in elements:
            if element.id in written:
                continue
            wall_id = getattr(element, "wall_id", "")
            lost_wall = bool(wall_id) and wall_id not in written
            reason = reasons.get(element.id) or (f"its wall {wall_id} was left out" if lost_wall
                                                 else "the writer gave no reason")
            left_out.append(f"{what} {element.id} left out: {reason}")
    return per_storey, left_out

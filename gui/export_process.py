"""The IFC export in a child process kept for the session (Qt-free): ifcopenshell's writer and
validator hold Python's GIL for seconds at a time, which would freeze the window even from a worker
thread; a process also makes Cancel immediate (it is terminated, and started again when needed).

The process (`ExportService`, one per application: `shared_export_service()`) is started before the
first export is asked for (the window starts it when a result is shown), imports ifcopenshell and compiles the IFC4 rules once: an export then pays
for writing and for checking, not for imports or the rules' compilation. For each task it writes the
IFC (dated as the task says, see engine.ifc.write.file_timestamp_s), puts ("written", {...}) on the messages queue (the window moves the file into place and shows
what it holds at once), then validates and puts ("validated", {...}); or ("failed", message, details).
"""
from __future__ import annotations

import re
import time
import traceback

#: The export process compiles the rules once no task came for this long (s) after it started or
#: after its last export (a task waiting for the compilation would wait seconds).
IDLE_BEFORE_WARMING_S = 2.0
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


def serve_exports(tasks, messages) -> None:
    """The export process: import the writer, put ("ready",), then run each (building dict, params
    dict, path, timestamp_s) task from `tasks` until None comes. Once idle, it compiles the schema's rules (seconds),
    so that a later validation only checks."""
    import ifcopenshell
    from cloud2ifc.engine.ifc import validate_ifc, write_ifc  # noqa: F401 (imported now, not at the export)
    import queue
    messages.put(("ready",))
    warm = False
    while True:
        try:
            task = tasks.get(timeout=None if warm else IDLE_BEFORE_WARMING_S)
        except queue.Empty:
            validate_ifc(ifcopenshell.file(schema="IFC4"))
            warm = True
            continue
        if task is None:
            return
        export_one(*task, messages)


def export_one(building_dict: dict, params_dict: dict, path: str, timestamp_s: int | None, messages) -> None:
    """Write the IFC to `path`, dated `timestamp_s` (None: engine.ifc.write's rule), and validate
    it, putting the messages the module's docstring lists."""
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
        messages.put(("written", {"write_s": time.perf_counter() - started, "written": written_elements(model),
                                  "notes": export_notes(building, params)}))
        messages.put(("progress", 0.6, "validating IFC"))
        started = time.perf_counter()
        errors = validate_ifc(model)
        messages.put(("validated", {"errors": errors, "validate_s": time.perf_counter() - started}))
    except InputError as exc:
        messages.put(("failed", str(exc), traceback.format_exc()))
    except OSError as exc:
        messages.put(("failed", f"{path}: cannot write IFC: {exc.strerror or exc}", traceback.format_exc()))
    except Exception as exc:  # an engine bug: report it to the window, never hang it
        messages.put(("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))


class ExportService:
    """The session's export process: `start()` (idempotent, returns at once), `submit(task)`,
    `get(timeout_s)` for its next message, `stop()` (terminates it: Cancel, or the window closing)."""

    def __init__(self) -> None:
        self._process = None
        self._tasks = self._messages = None

    def start(self) -> None:
        if self.alive():
            return
        import multiprocessing
        context = multiprocessing.get_context("spawn")     # never fork a process that runs Qt
        self._tasks, self._messages = context.Queue(), context.Queue()
        self._process = context.Process(target=serve_exports, name="cloud2ifc-export", daemon=True,
                                        args=(self._tasks, self._messages))
        self._process.start()

    def alive(self) -> bool:
        return self._process is not None and self._process.is_alive()

    def exit_code(self):
        return None if self._process is None else self._process.exitcode

    def submit(self, building_dict: dict, params_dict: dict, path: str, timestamp_s: int | None = None) -> None:
        self.start()
        self._tasks.put((building_dict, params_dict, path, timestamp_s))

    def get(self, timeout_s: float):
        """The process's next message that is not ("ready",); raises queue.Empty after `timeout_s`."""
        while True:
            message = self._messages.get(timeout=timeout_s)
            if message[0] != "ready":
                return message

    def stop(self) -> None:
        if self._process is None:
            return
        if self._process.is_alive():
            self._process.terminate()
        self._process.join(5)
        for q in (self._tasks, self._messages):
            q.close()
        self._process = self._tasks = self._messages = None


_SHARED: list[ExportService] = []


def shared_export_service() -> ExportService:
    """The one export process of the application (every window uses it; it ends with the app)."""
    if not _SHARED:
        _SHARED.append(ExportService())
    return _SHARED[0]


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

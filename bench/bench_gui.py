"""Times a user sees in the desktop app (offscreen): scan open to the first plan view, the storeys
drawn ahead after it (and the longest stall of the window meanwhile), each storey step with the
plan painted, selecting and reviewing (one wall, a whole storey, batch accept and undo, a reject,
a move), and the re-run after changing an opening param, on a tiled copy of the demo building or
the simulated 4-storey office of issue 16.

    QT_QPA_PLATFORM=offscreen /work/venv/bin/python -m bench.bench_gui [--points 10000000]
    QT_QPA_PLATFORM=offscreen /work/venv/bin/python -m bench.bench_gui --office
    QT_QPA_PLATFORM=offscreen /work/venv/bin/python -m bench.bench_gui --tiled-building 3

The LAZ is written once to /tmp (bench.bench_pipeline.make_tiled_laz; the office: simulated once by
bench.bench_realistic.simulate_case, realistic_spec(16, storeys=4), 3.6 M points). With
--tiled-building N no scan is opened: the demo scan's detected building, copied N x N times side
by side, is shown (the review times only, for as many elements as a large scan has, in a minute and
without its memory). The load average is printed because the machine may be shared.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import time

import numpy as np

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def tiled_state(state, copies_per_side: int, gap_m: float = 6.0):
    """`state` with its building copied `copies_per_side` x `copies_per_side` times on a grid
    `gap_m` (m) apart (ids prefixed "t<k>-"); the plan rasters are the original's (first copy)."""
    building = copy.deepcopy(state.building)
    ends = np.array([p for w in building.walls for p in (w.start, w.end)])
    span = ends.max(axis=0) - ends.min(axis=0) + gap_m
    shifted = lambda points, shift: [list(np.add(p, shift)) for p in points]  # noqa: E731
    lists = {name: [] for name in ("walls", "openings", "spaces", "slabs")}
    for k in range(copies_per_side ** 2):
        shift, tag = span * [k % copies_per_side, k // copies_per_side], f"t{k}-"
        lists["walls"] += [dataclasses.replace(w, id=tag + w.id, start=list(np.add(w.start, shift)),
                                               end=list(np.add(w.end, shift))) for w in building.walls]
        lists["openings"] += [dataclasses.replace(o, id=tag + o.id, wall_id=tag + o.wall_id) for o in building.openings]
        for name in ("spaces", "slabs"):
            lists[name] += [dataclasses.replace(e, id=tag + e.id, outline=shifted(e.outline, shift))
                            for e in getattr(building, name)]
    return dataclasses.replace(state, building=dataclasses.replace(building, **lists))


def write_office_laz(path: str, seed: int = 16, storeys: int = 4) -> None:
    """The 4-storey office of issue 16 (realistic_spec(seed, storeys)) as a LAZ in survey coordinates."""
    import laspy
    import tempfile
    from bench.bench_realistic import simulate_case
    # without the stray and glitch points: a glitch at the survey's zero does not fit LAZ's integers
    cloud, _, _ = simulate_case(seed, None, storeys, False, os.path.join(tempfile.gettempdir(), "cloud2ifc-bench-realistic"))
    xyz = cloud.xyz.astype(np.float64) + cloud.origin
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.floor(xyz.min(axis=0))
    points = laspy.ScaleAwarePointRecord.zeros(len(xyz), header=header)
    points.x, points.y, points.z = xyz.T
    with laspy.open(path + ".tmp", mode="w", header=header, do_compress=True) as writer:
        writer.write_points(points)
    os.replace(path + ".tmp", path)


def wait_drawn_ahead(window) -> tuple[float, float]:
    """Spin the event loop until the window has drawn every storey ahead: (seconds, the longest
    gap between two 20 ms ticks of a timer meanwhile, i.e. how long the window stalled)."""
    from PySide6.QtCore import QEventLoop, QTimer
    loop, ticks = QEventLoop(), []
    timer = QTimer()
    timer.timeout.connect(lambda: (ticks.append(time.perf_counter()), window._prepare_timer.isActive() or loop.quit()))
    started = time.perf_counter()
    timer.start(20)
    loop.exec()
    timer.stop()
    return time.perf_counter() - started, max((b - a for a, b in zip(ticks, ticks[1:])), default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=float, default=10e6)
    parser.add_argument("--office", action="store_true", help="the simulated 4-storey office of issue 16")
    parser.add_argument("--tiled-building", type=int, default=0, metavar="N",
                        help="open no scan: show the demo's building copied N x N times (review times only)")
    args = parser.parse_args()
    points = int(args.points)
    path = "/tmp/cloud2ifc_gui_bench_office.laz" if args.office else f"/tmp/cloud2ifc_gui_bench_{points}.laz"
    if args.office and not os.path.isfile(path):
        write_office_laz(path)
    elif not args.tiled_building and not os.path.isfile(path):
        from bench.bench_pipeline import make_tiled_laz
        make_tiled_laz(path, points)
    from PySide6.QtCore import QEventLoop, QSettings, QTimer
    from cloud2ifc.gui.app import create_main_window
    window = create_main_window(QSettings("/tmp/cloud2ifc_gui_bench.ini", QSettings.IniFormat))
    window._ask_save_changes = lambda: "discard"
    window.resize(1800, 1100)
    window.show()

    def wait(start):
        loop, got = QEventLoop(), []
        window.pipelineFinished.connect(lambda status: (got.append(status), loop.quit()))
        ticks = []
        timer = QTimer()
        timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
        timer.start(20)
        started = time.perf_counter()
        start()
        loop.exec()
        timer.stop()
        seconds = time.perf_counter() - started
        gaps = max(b - a for a, b in zip(ticks, ticks[1:])) if len(ticks) > 1 else seconds
        return got[0], seconds, gaps

    if args.tiled_building:
        from cloud2ifc.engine import RESOURCES, pipeline
        from cloud2ifc.engine.io import read_cloud
        from cloud2ifc.engine.params import Params
        print(f"load average {os.getloadavg()[0]:.1f}; the demo's building {args.tiled_building} x "
              f"{args.tiled_building} times")
        window.show_state(tiled_state(pipeline.run(read_cloud(RESOURCES / "demo" / "demo_scan.laz"), Params()),
                                      args.tiled_building))
        building = window.project.building
        print(f"{len(building.storeys)} storeys, {len(building.walls)} walls, {len(building.openings)} openings, "
              f"{len(building.spaces)} spaces")
    else:
        print(f"load average {os.getloadavg()[0]:.1f}; {path}")
        status, seconds, gap = wait(lambda: window.open_path(path))
        building = window.project.building
        if status != "finished":
            raise SystemExit(f"open {status} after {seconds:.1f} s:\n" + "\n".join(window.log_panel.lines[-5:]))
        print(f"open to first plan view: {seconds:.1f} s ({status}; {len(building.storeys)} storeys, "
              f"{len(building.walls)} walls, {len(building.openings)} openings; longest GUI stall {gap:.2f} s)")
        print("  stages: " + ", ".join(f"{k} {v:.1f}s" for k, v in window.project.state.timings.items()))
    seconds, gap = wait_drawn_ahead(window)
    print(f"storeys drawn ahead: {seconds:.1f} s (longest GUI stall {gap:.2f} s)")
    n = len(building.storeys)
    for what, index in ([(f"storey step to {k + 1} of {n}, first visit", k) for k in range(1, n)]
                        + [("storey step back", n - 2), ("storey step again", n - 1), ("to the first", 0)]):
        t0 = time.perf_counter()
        window.set_current_storey(index)
        window.plan_view.grab()                   # what the plan's paint takes
        print(f"{what}: {window.timings['storey step'] * 1000:.0f} ms, "
              f"{(time.perf_counter() - t0) * 1000:.0f} ms with the plan painted")
    wall = max(building.walls_of(building.storeys[0].id), key=lambda w: w.length)
    for what, act in (("select a wall", lambda: window.select_element(wall.id)),
                      ("select the storey's walls and openings", window.review.select_storey),
                      ("accept the selection (one undo step)", lambda: window.set_selected_status("accepted")),
                      ("undo it", window.undo_stack.undo),
                      ("reject one wall (model checks included)", lambda: (window.select_element(wall.id),
                                                                          window.set_selected_status("rejected"))),
                      ("move it 0.1 m (joined ends follow)", lambda: window._on_wall_moved(wall.id, "wall", 0.0, 0.1))):
        t0 = time.perf_counter()
        act()
        acted = time.perf_counter() - t0
        window.plan_view.grab()
        print(f"{what}: {acted * 1000:.0f} ms, {(time.perf_counter() - t0) * 1000:.0f} ms with the plan painted "
              f"({len(window.selection)} selected)")
    if args.tiled_building:
        window.close()
        return
    z = window.project.state.cloud.xyz[:, 2]
    first = building.storeys[0]
    storey_points = np.count_nonzero((z >= first.elevation) & (z < first.elevation + first.height))
    window.parameters.set_value("openings", "min_width_m", 0.45)
    status, seconds, gap = wait(lambda: window.rerun_from_group("openings"))
    print(f"opening re-run: {seconds:.2f} s to the redrawn views ({status}; openings stage "
          f"{window.project.state.timings['openings']:.2f} s, spaces {window.project.state.timings['spaces']:.2f} s;"
          f" the first storey holds {storey_points / 1e6:.1f} M points)")
    window.close()


if __name__ == "__main__":
    main()

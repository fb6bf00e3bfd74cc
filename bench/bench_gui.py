"""Times a user sees in the desktop app (offscreen): scan open to the first plan view, one storey
step, selecting and reviewing (one wall, a whole storey, batch accept and undo, a reject, a move),
and the re-run after changing an opening param, on a tiled copy of the demo building.

    QT_QPA_PLATFORM=offscreen /work/venv/bin/python -m bench.bench_gui [--points 10000000]

The LAZ is written once to /tmp (bench.bench_pipeline.make_tiled_laz). The load average is printed
because the machine may be shared.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=float, default=10e6)
    args = parser.parse_args()
    points = int(args.points)
    from bench.bench_pipeline import make_tiled_laz
    path = f"/tmp/cloud2ifc_gui_bench_{points}.laz"
    if not os.path.isfile(path):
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

    print(f"load average {os.getloadavg()[0]:.1f}; {path}")
    status, seconds, gap = wait(lambda: window.open_path(path))
    building = window.project.building
    if status != "finished":
        raise SystemExit(f"open {status} after {seconds:.1f} s:\n" + "\n".join(window.log_panel.lines[-5:]))
    print(f"open to first plan view: {seconds:.1f} s ({status}; {len(building.storeys)} storeys, "
          f"{len(building.walls)} walls, {len(building.openings)} openings; longest GUI stall {gap:.2f} s)")
    print("  stages: " + ", ".join(f"{k} {v:.1f}s" for k, v in window.project.state.timings.items()))
    window.next_storey()
    window.previous_storey()
    print(f"storey step: {window.timings['storey step'] * 1000:.0f} ms")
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
        print(f"{what}: {(time.perf_counter() - t0) * 1000:.0f} ms ({len(window.selection)} selected)")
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

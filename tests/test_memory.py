"""Memory and time bounded for any input: far points ignored and reported, the memory budget
planned before rasters are made, and "no building here" said in one line (exit 2)."""
import contextlib
import os
import subprocess
import sys
import textwrap
import threading
import tracemalloc

import numpy as np
import pytest

from cloud2ifc.engine import pipeline
from cloud2ifc.engine.core.extent import dense_part
from cloud2ifc.engine.core.memory import MemoryBudget, fit_cell, resident_bytes
from cloud2ifc.engine.errors import MemoryBudgetError, NoBuildingError
from cloud2ifc.engine.io import write_las
from cloud2ifc.engine.model import PointCloud
from cloud2ifc.engine.params import Params


@pytest.fixture(scope="module")
def building(simulated):
    """A one-storey simulated building, thinned so that each run takes a few seconds."""
    cloud, truth = simulated("simple", 3, 1)
    return cloud.subset(np.random.default_rng(0).random(len(cloud)) < 0.35), truth


def airborne_tile(n: int = 37_805, seed: int = 0) -> np.ndarray:
    """(n, 3) points like an airborne LiDAR tile: 1 km x 0.76 km of rolling terrain 12-266 m high
    with a few flat roofs on it, one return per 20 m2."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 1000, n), rng.uniform(0, 760, n)
    z = 12 + 120 * (1 + np.sin(x / 160) * np.cos(y / 210)) + rng.normal(0, 0.2, n)
    roofs = (np.abs((x % 200) - 100) < 15) & (np.abs((y % 190) - 95) < 10)
    z[roofs] += 9.0
    return np.column_stack([x, y, z])


def cli_in_child(args: list[str]) -> tuple[subprocess.CompletedProcess, float, float]:
    """cloud2ifc-run `args` in a fresh interpreter: (the process, the run's seconds once the
    modules are imported (their import alone takes seconds on a loaded machine), its peak resident MB)."""
    # the peak is the program's own (VmHWM): ru_maxrss would start at the size of the pytest process
    # the child was forked from
    code = textwrap.dedent("""
        import sys, time
        from cloud2ifc.engine import cli, io, pipeline
        from cloud2ifc.engine.core.memory import peak_resident_bytes
        started = time.perf_counter()
        try:
            code = cli.main(sys.argv[1:])
        finally:
            peak_mb = peak_resident_bytes() / 2**20
            print(f"RUN_S {time.perf_counter() - started:.2f} PEAK_MB {peak_mb:.0f}", file=sys.stderr)
        sys.exit(code)
    """)
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300)
    figures = done.stderr.rsplit("RUN_S", 1)[1].split()
    return done, float(figures[0]), float(figures[2])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the peak from /proc/self/status")
def test_a_sparse_kilometre_tile_says_no_building_within_seconds_and_little_memory(tmp_path):
    path = tmp_path / "tile.las"
    write_las(str(path), PointCloud(airborne_tile(), np.array([512_000.0, 5_430_000.0, 0.0])))
    done, seconds, peak_mb = cli_in_child([str(path), "-o", str(tmp_path / "tile.ifc"), "--quiet"])
    lines = [line for line in done.stderr.splitlines() if not line.startswith("RUN_S")]
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and "no building here" in lines[0] and str(path) in lines[0], lines
    assert "1000 x 760" in lines[0] and "spacing 4.5 m" in lines[0], lines[0]
    assert not (tmp_path / "tile.ifc").exists()
    assert seconds < 10, f"{seconds:.1f} s"
    assert peak_mb < 1024, f"{peak_mb:.0f} MB"


def test_a_terrain_with_no_walls_is_no_building():
    rng = np.random.default_rng(1)
    n = 200_000
    xyz = np.column_stack([rng.uniform(0, 30, n), rng.uniform(0, 20, n), rng.normal(0, 0.005, n)])
    with pytest.raises(NoBuildingError, match="no building here: 200000 points over 30 x 20 x 0 m.*spacing"):
        pipeline.run(PointCloud(xyz, source="terrain.xyz"))


def with_points(cloud: PointCloud, extra_local: np.ndarray) -> PointCloud:
    return PointCloud(np.vstack([cloud.xyz, extra_local.astype(np.float32)]), cloud.origin, source="strays.las")


@contextlib.contextmanager
def one_core():
    """This process (and the processes it starts) on one CPU core: the stages then prepare their
    chunks on one thread, and a run's peak no longer depends on how the threads happened to
    interleave (up to two chunks' results more or less in flight)."""
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("needs os.sched_setaffinity (Linux)")
    cores = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cores)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cores)


def traced_run(source, params: Params | None = None):
    """(state, peak bytes numpy and Python allocated during the run), on one core."""
    with one_core():
        tracemalloc.start()
        try:
            state = pipeline.run(source, params)
            return state, tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()


def test_far_points_and_glitches_at_the_origin_change_nothing_and_are_reported(building):
    cloud, truth = building
    survey = PointCloud(cloud.xyz, cloud.origin + np.array([512_000.0, 5_430_000.0, 240.0]))
    plain, plain_peak = traced_run(survey)
    assert len(plain.building.walls) >= len(truth.walls) - 1
    rng = np.random.default_rng(2)
    clusters = np.repeat(rng.uniform(-5000, 5000, (6, 3)) * [1, 1, 0.001], 10, axis=0) + rng.normal(0, 0.05, (60, 3))
    glitches = np.tile(-survey.origin, (10, 1))           # world (0, 0, 0)
    # the 10 glitches are one point repeated: 9 go as exact duplicates, the 10th as a far point
    for extra, count, distance in ((clusters, 60, "km"), (glitches, 1, "km")):
        state, peak = traced_run(with_points(survey, extra))
        b = state.building
        assert [(w.start, w.end, w.thickness) for w in b.walls] == \
            [(w.start, w.end, w.thickness) for w in plain.building.walls]
        assert [s.elevation for s in b.storeys] == [s.elevation for s in plain.building.storeys]
        far = [w for w in b.warnings if "far points ignored" in w]
        assert len(far) == 1 and far[0].startswith(f"{count} far points") and distance in far[0], b.warnings
        assert peak <= 1.1 * plain_peak, f"{peak / 2**20:.0f} MB with far points, {plain_peak / 2**20:.0f} MB without"


def test_dense_part_keeps_a_second_building_and_drops_a_tree():
    rng = np.random.default_rng(3)
    main = rng.uniform([0, 0, 0], [30, 20, 6], (60_000, 3))
    second = rng.uniform([60, 0, 0], [80, 15, 6], (30_000, 3))   # 30 m away, half the points
    tree = rng.normal([300, 40, 5], 1.5, (500, 3))               # 300 m away, dense but small
    keep, far = dense_part(np.vstack([main, second, tree]).astype(np.float32), min_density_m2=25)
    assert keep[:90_000].all() and not keep[90_000:].any()
    # distances from the kept box, which reaches x = 80 m
    assert far.count == 500 and far.groups == 1 and 210 < far.distance_m[0] < far.distance_m[1] < 230


def test_fit_cell_coarsens_within_the_budget_and_says_so_or_stops():
    held = resident_bytes()
    budget = MemoryBudget(held + 50 * 2**20)                     # 50 MB beyond what the process holds
    need = lambda cell: int(200 * 2**20 * (0.02 / cell) ** 2)   # noqa: E731  200 MB at 2 cm
    cell, note = fit_cell(budget, "plan: wall band rasters", need, 0.02, 0.1, (120.0, 80.0), "scan.las")
    assert cell == pytest.approx(0.04) and "cell raised to 4 cm" in note and "120 x 80 m" in note
    with pytest.raises(MemoryBudgetError, match=r"scan.las: plan: wall band rasters: 120 x 80 m at 2 cm .*budget"):
        fit_cell(budget, "plan: wall band rasters", need, 0.02, 0.02, (120.0, 80.0), "scan.las")


def test_a_budget_below_what_the_run_needs_stops_early_with_one_line(building):
    cloud, _ = building
    params = Params()
    params.io.memory_budget_gb = 0.05       # less than the process already holds
    with pytest.raises(MemoryBudgetError) as info:
        pipeline.run(PointCloud(cloud.xyz, cloud.origin, source="scan.las"), params)
    message = str(info.value)
    assert message.startswith("scan.las: slabs: surface rasters:") and "\n" not in message
    assert "GB" in message and "io.memory_budget_gb" in message


@pytest.mark.slow
def test_peak_memory_does_not_grow_when_the_machine_is_busy(building, tmp_path):
    """A large LAS read by worker processes, once on a quiet and once on a busy process (a thread
    burning CPU and holding the GIL slows the merging of their results): the peak stays within
    10 %. (About a minute: two runs, each starting its worker processes.)"""
    cloud, _ = building
    path = tmp_path / "scan.las"
    write_las(str(path), cloud)
    params = Params()
    params.io.thin_above_points = len(cloud) // 4   # read by 2 workers, thinned while read
    params.io.jobs = 2
    params.io.chunk_points = 10_000   # many ranges: without a bound their results would pile up here

    def peak(busy: bool) -> int:
        stop = threading.Event()

        def burn() -> None:
            while not stop.is_set():
                sum(i * i for i in range(10_000))
        burner = threading.Thread(target=burn, daemon=True)
        if busy:
            burner.start()
        try:
            state, traced = traced_run(str(path), params)
            assert state.building.walls
            return traced
        finally:
            stop.set()
            if busy:
                burner.join()

    quiet, busy = peak(False), peak(True)
    assert busy <= 1.1 * quiet, f"{busy / 2**20:.0f} MB busy, {quiet / 2**20:.0f} MB quiet"


def test_a_survey_las_with_glitches_at_the_origin_is_read_in_metres(building, tmp_path):
    """A building 400 m above sea level in survey coordinates, with ten glitch returns at (0, 0, 0)
    at the end of the file: the span of all points looks like millimetres, the building's does not."""
    cloud, truth = building
    origin = cloud.origin + np.array([512_000.0, 430_000.0, 400.0])
    path = tmp_path / "survey.las"
    write_las(str(path), PointCloud(np.vstack([cloud.xyz, np.tile(-origin, (10, 1))]), origin))
    b = pipeline.run(str(path)).building
    assert not any("millimetres" in w for w in b.warnings), b.warnings
    # one far point: the other 9 glitches repeat it and go as exact duplicates
    assert any(w.startswith("1 far points ignored") for w in b.warnings), b.warnings
    assert len(b.storeys) == len(truth.storeys)
    assert b.storeys[0].elevation + b.origin[2] == pytest.approx(truth.storeys[0].elevation + origin[2], abs=0.02)


def test_wall_face_arrays_are_planned_against_the_budget_before_they_are_made():
    """A ring of wall pixels round a 90 m square: the face arrays would take about 50 MB."""
    from cloud2ifc.engine.core.rasters import Grid
    from cloud2ifc.engine.core.zhist import ZHistogram
    from cloud2ifc.engine.model import Storey
    from cloud2ifc.engine.stages.walls.accumulate import FaceAccumulator
    grid = Grid(0.0, 0.0, 0.1, 1000, 1000)
    labels = np.full((1000, 1000), -1, np.int8)
    labels[50:950, 50:950] = 0
    labels[60:940, 60:940] = -1
    hist = ZHistogram(0.01)
    hist.add(np.array([[0.0, 0.0, 0.0], [100.0, 100.0, 3.0]], np.float32))
    storeys = [Storey(id="S0", elevation=0.0, height=3.0, wall_band_bottom_m=1.2, wall_band_top_m=2.7)]
    extent = (np.array([5.0, 95.0]), np.array([5.0, 95.0]))
    args = (grid, hist, storeys, [labels], [[0.0]], [extent])
    with pytest.raises(MemoryBudgetError, match=r"scan.las: wall face arrays \(1 storeys over 100 x 100 m at "
                                                 r"10 x 1 cm bins\) need 0\.\d GB.*io.memory_budget_gb"):
        FaceAccumulator(*args, budget=MemoryBudget(resident_bytes() + 10 * 2**20), source="scan.las")
    FaceAccumulator(*args, budget=MemoryBudget(resident_bytes() + 2**30))


def test_chunks_of_a_large_file_shrink_to_fit_the_budget_or_stop():
    from cloud2ifc.engine.core.memory import fit_chunk_points
    assert fit_chunk_points(MemoryBudget(resident_bytes() + 2**34), 2_000_000, 3) == (2_000_000, None)
    chunk, note = fit_chunk_points(MemoryBudget(resident_bytes() + 2**30), 2_000_000, 3, "big.laz")
    assert 400_000 < chunk < 600_000 and "3 chunks of 2,000,000 points (io.chunk_points)" in note
    assert fit_chunk_points(MemoryBudget(resident_bytes() + 100 * 2**20), 2_000_000, 3)[0] == 65_536
    with pytest.raises(MemoryBudgetError, match="big.laz: reading big.laz in 3 chunks of 65,536 points need"):
        fit_chunk_points(MemoryBudget(resident_bytes() + 10 * 2**20), 2_000_000, 3, "big.laz")

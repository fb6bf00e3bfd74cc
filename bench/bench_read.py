"""Read speed of every point-cloud format: writes a 5-million-point cloud in each format to a
temporary folder, then reads it with read_cloud and with iter_chunks, each in a fresh process, and
prints million points per second and the process's peak resident memory.

    python bench/bench_read.py [--points 5000000] [--formats las,laz,e57,ply,pcd,pcd-compressed,xyz]
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

WRITERS = {
    "las": ("las", lambda io, p, c: io.write_las(p, c)),
    "laz": ("laz", lambda io, p, c: io.write_las(p, c)),
    "e57": ("e57", lambda io, p, c: io.write_e57(p, c)),
    "ply": ("ply", lambda io, p, c: io.write_ply(p, c)),
    "pcd": ("pcd", lambda io, p, c: io.write_pcd(p, c)),
    "pcd-compressed": ("pcd", lambda io, p, c: io.write_pcd(p, c, data="binary_compressed")),
    "xyz": ("xyz", lambda io, p, c: io.write_xyz(p, c)),
}


def make_cloud(n: int):
    """A survey-coordinate cloud of n points with colour and intensity."""
    from cloud2ifc.engine.model import PointCloud

    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (n, 3)).astype(np.float32) * np.float32([40, 30, 9])
    return PointCloud(xyz, [512_000.0, 5_412_000.0, 300.0], rng.integers(0, 256, (n, 3), dtype=np.uint8),
                      rng.integers(0, 4096, n).astype(np.float32))


def peak_rss_mib() -> float:
    """Peak resident memory of this process (VmHWM; ru_maxrss would include the parent's, inherited over exec)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(path: str, mode: str) -> None:
    """Child process: read `path` once with `mode` and print seconds, points and peak RSS (MiB)."""
    import cloud2ifc.engine.io as io

    base = peak_rss_mib()
    start = time.perf_counter()
    if mode == "read_cloud":
        n = len(io.read_cloud(path))
    else:
        n = sum(len(chunk) for chunk in io.iter_chunks(path))
    seconds = time.perf_counter() - start
    peak = peak_rss_mib()
    print(f"{seconds:.4f} {n} {peak:.0f} {base:.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument("--formats", default=",".join(WRITERS))
    parser.add_argument("--measure", nargs=2, metavar=("PATH", "MODE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        measure(*args.measure)
        return
    import cloud2ifc.engine.io as io

    cloud = make_cloud(args.points)
    print(f"{args.points:,} points; peak RSS of a bare reader process is in the 'base' column")
    print(f"{'format':<15}{'MB':>7}{'write s':>9}{'read_cloud Mpt/s':>18}{'peak MiB':>9}"
          f"{'iter_chunks Mpt/s':>19}{'peak MiB':>9}{'base MiB':>9}")
    with tempfile.TemporaryDirectory() as folder:
        for name in args.formats.split(","):
            ext, writer = WRITERS[name]
            path = os.path.join(folder, f"bench-{name}.{ext}")
            start = time.perf_counter()
            writer(io, path, cloud)
            write_s = time.perf_counter() - start
            row = [f"{name:<15}{os.path.getsize(path) / 1e6:>7.0f}{write_s:>9.1f}"]
            for mode in ("read_cloud", "iter_chunks"):
                out = subprocess.run([sys.executable, __file__, "--measure", path, mode], check=True,
                                     capture_output=True, text=True).stdout.split()
                seconds, n, peak, base = float(out[0]), int(out[1]), float(out[2]), float(out[3])
                assert n == args.points, f"{name}: read {n} points"
                row.append(f"{n / seconds / 1e6:>{18 if mode == 'read_cloud' else 19}.2f}{peak:>9.0f}")
            print("".join(row) + f"{base:>9.0f}", flush=True)
            os.unlink(path)


if __name__ == "__main__":
    main()

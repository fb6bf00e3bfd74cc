"""cloud2ifc-run: the headless job. Scan file(s) in, IFC4 (and optionally a JSON report) out.

Exit codes: 0 success, 2 bad input, a bad output path or bad params (one line on stderr naming the
file or key), 1 internal error or Ctrl-C, 128 + the signal number after SIGTERM or SIGHUP. Output
paths and params are checked before any work; an interrupted write leaves no temporary file.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import time
import traceback

from cloud2ifc.engine import RESOURCES, __version__
from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.core.memory import MemoryBudget
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.outputs import check_outputs
from cloud2ifc.engine.params import Params, ParamsError, check_params, check_params_for_extent, set_value

DEMO_SCAN = RESOURCES / "demo" / "demo_scan.laz"
#: Accepted extensions of each output option.
OUTPUT_EXTENSIONS = {"-o": (".ifc", ".ifczip"), "--report": (".json",)}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cloud2ifc-run",
        description="Detect slabs, storeys, walls, doors, windows and rooms in a building scan "
                    "(E57, LAS/LAZ, PLY, PCD, XYZ/PTS/TXT/CSV) and write an IFC4 model.")
    parser.add_argument("inputs", nargs="*", help="scan file(s); several files are merged")
    parser.add_argument("-o", "--output", help="IFC file to write (.ifc or .ifczip)")
    parser.add_argument("--params", help="TOML params file (see resources/default_params.toml)")
    parser.add_argument("--report", help="write the detected Building and a summary as JSON")
    parser.add_argument("--demo", action="store_true", help=f"use the bundled demo scan ({DEMO_SCAN.name})")
    parser.add_argument("--jobs", type=int, metavar="N",
                        help="processes that decode and thin a large LAS/LAZ scan (io.jobs; 0: one per core, at most 4; "
                             "the result is the same for any N)")
    parser.add_argument("--project-uid", metavar="UID",
                        help="identifier of the project, from which every IFC GlobalId is derived "
                             "(default: params.project.project_uid, else derived from the input files' content)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--version", action="version", version=f"cloud2ifc {__version__}")
    return parser


def summary(state) -> dict:
    """Counts per storey, assumed values, the model checks (engine.checks, on the model as it is),
    timings and the process's peak memory at the end of each stage, for the JSON report."""
    b = state.building
    per_storey = []
    for storey in b.storeys:
        walls = [w for w in b.walls_of(storey.id) if w.status != "rejected"]
        wall_ids = {w.id for w in walls}
        openings = [o for o in b.openings if o.wall_id in wall_ids and o.status != "rejected"]
        per_storey.append({
            "storey": storey.name, "elevation_m": round(storey.elevation, 4), "height_m": round(storey.height, 4),
            "walls": len(walls),
            "doors": sum(o.kind == "door" for o in openings),
            "windows": sum(o.kind == "window" for o in openings),
            "spaces": len(b.spaces_of(storey.id)),
            **({"left_out": storey.left_out} if storey.left_out else {}),   # a level that is no storey
        })
    assumed = [{"id": e.id, "assumed": e.assumed}
               for group in (b.storeys, b.slabs, b.walls, b.openings, b.spaces) for e in group if e.assumed]
    return {"software_version": b.software_version, "sources": state.sources,
            "points_read": state.diagnostics.get("read", {}).get("points_in_files"),
            "points_after_reading": None if state.raw_cloud is None else len(state.raw_cloud),
            "points_after_preprocessing": None if state.cloud is None else len(state.cloud),
            "storeys": per_storey, "slabs": len(b.slabs), "assumed": assumed, "warnings": b.warnings,
            "memory_budget_gb": round(MemoryBudget.of(b.params.get("io", {}).get("memory_budget_gb", 0.0)).limit_bytes
                                      / 2**30, 2),
            "checks": check_model(b).to_dict(),
            "timings_s": {k: round(v, 3) for k, v in state.timings.items()},
            "peak_memory_mb": {k: round(v) for k, v in state.peak_memory_mb.items()}}


def _progress_printer(quiet: bool):
    last = {"stage": None, "t": 0.0}

    def progress(fraction: float, stage: str) -> None:
        now = time.monotonic()
        if quiet or (stage == last["stage"] and now - last["t"] < 1.0):
            return
        last.update(stage=stage, t=now)
        print(f"[{fraction * 100:5.1f} %] {stage}", file=sys.stderr, flush=True)
    return progress


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C so that a write in progress removes its temporary file."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _terminate_like_interrupt():
    def raise_terminated(signum, frame):
        raise Terminated(signum)
    previous = {sig: signal.signal(sig, raise_terminated) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    inputs = list(args.inputs)
    if args.demo:
        inputs.append(str(DEMO_SCAN))
    if not inputs:
        print("cloud2ifc-run: no input: give a scan file or --demo", file=sys.stderr)
        return 2
    if not args.output and not args.report:
        print("cloud2ifc-run: nothing to write: give -o OUT.ifc and/or --report R.json", file=sys.stderr)
        return 2
    with _terminate_like_interrupt():
        return _run(args, inputs)


def _run(args, inputs: list[str]) -> int:
    try:
        targets, notes = check_outputs({"-o": args.output, "--report": args.report},
                                       inputs + ([args.params] if args.params else []), OUTPUT_EXTENSIONS)
        for note in notes:
            print(f"cloud2ifc-run: note: {note}", file=sys.stderr)
        params = Params.from_toml(args.params) if args.params else Params()
        if args.jobs is not None:
            set_value(params.io, "io", "jobs", args.jobs, source="--jobs")
        check_params(params, args.params or "params")
        from cloud2ifc.engine import pipeline
        from cloud2ifc.engine.core.voxels import column_bounds
        # read first: cells and voxels too small for the cloud's extent are refused before any raster
        progress = _progress_printer(args.quiet)
        read_share = pipeline.STAGE_TABLE[0].weight / sum(stage.weight for stage in pipeline.STAGE_TABLE)

        def reading(fraction: float, stage: str) -> None:
            if stage != "done":   # the run goes on
                progress(fraction * read_share, stage)

        def detecting(fraction: float, stage: str) -> None:
            progress(read_share + fraction * (1 - read_share), stage)
        state = pipeline.run(inputs, params, progress=reading, stop_after="read")
        lo, hi = column_bounds(state.raw_cloud.xyz)
        check_params_for_extent(params, hi - lo, args.params or "params", rasters=False)
        # rasters are sized by the cloud without its far points, which preprocess drops
        state = pipeline.run(state=state, params=params, progress=detecting, start_stage="preprocess",
                             stop_after="preprocess")
        lo, hi = column_bounds(state.cloud.xyz)
        check_params_for_extent(params, hi - lo, args.params or "params")
        state = pipeline.run(state=state, params=params, progress=detecting, start_stage="slabs")
        if "-o" in targets:
            from cloud2ifc.engine.ifc.write import write_ifc_of_inputs
            with _output_errors(args.output):
                write_ifc_of_inputs(state.building, targets["-o"], params, inputs, args.project_uid or "")
        if "--report" in targets:
            from cloud2ifc.engine.model import write_atomically
            report = {"summary": summary(state), "building": state.building.to_dict()}
            with _output_errors(args.report):
                write_atomically(targets["--report"], json.dumps(report, indent=1))
    except (InputError, ParamsError) as exc:
        print(f"cloud2ifc-run: {exc}", file=sys.stderr)
        return 2
    except Terminated as exc:
        print(f"cloud2ifc-run: terminated by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("cloud2ifc-run: interrupted", file=sys.stderr)
        return 1
    except Exception:  # an internal error: show it, with the traceback, and say so by the exit code
        traceback.print_exc()
        print("cloud2ifc-run: internal error (see above)", file=sys.stderr)
        return 1
    if not args.quiet:
        s = summary(state)
        for row in s["storeys"]:
            print(f"{row['storey']}: +{row['elevation_m']:.2f} m, {row['walls']} walls, {row['doors']} doors, "
                  f"{row['windows']} windows, {row['spaces']} spaces"
                  + (f" (left out: {row['left_out']}; not written as a storey)" if "left_out" in row else ""),
                  file=sys.stderr)
        for warning in s["warnings"]:
            print(f"warning: {warning}", file=sys.stderr)
        for path in (args.output, args.report):
            if path:
                print(f"wrote {path}", file=sys.stderr)
    return 0


@contextlib.contextmanager
def _output_errors(path: str):
    """Any OSError while writing an output (disk full, permissions changed during the run) is bad
    output, reported in one line naming the path."""
    try:
        yield
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None


if __name__ == "__main__":
    sys.exit(main())

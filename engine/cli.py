"""cloud2ifc-run: the headless job. Scan file(s) in, IFC4 (and optionally a JSON report) out.

Exit codes: 0 success, 2 bad input (one line on stderr naming the file), 1 internal error.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import traceback

from cloud2ifc.engine import RESOURCES, __version__
from cloud2ifc.engine.checks import check_model
from cloud2ifc.engine.errors import InputError
from cloud2ifc.engine.params import Params, ParamsError, set_value

DEMO_SCAN = RESOURCES / "demo" / "demo_scan.laz"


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
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--version", action="version", version=f"cloud2ifc {__version__}")
    return parser


def summary(state) -> dict:
    """Counts per storey, assumed values, the model checks (engine.checks, on the model as it is) and
    timings per stage, for the JSON report."""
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
        })
    assumed = [{"id": e.id, "assumed": e.assumed}
               for group in (b.storeys, b.slabs, b.walls, b.openings, b.spaces) for e in group if e.assumed]
    return {"software_version": b.software_version, "sources": state.sources,
            "points_read": None if state.raw_cloud is None else len(state.raw_cloud),
            "points_after_preprocessing": None if state.cloud is None else len(state.cloud),
            "storeys": per_storey, "slabs": len(b.slabs), "assumed": assumed, "warnings": b.warnings,
            "checks": check_model(b).to_dict(),
            "timings_s": {k: round(v, 3) for k, v in state.timings.items()}}


def _progress_printer(quiet: bool):
    last = {"stage": None, "t": 0.0}

    def progress(fraction: float, stage: str) -> None:
        now = time.monotonic()
        if quiet or (stage == last["stage"] and now - last["t"] < 1.0):
            return
        last.update(stage=stage, t=now)
        print(f"[{fraction * 100:5.1f} %] {stage}", file=sys.stderr, flush=True)
    return progress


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
    try:
        from cloud2ifc.engine import pipeline
        params = Params.from_toml(args.params) if args.params else Params()
        if args.jobs is not None:
            set_value(params.io, "io", "jobs", args.jobs, source="--jobs")
        state = pipeline.run(inputs, params, progress=_progress_printer(args.quiet))
        if args.output:
            from cloud2ifc.engine.ifc import write_ifc
            write_ifc(state.building, args.output, params)
        if args.report:
            from cloud2ifc.engine.model import write_atomically
            report = {"summary": summary(state), "building": state.building.to_dict()}
            write_atomically(args.report, json.dumps(report, indent=1))
    except (InputError, ParamsError) as exc:
        print(f"cloud2ifc-run: {exc}", file=sys.stderr)
        return 2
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
                  f"{row['windows']} windows, {row['spaces']} spaces", file=sys.stderr)
        for warning in s["warnings"]:
            print(f"warning: {warning}", file=sys.stderr)
        for path in (args.output, args.report):
            if path:
                print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

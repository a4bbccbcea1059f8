"""`jaxflight firing-table CASE --elevations-mil A:B:STEP [--out FILE.csv] [--json]`: one
batched run of a `[launch]` case over quadrant elevations."""

import argparse
import json
import sys
import time

import numpy as np


def parse_elevations_mil(text: str) -> np.ndarray:
    """`A:B:STEP` (mil, both ends included when on the grid) or `A,B,C` to an array of mil."""
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            a, b, step = parts
            if step <= 0 or b < a:
                raise argparse.ArgumentTypeError(
                    f"--elevations-mil {text!r}: need A <= B and STEP > 0 (mil), e.g. 100:1200:50."
                )
            n = int(np.floor((b - a) / step + 1e-9)) + 1
            return a + step * np.arange(n)
        return np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--elevations-mil {text!r}: give A:B:STEP or a comma list, in mil (6400 per turn)."
        ) from None


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `firing-table` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "firing-table",
        help="a firing table of a [launch] case over elevations (one batched run)",
        description="Fly a trajectory case at each quadrant elevation (all shots in one "
        "batched, compiled run) and tabulate elevation, range, time of flight, drift, maximum "
        "height, impact speed and angle and the result code of each shot.",
    )
    p.add_argument("case", help="trajectory case file (TOML) or embedded case name")
    p.add_argument(
        "--elevations-mil",
        required=True,
        type=parse_elevations_mil,
        help="quadrant elevations in mil (6400 per turn): A:B:STEP or A,B,C",
    )
    p.add_argument("--out", help="write the table to FILE.csv (default: print CSV to stdout)")
    p.add_argument("--json", action="store_true", help="print the table as JSON (with units)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ._files import check_output_path
    from ._results import RESULTS
    from ._trajectory import FIRING_TABLE_COLUMNS, check_elevations, firing_table, mil_to_rad
    from ._trajectory_cli import load_trajectory_case

    if args.out:
        check_output_path(args.out, suffixes=(".csv",), what="--out")
    elevations = check_elevations(mil_to_rad(args.elevations_mil))
    case = load_trajectory_case(args.case)
    t0 = time.perf_counter()
    table = firing_table(case, elevations)
    rows = table.rows()
    wall = time.perf_counter() - t0
    units = {**FIRING_TABLE_COLUMNS, **case.model().summary_units}
    n_bad = int(np.sum(rows["result"] != RESULTS.code(RESULTS.successful)))
    if args.out:
        table.to_csv(args.out, units=units)
    if args.json:
        out = {
            k: ([RESULTS.name(int(c)) for c in v] if k == "result" else v.tolist())
            for k, v in rows.items()
        }
        info = {"case": str(case.source), "model": case.run.model, "wall_time_s": round(wall, 3)}
        info.update(table=out, units={k: units.get(k, "1") for k in rows})
        print(json.dumps(info, indent=2, allow_nan=False))
    elif not args.out:
        from ._output import csv_header

        keys = list(rows)
        print(",".join(csv_header(k, units.get(k, "1")) for k in keys))
        for i in range(len(rows["elevation"])):
            print(
                ",".join(
                    RESULTS.name(int(rows[k][i])) if k == "result" else f"{rows[k][i]:.10g}"
                    for k in keys
                )
            )
    else:
        print(f"wrote {args.out}: {len(elevations)} elevations in {wall:.2f} s")
    if n_bad:
        print(
            f"jaxflight firing-table: warning: {n_bad} shot(s) did not land (result column); "
            "raise [run] duration for shots with result max_duration.",
            file=sys.stderr,
        )
        return 3
    return 0

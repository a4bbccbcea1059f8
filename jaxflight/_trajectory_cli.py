"""`jaxflight trajectory CASE [--json] [--out FILE.csv|.nc] [--plot FILE.png]`: one
trajectory of a `[launch]` case from the muzzle to impact, with its impact summary."""

import argparse
import json
import sys
import time


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `trajectory` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "trajectory",
        help="fly a [launch] case to impact: range, drift, time of flight, summit, impact",
        description="Integrate a trajectory case ([launch] table; model point_mass, six_dof, "
        "...) to ground impact. Prints range, drift (positive right), time of flight, "
        "maximum height, impact speed and angle, the maximum total angle of attack (models "
        "with yaw) and the result code.",
    )
    p.add_argument("case", help="trajectory case file (TOML) or embedded case name")
    p.add_argument("--json", action="store_true", help="print a JSON summary (with units)")
    p.add_argument(
        "--out", help="write histories to FILE.csv (units in the header) or FILE.nc (netCDF)"
    )
    p.add_argument("--plot", help="plot height and drift against range (and yaw) to FILE.png")
    p.set_defaults(func=run)
    return p


def load_trajectory_case(name: str):
    """A case by file name or embedded name, checked to be a trajectory case."""
    from ._case import CaseError, load_case

    case = load_case(name)
    if not hasattr(case.initial, "elevation"):
        raise CaseError(
            f"{name}: model {case.run.model!r} is not a trajectory model; give a case with a "
            "[launch] table (model point_mass, six_dof, ...)."
        )
    return case


#: Summary keys every trajectory command reports (units from the model).
SUMMARY_KEYS = (
    "range",
    "drift",
    "time_of_flight",
    "max_height",
    "impact_speed",
    "impact_angle",
    "max_total_aoa_deg",
)


def trajectory_summary(case, sol, wall: float) -> dict:
    """The JSON summary of one trajectory run (keys `SUMMARY_KEYS`, `result`, `units`)."""
    import numpy as np

    from ._results import RESULTS

    model = case.model()
    values = model.summaries(sol)
    code = int(sol.result)
    info = {"result": RESULTS.name(code)}
    info["message"] = (
        "reached the ground" if code == RESULTS.code(RESULTS.successful) else RESULTS.message(code)
    )
    units = {}
    for key in SUMMARY_KEYS:
        if key in values:
            v = float(np.asarray(values[key])) + 0.0
            info[key] = v if np.isfinite(v) else None
            units[key] = model.summary_units[key]
        else:
            info[key] = None  # the model has no angle of attack (a point mass)
    info["num_steps"] = int(sol.stats["num_steps"])
    info["case"] = str(case.source)
    info["model"] = case.run.model
    info["wall_time_s"] = round(wall, 3)
    info["units"] = {**units, "num_steps": "1", "wall_time_s": "s"}
    return info


def run(args) -> int:
    from ._case import read_case_text
    from ._files import check_output_path
    from ._jit import forward_solve
    from ._output import provenance
    from ._trajectory import plot_trajectory, write_trajectory

    if args.out:
        check_output_path(args.out, suffixes=(".nc", ".csv"), what="--out")
    if args.plot:
        check_output_path(args.plot, suffixes=(".png", ".pdf", ".svg"), what="--plot")
    case = load_trajectory_case(args.case)
    t0 = time.perf_counter()
    sol = case.simulate(adjoint=forward_solve())
    sol.result.block_until_ready()
    info = trajectory_summary(case, sol, time.perf_counter() - t0)
    if args.out:
        write_trajectory(sol, args.out, attrs=provenance(case, read_case_text(case.source)))
        info["out"] = args.out
    if args.plot:
        plot_trajectory(sol, args.plot, title=f"{case.source}: {info['result']}")
        info["plot"] = args.plot
    if args.json:
        print(json.dumps(info, indent=2, allow_nan=False))
    else:
        print(f"case              {case.source} (model: {case.run.model})")
        print(f"result            {info['result']} — {info['message']}")
        for key in (*SUMMARY_KEYS, "num_steps", "wall_time_s"):
            if info[key] is not None:
                print(f"{key:<18}{info[key]:.6g} {info['units'].get(key, '')}".rstrip())
        for key in ("out", "plot"):
            if key in info:
                print(f"wrote             {info[key]}")
    if info["result"] != "successful":
        print(
            f"jaxflight trajectory: warning: {info['message']}; the values are those at the end "
            "of the run, not at impact.",
            file=sys.stderr,
        )
        return 3
    return 0

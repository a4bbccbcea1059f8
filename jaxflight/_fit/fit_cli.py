"""`jaxflight fit DATA --case CASE.toml --free Cma,Cmgd2,Clgd4 [--json] [--report DIR]`."""

import argparse
import json
import math
import sys
from pathlib import Path

from .._aerodynamics import COEFFICIENT_DOCS
from .._case import load_case
from .cli_parsing import angle, key_values
from .data import ALL_CHANNELS
from .fitter import LOSSES, fit
from .problem import FREE_NAMES

_FREE_HELP = (
    "; ".join(f"{k}: {v}" for k, v in COEFFICIENT_DOCS.items()) + "; trim: complex trim angle"
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `fit` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "fit",
        help="fit aerodynamic coefficients to range/flight observations",
        description=(
            "Multi-flight output-error fit of aerodynamic coefficients with exact gradients. "
            "DATA is a CSV or netCDF observation file (docs/identification.md); CASE.toml gives "
            "the vehicle, flight condition, the known coefficients and the starting values of "
            "the free ones. Exit status: 0 converged, 1 not converged, 2 bad input."
        ),
        epilog=f"Coefficient names for --free (case [aero] keys): {_FREE_HELP}.",
    )
    p.add_argument("data", help="observation file (.csv or .nc)")
    p.add_argument(
        "--case",
        required=False,
        help="shared case file (TOML); optional for netCDF files that embed one",
    )
    p.add_argument(
        "--free",
        default="Cma,Cmgd2,Clgd4",
        help="comma-separated coefficients to fit (default %(default)s)",
    )
    p.add_argument(
        "--guess", default="", help="starting values NAME=VALUE,... (override the case's [aero])"
    )
    p.add_argument("--bounds", default="", help="bounds NAME=LO:HI,... (either side may be empty)")
    p.add_argument(
        "--sigma",
        default="",
        help="noise sigma per channel, e.g. alpha=0.1deg,roll_angle=0.5deg (rad unless 'deg')",
    )
    p.add_argument("--loss", default="l2", choices=LOSSES, help="l2, or huber/cauchy for outliers")
    p.add_argument("--starts", type=int, default=1, help="number of (batched) starts (default 1)")
    p.add_argument("--model", default=None, help="model name (default: the case's [run] model)")
    p.add_argument(
        "--missing",
        default="error",
        choices=("error", "mask"),
        help="NaN observations: report (default) or mask",
    )
    p.add_argument("--max-iter", type=int, default=40, help="LM iterations per stage")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    verbosity = p.add_mutually_exclusive_group()
    verbosity.add_argument(
        "-v", "--verbose", action="store_true", help="show a progress bar over the fit's stages"
    )
    verbosity.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print only warnings and errors (and the JSON with --json); the exit status tells",
    )
    p.add_argument("--report", default=None, help="directory for summary.txt, fit.json and figures")
    return p


#: χ²/dof above which a fit with given sigmas is rejected: the model or the units are wrong.
CHI2_LIMIT = 25.0


def _float(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: not a number: {text!r}.") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: must be finite, got {text!r}.")
    return v


def _parse(args):
    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    for n in free:
        if n not in FREE_NAMES:
            raise ValueError(
                f"--free: unknown coefficient {n!r}; use case keys: {', '.join(FREE_NAMES)}"
            )
    guess = {
        k: _float(v, f"--guess {k}") for k, v in key_values(args.guess, what="--guess").items()
    }
    bounds = {}
    for k, v in key_values(args.bounds, what="--bounds").items():
        if ":" not in v:
            raise ValueError(f"--bounds {k}: expected LO:HI, got {v!r}")
        lo, hi = v.split(":", 1)
        bounds[k] = (
            _float(lo, f"--bounds {k} (low)") if lo.strip() else None,
            _float(hi, f"--bounds {k} (high)") if hi.strip() else None,
        )
    sigma = {
        k: angle(v) for k, v in key_values(args.sigma, what="--sigma", allowed=ALL_CHANNELS).items()
    }
    return free, guess, bounds, sigma


def run(args) -> int:
    """Run `jaxflight fit` (float64 is enabled by the caller)."""
    from .._files import check_directory
    from .data import plausibility_warnings, read_observations

    try:
        free, guess, bounds, sigma = _parse(args)
        if args.report:
            _check_report_dir(Path(args.report), check_directory)
        case = load_case(args.case) if args.case else None
        data = read_observations(args.data, case, missing=args.missing)
        if data.case is None and all(f.case is None for f in data.flights):
            raise ValueError(
                "no case: give --case CASE.toml (vehicle, flight condition, coefficients)."
            )
        hints = plausibility_warnings(data)
        for h in hints:
            print(f"jaxflight fit: warning: {h}", file=sys.stderr)
        result = fit(
            data,
            free=free,
            guess=guess,
            bounds=bounds,
            sigma=sigma,
            loss=args.loss,
            n_starts=args.starts,
            model=args.model,
            max_iter=args.max_iter,
            progress=args.verbose,
        )
    except (ValueError, argparse.ArgumentTypeError) as e:
        print(f"jaxflight fit: error: {e}", file=sys.stderr)
        return 2
    implausible = result.sigma_basis == "given" and result.chi2_reduced > CHI2_LIMIT
    if args.report:
        from .._files import atomic_output

        out = Path(args.report)
        out.mkdir(exist_ok=True)
        for name, text in (
            ("summary.txt", result.summary() + "\n"),
            ("fit.json", json.dumps(result.to_dict(), indent=2, allow_nan=False) + "\n"),
        ):
            with atomic_output(out / name) as tmp:
                tmp.write_text(text)
        result.plot(out)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2, allow_nan=False))
    elif not args.quiet:
        print(result.summary())
    if implausible:
        causes = hints or [
            "angles in degrees where rad are expected (write `alpha[deg]` etc. in the header)",
            "a wrong --sigma or sigma_<channel> column",
            "a model or a set of free coefficients that cannot describe the data",
        ]
        print(
            f"jaxflight fit: error: chi2/dof = {result.chi2_reduced:.4g} with the given sigmas "
            f"(expected about 1, limit {CHI2_LIMIT:g}): the estimates are not credible. Likely "
            "cause: " + "; ".join(causes) + ".",
            file=sys.stderr,
        )
        return 1
    return 0 if result.converged else 1


def _check_report_dir(out: Path, check_directory) -> None:
    """--report DIR: DIR is a directory or can be created in an existing, writable parent."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--report {str(out)!r} is a file; give a directory (it is created).")
    check_directory(out if out.is_dir() else out.parent, what="--report", target=out)

"""`jaxflight synth CASE.toml --flights N --stations ... --noise ... --out DATA`."""

import argparse
import sys

import numpy as np

from .._case import load_case
from .._models import MODELS
from .cli_parsing import angle, channel_list, key_values, value_range
from .data import CHANNELS, write_observations
from .synth import DEFAULT_NOISE, synthesize


def _stations(text: str):
    """`151` → a count; `0.02s` → a spacing in seconds."""
    t = text.strip().lower()
    try:
        if t.endswith("s"):
            return None, float(t[:-1])
        return int(t), None
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--stations: give a count (e.g. 151) or a spacing in seconds (e.g. 0.02s), got {text!r}"
        ) from None


#: Largest plausible measurement sigma of an angle channel, rad: beyond it the "data" are
#: noise (a yaw sigma above 90°, a roll-angle sigma above 180°).
_NOISE_LIMIT = {"yaw": np.pi / 2, "alpha": np.pi / 2, "beta": np.pi / 2}


def _noise_value(text: str, what: str) -> float:
    """A sigma in degrees (deg/s), or in rad (rad/s) with a `rad` suffix; returned in rad."""
    try:
        v = angle(text, default_unit="deg")
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"--noise {what}: not a number: {text!r}") from None
    if not np.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"--noise {what}: must be >= 0, got {text!r}")
    limit = _NOISE_LIMIT.get(what, np.pi if what != "roll_rate" else np.inf)
    if v > limit:
        raise argparse.ArgumentTypeError(
            f"--noise {what}: {text!r} is {np.degrees(v):.4g} deg, more than "
            f"{np.degrees(limit):.0f} deg: not a measurement sigma (degrees by default, "
            "or rad with a 'rad' suffix)"
        )
    return v


def _noise(text: str) -> dict[str, float]:
    """Sigmas in degrees (deg/s for roll_rate) unless suffixed `rad`: `0.1,0.5` (yaw, roll
    angle) or `alpha=0.1deg,roll_rate=0.02rad,...`; returned in rad (rad/s)."""
    if "=" in text:
        vals = key_values(text, what="--noise", allowed=CHANNELS)
        return {k: _noise_value(v, k) for k, v in vals.items()}
    parts = [s for s in text.split(",") if s.strip()]
    if not 1 <= len(parts) <= 2:
        raise argparse.ArgumentTypeError(
            f"--noise: give YAW[,ROLL] (degrees, or with a 'rad' suffix), got {text!r}"
        )
    yaw = _noise_value(parts[0], "yaw")
    out = {"alpha": yaw, "beta": yaw}
    if len(parts) == 2:
        out["roll_angle"] = _noise_value(parts[1], "roll angle")
    return out


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `synth` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "synth",
        help="make synthetic range data from a case",
        description=(
            "Simulate N flights of CASE.toml with randomised initial conditions (seeded) and "
            "write noisy observations (CSV or netCDF by the --out extension)."
        ),
    )
    p.add_argument("case", help="case file (TOML): vehicle, flight condition, true coefficients")
    p.add_argument("--flights", type=int, default=8, help="number of flights (default 8)")
    p.add_argument(
        "--duration", type=float, default=3.0, help="observed time per flight, s (default 3)"
    )
    p.add_argument(
        "--stations",
        type=_stations,
        default=(151, None),
        help="station count (e.g. 151) or spacing in seconds (e.g. 0.02s); default 151",
    )
    p.add_argument(
        "--noise",
        type=_noise,
        default=None,
        help="noise sigma, in DEGREES (deg/s for roll_rate) unless a value ends in 'rad' "
        "(e.g. 0.002rad): YAW[,ROLL] (α and β, roll angle) or "
        "alpha=..,beta=..,roll_angle=..,roll_rate=..; default 0.1,0.5 (deg). The files "
        "are written in rad and rad/s",
    )
    p.add_argument(
        "--channels",
        type=channel_list,
        default=("alpha", "beta", "roll_angle"),
        help="recorded channels (default alpha,beta,roll_angle)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the initial conditions and noise")
    p.add_argument(
        "--noise-seed", type=int, default=None, help="separate noise seed (default --seed)"
    )
    p.add_argument(
        "--k1",
        type=value_range,
        default=(0.10, 0.25),
        help="nutation amplitude range, rad (default 0.1:0.25)",
    )
    p.add_argument(
        "--k2",
        type=value_range,
        default=(0.0, 0.05),
        help="precession amplitude range, rad (default 0:0.05)",
    )
    p.add_argument(
        "--roll-rate",
        type=value_range,
        default=(0.0, 4.0),
        help="initial roll-rate range, rad/s (default 0:4, below resonance)",
    )
    p.add_argument(
        "--outliers",
        type=float,
        default=0.0,
        help="fraction of gross errors per channel (default 0)",
    )
    p.add_argument(
        "--outlier-scale", type=float, default=30.0, help="outlier size in sigmas (default 30)"
    )
    p.add_argument(
        "--model", default=None, choices=tuple(MODELS), help="generating model (default the case's)"
    )
    p.add_argument("--no-sigma", action="store_true", help="do not write sigma_<channel> columns")
    p.add_argument("--out", required=True, help="output file, .csv or .nc")
    return p


def run(args) -> int:
    """Run `jaxflight synth` (float64 is enabled by the caller)."""
    from .._files import check_output_path

    try:
        check_output_path(
            args.out, suffixes=(".csv", ".nc", ".nc4", ".cdf", ".netcdf"), what="--out"
        )
        case = load_case(args.case)
        stations, spacing = args.stations
        noise = dict(DEFAULT_NOISE)
        if args.noise:
            noise.update(args.noise)
        model = MODELS[args.model]() if args.model else case.model()
        data = synthesize(
            case,
            flights=args.flights,
            duration=args.duration,
            stations=stations,
            spacing=spacing,
            noise=noise,
            channels=args.channels,
            seed=args.seed,
            noise_seed=args.noise_seed,
            k1=args.k1,
            k2=args.k2,
            roll_rate=args.roll_rate,
            outliers=args.outliers,
            outlier_scale=args.outlier_scale,
            model=model,
            write_sigma=not args.no_sigma,
        )
        write_observations(data, args.out)
    except (ValueError, argparse.ArgumentTypeError) as e:
        print(f"jaxflight synth: error: {e}", file=sys.stderr)
        return 2
    n = sum(f.time.size for f in data.flights)
    print(
        f"wrote {len(data.flights)} flights, {n} stations, channels {', '.join(data.channels)} to {args.out}"
    )
    return 0

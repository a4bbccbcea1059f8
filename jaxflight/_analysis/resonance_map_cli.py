"""`jaxflight resonance-map CASE --k1 A:B:N --gamma0 M`: the passage through resonance on a grid."""

import argparse
import json
import math

import numpy as np


def _k1_range(text: str) -> np.ndarray:
    parts = text.split(":")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise ValueError(f"--k1 must read A:B:N (rad, rad, count), e.g. 0.05:0.3:6; got {text!r}.")
    if len(parts) != 3 or n < 1 or not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b < a:
        raise ValueError(f"--k1 A:B:N needs 0 <= A <= B and N >= 1, got {text!r}.")
    return np.linspace(a, b, n) if n > 1 else np.array([a])


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `resonance-map` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "resonance-map",
        help="passage through roll–yaw resonance over a grid of k1 and Gamma0 (integrated "
        "and predicted by the slow flow)",
        description="Integrates (batched engine, coupled model) the passage through "
        "resonance from p = ω₁ (or --roll-rate) over N nutation amplitudes k1 from A to B "
        "and M resonant phases Γ₀ = 4(φ₀ − θ₁) evenly spaced in [0, 2π), no precession, "
        "and classifies each point passed / locked / diverged / undecided / failed, beside "
        "the prediction of the nonlinear resonance slow flow. The case's fin cant must "
        "give a steady spin away from resonance (e.g. cases/resonance_mc.toml).",
    )
    p.add_argument("case", help="case file (TOML)")
    p.add_argument("--k1", required=True, help="A:B:N, nutation amplitudes in rad")
    p.add_argument("--gamma0", required=True, type=int, help="M, number of Γ₀ values")
    p.add_argument("--roll-rate", type=float, default=None, help="initial p, rad/s (default ω₁)")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="flight time, s (default: time for roll damping to reach within 2.5%% of p_ss)",
    )
    p.add_argument("--dt", type=float, default=None, help="engine step, s (default 0.01)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", default=None, help="save a figure of the map to this file")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run `jaxflight resonance-map`; prints a table (or JSON). Returns 0."""
    from .._case import load_case
    from .resonance_map import DEFAULT_DT, plot_resonance_map, resonance_map
    from .stability_cli import _check_yaw_roll_case

    k1 = _k1_range(args.k1)
    if args.gamma0 < 1:
        raise ValueError(f"--gamma0 M must be a positive count, got {args.gamma0}.")
    case = load_case(args.case)
    _check_yaw_roll_case(case, "`jaxflight resonance-map`")
    rmap = resonance_map(
        case.config.nondimensional(),
        k1,
        np.arange(args.gamma0) * 2 * np.pi / args.gamma0,
        roll_rate=args.roll_rate,
        duration=args.duration,
        dt=DEFAULT_DT if args.dt is None else args.dt,
        aoa_limit=float(case.run.aoa_limit),
    )
    if args.plot:
        plot_resonance_map(rmap, args.plot)
    if args.json:
        print(json.dumps(rmap.to_json(), indent=2))
        return 0
    print(
        f"passage through resonance: p(0) = {rmap.roll_rate:.4g} rad/s, ω₁ = "
        f"{rmap.resonance_roll_rate:.4g} rad/s, p_ss = {rmap.steady_roll_rate:.4g} rad/s, "
        f"{rmap.duration:g} s, dt = {rmap.dt:g} s"
    )
    print(
        "rows k1 (rad), columns Γ₀ (rad); integrated / slow flow "
        "(p passed, l locked, d diverged, u undecided, f failed)"
    )
    print("k1 \\ Γ₀  " + " ".join(f"{g:4.2f}" for g in rmap.gamma0))
    for i, k in enumerate(rmap.k1):
        row = " ".join(f"{o[0]}/{q[0]} " for o, q in zip(rmap.outcome[i], rmap.predicted[i]))
        print(f"{k:8.4f}  {row}  max p/ω₁ {rmap.max_roll_ratio[i].max():.3g}")
    print(f"slow flow agrees with the integration on {100 * rmap.agreement():.1f} % of points")
    return 0

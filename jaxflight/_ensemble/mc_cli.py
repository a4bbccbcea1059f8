"""`jaxflight mc`: Monte Carlo dispersion study of a case file.

    jaxflight mc CASE.toml --samples N --seed S --out results.nc [--chunk C]
                 [--executor local|sharded|dask] [--threads T] [--resume] [--overwrite]

The dispersion is the case's `[dispersion]` table; the tolerances are the case's
`[run] rtol, atol` (as for `simulate`): every sample meets them or is `solver_failed`. Chunks are written to
`results.chunks/` as they finish and merged into `results.nc`; `--resume` continues an
interrupted run. Exit status: 0 when every integration succeeded or diverged (diverged
samples are an outcome, not an error), 3 when some integrations failed (flagged in the
output and listed), 2 for bad arguments.
"""

import argparse
import json
import sys
import time


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `mc` subcommand to an argparse `subparsers` object."""
    p = subparsers.add_parser(
        "mc",
        help="Monte Carlo dispersion study of a case ([dispersion] table)",
        description="Sample the case's [dispersion] table, integrate every sample with the "
        "batched engine, and write per-sample results (netCDF, dimension `sample`).",
    )
    p.add_argument("case", help="case file (TOML) with a [dispersion] table")
    p.add_argument("--samples", type=int, required=True, help="number of samples N")
    p.add_argument("--seed", type=int, required=True, help="seed (0 <= S < 2**32)")
    p.add_argument("--out", required=True, help="output netCDF file, e.g. results.nc")
    p.add_argument("--chunk", type=int, default=None, help="samples per chunk (default 4096)")
    p.add_argument(
        "--executor",
        choices=("local", "sharded", "dask"),
        default="local",
        help="local (default), sharded across local devices, or a Dask cluster",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="CPU threads of the local executor (default: all cores available)",
    )
    p.add_argument("--scheduler", help="Dask scheduler address (default: a local 2-worker cluster)")
    p.add_argument("--workers", type=int, default=None, help="workers of the local Dask cluster")
    p.add_argument(
        "--resume", action="store_true", help="continue an interrupted run (skip finished chunks)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument(
        "--keep-chunks", action="store_true", help="keep the per-chunk files after merging"
    )
    p.add_argument("--method", help="engine method (dop853-phasor, dopri5-phasor, rk4-phasor)")
    p.add_argument(
        "--backend",
        choices=("auto", "compiled", "xla"),
        help="yaw–roll engine backend: the C kernel compiled from the engine's program "
        "(default where a C compiler is found) or XLA; on trajectory and other contract "
        "cases 'compiled' opts in to the lockstep C kernel (default: diffrax on XLA)",
    )
    p.add_argument(
        "--dt",
        type=float,
        help="engine base step, s of flight (error control still refines it per sample)",
    )
    p.add_argument(
        "--fixed-step",
        action="store_true",
        help="no error control: every sample takes the --dt (or default) step; error ratios "
        "are still reported, samples over tolerance are not refined or flagged",
    )
    p.add_argument("--history-every", type=int, help="save decimated histories every K steps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
    return p


#: Tolerances above which an ensemble's per-sample answers are too coarse to be useful
#: (max α_T, roll rate to ~rtol per step; the engine's and `simulate`'s default is 1e-8).
MAX_RTOL = 1e-3


def _settings(case, args):
    from .engine import EnsembleSettings

    rtol, atol = case.run.rtol, case.run.atol
    if rtol >= MAX_RTOL:
        raise ValueError(
            f"[run] rtol = {rtol:g} is too loose for an ensemble (>= {MAX_RTOL:g}): use e.g. "
            "rtol = 1e-8 (the default) or 1e-6."
        )
    if atol >= MAX_RTOL * 1e-2:
        raise ValueError(
            f"[run] atol = {atol:g} rad is too loose (>= {MAX_RTOL * 1e-2:g}): angles of "
            "attack of ~1e-3 rad would not be resolved; use e.g. atol = 1e-10 (the default)."
        )
    kw = dict(duration=case.run.duration, aoa_limit=case.run.aoa_limit, rtol=rtol, atol=atol)
    if args.method:
        kw["method"] = args.method
    if getattr(args, "backend", None):
        kw["backend"] = args.backend
    if args.fixed_step:
        kw["error_control"] = False
    if args.dt is not None:
        if not args.dt > 0:
            raise ValueError(f"--dt must be a positive step in seconds, got {args.dt}.")
        kw["dt"] = args.dt
    if args.history_every is not None:
        if args.history_every < 1:
            raise ValueError(
                f"--history-every must be a positive number of steps, got {args.history_every}."
            )
        kw["history_every"] = args.history_every
    window = EnsembleSettings.__dataclass_fields__["lock_in_window"].default
    if window >= case.run.duration:
        kw["lock_in_window"] = case.run.duration / 4
    return EnsembleSettings(**kw)


def _check_out(args):
    import os

    if os.path.exists(args.out) and not (args.overwrite or args.resume):
        raise ValueError(
            f"--out {args.out!r} exists: pass --overwrite to replace it (or --resume to "
            "continue an interrupted run), or choose another file."
        )


def error_report(ds) -> dict:
    """Per-run accuracy report from a results dataset: quantiles of the per-sample error
    ratio (≤ 1: the sample met rtol/atol), and how many samples took a shorter step
    a priori, were refined after the error check, or missed the tolerance (flagged)."""
    import numpy as np

    from .._results import RESULTS

    out: dict = {}
    if "error_ratio" not in ds:
        return out
    ratio = np.asarray(ds["error_ratio"])
    result = np.asarray(ds["result"])
    integrated = np.isin(result, [RESULTS.code(RESULTS.successful), RESULTS.code(RESULTS.diverged)])
    qs = (0.5, 0.9, 0.99, 1.0)
    vals = np.quantile(ratio[integrated], qs) if integrated.any() else [float("nan")] * 4
    out["error_ratio_quantiles"] = {str(q): float(v) for q, v in zip(qs, vals)}
    out["samples_refined"] = int(np.sum(np.asarray(ds["refinements"]) > 0))
    out["samples_shorter_step"] = int(np.sum(np.asarray(ds["step_level"]) > 0))
    out["samples_over_tolerance"] = int(
        np.sum((ratio > 1.0) & (result == RESULTS.code(RESULTS.solver_failed)))
    )
    return out


def _executor(args):
    from .executors import DaskExecutor, LocalExecutor, ShardedExecutor

    if args.executor == "dask":
        return DaskExecutor(address=args.scheduler, n_workers=args.workers)
    if args.executor == "sharded":
        return ShardedExecutor()
    return LocalExecutor(threads=args.threads)


def _example(case) -> str | None:
    """A `[dispersion]` line that fits the case's kind, for the missing-table message
    (`None`: the model takes no dispersion)."""
    initial = case.initial
    if hasattr(initial, "elevation"):
        v0 = float(initial.muzzle_velocity)
        return f'muzzle_velocity = {{dist = "normal", mean = {v0:g}, std = {0.005 * v0:.3g}}}'
    vehicle = getattr(case.config, "vehicle", None)
    if vehicle is None:
        return None
    if not hasattr(initial, "k1"):
        m = float(vehicle.mass)
        return f'mass = {{dist = "normal", mean = {m:g}, std = {0.005 * m:.3g}}}'
    return 'k1 = {dist = "uniform", low = 0.02, high = 0.4}'


def run(args) -> int:
    """Run `jaxflight mc` from parsed arguments; returns the exit status."""
    from .._case import CaseError, load_case
    from .driver import run_ensemble
    from .stats import format_summary, summarize

    try:
        case = load_case(args.case)
        if not case.dispersion:
            example = _example(case)
            if example is None:
                raise CaseError(
                    f"{args.case}: model {case.run.model!r} takes no [dispersion] table; "
                    "`jaxflight mc` runs cases with a [vehicle] (yaw–roll, trajectory and "
                    "re-entry models)."
                )
            raise CaseError(f"{args.case}: no [dispersion] table; add one, e.g. {example}.")
        settings = _settings(case, args)
        if args.threads is not None and args.threads < 1:
            raise ValueError(f"--threads must be a positive integer, got {args.threads}.")
        if args.samples < 1:
            raise ValueError(f"--samples (n_samples) must be >= 1, got {args.samples}.")
        _check_out(args)
    except (ValueError, TypeError) as e:
        print(f"jaxflight mc: error: {e}", file=sys.stderr)
        return 2
    executor = None
    report: dict = {}
    t0 = time.perf_counter()
    try:
        executor = _executor(args)
        ds = run_ensemble(
            case,
            n_samples=args.samples,
            seed=args.seed,
            chunk_size=args.chunk,
            out=args.out,
            executor=executor,
            resume=args.resume,
            settings=settings,
            progress=not args.no_progress,
            keep_chunks=args.keep_chunks,
            report=report,
        )
    except (ValueError, TypeError, FileExistsError) as e:
        print(f"jaxflight mc: error: {e}", file=sys.stderr)
        return 2
    finally:
        if executor is not None:
            executor.close()
    wall = time.perf_counter() - t0
    errors = error_report(ds)
    if "launch" in case.data:
        ds.close()
        summary, layout = _trajectory_summary(case, args)
    else:
        summary = summarize(ds)
        ds.close()
        layout = dict(
            probabilities=("p_diverged", "p_lock_in", "p_failed"),
            quantiles=("max_total_aoa_quantiles", "max_total_aoa_quantiles_successful"),
            text=format_summary(summary),
            steps=lambda e: (
                f"\nsteps            {e['samples_shorter_step']} samples at a shorter step "
                f"a priori, {e['samples_refined']} refined after the check, "
                f"{e['samples_over_tolerance']} over tolerance (solver_failed)"
            ),
        )
    return _report(case, args, settings, summary, errors, report, wall, **layout)


def _report(
    case, args, settings, summary, errors, report, wall, *, probabilities, quantiles, text, steps
) -> int:
    """Print a study's summary (JSON with `--json`, else text) with its tolerance, error
    ratios (`steps(errors)` ends the tolerance line), chunks and output file; returns the
    exit status (3 when some integrations failed)."""
    if args.json:
        out = dict(summary)
        for k in probabilities:
            p = out[k]
            if p is not None:
                out[k] = {"estimate": p.estimate, "low": p.low, "high": p.high, "k": p.k, "n": p.n}
        for k in quantiles:
            out[k] = {str(q): v for q, v in out[k].items()}
        out.update(errors)
        out.update(
            rtol=settings.tolerances[0],
            atol=settings.tolerances[1],
            out_file=args.out,
            wall_time_s=round(wall, 3),
            chunks_computed=len(report["computed"]),
            chunks_skipped=len(report["skipped"]),
        )
        print(json.dumps(out, indent=2))
    else:
        print(f"case             {case.source} (model: {case.run.model}, seed {args.seed})")
        print(text)
        if errors:
            q = errors["error_ratio_quantiles"]
            print(
                f"tolerance        rtol {settings.tolerances[0]:g}, atol {settings.tolerances[1]:g}: "
                f"error ratio median {q['0.5']:.2g}, 99% {q['0.99']:.2g}, max {q['1.0']:.2g}"
                + steps(errors)
            )
        print(
            f"chunks           {len(report['computed'])} computed, {len(report['skipped'])} "
            f"resumed; {wall:.2f} s wall"
        )
        print(f"wrote            {args.out}")
    return 3 if summary["failed_samples"] else 0


def _trajectory_summary(case, args) -> tuple[dict, dict]:
    """Summary of a trajectory (`[launch]`) study: impact dispersion and the nominal shot's
    exact sensitivities, also stored in the output file (attribute `nominal_sensitivity`);
    with the layout of its report (`_report`'s keywords)."""
    import netCDF4
    import xarray as xr

    from .trajectory_stats import (
        format_trajectory_summary,
        nominal_sensitivities,
        trajectory_summary,
    )

    sens = nominal_sensitivities(case, sorted(case.dispersion))
    with netCDF4.Dataset(args.out, "a") as nc:
        nc.setncattr("nominal_sensitivity", json.dumps(sens))
    with xr.open_dataset(args.out) as ds:
        summary = trajectory_summary(ds)
    return summary, dict(
        probabilities=("p_max_duration", "p_failed"),
        quantiles=("range_quantiles",),
        text=format_trajectory_summary(summary),
        steps=lambda e: (
            f"; {e['samples_refined']} samples refined, "
            f"{e['samples_over_tolerance']} over tolerance (solver_failed)"
        ),
    )


def main(argv=None) -> int:
    """Stand-alone entry (`python -m jaxflight._ensemble.mc_cli ...`), for tests and
    until the lead wires `mc` into `jaxflight._cli`."""
    import jax

    jax.config.update("jax_enable_x64", True)
    parser = argparse.ArgumentParser(prog="jaxflight")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["mc", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

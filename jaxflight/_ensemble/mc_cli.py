"""`jaxflight mc`: Monte Carlo dispersion study of a case file.

    jaxflight mc CASE.toml --samples N --seed S --out results.nc [--chunk C]
                 [--executor local|sharded|dask] [--threads T] [--resume]

The dispersion is the case's `[dispersion]` table. Chunks are written to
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
    p.add_argument(
        "--keep-chunks", action="store_true", help="keep the per-chunk files after merging"
    )
    p.add_argument("--method", help="engine method (dop853-phasor, dopri5-phasor, rk4-phasor)")
    p.add_argument("--dt", type=float, help="engine step, s of flight")
    p.add_argument("--history-every", type=int, help="save decimated histories every K steps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
    return p


def _settings(case, args):
    from .engine import EnsembleSettings

    kw = dict(duration=case.run.duration, aoa_limit=case.run.aoa_limit)
    if args.method:
        kw["method"] = args.method
    if args.dt:
        kw["dt"] = args.dt
    if args.history_every:
        kw["history_every"] = args.history_every
    window = EnsembleSettings.__dataclass_fields__["lock_in_window"].default
    if window >= case.run.duration:
        kw["lock_in_window"] = case.run.duration / 4
    return EnsembleSettings(**kw)


def _executor(args):
    from .executors import DaskExecutor, LocalExecutor, ShardedExecutor

    if args.executor == "dask":
        return DaskExecutor(address=args.scheduler, n_workers=args.workers)
    if args.executor == "sharded":
        return ShardedExecutor()
    return LocalExecutor(threads=args.threads)


def run(args) -> int:
    """Run `jaxflight mc` from parsed arguments; returns the exit status."""
    from .._case import CaseError, load_case
    from .driver import run_ensemble
    from .stats import format_summary, summarize

    try:
        case = load_case(args.case)
        if not case.dispersion:
            raise CaseError(
                f"{args.case}: no [dispersion] table; add e.g. "
                'k1 = {dist = "uniform", low = 0.02, high = 0.4}.'
            )
        settings = _settings(case, args)
        if args.threads is not None and args.threads < 1:
            raise ValueError(f"--threads must be a positive integer, got {args.threads}.")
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
    summary = summarize(ds)
    ds.close()
    if args.json:
        out = dict(summary)
        for k in ("p_diverged", "p_lock_in", "p_failed"):
            p = out[k]
            out[k] = {"estimate": p.estimate, "low": p.low, "high": p.high, "k": p.k, "n": p.n}
        out["max_total_aoa_quantiles"] = {
            str(k): v for k, v in out["max_total_aoa_quantiles"].items()
        }
        out["max_total_aoa_quantiles_successful"] = {
            str(k): v for k, v in out["max_total_aoa_quantiles_successful"].items()
        }
        out.update(
            out_file=args.out,
            wall_time_s=round(wall, 3),
            chunks_computed=len(report["computed"]),
            chunks_skipped=len(report["skipped"]),
        )
        print(json.dumps(out, indent=2))
    else:
        print(f"case             {case.source} (model: {case.run.model}, seed {args.seed})")
        print(format_summary(summary))
        print(
            f"chunks           {len(report['computed'])} computed, {len(report['skipped'])} "
            f"resumed; {wall:.2f} s wall"
        )
        print(f"wrote            {args.out}")
    return 3 if summary["failed_samples"] else 0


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

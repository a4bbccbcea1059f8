"""Command-line interface: `jaxflight simulate | stability | mc | fit | synth`.

Start-up is kept short: only the chosen subcommand's module is imported (`jaxflight --help`
and `--version` import neither JAX nor the physics), compiled programs are kept in JAX's
persistent compilation cache (`cache_dir()`), so a repeated command skips XLA compilation,
and a command's own programs are kept whole beside it (`_kept_programs`), so a repeated
command skips tracing them too.
The command's process (`entry`) also collects garbage rarely while it starts and
freezes its objects before shutdown.
"""

import argparse
import gc
import importlib
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import NoReturn

#: Subcommands implemented in other modules: name -> (module exposing add_parser/run, help).
_SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "stability": (
        "jaxflight._analysis.stability_cli",
        "linear theory (P, M, H, T, s_g, s_d, rates) and critical roll rates of a case",
    ),
    "resonance-map": (
        "jaxflight._analysis.resonance_map_cli",
        "passage through roll-yaw resonance over a grid of k1 and Gamma0, integrated and predicted",
    ),
    "mc": ("jaxflight._ensemble.mc_cli", "Monte Carlo dispersion study of a case ([dispersion])"),
    "fit": ("jaxflight._fit.fit_cli", "fit aerodynamic coefficients to range/flight observations"),
    "synth": ("jaxflight._fit.synth_cli", "make synthetic range data from a case"),
    "circular": (
        "jaxflight._analysis.circular_cli",
        "steady circular motions of a murphy_cubic case, Routh and integrated stability",
    ),
    "cases": ("jaxflight._cases_cli", "list the embedded cases (usable by name)"),
    "trajectory": (
        "jaxflight._trajectory_cli",
        "fly a [launch] case to impact: range, drift, time of flight, summit, impact",
    ),
    "firing-table": (
        "jaxflight._firing_table_cli",
        "a firing table of a [launch] case over elevations (one batched run)",
    ),
    "aim": (
        "jaxflight._aim_cli",
        "the elevation of a [launch] case that hits a range, and its drift correction",
    ),
}
_SIMULATE_HELP = "run one case (default: the embedded Table 1 missile)"

#: Environment variables: any non-empty value other than "0" switches the feature on.
NO_CACHE_ENV = "JAXFLIGHT_NO_CACHE"
DEBUG_ENV = "JAXFLIGHT_DEBUG"


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip() not in ("", "0")


def cache_dir() -> Path:
    """Directory of the CLI's persistent JAX compilation cache.

    `$JAXFLIGHT_CACHE_DIR` if set, else `$XDG_CACHE_HOME/jaxflight/jax`, else
    `~/.cache/jaxflight/jax`. Safe to delete at any time.
    """
    if os.environ.get("JAXFLIGHT_CACHE_DIR"):
        return Path(os.environ["JAXFLIGHT_CACHE_DIR"]).expanduser()
    from ._files import user_cache_root

    return user_cache_root() / "jax"


def configure_jax(*, cache: bool = True) -> Path | None:
    """float64 (never done at import of the package) and the persistent compilation cache.

    Returns the cache directory in use, or None when the cache is off (`cache=False`,
    `$JAXFLIGHT_NO_CACHE=1`, or a directory that cannot be created). A cache directory set
    by the user through JAX's own `JAX_COMPILATION_CACHE_DIR`, or already configured in
    this process, is left as it is.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    if not cache or _env_flag(NO_CACHE_ENV):
        return None
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    if jax.config.jax_compilation_cache_dir:
        # Already configured in this process (by the caller, e.g. a test session or a
        # notebook calling `main`): switching directories mid-process confuses JAX's cache.
        return Path(jax.config.jax_compilation_cache_dir)
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"jaxflight: note: compilation cache off ({path}: {e.strerror}).", file=sys.stderr)
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    # Cache every program, also the many small eager ones (together ~1 s of a start).
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def _add_common(p: argparse.ArgumentParser, *, top: bool) -> None:
    # Accepted before and after the subcommand; the subcommand's copy must not reset the
    # top-level value, hence SUPPRESS there.
    default = False if top else argparse.SUPPRESS
    p.add_argument(
        "--no-cache",
        action="store_true",
        default=default,
        help=f"do not use the persistent compilation cache (also: {NO_CACHE_ENV}=1)",
    )
    p.add_argument(
        "--debug",
        action="store_true",
        default=default,
        help=f"show the Python traceback of an error (also: {DEBUG_ENV}=1)",
    )


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate",
        help=_SIMULATE_HELP,
        description="Integrate one case file. With no CASE, runs the embedded Table 1 missile "
        "(6000 m ISA 1976 assumed; see README).",
    )
    p.add_argument("case", nargs="?", help="case file (TOML); default: embedded Table 1 case")
    p.add_argument(
        "--out",
        help="write histories to FILE.nc (netCDF, CF-1.10) or FILE.csv (units in the header)",
    )
    p.add_argument("--plot", help="plot α_T(t), p(t) and the ξ-plane trace to FILE.png")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_run_simulate)
    return p


def _run_simulate(args) -> int:
    from ._case import load_case, read_case_text, table1, table1_text
    from ._files import check_output_path
    from ._jit import forward_solve
    from ._models import AbstractYawRollModel
    from ._output import plot_run, provenance, summary, write_history
    from ._solution import FlightSolution
    from ._trajectory import plot_trajectory, write_trajectory

    # Everything that can be checked is checked before compiling.
    if args.out:
        check_output_path(args.out, suffixes=(".nc", ".csv"), what="--out")
    if args.plot:
        check_output_path(args.plot, suffixes=(".png", ".pdf", ".svg"), what="--plot")
    case = load_case(args.case) if args.case else table1()
    for warning in precheck_case(case):
        print(f"jaxflight simulate: warning: {warning}", file=sys.stderr)
    # Trajectory cases ([launch]) write and plot through the trajectory writers.
    trajectory = hasattr(getattr(case, "initial", None), "elevation")
    yaw_roll = isinstance(case.model(), AbstractYawRollModel)  # a FlightSolution: α_T, p, ξ
    if args.plot and not (trajectory or yaw_roll):
        raise ValueError(
            f"--plot draws yaw–roll or trajectory histories; model {case.run.model!r} has "
            "neither: use --out (if the model writes histories) or --json."
        )
    t0 = time.perf_counter()
    sol = case.simulate(adjoint=forward_solve())
    sol.result.block_until_ready()
    wall = time.perf_counter() - t0
    # Trajectory solutions summarise themselves; the yaw–roll summary lives in `_output`.
    info = summary(sol) if isinstance(sol, FlightSolution) else sol.summary()
    own_columns = hasattr(sol, "history_columns")  # e.g. `reentry`: --out, no --plot
    if args.out and not (own_columns or trajectory or isinstance(sol, FlightSolution)):
        raise ValueError(
            f"--out writes histories the model declares; model {case.run.model!r} declares "
            "none: use --json (or the Python API's solution fields)."
        )
    info["case"] = case.source
    info["model"] = case.run.model
    info["wall_time_s"] = round(wall, 3)
    if "units" not in info:  # a model's own summary: its declared units
        units = {**case.model().summary_units, "stop_time": "s", "wall_time_s": "s"}
        info["units"] = {k: v for k, v in units.items() if k in info}
    info["units"]["wall_time_s"] = "s"
    if args.out:
        text = table1_text() if not args.case else read_case_text(args.case)
        if trajectory:
            write_trajectory(sol, args.out, attrs=provenance(case, text))
        else:
            write_history(sol, args.out, attrs=provenance(case, text))
        info["out"] = args.out
    if args.plot:
        draw = plot_trajectory if trajectory else plot_run
        draw(sol, args.plot, title=f"{case.source}: {info['result']}")
        info["plot"] = args.plot
    if args.json:
        print(json.dumps(info, indent=2, allow_nan=False))
    elif not isinstance(sol, FlightSolution):
        print(f"case            {case.source} (model: {case.run.model})")
        for key, value in info.items():
            if key not in ("case", "model", "units"):
                print(f"{key:<20}{value} {info['units'].get(key, '')}".rstrip())
    else:
        print(_summary_text(info, wall))
    return 0 if info["result"] == "successful" else 3


#: Bytes held per save point by a single run (histories, raw state, solver copies).
_BYTES_PER_SAVE_POINT = 256
#: Largest save grid a single run may allocate, bytes.
MAX_SAVE_BYTES = 2 * 1024**3


def precheck_case(case) -> list[str]:
    """Checks of a case's `[run]` settings before compiling: errors raise `CaseError`,
    plausibility problems come back as warning lines (each naming the key and the fix)."""
    from ._aerodynamics import MachTable
    from ._case import CaseError

    run = case.run
    n = math.floor(run.duration / run.save_interval + 1e-9) + 1
    need = n * _BYTES_PER_SAVE_POINT
    if need > MAX_SAVE_BYTES:
        raise CaseError(
            f"[run] duration = {run.duration:g} s with save_interval = {run.save_interval:g} s "
            f"gives {n:,} save points (about {need / 1024**3:.1f} GiB); raise save_interval "
            f"to at least {run.duration * _BYTES_PER_SAVE_POINT / MAX_SAVE_BYTES:.3g} s or "
            "shorten duration."
        )
    if run.rtol >= 0.1:
        raise CaseError(
            f"[run] rtol = {run.rtol:g} is no accuracy at all (relative error >= 10 %); use "
            "rtol = 1e-8 (the default) or at most 1e-5."
        )
    warnings = []
    if run.rtol > 1e-5:
        warnings.append(
            f"[run] rtol = {run.rtol:g} is loose: yaw histories can be wrong by degrees; use "
            "rtol <= 1e-6 (default 1e-8) unless you checked convergence."
        )
    f = getattr(case.config, "flight", None)
    if f is None:  # trajectory models: the atmosphere is evaluated along the path
        return warnings
    sound = None if f.sound_speed is None else float(f.sound_speed)
    if sound is not None and math.isfinite(sound):
        mach = float(f.speed) / sound
        for name in type(case.config.aero).__dataclass_fields__:
            coef = getattr(case.config.aero, name)
            if isinstance(coef, MachTable):
                lo, hi = float(coef.mach[0]), float(coef.mach[-1])
                if not lo <= mach <= hi:
                    held = float(coef.values[0] if mach < lo else coef.values[-1])
                    warnings.append(
                        f"[aero] {name}: Mach {mach:.3g} is outside the table's range "
                        f"[{lo:g}, {hi:g}]; the end value {held:g} is held. Extend the table."
                    )
        if mach > 8:
            warnings.append(
                f"[flight] Mach {mach:.3g} is hypersonic: the atmosphere and the linear "
                "aerodynamics of a case file are not meant for it; check speed/mach."
            )
    if float(f.speed) < 1.0:
        warnings.append(
            f"[flight] speed = {float(f.speed):.3g} m/s: far below any projectile speed; the "
            "speed is in m/s."
        )
    return warnings


def _fmt(v, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def _summary_text(info: dict, wall: float) -> str:
    lines = [
        f"case            {info['case']} (model: {info['model']})",
        f"result          {info['result']} — {info['message']}",
        f"duration        {info['stop_time']:.3f} s simulated in {wall:.2f} s wall",
        f"max total AoA   {_fmt(info['max_total_aoa_deg'], '.3f')} deg at t = "
        f"{_fmt(info['time_of_max_total_aoa'], '.3f')} s",
        f"final roll rate {_fmt(info['final_roll_rate'], '.3f')} rad/s (p/ω₁ = "
        f"{_fmt(info['final_p_over_omega1'], '.3f')}) at t = {_fmt(info['final_time'], '.3f')} s",
    ]
    if info.get("note"):
        lines.append(f"note            {info['note']}")
    lines += [f"wrote           {info[key]}" for key in ("out", "plot") if key in info]
    return "\n".join(lines)


def _find_command(argv: list[str]) -> str | None:
    """The subcommand named in argv (the first argument that is not an option)."""
    for a in argv:
        if a == "--":
            return None
        if not a.startswith("-"):
            return a
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argparse parser of the `jaxflight` command.

    Only `command`'s module is imported and its options added; the other subcommands are
    listed with their one-line help (so `jaxflight --help` imports no JAX). With
    `command="all"` every subcommand is fully built.
    """
    from ._version import __version__

    parser = argparse.ArgumentParser(
        prog="jaxflight",
        description="Differentiable yaw–roll dynamics of finned and spinning projectiles.",
        epilog=f"Compiled programs are cached in {cache_dir()} (see README).",
    )
    parser.add_argument("--version", action="version", version=f"jaxflight {__version__}")
    _add_common(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if command in ("simulate", "all"):
        _add_common(_add_simulate(sub), top=False)
    else:
        sub.add_parser("simulate", help=_SIMULATE_HELP, add_help=False)
    for name, (mod_name, help_text) in _SUBCOMMANDS.items():
        if command in (name, "all"):
            p = importlib.import_module(mod_name).add_parser(sub)
            _add_common(p, top=False)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _error_message(e: BaseException) -> str:
    """One line naming the cause of a user-input error (file, option, key) and the fix."""
    if isinstance(e, OSError) and not isinstance(e, FileExistsError | FileNotFoundError):
        name = e.filename or ""
        reason = e.strerror or str(e)
        if isinstance(e, PermissionError):
            fix = "choose a writable location or fix the permissions"
        elif isinstance(e, IsADirectoryError):
            fix = "give a file name, not a directory"
        elif e.errno == 28:  # ENOSPC
            fix = "free disk space or write elsewhere; nothing partial was left"
        else:
            fix = "check the path"
        return f"{name}: {reason} ({fix})." if name else f"{reason} ({fix})."
    if isinstance(e, FileNotFoundError) and e.filename:
        return f"{e.filename}: no such file or directory."
    return str(e)


def _plausibility_lines(command: str, show):
    """`warnings.showwarning` printing a [`jaxflight.PlausibilityWarning`][] as one line
    `jaxflight CMD: warning: ...` on stderr (other warnings as `show` does)."""
    from ._plausibility import PlausibilityWarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, PlausibilityWarning):
            print(f"jaxflight {command}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    return showwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxflight` command.

    Exit status: 0 success, 2 bad input (a one-line `jaxflight CMD: error: ...` on stderr;
    `--debug` or `JAXFLIGHT_DEBUG=1` shows the traceback), other codes per subcommand.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _find_command(argv)
    parser = build_parser(command if command in (*_SUBCOMMANDS, "simulate") else None)
    args = parser.parse_args(argv)
    debug = args.debug or _env_flag(DEBUG_ENV)
    if not debug and "equinox" not in sys.modules:
        # diffrax's runtime checks of the save grid are host callbacks, and a program with
        # callbacks is never written to the compilation cache (a 6-DOF `trajectory` was
        # compiled anew by every call: 5 s). `simulate`, which every command's runs go
        # through, checks the grid in Python before compiling, and every solver is called
        # with `throw=False` and reports failures by result code, so "nan" mode loses
        # nothing.
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    jax_module = sys.modules.get("jax")
    in_process = bool(jax_module and jax_module.config.jax_compilation_cache_dir)
    cache = configure_jax(cache=not args.no_cache)
    from ._case import CaseError
    from ._kept_programs import directory as kept_directory, enable as keep_programs

    # A command's top-level programs are kept beside the compilation cache: by a command's
    # own process, for this call only (a caller that configured JAX's cache itself, such as
    # a notebook or the tests calling `main`, compiles as the Python API does).
    kept = kept_directory()
    if cache is not None and not in_process:
        keep_programs(cache / "programs")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _plausibility_lines(args.command, warnings.showwarning)
            for opt in ("out", "plot", "report"):
                if getattr(args, opt, None) == "":
                    raise ValueError(f"--{opt} is an empty path; give a file name or leave it out.")
            func = args.func if hasattr(args, "func") else None
            if func is None:
                mod = importlib.import_module(_SUBCOMMANDS[args.command][0])
                return mod.run(args)
            return func(args)
    except (CaseError, ValueError, OSError, argparse.ArgumentTypeError, UnicodeError) as e:
        if debug:
            raise
        print(f"jaxflight {args.command}: error: {_error_message(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxflight {args.command}: interrupted.", file=sys.stderr)
        return 130
    finally:
        keep_programs(kept)


#: The command's garbage-collector thresholds (Python's default: 700, 10, 10). Start-up
#: (importing JAX, diffrax and equinox, building a case) allocates hundreds of thousands of
#: long-lived objects, and the default thresholds traverse them again and again.
_GC_THRESHOLDS = (100_000, 50, 100)


def entry() -> NoReturn:
    """The `jaxflight` command's process: [`main`][] with the start-up and exit of a
    short-lived process made cheap (`python -m jaxflight` is the same).

    Collections are rarer (`_GC_THRESHOLDS`: the first program of a repeated `simulate`
    starts ~0.2 s sooner, median of 10) and every object alive at the end is frozen
    (`gc.freeze`) so that the interpreter's shutdown does not traverse them (the process
    ended 0.3–0.5 s sooner). Nothing else changes: `atexit` handlers run and files are
    closed as before. `main` called from Python (tests, notebooks) leaves the collector
    as it is.
    """
    gc.set_threshold(*_GC_THRESHOLDS)
    try:
        rc = main()
    finally:
        gc.freeze()
    sys.exit(rc)


if __name__ == "__main__":
    entry()

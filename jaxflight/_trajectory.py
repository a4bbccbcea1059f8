"""Whole trajectories of a `[launch]` case: history tables, firing tables and aiming.

Everything here goes through the model contract ([`jaxflight.AbstractModel`][]): a
trajectory model's solution carries `time`, `position`, `velocity` and `mach` histories, its
`summaries` give the impact point, and its initial state has an `elevation` field (rad).
Nothing names a model class, so the point-mass, 6-DOF and any further trajectory model
(e.g. a modified point mass) are handled alike.

- [`jaxflight.trajectory_table`][]: the histories of one run as named columns with units.
- [`jaxflight.firing_table`][]: many elevations in one batched (`vmap`) run.
- [`jaxflight.aim`][]: the elevation that hits a range (Newton on the exact derivative
  ∂range/∂elevation through the impact event) and its drift correction.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._case import Case
from ._files import atomic_output, check_output_path
from ._jit import model_parameters
from ._kept_programs import kept_program
from ._plausibility import path_extremes, warn_plausibility
from ._results import RESULTS
from ._threads import map_in_threads, resolve_threads

if TYPE_CHECKING:  # annotations only; beartype imports matplotlib by its full name
    import matplotlib.figure

#: Mil per turn (NATO mil): 6400 mil = 2π rad.
MIL_PER_TURN = 6400.0
#: Save points per run of the batched firing-table and aiming runs (the apex is located
#: by Newton on the dense solution from the highest save point).
N_SAVE = 201
#: First step budget of a batched or differentiated run (grown up to the case's
#: `[run] max_steps` when a shot needs more).
FIRST_MAX_STEPS = 16_384

#: Columns of `jaxflight trajectory --out` and their units (those a model has).
TRAJECTORY_COLUMNS = {
    "time": "s",
    "x": "m",
    "y": "m",
    "z": "m",
    "speed": "m/s",
    "mach": "1",
    "total_aoa": "rad",
    "yaw_right": "rad",
    "yaw_up": "rad",
    "roll_rate": "rad/s",
}

#: Columns of a firing table and their units.
FIRING_TABLE_COLUMNS = {
    "elevation": "rad",
    "elevation_mil": "mil",
    "range": "m",
    "time_of_flight": "s",
    "drift": "m",
    "max_height": "m",
    "impact_speed": "m/s",
    "impact_angle": "rad",
    "result": "1",
}


def mil_to_rad(mil):
    """Angle in mil (6400 per turn) to rad."""
    return 2 * math.pi * np.asarray(mil, dtype=float) / MIL_PER_TURN


def rad_to_mil(rad):
    """Angle in rad to mil (6400 per turn)."""
    return np.asarray(rad, dtype=float) * MIL_PER_TURN / (2 * math.pi)


def _check_trajectory_case(case) -> None:
    if not hasattr(case, "initial") or not hasattr(case.initial, "elevation"):
        raise ValueError(
            f"{getattr(case, 'source', case)!r} is not a trajectory case: its initial state has "
            "no `elevation`; give a case with a [launch] table (model point_mass, six_dof, ...)."
        )


def check_elevations(elevations) -> np.ndarray:
    """Elevations (rad) as a 1-D float array; `ValueError` naming any outside (−π/2, π/2)."""
    e = np.atleast_1d(np.asarray(elevations, dtype=float))
    if e.ndim != 1 or e.size == 0:
        raise ValueError(f"`elevations` must be a non-empty 1-D array of rad, got shape {e.shape}.")
    bad = e[~np.isfinite(e) | (np.abs(e) >= np.pi / 2)]
    if bad.size:
        raise ValueError(
            f"elevation {float(bad[0])!r} rad ({float(rad_to_mil(bad[0])):.6g} mil) is outside "
            "(−π/2, π/2) = (−1600, 1600) mil; give quadrant elevations in rad (CLI: mil)."
        )
    return e


# --- one run: history columns ---------------------------------------------------------


def trajectory_table(solution: eqx.Module, *, valid_only: bool = True) -> dict[str, np.ndarray]:
    """The histories of one trajectory run as columns (SI; names as `TRAJECTORY_COLUMNS`).

    **Arguments:** `solution`: one (unbatched) solution of a trajectory model;
    `valid_only`: drop the save points after the impact (default).

    **Returns:** `{name: array}`: `time` (s), `x`, `y`, `z` (m; x downrange, y up,
    z right), `speed` (m/s, ground-relative), `mach`, and, for models with an angle of
    attack, `total_aoa` (rad), `yaw_right`, `yaw_up` (rad: the axis' yaw `(β, α)` relative
    to the air velocity, right and up) and `roll_rate` (rad/s). Columns a model does not
    have (a point mass has no yaw) are left out, never filled.
    """
    if jnp.ndim(solution.result) != 0:
        raise ValueError(
            f"trajectory_table needs one run, got a batch of shape {jnp.shape(solution.result)}."
        )
    pos = np.asarray(solution.position)
    cols: dict[str, Any] = {
        "time": np.asarray(solution.time),
        "x": pos[:, 0],
        "y": pos[:, 1],
        "z": pos[:, 2],
        "speed": np.linalg.norm(np.asarray(solution.velocity), axis=1),
        "mach": np.asarray(solution.mach),
    }
    if hasattr(solution, "total_aoa"):
        cols["total_aoa"] = np.asarray(solution.total_aoa)
    if hasattr(solution, "yaw"):
        yaw = np.asarray(solution.yaw)
        cols["yaw_right"], cols["yaw_up"] = yaw[:, 0], yaw[:, 1]
    if hasattr(solution, "roll_rate"):
        cols["roll_rate"] = np.asarray(solution.roll_rate)
    mask = np.asarray(solution.valid) if valid_only else slice(None)
    return {k: np.asarray(v)[mask] for k, v in cols.items()}


def write_trajectory(solution: eqx.Module, path: str | Path, *, attrs: dict | None = None) -> Path:
    """Write one trajectory's histories ([`jaxflight.trajectory_table`][]) to `.csv`
    (headers `name[unit]`) or `.nc` (netCDF4, CF-1.10 units), by suffix; atomically.
    Returns the path."""
    from ._output import csv_header

    path = check_output_path(path, suffixes=(".nc", ".csv"), what="output file")
    table = trajectory_table(solution)
    if path.suffix.lower() == ".csv":
        with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([csv_header(k, TRAJECTORY_COLUMNS[k]) for k in table])
            for row in zip(*table.values()):
                w.writerow([repr(float(x)) for x in row])
        return path
    import json

    import xarray as xr

    code = int(solution.result)
    ds = xr.Dataset(
        {k: ("time", v, {"units": TRAJECTORY_COLUMNS[k]}) for k, v in table.items() if k != "time"},
        coords={"time": ("time", table["time"], {"units": "s"})},
    )
    ds.attrs.update(
        {
            "Conventions": "CF-1.10",
            "title": "jaxflight trajectory histories (x downrange, y up, z right)",
            "source": "jaxflight trajectory",
            "result": RESULTS.name(code),
            "stop_time_s": float(solution.stop_time),
        }
    )
    ds.attrs.update(
        {k: (json.dumps(v) if isinstance(v, dict) else v) for k, v in (attrs or {}).items()}
    )
    with atomic_output(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4")
    return path


def trajectory_figure(solution: eqx.Module, *, title: str = "") -> matplotlib.figure.Figure:
    """Figure of one trajectory: height and drift against range and, for models with an
    angle of attack, the total angle of attack (deg) against time. Returns the Figure."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t = trajectory_table(solution)
    yawed = "total_aoa" in t
    fig, axes = plt.subplots(1, 3 if yawed else 2, figsize=(13 if yawed else 9, 3.8))
    axes[0].plot(t["x"], t["y"], lw=1)
    axes[0].set(xlabel="range x (m)", ylabel="height y (m)")
    axes[1].plot(t["x"], t["z"], lw=1)
    axes[1].set(xlabel="range x (m)", ylabel="drift z (m, right)")
    if yawed:
        axes[2].plot(t["time"], np.degrees(t["total_aoa"]), lw=0.6)
        axes[2].set(xlabel="time (s)", ylabel="total angle of attack (deg)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_trajectory(solution: eqx.Module, path: str | Path, *, title: str = "") -> Path:
    """Write [`jaxflight.trajectory_figure`][] to an image file (atomically); the path."""
    path = check_output_path(path, suffixes=(".png", ".pdf", ".svg"), what="--plot")
    fig = trajectory_figure(solution, title=title)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".").lower())
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


# --- batched runs over elevation --------------------------------------------------------


def _settings(case, overrides: dict) -> dict:
    run = case.run
    s = dict(
        duration=float(run.duration),
        rtol=float(run.rtol),
        atol=float(run.atol),
        max_steps=int(run.max_steps),
        aoa_limit=float(run.aoa_limit),
        solver=run.solver,
    )
    unknown = set(overrides) - set(s)
    if unknown:
        raise ValueError(f"unknown run setting(s) {sorted(unknown)}; known: {sorted(s)}.")
    s.update(overrides)
    if "max_steps" not in overrides:
        # Dense output keeps a buffer of `max_steps` steps per shot, written at every step:
        # a batched run costs in proportion to it. Start small; `_grow` retries larger.
        s["max_steps"] = min(s["max_steps"], FIRST_MAX_STEPS)
        s["max_steps_limit"] = int(run.max_steps)
    return s


def _grow(s: dict, results) -> dict | None:
    """Settings with a 4× step budget if a shot ran out of steps under the first budget."""
    limit = s.get("max_steps_limit")
    hit = np.any(np.asarray(results) == RESULTS.code(RESULTS.max_steps_reached))
    if not hit or limit is None or s["max_steps"] >= limit:
        return None
    return {**s, "max_steps": min(4 * s["max_steps"], limit)}


def _one_shot(model, config, initial, elevation, settings, adjoint=None):
    from ._simulate import SOLVERS, simulate

    shot = eqx.tree_at(lambda i: i.elevation, initial, elevation)
    duration = settings["duration"]
    ts = jnp.linspace(0.0, duration, N_SAVE)
    return simulate(
        model,
        config,
        shot,
        duration=duration,
        ts=ts,
        rtol=settings["rtol"],
        atol=settings["atol"],
        max_steps=settings["max_steps"],
        aoa_limit=settings["aoa_limit"],
        solver=SOLVERS[settings["solver"]](),
        adjoint=adjoint,
    )


@kept_program  # eqx.filter_jit; kept on disk between runs of a command
def _table_run(model, config, initial, elevations, settings):
    def one(e):
        sol = _one_shot(model, config, initial, e, settings)
        out = {k: v for k, v in model.summaries(sol).items()}
        out["result"] = sol.result
        return out, path_extremes(model_parameters(model, config), sol)

    return jax.vmap(one)(elevations)


class FiringTable(eqx.Module):
    """A firing table: impact data of one shot per elevation ([`jaxflight.firing_table`][]).

    **Fields** (arrays, one entry per elevation; SI, x downrange, z right):
    `elevation` (rad), `range`, `drift` (m, positive right), `time_of_flight` (s),
    `max_height` (m above the muzzle), `impact_speed` (m/s), `impact_angle` (rad below
    horizontal), `result` ([`jaxflight.RESULTS`][] codes: `successful` = landed,
    `max_duration` = had not landed at the case's `duration`, …), and `extra`: further
    per-shot summaries of the model (e.g. `max_total_aoa_deg` of the 6-DOF).
    """

    elevation: Float[Array, " n"]
    range: Float[Array, " n"]
    time_of_flight: Float[Array, " n"]
    drift: Float[Array, " n"]
    max_height: Float[Array, " n"]
    impact_speed: Float[Array, " n"]
    impact_angle: Float[Array, " n"]
    result: Int[Array, " n"]
    extra: dict

    def rows(self) -> dict[str, np.ndarray]:
        """The table as columns (`FIRING_TABLE_COLUMNS`, then the extras)."""
        out = {
            k: np.asarray(getattr(self, k)) for k in FIRING_TABLE_COLUMNS if k != "elevation_mil"
        }
        out = {
            "elevation": out.pop("elevation"),
            "elevation_mil": rad_to_mil(self.elevation),
            **out,
        }
        out.update({k: np.asarray(v) for k, v in self.extra.items()})
        return out

    def to_csv(self, path: str | Path, *, units: dict | None = None) -> Path:
        """Write the table to CSV (headers `name[unit]`, result as its name); the path."""
        from ._output import csv_header

        path = check_output_path(path, suffixes=(".csv",), what="firing table")
        rows = self.rows()
        units = {**FIRING_TABLE_COLUMNS, **(units or {})}
        with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([csv_header(k, units.get(k, "1")) for k in rows])
            for i in range(len(rows["elevation"])):
                w.writerow(
                    [
                        RESULTS.name(int(rows[k][i])) if k == "result" else repr(float(rows[k][i]))
                        for k in rows
                    ]
                )
        return path


def firing_table(
    case: Case, elevations: Float[ArrayLike, " n"] | Sequence[float], **settings: Any
) -> FiringTable:
    """Impact data of a `[launch]` case fired at each of `elevations`, in one batched run.

    **Arguments:**

    - `case`: a trajectory case ([`jaxflight.load_case`][] of a file with a `[launch]`
      table; any trajectory model).
    - `elevations`: quadrant elevations, rad, each in (−π/2, π/2) (checked before
      compiling; convert mil with `elevation_mil * 2π/6400`).
    - `settings`: overrides of the case's `[run]` settings: `duration` (s), `rtol`,
      `atol`, `max_steps`, `aoa_limit`, `solver`; and `threads`: CPU threads (default: the
      cores available, `os.sched_getaffinity`; 1 runs all shots in one program).

    Every shot is the case's launch with its elevation replaced, integrated under
    `jax.vmap` in one compiled program (adaptive steps per shot). The shots are dealt
    into one equal part per CPU core (every `threads`-th elevation), each a multiple of 8
    shots (padded with copies of its first shot, discarded: a second call with up to 8
    shots per part, whatever their number, reuses the compilation), run concurrently:
    100 elevations of the 105 mm 6-DOF in 1.41 s instead of 3.54 s on 2 cores
    (`benchmarks/threads_ab.py`), with bitwise the same table (tested). A shot that has not landed at
    `duration` has result `max_duration` and its "impact" values are those at `duration`.
    A [`jaxflight.PlausibilityWarning`][] names each coefficient table (or the
    atmosphere) whose range the shots left.

    **Returns:** a [`jaxflight.FiringTable`][].
    """
    table, extremes = _firing_table(case, elevations, settings)
    warn_plausibility(case, extremes)
    return table


def _firing_table(case, elevations, settings: dict) -> tuple[FiringTable, dict]:
    """[`jaxflight.firing_table`][] without the warnings: the table and the shots'
    `path_extremes`."""
    _check_trajectory_case(case)
    e = check_elevations(elevations)
    settings = dict(settings)
    threads = resolve_threads(settings.pop("threads", None))
    s = _settings(case, settings)
    out, extremes = _dealt_table_run(case, e, s, threads)
    while (bigger := _grow(s, out["result"])) is not None:
        s = bigger
        out, extremes = _dealt_table_run(case, e, s, threads)
    keys = [k for k in FIRING_TABLE_COLUMNS if k not in ("elevation", "elevation_mil")]
    extra = {k: v for k, v in out.items() if k not in keys}
    table = FiringTable(elevation=jnp.asarray(e), **{k: out[k] for k in keys}, extra=extra)
    return table, extremes


_PART_QUANTUM = 8  # shots per part, rounded up to a multiple of this (one program)


def _dealt_table_run(case, elevations: np.ndarray, s: dict, threads: int):
    """`_table_run` of every shot, the shots dealt into `threads` equal parts run
    concurrently (one compiled program): part i holds elevations i, i + T, i + 2T, …, so
    every part has shots of every length (a vmapped part runs until its longest lands).
    A part holds a multiple of `_PART_QUANTUM` shots (padded with copies of its own first
    shot, discarded, so the padding never lengthens the part): tables of 1 to 8 shots per
    part share one program, 9 to 16 the next, whatever the thread count."""
    model = case.model()
    n = len(elevations)
    parts = max(1, min(threads, n))
    size = _PART_QUANTUM * -(-n // (parts * _PART_QUANTUM))
    p = np.arange(parts * size)
    index = (p % size) * parts + p // size  # slot j of part i holds shot j*parts + i
    index = np.where(index < n, index, p // size)  # padding: part i's first shot, i
    dealt = jnp.asarray(elevations[index])

    def run(i):
        e_i = dealt[i * size : (i + 1) * size]
        return jax.block_until_ready(_table_run(model, case.config, case.initial, e_i, s))

    if parts == 1:
        outs = [run(0)]
    else:
        program = (model, case.config, case.initial, dealt[:size], s)
        outs = map_in_threads(run, [(i,) for i in range(parts)], program)
    k = np.arange(n)
    take = jnp.asarray((k % parts) * size + k // parts)  # where shot k was dealt
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[take], *outs)


# --- aiming -----------------------------------------------------------------------------


@kept_program
def _range_and_slope(model, config, initial, elevation, settings):
    def rng(e):
        sol = _one_shot(model, config, initial, e, settings, adjoint=diffrax.ForwardMode())
        extremes = path_extremes(model_parameters(model, config), sol)
        return sol.range, (sol.drift, sol.result, sol.time_of_flight, extremes)

    # Forward mode: one input, so one tangent pass beside the primal.
    r, slope, aux = jax.jvp(rng, (elevation,), (jnp.ones_like(elevation),), has_aux=True)
    return r, slope, aux


@dataclasses.dataclass(frozen=True)
class AimSolution:
    """The elevation that hits a range ([`jaxflight.aim`][]).

    - `elevation` (rad), `elevation_mil` (mil): quadrant elevation of the shot.
    - `range` (m): its computed range (within `tolerance` of the target); `target` (m).
    - `range_slope`: ∂range/∂elevation there, m/rad (exact, through the impact event).
    - `drift` (m, positive right) and `time_of_flight` (s) of that shot.
    - `deflection_correction` (rad), `deflection_correction_mil` (mil): the azimuth change
      that brings the drift back to the line of fire, `−atan(drift/range)` (positive to
      the right; a right-drifting shell is aimed left). `drift_correction_m`: `−drift`.
    - `max_range` (m) and `max_range_elevation` (rad): the largest range found on the
      coarse elevation scan (parabola through the best three points).
    - `iterations`: Newton iterations; `branch`: `"low"` or `"high"` angle.
    """

    elevation: float
    elevation_mil: float
    range: float
    target: float
    range_slope: float
    drift: float
    time_of_flight: float
    deflection_correction: float
    deflection_correction_mil: float
    drift_correction_m: float
    max_range: float
    max_range_elevation: float
    iterations: int
    branch: str

    def summary(self) -> dict:
        """JSON-able dict of the fields (with `units`)."""
        out = dataclasses.asdict(self)
        out["units"] = {
            "elevation": "rad",
            "elevation_mil": "mil",
            "range": "m",
            "target": "m",
            "range_slope": "m/rad",
            "drift": "m",
            "time_of_flight": "s",
            "deflection_correction": "rad",
            "deflection_correction_mil": "mil",
            "drift_correction_m": "m",
            "max_range": "m",
            "max_range_elevation": "rad",
        }
        return out


def aim(
    case: Case,
    range: float,
    *,
    high_angle: bool = False,
    scan: int = 24,
    tolerance: float = 0.05,
    max_iterations: int = 30,
    **settings: Any,
) -> AimSolution:
    """The quadrant elevation at which a `[launch]` case hits `range` (m), and its drift.

    **Arguments:**

    - `case`: a trajectory case (any trajectory model).
    - `range`: the target range, m (> 0), downrange at impact on the muzzle's level.
    - `high_angle`: take the elevation above that of maximum range (default: below).
    - `scan`: elevations of the coarse batched scan over (0, 88°) that brackets the root
      and locates the maximum range.
    - `tolerance`: stop when the computed range is within this many metres of `range`
      (default 0.05 m; at the default `rtol = 1e-8` the computed range itself is
      reproducible to about 1e-6 relative), or when the Newton step is below 1e-9 rad.
    - `settings`: overrides of the `[run]` settings (as [`jaxflight.firing_table`][]).

    Method: a batched scan ([`jaxflight.firing_table`][]) brackets the root; then Newton's
    method on `range(θ) − R` with the exact derivative ∂range/∂θ (reverse-mode
    through the integration and the impact event), kept inside the bracket (a step that
    leaves it is replaced by bisection).

    A [`jaxflight.PlausibilityWarning`][] names each coefficient table (or the
    atmosphere) whose range the aimed shot left. Raises `ValueError` if `range` is beyond the maximum range found by the scan (the
    message gives it), or if no shot of the scan lands within `duration`.

    **Returns:** an [`jaxflight.AimSolution`][].
    """
    _check_trajectory_case(case)
    target = float(range)
    if not math.isfinite(target) or target <= 0:
        raise ValueError(f"`range` = {range!r} m must be a positive distance in m.")
    s = _settings(case, settings)
    grid = np.radians(np.linspace(1.0, 88.0, int(scan)))
    table, _ = _firing_table(case, grid, settings)  # the scan's shots are not the answer
    ok = np.asarray(table.result) == RESULTS.code(RESULTS.successful)
    if not ok.any():
        raise ValueError(
            f"no shot of the elevation scan landed within [run] duration = {s['duration']:g} s; "
            "raise the duration."
        )
    ranges = np.where(ok, np.asarray(table.range), -np.inf)
    k = int(np.argmax(ranges))
    r_max, e_max = float(ranges[k]), float(grid[k])
    if 0 < k < len(grid) - 1 and ok[k - 1] and ok[k + 1]:
        # Parabola through the best three points of the (uniform) scan.
        r0, r1, r2 = ranges[k - 1], ranges[k], ranges[k + 1]
        den = r0 - 2 * r1 + r2
        if den < 0:
            shift = 0.5 * (r0 - r2) / den
            h = grid[1] - grid[0]
            e_max = float(grid[k] + shift * h)
            r_max = float(r1 - 0.25 * (r0 - r2) * shift)
    if target > r_max:
        raise ValueError(
            f"range {target:g} m is beyond the maximum range of this case, about {r_max:.6g} m "
            f"at {float(rad_to_mil(e_max)):.5g} mil ({math.degrees(e_max):.4g} deg); give a "
            "shorter range or a higher muzzle velocity."
        )
    side = np.arange(len(grid)) <= k if not high_angle else np.arange(len(grid)) >= k
    idx = np.flatnonzero(side & ok)
    f = ranges[idx] - target
    # The bracket: neighbouring scan points (on this branch) whose ranges straddle R.
    lo = hi = None
    why = f"the range may be too close to the maximum range ≈ {r_max:.6g} m"
    for a, b in zip(idx[:-1], idx[1:]):
        fa, fb = ranges[a] - target, ranges[b] - target
        if fa == 0 or fa * fb < 0:
            lo, hi = grid[a], grid[b]
            break
    if lo is None:
        if not high_angle and idx.size and f[0] > 0:
            lo, hi = 1e-6, grid[idx[0]]  # shorter than the lowest scan point
            why = (
                f"the range is shorter than that at {math.degrees(grid[idx[0]]):.3g} deg "
                f"({ranges[idx[0]]:.6g} m), so close to the muzzle that the shot lands "
                "within a few integration steps; give a longer range"
            )
        elif high_angle and idx.size and f[-1] > 0:
            lo, hi = grid[idx[-1]], math.radians(89.9)
        else:
            lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    model = case.model()
    extremes = {}  # of the last shot evaluated

    def evaluate(e):
        nonlocal s
        while True:
            r, slope, (drift, res, tof, ext) = _range_and_slope(
                model, case.config, case.initial, jnp.asarray(e, dtype=float), s
            )
            if (bigger := _grow(s, res)) is None:
                extremes.update(ext)
                return float(r), float(slope), float(drift), int(res), float(tof)
            s = bigger

    r_lo = evaluate(lo)[0] - target
    e = 0.5 * (lo + hi)
    # Start from the linear interpolation of the bracket.
    r_hi = evaluate(hi)[0] - target
    if r_hi != r_lo:
        e = lo - r_lo * (hi - lo) / (r_hi - r_lo)
    for it in np.arange(1, max_iterations + 1).tolist():
        r, slope, drift, res, tof = evaluate(e)
        if res != RESULTS.code(RESULTS.successful):
            raise ValueError(
                f"the shot at {math.degrees(e):.6g} deg did not land ({RESULTS.name(res)}); "
                "raise [run] duration."
            )
        fe = r - target
        if abs(fe) <= tolerance or (slope != 0 and abs(fe / slope) <= 1e-9):
            corr = -math.atan2(drift, r) + 0.0
            warn_plausibility(case, extremes)
            return AimSolution(
                elevation=e,
                elevation_mil=float(rad_to_mil(e)),
                range=r,
                target=target,
                range_slope=slope,
                drift=drift,
                time_of_flight=tof,
                deflection_correction=corr,
                deflection_correction_mil=float(rad_to_mil(corr)),
                drift_correction_m=-drift + 0.0,
                max_range=r_max,
                max_range_elevation=e_max,
                iterations=it,
                branch="high" if high_angle else "low",
            )
        if (fe < 0) == (r_lo < 0):
            lo, r_lo = e, fe
        else:
            hi = e
        step = e - fe / slope if slope != 0 else math.nan
        a, b = min(lo, hi), max(lo, hi)
        e = step if a < step < b else 0.5 * (a + b)
    raise ValueError(
        f"aim: Newton did not reach {target:g} m within {tolerance:g} m in {max_iterations} "
        f"iterations (last elevation {math.degrees(e):.6g} deg); {why}."
    )

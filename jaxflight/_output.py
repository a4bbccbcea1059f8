"""Writing a single run's histories (netCDF / CSV), its summary, and its plot.

Every output states its units: the CSV header is `name[unit]` (`time[s]`, `alpha[rad]`,
…), the netCDF file follows the CF-1.10 conventions (`units`, `long_name`, result and stop
time, provenance), and the JSON summary has a `units` map beside its values (NaN and
infinities are written as `null`).
"""

from __future__ import annotations

import csv
import json
import math
import platform
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._files import atomic_output, check_output_path
from ._results import RESULTS

if TYPE_CHECKING:  # annotations only: `_solution` calls into this module
    from ._solution import FlightSolution

#: Columns of `jaxflight simulate --out`, with units.
HISTORY_COLUMNS = {
    "time": "s",
    "beta": "rad",
    "alpha": "rad",
    "beta_rate": "rad/s",
    "alpha_rate": "rad/s",
    "total_aoa": "rad",
    "roll_angle": "rad",
    "roll_rate": "rad/s",
}

#: CF `long_name` of each history column.
LONG_NAMES = {
    "time": "time since the start of the run",
    "beta": "angle of sideslip beta = Re(xi), non-rolling frame",
    "alpha": "angle of attack alpha = Im(xi), non-rolling frame",
    "beta_rate": "rate of change of beta",
    "alpha_rate": "rate of change of alpha",
    "total_aoa": "total angle of attack alpha_T = |xi|",
    "roll_angle": "roll angle phi (unwrapped)",
    "roll_rate": "roll rate p",
}

#: Units of the numeric values of `summary()`.
SUMMARY_UNITS = {
    "stop_time": "s",
    "max_total_aoa_deg": "deg",
    "time_of_max_total_aoa": "s",
    "final_total_aoa_deg": "deg",
    "final_roll_rate": "rad/s",
    "final_p_over_omega1": "1",
    "final_time": "s",
    "num_steps": "1",
    "num_rejected_steps": "1",
}


def csv_header(name: str, unit: str) -> str:
    """Column header with its unit, as every CSV writer of jaxflight writes it: `alpha[rad]`."""
    return f"{name}[{unit}]"


def history_table(sol: FlightSolution, *, valid_only: bool = True) -> dict[str, np.ndarray]:
    """The `HISTORY_COLUMNS` of one run as numpy arrays (only reached save times by default)."""
    cols = {
        "time": sol.time,
        "beta": sol.beta,
        "alpha": sol.alpha,
        "beta_rate": sol.beta_rate,
        "alpha_rate": sol.alpha_rate,
        "total_aoa": sol.total_aoa,
        "roll_angle": sol.roll_angle,
        "roll_rate": sol.roll_rate,
    }
    mask = np.asarray(sol.valid) if valid_only else slice(None)
    return {k: np.asarray(v)[mask] for k, v in cols.items()}


def _finite_or_none(x) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def summary(sol: FlightSolution) -> dict:
    """JSON-able summary of one run: extreme yaw, final state, result, and a `units` map.

    Extremes are taken over the save points and the state at the stop; the "final" values
    are those at the stop (`final_time`), which for a run that diverged or failed lies
    between save points (the solution holds the stop state after the last reached save
    time). Non-finite values are `None`.
    """
    valid = np.asarray(sol.valid)
    aoa_all = np.asarray(sol.total_aoa)
    time_all = np.asarray(sol.time)
    code = int(sol.result)
    stop_time = float(sol.stop_time)
    # Index of the stop state: the last save point, which holds the stop state when the run
    # ended early, and is the final time otherwise.
    last = aoa_all.shape[0] - 1
    candidates = np.flatnonzero(valid).tolist()
    if last not in candidates:
        candidates.append(last)
    cand = np.asarray(candidates)
    aoa = aoa_all[cand]
    t_of = np.where(cand == last, stop_time, time_all[cand])
    finite = np.isfinite(aoa)
    if finite.any():
        i = int(np.argmax(np.where(finite, aoa, -np.inf)))
        max_aoa, t_max = float(np.degrees(aoa[i])), float(t_of[i])
    else:
        max_aoa, t_max = None, None
    info = {
        "result": RESULTS.name(code),
        "message": RESULTS.message(code),
        "stop_time": stop_time,
        "max_total_aoa_deg": _finite_or_none(max_aoa) if max_aoa is not None else None,
        "time_of_max_total_aoa": t_max,
        "final_total_aoa_deg": _finite_or_none(np.degrees(aoa_all[last])),
        "final_roll_rate": _finite_or_none(np.asarray(sol.roll_rate)[last]),
        "final_p_over_omega1": _finite_or_none(np.asarray(sol.p_over_omega1)[last]),
        "final_time": stop_time,
        "num_steps": int(sol.stats["num_steps"]),
        "num_rejected_steps": int(sol.stats["num_rejected_steps"]),
    }
    if int(valid.sum()) < 3 and code != RESULTS.code(RESULTS.successful):
        info["note"] = (
            f"only {int(valid.sum())} save point(s) before the stop at {stop_time:.6g} s: "
            "extremes between save points are not seen; reduce [run] save_interval."
        )
    info["units"] = dict(SUMMARY_UNITS)
    return info


def provenance(case, case_text: str) -> dict:
    """Global attributes recording where a result came from: case text, source, versions."""
    import diffrax
    import equinox
    import jax

    from ._version import __version__

    return {
        "case": case_text,
        "case_source": str(case.source),
        "model": case.run.model,
        "jaxflight_version": __version__,
        "jax_version": jax.__version__,
        "diffrax_version": diffrax.__version__,
        "equinox_version": equinox.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
    }


def write_history(sol: FlightSolution, path: str | Path, *, attrs: dict | None = None) -> Path:
    """Write the run's histories to `.nc` (netCDF4, CF-1.10) or `.csv`, by suffix.

    The path is checked first (suffix, directory) and the file is written to a temporary
    name and renamed onto `path` (a symlink at `path` is replaced, never written through).
    """
    path = check_output_path(path, suffixes=(".nc", ".csv"), what="output file")
    if hasattr(sol, "history_columns"):  # a model with its own columns (e.g. `reentry`)
        table, units, long_names = sol.history_columns()
    else:
        table, units, long_names = history_table(sol), HISTORY_COLUMNS, LONG_NAMES
    if path.suffix.lower() == ".csv":
        with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([csv_header(k, units[k]) for k in table])
            for row in zip(*table.values()):
                w.writerow([repr(float(x)) for x in row])
        return path
    import xarray as xr

    code = int(sol.result)
    data_vars = {
        k: ("time", v, {"units": units[k], "long_name": long_names[k]})
        for k, v in table.items()
        if k != "time"
    }
    data_vars["result"] = (
        (),
        np.int32(code),
        {
            "long_name": "integration result code",
            "flag_values": np.arange(len(RESULTS.names), dtype=np.int32),
            "flag_meanings": " ".join(RESULTS.names),
        },
    )
    data_vars["stop_time"] = (
        (),
        float(sol.stop_time),
        {"units": "s", "long_name": "time at which the integration ended"},
    )
    ds = xr.Dataset(
        data_vars,
        coords={"time": ("time", table["time"], {"units": "s", "long_name": long_names["time"]})},
    )
    now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    ds.attrs.update(
        {
            "Conventions": "CF-1.10",
            "title": "jaxflight single-run histories",
            "source": "jaxflight simulate",
            "history": f"{now} written by jaxflight",
            "result": RESULTS.name(code),
            "result_message": RESULTS.message(code),
            "stop_time_s": float(sol.stop_time),
        }
    )
    ds.attrs.update(
        {k: (json.dumps(v) if isinstance(v, dict) else v) for k, v in (attrs or {}).items()}
    )
    with atomic_output(path) as tmp:
        try:
            ds.to_netcdf(tmp, engine="netcdf4")
        except RuntimeError as e:  # netCDF/HDF library errors
            raise OSError(f"{path}: netCDF write failed: {e}") from e
    return path


def plot_run(sol: FlightSolution, path: str | Path, *, title: str = "") -> Path:
    """Plot α_T(t), p(t) and the ξ-plane trace (β, α) to an image file (written atomically)."""
    path = Path(path)
    fig = run_figure(sol, title=title)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".").lower() or "png")
    return path


def run_figure(sol: FlightSolution, *, title: str = ""):
    """The figure of `plot_run` as a matplotlib `Figure` (no pyplot, no backend change)."""
    from matplotlib.figure import Figure

    table = history_table(sol)
    fig = Figure(figsize=(15, 4.2))
    axes = fig.subplots(1, 3)
    axes[0].plot(table["time"], np.degrees(table["total_aoa"]), lw=0.8)
    axes[0].set(xlabel="time (s)", ylabel="total angle of attack α_T (deg)")
    axes[1].plot(table["time"], table["roll_rate"], lw=0.8)
    axes[1].set(xlabel="time (s)", ylabel="roll rate p (rad/s)")
    axes[2].plot(np.degrees(table["beta"]), np.degrees(table["alpha"]), lw=0.4)
    axes[2].set(xlabel="β = Re ξ (deg)", ylabel="α = Im ξ (deg)", aspect="equal")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"result: {RESULTS.name(int(sol.result))}")
    fig.tight_layout()
    return fig

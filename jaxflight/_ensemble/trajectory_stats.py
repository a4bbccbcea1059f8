"""Summaries of a trajectory (`[launch]` case) Monte Carlo: impact dispersion and the exact
sensitivities of the nominal shot.

- Mean point of impact (MPI): the mean range and drift of the samples that reached the
  ground (`successful`).
- Range and deflection (drift) standard deviations about the MPI (sample standard
  deviations, `ddof = 1`).
- CEP, circular error probable about the MPI: the **empirical median** of the radial miss
  distances `√((x − x̄)² + (z − z̄)²)` of the successful samples (a distribution-free
  estimator; for a circular normal it estimates 1.1774 σ).
- The sensitivity table of the nominal shot: ∂range and ∂drift with respect to every
  dispersed input at its nominal value, exact (reverse-mode automatic differentiation
  through [`jaxflight.simulate`][] at tight tolerances and its ground-impact root), in m
  per the input's case-file unit.
"""

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from .._case import Case
from .._results import RESULTS
from .stats import failed_mask, probability, quantiles

#: Estimator of the CEP in [`trajectory_summary`][] (also in the JSON summary).
CEP_ESTIMATOR = (
    "empirical median of the radial miss distances about the mean point of impact "
    "(successful samples)"
)


def nominal_inputs(case, keys: Sequence[str]) -> dict[str, float]:
    """The nominal value of each key of a trajectory case, in case-file units (the values
    `case.replaced` leaves unchanged; coefficient factors are 1)."""
    from .._case import _MIL_PER_TURN, FACTOR_SUFFIX

    cfg, init = case.config, case.initial
    out = {}
    for key in keys:
        if key.endswith(FACTOR_SUFFIX):
            value = 1.0
        elif key in ("diameter", "mass", "Ix", "Iy"):
            value = getattr(cfg.vehicle, key)
        elif key in ("wind_x", "wind_y", "wind_z"):
            value = np.asarray(cfg.wind)["xyz".index(key[-1])]
        elif key == "elevation_mil":
            value = float(init.elevation) * _MIL_PER_TURN / (2 * math.pi)
        elif key == "altitude":
            value = cfg.altitude
        elif hasattr(init, key):
            value = getattr(init, key)
        elif key == "CD" and hasattr(cfg, "drag"):
            value = cfg.drag
        else:
            value = getattr(cfg.aero, key)
        out[key] = float(np.asarray(value))
    return out


def nominal_sensitivities(
    case: Case,
    keys: Sequence[str],
    *,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    step_size: float | None = None,
    save_points: int = 3,
) -> dict:
    """Exact sensitivities of the nominal shot of a trajectory case.

    **Arguments:** `case`: a trajectory ([`jaxflight.Case`][] with `[launch]`); `keys`:
    case keys (as in its `[dispersion]` table); `rtol`, `atol`: tolerances of the
    differentiated [`jaxflight.simulate`][] run (default 1e-12, tighter than a case's: see
    below), or `step_size`, a fixed step in s; `save_points`: its save points (the impact
    point does not depend on them).

    Why tight tolerances: reverse mode differentiates the discrete solution with its steps
    frozen, and no step controller controls the derivative's error across the kinks of a
    Mach table. On the 105 mm drag table at 400 m/s and 45°, ∂range/∂V₀ is 18.7255 m per
    m/s by central differences (rtol 1e-12) and from the ensemble's own ranges; reverse
    mode gives 18.575 at rtol 1e-8 (−0.8 %), 18.651 on fixed 0.01 s steps (−0.4 %) and
    18.7257 at rtol 1e-12 (+1e-5). At rtol 1e-12 the result still moves by up to 2e-4
    relative with the last bits of the computation (18.7274 with the knot-counting table
    lookups, 18.7219 compiled without LLVM's optimisations), which shift the frozen steps
    against the kinks: tested to 3e-4.

    **Returns:** `{key: {"nominal": value, "range": ∂range/∂key, "drift": ∂drift/∂key}}`
    (m per the key's unit), from `jax.jacrev` through `simulate` (solver and duration
    from the case's `[run]`); `range`, `drift`, `result` of the nominal shot under the key
    `"_nominal"`.
    """
    keys = tuple(keys)
    x0 = nominal_inputs(case, keys)
    ts = jnp.linspace(0.0, case.run.duration, save_points)

    def shot(x):
        config, initial = case.replaced(dict(zip(keys, x)))
        sol = dataclasses.replace(case, config=config, initial=initial).simulate(
            ts=ts, rtol=rtol, atol=atol, step_size=step_size
        )
        return jnp.stack([sol.range, sol.drift]), sol.result

    x = jnp.asarray([x0[k] for k in keys], dtype=jnp.result_type(float))
    (rd, result) = shot(x)
    out = {
        "_nominal": {
            "range": float(rd[0]),
            "drift": float(rd[1]),
            "result": RESULTS.name(int(result)),
        }
    }
    if keys:
        jac = np.asarray(jax.jacrev(lambda v: shot(v)[0])(x))
        for j, k in enumerate(keys):
            out[k] = {"nominal": x0[k], "range": float(jac[0, j]), "drift": float(jac[1, j])}
    return out


def trajectory_summary(
    ds: xr.Dataset, *, confidence: float = 0.95, qs: Sequence[float] = (0.05, 0.5, 0.95)
) -> dict:
    """The summary of a trajectory Monte Carlo, as a dict.

    - `n_samples`, `counts` (samples per result name), `p_max_duration` (not landed
      within `duration`), `p_failed` ([`Probability`][] with intervals);
    - `mean_point_of_impact`: `{"range", "drift"}` (m), `range_std`, `drift_std` (m),
      `cep` (m; `cep_estimator` says how), over the successful samples;
    - `time_of_flight_mean` (s), `impact_speed_mean` (m/s), `impact_angle_mean` (rad),
      `range_quantiles` (m);
    - `failed_samples`: indices of samples whose integration failed;
    - `sensitivity`: the nominal shot's table ([`nominal_sensitivities`][]) when the
      dataset carries it (attribute `nominal_sensitivity`, written by `jaxflight mc`).
    """
    import json

    result = np.asarray(ds["result"].values)
    ok = result == RESULTS.code(RESULTS.successful)
    failed = failed_mask(result)
    x = np.asarray(ds["range"].values, float)[ok]
    z = np.asarray(ds["drift"].values, float)[ok]
    nan = math.nan
    mx, mz = (float(np.mean(x)), float(np.mean(z))) if x.size else (nan, nan)
    sx = float(np.std(x, ddof=1)) if x.size > 1 else nan
    sz = float(np.std(z, ddof=1)) if z.size > 1 else nan
    cep = float(np.median(np.hypot(x - mx, z - mz))) if x.size else nan

    def mean(name):
        v = np.asarray(ds[name].values, float)[ok]
        return float(np.mean(v)) if v.size else nan

    out = {
        "n_samples": int(result.size),
        "counts": RESULTS.counts(result),
        "p_max_duration": probability(
            result == RESULTS.code(RESULTS.max_duration), confidence=confidence
        ),
        "p_failed": probability(failed, confidence=confidence),
        "mean_point_of_impact": {"range": mx, "drift": mz},
        "range_std": sx,
        "drift_std": sz,
        "cep": cep,
        "cep_estimator": CEP_ESTIMATOR,
        "time_of_flight_mean": mean("time_of_flight"),
        "impact_speed_mean": mean("impact_speed"),
        "impact_angle_mean": mean("impact_angle"),
        "range_quantiles": quantiles(x, qs),
        "failed_samples": np.asarray(ds["sample"].values)[failed].tolist(),
    }
    text = ds.attrs.get("nominal_sensitivity")
    if text:
        out["sensitivity"] = json.loads(text) if isinstance(text, str) else text
    return out


def format_trajectory_summary(summary: dict, *, max_listed: int = 20) -> str:
    """Human-readable text of [`trajectory_summary`][]'s dict."""
    lines = [f"samples          {summary['n_samples']}"]
    counts = ", ".join(f"{k} {v}" for k, v in summary["counts"].items() if v or k == "successful")
    lines.append(f"results          {counts}")
    lines.append(f"P(max_duration)  {summary['p_max_duration']}")
    mpi = summary["mean_point_of_impact"]
    lines.append(f"mean impact      range {mpi['range']:.2f} m, drift {mpi['drift']:.3f} m")
    lines.append(
        f"dispersion       σ range {summary['range_std']:.3f} m, σ deflection "
        f"{summary['drift_std']:.3f} m, CEP {summary['cep']:.3f} m (median radial miss)"
    )
    lines.append(
        f"impact           time of flight {summary['time_of_flight_mean']:.3f} s, speed "
        f"{summary['impact_speed_mean']:.2f} m/s, angle "
        f"{math.degrees(summary['impact_angle_mean']):.3f} deg (means)"
    )
    sens = summary.get("sensitivity")
    if sens:
        nom = sens["_nominal"]
        lines.append(
            f"nominal shot     range {nom['range']:.3f} m, drift {nom['drift']:.4f} m "
            f"({nom['result']}); exact sensitivities:"
        )
        lines.append(f"  {'input':<18}{'nominal':>14}{'∂range':>16}{'∂drift':>16}")
        for k, v in sens.items():
            if k != "_nominal":
                lines.append(
                    f"  {k:<18}{v['nominal']:>14.6g}{v['range']:>16.6g}{v['drift']:>16.6g}"
                )
    failed = summary["failed_samples"]
    if failed:
        shown = ", ".join(map(str, failed[:max_listed])) + (
            " …" if len(failed) > max_listed else ""
        )
        lines.append(
            f"FAILED samples   {len(failed)} (integration failed, kept and flagged): {shown}"
        )
    return "\n".join(lines)


__all__ = [
    "CEP_ESTIMATOR",
    "format_trajectory_summary",
    "nominal_inputs",
    "nominal_sensitivities",
    "trajectory_summary",
]

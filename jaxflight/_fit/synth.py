"""Synthetic range data from any model: for tests, notebooks and experiment planning."""

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from .._aerodynamics import COEFFICIENT_NAMES
from .._case import Case
from .._initial import AbstractInitialState, ModalInitialState
from .._models import AbstractModel, CoupledYawRoll
from .._results import RESULTS
from .._simulate import simulate
from .data import CHANNELS, FlightData, RangeData

#: Default noise, rad: 0.1° on α and β, 0.5° on the roll angle, 1°/s on the roll rate.
DEFAULT_NOISE: dict[str, float] = {
    "alpha": float(np.deg2rad(0.1)),
    "beta": float(np.deg2rad(0.1)),
    "roll_angle": float(np.deg2rad(0.5)),
    "roll_rate": float(np.deg2rad(1.0)),
}


def station_times(
    duration: float, stations: int | None = None, spacing: float | None = None
) -> Float[np.ndarray, " n"]:
    """Observation times (s) from 0 to `duration`: `stations` evenly spaced, or every `spacing` s."""
    if (stations is None) == (spacing is None):
        raise ValueError("Give exactly one of `stations` (a count) or `spacing` (s).")
    if not duration > 0:
        raise ValueError(f"`duration` must be > 0 s, got {duration!r}.")
    if stations is not None:
        if int(stations) != stations or stations < 2:
            raise ValueError(f"`stations` must be an integer >= 2, got {stations!r}.")
        return np.linspace(0.0, duration, int(stations))
    if not 0 < spacing <= duration:
        raise ValueError(f"`spacing` must be in (0, duration = {duration}] s, got {spacing!r}.")
    n = int(np.floor(duration / spacing + 1e-9)) + 1
    return np.arange(n) * spacing


def random_initial_states(
    n: int,
    *,
    seed: int = 0,
    k1: tuple[float, float] = (0.10, 0.25),
    k2: tuple[float, float] = (0.0, 0.05),
    roll_rate: tuple[float, float] = (0.0, 4.0),
) -> list[ModalInitialState]:
    """`n` modal initial states drawn uniformly: amplitudes `k1`, `k2` (rad), phases and
    roll angle in [0, 2π), roll rate in `roll_rate` (rad/s).

    The defaults excite the Maple–Synge cubics (moderate yaw) and start below the
    resonant spin p = ω₁ ≈ 5 rad/s of the Table 1 missile, so that with C_ℓ0 > 0 every
    roll history passes through resonance, which is what excites C_ℓγδ⁴ (and C_mγδ²):
    for 8 flights of 3 s the C_ℓγδ⁴ standard error is 3× smaller than with initial spins
    spread over 0–10 rad/s, most of which start above resonance.
    """
    rng = np.random.default_rng([int(seed), 0])
    out = []
    for _ in range(n):
        out.append(
            ModalInitialState(
                k1=float(rng.uniform(*k1)),
                k2=float(rng.uniform(*k2)),
                theta1=float(rng.uniform(0, 2 * np.pi)),
                theta2=float(rng.uniform(0, 2 * np.pi)),
                roll_angle=float(rng.uniform(0, 2 * np.pi)),
                roll_rate=float(rng.uniform(*roll_rate)),
            )
        )
    return out


def _number_or_object(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


def synthesize(
    case: Case,
    *,
    flights: int = 8,
    duration: float = 3.0,
    stations: int | None = None,
    spacing: float | None = None,
    noise: Mapping[str, float | int] | None = None,
    channels: Sequence[str] = ("alpha", "beta", "roll_angle"),
    seed: int = 0,
    noise_seed: int | None = None,
    initial: Sequence[AbstractInitialState] | None = None,
    k1: tuple[float, float] = (0.10, 0.25),
    k2: tuple[float, float] = (0.0, 0.05),
    roll_rate: tuple[float, float] = (0.0, 4.0),
    outliers: float = 0.0,
    outlier_scale: float = 30.0,
    model: AbstractModel | None = None,
    write_sigma: bool = True,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> RangeData:
    """Simulated range observations of several flights of one case.

    **Arguments:**

    - `case`: the [`jaxflight.Case`][] whose coefficients generate the data (also the
      shared case of the result).
    - `flights`: number of flights (ignored if `initial` is given).
    - `duration`: observed time per flight, s. `stations` (count, default 151) or
      `spacing` (s): evenly spaced observation times from 0 to `duration`.
    - `noise`: channel → standard deviation of white Gaussian noise (rad, rad/s); default
      `DEFAULT_NOISE` (0.1° on α, β, 0.5° on the roll angle). 0 gives exact data.
    - `channels`: which of `alpha`, `beta`, `roll_angle`, `roll_rate` to record.
    - `seed`: seeds the per-flight initial conditions; `noise_seed` (default `seed`) the
      noise and outliers, so that the same flights can be re-observed with fresh noise.
    - `initial`: explicit initial states (one per flight), else
      [`jaxflight.random_initial_states`][] with the ranges `k1`, `k2` (rad) and `roll_rate` (rad/s).
    - `outliers`: fraction of values per channel replaced by gross errors of
      `outlier_scale` sigmas (random sign, magnitude uniform in [0.5, 1] × scale).
    - `model`: the generating model (default [`jaxflight.CoupledYawRoll`][]).
    - `write_sigma`: record the noise sigmas as per-row `sigma_<channel>` values.
    - `rtol`, `atol`: integration tolerances (tight: the data should be exact to well
      below the noise).

    **Returns:** [`jaxflight.RangeData`][] whose flights carry `truth` (coefficients, initial state
    in direct form at t = 0, outlier rows).
    """
    model = CoupledYawRoll() if model is None else model
    if tuple(model.observable_channels) != CHANNELS or not hasattr(case.config, "nondimensional"):
        raise ValueError(
            f"`synthesize` makes yaw–roll range data (channels {', '.join(CHANNELS)}); model "
            f"{model.name!r} with a case of model {case.run.model!r} is not one. For a "
            "trajectory, simulate it and build the data with `from_arrays`."
        )
    for c in channels:
        if c not in CHANNELS:
            raise ValueError(f"Unknown channel {c!r}; known: {', '.join(CHANNELS)}.")
    noise = dict(DEFAULT_NOISE if noise is None else noise)
    for c in channels:
        if c not in noise:
            noise[c] = DEFAULT_NOISE[c]
        if not (np.isfinite(noise[c]) and noise[c] >= 0):
            raise ValueError(f"Noise sigma of {c!r} must be finite and >= 0, got {noise[c]!r}.")
    if not 0 <= outliers < 0.5:
        raise ValueError(f"`outliers` is a fraction in [0, 0.5), got {outliers!r}.")
    if stations is None and spacing is None:
        stations = 151
    ts = station_times(duration, stations, spacing)
    if initial is None:
        if int(flights) != flights or flights < 1:
            raise ValueError(f"`flights` must be a positive integer, got {flights!r}.")
        initial = random_initial_states(flights, seed=seed, k1=k1, k2=k2, roll_rate=roll_rate)
    initial = list(initial)
    types = {type(s) for s in initial}
    if len(types) != 1:
        raise ValueError("All `initial` states must be of one type (all modal or all direct).")
    # A loop over flights rather than a vmap: one (cheaper) compilation, no lockstep.
    sols = [
        simulate(
            model,
            case.config,
            ini,
            duration=duration,
            ts=ts,
            rtol=rtol,
            atol=atol,
            max_steps=case.run.max_steps,
            aoa_limit=case.run.aoa_limit,
        )
        for ini in initial
    ]
    sol = jax.tree.map(lambda *x: jnp.stack(x), *sols)
    codes = np.asarray(sol.result)
    bad = np.flatnonzero(codes != RESULTS.code(RESULTS.successful))
    if bad.size:
        raise ValueError(
            f"Synthetic flights {bad.tolist()} did not complete: "
            f"{[RESULTS.message(codes[i]) for i in bad]}. Reduce k1/k2 or the duration."
        )
    clean = {
        "alpha": np.asarray(sol.alpha),
        "beta": np.asarray(sol.beta),
        "roll_angle": np.asarray(sol.roll_angle),
        "roll_rate": np.asarray(sol.roll_rate),
    }
    rng = np.random.default_rng([int(seed if noise_seed is None else noise_seed), 1])
    coeffs = {n: getattr(case.config.aero, n) for n in COEFFICIENT_NAMES if n != "CLa"}
    out = []
    n = ts.size
    for i in range(len(initial)):
        values, sigma, rows_out = {}, {}, {}
        for c in channels:
            v = clean[c][i] + noise[c] * rng.standard_normal(n)
            k = int(round(outliers * n))
            if k:
                idx = np.sort(rng.choice(n, size=k, replace=False))
                sign = rng.choice([-1.0, 1.0], size=k)
                v[idx] += (
                    sign * rng.uniform(0.5, 1.0, size=k) * outlier_scale * max(noise[c], 1e-12)
                )
                rows_out[c] = idx
            values[c] = v
            if write_sigma and noise[c] > 0:
                sigma[c] = np.full(n, noise[c])
        truth = {
            "coefficients": {k: _number_or_object(v) for k, v in coeffs.items()},
            "xi": complex(np.asarray(sol.xi)[i, 0]),
            "xi_rate": complex(np.asarray(sol.xi_rate)[i, 0]),
            "roll_angle": float(np.asarray(sol.roll_angle)[i, 0]),
            "roll_rate": float(np.asarray(sol.roll_rate)[i, 0]),
            "outlier_rows": rows_out,
            "clean": {c: clean[c][i] for c in channels},
        }
        out.append(
            FlightData(name=f"{i + 1}", time=ts.copy(), values=values, sigma=sigma, truth=truth)
        )
    return RangeData(flights=tuple(out), case=case, source="<synthetic>")

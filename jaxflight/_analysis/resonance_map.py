"""Resonance map: which (k₁, Γ₀) pass through roll–yaw resonance, integrated and predicted.

A grid of initial nutation amplitudes `k₁` and resonant phases `Γ₀ = 4(φ₀ − θ₁)`
(eq. 5.39, θ₁ = 0, so φ₀ = Γ₀/4), released at the resonant spin `p = ω₁` (or a given roll
rate) with no precession, is integrated with the full coupled model in the batched
engine ([`jaxflight.run_chunk`][]) and classified; beside it, the prediction of the
nonlinear passage slow flow ([`jaxflight.resonance_passage_flow`][]).

Outcomes (integration): `passed` (finished with `|p̄/p̄_ss − 1| ≤ 0.05`, the yaw bounded by
the angle-of-attack limit), `locked` (finished with `|p̄/p̄_r − 1| ≤ 0.10`), `diverged`
(`|ξ|` reached the limit), `undecided` (none of these by the end of the flight) and
`failed` (the engine could not integrate the sample). The slow flow uses the same spin
tests; as a cubic truncation it cannot follow the yaw past ≈ 30°, so a slow-flow passage
that ends neither passed nor locked (its nutation grew and the induced roll threw the
spin back) is predicted `diverged`, as is one whose k exceeds the limit.
"""

import math
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._custom_types import RealScalarLike
from .._ensemble.engine import EnsembleSettings, run_chunk
from .._models.coupled import CoupledYawRoll
from .._parameters import NondimensionalParameters
from .._results import RESULTS
from .critical import steady_pbar
from .multiple_scales import resonant_spin
from .resonance_passage import passage_grid

OUTCOMES = ("passed", "locked", "diverged", "undecided", "failed")
#: Default engine step, s: outcomes and max p/ω₁ unchanged when halved (Table 1 passage).
DEFAULT_DT = 0.01


class ResonanceMap(eqx.Module):
    """Outcome of the passage through resonance on a `k₁ × Γ₀` grid (shape `(N, M)`).

    **Fields:** `k1` (rad, `(N,)`), `gamma0` (rad, `(M,)`), `outcome`, `predicted`
    (strings from `OUTCOMES`: integration and slow flow), `max_roll_ratio` (max of p/ω₁
    over the saved history, ω₁ the resonant roll rate at V₀), `final_roll_ratio`
    (p̄/p̄_r at the end or stop), `max_total_aoa` (rad), `roll_rate` (initial p, rad/s),
    `resonance_roll_rate`, `steady_roll_rate` (rad/s at V₀), `duration`, `dt` (s).
    """

    k1: np.ndarray
    gamma0: np.ndarray
    outcome: np.ndarray
    predicted: np.ndarray
    max_roll_ratio: np.ndarray
    final_roll_ratio: np.ndarray
    max_total_aoa: np.ndarray
    roll_rate: float
    resonance_roll_rate: float
    steady_roll_rate: float
    duration: float
    dt: float

    def agreement(self, k1_max: float = math.inf) -> float:
        """Fraction of grid points with `k₁ ≤ k1_max` where prediction equals outcome."""
        rows = self.k1 <= k1_max
        if not rows.any():
            raise ValueError(f"No grid point has k1 <= {k1_max}.")
        return float(np.mean(self.outcome[rows] == self.predicted[rows]))

    def to_json(self) -> dict:
        """JSON-ready dict: `k1`, `gamma0`, `outcome`, `predicted`, `max_roll_ratio`, …"""
        return {
            "k1": [float(x) for x in self.k1],
            "gamma0": [float(x) for x in self.gamma0],
            "outcome": self.outcome.tolist(),
            "predicted": self.predicted.tolist(),
            "max_roll_ratio": np.round(self.max_roll_ratio, 6).tolist(),
            "final_roll_ratio": np.round(self.final_roll_ratio, 6).tolist(),
            "max_total_aoa": np.round(self.max_total_aoa, 6).tolist(),
            "roll_rate": self.roll_rate,
            "resonance_roll_rate": self.resonance_roll_rate,
            "steady_roll_rate": self.steady_roll_rate,
            "duration": self.duration,
            "dt": self.dt,
            "agreement": self.agreement(),
        }


def _classify(pbar_end, pbar_ss, pbar_r, finished):
    passed = finished & (np.abs(pbar_end / pbar_ss - 1) <= 0.05)
    locked = finished & (np.abs(pbar_end / pbar_r - 1) <= 0.10)
    return np.where(passed, "passed", np.where(locked, "locked", "undecided"))


def default_duration(params: NondimensionalParameters, pbar0: float) -> float:
    """Flight time (s) for roll damping alone to bring p̄ from `pbar0` to within 2.5 % of
    p̄_ss: `ln(|p̄_ss − p̄₀|/(0.025 p̄_ss)) / |k_a⁻²C*_ℓp + C*_D|` calibers, rounded up to 0.5 s."""
    pss = float(steady_pbar(params))
    rate = abs(float(params.ka2 * params.Clp + params.CD))
    s = math.log(max(abs(pss - pbar0) / (0.025 * abs(pss)), 1.0)) / rate
    return math.ceil(2 * float(params.time_of(s))) / 2


def resonance_map(
    params: NondimensionalParameters,
    k1: RealScalarLike | Float[ArrayLike, "..."] | Sequence[RealScalarLike],
    gamma0: RealScalarLike | Float[ArrayLike, "..."] | Sequence[RealScalarLike],
    *,
    roll_rate: float | None = None,
    duration: float | None = None,
    dt: float = DEFAULT_DT,
    aoa_limit: float = 1.0,
    history_interval: float = 0.05,
) -> ResonanceMap:
    """Integrate and predict the passage through resonance over a `k₁ × Γ₀` grid.

    **Arguments:**

    - `params`: [`jaxflight.NondimensionalParameters`][] (float64; enable x64), with a
      fin cant whose steady spin p_ss ([`jaxflight.steady_pbar`][]) is at least 15 % away
      from resonance.
    - `k1`: initial nutation amplitudes, rad (`(N,)`, ≥ 0); `gamma0`: resonant phases
      `Γ₀ = 4(φ₀ − θ₁)`, rad (`(M,)`; eq. 5.39 with θ₁ = 0, k₂ = 0).
    - `roll_rate`: initial p, rad/s (default: the resonant spin `p = ω₁(p)`).
    - `duration`: s (default [`default_duration`][]); `dt`: the engine's fixed step, s;
      `aoa_limit`: rad; `history_interval`: s between saved roll rates for `max_roll_ratio`.

    **Returns:** [`ResonanceMap`][]; outcomes as in the module notes.
    """
    k1 = np.atleast_1d(np.asarray(k1, dtype=float))
    gamma0 = np.atleast_1d(np.asarray(gamma0, dtype=float))
    if (
        k1.ndim != 1
        or gamma0.ndim != 1
        or not (np.isfinite(k1).all() and np.isfinite(gamma0).all())
    ):
        raise ValueError("`k1` and `gamma0` must be 1-D arrays of finite numbers (rad).")
    if (k1 < 0).any() or (k1 >= aoa_limit).any():
        raise ValueError(f"`k1` values must lie in [0, aoa_limit = {aoa_limit}) rad, got {k1}.")
    if jnp.asarray(params.speed).dtype != jnp.float64:
        raise ValueError("resonance_map needs float64: jax.config.update('jax_enable_x64', True).")
    pbar_r = float(resonant_spin(params, exact=True))
    pbar_ss = float(steady_pbar(params))
    if not math.isfinite(pbar_r):
        raise ValueError("No roll–yaw resonance: C_ma >= 0, so p never equals ω₁.")
    if not math.isfinite(pbar_ss) or min(abs(pbar_ss / pbar_r - 1), abs(pbar_ss / pbar_r)) < 0.15:
        raise ValueError(
            f"The steady spin p_ss/ω₁ = {pbar_ss / pbar_r:.3g} must be a stable spin at least "
            "15 % of ω₁ away from resonance and from zero for passed/locked to differ; set "
            "the fin cant Cl0 "
            "(e.g. for p_ss = 3ω₁) and a negative Clp."
        )
    pbar0 = pbar_r if roll_rate is None else float(params.pbar_of(roll_rate))
    if not math.isfinite(pbar0):
        raise ValueError(f"`roll_rate` must be a finite roll rate in rad/s, got {roll_rate}.")
    if duration is None:
        duration = default_duration(params, pbar0)
    every = max(1, round(history_interval / dt))
    settings = EnsembleSettings(duration=duration, dt=dt, aoa_limit=aoa_limit, history_every=every)

    kk, gg = (x.ravel() for x in np.meshgrid(k1, gamma0, indexing="ij"))
    w1, _ = params.epicyclic_rates(pbar0)
    xi0 = jnp.asarray(kk) + 0j
    out = run_chunk(
        CoupledYawRoll(),
        params,
        xi0,
        1j * w1 * xi0,  # eq. 3.7 with K₂ = 0: a pure nutation mode
        jnp.asarray(gg) / 4,
        jnp.full(kk.shape, pbar0),
        settings,
    )
    result = np.asarray(out.result)
    pbar_end = np.asarray(out.final_state)[:, 5]
    outcome = _classify(pbar_end, pbar_ss, pbar_r, result == RESULTS.code(RESULTS.successful))
    outcome = np.where(result == RESULTS.code(RESULTS.diverged), "diverged", outcome)
    outcome = np.where(
        (result != RESULTS.code(RESULTS.successful)) & (result != RESULTS.code(RESULTS.diverged)),
        "failed",
        outcome,
    )
    w1_rate = float(params.roll_rate_of(pbar_r))
    max_ratio = np.asarray(out.history_roll_rate).max(axis=1) / w1_rate

    s = params.arclength_of(jnp.linspace(0.0, duration, 4 * int(duration / history_interval) + 1))
    ys, ok = passage_grid(params, jnp.asarray(kk), jnp.asarray(gg), pbar0, s)
    ys, ok = np.asarray(ys), np.asarray(ok)
    k_max = np.nanmax(ys[:, :, 0], axis=1)
    predicted = _classify(ys[:, -1, 2], pbar_ss, pbar_r, ok & (k_max < aoa_limit))
    predicted = np.where(predicted == "undecided", "diverged", predicted)
    predicted = np.where(ok, predicted, "failed")

    shape = (k1.size, gamma0.size)
    return ResonanceMap(
        k1=k1,
        gamma0=gamma0,
        outcome=outcome.reshape(shape),
        predicted=predicted.reshape(shape),
        max_roll_ratio=max_ratio.reshape(shape),
        final_roll_ratio=(pbar_end / pbar_r).reshape(shape),
        max_total_aoa=np.asarray(out.max_total_aoa).reshape(shape),
        roll_rate=float(params.roll_rate_of(pbar0)),
        resonance_roll_rate=w1_rate,
        steady_roll_rate=float(params.roll_rate_of(pbar_ss)),
        duration=float(duration),
        dt=float(dt),
    )


def plot_resonance_map(rmap: ResonanceMap, path: str | Path) -> None:
    """Save a figure of the map: outcome as colour, `×` where the slow flow disagrees."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    colours = ["tab:green", "tab:blue", "tab:red", "0.7", "k"]
    codes = np.vectorize(OUTCOMES.index)(rmap.outcome)
    fig, ax = plt.subplots(figsize=(8.5, 4.5))
    ax.pcolormesh(
        rmap.gamma0,
        rmap.k1,
        codes,
        cmap=ListedColormap(colours),
        vmin=-0.5,
        vmax=4.5,
        shading="nearest",
    )
    bad = rmap.outcome != rmap.predicted
    g, k = np.meshgrid(rmap.gamma0, rmap.k1)
    ax.plot(g[bad], k[bad], "kx", ms=5, label="slow flow disagrees")
    for i, name in enumerate(OUTCOMES):
        ax.plot([], [], "s", color=colours[i], label=name)
    ax.set(xlabel="Γ₀ = 4(φ₀ − θ₁) (rad)", ylabel="k₁ (rad)")
    ax.set_title(
        f"Passage through resonance, p_ss/ω₁ = {rmap.steady_roll_rate / rmap.resonance_roll_rate:.2f}"
    )
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""The fit report: estimates, Cramér–Rao standard errors, fit quality, identifiability."""

import dataclasses
import json
import math

import numpy as np

from .data import ALL_CHANNELS, CHANNEL_UNITS, RangeData
from .problem import NUISANCE_NAMES, NUISANCE_UNITS

#: |ρ| above which two free coefficients are reported as not separable.
CORRELATION_LIMIT = 0.95
#: Squared multiple correlation of one coefficient with all other parameters (nuisance
#: included) above which it is reported as collinear: variance inflation 1/(1 − R²) > 1e8,
#: i.e. the data constrain it 10⁴ times less well than if the others were known. (Milder
#: inflation is common — C_ℓγδ⁴ trades off against each flight's roll rate — and shows up
#: in the standard error, which is tested separately.)
COLLINEARITY_LIMIT = 1 - 1e-8
#: Relative singular value (column-scaled, weighted Jacobian) below which a direction of
#: parameter space is reported as flat.
FLAT_LIMIT = 1e-5
#: Relative standard error above which a coefficient is reported as poorly identified.
RELATIVE_SE_LIMIT = 0.5


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """What [`jaxflight.fit`][] returns.

    **Fields:**

    - `names`: the fitted coefficient names (case keys; `trim` as `trim_re`, `trim_im`).
    - `estimates`, `std_errors`: name → value (SI, per rad, rate derivatives per p d/V).
      Standard errors are Cramér–Rao bounds `√diag (JᵀWJ)⁻¹` over all parameters
      (nuisance included), see `sigma_basis`.
    - `covariance`, `correlation`: (k, k) arrays over the coefficients, in `names` order.
    - `initial_states`: (F, q) fitted per-flight nuisance initial-state values, named in
      `initial_state_names` with units `initial_state_units` (the model's
      `nuisance_parameters`; yaw–roll: `(Re ξ₀, Im ξ₀, Re ξ̇₀, Im ξ̇₀, φ₀, p₀)`, rad,
      rad/s, at each flight's first station; point mass: muzzle velocity, m/s, and
      elevation, rad) and `initial_std_errors` (F, q).
    - `converged`: the best start met the convergence test in its final stage.
    - `iterations`: LM steps of the best start over all stages. `cost`: final weighted
      sum of squares; `dof`: observations − parameters; `chi2_reduced`: `cost/dof`
      (≈ 1 when the model and the sigmas are right).
    - `sigma`: channel → the σ used (the channel's unit): given, or estimated from the residuals;
      `sigma_basis`: which (`"given"`, `"estimated"` or `"mixed"`), and so whether the
      standard errors rest on the stated noise or on the residual variance.
    - `rms`: flight → channel → residual RMS (the channel's unit); `rms_channel`: channel → RMS
      over all flights. `theil`, `theil_channel`: Theil's inequality coefficient
      `√mean(r²) / (√mean(y²) + √mean(ŷ²))` (0 perfect, < 0.3 acceptable by convention).
    - `condition_number`: of the weighted Jacobian with unit-norm columns (all
      parameters); `singular_values`: its singular values, relative to the largest.
    - `warnings`: human-readable identifiability and convergence warnings; `flagged`:
      coefficient → reason, for those the data cannot identify; `identifiable`: no
      coefficient flagged.
    - `loss`: `"l2"`, `"huber"` or `"cauchy"`; `starts`: final cost and estimates of
      every start; `wall_time`: s, including compilation.
    - `times`, `observed`, `predicted`: per flight, the times (s, from the model's
      `fit_time_origin`: the first station, or the launch), the observations and the fitted model histories (channel → array), for
      plots.
    """

    names: tuple[str, ...]
    estimates: dict
    std_errors: dict
    covariance: np.ndarray
    correlation: np.ndarray
    initial_states: np.ndarray
    initial_std_errors: np.ndarray
    converged: bool
    iterations: int
    cost: float
    dof: int
    chi2_reduced: float
    sigma: dict
    sigma_basis: str
    rms: dict
    rms_channel: dict
    theil: dict
    theil_channel: dict
    condition_number: float
    singular_values: np.ndarray
    warnings: tuple[str, ...]
    flagged: dict
    identifiable: bool
    loss: str
    starts: list
    wall_time: float
    flight_names: tuple[str, ...]
    times: list
    observed: list
    predicted: list
    initial_state_names: tuple[str, ...] = NUISANCE_NAMES
    initial_state_units: tuple[str, ...] = NUISANCE_UNITS

    def to_dict(self) -> dict:
        """JSON-serialisable summary (what `jaxflight fit --json` prints)."""

        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "estimates": {k: num(v) for k, v in self.estimates.items()},
            "std_errors": {k: num(v) for k, v in self.std_errors.items()},
            "converged": bool(self.converged),
            "rms": {k: num(v) for k, v in self.rms_channel.items()},
            "rms_per_flight": {f: {k: num(v) for k, v in d.items()} for f, d in self.rms.items()},
            "theil": {k: num(v) for k, v in self.theil_channel.items()},
            "correlation": {
                a: {b: num(self.correlation[i, j]) for j, b in enumerate(self.names)}
                for i, a in enumerate(self.names)
            },
            "condition_number": num(self.condition_number),
            "chi2_reduced": num(self.chi2_reduced),
            "sigma": {k: num(v) for k, v in self.sigma.items()},
            "sigma_basis": self.sigma_basis,
            "identifiable": bool(self.identifiable),
            "flagged": dict(self.flagged),
            "warnings": list(self.warnings),
            "iterations": int(self.iterations),
            "loss": self.loss,
            "wall_time_s": num(self.wall_time),
            "initial_states": {
                f: dict(zip(self.initial_state_names, map(num, self.initial_states[i])))
                for i, f in enumerate(self.flight_names)
            },
            # Units of the values above: rms/sigma per channel, estimates per coefficient.
            "units": {
                "rms": {c: CHANNEL_UNITS[c] for c in self.rms_channel},
                "sigma": {c: CHANNEL_UNITS[c] for c in self.sigma},
                "estimates": "SI per case [aero] key (per rad; rate derivatives per pd/V)",
                "theil": "1",
                "chi2_reduced": "1",
                "wall_time_s": "s",
            },
        }

    def to_json(self, **kw) -> str:
        """`json.dumps(self.to_dict())`."""
        return json.dumps(self.to_dict(), **kw)

    def summary(self) -> str:
        """A plain-text report."""
        lines = ["jaxflight fit", "=" * 60]
        lines.append(
            f"converged: {self.converged}   iterations: {self.iterations}   loss: {self.loss}   "
            f"wall time: {self.wall_time:.1f} s"
        )
        lines.append(
            f"flights: {len(self.flight_names)}   cost: {self.cost:.6g}   dof: {self.dof}   "
            f"chi2/dof: {self.chi2_reduced:.4g}"
        )
        lines.append(
            f"standard errors: Cramér–Rao, (JᵀWJ)⁻¹ with sigmas {self.sigma_basis} "
            + (
                "(from the data files / arguments)"
                if self.sigma_basis == "given"
                else "(from the residuals)"
            )
        )
        lines.append("")
        lines.append(f"{'coefficient':<12}{'estimate':>14}{'std error':>14}{'rel. SE':>10}")
        for n in self.names:
            e, s = self.estimates[n], self.std_errors[n]
            rel = abs(s / e) if e != 0 else math.inf
            lines.append(f"{n:<12}{e:>14.6g}{s:>14.3g}{rel:>10.2%}")
        lines.append("")
        lines.append("correlation:")
        lines.append(" " * 12 + "".join(f"{n:>10}" for n in self.names))
        for i, n in enumerate(self.names):
            lines.append(
                f"{n:<12}"
                + "".join(f"{self.correlation[i, j]:>10.3f}" for j in range(len(self.names)))
            )
        lines.append("")
        lines.append(f"Jacobian condition number (unit-norm columns): {self.condition_number:.3g}")
        lines.append(
            "sigma used: "
            + ", ".join(f"{c} {v:.3g} {CHANNEL_UNITS[c]}" for c, v in self.sigma.items())
        )
        lines.append("")
        chans = list(self.rms_channel)
        lines.append("residual RMS [unit] / Theil inequality coefficient:")
        lines.append(
            f"{'flight':<10}" + "".join(f"{c + '[' + CHANNEL_UNITS[c] + ']':>24}" for c in chans)
        )
        for f in self.flight_names:
            row = f"{f:<10}"
            for c in chans:
                if c in self.rms[f]:
                    row += f"{self.rms[f][c]:>14.3g} / {self.theil[f][c]:<7.3f}"
                else:
                    row += f"{'-':>24}"
            lines.append(row)
        lines.append(
            f"{'all':<10}"
            + "".join(
                f"{self.rms_channel[c]:>14.3g} / {self.theil_channel[c]:<7.3f}" for c in chans
            )
        )
        if self.warnings:
            lines.append("")
            lines.append("WARNINGS:")
            lines.extend(f"- {w}" for w in self.warnings)
        return "\n".join(lines)

    def plot(self, directory, *, prefix: str = "fit") -> list:
        """Save data-vs-fit and residual figures to `directory`; returns the paths."""
        from .plots import plot_fit

        return plot_fit(self, directory, prefix=prefix)


def _theil(r, y, yhat):
    num = np.sqrt(np.mean(r**2))
    den = np.sqrt(np.mean(y**2)) + np.sqrt(np.mean(yhat**2))
    return float(num / den) if den > 0 else float("nan")


def fit_quality(data: RangeData, times, observed, predicted):
    """Residual RMS and Theil inequality coefficients per flight/channel and pooled."""
    rms, theil = {}, {}
    pooled = {c: ([], [], []) for c in ALL_CHANNELS}
    for f, obs, pred in zip(data.flights, observed, predicted):
        rms[f.name], theil[f.name] = {}, {}
        for c in ALL_CHANNELS:
            if c not in obs:
                continue
            ok = np.isfinite(obs[c])
            y, yh = obs[c][ok], pred[c][ok]
            r = y - yh
            rms[f.name][c] = float(np.sqrt(np.mean(r**2)))
            theil[f.name][c] = _theil(r, y, yh)
            pooled[c][0].append(r)
            pooled[c][1].append(y)
            pooled[c][2].append(yh)
    rms_c, theil_c = {}, {}
    for c, (rs, ys, yhs) in pooled.items():
        if rs:
            r, y, yh = np.concatenate(rs), np.concatenate(ys), np.concatenate(yhs)
            rms_c[c] = float(np.sqrt(np.mean(r**2)))
            theil_c[c] = _theil(r, y, yh)
    return rms, rms_c, theil, theil_c


def covariance_and_diagnostics(jw: np.ndarray, names: tuple[str, ...], estimates: np.ndarray):
    """Covariance `(JᵀWJ)⁻¹` and identifiability diagnostics from the weighted Jacobian.

    **Arguments:** `jw` (m, n) the weighted Jacobian over all parameters (the first
    `k = len(names)` columns are the coefficients), `estimates` (k,).

    **Returns:** `(cov (n, n), condition number, relative singular values, warnings,
    flagged)`. Rank-deficient directions get infinite variance rather than a
    pseudo-inverse's misleadingly small one.
    """
    k = len(names)
    scale = np.linalg.norm(jw, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    js = jw / scale
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    smax = s[0] if s.size else 1.0
    rel = s / smax
    cond = float(smax / s[-1]) if s[-1] > 0 else math.inf
    tiny = rel < 1e-13
    inv_s2 = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, s) ** 2)
    cov_s = (vt.T * inv_s2) @ vt
    cov = cov_s / np.outer(scale, scale)
    if np.any(tiny):
        # Directions the data do not constrain at all: infinite variance along them.
        for j in np.flatnonzero(tiny):
            v = vt[j] / scale
            hit = np.abs(v) > 1e-8 * np.abs(v).max()
            cov[hit, hit] = np.inf
    warnings, flagged = [], {}
    var = np.diag(cov)[:k]
    se = np.sqrt(var)
    d = np.sqrt(np.where(np.isfinite(var) & (var > 0), var, np.nan))
    corr = cov[:k, :k] / np.outer(d, d)
    for i in range(k):
        for j in range(i + 1, k):
            rho = corr[i, j]
            if np.isfinite(rho) and abs(rho) > CORRELATION_LIMIT:
                msg = (
                    f"{names[i]} and {names[j]} are correlated (ρ = {rho:+.4f}): the data "
                    "cannot separate them; fix one, or add flights that excite them differently."
                )
                warnings.append(msg)
                flagged.setdefault(names[i], msg)
                flagged.setdefault(names[j], msg)
    # Multiple correlation with all other parameters (nuisance included): R² = 1 − 1/(c_ii a_ii)
    # in the unit-column scaling, where a_ii = 1.
    for i in range(k):
        vif = cov_s[i, i]
        r2 = 1 - 1 / vif if vif > 0 else 1.0
        if not np.isfinite(cov[i, i]) or r2 > COLLINEARITY_LIMIT:
            msg = (
                f"{names[i]} is (nearly) a linear combination of the other parameters "
                f"(R² = {r2:.6f}, variance inflation {vif:.3g})."
            )
            warnings.append(msg)
            flagged.setdefault(names[i], msg)
    for j in np.flatnonzero(rel < FLAT_LIMIT):
        v = vt[j, :k]
        involved = [names[i] for i in np.flatnonzero(np.abs(v) > 0.3)]
        if involved:
            msg = (
                f"flat direction of the fit (relative singular value {rel[j]:.2e}) along "
                f"{', '.join(involved)}: these are not identifiable from the data."
            )
            warnings.append(msg)
            for n in involved:
                flagged.setdefault(n, msg)
    for i in range(k):
        e = estimates[i]
        relse = abs(se[i] / e) if e != 0 else math.inf
        if not np.isfinite(se[i]) or relse > RELATIVE_SE_LIMIT:
            msg = (
                f"{names[i]} is poorly identified: standard error {se[i]:.3g} is "
                f"{relse:.0%} of the estimate {e:.4g}; the motion hardly excites it."
            )
            warnings.append(msg)
            flagged.setdefault(names[i], msg)
    return cov, cond, rel, corr, warnings, flagged

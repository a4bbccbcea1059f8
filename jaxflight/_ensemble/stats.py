"""Statistics of ensemble results: probabilities with confidence intervals, quantiles,
histograms, outcome maps over two inputs, and pathwise gradients of smooth statistics.

Everything here reads the per-sample dataset of [`run_ensemble`] (an `xarray.Dataset`
over `sample`), except [`statistic_gradient`], which runs the engine itself.
"""

import dataclasses
import math
import statistics as _statistics
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import Array, ArrayLike, Float

from .._case import Case
from .._custom_types import RealScalarLike
from .._results import RESULTS
from .dispersion import Dispersion
from .engine import EnsembleSettings
from .output import OUTPUT_VARIABLES

if TYPE_CHECKING:  # annotations only; beartype imports matplotlib by its full name
    import matplotlib.axes
    import matplotlib.colors

# --- binomial confidence intervals ----------------------------------------------------------


def _check_counts(k, n, confidence):
    if isinstance(k, bool) or isinstance(n, bool):
        raise ValueError("counts must be integers, not booleans.")
    if not (int(k) == k and int(n) == n and 0 <= k <= n):
        raise ValueError(f"need integer counts 0 <= k <= n, got k={k}, n={n}.")
    if not 0 < confidence < 1:
        raise ValueError(f"`confidence` must lie in (0, 1), got {confidence}.")


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion `k/n`.

    `(p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)`, `z` the two-sided normal quantile
    (Wilson 1927). Good coverage at small counts; never leaves [0, 1]. `n = 0` gives (0, 1).
    """
    _check_counts(k, n, confidence)
    if n == 0:
        return 0.0, 1.0
    z = _statistics.NormalDist().inv_cdf(0.5 + confidence / 2)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if k == 0:
        lo = 0.0
    if k == n:
        hi = 1.0
    return lo, hi


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson 1934) interval: beta quantiles `B(α/2; k, n−k+1)`,
    `B(1−α/2; k+1, n−k)`. Conservative (coverage ≥ the nominal level).

    The quantiles are `scipy.special.betaincinv` (the inverse regularised incomplete beta
    function), in float64 whatever JAX's precision setting.
    """
    from scipy.special import betaincinv

    _check_counts(k, n, confidence)
    if n == 0:
        return 0.0, 1.0
    alpha = 1 - confidence
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha / 2))
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - alpha / 2))
    return lo, hi


_INTERVALS = {"wilson": wilson_interval, "clopper-pearson": clopper_pearson_interval}


@dataclasses.dataclass(frozen=True)
class Probability:
    """An estimated probability `k/n` with a confidence interval `[low, high]`."""

    estimate: float
    low: float
    high: float
    k: int
    n: int
    confidence: float
    method: str

    def __str__(self):
        pct = round(100 * self.confidence)
        return (
            f"{self.estimate:.4g} ({self.k}/{self.n}; {pct}% {self.method} CI "
            f"[{self.low:.4g}, {self.high:.4g}])"
        )


def failed_mask(result: ArrayLike) -> np.ndarray:
    """True where an integer result code is an integration failure (`max_steps_reached`,
    `nonfinite`, `solver_failed`), as opposed to `successful`, `diverged` or
    `max_duration`."""
    codes = [RESULTS.code(n) for n in ("max_steps_reached", "nonfinite", "solver_failed")]
    return np.isin(np.asarray(result), codes)


def probability(
    event: ArrayLike | xr.DataArray | Sequence[bool],
    *,
    confidence: float = 0.95,
    method: str = "wilson",
) -> Probability:
    """Probability of an event from a boolean per-sample array, with a confidence interval.

    **Arguments:**

    - `event`: booleans, one per sample (e.g. `ds.result == RESULTS.code(RESULTS.diverged)`).
    - `confidence`: two-sided level (default 0.95).
    - `method`: `"wilson"` (default) or `"clopper-pearson"`.
    """
    if method not in _INTERVALS:
        raise ValueError(f"Unknown interval method {method!r}; known: {', '.join(_INTERVALS)}.")
    e = np.asarray(event).ravel()
    if e.dtype != bool:
        raise ValueError(f"`event` must be boolean, got dtype {e.dtype}.")
    k, n = int(e.sum()), int(e.size)
    lo, hi = _INTERVALS[method](k, n, confidence)
    return Probability(k / n if n else math.nan, lo, hi, k, n, confidence, method)


def quantiles(
    values: ArrayLike | xr.DataArray | Sequence[RealScalarLike],
    qs: Sequence[float] = (0.05, 0.5, 0.95, 0.99),
) -> dict[float, float]:
    """Empirical quantiles (linear interpolation) of the finite entries of `values`."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {q: math.nan for q in qs}
    return {q: float(x) for q, x in zip(qs, np.quantile(v, qs))}


# --- summaries --------------------------------------------------------------------------------


def summarize(
    ds: xr.Dataset,
    *,
    confidence: float = 0.95,
    method: str = "wilson",
    qs: Sequence[float] = (0.05, 0.5, 0.95, 0.99),
) -> dict:
    """The printed summary of a run, as a dict.

    - `n_samples`; `counts`: samples per result name;
    - `p_diverged`, `p_lock_in`, `p_failed` (max_steps/nonfinite/solver_failed):
      [`Probability`] with intervals (`p_lock_in` is `None` for a model without a lock-in
      flag);
    - `max_total_aoa_quantiles` (rad) over all samples (a diverged sample's maximum is the
      first value beyond `aoa_limit`), and over successful samples;
    - `failed_samples`: indices of samples whose integration failed (not `diverged`).
    """
    result = np.asarray(ds["result"].values)
    aoa = np.asarray(ds["max_total_aoa"].values)
    ok = result == RESULTS.code(RESULTS.successful)
    failed = failed_mask(result)
    return {
        "n_samples": int(result.size),
        "counts": RESULTS.counts(result),
        "p_diverged": probability(
            result == RESULTS.code(RESULTS.diverged), confidence=confidence, method=method
        ),
        # (Models on the contract engine, e.g. `polar` and `reentry`, have no lock-in flag.)
        "p_lock_in": probability(
            np.asarray(ds["lock_in"].values, bool), confidence=confidence, method=method
        )
        if "lock_in" in ds
        else None,
        "p_failed": probability(failed, confidence=confidence, method=method),
        "max_total_aoa_quantiles": quantiles(aoa, qs),
        "max_total_aoa_quantiles_successful": quantiles(aoa[ok], qs),
        "failed_samples": np.asarray(ds["sample"].values)[failed].tolist(),
    }


def format_summary(summary: dict, *, max_listed: int = 20) -> str:
    """Human-readable text of [`summarize`]'s dict."""
    lines = [f"samples          {summary['n_samples']}"]
    counts = ", ".join(f"{k} {v}" for k, v in summary["counts"].items() if v or k == "successful")
    lines.append(f"results          {counts}")
    lines.append(f"P(diverged)      {summary['p_diverged']}")
    if summary["p_lock_in"] is not None:
        lines.append(f"P(lock-in)       {summary['p_lock_in']}")
    for key, what in (
        ("max_total_aoa_quantiles", "all samples"),
        ("max_total_aoa_quantiles_successful", "successful"),
    ):
        qtxt = ", ".join(f"q{100 * k:g} {math.degrees(v):.3f}" for k, v in summary[key].items())
        lines.append(f"max α_T (deg)    {qtxt} ({what})")
    failed = summary["failed_samples"]
    if failed:
        shown = ", ".join(map(str, failed[:max_listed])) + (
            " …" if len(failed) > max_listed else ""
        )
        lines.append(
            f"FAILED samples   {len(failed)} (integration failed, kept and flagged): {shown}"
        )
    return "\n".join(lines)


# --- plots ------------------------------------------------------------------------------------


def _outcome_values(ds, outcome):
    if callable(outcome):
        return np.asarray(outcome(ds), dtype=float), getattr(outcome, "__name__", "outcome")
    if outcome in RESULTS.names:
        return (np.asarray(ds["result"].values) == RESULTS.names.index(outcome)).astype(
            float
        ), f"P({outcome})"
    if outcome not in ds:
        raise KeyError(
            f"outcome {outcome!r} is neither a variable of the dataset "
            f"({', '.join(map(str, ds.data_vars))}) nor a result name ({', '.join(RESULTS.names)})."
        )
    v = np.asarray(ds[outcome].values)
    label = outcome + (" (P)" if v.dtype == bool else "")
    return v.astype(float), label


def binned_outcome(
    ds: xr.Dataset,
    x: str,
    y: str,
    outcome: str | Callable[[xr.Dataset], ArrayLike | xr.DataArray] = "max_total_aoa",
    *,
    bins: int | ArrayLike | Sequence[int | ArrayLike] = (30, 30),
) -> tuple[
    Float[np.ndarray, " xe"],
    Float[np.ndarray, " ye"],
    Float[np.ndarray, "nx ny"],
    Float[np.ndarray, "nx ny"],
]:
    """Mean of an outcome in bins of two inputs (for boolean outcomes: a probability).

    **Arguments:**

    - `ds`: ensemble results. `x`, `y`: names of two sampled inputs (e.g. `"k1"`,
      `"theta1"`).
    - `outcome`: a variable (`"max_total_aoa"`, `"lock_in"`, …), a result name
      (`"diverged"` → its probability), or a function of the dataset.
    - `bins`: bin counts or edges, as for `numpy.histogram2d`.

    **Returns:** `(x_edges, y_edges, mean (nx, ny) with NaN in empty bins, counts)`.
    """
    for name in (x, y):
        if name not in ds:
            raise KeyError(f"input {name!r} is not in the dataset; sampled inputs: {_inputs(ds)}.")
    xv, yv = np.asarray(ds[x].values, float), np.asarray(ds[y].values, float)
    val, _ = _outcome_values(ds, outcome)
    good = np.isfinite(val)
    counts, xe, ye = np.histogram2d(xv[good], yv[good], bins=bins)
    sums, _, _ = np.histogram2d(xv[good], yv[good], bins=(xe, ye), weights=val[good])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / counts, np.nan)
    return xe, ye, mean, counts


def _inputs(ds):
    return [str(v) for v in ds.data_vars if ds[v].dims == ("sample",) and v not in OUTPUT_VARIABLES]


def plot_outcome_map(
    ds: xr.Dataset,
    x: str,
    y: str,
    outcome: str | Callable[[xr.Dataset], ArrayLike | xr.DataArray] = "max_total_aoa",
    *,
    bins: int | ArrayLike | Sequence[int | ArrayLike] = (30, 30),
    ax: "matplotlib.axes.Axes | None" = None,
    cmap: "str | matplotlib.colors.Colormap" = "viridis",
    **kwargs: Any,
) -> "matplotlib.axes.Axes":
    """Plot [`binned_outcome`] as a colour map over two inputs (the sensitivity maps of
    Figs. 11 and 38 of the cruciform paper, e.g. k₁ against the initial phase θ₁).

    Angles in rad are plotted as stored; `max_total_aoa` is shown in degrees.
    **Returns:** the matplotlib `Axes`.
    """
    import matplotlib.pyplot as plt

    xe, ye, mean, _ = binned_outcome(ds, x, y, outcome, bins=bins)
    _, label = _outcome_values(ds, outcome)
    if outcome == "max_total_aoa":
        mean, label = np.degrees(mean), "max total AoA (deg)"
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    mesh = ax.pcolormesh(xe, ye, mean.T, cmap=cmap, shading="flat", **kwargs)
    ax.figure.colorbar(mesh, ax=ax, label=label)
    ax.set_xlabel(_axis_label(ds, x))
    ax.set_ylabel(_axis_label(ds, y))
    return ax


def _axis_label(ds, name):
    units = ds[name].attrs.get("units", "")
    return f"{name} ({units})" if units and units != "1" else name


def plot_histogram(
    ds: xr.Dataset,
    var: str = "max_total_aoa",
    *,
    bins: int | str | ArrayLike | Sequence[RealScalarLike] = 50,
    by_result: bool = True,
    ax: "matplotlib.axes.Axes | None" = None,
    degrees: bool | None = None,
) -> "matplotlib.axes.Axes":
    """Histogram of a per-sample variable, stacked by result code if `by_result`.

    `degrees` (default: True for `max_total_aoa`) converts radians to degrees.
    **Returns:** the matplotlib `Axes`.
    """
    import matplotlib.pyplot as plt

    if var not in ds:
        raise KeyError(f"{var!r} is not in the dataset.")
    v = np.asarray(ds[var].values, float)
    degrees = (var == "max_total_aoa") if degrees is None else degrees
    if degrees:
        v = np.degrees(v)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    finite = np.isfinite(v)
    edges = np.histogram_bin_edges(v[finite], bins=bins)
    if by_result:
        res = np.asarray(ds["result"].values)
        groups = [(n, finite & (res == i)) for i, n in enumerate(RESULTS.names)]
        groups = [(n, m) for n, m in groups if m.any()]
        ax.hist([v[m] for _, m in groups], bins=edges, stacked=True, label=[n for n, _ in groups])
        ax.legend()
    else:
        ax.hist(v[finite], bins=edges)
    unit = "deg" if degrees else ds[var].attrs.get("units", "")
    ax.set_xlabel(f"{var} ({unit})" if unit else var)
    ax.set_ylabel("samples")
    return ax


# --- pathwise gradients -----------------------------------------------------------------------


def mean_max_aoa(out) -> jax.Array:
    """Mean of `max_total_aoa` (rad) over a chunk's samples: a smooth statistic."""
    return jnp.mean(out.max_total_aoa)


def statistic_function(
    case: Case,
    statistic: Callable = mean_max_aoa,
    wrt: Sequence[str] = ("Cl0",),
    *,
    n_samples: int,
    seed: int,
    dispersion: Dispersion | Mapping | None = None,
    settings: EnsembleSettings | None = None,
    model: str | None = None,
) -> tuple[Callable[[dict], Float[Array, ""]], dict[str, Float[Array, ""]]]:
    """An ensemble statistic as a jitted function of nominal case values.

    **Returns:** `(f, x0)`: `f({key: value}) -> scalar` runs the `n_samples` samples of
    the study (fixed draws) with the keys of `wrt` set to the given values, and `x0` holds
    their nominal values (arrays). Differentiate `f` with `jax.grad` / `jax.jacfwd`, or
    evaluate it at perturbed values (finite differences); `f.__wrapped__` is the unjitted
    function (to `jax.jit` together with its derivative, with
    `compiler_options=engine.COMPILER_OPTIONS` for speed, as [`statistic_gradient`] does).
    Arguments as for [`statistic_gradient`].

    Under `jit`/`grad` the engine cannot refine samples one by one, so the step is chosen
    here: with error control on (the default), the study is run once eagerly at the nominal
    values and every sample then takes the finest step the error control chose for any of
    them (`f.settings` holds it). A sample that still misses the tolerance at perturbed
    values comes out `solver_failed` (check `ChunkOutputs.result` in your statistic, or use
    [`statistic_gradient`], which warns).
    """
    from .dispersion import DISPERSIBLE_KEYS
    from .engine import run_chunk
    from .job import make_job, prepare
    from .sampling import apply_samples, draw, nominal_value

    job = make_job(
        case,
        n_samples=n_samples,
        seed=seed,
        dispersion=dispersion,
        chunk_size=n_samples,
        settings=settings,
        model=model,
    )
    prep = prepare(job)
    allowed = {k for keys in DISPERSIBLE_KEYS.values() for k in keys}
    wrt = tuple(wrt)
    for k in wrt:
        if k not in allowed:
            raise ValueError(
                f"cannot differentiate with respect to `{k}`; case keys: {', '.join(sorted(allowed))}."
            )
        if k in prep.dispersion.distributions:
            raise ValueError(
                f"`{k}` is dispersed; differentiate with respect to nominal (non-dispersed) keys only."
            )
    dtype = prep.dtype
    x0 = {k: jnp.asarray(float(nominal_value(prep.case, k)), dtype) for k in wrt}
    draws = draw(prep.dispersion, job.seed, jnp.arange(n_samples, dtype=jnp.uint32), dtype=dtype)
    settings = prep.settings
    if settings.error_control:
        # The finest level the eager error control needs for any sample at the nominal x0.
        nominal = apply_samples(prep.case, {**draws, **x0}, n=n_samples)
        level = int(np.max(np.asarray(run_chunk(prep.model, *nominal, settings).step_level)))
        settings = dataclasses.replace(settings, dt=settings.step / 2**level)

    def outputs(x):
        inputs = apply_samples(prep.case, {**draws, **x}, n=n_samples)
        return run_chunk(prep.model, *inputs, settings)

    def f(x):
        return statistic(outputs(x))

    # A plain jit, so that users can differentiate it (JAX refuses `compiler_options` on a
    # jit under `grad`); `statistic_gradient` compiles `f.__wrapped__` with the engine's.
    f = jax.jit(f)
    f.settings, f.outputs = settings, outputs
    return f, x0


def statistic_gradient(
    case: Case,
    statistic: Callable = mean_max_aoa,
    wrt: Sequence[str] = ("Cl0",),
    *,
    n_samples: int,
    seed: int,
    dispersion: Dispersion | Mapping | None = None,
    settings: EnsembleSettings | None = None,
    model: str | None = None,
    mode: str = "reverse",
) -> tuple[float, dict[str, float]]:
    """Pathwise gradient of an ensemble statistic with respect to nominal case values.

    With the draws of `n_samples` samples held fixed (common random numbers: the same
    `fold_in(key(seed), i)` draws as [`run_ensemble`]), the statistic is a differentiable
    function of the nominal case values in `wrt`, differentiated through the engine,
    e.g. `d mean(max α_T) / d C_ℓ0`. The per-sample maximum is differentiable almost
    everywhere, so the estimate is unbiased for the derivative of the expectation when the
    outcome is smooth in the parameter (no sample crossing `aoa_limit`).

    **Arguments:**

    - `case`: the nominal [`jaxflight.Case`][].
    - `statistic`: `ChunkOutputs -> scalar` (default: mean of `max_total_aoa`, rad).
    - `wrt`: case keys (coefficients, mass properties, flight condition, initial state)
      that are not dispersed; values in case-file units.
    - `n_samples`, `seed`, `dispersion`, `settings`, `model`: as for [`run_ensemble`];
      all samples form one chunk.
    - `mode`: `"reverse"` (default; one pass for all of `wrt`) or `"forward"`.

    **Returns:** `(value, {key: d statistic / d key})`.
    """
    if mode not in ("reverse", "forward"):
        raise ValueError(f"`mode` must be 'reverse' or 'forward', got {mode!r}.")
    from .engine import COMPILER_OPTIONS

    f, x0 = statistic_function(
        case,
        statistic,
        wrt,
        n_samples=n_samples,
        seed=seed,
        dispersion=dispersion,
        settings=settings,
        model=model,
    )

    def raw(x):
        out = f.outputs(x)
        return statistic(out), jnp.sum(out.result == RESULTS.code(RESULTS.solver_failed))

    if mode == "reverse":
        both = jax.value_and_grad(raw, has_aux=True)
    else:

        def both(x):
            return raw(x), jax.jacfwd(lambda v: raw(v)[0])(x)

    (value, failed), grad = jax.jit(both, compiler_options=COMPILER_OPTIONS)(x0)
    if int(failed):
        warnings.warn(
            f"{int(failed)} of {n_samples} samples missed the tolerance at the step "
            f"{f.settings.step:g} s (`solver_failed`); the statistic and its gradient include "
            "them: pass `settings` with a smaller `dt`.",
            RuntimeWarning,
            stacklevel=2,
        )
    return float(value), {k: float(v) for k, v in grad.items()}


__all__ = [
    "Probability",
    "binned_outcome",
    "clopper_pearson_interval",
    "format_summary",
    "plot_histogram",
    "mean_max_aoa",
    "plot_outcome_map",
    "probability",
    "quantiles",
    "statistic_function",
    "statistic_gradient",
    "summarize",
    "wilson_interval",
]

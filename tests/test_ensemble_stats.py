"""Ensemble statistics: binomial intervals, quantiles, summaries, plots, and the pathwise
gradient of an ensemble statistic against finite differences."""

import math

import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
import xarray as xr

matplotlib.use("Agg")

import jaxflight as jf  # noqa: E402
from jaxflight._case import table1_text  # noqa: E402
from jaxflight._ensemble.engine import EnsembleSettings  # noqa: E402
from jaxflight._ensemble.stats import (  # noqa: E402
    binned_outcome,
    clopper_pearson_interval,
    format_summary,
    plot_histogram,
    plot_outcome_map,
    probability,
    quantiles,
    statistic_function,
    statistic_gradient,
    summarize,
    wilson_interval,
)

scipy_stats = pytest.importorskip("scipy.stats")


@pytest.mark.parametrize(
    "k, n", [(0, 10), (1, 10), (5, 10), (10, 10), (3, 1000), (500, 1000), (1, 1)]
)
@pytest.mark.parametrize("conf", [0.9, 0.95, 0.99])
def test_intervals_against_scipy(k, n, conf):
    ref = scipy_stats.binomtest(k, n).proportion_ci(confidence_level=conf, method="wilson")
    np.testing.assert_allclose(wilson_interval(k, n, conf), (ref.low, ref.high), atol=1e-12)
    ref = scipy_stats.binomtest(k, n).proportion_ci(confidence_level=conf, method="exact")
    np.testing.assert_allclose(
        clopper_pearson_interval(k, n, conf), (ref.low, ref.high), atol=1e-10
    )


@pytest.mark.parametrize("k, n", [(1, 7), (13, 40), (499, 1000), (2, 100_000)])
def test_clopper_pearson_against_beta_quantiles(k, n):
    lo, hi = clopper_pearson_interval(k, n, 0.95)
    np.testing.assert_allclose(lo, scipy_stats.beta.ppf(0.025, k, n - k + 1), rtol=1e-12)
    np.testing.assert_allclose(hi, scipy_stats.beta.ppf(0.975, k + 1, n - k), rtol=1e-12)
    # the defining tail equations: P(X >= k | lo) = P(X <= k | hi) = 2.5 %
    np.testing.assert_allclose(scipy_stats.binom.sf(k - 1, n, lo), 0.025, rtol=1e-9)
    np.testing.assert_allclose(scipy_stats.binom.cdf(k, n, hi), 0.025, rtol=1e-9)


@pytest.mark.parametrize("n", [1, 10, 4096])
def test_clopper_pearson_closed_forms_at_zero_and_all(n):
    # k = 0: upper bound 1 − (α/2)^(1/n); k = n: lower bound (α/2)^(1/n).
    assert clopper_pearson_interval(0, n, 0.95) == (
        0.0,
        pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12),
    )
    assert clopper_pearson_interval(n, n, 0.95) == (pytest.approx(0.025 ** (1 / n), rel=1e-12), 1.0)


def test_interval_errors_and_probability():
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(5, 3)
    with pytest.raises(ValueError, match="confidence"):
        clopper_pearson_interval(1, 3, 1.5)
    p = probability(np.array([True, False, False, True]), method="clopper-pearson")
    assert (p.k, p.n, p.estimate) == (2, 4, 0.5) and p.low < 0.5 < p.high
    assert "2/4" in str(p)
    with pytest.raises(ValueError, match="boolean"):
        probability(np.array([1, 0]))
    with pytest.raises(ValueError, match="interval method"):
        probability(np.array([True]), method="bayes")


def test_quantiles_ignore_nonfinite():
    q = quantiles(np.array([1.0, 2.0, 3.0, np.inf, np.nan]), (0.0, 0.5, 1.0))
    assert q == {0.0: 1.0, 0.5: 2.0, 1.0: 3.0}


def _fake_dataset(n=400, seed=0):
    rng = np.random.default_rng(seed)
    k1 = rng.uniform(0.02, 0.4, n)
    theta1 = rng.uniform(0, 2 * np.pi, n)
    aoa = k1 * (1.2 + 0.3 * np.cos(theta1))
    result = np.where(aoa > 0.45, 1, 0).astype(np.int32)
    result[:2] = jf.RESULTS.code("nonfinite")
    ds = xr.Dataset(
        {
            "k1": ("sample", k1, {"units": "rad"}),
            "theta1": ("sample", theta1, {"units": "rad"}),
            "max_total_aoa": ("sample", aoa, {"units": "rad"}),
            "lock_in": ("sample", aoa < 0.1),
            "result": ("sample", result),
        },
        coords={"sample": np.arange(n)},
    )
    return ds


def test_summary_and_text():
    ds = _fake_dataset()
    s = summarize(ds)
    assert s["n_samples"] == 400
    assert s["counts"]["nonfinite"] == 2 and sum(s["counts"].values()) == 400
    assert s["failed_samples"] == [0, 1]
    assert s["p_diverged"].k == int(np.sum(ds.result.values == 1))
    text = format_summary(s)
    assert "P(diverged)" in text and "FAILED samples   2" in text and "0, 1" in text


def test_binned_outcome_and_plots(tmp_path):
    ds = _fake_dataset()
    xe, ye, mean, counts = binned_outcome(ds, "k1", "theta1", "diverged", bins=(5, 4))
    assert mean.shape == (5, 4) and counts.sum() == 400
    assert np.nanmax(mean) <= 1 and np.nanmin(mean) >= 0
    # Divergence probability grows with k1.
    assert np.nanmean(mean[-1]) > np.nanmean(mean[0])
    _, _, m_aoa, _ = binned_outcome(ds, "k1", "theta1", "max_total_aoa", bins=(5, 4))
    assert np.all(np.diff(np.nanmean(m_aoa, axis=1)) > 0)
    ax = plot_outcome_map(ds, "k1", "theta1", "max_total_aoa", bins=10)
    ax.figure.savefig(tmp_path / "map.png")
    ax = plot_histogram(ds, "max_total_aoa")
    ax.figure.savefig(tmp_path / "hist.png")
    assert (tmp_path / "map.png").stat().st_size > 0
    with pytest.raises(KeyError, match="Cl0"):
        binned_outcome(ds, "Cl0", "theta1")
    with pytest.raises(KeyError, match="neither a variable"):
        binned_outcome(ds, "k1", "theta1", "nope")


@pytest.mark.slow
def test_gradient_of_mean_max_aoa_matches_finite_differences():
    """d mean(max α_T) / d C_ℓ0 through the engine, against central differences."""
    text = table1_text().replace("duration = 30.0", "duration = 2.0") + (
        '\n[dispersion]\nk1 = {dist = "uniform", low = 0.05, high = 0.15}\n'
        'theta1 = {dist = "uniform", low = 0.0, high = 6.283185307179586}\n'
    )
    case = jf.parse_case(text)
    settings = EnsembleSettings(duration=2.0, lock_in_window=0.5, method="rk4-phasor", dt=4e-3)
    kw = dict(n_samples=6, seed=2, settings=settings)
    value, grad = statistic_gradient(case, wrt=("Cl0",), mode="forward", **kw)
    f, x0 = statistic_function(case, wrt=("Cl0",), **kw)
    eps = math.sqrt(np.finfo(float).eps) * 0.2 * 100
    fd = (f({"Cl0": x0["Cl0"] + eps}) - f({"Cl0": x0["Cl0"] - eps})) / (2 * eps)
    assert value == pytest.approx(float(f(x0)), rel=1e-12)
    np.testing.assert_allclose(grad["Cl0"], float(fd), rtol=1e-5)
    assert abs(grad["Cl0"]) > 1e-4
    # Reverse mode (the default) agrees with forward mode; several keys at once.
    _, rev = statistic_gradient(case, wrt=("Cl0", "Cmq"), **kw)
    _, fwd = statistic_gradient(case, wrt=("Cl0", "Cmq"), mode="forward", **kw)
    for k in ("Cl0", "Cmq"):
        np.testing.assert_allclose(rev[k], fwd[k], rtol=1e-10)
    np.testing.assert_allclose(rev["Cl0"], grad["Cl0"], rtol=1e-10)
    with pytest.raises(ValueError, match="dispersed"):
        statistic_gradient(case, wrt=("k1",), **kw)
    with pytest.raises(ValueError, match="cannot differentiate"):
        statistic_gradient(case, wrt=("nope",), **kw)


def test_statistic_function_takes_the_step_the_error_control_chose():
    """Under jit/grad the engine cannot refine per sample: the statistic runs every sample at
    the finest level the eager error control chose at the nominal values, so at default
    settings no sample is left over tolerance (the 0.08 s base step is far too long for the
    Table 1 missile spinning up towards 90 rad/s)."""
    text = table1_text().replace("duration = 30.0", "duration = 1.0") + (
        '\n[dispersion]\nk1 = {dist = "uniform", low = 0.05, high = 0.3}\n'
    )
    case = jf.parse_case(text)

    def failed_and_mean(out):
        return jnp.stack(
            [jnp.sum(out.result == jf.RESULTS.code("solver_failed")), jnp.mean(out.max_total_aoa)]
        )

    f, x0 = statistic_function(case, failed_and_mean, wrt=("Cl0",), n_samples=4, seed=0)
    assert f.settings.step < EnsembleSettings(duration=1.0).step
    failed, mean = np.asarray(f(x0))
    assert failed == 0 and np.isfinite(mean)

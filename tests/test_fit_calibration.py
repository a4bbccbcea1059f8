"""Calibration of the Cramér–Rao standard errors over many noise realisations (slow)."""

import time

import numpy as np
import pytest

from jaxflight._fit.fitter import fit
from jaxflight._fit.synth import synthesize

FREE = ("Cma", "Cmgd2", "Clgd4")
TRUE = np.array([-4.20, -30.8, 10.6])
SEEDS = 50


@pytest.mark.slow
def test_standard_errors_match_the_spread_over_noise_seeds(table1_case):
    """Same 8 flights (coupled model, 3 s, 0.1°/0.5° noise) re-observed with 50 noise
    seeds: the empirical standard deviation of each estimate is within 30 % of the mean
    Cramér–Rao standard error. (The sample SD of 50 draws has ≈ 10 % relative error, so
    30 % is a 3σ band.) Each fit starts at the truth: this tests the error bars at the
    optimum; convergence from ±30 % is tested in test_fit.py."""
    est, se = [], []
    t0 = time.perf_counter()
    for seed in range(SEEDS):
        data = synthesize(
            table1_case, flights=8, duration=3.0, stations=151, seed=1, noise_seed=100 + seed
        )
        res = fit(data, free=FREE, windows=())
        assert res.converged, seed
        est.append([res.estimates[n] for n in FREE])
        se.append([res.std_errors[n] for n in FREE])
    est, se = np.array(est), np.array(se)
    spread = est.std(axis=0, ddof=1)
    ratio = spread / se.mean(axis=0)
    bias = (est.mean(axis=0) - TRUE) / (spread / np.sqrt(SEEDS))
    print(f"{SEEDS} fits in {time.perf_counter() - t0:.0f} s")
    for i, n in enumerate(FREE):
        print(
            f"{n}: empirical SD {spread[i]:.4g}, mean CR SE {se[:, i].mean():.4g}, ratio {ratio[i]:.3f}, "
            f"bias {bias[i]:+.2f} SE of the mean"
        )
    assert np.all(np.abs(ratio - 1) < 0.3), ratio
    # The estimator is (nearly) unbiased at this noise level.
    assert np.all(np.abs(bias) < 4), bias

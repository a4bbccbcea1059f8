"""The ensemble engine at its DEFAULT settings against an independent scipy reference.

The reference (`tests/reference_flight.py`) is written from the raw dimensional case
values and integrated at rtol 1e-11. Cases: the resonance-mc missile (released without
spin, through roll–yaw resonance), the Table 1 missile spinning up to ~90 rad/s past
resonance with k₁ dispersed 0.02–0.4 (many samples diverge), and McCoy's spin-stabilised
.308 bullet (~2,700 rad/s). Every sample's classification must agree, max α_T within
`AOA_TOL` rad and the final roll rate within `P_TOL` relative, and no sample may be
non-finite or failed where the reference integrates.
"""

import os

import numpy as np
import pytest

import jaxflight as jf
from jaxflight._ensemble import engine

from .reference_flight import CASES as CASES_DIR, Raw, modal_samples, reference

AOA_TOL = 2e-5  # rad
P_TOL = 1e-5  # relative
N_FAST = int(os.environ.get("JAXFLIGHT_REFERENCE_SAMPLES", "20"))

MODELS = {"coupled": jf.CoupledYawRoll(), "linear": jf.LinearTricyclic()}

#: case file, flight time (s, shortened for the default suite), initial spin p̄₀, k₁ range
CASES = {
    "resonance_mc": ("resonance_mc.toml", 12.0, 0.0, (0.02, 0.4)),
    "table1_spin_up": ("table1.toml", 8.0, 0.0, (0.02, 0.4)),
    "shell_308": ("mccoy_308.toml", 0.2, 2 * np.pi / 38.96103896103896, (0.005, 0.05)),
}


def _study(name, n, seed=0):
    file, duration, pbar0, k1 = CASES[name]
    raw = Raw.load(file)
    samples = modal_samples(raw, n, seed, k1=k1, pbar0=pbar0)
    refs = np.array([reference(raw, *(x[i] for x in samples), duration) for i in range(n)])
    case = jf.load_case(CASES_DIR / file)
    params = case.config.nondimensional()
    settings = engine.EnsembleSettings(duration=duration, aoa_limit=raw.aoa_limit)
    out = engine.run_chunk(MODELS[raw.model], params, *samples, settings)
    return raw, refs, out


def _check(raw, refs, out):
    diverged, max_aoa, p_end = refs[:, 0].astype(bool), refs[:, 1], refs[:, 2]
    result = np.asarray(out.result)
    assert np.all(np.isin(result, [jf.RESULTS.code("successful"), jf.RESULTS.code("diverged")])), (
        result
    )
    assert np.all(np.asarray(out.error_ratio) <= 1.0)
    np.testing.assert_array_equal(result == jf.RESULTS.code("diverged"), diverged)
    ok = ~diverged
    np.testing.assert_allclose(np.asarray(out.max_total_aoa)[ok], max_aoa[ok], rtol=0, atol=AOA_TOL)
    np.testing.assert_allclose(
        np.asarray(out.final_roll_rate)[ok], p_end[ok], rtol=P_TOL, atol=1e-9
    )


@pytest.fixture(scope="module", params=list(CASES))
def study(request):
    return _study(request.param, N_FAST)


def test_default_engine_matches_reference(study):
    _check(*study)


def test_reference_cases_cover_both_outcomes(study):
    """The cases exercise what they are meant to: the missiles have both successful and
    diverged samples, the shell spins at hundreds of rad/s (one step per spin cycle would
    be thousands of steps)."""
    raw, refs, out = study
    if raw.model == "linear":
        assert np.min(np.abs(refs[:, 2])) > 2000.0
    else:
        assert 0 < refs[:, 0].sum() < len(refs)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_default_engine_matches_reference_200_samples(name):
    _check(*_study(name, 200, seed=1))

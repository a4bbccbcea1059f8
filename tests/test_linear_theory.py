"""Linear (tricyclic) theory: McCoy §10.11, exact exponents, closed form vs LinearTricyclic."""

import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._analysis.linear_theory import (
    exact_exponents,
    exact_restoring,
    linear_theory,
    repose_drift,
    tricyclic_solution,
    trim_response,
    vacuum_drift,
    yaw_of_repose,
    yaw_of_repose_approx,
)

MCCOY = Path(jf.__file__).parent / "cases" / "mccoy_308.toml"

#: McCoy, Modern Exterior Ballistics §10.11 (docs/analysis-linear.md), .308 in 168 gr at the muzzle.
MCCOY_PUBLISHED = {
    "P": 0.021645,
    "M": 6.8889e-5,
    "H": 2.6597e-4,
    "T": 1.5249e-5,
    "sg": 1.70,
    "sd": 0.1147,
    "phi1": 0.017768,
    "phi2": 0.003877,
    "lambda1": -3.1645e-4,
    "lambda2": 5.048e-5,
}


@pytest.fixture(scope="module")
def mccoy_case():
    return jf.load_case(MCCOY)


def _spin(case):
    params = case.config.nondimensional()
    return params, params.pbar_of(case.initial.roll_rate)


def test_mccoy_case_file_reproduces_published_starred_values(mccoy_case):
    params, pbar = _spin(mccoy_case)
    np.testing.assert_allclose(params.CD / 0.331, 2.1158e-5, rtol=1e-6)
    np.testing.assert_allclose(params.ka2, 9.224, rtol=1e-6)
    np.testing.assert_allclose(params.kt2, 1.238, rtol=1e-6)
    np.testing.assert_allclose(pbar, 0.16127, rtol=5e-5)
    # C_Nα = C_Lα + C_D from shell data.
    np.testing.assert_allclose(params.CNa / params.CD, (2.75 + 0.331) / 0.331, rtol=1e-12)


@pytest.mark.parametrize("name", list(MCCOY_PUBLISHED))
def test_mccoy_10_11_four_figures(mccoy_case, name):
    params, pbar = _spin(mccoy_case)
    lt = linear_theory(params, pbar)
    published = MCCOY_PUBLISHED[name]
    # Four significant figures: half a unit in the 4th digit (s_g is published to 3).
    digits = 3 if name == "sg" else 4
    tol = 0.5 * 10.0 ** (np.floor(np.log10(abs(published))) - digits + 1)
    assert abs(float(getattr(lt, name)) - published) <= tol, (name, float(getattr(lt, name)))


def test_mccoy_stability_verdicts(mccoy_case):
    params, pbar = _spin(mccoy_case)
    lt = linear_theory(params, pbar)
    # Gyroscopically stable, but s_g = 1.70 < 1/(s_d(2 − s_d)) = 4.63: slow mode grows.
    assert bool(lt.gyroscopically_stable)
    np.testing.assert_allclose(lt.sg_required, 1 / (0.1146676 * (2 - 0.1146676)), rtol=1e-5)
    assert float(lt.sg) < float(lt.sg_required)
    assert not bool(lt.dynamically_stable)
    assert float(lt.lambda2_exact) > 0 > float(lt.lambda1_exact)
    # ω = φ' V/d in rad/s.
    np.testing.assert_allclose(lt.omega1, lt.phi1 * 792.48 / 7.82e-3, rtol=1e-12)


def test_exact_exponents_vs_murphy(mccoy_case, table1_params):
    # Exact eigenvalues differ from Murphy's first-order formulas by O(H², HT, C*_Lα C*_mq):
    # small but far above rounding. The documented sizes (docs/analysis-linear.md):
    params, pbar = _spin(mccoy_case)
    lt = linear_theory(params, pbar)
    rel = lambda a, b: abs(float(a) / float(b) - 1)  # noqa: E731
    assert 1e-5 < rel(lt.lambda1_exact, lt.lambda1) < 5e-4
    assert 1e-4 < rel(lt.phi2_exact, lt.phi2) < 1e-3
    assert rel(lt.phi1_exact, lt.phi1) < 2e-4
    # Vieta: σ₁ + σ₂ = −H + iP, σ₁σ₂ = −(M̃ + iPT).
    np.testing.assert_allclose(lt.sigma1 + lt.sigma2, -lt.H + 1j * lt.P, rtol=1e-12)
    np.testing.assert_allclose(
        lt.sigma1 * lt.sigma2, -(exact_restoring(params) + 1j * lt.P * lt.T), rtol=1e-12
    )


@pytest.mark.parametrize("which", ["table1", "mccoy"])
def test_exact_exponents_are_eigenvalues_of_linear_rhs(which, table1_case, mccoy_case):
    case = table1_case if which == "table1" else mccoy_case
    aero = case.config.aero.replace(Cmad=-7.0) if which == "table1" else case.config.aero
    params = dataclasses.replace(case.config, aero=aero).nondimensional()
    pbar = params.pbar_of(30.0) if which == "table1" else params.pbar_of(case.initial.roll_rate)
    y0 = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, pbar])
    jac = jax.jacfwd(lambda y: jf.linear_rhs(0.0, y, params))(y0)[:4, :4]
    eig = np.linalg.eigvals(np.asarray(jac))
    for sigma in exact_exponents(params, pbar):
        assert np.min(np.abs(eig - complex(sigma))) <= 1e-12 * abs(complex(sigma))


def _forced_table1(case):
    aero = case.config.aero.replace(
        CNgd2=0.0, Cmgd2=0.0, Clgd4=0.0, Cl0=0.0, Clp=0.0, Cmad=-10.0, trim=0.01 + 0.004j
    )
    f = case.config.flight
    flight = jf.FlightCondition(
        f.speed, f.density, f.sound_speed, path_angle_rate=-9.80665 / 246.83
    )
    init = jf.DirectInitialState(
        xi=0.05 + 0.02j, xi_rate=0.3 - 0.1j, roll_angle=0.4, roll_rate=20.0
    )
    return jf.Configuration(case.config.vehicle, flight, aero), init, 10.0


def _forced_mccoy(case):
    config = dataclasses.replace(case.config, aero=case.config.aero.replace(trim=0.002 - 0.001j))
    return config, case.initial, 0.05


@pytest.mark.parametrize("which", ["table1", "mccoy"])
def test_closed_form_matches_linear_tricyclic(which, table1_case, mccoy_case):
    # Trim (K₃), yaw of repose (K₄, path_rate = −g/V), drag (McCoy), C_mα̇ split (Table 1):
    # the closed form is the exact solution of LinearTricyclic's equations.
    config, init, duration = (
        _forced_table1(table1_case) if which == "table1" else _forced_mccoy(mccoy_case)
    )
    ts = jnp.linspace(0.0, duration, 401)  # same shapes: one compilation for both cases
    sol = jf.simulate(
        jf.LinearTricyclic(), config, init, duration=duration, ts=ts, rtol=1e-11, atol=1e-13
    )
    assert int(sol.result) == jf.RESULTS.code("successful")
    motion = tricyclic_solution(config, init)
    scale = np.max(np.abs(sol.xi))
    err = np.max(np.abs(motion.xi(sol.arclength) - sol.xi)) / scale
    assert err <= 1e-8, err
    xi_t, dxi_t = motion.at_time(sol.time)
    np.testing.assert_allclose(xi_t, motion.xi(sol.arclength), rtol=0, atol=1e-13)
    assert np.max(np.abs(dxi_t - sol.xi_rate)) / np.max(np.abs(sol.xi_rate)) <= 1e-8
    # The forced terms matter: dropping the trim arm or the repose is far outside tolerance.
    assert np.max(np.abs(motion.K3)) / scale > 1e-4
    assert np.max(np.abs(motion.K4)) / scale > 1e-4
    dropped = eqx.tree_at(lambda m: m.K3, motion, 0.0 * motion.K3)
    assert np.max(np.abs(dropped.xi(sol.arclength) - sol.xi)) / scale > 1e-5


def test_trim_arm_limits(table1_params):
    params = eqx.tree_at(
        lambda p: (p.trim_re, p.trim_im), table1_params, (jnp.array(0.01), jnp.array(0.0))
    )
    # Zero spin: the non-rolling response is the trim itself (up to M/M̃).
    k3 = trim_response(params, 0.0)
    m = params.kt2 * params.Cma
    np.testing.assert_allclose(k3, 0.01 * m / exact_restoring(params), rtol=1e-12)
    # Resonance amplifies the trim arm; high spin suppresses it (ch. I; ref. eq. 2).
    lt = linear_theory(params, 0.0)
    pres = float(jnp.sqrt(-lt.M / (1 - params.inertia_ratio)))
    assert abs(complex(trim_response(params, pres))) > 5 * 0.01
    assert abs(complex(trim_response(params, 10 * pres))) < 0.01 / 50


def test_yaw_of_repose_against_eqs_7_to_9(mccoy_case):
    params, pbar = _spin(mccoy_case)
    exact = complex(yaw_of_repose(params, pbar))
    approx = complex(yaw_of_repose_approx(params, pbar))
    # β_R (eq. 8) to the size of the neglected λ/ω terms; α_R ≈ β_R/20-ish or smaller.
    assert abs(exact.real / approx.real - 1) < 1e-3
    assert abs(exact.imag) < abs(exact.real) / 20
    # Eq. 9 in SI: β_R = p I_x θ̇ / M_α, M_α = q∞ A d C_mα.
    v, f, a = mccoy_case.config.vehicle, mccoy_case.config.flight, mccoy_case.config.aero
    m_alpha = 0.5 * f.density * f.speed**2 * float(v.area) * v.diameter * a.Cma
    beta_eq9 = mccoy_case.initial.roll_rate * v.Ix * f.path_angle_rate / m_alpha
    np.testing.assert_allclose(approx.real, beta_eq9, rtol=1e-9)
    # Nose to the right of the trajectory for right-hand spin turning down: β_R < 0 here
    # (ξ = β + iα), and the drift of eq. 13 is then positive.
    assert exact.real < 0
    assert float(repose_drift(params, pbar, 1.0)) > 0


def test_drift_eq17_from_eqs_13_to_16(mccoy_case):
    # Feeding eq. 13 the vacuum trajectory of eqs. 14–16 reproduces eq. 17.
    g, rng, elev = 9.80665, 1000.0, 0.05
    v0 = np.sqrt(g * rng / (2 * np.sin(elev) * np.cos(elev)))
    case = mccoy_case
    flight = jf.FlightCondition(
        v0, case.config.flight.density, path_angle_rate=-g * np.cos(elev) / v0
    )
    config = jf.Configuration(case.config.vehicle, flight, case.config.aero)
    params = config.nondimensional()
    p = 16000.0
    t = 2 * v0 * np.sin(elev) / g
    d13 = float(repose_drift(params, params.pbar_of(p), t))
    aero = config.aero.at(None)
    margin = case.config.vehicle.diameter * float(aero.Cma) / float(aero.CNa)
    d17 = float(
        vacuum_drift(p, case.config.vehicle.Ix, case.config.vehicle.mass, margin, rng, elev)
    )
    assert d13 > 0
    np.testing.assert_allclose(d13, d17, rtol=2e-3)  # eq. 17 uses β_R of eq. 9


def test_grad_lambda1_wrt_cmpa_matches_finite_differences(mccoy_case, table1_case):
    for case, spin in ((mccoy_case, mccoy_case.initial.roll_rate), (table1_case, 20.0)):
        config = case.config

        def lam(cmpa, exact, config=config, spin=spin):
            cfg = dataclasses.replace(config, aero=config.aero.replace(Cmpa=cmpa))
            params = cfg.nondimensional()
            lt = linear_theory(params, params.pbar_of(spin))
            return lt.lambda1_exact if exact else lt.lambda1

        c0 = float(config.aero.Cmpa)
        for exact in (False, True):
            g = jax.grad(lam)(jnp.asarray(c0), exact)
            h = np.sqrt(np.finfo(float).eps) * max(abs(c0), 1.0)
            fd = (lam(c0 + h, exact) - lam(c0 - h, exact)) / (2 * h)
            np.testing.assert_allclose(g, fd, rtol=1e-6)
            assert abs(float(g)) > 0


def test_jit_vmap_agree_with_eager(table1_params):
    pbars = jnp.linspace(0.0, 0.05, 7)
    batched = jax.jit(jax.vmap(lambda pb: linear_theory(table1_params, pb)))(pbars)
    for i, pb in enumerate(pbars):
        single = linear_theory(table1_params, pb)
        for name in ("phi1", "lambda1", "sigma1", "sigma2", "T", "sg"):
            np.testing.assert_allclose(getattr(batched, name)[i], getattr(single, name), rtol=1e-13)
    # Murphy's rates agree with the core's NondimensionalParameters.epicyclic_rates.
    w1, w2 = table1_params.epicyclic_rates(pbars)
    np.testing.assert_allclose(batched.phi1, w1, rtol=1e-13)
    np.testing.assert_allclose(batched.phi2, w2, rtol=1e-13)


def test_bad_input_raises_before_tracing(table1_params):
    with pytest.raises(ValueError, match="pbar"):
        linear_theory(table1_params, float("nan"))
    with pytest.raises(TypeError, match="Configuration"):
        linear_theory({"kt2": 1.0}, 0.0)


def test_gyroscopically_unstable_shell(mccoy_case):
    # Slower twist: s_g < 1. Murphy's formulas do not apply (NaN); the exact exponents
    # still are the eigenvalues, and one of them grows.
    params = mccoy_case.config.nondimensional()
    pbar = 0.7 * params.pbar_of(mccoy_case.initial.roll_rate)
    lt = linear_theory(params, pbar)
    assert float(lt.sg) < 1 and not bool(lt.gyroscopically_stable)
    assert np.isnan(float(lt.phi1)) and np.isnan(float(lt.lambda1))
    assert max(float(lt.lambda1_exact), float(lt.lambda2_exact)) > 1e-4
    assert not bool(lt.dynamically_stable)
    y0 = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, pbar])
    jac = jax.jacfwd(lambda y: jf.linear_rhs(0.0, y, params))(y0)[:4, :4]
    eig = np.linalg.eigvals(np.asarray(jac))
    for sigma in (lt.sigma1, lt.sigma2):
        assert np.min(np.abs(eig - complex(sigma))) <= 1e-12 * abs(complex(sigma))


def test_closed_form_jit_and_grad(table1_case):
    config, init, _ = _forced_table1(table1_case)
    s = jnp.linspace(0.0, 3000.0, 5)

    def final_beta(cma):
        cfg = dataclasses.replace(config, aero=config.aero.replace(Cma=cma))
        return jnp.real(tricyclic_solution(cfg, init).xi(s[-1]))

    c0 = float(config.aero.Cma)
    eager = tricyclic_solution(config, init).xi(s)
    jitted = jax.jit(lambda cfg: tricyclic_solution(cfg, init).xi(s))(config)
    np.testing.assert_allclose(jitted, eager, rtol=1e-12, atol=1e-15)
    g = jax.grad(final_beta)(jnp.asarray(c0))
    h = np.sqrt(np.finfo(float).eps) * abs(c0)
    fd = (final_beta(c0 + h) - final_beta(c0 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_pd_over_2v_case_gives_same_linear_theory(mccoy_case):
    # PRODAS-style rate derivatives (per p d/2V) are twice McCoy's: the core's
    # `rate_normalization = "pd/2V"` (convert_rate_derivatives) halves them once.
    text = MCCOY.read_text()
    text = text.replace("Cmq = -8.2 ", "Cmq = -16.4 ").replace("Cmpa = -0.22 ", "Cmpa = -0.44 ")
    text = text.replace('rate_normalization = "pd/V"', 'rate_normalization = "pd/2V"')
    assert "Cmq = -16.4" in text and "Cmpa = -0.44" in text and '"pd/2V"' in text
    other = jf.parse_case(text)
    assert float(other.config.aero.Cmpa) == pytest.approx(-0.22, rel=1e-15)
    a, pa = _spin(mccoy_case)
    b, pb = _spin(other)
    la, lb = linear_theory(a, pa), linear_theory(b, pb)
    for name in ("H", "T", "lambda1", "lambda2"):
        np.testing.assert_allclose(getattr(lb, name), getattr(la, name), rtol=1e-12)

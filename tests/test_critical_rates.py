"""Critical roll rates: resonance and singular spins, Magnus crossing, steady roll, fin cant."""

import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._analysis.critical import (
    cl0_for_roll_rate,
    cl0_star_for_roll_rate,
    critical_roll_rates,
    design_roll_rate,
    frequency_ratio,
    magnus_critical_pbar,
    magnus_critical_roll_rate,
    resonance_roll_rate,
    singular_roll_rates,
    steady_pbar,
    steady_roll_rate,
)
from jaxflight._analysis.linear_theory import linear_theory

MCCOY = Path(jf.__file__).parent / "cases" / "mccoy_308.toml"


def _omegas(params, p):
    lt = linear_theory(params, params.pbar_of(p))
    return float(lt.omega1), float(lt.omega2)


def test_resonance_fixed_point(table1_params):
    p = float(resonance_roll_rate(table1_params))
    w1, _ = _omegas(table1_params, p)
    assert abs(p - w1) <= 1e-12 * p
    # ≈ the pitch frequency √(−M) V/d ≈ 4.97 rad/s (ω₀² = −24.7 s⁻²), raised by 1/√(1 − I_x/I_y).
    np.testing.assert_allclose(p, 4.97 / np.sqrt(1 - 2.7 / 54.5), rtol=2e-3)
    # Exact (damped) nutation rate: p = Im σ₁ V/d to 1e-12 as well.
    pe = float(resonance_roll_rate(table1_params, exact=True))
    lt = linear_theory(table1_params, table1_params.pbar_of(pe))
    w1e = float(lt.phi1_exact) * float(table1_params.speed / table1_params.diameter)
    assert abs(pe - w1e) <= 1e-12 * pe
    assert 0 < abs(pe - p) < 1e-3 * p


def test_other_singular_rates(table1_params):
    rates = singular_roll_rates(table1_params)
    half = float(rates["half_resonance"])
    w1, w2 = _omegas(table1_params, half)
    assert abs(half - (3 * w1 + w2) / 4) <= 1e-12 * half
    assert float(rates["zero"]) == 0.0
    # (ω₁ + ω₂)/2 = P₀/2 = (I_x/I_y) p/2: only p = 0 is a root.
    w1, w2 = _omegas(table1_params, 10.0)
    np.testing.assert_allclose((w1 + w2) / 2, 2.7 / 54.5 * 10.0 / 2, rtol=1e-12)
    np.testing.assert_allclose(half / float(rates["resonance"]), 0.5, rtol=0.02)
    # 3ω₁ design spin.
    p3 = float(design_roll_rate(table1_params, 3.0))
    w1, _ = _omegas(table1_params, p3)
    assert abs(p3 - 3 * w1) <= 1e-12 * p3
    with pytest.raises(ValueError, match="unreachable"):
        design_roll_rate(table1_params, 25.0)


def test_shell_has_no_resonance():
    params = jf.load_case(MCCOY).config.nondimensional()
    assert np.isnan(float(resonance_roll_rate(params)))
    assert np.isnan(float(singular_roll_rates(params)["half_resonance"]))
    # No roll damping or drive: no stable steady roll.
    assert np.isnan(float(steady_roll_rate(params)))


def test_magnus_critical_table1_reproduces_paper(table1_params):
    p = float(magnus_critical_roll_rate(table1_params))
    pbar, mode = magnus_critical_pbar(table1_params)
    assert int(mode) == 1  # the nutation mode, s_d > 2
    lam = lambda q: float(linear_theory(table1_params, table1_params.pbar_of(q)).lambda1)  # noqa: E731
    scale = float(linear_theory(table1_params, pbar).H)
    assert abs(lam(p)) <= 1e-12 * scale
    assert lam(0.999 * p) < 0 < lam(1.001 * p)  # unstable above
    # Paper ch. V: "(p/ω₁)_crit = 11.0". We get 11.05 (81.7 rad/s), Murphy's undamped ω₁.
    ratio = float(frequency_ratio(table1_params, pbar))
    assert round(ratio, 1) == 11.0
    np.testing.assert_allclose(p, 81.70, rtol=1e-3)
    # Exact exponents: Re σ₁ crosses zero nearby.
    pe = float(magnus_critical_roll_rate(table1_params, exact=True))
    lam_e = lambda q: float(linear_theory(table1_params, table1_params.pbar_of(q)).lambda1_exact)  # noqa: E731
    assert abs(lam_e(pe)) <= 1e-12 * scale
    assert lam_e(0.999 * pe) < 0 < lam_e(1.001 * pe)
    assert abs(pe / p - 1) < 1e-3
    # The paper's C_ℓ0 = 0.2 steady roll (≈ 90 rad/s) is past the Magnus boundary.
    assert float(steady_roll_rate(table1_params)) > p


def test_magnus_critical_shell_is_the_dynamic_stability_boundary():
    params = jf.load_case(MCCOY).config.nondimensional()
    pbar, mode = magnus_critical_pbar(params)
    assert int(mode) == 2  # the slow mode; s_d < 2: stable *above*
    lt = linear_theory(params, pbar)
    assert abs(float(lt.lambda2)) <= 1e-12 * float(lt.H)
    np.testing.assert_allclose(lt.sg, lt.sg_required, rtol=1e-10)  # 1/s_g = s_d(2 − s_d)
    assert float(linear_theory(params, 1.001 * pbar).lambda2) < 0
    assert float(linear_theory(params, 0.999 * pbar).lambda2) > 0


def test_critical_rates_jit_and_grad(table1_params):
    eager = critical_roll_rates(table1_params)
    jitted = jax.jit(critical_roll_rates)(table1_params)
    for name in ("resonance", "resonance_exact", "magnus_critical_exact", "design_3w1", "steady"):
        np.testing.assert_allclose(getattr(jitted, name), getattr(eager, name), rtol=1e-12)
    # d p_res / d C*_mα by autodiff vs the closed form p̄ = √(−k_t⁻² C*_mα/(1 − r)).
    g = jax.grad(lambda c: resonance_roll_rate(dataclasses.replace(table1_params, Cma=c)))(
        table1_params.Cma
    )
    p = float(eager.resonance)
    np.testing.assert_allclose(g, p / (2 * float(table1_params.Cma)), rtol=1e-10)


def test_cl0_for_roll_rate_inverts_steady_roll(table1_case):
    config = table1_case.config
    target = float(design_roll_rate(config, 3.0))
    cl0 = float(cl0_for_roll_rate(config, target))
    new = dataclasses.replace(config, aero=config.aero.replace(Cl0=cl0))
    np.testing.assert_allclose(steady_roll_rate(new), target, rtol=1e-12)
    # Without drag the classical −C_ℓ0 V/(C_ℓp d).
    np.testing.assert_allclose(cl0, 2.0 * target * 0.273 / 246.83, rtol=1e-4)
    with pytest.raises(TypeError, match="Configuration"):
        cl0_for_roll_rate(config.nondimensional(), target)
    # Starred form for parameter pytrees: the same steady roll.
    params = config.nondimensional()
    star = cl0_star_for_roll_rate(params, target)
    np.testing.assert_allclose(star, new.nondimensional().Cl0, rtol=1e-12)
    np.testing.assert_allclose(
        steady_roll_rate(eqx.tree_at(lambda p: p.Cl0, params, star)), target, rtol=1e-12
    )
    # With drag the fin cant must also overcome the C*_D p̄ spin-up of p̄ = pd/V.
    dragged = dataclasses.replace(config, aero=config.aero.replace(CD=0.5))
    cl0_drag = float(cl0_for_roll_rate(dragged, target))
    np.testing.assert_allclose(
        cl0_drag, cl0 * (1 + 0.5 * 2.7 / (272.1 * 0.273**2) / -2.0), rtol=1e-10
    )


def test_steady_roll_from_long_coupled_simulation(table1_case):
    # Coupled model (all Maple–Synge terms on), small yaw, spun up from rest:
    # (a) the paper's design p_ss = 3ω₁ by fin cant, no drag; (b) with drag, where
    # p̄_ss = −C_ℓ0/(C_ℓp + C_D I_x/(m d²)) differs from −C_ℓ0/C_ℓp by 3 %.
    config = table1_case.config
    target = float(design_roll_rate(config, 3.0))
    cant = dataclasses.replace(
        config, aero=config.aero.replace(Cl0=float(cl0_for_roll_rate(config, target)))
    )
    drag = dataclasses.replace(cant, aero=cant.aero.replace(CD=0.5))
    init = jf.ModalInitialState(k1=0.01, k2=0.005, theta1=0.3)
    ts = jnp.linspace(0.0, 40.0, 201)
    for cfg in (cant, drag):
        params = cfg.nondimensional()
        sol = jf.simulate(jf.CoupledYawRoll(), params, init, duration=40.0, ts=ts)
        assert int(sol.result) == jf.RESULTS.code("successful")
        pbar_end = (
            float(sol.roll_rate[-1])
            * float(params.diameter)
            / float(params.speed_at(sol.arclength[-1]))
        )
        pss = float(steady_pbar(params))
        # Roll time constant ≈ 3.8 s: 40 s leaves e^{-10} of the initial offset.
        np.testing.assert_allclose(pbar_end, pss, rtol=2e-4)
        assert float(jnp.max(jnp.abs(sol.xi))) < 0.05
    classical = -float(params.Cl0 / params.Clp)
    assert abs(pbar_end / classical - 1) > 0.02  # drag-free formula would fail
    assert float(sol.roll_rate[0]) == 0.0  # released without spin

"""Resonance slow flow and its stability matrix (cruciform paper eqs. 5.32–5.47)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._analysis.multiple_scales import resonant_spin
from jaxflight._analysis.resonance_stability import (
    resonance_coefficients,
    resonance_eigenvalues,
    resonance_root_locus,
    resonance_slow_flow,
    resonance_stability_matrix,
    resonance_stability_matrix_as_printed,
)

POINTS = [(0.087, 0.3), (0.175, 2.0), (0.262, 4.0), (0.349, 5.5)]


@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("roll_damping", [False, True])
def test_matrix_is_jacobian_of_slow_flow(table1_params, exact, roll_damping):
    c = resonance_coefficients(table1_params, exact=exact, roll_damping=roll_damping)
    for k0, g0 in POINTS:
        y0 = jnp.array([k0, g0, 0.0])
        jac = jax.jacfwd(lambda y: resonance_slow_flow(y, c))(y0)
        a = resonance_stability_matrix(c, k0, g0)
        np.testing.assert_allclose(a, jac, rtol=1e-12, atol=1e-18)
        ev = resonance_eigenvalues(c, k0, g0)
        ev_jac = np.linalg.eigvals(np.asarray(jac))
        np.testing.assert_allclose(
            np.sort_complex(np.asarray(ev)), np.sort_complex(ev_jac), rtol=1e-9, atol=1e-14
        )


def test_printed_matrix_is_the_correct_one_shifted_by_pi(table1_params):
    """Eq. 5.47 with η₂ of eq. 5.45 is the Jacobian of the printed 5.36–5.38 only with the
    opposite η₂; it equals the corrected matrix at Γ₀ + π, so its root loci are the
    corrected ones shifted by π along Γ₀."""
    c = resonance_coefficients(table1_params)

    def printed_flow(y, eta2):
        k, g, lam = y
        return jnp.stack(
            [
                c.eta1 * k + eta2 * k**3 * jnp.sin(g),
                4 * lam + 4 * eta2 * k**2 * jnp.cos(g),
                c.sigma1 * k**4 * jnp.sin(g),
            ]
        )

    for k0, g0 in POINTS:
        y0 = jnp.array([k0, g0, 0.0])
        printed = resonance_stability_matrix_as_printed(c, k0, g0)
        jac_flipped = jax.jacfwd(lambda y: printed_flow(y, -c.eta2))(y0)
        np.testing.assert_allclose(printed, jac_flipped, rtol=1e-12, atol=1e-18)
        jac_as_printed = jax.jacfwd(lambda y: printed_flow(y, c.eta2))(y0)
        assert not np.allclose(printed, jac_as_printed, rtol=1e-3)
        np.testing.assert_allclose(
            printed, resonance_stability_matrix(c, k0, g0 + np.pi), rtol=1e-12, atol=1e-18
        )


def test_root_locus_shape(table1_params):
    """Figs. 28–32: at k₀ → 0 the roots tend to (η₁, 0, 0); the largest real root grows
    with k₀; for every k₀ there is a range of Γ₀ with a real positive root."""
    c = resonance_coefficients(table1_params)
    gam = jnp.linspace(0.0, 2 * np.pi, 73)
    ev0 = resonance_eigenvalues(c, 1e-4, 1.0)
    np.testing.assert_allclose(np.sort(np.real(ev0)), np.sort([c.eta1, 0, 0]), atol=1e-6)
    prev = 0.0
    for k0 in (0.087, 0.175, 0.262, 0.349, 0.436):
        ev = resonance_root_locus(c, k0, gam, per_second=True)
        top = np.max(np.real(ev))
        assert top > prev
        prev = top
        real_pos = (np.abs(np.imag(ev)) < 1e-12) & (np.real(ev) > 0.1)
        assert real_pos.any()


def test_eigenvalue_gradient(table1_params):
    p = table1_params

    def top_root(k0, clgd4):
        q = eqx.tree_at(lambda x: x.Clgd4, p, clgd4)
        c = resonance_coefficients(q)
        return jnp.max(jnp.real(resonance_eigenvalues(c, k0, 4.0)))

    k0, cl = 0.2, p.Clgd4
    gk, gc = jax.grad(top_root, argnums=(0, 1))(k0, cl)
    hk, hc = 1e-6, 1e-6 * cl
    fdk = (top_root(k0 + hk, cl) - top_root(k0 - hk, cl)) / (2 * hk)
    fdc = (top_root(k0, cl + hc) - top_root(k0, cl - hc)) / (2 * hc)
    np.testing.assert_allclose(gk, fdk, rtol=1e-6)
    np.testing.assert_allclose(gc, fdc, rtol=1e-6)


@pytest.mark.parametrize("gamma0", [np.pi / 2, -np.pi / 2])
def test_slow_flow_sign_against_coupled_model(table1_params, gamma0):
    """The corrected induced-roll sign (eq. 5.38: λ' = −σ₁k⁴ sin Γ) against the coupled
    model: at Γ₀ = +π/2 the roll rate falls below resonance, at −π/2 it rises; roll rate and
    nutation amplitude follow the slow flow."""
    pr = resonant_spin(table1_params)
    p = eqx.tree_at(lambda q: q.Cl0, table1_params, -table1_params.Clp * pr)  # p_ss = p_r
    rr = float(p.roll_rate_of(pr))
    k0 = 0.1
    ts = jnp.linspace(0.0, 1.0, 241)
    init = jf.ModalInitialState(k1=k0, roll_angle=gamma0 / 4, roll_rate=rr)
    sol = jf.simulate(jf.CoupledYawRoll(), p, init, duration=1.0, ts=ts, rtol=1e-12, atol=1e-15)
    dpbar_num = float(sol.roll_rate[-1] * p.diameter / p.speed - pr)
    c = resonance_coefficients(p, exact=True, roll_damping=True)
    s = p.arclength_of(ts)
    sf = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, a: resonance_slow_flow(y, c)),
        diffrax.Tsit5(),
        0.0,
        s[-1],
        None,
        jnp.array([k0, gamma0, 0.0]),
        saveat=diffrax.SaveAt(ts=s),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-14),
    )
    dpbar_sf = float(sf.ys[-1, 2])
    assert np.sign(dpbar_num) == -np.sign(np.sin(gamma0))
    assert abs(dpbar_sf - dpbar_num) < 0.05 * abs(dpbar_num)
    assert abs(float(sf.ys[-1, 0]) - float(jnp.abs(sol.xi[-1]))) < 0.05 * k0

"""Yaw of repose (eqs. 5, 7–9 of `yaw-of-repose-ballistic-match.md`) and drift (eq. 17)
along a 6-DOF trajectory of McCoy's 105 mm shell, against the 6-DOF itself.

The 6-DOF run (charge 1, 205 m/s at 45°, 1/18 twist) is shared by the tests of this module.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

G0 = 9.80665


@pytest.fixture(scope="module")
def shot():
    case = jf.load_case("m1_105mm")
    launch = jf.SixDofLaunch(
        muzzle_velocity=205.0, elevation=np.radians(45.0), twist=18.0, yaw_rate=(0.0, 1.44)
    )
    sol = jf.simulate(
        case.model(), case.config, launch, duration=40.0, save_every=0.005, rtol=1e-8, atol=1e-8
    )
    assert int(sol.result) == jf.RESULTS.code("successful")
    return case.config, sol, jf.repose_along_trajectory(case.config, sol)


def _compared(rep, t_min=3.0):
    """Save points where the averaged yaw exists, s_g > 1.5, after the launch transient."""
    err = rep.relative_error("k4")
    return np.isfinite(err) & (np.asarray(rep.sg) > 1.5) & (np.asarray(rep.time) > t_min)


@pytest.mark.slow
def test_k4_matches_cycle_averaged_six_dof_yaw(shot):
    """K₄ (eq. 5) and eqs. 7–8 within 10 % of the 6-DOF's cycle-averaged yaw while
    s_g > 1.5 (after the launch transient has damped, t > 3 s); to the right (right-hand
    twist) and growing towards the summit."""
    config, sol, rep = shot
    ok = _compared(rep)
    assert ok.sum() > 1000
    assert (np.asarray(rep.sg)[ok] > 3.0).all()
    for which in ("k4", "approx"):
        err = rep.relative_error(which)[ok]
        assert err.max() < 0.10, (which, err.max())
        assert np.median(err) < 0.05
    right = np.asarray(rep.k4_right)[ok]
    assert (right > 0).all() and right.max() > 3 * right.min()
    # Eq. 9 (SI) is eq. 8 written with M_α: the same numbers.
    np.testing.assert_allclose(
        np.asarray(rep.eq9_right)[ok], np.asarray(rep.approx_right)[ok], rtol=2e-3
    )


@pytest.mark.slow
def test_k4_check_can_fail(shot):
    """The comparison detects a wrong static moment: the theory evaluated with C_Mα
    scaled by 1.25 leaves the 10 % band."""
    config, sol, rep = shot
    wrong = eqx.tree_at(lambda c: c.aero.Cma.values, config, config.aero.Cma.values * 1.25)
    bad = jf.repose_along_trajectory(wrong, sol)
    ok = _compared(rep)
    assert rep.relative_error("k4")[ok].max() < 0.10
    assert np.median(bad.relative_error("k4")[ok]) > 0.15


@pytest.mark.slow
def test_theory_from_raw_inputs_at_the_summit(shot):
    """At the summit, β_R = 2 I_x p g cos γ /(ρ S d V³ C_Mα) written from the raw case
    values (ISA density at the summit height from the 1976 lapse rate) agrees with eq. 9."""
    config, sol, rep = shot
    valid = np.asarray(sol.valid)
    i = int(np.argmax(np.where(valid, np.asarray(sol.position[:, 1]), -np.inf)))
    v = np.asarray(sol.velocity[i])
    speed = np.linalg.norm(v)
    h = float(sol.position[i, 1])
    temp = 288.15 - 0.0065 * h
    rho = 1.225 * (temp / 288.15) ** (G0 / (287.05287 * 0.0065) - 1)
    mach = speed / np.sqrt(1.4 * 287.05287 * temp)
    cma = np.interp(mach, np.asarray(config.aero.Cma.mach), np.asarray(config.aero.Cma.values))
    d, ix = 0.1048, 0.02326
    p = float(sol.roll_rate[i])
    cos_g = np.sqrt(v[0] ** 2 + v[2] ** 2) / speed
    beta = 2 * ix * p * G0 * cos_g / (rho * np.pi * d**2 / 4 * d * speed**3 * cma)
    np.testing.assert_allclose(float(rep.eq9_right[i]), beta, rtol=2e-3)


@pytest.mark.slow
def test_eq17_drift_against_six_dof(shot):
    """Eq. 17 (vacuum trajectory, constant yaw of repose) against the 6-DOF drift: the
    right side and sign, and the measured error (−38 % for this drag-slowed shot)."""
    config, sol, _ = shot
    d = jf.drift_estimate(config, sol, np.radians(45.0))
    assert d["six_dof"] > 50.0 and d["eq17"] > 0
    assert -0.45 < d["relative_error"] < -0.30
    # Eq. 18: 𝔇 = C I_x, C from this one trajectory.
    np.testing.assert_allclose(d["dD_dIx"] * float(config.vehicle.Ix), d["eq17"], rtol=1e-12)
    # Written from the raw inputs: p I_x sin^1.5 γ₀ (2gR)^0.5 cos^0.5 γ₀ / (m g ℓ).
    g0 = np.radians(45.0)
    raw = (
        (d["mean_roll_rate"] * 0.02326 * np.sin(g0) ** 1.5 * np.sqrt(2 * G0 * float(sol.range)))
        * np.sqrt(np.cos(g0))
        / (14.97 * G0 * d["static_margin"])
    )
    np.testing.assert_allclose(d["eq17"], raw, rtol=1e-12)
    assert jnp.isfinite(d["dD_dIx"])


@pytest.mark.slow
def test_eq18_drift_sensitivity_against_six_dof_gradient(shot):
    """Eq. 18, 𝔇 = C I_x with C from one nominal trajectory (C = 𝔇/I_x), against the
    6-DOF's exact ∂drift/∂I_x (reverse mode through the impact event), which itself
    matches a central difference (at rtol 1e-10, so that the difference is not step-size
    noise). Measured: C is 7 % below ∂𝔇/∂I_x."""
    import jax

    config, sol0, _ = shot
    launch = jf.SixDofLaunch(
        muzzle_velocity=205.0, elevation=np.radians(45.0), twist=18.0, yaw_rate=(0.0, 1.44)
    )
    ts = jnp.linspace(0.0, 40.0, 201)

    def drift(ix):
        cfg = eqx.tree_at(lambda c: c.vehicle.Ix, config, ix)
        out = jf.simulate(
            jf.SixDof(), cfg, launch, duration=40.0, ts=ts, rtol=1e-10, atol=1e-10, max_steps=65536
        )
        return out.drift

    ix = float(config.vehicle.Ix)
    exact = float(jax.grad(drift)(ix))
    h = 1e-5
    fd = (float(drift(ix + h)) - float(drift(ix - h))) / (2 * h)
    # McCoy's (Mach, α) tables are piecewise linear: the drift is smooth in I_x only piece
    # by piece, and the difference quotient agrees to 6e-4 (the 1e-5 check of the
    # derivative itself, on smooth tables, is in test_six_dof.py).
    np.testing.assert_allclose(exact, fd, rtol=1e-3)
    c_nominal = float(sol0.drift) / ix
    assert 0.85 < c_nominal / exact < 1.0

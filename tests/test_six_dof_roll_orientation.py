"""The 6-DOF model's roll-orientation (Maple–Synge) terms against the yaw–roll `coupled`
model for the Table 1 missile, and its Magnus moment against the linear theory's modal
damping written here from the raw inputs."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

TIGHT = dict(rtol=1e-12, atol=1e-12)

# Table 1 missile of the cruciform roll–yaw resonance paper (jaxflight/cases/table1.toml):
# 6000 m ISA, Mach 0.78, held at constant density and speed (drag and gravity off).
MISSILE = dict(diameter=0.273, mass=272.1, Ix=2.7, Iy=54.5)
SPEED, RHO, SOUND = 246.83, 0.66011, 316.45
TABLE1 = dict(
    CLa=4.30, Cma=-4.20, Cmq=-50.0, Cmpa=5.0, Cl0=0.20, Clp=-2.0, CNgd2=9.1, Cmgd2=-30.8,
    Clgd4=10.6,
)  # fmt: skip
MAPLE_SYNGE = ("CNgd2", "Cmgd2", "Clgd4")


def _constant_air(rho, sound):
    return jf.ExponentialAtmosphere(sea_level_density=rho, scale_height=1e15, sound_speed=sound)


def _xi_from_state(state):
    """Complex angle of attack ξ = (v·â + i v·b̂)/V in the 6-DOF's non-rolling frame."""
    x_hat = state[:, 6:9] / np.linalg.norm(state[:, 6:9], axis=1, keepdims=True)
    ref = state[:, 13:16]
    a = ref - np.sum(ref * x_hat, axis=1, keepdims=True) * x_hat
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(x_hat, a)
    v = state[:, 3:6]
    return (np.sum(v * a, axis=1) + 1j * np.sum(v * b, axis=1)) / np.linalg.norm(v, axis=1)


def _missile_runs(six_dof_terms: bool):
    """The 6-DOF (with or without its Maple–Synge terms) and `coupled` (with them) from one
    launch at up to ≈ 1° of yaw, unspun, spun up through resonance by C_ℓ0."""
    vehicle = jf.Vehicle(**MISSILE)
    coef = dict(TABLE1)
    if not six_dof_terms:
        coef.update({k: 0.0 for k in MAPLE_SYNGE})
    config = jf.SixDofConfiguration(
        vehicle=vehicle,
        aero=jf.SixDofAerodynamics(**coef),
        atmosphere=_constant_air(RHO, SOUND),
        gravity=1e-300,
    )
    yaw, rate = (0.01, 0.015), (0.05, -0.025)
    ts = jnp.linspace(0.0, 2.0, 401)
    launch = jf.SixDofLaunch(
        muzzle_velocity=SPEED, elevation=0.05, roll_rate=0.0, yaw=yaw, yaw_rate=rate
    )
    six = jf.simulate(jf.SixDof(), config, launch, duration=2.0, ts=ts, **TIGHT)
    # The same launch for `coupled`: Re ξ is the nose's offset to the left, Im ξ up;
    # dξ/dt = axis rate − the velocity's turn rate (lift and the C_Nγδ² force, φ₀ = 0).
    x_hat = np.array([1.0, np.tan(yaw[1]), np.tan(yaw[0])])
    x_hat /= np.linalg.norm(x_hat)
    xi0 = -x_hat[2] + 1j * x_hat[1]
    q_m = RHO * vehicle.area / (2 * MISSILE["mass"])
    turn = q_m * SPEED * (TABLE1["CLa"] * xi0 - TABLE1["CNgd2"] * np.conj(xi0) ** 3)
    aero = jf.Aerodynamics(CNa=TABLE1["CLa"], **{k: TABLE1[k] for k in TABLE1 if k != "CLa"})
    cpl = jf.simulate(
        jf.CoupledYawRoll(),
        jf.Configuration(
            vehicle=vehicle,
            flight=jf.FlightCondition(speed=SPEED, density=RHO, sound_speed=SOUND),
            aero=aero,
        ),
        jf.DirectInitialState(xi=xi0, xi_rate=-rate[0] + 1j * rate[1] - turn, roll_rate=0.0),
        duration=2.0,
        ts=ts,
        **TIGHT,
    )
    return six, cpl


@pytest.mark.slow
def test_table1_missile_matches_coupled_model():
    """Table 1 missile, Maple–Synge terms on, small yaw (≤ 1.04°), constant speed: the
    6-DOF's total angle of attack, roll rate and roll angle follow `coupled` to 1e-6 over
    2 s (measured: 6.1e-7 rad, 2.2e-7 rad/s, 2.8e-7 rad); without the 6-DOF's Maple–Synge
    terms the yaw misses by ≈ 2e-5 rad. (The phase of ξ differs by ≈ 1e-5 rad: the two
    non-rolling frames agree only to second order in the yaw.)"""
    six, cpl = _missile_runs(True)
    xi_six = _xi_from_state(np.asarray(six.state))
    xi_cpl = np.asarray(cpl.xi)
    assert 0.015 < np.abs(xi_six).max() < 0.02
    assert np.abs(np.abs(xi_six) - np.abs(xi_cpl)).max() < 1e-6
    np.testing.assert_allclose(np.sin(np.asarray(six.total_aoa)), np.abs(xi_six), atol=1e-12)
    assert np.abs(np.asarray(six.roll_rate) - np.asarray(cpl.roll_rate)).max() < 1e-6
    assert np.abs(np.asarray(six.roll_angle) - np.asarray(cpl.roll_angle)).max() < 1e-6
    # The missile is spun up through its pitch frequency (≈ 5 rad/s) to ≈ 37 rad/s.
    assert float(six.roll_rate[-1]) > 30.0
    off, _ = _missile_runs(False)
    assert np.abs(np.sin(np.asarray(off.total_aoa)) - np.abs(xi_cpl)).max() > 1e-5


# The 105 mm shell at constant speed with a strong Magnus moment (McCoy signs).
SHELL = dict(diameter=0.1048, mass=14.97, Ix=0.02326, Iy=0.23118)
SHELL_COEF = dict(CLa=1.9, Cma=3.6, Cmq=-6.0, Cmpa=1.0)
SHELL_SPEED, SHELL_RHO, SPIN = 300.0, 1.0, 1200.0


def _linear_theory_yaw(ts, yaw, rate, magnus_sign=1.0):
    """|ξ(t)| of the linear theory, ξ'' + (H − iP)ξ' − (M + iPT)ξ = 0 (per caliber; McCoy,
    Modern Exterior Ballistics ch. 10, with C_D = 0), from the raw inputs:
    H = c (C_Lα − k_y⁻² C_Mq), M = c k_y⁻² C_Mα, T = c (C_Lα + k_x⁻² C_Mpα),
    P = (I_x/I_y) p d/V, c = ρ S d/(2m), k_y⁻² = m d²/I_y, k_x⁻² = m d²/I_x.
    `magnus_sign` = −1 flips the Magnus moment (the wrong sign the test must reject)."""
    d, m, ix, iy = SHELL["diameter"], SHELL["mass"], SHELL["Ix"], SHELL["Iy"]
    area = np.pi * d**2 / 4
    c = SHELL_RHO * area * d / (2 * m)
    ky2, kx2 = m * d**2 / iy, m * d**2 / ix
    big_p = ix / iy * SPIN * d / SHELL_SPEED
    big_m = c * ky2 * SHELL_COEF["Cma"]
    big_h = c * (SHELL_COEF["CLa"] - ky2 * SHELL_COEF["Cmq"])
    big_t = c * (SHELL_COEF["CLa"] + magnus_sign * kx2 * SHELL_COEF["Cmpa"])
    r = np.roots([1.0, big_h - 1j * big_p, -(big_m + 1j * big_p * big_t)])
    x_hat = np.array([1.0, np.tan(yaw[1]), np.tan(yaw[0])])
    x_hat /= np.linalg.norm(x_hat)
    xi0 = -x_hat[2] + 1j * x_hat[1]
    turn = SHELL_RHO * area * SHELL_SPEED * SHELL_COEF["CLa"] / (2 * m)
    dxi0 = (-rate[0] + 1j * rate[1] - turn * xi0) * d / SHELL_SPEED
    k2 = (dxi0 - r[0] * xi0) / (r[1] - r[0])
    s = ts * SHELL_SPEED / d
    return np.abs((xi0 - k2) * np.exp(r[0] * s) + k2 * np.exp(r[1] * s)), r


@pytest.mark.slow
def test_magnus_moment_sign_against_linear_theory():
    """With C_Mpα = 1 the fast mode grows and the slow mode decays (linear theory); the
    6-DOF's yaw follows the two-mode solution to 2e-6 rad (of ≈ 4.5e-3), while the same
    theory with the Magnus moment's sign flipped misses by more than 1e-3 rad."""
    config = jf.SixDofConfiguration(
        vehicle=jf.Vehicle(**SHELL),
        aero=jf.SixDofAerodynamics(**SHELL_COEF),
        atmosphere=_constant_air(SHELL_RHO, 340.0),
        gravity=1e-300,
    )
    yaw, rate = (0.002, 0.004), (0.15, -0.1)
    ts = np.linspace(0.0, 2.0, 401)
    six = jf.simulate(
        jf.SixDof(),
        config,
        jf.SixDofLaunch(
            muzzle_velocity=SHELL_SPEED, elevation=0.05, roll_rate=SPIN, yaw=yaw, yaw_rate=rate
        ),
        duration=2.0,
        ts=jnp.asarray(ts),
        **TIGHT,
    )
    got = np.sin(np.asarray(six.total_aoa))
    expected, roots = _linear_theory_yaw(ts, yaw, rate)
    fast, slow = sorted(roots, key=lambda r: -abs(r.imag))
    assert fast.real > 0 > slow.real
    assert np.abs(got - expected).max() < 2e-6
    wrong, _ = _linear_theory_yaw(ts, yaw, rate, magnus_sign=-1.0)
    assert np.abs(got - wrong).max() > 1e-3


def test_six_dof_case_takes_maple_synge_keys():
    text = (
        "[vehicle]\ndiameter = 0.273\nmass = 272.1\nIx = 2.7\nIy = 54.5\n"
        "[launch]\nmuzzle_velocity = 246.83\nelevation = 0.05\nroll_rate = 0.0\n"
        "[aero]\nCNa = 4.3\nCma = -4.2\nCNgd2 = 9.1\nCmgd2 = -30.8\nClgd4 = 10.6\n"
        '[run]\nmodel = "six_dof"\n'
    )
    aero = jf.parse_case(text).config.aero
    assert (float(aero.CNgd2), float(aero.Cmgd2), float(aero.Clgd4)) == (9.1, -30.8, 10.6)


@pytest.mark.slow
def test_table1_missile_case_flies_in_six_dof():
    """The shipped case `table1_6dof.toml`: the unspun missile is spun up by its fin cant to
    near its steady roll rate −C_ℓ0 V/(C_ℓp d) ≈ 90 rad/s, its yaw stays small, and with no
    drag the lift, Magnus and (nearly) the Maple–Synge forces do no work: it lands at its
    muzzle speed (the ground is at the muzzle altitude)."""
    case = jf.load_case(Path(jf.__file__).parent / "cases" / "table1_6dof.toml")
    sol = case.simulate()
    assert int(sol.result) == jf.RESULTS.code("successful")
    valid = np.asarray(sol.valid)
    p = np.asarray(sol.roll_rate)[valid]
    assert p[0] == 0.0 and 50.0 < p[-1] < 95.0
    assert float(sol.max_total_aoa_deg) < 5.0
    np.testing.assert_allclose(float(sol.impact_speed), 246.83, atol=1e-3)

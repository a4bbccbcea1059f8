"""The modified point mass: vacuum parabola, drift side with the twist, the shipped
105 mm case against the 6-DOF model, and its case keys."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

G0 = 9.80665
CASES = Path(jf.__file__).parent / "cases"
TIGHT = dict(rtol=1e-12, atol=1e-12)
VEHICLE = dict(diameter=0.1048, mass=14.97, Ix=0.02326, Iy=0.23118)
MACH = np.array([0.0, 0.5, 1.0, 2.5])
NAMES = ("CD", "CD2", "CLa", "CLa2", "CNpa", "Cma", "Clp")
# Low-Mach values of McCoy's 105 mm tables (Table 9.3), held flat: the shots stay subsonic.
SHELL = dict(CD=0.124, CD2=3.2, CLa=1.63, CNpa=-0.34, Cma=3.55, Clp=-0.0178)


def _aero(**values):
    return jf.SixDofAerodynamics(
        **{n: jf.MachTable(MACH, np.full(MACH.shape, float(values.get(n, 0.0)))) for n in NAMES}
    )


def _run(aero, *, v0=205.0, elevation=np.radians(45.0), duration=40.0, **launch):
    config = jf.SixDofConfiguration(vehicle=jf.Vehicle(**VEHICLE), aero=aero)
    shot = jf.SixDofLaunch(muzzle_velocity=v0, elevation=elevation, **launch)
    ts = jnp.linspace(0.0, duration, 201)
    return jf.simulate(jf.ModifiedPointMass(), config, shot, duration=duration, ts=ts, **TIGHT)


def test_vacuum_parabola():
    """Aerodynamic forces off (C_Mα kept for the yaw of repose): the vacuum parabola."""
    v0, e = 205.0, np.radians(40.0)
    sol = _run(_aero(Cma=3.55), v0=v0, elevation=e, twist=18.0)
    assert int(sol.result) == jf.RESULTS.code("successful")
    np.testing.assert_allclose(float(sol.time_of_flight), 2 * v0 * np.sin(e) / G0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.range), v0**2 * np.sin(2 * e) / G0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.max_height), (v0 * np.sin(e)) ** 2 / (2 * G0), rtol=1e-9)
    assert abs(float(sol.drift)) < 1e-9
    np.testing.assert_allclose(float(sol.impact_angle), e, rtol=1e-9)
    # The yaw of repose of the vacuum path, −2 I_x p (v × g)/(ρ S d C_Mα V⁴), from the raw
    # inputs at the muzzle (ISA sea level ρ = 1.225 kg/m³): to the right, horizontal.
    p0 = 2 * np.pi * v0 / (18.0 * VEHICLE["diameter"])
    area = np.pi * VEHICLE["diameter"] ** 2 / 4
    expected = 2 * VEHICLE["Ix"] * p0 * G0 * np.cos(e) * v0
    expected /= 1.225 * area * VEHICLE["diameter"] * 3.55 * v0**4
    repose = np.asarray(sol.yaw_of_repose[0])
    np.testing.assert_allclose(repose, [0.0, 0.0, expected], rtol=1e-6, atol=1e-15)


def test_drift_follows_the_twist():
    """Right-hand twist drifts right, left-hand left, mirror images of each other; no
    spin, no drift."""
    aero = _aero(**SHELL)
    right = _run(aero, twist=18.0)
    left = _run(aero, twist=-18.0)
    none = _run(aero, roll_rate=0.0)
    assert float(right.drift) > 1.0 and float(left.drift) < -1.0
    np.testing.assert_allclose(float(left.drift), -float(right.drift), rtol=1e-9)
    np.testing.assert_allclose(float(left.range), float(right.range), rtol=1e-11)
    assert abs(float(none.drift)) < 1e-9
    # The spin decays by C_ℓp.
    p = np.asarray(right.roll_rate)[np.asarray(right.valid)]
    assert np.all(np.diff(p) < 0)


def test_case_parses_with_six_dof_tables():
    case = jf.load_case(CASES / "m1_105mm_mpm.toml")
    assert isinstance(case.model(), jf.ModifiedPointMass)
    six = jf.load_case(CASES / "m1_105mm.toml")
    assert case.initial == six.initial
    with pytest.raises(ValueError, match="Cma"):
        jf.simulate(
            jf.ModifiedPointMass(),
            jf.SixDofConfiguration(vehicle=jf.Vehicle(**VEHICLE), aero=jf.SixDofAerodynamics()),
            jf.SixDofLaunch(muzzle_velocity=200.0, elevation=0.5, twist=18.0),
            duration=1.0,
        )


@pytest.mark.slow
def test_105mm_against_six_dof():
    """McCoy Ex. 9.2 charge 7 at 45°: the MPM and the 6-DOF of the same tables agree to
    0.3 % in range and 1 % in drift (measured: +0.12 % and +0.3 %; the 6-DOF's larger
    muzzle yaw adds yaw drag the MPM does not have)."""
    mpm = jf.load_case(CASES / "m1_105mm_mpm.toml").simulate()
    six = jf.load_case(CASES / "m1_105mm.toml").simulate()
    assert int(mpm.result) == int(six.result) == jf.RESULTS.code("successful")
    np.testing.assert_allclose(float(mpm.range), float(six.range), rtol=3e-3)
    np.testing.assert_allclose(float(mpm.time_of_flight), float(six.time_of_flight), rtol=3e-3)
    np.testing.assert_allclose(float(mpm.max_height), float(six.max_height), rtol=3e-3)
    np.testing.assert_allclose(float(mpm.drift), float(six.drift), rtol=1e-2)
    assert float(mpm.drift) > 100.0


@pytest.mark.slow
def test_gradients_match_central_differences():
    """∂range/∂(muzzle velocity, elevation, a C_D table value) and ∂drift/∂I_x of the MPM,
    through the impact event."""
    import equinox as eqx
    import jax

    def shot(v0, elevation, cd05, ix):
        aero = _aero(**SHELL)
        aero = eqx.tree_at(lambda a: a.CD.values, aero, aero.CD.values.at[1].set(cd05))
        config = jf.SixDofConfiguration(vehicle=jf.Vehicle(**dict(VEHICLE, Ix=ix)), aero=aero)
        launch = jf.SixDofLaunch(muzzle_velocity=v0, elevation=elevation, twist=18.0)
        ts = jnp.linspace(0.0, 40.0, 201)
        sol = jf.simulate(jf.ModifiedPointMass(), config, launch, duration=40.0, ts=ts, **TIGHT)
        return jnp.stack([sol.range, sol.drift])

    x0 = (205.0, np.radians(45.0), SHELL["CD"], VEHICLE["Ix"])
    jac = jax.jacrev(shot, argnums=(0, 1, 2, 3))(*x0)
    for i, (step, row) in enumerate(zip((1e-3, 1e-5, 1e-5, 1e-7), (0, 0, 0, 1), strict=True)):
        up, down = list(x0), list(x0)
        up[i] += step
        down[i] -= step
        fd = (np.asarray(shot(*up)) - np.asarray(shot(*down))) / (2 * step)
        exact = np.asarray(jac[i])
        assert abs(exact[row]) > 0
        np.testing.assert_allclose(exact[row], fd[row], rtol=1e-5)

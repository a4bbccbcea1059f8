"""The 6-DOF trajectory model against closed forms, the point-mass model, the yaw–roll
`coupled` model, mirror symmetry and central differences.

The default-suite tests share one configuration structure (every coefficient a Mach table
of the same length, one save grid), so their forward runs share one compilation.
"""

import dataclasses
import json
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

G0 = 9.80665
TIGHT = dict(rtol=1e-12, atol=1e-12)
N_SAVE = 201
# 105 mm HE M1 (McCoy, Modern Exterior Ballistics, Table 9.3): d, m, I_x, I_y (SI).
VEHICLE = dict(diameter=0.1048, mass=14.97, Ix=0.02326, Iy=0.23118)
MACH = np.array([0.0, 0.5, 1.0, 2.5])
# Low-Mach values of McCoy's 105 mm tables, held flat (the flights below stay subsonic).
SHELL = dict(CD=0.124, CD2=3.2, CLa=1.63, Cma=3.55, Cmq=-3.15, Clp=-0.0178, Cmpa=0.1)
NAMES = ("CD", "CD2", "CLa", "CLa2", "CNpa", "Cma", "Cma2", "Cmq", "Cmpa", "Clp", "Cl0")


def _aero(**values):
    """Every coefficient as a (flat) Mach table, so all runs share one pytree structure."""
    return jf.SixDofAerodynamics(
        **{n: jf.MachTable(MACH, np.full(MACH.shape, float(values.get(n, 0.0)))) for n in NAMES}
    )


def _run(
    aero, *, v0=205.0, elevation=np.radians(10.0), duration=12.0, vehicle=None, limit=1.0, **launch
):
    config = jf.SixDofConfiguration(vehicle=jf.Vehicle(**(vehicle or VEHICLE)), aero=aero)
    shot = jf.SixDofLaunch(muzzle_velocity=v0, elevation=elevation, **launch)
    ts = jnp.linspace(0.0, duration, N_SAVE)
    return jf.simulate(
        jf.SixDof(), config, shot, duration=duration, ts=ts, aoa_limit=limit, **TIGHT
    )


@pytest.mark.slow
def test_vacuum_parabola():
    v0, e = 205.0, np.radians(40.0)
    # Torque-free in vacuum, the axis keeps its direction while the path turns: no yaw limit.
    sol = _run(
        _aero(), v0=v0, elevation=e, duration=40.0, limit=3.0, twist=18.0, yaw_rate=(0.5, 1.0)
    )
    assert int(sol.result) == jf.RESULTS.code("successful")
    tof = 2 * v0 * np.sin(e) / G0
    np.testing.assert_allclose(float(sol.time_of_flight), tof, rtol=1e-9)
    np.testing.assert_allclose(float(sol.range), v0**2 * np.sin(2 * e) / G0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.max_height), (v0 * np.sin(e)) ** 2 / (2 * G0), rtol=1e-9)
    assert abs(float(sol.drift)) < 1e-9
    np.testing.assert_allclose(float(sol.impact_angle), e, rtol=1e-9)
    # Torque-free: the axis cones about the constant angular momentum, spin unchanged.
    p0 = 2 * np.pi * v0 / (18.0 * VEHICLE["diameter"])
    np.testing.assert_allclose(np.asarray(sol.roll_rate), p0, rtol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("wind", [(0.0, 0.0, 0.0), (-3.0, 0.0, 5.0)])
def test_drag_only_equals_point_mass(wind):
    """Drag only, zero yaw: the 6-DOF is the point mass (its yaw does not act), calm or in
    a constant head- and crosswind."""
    cd = np.array([0.124, 0.124, 0.35, 0.276])
    aero = jf.SixDofAerodynamics(
        **{n: jf.MachTable(MACH, cd if n == "CD" else np.zeros(4)) for n in NAMES}
    )
    v0, e, duration = 205.0, np.radians(45.0), 40.0
    config = jf.SixDofConfiguration(vehicle=jf.Vehicle(**VEHICLE), aero=aero, wind=wind)
    ts = jnp.linspace(0.0, duration, N_SAVE)
    sol = jf.simulate(
        jf.SixDof(),
        config,
        jf.SixDofLaunch(muzzle_velocity=v0, elevation=e),
        duration=duration,
        ts=ts,
        aoa_limit=3.0,
        **TIGHT,
    )
    pm = jf.simulate(
        jf.PointMass(),
        jf.PointMassConfiguration(
            vehicle=jf.Vehicle(**VEHICLE), drag=jf.MachTable(MACH, cd), wind=wind
        ),
        jf.LaunchState(muzzle_velocity=v0, elevation=e),
        duration=duration,
        ts=ts,
        **TIGHT,
    )
    assert int(sol.result) == int(pm.result) == jf.RESULTS.code("successful")
    for key in ("range", "time_of_flight", "max_height", "impact_speed"):
        np.testing.assert_allclose(float(getattr(sol, key)), float(getattr(pm, key)), rtol=1e-8)
    np.testing.assert_allclose(float(sol.drift), float(pm.drift), rtol=1e-8, atol=1e-9)
    assert (float(sol.drift) > 10.0) == (wind[2] > 0)


def test_twist_direction_sets_drift_side():
    """Right-hand twist drifts right, left-hand left; the two are mirror images."""
    aero = _aero(**SHELL)
    right = _run(aero, twist=18.0, yaw_rate=(0.0, 1.44))
    left = _run(aero, twist=-18.0, yaw_rate=(0.0, 1.44))
    assert int(right.result) == int(left.result) == jf.RESULTS.code("successful")
    assert float(right.drift) > 0.5 and float(left.drift) < -0.5
    np.testing.assert_allclose(float(left.drift), -float(right.drift), rtol=1e-7)
    np.testing.assert_allclose(float(left.range), float(right.range), rtol=1e-10)
    # The shell is spin-stabilised and the yaw stays small.
    assert float(right.max_total_aoa_deg) < 5.0


def test_bad_launch_input():
    with pytest.raises(ValueError, match="elevation"):
        jf.SixDofLaunch(muzzle_velocity=200.0, elevation=2.0)
    with pytest.raises(ValueError, match="not both"):
        jf.SixDofLaunch(muzzle_velocity=200.0, elevation=0.5, twist=18.0, roll_rate=100.0)
    with pytest.raises(ValueError, match="calibers per turn"):
        jf.SixDofLaunch(muzzle_velocity=200.0, elevation=0.5, twist=0.05)


def test_max_duration_flagged():
    sol = _run(_aero(), elevation=np.radians(40.0), duration=5.0)
    assert int(sol.result) == jf.RESULTS.code("max_duration")


def _six_dof_and_coupled(scale):
    """Total angle of attack (as sin α_t) and roll rate of the 6-DOF and of `coupled` for
    one small-yaw launch scaled by `scale`: drag and gravity off, constant density."""
    speed, rho, sound = 300.0, 1.0, 340.0
    coef = dict(CLa=1.9, Cma=3.6, Cmq=-6.0, Cmpa=0.4, Clp=-0.018)
    vehicle = jf.Vehicle(**VEHICLE)
    atm = jf.ExponentialAtmosphere(sea_level_density=rho, scale_height=1e15, sound_speed=sound)
    config = jf.SixDofConfiguration(
        vehicle=vehicle, aero=jf.SixDofAerodynamics(**coef), atmosphere=atm, gravity=1e-300
    )
    p0, path = 1200.0, 0.05
    yaw, rate = (0.004 * scale, 0.008 * scale), (0.3 * scale, -0.2 * scale)
    ts = jnp.linspace(0.0, 2.0, 401)
    six = jf.simulate(
        jf.SixDof(),
        config,
        jf.SixDofLaunch(
            muzzle_velocity=speed, elevation=path, roll_rate=p0, yaw=yaw, yaw_rate=rate
        ),
        duration=2.0,
        ts=ts,
        **TIGHT,
    )
    flight = jf.FlightCondition(speed=speed, density=rho, sound_speed=sound)
    aero = jf.Aerodynamics(
        CNa=coef["CLa"], Cma=coef["Cma"], Cmq=coef["Cmq"], Cmpa=coef["Cmpa"], Clp=coef["Clp"]
    )
    # Murphy's ξ = (v + iw)/V uses the body's lateral velocity along body axes right and
    # down: Re ξ is the nose's offset to the LEFT of the velocity, Im ξ its offset up.
    x_hat = np.array([1.0, np.tan(yaw[1]), np.tan(yaw[0])])
    x_hat /= np.linalg.norm(x_hat)
    xi0 = -x_hat[2] + 1j * x_hat[1]
    # dξ/dt = axis rate − turn rate of the velocity, which lift turns towards the axis.
    turn = rho * vehicle.area * speed * coef["CLa"] / (2 * VEHICLE["mass"])
    xi_rate = -rate[0] + 1j * rate[1] - turn * xi0
    cpl = jf.simulate(
        jf.CoupledYawRoll(),
        jf.Configuration(vehicle=vehicle, flight=flight, aero=aero),
        jf.DirectInitialState(xi=xi0, xi_rate=xi_rate, roll_rate=p0),
        duration=2.0,
        ts=ts,
        **TIGHT,
    )
    return (
        np.sin(np.asarray(six.total_aoa)),
        np.abs(np.asarray(cpl.xi)),
        np.asarray(six.roll_rate),
        np.asarray(cpl.roll_rate),
    )


@pytest.mark.slow
def test_small_yaw_matches_coupled_model():
    """The 6-DOF's total angle of attack follows the yaw–roll `coupled` model of the same
    vehicle to 1e-6 rad over 2 s at ≈ 0.26° of yaw, and the difference is the cubic
    geometry the linear model drops: it falls 8× when the yaw is halved."""
    six, cpl, p_six, p_cpl = _six_dof_and_coupled(0.5)
    assert six.max() > 4e-3
    err = np.abs(six - cpl).max()
    assert err < 1e-6
    np.testing.assert_allclose(p_six, p_cpl, rtol=1e-9)
    six_h, cpl_h, _, _ = _six_dof_and_coupled(0.25)
    assert 6.0 < err / np.abs(six_h - cpl_h).max() < 10.0


@pytest.mark.slow
def test_range_gradients_match_central_differences():
    """∂range/∂(muzzle velocity, elevation, I_x, a C_D table value) and ∂drift/∂I_x,
    through the impact event."""

    def shot(v0, elevation, ix, cd05):
        values = dict(SHELL)
        aero = _aero(**values)
        aero = eqx.tree_at(lambda a: a.CD.values, aero, aero.CD.values.at[1].set(cd05))
        vehicle = dict(VEHICLE, Ix=ix)
        sol = _run(aero, v0=v0, elevation=elevation, vehicle=vehicle, twist=18.0)
        return jnp.stack([sol.range, sol.drift])

    x0 = (205.0, np.radians(10.0), VEHICLE["Ix"], SHELL["CD"])
    jac = jax.jacrev(shot, argnums=(0, 1, 2, 3))(*x0)
    for i, step in enumerate((1e-3, 1e-5, 1e-7, 1e-5)):
        up, down = list(x0), list(x0)
        up[i] += step
        down[i] -= step
        fd = (np.asarray(shot(*up)) - np.asarray(shot(*down))) / (2 * step)
        exact = np.asarray(jac[i])
        assert abs(exact[0]) > 0
        np.testing.assert_allclose(exact[0], fd[0], rtol=1e-5)
        if i == 2:
            np.testing.assert_allclose(exact[1], fd[1], rtol=1e-5)


@pytest.mark.slow
def test_vmap_matches_loop():
    """A batch of shots under `vmap` (events and all) gives each shot's own run."""
    aero = _aero(**SHELL)
    v0 = jnp.array([190.0, 205.0, 220.0])
    elevation = jnp.radians(jnp.array([8.0, 10.0, 14.0]))

    def shot(v, e):
        return _run(aero, v0=v, elevation=e, twist=18.0, yaw_rate=(0.0, 1.44))

    batch = eqx.filter_vmap(shot)(v0, elevation)
    for i in range(3):
        one = shot(float(v0[i]), float(elevation[i]))
        for key in ("range", "drift", "time_of_flight", "max_total_aoa_deg"):
            np.testing.assert_allclose(
                float(getattr(batch, key)[i]), float(getattr(one, key)), rtol=1e-9
            )


CASES = Path(jf.__file__).parent / "cases"


@pytest.fixture(scope="session")
def mccoy_308():
    """McCoy Ex. 9.1 flown from the shipped case: (solution, range in yd, yaw in deg)."""
    sol = jf.load_case(CASES / "mccoy_308_6dof.toml").simulate()
    valid = np.asarray(sol.valid)
    yards = np.asarray(sol.position[:, 0])[valid] / 0.9144
    return sol, yards, np.degrees(np.asarray(sol.total_aoa))[valid]


@pytest.mark.slow
def test_mccoy_308_yaw_history(mccoy_308):
    """Ex. 9.1: first maximum yaw ≈ 2.0°, ≈ 1.75° at 180–200 yd, ≈ 2.2° at 580–600 yd."""
    sol, yards, yaw = mccoy_308
    assert int(sol.result) == jf.RESULTS.code("successful") and yards[-1] > 1000.0
    first = np.argmax((yaw[1:-1] > yaw[:-2]) & (yaw[1:-1] >= yaw[2:])) + 1
    assert yards[first] < 10.0
    np.testing.assert_allclose(yaw[first], 2.0, atol=0.1)
    np.testing.assert_allclose(yaw[(yards >= 180) & (yards <= 200)].max(), 1.75, atol=0.1)
    np.testing.assert_allclose(yaw[(yards >= 580) & (yards <= 600)].max(), 2.2, atol=0.15)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="with the shipped coefficients the yaw reaches about 5.3 deg at 880-1000 yd "
    "(transonic); McCoy reports it never above 5 deg",
)
def test_mccoy_308_yaw_stays_below_5_deg(mccoy_308):
    _, yards, yaw = mccoy_308
    assert yaw[yards <= 1000.0].max() < 5.0


# McCoy Ex. 9.2, 1/18 twist: (muzzle velocity m/s, QE deg, muzzle yaw rate rad/s,
# published range m, time of flight s, summit m).
M1_RUNS = [
    (205.0, 45.0, 1.44, 3760.0, 28.5, 1000.0),
    (205.0, 70.0, 1.47, 2320.0, 38.5, 1750.0),
    (493.0, 45.0, 3.61, 11500.0, 52.5, 3460.0),
    (493.0, 70.0, 3.64, 7300.0, 70.5, 6000.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("v0, qe, rate, published_range, published_tof, summit", M1_RUNS)
def test_mccoy_105mm_ranges(v0, qe, rate, published_range, published_tof, summit):
    """Ex. 9.2: published ranges, times of flight and summits within 3 %, first maximum
    yaw 3.0°, drift to the right (right-hand twist)."""
    case = jf.load_case(CASES / "m1_105mm.toml")
    shot = jf.SixDofLaunch(
        muzzle_velocity=v0, elevation=np.radians(qe), twist=18.0, yaw_rate=(0.0, rate)
    )
    sol = jf.simulate(
        case.model(), case.config, shot, duration=150.0, save_every=0.01, rtol=1e-8, atol=1e-8
    )
    assert int(sol.result) == jf.RESULTS.code("successful")
    np.testing.assert_allclose(float(sol.range), published_range, rtol=0.03)
    np.testing.assert_allclose(float(sol.time_of_flight), published_tof, rtol=0.03)
    np.testing.assert_allclose(float(sol.max_height), summit, rtol=0.03)
    assert float(sol.drift) > 0
    yaw = np.degrees(np.asarray(sol.total_aoa))
    first = np.argmax((yaw[1:-1] > yaw[:-2]) & (yaw[1:-1] >= yaw[2:])) + 1
    np.testing.assert_allclose(yaw[first], 3.0, atol=0.15)


def test_mccoy_105mm_gyroscopic_stability():
    """s_g0 = P²/(4M) of the shipped 105 mm case at the charge 1 muzzle: McCoy's 3.1,
    from the raw case values (ISA sea level ρ = 1.225 kg/m³, a = 340.294 m/s)."""
    raw = tomllib.loads((CASES / "m1_105mm.toml").read_text())
    veh, cma = raw["vehicle"], raw["aero"]["Cma"]
    v0, d = 205.0, veh["diameter"]
    p_bar = 2 * np.pi / raw["launch"]["twist"]  # p d/V at the muzzle
    big_p = veh["Ix"] / veh["Iy"] * p_bar
    big_m = 1.225 * np.pi * d**2 / 4 * d**3 * np.interp(v0 / 340.294, cma["mach"], cma["values"])
    big_m /= 2 * veh["Iy"]
    np.testing.assert_allclose(big_p**2 / (4 * big_m), 3.1, atol=0.05)


@pytest.mark.slow
def test_simulate_cli_json_summary(capsys):
    from jaxflight._cli import main

    assert main(["simulate", str(CASES / "m1_105mm.toml"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["model"] == "six_dof" and info["result"] == "successful"
    keys = ("range", "drift", "time_of_flight", "max_height", "impact_speed", "impact_angle")
    for key in (*keys, "max_total_aoa_deg"):
        assert np.isfinite(info[key])
    # McCoy Ex. 9.2, charge 7 at 45 deg: about 11 500 m, summit 3460 m; drift to the right.
    np.testing.assert_allclose(info["range"], 11500.0, rtol=0.03)
    np.testing.assert_allclose(info["max_height"], 3460.0, rtol=0.03)
    assert info["drift"] > 0
    # The plain-text summary lists the same keys.
    assert main(["simulate", str(CASES / "m1_105mm.toml")]) == 0
    text = capsys.readouterr().out
    assert all(f"\n{key}" in text for key in (*keys, "max_total_aoa_deg"))


def test_optional_terms_are_skipped_only_when_zero():
    # `parameters()` names the optional terms (Maple–Synge, c.g. offset, trim) that a
    # configuration may need. Skipping the zero ones changes nothing; a traced (dispersed)
    # c.g. offset keeps its term and moves the moment as a concrete one does.
    model = jf.SixDof()
    base = jf.SixDofConfiguration(vehicle=jf.Vehicle(**VEHICLE), aero=_aero(**SHELL))
    p = model.parameters(base)
    assert p.terms == frozenset()
    # `simulate` builds the parameters in one program (its numbers traced there): the
    # record still comes from the configuration as given.
    from jaxflight._jit import model_parameters

    assert model_parameters(model, base).terms == frozenset()
    with_offset = eqx.tree_at(lambda k: k.cg_offset, base, 2e-3)
    assert model_parameters(model, with_offset).terms == frozenset({"cg_offset"})
    shot = jf.SixDofLaunch(
        muzzle_velocity=300.0, elevation=0.3, twist=20.0, yaw=(0.02, 0.05), yaw_rate=(1.0, 2.0)
    )
    y = model.init(p, shot)
    every = dataclasses.replace(p, terms=frozenset(("maple_synge", "cg_offset", "trim")))
    # Under jit the leaves are traced, so the zero terms are computed unless skipped.
    skipped = jax.jit(jf.six_dof_rhs)(0.0, y, p)
    computed = jax.jit(jf.six_dof_rhs)(0.0, y, every)
    np.testing.assert_array_equal(np.asarray(skipped), np.asarray(computed))

    def rhs(c):
        q = model.parameters(eqx.tree_at(lambda k: k.cg_offset, base, c))
        assert "cg_offset" in q.terms  # traced: possibly nonzero
        return jf.six_dof_rhs(0.0, y, q)

    out = np.asarray(jax.vmap(rhs)(jnp.array([0.0, 2e-3])))
    np.testing.assert_allclose(out[0], np.asarray(skipped), rtol=1e-14, atol=1e-12)
    offset = model.parameters(eqx.tree_at(lambda k: k.cg_offset, base, 2e-3))
    assert offset.terms == frozenset({"cg_offset"})
    np.testing.assert_allclose(out[1], np.asarray(jf.six_dof_rhs(0.0, y, offset)), rtol=1e-14)
    assert np.max(np.abs(out[1, 9:12] - out[0, 9:12])) > 1e-3 * np.max(np.abs(out[0, 9:12]))

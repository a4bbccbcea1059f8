"""The shared trajectory environment: ISA 1976 deviations, wind profiles, inverse-square
gravity and the Coriolis acceleration, against closed forms and scipy references written
here from the raw inputs; the `[atmosphere]` and `[launch]` case keys and their errors.

Every trajectory run is a point mass on the shipped 105 mm drag table's Mach grid (flat or
zero values) with one save grid, so runs of one environment structure share a compilation.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxflight as jf

G0 = 9.80665
R_GAS = 8314.32 / 28.9644
TIGHT = dict(rtol=1e-12, atol=1e-12)
VEHICLE = dict(diameter=0.1048, mass=14.97, Ix=0.02326, Iy=0.23118)
MACH = np.array([0.0, 0.875, 0.925, 0.99, 1.085, 2.5])
CD = np.array([0.124, 0.124, 0.15, 0.35, 0.415, 0.276])
V0, ELEVATION, DURATION = 205.0, np.radians(45.0), 40.0
TS = np.linspace(0.0, DURATION, 201)
OMEGA = 7.292115e-5


def _run(cd=CD, **env):
    config = jf.PointMassConfiguration(
        vehicle=jf.Vehicle(**VEHICLE), drag=jf.MachTable(MACH, cd), **env
    )
    launch = jf.LaunchState(muzzle_velocity=V0, elevation=ELEVATION)
    return jf.simulate(jf.PointMass(), config, launch, duration=DURATION, ts=TS, **TIGHT)


# --- ISA 1976 with deviations -------------------------------------------------------------

# Standard temperature at the geopotential layer bases (K) and the bases (m'), NOAA-S/T
# 76-1562 Table 4.
H_BASE = [0.0, 11000.0, 20000.0, 32000.0, 47000.0]
T_BASE = [288.15, 216.65, 216.65, 228.65, 270.65]


def _reference_air(h, dt, p0):
    """Density and speed of sound at geometric altitude h (m), by integrating the
    hydrostatic equation dp/dH = −g₀ p/(R T) with T = T_1976(H) + ΔT from p₀."""
    big_h = 6356766.0 * h / (6356766.0 + h)

    def temperature(x):
        return np.interp(x, H_BASE, T_BASE) + dt

    sol = solve_ivp(
        lambda x, lnp: [-G0 / (R_GAS * temperature(x))],
        (0.0, big_h),
        [np.log(p0)],
        rtol=1e-12,
        atol=1e-12,
        max_step=500.0,
    )
    t = temperature(big_h)
    return np.exp(sol.y[0, -1]) / (R_GAS * t), np.sqrt(1.4 * R_GAS * t)


@pytest.mark.parametrize("dt, p0", [(0.0, 101325.0), (15.0, 99000.0), (-20.0, 102500.0)])
def test_isa_deviations_against_hydrostatics(dt, p0):
    atm = jf.ISA1976Deviations(temperature_offset=dt, sea_level_pressure=p0)
    heights = np.array([0.0, 3000.0, 10500.0, 15000.0, 25000.0, 40000.0])
    rho = np.asarray(atm.density(heights))
    sound = np.asarray(atm.speed_of_sound(heights))
    for i, h in enumerate(heights):
        ref_rho, ref_a = _reference_air(h, dt, p0)
        np.testing.assert_allclose(rho[i], ref_rho, rtol=1e-9, err_msg=f"{h} m")
        np.testing.assert_allclose(sound[i], ref_a, rtol=1e-12, err_msg=f"{h} m")
    if dt == 0.0:
        np.testing.assert_allclose(rho, np.asarray(jf.ISA1976().density(heights)), rtol=1e-12)


def test_isa_deviation_bad_input():
    with pytest.raises(ValueError, match="temperature_offset"):
        jf.ISA1976Deviations(temperature_offset=-300.0)
    with pytest.raises(ValueError, match="sea_level_pressure"):
        jf.ISA1976Deviations(sea_level_pressure=-1.0)


# --- Wind profile ---------------------------------------------------------------------------

PROFILE = dict(altitude=[0.0, 400.0, 1500.0], downrange=[-2.0, -5.0, 1.0], cross=[1.0, 4.0, 9.0])


def test_wind_profile_interpolates_and_holds():
    w = jf.WindProfile(**PROFILE)
    h = np.array([-50.0, 0.0, 200.0, 950.0, 1500.0, 3000.0])
    got = np.asarray(w(h))
    np.testing.assert_allclose(got[:, 0], np.interp(h, PROFILE["altitude"], PROFILE["downrange"]))
    np.testing.assert_allclose(got[:, 2], np.interp(h, PROFILE["altitude"], PROFILE["cross"]))
    assert np.all(got[:, 1] == 0.0)
    np.testing.assert_allclose(got[2], [-3.5, 0.0, 2.5])


def test_wind_profile_bad_input():
    with pytest.raises(ValueError, match="strictly increasing"):
        jf.WindProfile(altitude=[0.0, 500.0, 300.0], downrange=[0, 0, 0], cross=[0, 0, 0])
    with pytest.raises(ValueError, match="strictly increasing"):
        jf.WindProfile(altitude=[0.0, 500.0, 500.0], downrange=[0, 0, 0], cross=[0, 0, 0])
    with pytest.raises(ValueError, match="one length"):
        jf.WindProfile(altitude=[0.0, 500.0], downrange=[0, 0, 0], cross=[0, 0])


def _isa_troposphere(h):
    r0, lapse, t0, p0 = 6356766.0, -0.0065, 288.15, 101325.0
    big_h = r0 * h / (r0 + h)
    temp = t0 + lapse * big_h
    pressure = p0 * (temp / t0) ** (-G0 / (R_GAS * lapse))
    return pressure / (R_GAS * temp), np.sqrt(1.4 * R_GAS * temp)


def test_point_mass_in_wind_profile_against_scipy():
    """Drag in a height-varying wind: the point mass against solve_ivp of the same
    equations written here (np.interp of the wind table at the local altitude)."""
    sol = _run(wind=jf.WindProfile(**PROFILE))
    area = np.pi * VEHICLE["diameter"] ** 2 / 4

    def rhs(t, y):
        rho, a = _isa_troposphere(y[1])
        w = [
            np.interp(y[1], PROFILE["altitude"], PROFILE["downrange"]),
            0.0,
            np.interp(y[1], PROFILE["altitude"], PROFILE["cross"]),
        ]
        air = y[3:] - w
        speed = np.linalg.norm(air)
        acc = -rho * area / (2 * VEHICLE["mass"]) * np.interp(speed / a, MACH, CD) * speed * air
        acc[1] -= G0
        return np.concatenate([y[3:], acc])

    def ground(t, y):
        return y[1] if t > 1.0 else 1.0

    ground.terminal, ground.direction = True, -1
    y0 = [0, 0, 0, V0 * np.cos(ELEVATION), V0 * np.sin(ELEVATION), 0]
    ref = solve_ivp(rhs, (0, DURATION), y0, method="DOP853", rtol=1e-13, atol=1e-10, events=ground)
    hit = ref.y_events[0][0]
    assert int(sol.result) == jf.RESULTS.code("successful")
    np.testing.assert_allclose(float(sol.range), hit[0], rtol=1e-8)
    np.testing.assert_allclose(float(sol.drift), hit[2], rtol=1e-7)
    assert float(sol.drift) > 5.0


# --- Gravity varying with height ------------------------------------------------------------


@pytest.mark.slow
def test_inverse_square_gravity_conserves_energy():
    """Vacuum with g(h) = g₀ (R/(R+h))²: |v|²/2 − g₀R²/(R+h) is constant along the path,
    and the shell flies farther than under constant gravity."""
    r, h0 = 6356766.0, 1000.0
    sol = _run(cd=np.zeros_like(CD), gravity_model="inverse_square", altitude=h0)
    flat = _run(cd=np.zeros_like(CD), altitude=h0)
    valid = np.asarray(sol.valid)
    v2 = np.sum(np.asarray(sol.velocity) ** 2, axis=1)[valid]
    energy = v2 / 2 - G0 * r**2 / (r + h0 + np.asarray(sol.position[:, 1])[valid])
    assert np.ptp(energy) < 1e-9 * V0**2
    # Constant-gravity energy is not conserved with the varying field (the test can fail).
    v2_flat = np.sum(np.asarray(flat.velocity) ** 2, axis=1)[np.asarray(flat.valid)]
    e_flat = v2_flat / 2 - G0 * r**2 / (r + h0 + np.asarray(flat.position[:, 1])[flat.valid])
    assert np.ptp(e_flat) > 1e-5 * V0**2
    assert float(sol.range) > float(flat.range)
    g_muzzle = G0 * (r / (r + h0)) ** 2
    np.testing.assert_allclose(
        float(sol.range), V0**2 * np.sin(2 * ELEVATION) / g_muzzle, rtol=2e-3
    )


# --- Coriolis -------------------------------------------------------------------------------


def _vacuum_coriolis(latitude, azimuth):
    """First-order (in Ω) vacuum corrections to range and drift, derived here.

    With u(t) = (u_x, u_y − g t, 0) and δr̈ = −2 Ω × u, δr(T) = −2 Ω × R with
    R = ∬u = (u_x T²/2, u_y T²/6, 0) at T = 2u_y/g; the impact moves by δT = −δy/(−u_y),
    so  ΔX = 2 Ω_z T² (u_y/6 − u_x²/(2 u_y)),  ΔZ = T² (Ω_y u_x − Ω_x u_y/3),
    with Ω = Ω_E (cos L cos A, sin L, −cos L sin A) (x downrange at azimuth A from north,
    y up, z right). This is the classical vacuum form of the Coriolis corrections
    (McCoy, Modern Exterior Ballistics, ch. 9–10, treat the same effect); its relative
    error is O(Ω T) ≈ 2e-3 here.
    """
    ux, uy = V0 * np.cos(ELEVATION), V0 * np.sin(ELEVATION)
    t = 2 * uy / G0
    ox = OMEGA * np.cos(latitude) * np.cos(azimuth)
    oy = OMEGA * np.sin(latitude)
    oz = -OMEGA * np.cos(latitude) * np.sin(azimuth)
    return 2 * oz * t**2 * (uy / 6 - ux**2 / (2 * uy)), t**2 * (oy * ux - ox * uy / 3)


@pytest.mark.parametrize(
    "latitude, azimuth", [(np.radians(45.0), np.pi / 2), (np.radians(-30.0), np.radians(200.0))]
)
def test_coriolis_vacuum_corrections(latitude, azimuth):
    zero = np.zeros_like(CD)
    sol = _run(cd=zero, coriolis=jf.Coriolis(latitude=latitude, azimuth=azimuth))
    dx, dz = _vacuum_coriolis(latitude, azimuth)
    range0 = V0**2 * np.sin(2 * ELEVATION) / G0
    assert abs(dx) > 1.0 and abs(dz) > 1.0
    np.testing.assert_allclose(float(sol.range) - range0, dx, rtol=1e-2)
    np.testing.assert_allclose(float(sol.drift), dz, rtol=1e-2)


def test_numpy_scalars_share_the_program_of_python_floats():
    # np.radians returns np.float64, a float subclass but strongly typed in JAX: taken as the
    # Python number, it must not compile a second program (it did: a weak-type mismatch).
    import jax.monitoring

    zero = np.zeros_like(CD)
    first = _run(cd=zero, coriolis=jf.Coriolis(latitude=0.7, azimuth=1.2))
    traces = []

    def listen(event, duration, **kwargs):
        if event == "/jax/core/compile/jaxpr_trace_duration":
            traces.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        again = _run(
            cd=zero, coriolis=jf.Coriolis(latitude=np.float64(0.7), azimuth=np.float64(1.2))
        )
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert traces == []
    assert float(again.range) == float(first.range)


def test_coriolis_bad_latitude():
    with pytest.raises(ValueError, match="latitude"):
        jf.Coriolis(latitude=2.0)


# --- Case keys ------------------------------------------------------------------------------

CASE = """
[vehicle]
diameter = 0.1048
mass = 14.97
Ix = 0.02326
Iy = 0.23118
[launch]
muzzle_velocity = 205.0
elevation_mil = 800.0
gravity_model = "inverse_square"
coriolis = {latitude = 0.7, azimuth = 1.2}
[atmosphere]
temperature_offset = 10.0
sea_level_pressure = 100000.0
wind = {altitude = [0.0, 400.0, 1500.0], downrange = [-2.0, -5.0, 1.0], cross = [1.0, 4.0, 9.0]}
[aero]
CD = 0.124
[run]
model = "point_mass"
"""


def test_case_environment_keys():
    config = jf.parse_case(CASE).config
    assert config.gravity_model == "inverse_square"
    assert float(config.coriolis.latitude) == 0.7 and float(config.coriolis.azimuth) == 1.2
    assert isinstance(config.atmosphere, jf.ISA1976Deviations)
    assert float(config.atmosphere.temperature_offset) == 10.0
    np.testing.assert_allclose(np.asarray(config.wind.cross), [1.0, 4.0, 9.0])


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("altitude = [0.0, 400.0, 1500.0]", "altitude = [0.0, 1500.0, 400.0]", "increasing"),
        ("cross = [1.0, 4.0, 9.0]", "cross = [1.0, 4.0]", "one length"),
        ('gravity_model = "inverse_square"', 'gravity_model = "round"', "gravity_model"),
        ("latitude = 0.7", "latitude = 1.7", "latitude"),
        ("temperature_offset = 10.0", "temperature = 10.0", "temperature"),
        ("[atmosphere]", "[atmosphere]\nhumidity = 0.5", "humidity"),
        ("elevation_mil = 800.0", "elevation_mil = 800.0\nwind = [1.0, 0.0, 0.0]", "not both"),
    ],
)
def test_case_environment_errors(old, new, match):
    assert old in CASE
    with pytest.raises(ValueError, match=match):
        jf.parse_case(CASE.replace(old, new, 1))


def test_atmosphere_table_needs_a_trajectory_case():
    case = jf.table1_text() + "\n[atmosphere]\ntemperature_offset = 5.0\n"
    with pytest.raises(ValueError, match="atmosphere"):
        jf.parse_case(case)


@pytest.mark.slow
def test_one_environment_for_the_three_models():
    """Drag only, every environment option on (ISA deviations, wind profile, inverse-square
    gravity, Coriolis): the 6-DOF and the modified point mass fly the point mass's
    trajectory (1e-8), so the three share one environment."""
    env = dict(
        atmosphere=jf.ISA1976Deviations(temperature_offset=12.0, sea_level_pressure=100500.0),
        wind=jf.WindProfile(**PROFILE),
        gravity_model="inverse_square",
        coriolis=jf.Coriolis(latitude=np.radians(50.0), azimuth=np.radians(60.0)),
        altitude=300.0,
    )
    pm = _run(**env)
    table = jf.MachTable(MACH, CD)
    zero = jf.MachTable(MACH, np.zeros_like(CD))
    repose = jf.MachTable(MACH, np.full_like(CD, 3.55))
    vehicle = jf.Vehicle(**VEHICLE)
    launch = jf.SixDofLaunch(muzzle_velocity=V0, elevation=ELEVATION, twist=18.0)
    for model, cma in ((jf.SixDof(), zero), (jf.ModifiedPointMass(), repose)):
        aero = jf.SixDofAerodynamics(CD=table, CLa=zero, Cma=cma)
        config = jf.SixDofConfiguration(vehicle=vehicle, aero=aero, **env)
        sol = jf.simulate(model, config, launch, duration=DURATION, ts=TS, aoa_limit=3.0, **TIGHT)
        assert int(sol.result) == jf.RESULTS.code("successful")
        for key in ("range", "drift", "time_of_flight", "max_height", "impact_speed"):
            np.testing.assert_allclose(
                float(getattr(sol, key)), float(getattr(pm, key)), rtol=1e-8, err_msg=key
            )
    # The options act: without them the point mass lands elsewhere.
    plain = _run()
    assert abs(float(plain.range) - float(pm.range)) > 10.0
    assert abs(float(plain.drift) - float(pm.drift)) > 1.0


@pytest.mark.slow
def test_environment_gradients_match_central_differences():
    """∂range/∂ΔT, ∂drift/∂(a wind-profile value) and ∂drift/∂latitude through the impact
    event, against central differences (1e-5)."""
    import jax

    def shot(dt, cross1, latitude):
        profile = dict(PROFILE, cross=jax.numpy.asarray(PROFILE["cross"]).at[1].set(cross1))
        sol = _run(
            atmosphere=jf.ISA1976Deviations(temperature_offset=dt),
            wind=jf.WindProfile(**profile),
            coriolis=jf.Coriolis(latitude=latitude, azimuth=1.0),
        )
        return jax.numpy.stack([sol.range, sol.drift])

    x0 = (10.0, PROFILE["cross"][1], 0.8)
    jac = jax.jacrev(shot, argnums=(0, 1, 2))(*x0)
    for i, (step, row) in enumerate(zip((1e-3, 1e-4, 1e-4), (0, 1, 1), strict=True)):
        up, down = list(x0), list(x0)
        up[i] += step
        down[i] -= step
        fd = (np.asarray(shot(*up)) - np.asarray(shot(*down))) / (2 * step)
        exact = np.asarray(jac[i])
        assert abs(exact[row]) > 1e-6
        np.testing.assert_allclose(exact[row], fd[row], rtol=1e-5)

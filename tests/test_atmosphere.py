"""ISA 1976 and exponential atmosphere against published values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

# U.S. Standard Atmosphere 1976, geometric altitude (m): (T K, p Pa, rho kg/m^3)
ISA_TABLE = [
    (0.0, 288.150, 101325.0, 1.2250),
    (6000.0, 249.187, 47217.6, 0.66011),
    (11000.0, 216.774, 22699.9, 0.36480),
    (20000.0, 216.650, 5529.3, 0.088910),
    (32000.0, 228.490, 889.06, 0.013555),
    (47350.1, 270.650, 110.91, 0.0014275),  # 47 km geopotential: stratopause base
    (80000.0, 198.639, 1.0524, 1.8458e-5),
]


@pytest.mark.parametrize("h,temp,pres,rho", ISA_TABLE)
def test_isa1976_table(h, temp, pres, rho):
    atm = jf.ISA1976()
    assert float(atm.temperature(h)) == pytest.approx(temp, rel=2e-5)
    assert float(atm.pressure(h)) == pytest.approx(pres, rel=2e-4)
    assert float(atm.density(h)) == pytest.approx(rho, rel=2e-4)


def test_table1_flight_condition():
    # README assumption: 6000 m geometric, ISA 1976: rho = 0.66011, a = 316.45, V = 246.83.
    f = jf.FlightCondition.from_mach_altitude(0.78, 6000.0)
    assert float(f.density) == pytest.approx(0.66011, rel=1e-5)
    assert float(f.sound_speed) == pytest.approx(316.45, rel=1e-5)
    assert float(f.speed) == pytest.approx(246.83, rel=1e-5)


def test_isa_hydrostatic_gradient():
    # dp/dh = -rho g(h) with g = g0 (r0/(r0+h))^2: checks the layer formulas and autodiff.
    atm = jf.ISA1976()
    for h in (1000.0, 15000.0, 25000.0, 40000.0, 49000.0, 60000.0):
        r0, g0 = 6356766.0, 9.80665
        g = g0 * (r0 / (r0 + h)) ** 2
        dpdh = jax.grad(lambda x: atm.pressure(x))(jnp.asarray(h))
        assert float(dpdh) == pytest.approx(-float(atm.density(h)) * g, rel=1e-9)


def test_exponential_atmosphere():
    atm = jf.ExponentialAtmosphere(sea_level_density=1.2, scale_height=7000.0)
    assert float(atm.density(7000.0)) == pytest.approx(1.2 / np.e, rel=1e-12)
    with pytest.raises(ValueError, match="scale_height"):
        jf.ExponentialAtmosphere(scale_height=-1.0)


def test_altitude_out_of_range():
    with pytest.raises(ValueError, match="altitude"):
        jf.FlightCondition.from_mach_altitude(0.8, 120000.0)


@pytest.mark.parametrize(
    "atm",
    [
        jf.ISA1976(),
        jf.ISA1976Deviations(temperature_offset=15.0, sea_level_pressure=100000.0),
        jf.ExponentialAtmosphere(),
    ],
    ids=["isa", "isa_deviations", "exponential"],
)
def test_density_and_speed_of_sound_together_are_the_separate_values(atm):
    # The right-hand sides take both from one call (one layer walk): the same numbers.
    h = jnp.array([-1000.0, 0.0, 5000.0, 11000.0, 15000.0, 40000.0])
    rho, a = jax.jit(jax.vmap(atm.density_and_speed_of_sound))(h)
    np.testing.assert_array_equal(np.asarray(rho), np.asarray(jax.jit(atm.density)(h)))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(jax.jit(atm.speed_of_sound)(h)))
    # and the speed of sound is √(γ R T) of the standard (R = 8314.32/28.9644, γ = 1.4)
    if isinstance(atm, jf.ISA1976):
        t = np.asarray(atm.temperature(h))
        np.testing.assert_allclose(np.asarray(a), np.sqrt(1.4 * 8314.32 / 28.9644 * t), rtol=1e-14)

"""Atmosphere models: U.S. Standard Atmosphere 1976 and an exponential atmosphere."""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import check_positive
from ._jit import eager_jit

# U.S. Standard Atmosphere 1976 constants (NOAA-S/T 76-1562, Tables 1-4).
_G0 = 9.80665  # m/s^2
_R_STAR = 8314.32  # J/(kmol K)
_M0 = 28.9644  # kg/kmol
_R = _R_STAR / _M0  # J/(kg K), 287.0531...
_GAMMA = 1.4
_R_EARTH = 6356766.0  # m, effective earth radius for geopotential altitude
# Geopotential layer bases (m') and lapse rates (K/m') up to 84.852 km'.
_H_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0, 84852.0])
_LAPSE = np.array([-0.0065, 0.0, 0.0010, 0.0028, 0.0, -0.0028, -0.0020])


def _layer_bases():
    temps = [288.15]
    press = [101325.0]
    for i, lapse in enumerate(_LAPSE[:-1]):
        dh = _H_BASE[i + 1] - _H_BASE[i]
        t0, p0 = temps[-1], press[-1]
        if lapse == 0.0:
            t1 = t0
            p1 = p0 * np.exp(-_G0 * dh / (_R * t0))
        else:
            t1 = t0 + lapse * dh
            p1 = p0 * (t0 / t1) ** (_G0 / (_R * lapse))
        temps.append(t1)
        press.append(p1)
    return np.array(temps), np.array(press)


_T_BASE, _P_BASE = _layer_bases()


def _layer_state(big_h, t_base, p_base):
    """Temperature (K) and pressure (Pa) at geopotential altitude `big_h` (m') in its
    layer, from the layers' base temperatures and pressures: T = T_b + L (H − H_b) and
    p = p_b (T_b/T)^{g₀/(R L)} (gradient layer) or p_b exp(−g₀ (H − H_b)/(R T_b))
    (isothermal), written as one `exp` (a power costs an `exp` and a `log` anyway). The
    layer is found by comparison with all bases and the constants gathered, which is
    cheaper under `vmap` than a binary search."""
    bases = jnp.asarray(_H_BASE[1:-1])
    idx = jnp.clip(jnp.searchsorted(bases, big_h, side="right", method="compare_all"), 0, 6)
    hb = jnp.asarray(_H_BASE)[idx]
    tb = t_base[idx]
    pb = p_base[idx]
    lapse = jnp.asarray(_LAPSE)[idx]
    dh = big_h - hb
    temp = tb + lapse * dh
    iso = lapse == 0.0
    safe_lapse = jnp.where(iso, 1.0, lapse)
    exponent = jnp.where(iso, -_G0 * dh / (_R * tb), (_G0 / (_R * safe_lapse)) * jnp.log(tb / temp))
    return temp, pb * jnp.exp(exponent)


ISA_MAX_ALTITUDE = _R_EARTH * _H_BASE[-1] / (_R_EARTH - _H_BASE[-1])  # 86 km geometric


@eager_jit
def _geometric_state(altitude, t_base, p_base):
    """`_layer_state` at geometric altitude (m), clamped to [−5 km, 86 km]."""
    h = jnp.clip(jnp.asarray(altitude), -5000.0, ISA_MAX_ALTITUDE)
    return _layer_state(_R_EARTH * h / (_R_EARTH + h), t_base, p_base)


class AbstractAtmosphere(eqx.Module):
    """An atmosphere: density and speed of sound as functions of geometric altitude.

    `valid_altitudes`: the geometric altitudes (m) where the model is meant to hold, or
    `None` for a model without such a range (e.g. the exponential atmosphere); runs that
    leave it warn ([`jaxflight.PlausibilityWarning`][]).
    """

    valid_altitudes: ClassVar[tuple[float, float] | None] = None

    @abc.abstractmethod
    def density(self, altitude: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
        """Air density (kg/m³) at geometric altitude `altitude` (m)."""

    @abc.abstractmethod
    def speed_of_sound(self, altitude: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
        """Speed of sound (m/s) at geometric altitude `altitude` (m)."""

    def density_and_speed_of_sound(
        self, altitude: Float[ArrayLike, "*b"]
    ) -> tuple[Float[Array, "*b"], Float[Array, "*b"]]:
        """Density (kg/m³) and speed of sound (m/s) at geometric altitude `altitude` (m),
        for a right-hand side that needs both (a model may compute them together)."""
        return self.density(altitude), self.speed_of_sound(altitude)


class _ISA1976Layers(AbstractAtmosphere):
    """The U.S. Standard Atmosphere 1976's layer walk, shared by [`jaxflight.ISA1976`][]
    and [`jaxflight.ISA1976Deviations`][]: geometric altitude `h` → geopotential
    `H = r₀ h / (r₀ + h)` (`r₀ = 6 356 766 m`), temperature piecewise linear in `H` over
    the seven standard layers from the layer base temperatures and pressures of
    `_bases()`, pressure from the hydrostatic equation in each layer (NOAA-S/T 76-1562
    eqs. 33a, 33b), density `p/(R T)` with `R = 287.0531 J/(kg K)`, speed of sound
    `√(γ R T)`, `γ = 1.4`. Altitudes outside [−5 km, 86 km] are clamped (`check_altitude`
    rejects them before tracing)."""

    #: Geometric altitudes (m) where the standard is defined: 0 to 86 km (below 0 m the
    #: lowest layer is extrapolated).
    valid_altitudes: ClassVar[tuple[float, float] | None] = (0.0, float(ISA_MAX_ALTITUDE))

    @abc.abstractmethod
    def _bases(self) -> tuple[Float[Array, " 8"], Float[Array, " 8"]]:
        """Base temperatures (K) and pressures (Pa) of the layers."""

    def _state(self, altitude):
        return _geometric_state(altitude, *self._bases())

    def temperature(self, altitude: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
        """Kinetic temperature (K) at geometric altitude (m)."""
        return self._state(altitude)[0]

    def pressure(self, altitude: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
        """Static pressure (Pa) at geometric altitude (m)."""
        return self._state(altitude)[1]

    def density(self, altitude):
        temp, pressure = self._state(altitude)
        return pressure / (_R * temp)

    def speed_of_sound(self, altitude):
        return jnp.sqrt(_GAMMA * _R * self.temperature(altitude))

    def density_and_speed_of_sound(self, altitude):
        # One layer walk for both: the C kernels have no common-subexpression pass, and
        # the walk (a layer search, an `exp`, a `log`) is a tenth of a 6-DOF right-hand side.
        temp, pressure = self._state(altitude)
        return pressure / (_R * temp), jnp.sqrt(_GAMMA * _R * temp)


class ISA1976(_ISA1976Layers):
    """U.S. Standard Atmosphere 1976, 0–86 km geometric altitude.

    Geometric altitude `h` is converted to geopotential altitude
    `H = r₀ h / (r₀ + h)`, `r₀ = 6 356 766 m`; temperature is piecewise linear in `H`
    over the seven standard layers, pressure follows the hydrostatic equation in each
    layer and density the perfect-gas law with `R = 287.0531 J/(kg K)`, `γ = 1.4`.
    Differentiable in altitude. Altitudes outside [−5 km, 86 km] are clamped
    (`check_altitude` rejects them before tracing).
    """

    def _bases(self):
        return jnp.asarray(_T_BASE), jnp.asarray(_P_BASE)


class ExponentialAtmosphere(AbstractAtmosphere):
    """Isothermal exponential atmosphere `ρ = ρ₀ exp(−h/H)` (the re-entry paper's eq. 12 assumes it; it gives no value of H).

    **Arguments:**

    - `sea_level_density`: ρ₀, kg/m³ (default 1.225).
    - `scale_height`: H, m (default 7315 m, the value used in re-entry roll analyses).
    - `sound_speed`: constant speed of sound, m/s (default 295.07, ISA at 11–20 km).
    """

    sea_level_density: Float[ArrayLike, ""] = 1.225
    scale_height: Float[ArrayLike, ""] = 7315.0
    sound_speed: Float[ArrayLike, ""] = 295.07

    def __check_init__(self):
        check_positive("sea_level_density", self.sea_level_density, unit="kg/m^3")
        check_positive("scale_height", self.scale_height, unit="m")
        check_positive("sound_speed", self.sound_speed, unit="m/s")

    def density(self, altitude):
        return self.sea_level_density * jnp.exp(-jnp.asarray(altitude) / self.scale_height)

    def speed_of_sound(self, altitude):
        return jnp.broadcast_to(jnp.asarray(self.sound_speed), jnp.shape(altitude))


def check_altitude(atmosphere: AbstractAtmosphere, altitude) -> None:
    """Raise `ValueError` if a concrete altitude is outside the model's range."""
    from ._checks import check_finite, is_concrete

    check_finite("altitude", altitude)
    if isinstance(atmosphere, _ISA1976Layers) and is_concrete(altitude):
        a = np.asarray(altitude)
        if np.any(a < -5000.0) or np.any(a > ISA_MAX_ALTITUDE):
            raise ValueError(
                f"`altitude` = {a.tolist()!r} m is outside the ISA 1976 range "
                f"[-5000, {ISA_MAX_ALTITUDE:.0f}] m (geometric). Use ExponentialAtmosphere "
                "or give `speed` and `density` directly."
            )


class ISA1976Deviations(_ISA1976Layers):
    """U.S. Standard Atmosphere 1976 with a temperature offset and a sea-level pressure:
    the non-standard day of firing tables ("ISA + ΔT").

    **Arguments:**

    - `temperature_offset`: ΔT, K, added to the standard temperature at every altitude
      (default 0; > −150 K).
    - `sea_level_pressure`: p₀, Pa, the pressure at zero altitude (default 101 325).

    The temperature is `T(H) = T_1976(H) + ΔT` over the standard geopotential layers; the
    pressure follows the hydrostatic equation `dp/dH = −g₀ p / (R T)` with that temperature
    from `p₀` (in each layer the 1976 standard's closed forms with the shifted base
    temperatures, NOAA-S/T 76-1562 eqs. 33a, 33b); density `p/(R T)`, speed of sound
    `√(γ R T)`. With ΔT = 0 and p₀ = 101 325 Pa it is [`jaxflight.ISA1976`][]. Both
    arguments are differentiable. Altitudes outside [−5 km, 86 km] are clamped
    (`check_altitude` rejects them before tracing).
    """

    temperature_offset: Float[ArrayLike, ""] = 0.0
    sea_level_pressure: Float[ArrayLike, ""] = 101325.0

    def __check_init__(self):
        from ._checks import check_finite, is_concrete

        check_finite("temperature_offset", self.temperature_offset)
        check_positive("sea_level_pressure", self.sea_level_pressure, unit="Pa")
        if is_concrete(self.temperature_offset) and np.any(
            np.asarray(self.temperature_offset) <= -150.0
        ):
            raise ValueError(
                f"`temperature_offset` = {np.asarray(self.temperature_offset).tolist()!r} K "
                "would make the air colder than about 37 K; give the deviation from the "
                "standard temperature in K (e.g. 15 for a hot day)."
            )

    def _bases(self):
        # Base temperatures and pressures of the layers on this day.
        tb = jnp.asarray(_T_BASE) + jnp.asarray(self.temperature_offset, jnp.result_type(float))
        pbs = [jnp.asarray(self.sea_level_pressure, dtype=jnp.result_type(float))]
        for i, lapse in enumerate(_LAPSE[:-1]):
            dh = _H_BASE[i + 1] - _H_BASE[i]
            if lapse == 0.0:
                pbs.append(pbs[-1] * jnp.exp(-_G0 * dh / (_R * tb[i])))
            else:
                pbs.append(pbs[-1] * (tb[i] / tb[i + 1]) ** (_G0 / (_R * lapse)))
        return tb, jnp.stack(pbs)

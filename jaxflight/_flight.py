"""Flight condition: speed, density, speed of sound, flight-path turning rate."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import ArrayLike, Float

from ._atmosphere import ISA1976, AbstractAtmosphere, check_altitude
from ._checks import check_finite, check_positive


class FlightCondition(eqx.Module):
    """The (constant) flight condition of a yaw–roll run.

    **Arguments:**

    - `speed`: airspeed V, m/s.
    - `density`: air density ρ, kg/m³.
    - `sound_speed`: speed of sound a, m/s, or `None` when unknown (then Mach-dependent
      coefficients cannot be evaluated).
    - `path_angle_rate`: rate of turn of the velocity vector in the vertical plane,
      rad/s (positive turning up). Gravity gives `−g cos θ / V`; it forces the yaw of
      repose of the linear model. Default 0 (the cruciform paper omits gravity).

    Use [`jaxflight.FlightCondition.from_mach_altitude`][] to derive V, ρ, a from Mach
    number and altitude through an atmosphere model.
    """

    speed: Float[ArrayLike, ""]
    density: Float[ArrayLike, ""]
    sound_speed: Float[ArrayLike, ""] | None = None
    path_angle_rate: Float[ArrayLike, ""] = 0.0

    def __check_init__(self):
        check_positive("speed", self.speed, unit="m/s")
        check_positive("density", self.density, unit="kg/m^3")
        check_positive("sound_speed", self.sound_speed, unit="m/s")
        check_finite("path_angle_rate", self.path_angle_rate)

    @property
    def mach(self):
        """Mach number V/a."""
        if self.sound_speed is None:
            raise ValueError(
                "The Mach number is unknown: this FlightCondition has no `sound_speed`. "
                "Give `sound_speed`, or build it with `FlightCondition.from_mach_altitude`."
            )
        return jnp.asarray(self.speed) / self.sound_speed

    @classmethod
    def from_mach_altitude(
        cls,
        mach: Float[ArrayLike, ""],
        altitude: Float[ArrayLike, ""],
        atmosphere: AbstractAtmosphere = ISA1976(),
        path_angle_rate: Float[ArrayLike, ""] = 0.0,
    ) -> "FlightCondition":
        """Flight condition at Mach number `mach` and geometric altitude `altitude` (m).

        Density and speed of sound come from `atmosphere` (default ISA 1976).
        Differentiable in `mach` and `altitude`.
        """
        check_positive("mach", mach)
        check_altitude(atmosphere, altitude)
        a = atmosphere.speed_of_sound(altitude)
        return cls(
            speed=mach * a,
            density=atmosphere.density(altitude),
            sound_speed=a,
            path_angle_rate=path_angle_rate,
        )

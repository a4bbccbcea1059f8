"""The environment of a trajectory, shared by `point_mass`, `six_dof` and
`modified_point_mass`: air along the path, wind, gravity and the Coriolis acceleration.

Frame: flat earth, origin at the muzzle, `x` downrange, `y` up, `z` to the right; the
local altitude above sea level is `h = h₀ + y` (h₀ the muzzle altitude).

- Air: density and speed of sound of an [`jaxflight.AbstractAtmosphere`][] at `h`
  (default ISA 1976; [`jaxflight.ISA1976Deviations`][] for a temperature offset and a
  sea-level pressure).
- Wind: constant `(w_x, w_y, w_z)` or a [`jaxflight.WindProfile`][] of altitude →
  (downrange, cross) components, linearly interpolated (held beyond the table ends).
- Gravity: `g = (0, −g, 0)` (g ≥ 0; 0 turns it off, as for an entry), constant or `g(h) = g₀ (R/(R + h))²` (`gravity_model =
  "inverse_square"`, R = 6 356 766 m, the radius of the ISA 1976 geopotential).
- Coriolis ([`jaxflight.Coriolis`][]): `−2 Ω × u` with the earth's rotation
  `Ω = Ω_E (cos L cos A, sin L, −cos L sin A)` in the trajectory frame, L the latitude
  and A the azimuth of the x axis (clockwise from true north), u the ground-relative
  velocity (McCoy, *Modern Exterior Ballistics*, ch. 9). The centrifugal term is left in g.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from .._aerodynamics import as_real as _float
from .._atmosphere import AbstractAtmosphere, check_altitude
from .._checks import check_finite, is_concrete
from .._results import RESULTS
from .base import RawSolution

#: Standard gravity, m/s² (CGPM 1901).
STANDARD_GRAVITY = 9.80665
#: Sidereal rotation rate of the earth, rad/s.
EARTH_RATE = 7.292115e-5
#: Earth radius of the inverse-square gravity, m (the ISA 1976 geopotential radius).
EARTH_RADIUS = 6356766.0
GRAVITY_MODELS = ("constant", "inverse_square")


class Coriolis(eqx.Module):
    """The earth's rotation seen in the flat-earth trajectory frame.

    **Arguments:**

    - `latitude`: L, rad, in [−π/2, π/2] (north positive).
    - `azimuth`: A, rad: compass direction of the x (downrange) axis, clockwise from true
      north (0 north, π/2 east).
    - `rate`: Ω_E, rad/s (default the sidereal rate 7.292115e-5).

    The acceleration is `−2 Ω × u`, `Ω = Ω_E (cos L cos A, sin L, −cos L sin A)`
    (x downrange, y up, z right). All three are differentiable.
    """

    latitude: Float[ArrayLike, ""]
    azimuth: Float[ArrayLike, ""] = 0.0
    rate: Float[ArrayLike, ""] = EARTH_RATE

    def __check_init__(self):
        check_finite("azimuth", self.azimuth)
        check_finite("rate", self.rate)
        check_finite("latitude", self.latitude)
        if is_concrete(self.latitude) and np.any(np.abs(np.asarray(self.latitude)) > np.pi / 2):
            raise ValueError(
                f"`latitude` = {np.asarray(self.latitude).tolist()!r} rad is outside "
                "[−π/2, π/2]; give the latitude in rad (north positive)."
            )

    def omega(self) -> Float[Array, " 3"]:
        """Ω in the trajectory frame, rad/s."""
        lat, az = _float(self.latitude), _float(self.azimuth)
        return _float(self.rate) * jnp.stack(
            [jnp.cos(lat) * jnp.cos(az), jnp.sin(lat), -jnp.cos(lat) * jnp.sin(az)]
        )

    def acceleration(self, velocity: Float[Array, " 3"]) -> Float[Array, " 3"]:
        """`−2 Ω × u`, m/s², for the ground-relative velocity `u` (m/s)."""
        return -2.0 * jnp.cross(self.omega(), velocity)


class WindProfile(eqx.Module):
    """Wind as a function of altitude: linear interpolation in a table, held beyond its ends.

    **Arguments:**

    - `altitude`: geometric altitudes above sea level, m, strictly increasing, shape (n,).
    - `downrange`: wind component along +x (a tail wind), m/s, shape (n,).
    - `cross`: wind component along +z (blowing to the right), m/s, shape (n,).

    The vertical component is zero. The components are differentiable.
    """

    altitude: Float[Array, " n"]
    downrange: Float[Array, " n"]
    cross: Float[Array, " n"]

    def __init__(self, altitude, downrange, cross):
        self.altitude = _float(altitude)
        self.downrange = _float(downrange)
        self.cross = _float(cross)
        shapes = {np.shape(self.altitude), np.shape(self.downrange), np.shape(self.cross)}
        if self.altitude.ndim != 1 or len(shapes) != 1 or self.altitude.shape[0] < 1:
            raise ValueError(
                "WindProfile needs 1-D `altitude`, `downrange` and `cross` of one length, got "
                f"shapes {np.shape(self.altitude)}, {np.shape(self.downrange)}, "
                f"{np.shape(self.cross)}."
            )
        for name in ("altitude", "downrange", "cross"):
            check_finite(name, getattr(self, name), fix="Give finite m and m/s values.")
        if is_concrete(self.altitude) and np.any(np.diff(np.asarray(self.altitude)) <= 0):
            raise ValueError(
                f"WindProfile `altitude` must be strictly increasing (no repeated values), "
                f"got {np.asarray(self.altitude).tolist()!r} m; sort the table by altitude."
            )

    def __call__(self, altitude: Float[ArrayLike, "*b"]) -> Float[Array, "*b 3"]:
        """`(w_x, 0, w_z)` (m/s) at geometric altitude `altitude` (m)."""
        wx = jnp.interp(altitude, self.altitude, self.downrange)
        wz = jnp.interp(altitude, self.altitude, self.cross)
        return jnp.stack([wx, jnp.zeros_like(wx), wz], axis=-1)


def check_environment(atmosphere, altitude, wind, gravity, gravity_model, coriolis) -> None:
    """`ValueError` for a bad environment of a trajectory configuration (before tracing)."""
    check_altitude(atmosphere, altitude)
    if not isinstance(atmosphere, AbstractAtmosphere):
        raise TypeError(f"`atmosphere` must be an atmosphere, got {type(atmosphere).__name__}.")
    if not isinstance(wind, WindProfile):
        check_finite("wind", wind, fix="Give the wind as three finite m/s values.")
        if np.shape(wind) != (3,):
            raise ValueError(
                f"`wind` must be three components (x downrange, y up, z right) in m/s or a "
                f"WindProfile, got shape {np.shape(wind)}."
            )
    check_finite("gravity", gravity, fix="Give g in m/s^2 (0 for an entry with gravity off).")
    if is_concrete(gravity) and np.any(np.asarray(gravity) < 0):
        raise ValueError(
            f"`gravity` = {np.asarray(gravity).tolist()!r} m/s^2 is negative; give g >= 0 "
            "(0 turns gravity off)."
        )
    if gravity_model not in GRAVITY_MODELS:
        raise ValueError(
            f"`gravity_model` = {gravity_model!r} is not known; use one of "
            f"{', '.join(GRAVITY_MODELS)}."
        )
    if coriolis is not None and not isinstance(coriolis, Coriolis):
        raise TypeError(f"`coriolis` must be a Coriolis or None, got {type(coriolis).__name__}.")


class TrajectoryEnvironment(eqx.Module):
    """What the trajectory equations consume of the environment (module docstring).

    - `atmosphere`; `altitude`: muzzle altitude above sea level, m.
    - `wind`: constant `(3,)` m/s or a [`jaxflight.WindProfile`][].
    - `gravity`: g₀, m/s²; `gravity_model`: `"constant"` or `"inverse_square"`.
    - `coriolis`: [`jaxflight.Coriolis`][] or `None` (non-rotating earth).
    """

    atmosphere: AbstractAtmosphere
    altitude: Float[Array, ""]
    wind: Float[Array, " 3"] | WindProfile
    gravity: Float[Array, ""]
    gravity_model: str = eqx.field(static=True, default="constant")
    coriolis: Coriolis | None = None

    @classmethod
    def from_config(cls, config) -> "TrajectoryEnvironment":
        """From a configuration with `atmosphere`, `altitude`, `wind`, `gravity`,
        `gravity_model` and `coriolis` fields."""
        wind = config.wind if isinstance(config.wind, WindProfile) else _float(config.wind)
        return cls(
            atmosphere=config.atmosphere,
            altitude=_float(config.altitude),
            wind=wind,
            gravity=_float(config.gravity),
            gravity_model=config.gravity_model,
            coriolis=config.coriolis,
        )

    def height(self, y: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
        """Altitude above sea level (m) at height `y` above the muzzle."""
        return self.altitude + y

    def air(self, y: Float[ArrayLike, ""]) -> tuple[Float[Array, ""], Float[Array, ""]]:
        """Density (kg/m³) and speed of sound (m/s) at height `y` above the muzzle."""
        return self.atmosphere.density_and_speed_of_sound(self.height(y))

    def wind_at(self, y: Float[ArrayLike, "*b"]) -> Float[Array, "*b 3"]:
        """Wind velocity (m/s) at height(s) `y` above the muzzle."""
        if isinstance(self.wind, WindProfile):
            return self.wind(self.height(y))
        return jnp.broadcast_to(self.wind, (*jnp.shape(y), 3))

    def gravity_at(self, y: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """|g| (m/s²) at height `y` above the muzzle."""
        if self.gravity_model == "inverse_square":
            return self.gravity * (EARTH_RADIUS / (EARTH_RADIUS + self.height(y))) ** 2
        return self.gravity

    def acceleration(
        self, position: Float[Array, " 3"], velocity: Float[Array, " 3"]
    ) -> Float[Array, " 3"]:
        """Gravity plus the Coriolis acceleration (m/s²) at `position` (m) for the
        ground-relative `velocity` (m/s)."""
        g = jnp.zeros(3, dtype=velocity.dtype).at[1].set(-self.gravity_at(position[1]))
        if self.coriolis is not None:
            g = g + self.coriolis.acceleration(velocity)
        return g


def apex_height(raw: RawSolution, iterations: int = 8) -> Float[Array, ""]:
    """Height of the apex above the muzzle (m): Newton on v_y(t) = 0 from the highest save
    point, on the dense interpolation (exact for the vacuum parabola). State layout
    `[x, y, z, vₓ, v_y, v_z, ...]`."""
    heights = jnp.where(raw.valid, raw.y[:, 1], -jnp.inf)
    t = raw.t[jnp.argmax(heights)]
    rising = raw.y[0, 4] > 0

    def step(_, t):
        vy = raw.interpolation.evaluate(t)[4]
        ay = raw.interpolation.derivative(t)[4]
        safe = jnp.where(ay < 0, ay, -1.0)
        return jnp.clip(t - vy / safe, 0.0, raw.t_stop)

    t = jax.lax.fori_loop(0, iterations, step, t)
    refined = raw.interpolation.evaluate(t)[1]
    best = jnp.maximum(jnp.max(jnp.where(raw.valid, raw.y[:, 1], 0.0)), refined)
    return jnp.where(rising, best, 0.0)


def impact(y_stop: Float[Array, " state"]) -> dict[str, Float[Array, ""]]:
    """Range, drift (m), impact speed (m/s) and impact angle (rad below horizontal) from
    the state `[x, y, z, vₓ, v_y, v_z, ...]` at the stop."""
    horizontal = jnp.sqrt(y_stop[3] ** 2 + y_stop[5] ** 2)
    return dict(
        range=y_stop[0],
        drift=y_stop[2],
        impact_speed=jnp.sqrt(jnp.sum(y_stop[3:6] ** 2)),
        impact_angle=jnp.arctan2(-y_stop[4], horizontal),
    )


def ground_impact_event() -> diffrax.Event:
    """Stop at ground impact (height `y[1]` above the muzzle crossing zero, located by
    Newton's method) or at a non-finite state: the stop events of the point-mass models."""

    def ground(t, y, args, **kwargs):
        return y[1]

    def nonfinite(t, y, args, **kwargs):
        return ~jnp.all(jnp.isfinite(y))

    return diffrax.Event(
        (ground, nonfinite),
        root_finder=optx.Newton(rtol=1e-10, atol=1e-10),
        direction=(False, None),
    )


def summary_dict(solution, summary_units: dict, *, stop_time: bool = False) -> dict:
    """JSON-able summary of one (unbatched) trajectory solution, as `jaxflight simulate`
    prints it: result, message, the model's summaries (`summary_units`), solver steps."""
    code = int(solution.result)
    message = (
        "reached the ground" if code == RESULTS.code(RESULTS.successful) else RESULTS.message(code)
    )
    out = {"result": RESULTS.name(code), "message": message}
    out.update({k: float(getattr(solution, k)) for k in summary_units})
    if stop_time:
        out["stop_time"] = float(solution.stop_time)
    out["num_steps"] = int(solution.stats["num_steps"])
    out["num_rejected_steps"] = int(solution.stats["num_rejected_steps"])
    return out

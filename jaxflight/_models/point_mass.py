"""The 3-DOF point-mass trajectory: gravity and drag along the path, to ground impact.

Frame: flat, non-rotating earth, origin at the muzzle, `x` downrange (the firing direction
at zero azimuth), `y` up, `z` to the right (McCoy, *Modern Exterior Ballistics*, ch. 5).
Equations of motion of a point mass with drag only (McCoy eq. 5.2 with a wind):

    r' = v,    v' = −(ρ S / 2m) C_D(M) |v − w| (v − w) + g,    M = |v − w| / a,

with ρ and a from the atmosphere at the local altitude `h₀ + y`, `S = π d²/4`, `w` the
wind (constant or a height profile) and `g` gravity (constant or inverse-square in
height) plus, optionally, the Coriolis acceleration `−2 Ω × v` (the shared trajectory
environment, `_trajectory_env`). Independent variable: time (s).
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._aerodynamics import AbstractCoefficient, Coefficient, as_real as _float, coefficient_at
from .._atmosphere import ISA1976, AbstractAtmosphere
from .._checks import check_finite, check_positive, is_concrete
from .._jit import traced_once
from .._results import RESULTS
from .._vehicle import Vehicle
from ._trajectory_env import (
    STANDARD_GRAVITY,
    Coriolis,
    TrajectoryEnvironment,
    WindProfile,
    apex_height,
    check_environment,
    ground_impact_event,
    impact,
    summary_dict,
)
from .base import AbstractModel, Quantity, RawSolution

_apex = apex_height


class PointMassConfiguration(eqx.Module):
    """Dimensional configuration of a point-mass trajectory.

    **Arguments:**

    - `vehicle`: [`jaxflight.Vehicle`][]; only `diameter` (m, reference area π d²/4)
      and `mass` (kg) are used.
    - `drag`: zero-yaw drag coefficient C_D: a number or a Mach table
      ([`jaxflight.MachTable`][]), evaluated at the local Mach number (a
      [`jaxflight.MachAoaTable`][] at zero yaw: a point mass has no angle of attack).
      0 gives vacuum.
    - `atmosphere`: density and speed of sound along the path (default ISA 1976).
    - `altitude`: geometric altitude of the muzzle above sea level, m (default 0).
    - `wind`: constant wind velocity `(w_x, w_y, w_z)`, m/s, in the trajectory frame
      (x downrange, y up, z right; default calm), or a [`jaxflight.WindProfile`][].
    - `gravity`: gravitational acceleration at sea level g₀, m/s² (default 9.80665).
    - `gravity_model`: `"constant"` (default) or `"inverse_square"`,
      g(h) = g₀ (R/(R + h))², R = 6 356 766 m.
    - `coriolis`: [`jaxflight.Coriolis`][] (latitude, azimuth of the x axis) or `None`
      (default: non-rotating earth).

    Every numeric leaf (including the drag table's values) is differentiable.
    """

    vehicle: Vehicle
    drag: Coefficient = 0.0
    atmosphere: AbstractAtmosphere = ISA1976()
    altitude: Float[ArrayLike, ""] = 0.0
    wind: Float[ArrayLike, " 3"] | tuple[float, float, float] | WindProfile = (0.0, 0.0, 0.0)
    gravity: Float[ArrayLike, ""] = STANDARD_GRAVITY
    gravity_model: str = eqx.field(static=True, default="constant")
    coriolis: Coriolis | None = None

    def __check_init__(self):
        check_environment(
            self.atmosphere,
            self.altitude,
            self.wind,
            self.gravity,
            self.gravity_model,
            self.coriolis,
        )
        if not isinstance(self.drag, AbstractCoefficient):
            check_finite("drag", self.drag, fix="C_D must be a finite number or a MachTable.")


class PointMassParameters(eqx.Module):
    """What the point-mass equations consume (SI).

    - `drag_factor`: S/(2m), m²/kg. `drag`: C_D (number or Mach table).
    - `environment`: the air, wind, gravity and Coriolis along the path
      (`_trajectory_env.TrajectoryEnvironment`).
    """

    drag_factor: Float[Array, ""]
    drag: Coefficient
    environment: TrajectoryEnvironment

    def drag_coefficient(self, mach: Float[Array, ""]) -> Float[Array, ""]:
        """C_D at Mach number `mach`."""
        return coefficient_at(self.drag, mach)


class LaunchState(eqx.Module):
    """Launch condition at the muzzle: the point-mass model's initial state.

    **Arguments:**

    - `muzzle_velocity`: V₀, m/s (> 0), relative to the ground.
    - `elevation`: quadrant elevation θ₀, rad, in (−π/2, π/2).
    - `azimuth`: ψ₀, rad, from the x axis towards +z (right); default 0.

    The initial velocity is `V₀ (cos θ₀ cos ψ₀, sin θ₀, cos θ₀ sin ψ₀)` at the origin.
    """

    muzzle_velocity: Float[ArrayLike, ""]
    elevation: Float[ArrayLike, ""]
    azimuth: Float[ArrayLike, ""] = 0.0

    def __check_init__(self):
        check_positive("muzzle_velocity", self.muzzle_velocity, unit="m/s")
        check_finite("azimuth", self.azimuth)
        check_finite("elevation", self.elevation)
        if not is_concrete(self.elevation):
            return
        e = float(np.asarray(self.elevation))
        if not -np.pi / 2 < e < np.pi / 2:
            raise ValueError(
                f"`elevation` = {e!r} rad is outside (−π/2, π/2); give the quadrant elevation "
                "in rad (or `elevation_mil` in a case file, 6400 mil per turn)."
            )


class TrajectorySolution(eqx.Module):
    """Histories and impact point of one point-mass trajectory (or a batch, under `vmap`).

    **Fields** (`n` save times; SI; trajectory frame x downrange, y up, z right):

    - `time` (s), `position` (m, (n, 3)), `velocity` (m/s, (n, 3)), `mach` (n).
    - `valid`: True where the save time was reached before impact; later entries hold
      the state at impact.
    - `result`: [`jaxflight.RESULTS`][] code: `successful` on ground impact,
      `max_duration` if the shot had not landed at `duration`.
    - `stop_time`: time of impact (interpolated to the ground crossing y = 0), s;
      `stop_state`: the state `[x, y, z, vₓ, v_y, v_z]` there.
    - `range`, `drift` (m): x and z at impact. `time_of_flight` (s). `max_height`: apex
      above the muzzle, m (located between save points on the dense solution).
      `impact_speed` (m/s, ground-relative) and `impact_angle` (rad below horizontal).
    - `state` (n, 6) and `stats` as for every solution.
    """

    time: Float[Array, " n"]
    position: Float[Array, "n 3"]
    velocity: Float[Array, "n 3"]
    mach: Float[Array, " n"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    stop_state: Float[Array, " 6"]
    range: Float[Array, ""]
    drift: Float[Array, ""]
    time_of_flight: Float[Array, ""]
    max_height: Float[Array, ""]
    impact_speed: Float[Array, ""]
    impact_angle: Float[Array, ""]
    state: Float[Array, "n 6"]
    stats: dict

    def summary(self) -> dict:
        """JSON-able summary of one (unbatched) trajectory, as `jaxflight simulate` prints."""
        return summary_dict(self, PointMass.summary_units, stop_time=True)


def point_mass_rhs(
    t: Float[ArrayLike, ""], y: Float[Array, " 6"], params: PointMassParameters
) -> Float[Array, " 6"]:
    """d/dt of `[x, y, z, vₓ, v_y, v_z]` (m, m/s): gravity plus drag (module docstring)."""
    v = y[3:]
    env = params.environment
    rho, sound = env.air(y[1])
    air = v - env.wind_at(y[1])
    airspeed = jnp.sqrt(jnp.sum(air * air))
    cd = params.drag_coefficient(airspeed / sound)
    accel = -params.drag_factor * rho * cd * airspeed * air + env.acceleration(y[:3], v)
    return jnp.concatenate([v, accel])


class PointMass(AbstractModel):
    """3-DOF point-mass trajectory with Mach-dependent drag, ISA 1976 along the path,
    constant wind and gravity, stopped at ground impact (module docstring for the
    equations). Configuration [`jaxflight.PointMassConfiguration`][], initial state
    [`jaxflight.LaunchState`][], solution [`jaxflight.TrajectorySolution`][]; right-hand
    side [`jaxflight.point_mass_rhs`][].
    """

    name: ClassVar[str] = "point_mass"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "z", "vx", "vy", "vz")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "m", "m/s", "m/s", "m/s")
    independent_variable: ClassVar[str] = "time"
    initial_state_type: ClassVar[type] = LaunchState
    dense_output: ClassVar[bool] = True
    interpolated_maxima: ClassVar[tuple[int, ...]] = (1,)  # the height: the apex
    summary_units: ClassVar[dict[str, str]] = {
        "range": "m",
        "drift": "m",
        "time_of_flight": "s",
        "max_height": "m",
        "impact_speed": "m/s",
        "impact_angle": "rad",
    }
    #: What a tracking radar measures: the position in the trajectory frame and the speed.
    observable_channels: ClassVar[dict[str, Quantity]] = {
        "x": Quantity("m", "downrange position x (trajectory frame, origin at the muzzle)"),
        "y": Quantity("m", "height y above the muzzle"),
        "z": Quantity("m", "cross-range position z (to the right)"),
        "speed": Quantity("m/s", "ground-relative speed |v|"),
    }
    #: The launch state; `guess_nuisance` starts it from the early track.
    nuisance_parameters: ClassVar[dict[str, Quantity]] = {
        "muzzle_velocity": Quantity("m/s", "muzzle velocity V₀"),
        "elevation": Quantity("rad", "quadrant elevation θ₀"),
    }
    fit_time_origin: ClassVar[str] = "launch"

    def parameters(self, config: PointMassConfiguration) -> PointMassParameters:
        if not isinstance(config, PointMassConfiguration):
            raise TypeError(
                f"The point-mass model needs a PointMassConfiguration, got {type(config).__name__}."
            )
        v = config.vehicle
        area = jnp.pi * _float(v.diameter) ** 2 / 4
        return PointMassParameters(
            drag_factor=area / (2 * _float(v.mass)),
            drag=config.drag,
            environment=TrajectoryEnvironment.from_config(config),
        )

    def init(self, params: PointMassParameters, initial: LaunchState):
        v0 = _float(initial.muzzle_velocity)
        e, a = _float(initial.elevation), _float(initial.azimuth)
        zero = jnp.zeros_like(v0)
        vel = v0 * jnp.stack([jnp.cos(e) * jnp.cos(a), jnp.sin(e), jnp.cos(e) * jnp.sin(a)])
        return jnp.concatenate([jnp.stack([zero, zero, zero]), vel])

    def to_independent(self, params, time):
        return time

    def independent_rate(self, params):
        return jnp.ones_like(params.environment.gravity)

    def vector_field(self, t, y, params):
        return _point_mass_rhs_program(t, y, params)

    def stop_events(self, params, aoa_limit):
        return ground_impact_event()

    def stop_result(self, params, t_stop, y_stop):
        return RESULTS.where(jnp.all(jnp.isfinite(y_stop)), RESULTS.successful, RESULTS.nonfinite)

    def final_result(self, params, t_stop, y_stop):
        return RESULTS.max_duration

    def solution(self, params: PointMassParameters, raw: RawSolution) -> TrajectorySolution:
        pos, vel = raw.y[:, :3], raw.y[:, 3:]
        env = params.environment
        air = vel - env.wind_at(pos[:, 1])
        sound = env.atmosphere.speed_of_sound(env.height(pos[:, 1]))
        mach = jnp.sqrt(jnp.sum(air * air, axis=1)) / sound
        ys = raw.y_stop
        hit = impact(ys)
        return TrajectorySolution(
            time=raw.t,
            position=pos,
            velocity=vel,
            mach=mach,
            valid=raw.valid,
            result=raw.result,
            stop_time=raw.t_stop,
            stop_state=ys,
            time_of_flight=raw.t_stop,
            max_height=apex_height(raw),
            state=raw.y,
            **hit,
            stats=raw.stats,
        )

    def summaries(self, solution: TrajectorySolution) -> dict[str, Array]:
        return {k: getattr(solution, k) for k in self.summary_units}

    # --- fitting: radar tracks ----------------------------------------------------------
    def channel_values(self, solution: TrajectorySolution) -> Float[Array, "4 n"]:
        """`(x, y, z, |v|)` (m, m, m, m/s) at the save times."""
        speed = jnp.sqrt(jnp.sum(solution.velocity**2, axis=-1))
        return jnp.concatenate([solution.position.T, speed[None]])

    def initial_from_nuisance(self, nuisance, initial: LaunchState) -> LaunchState:
        """The launch state with `(V₀, θ₀)` from `nuisance`, the azimuth from `initial`."""
        return LaunchState(
            muzzle_velocity=nuisance[0], elevation=nuisance[1], azimuth=initial.azimuth
        )

    def nuisance_from_initial(self, config, initial: LaunchState):
        return jnp.stack([_float(initial.muzzle_velocity), _float(initial.elevation)])

    def guess_nuisance(self, config, initial: LaunchState, time, values):
        """`(V₀, θ₀)` from the early radar track: the velocity at t = 0 of quadratic fits
        of x, y (and z) over the first 2 s (at least 3 stations), or V₀ from the observed
        speed; the case's launch state for what the data do not give."""
        guess = np.array(self.nuisance_from_initial(config, initial), dtype=float)
        t = np.asarray(time, dtype=float)
        n = max(3, int(np.searchsorted(t, t[0] + 2.0, side="right")))

        def rate_at_zero(y):
            ok = np.isfinite(y[:n])
            if np.sum(ok) < 3:
                return None
            return np.polynomial.polynomial.polyfit(t[:n][ok], y[:n][ok], 2)[1]

        vel = [rate_at_zero(values[c]) if c in values else None for c in ("x", "y", "z")]
        if vel[0] is not None and vel[1] is not None:
            horizontal = np.hypot(vel[0], 0.0 if vel[2] is None else vel[2])
            guess = np.array([np.hypot(horizontal, vel[1]), np.arctan2(vel[1], horizontal)])
        elif "speed" in values:
            ok = np.isfinite(values["speed"][:n])
            if np.sum(ok) >= 3:
                c = np.polynomial.polynomial.polyfit(t[:n][ok], values["speed"][:n][ok], 2)
                guess[0] = c[0]
        return guess

    def fit_coefficient(self, config: PointMassConfiguration, name: str):
        if name != "CD":
            raise ValueError(
                f"Model 'point_mass' has no coefficient {name!r}: its only coefficient is the "
                "drag coefficient `CD` (fit `CD` as a number, or `CD_factor` to scale a table)."
            )
        return config.drag

    def with_fit_coefficients(self, config: PointMassConfiguration, changes):
        # `tree_at`, not a re-construction: the checks of `__init__` need concrete values.
        return eqx.tree_at(lambda c: c.drag, config, changes["CD"])


_point_mass_rhs_program = traced_once(point_mass_rhs)

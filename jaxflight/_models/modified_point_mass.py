"""The modified point-mass (MPM) trajectory: a point mass that flies at its yaw of repose.

Form: McCoy, *Modern Exterior Ballistics* ch. 10 (the modified point-mass equations; the
same form as STANAG 4355), in the flat-earth frame of the other trajectory models (x
downrange, y up, z right). The state is position, ground-relative velocity u and the
spin p; with the air-relative velocity v = u − w (w the wind), V = |v|, q = ρS/2,
S = π d²/4, the yaw of repose is the vector

    α_R = −2 I_x p (v × v̇) / (ρ S d C_Mα V⁴)                          (McCoy §10.3)

(the equilibrium where the overturning moment q d V C_Mα (v × x̂) precesses the
angular momentum I_x p x̂ at the turning rate of v, x̂ = v̂ + α_R; to the right for a
right-hand spin on a descending path, C_Mα > 0 overturning). With it, in the 6-DOF
model's signs and coefficients ([`jaxflight.SixDof`][]),

    u̇ = (q/m)[−(C_D0 + C_Dδ² α_R²) V v + C_Lα V² α_R + d C_Npα p (v × α_R)] + g + Λ
    ṗ = q d² V (C_ℓp p + V C_ℓ0 / d) / I_x

with C_Lα = C_Lα0 + C_Lα2 α_R² (or C_Nα − C_D0), g gravity and Λ the Coriolis
acceleration of the shared trajectory environment (`_trajectory_env`). The coefficients
are evaluated at the local Mach number and, for Mach × angle tables, at |α_R|.

The yaw of repose needs the acceleration v̇ it produces. Here v̇ is the zero-yaw
acceleration u̇₀ = −(q/m) C_D0 V v + g + Λ (the usual first approximation: the
yaw-dependent forces change α_R by a relative O(C_Lα ρ S ℓ/m) ≈ 1e-3 or less; the wind
is taken as steady along the path, ẇ ignored). STANAG 4355's fitting factors (form
factor, lift and Magnus factors) are not included: multiply the tables instead.

Step: no epicyclic motion is carried (the MPM assumes it has damped out), so the step is
set by the trajectory itself: a few tens of steps per shot at rtol 1e-8. The
configuration is the 6-DOF's [`jaxflight.SixDofConfiguration`][] and the initial state
its [`jaxflight.SixDofLaunch`][]: `muzzle_velocity`, `elevation`, `azimuth` and the
spin (`twist` or `roll_rate`) are used; the muzzle `yaw`, `yaw_rate` and `roll_angle`
are not (the MPM has no free yaw). `Cma2`, `Cmq`, `Cmpa` and the Maple–Synge terms do
not enter.
"""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._aerodynamics import AbstractCoefficient, as_real as _float, coefficient_at as _coef
from .._checks import is_concrete
from .._jit import traced_once
from .._results import RESULTS
from ._trajectory_env import (
    TrajectoryEnvironment,
    apex_height,
    ground_impact_event,
    impact,
    summary_dict,
)
from .base import AbstractModel, RawSolution
from .six_dof import SixDofAerodynamics, SixDofConfiguration, SixDofLaunch


class ModifiedPointMassParameters(eqx.Module):
    """What the MPM equations consume (SI): diameter (m), mass (kg), I_x (kg m²), the
    aerodynamics ([`jaxflight.SixDofAerodynamics`][]) and the trajectory environment."""

    diameter: Float[Array, ""]
    mass: Float[Array, ""]
    Ix: Float[Array, ""]
    aero: SixDofAerodynamics
    environment: TrajectoryEnvironment


class ModifiedPointMassSolution(eqx.Module):
    """Histories and impact point of one modified point-mass trajectory (or a batch).

    **Fields** (`n` save times; SI; x downrange, y up, z right):

    - `time` (s), `position` (m, (n, 3)), `velocity` (m/s, (n, 3)), `roll_rate` p
      (rad/s), `mach`, `yaw_of_repose` α_R (rad, (n, 3), the vector of the module
      docstring), `total_aoa` |α_R| (rad).
    - `valid`, `result`, `stop_time` (s), `stop_state` (7): as for the other models.
    - `range`, `drift` (m), `time_of_flight` (s), `max_height` (m above the muzzle),
      `impact_speed` (m/s), `impact_angle` (rad below horizontal), `max_total_aoa_deg`
      (deg, the largest yaw of repose over the save points).
    - `state` (n, 7) and `stats`.
    """

    time: Float[Array, " n"]
    position: Float[Array, "n 3"]
    velocity: Float[Array, "n 3"]
    roll_rate: Float[Array, " n"]
    mach: Float[Array, " n"]
    yaw_of_repose: Float[Array, "n 3"]
    total_aoa: Float[Array, " n"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    stop_state: Float[Array, " 7"]
    range: Float[Array, ""]
    drift: Float[Array, ""]
    time_of_flight: Float[Array, ""]
    max_height: Float[Array, ""]
    impact_speed: Float[Array, ""]
    impact_angle: Float[Array, ""]
    max_total_aoa_deg: Float[Array, ""]
    state: Float[Array, "n 7"]
    stats: dict

    def summary(self) -> dict:
        """JSON-able summary of one (unbatched) trajectory, as `jaxflight simulate` prints."""
        return summary_dict(self, ModifiedPointMass.summary_units)


def _forces(y, params: ModifiedPointMassParameters):
    """Acceleration (m/s²), spin rate of change (rad/s²), yaw of repose (rad) and Mach."""
    pos, u, spin = y[:3], y[3:6], y[6]
    env = params.environment
    rho, sound = env.air(pos[1])
    v = u - env.wind_at(pos[1])
    speed2 = jnp.sum(v * v)
    speed = jnp.sqrt(speed2)
    mach = speed / sound
    a, d = params.aero, params.diameter
    q = 0.5 * rho * jnp.pi * d**2 / 4
    gravity = env.acceleration(pos, u)
    cd0 = _coef(a.CD, mach, 0.0)
    accel0 = -(q / params.mass) * cd0 * speed * v + gravity
    cma = _coef(a.Cma, mach, 0.0)
    repose = -params.Ix * spin * jnp.cross(v, accel0) / (q * d * cma * speed2 * speed2)
    delta2 = jnp.sum(repose * repose)
    aoa = jnp.sqrt(delta2 + 1e-300)
    cd = _coef(a.CD, mach, aoa) + _coef(a.CD2, mach, aoa) * delta2
    cla0 = _coef(a.CNa, mach, aoa) - cd0 if a.CLa is None else _coef(a.CLa, mach, aoa)
    cla = cla0 + _coef(a.CLa2, mach, aoa) * delta2
    force = q * (
        -cd * speed * v
        + cla * speed2 * repose
        + d * _coef(a.CNpa, mach, aoa) * spin * jnp.cross(v, repose)
    )
    accel = force / params.mass + gravity
    dspin = q * d * speed * (d * _coef(a.Clp, mach, aoa) * spin + speed * _coef(a.Cl0, mach, aoa))
    return accel, dspin / params.Ix, repose, mach


def modified_point_mass_rhs(
    t: Float[ArrayLike, ""], y: Float[Array, " 7"], params: ModifiedPointMassParameters
) -> Float[Array, " 7"]:
    """d/dt of `[x, y, z, u_x, u_y, u_z, p]` (m, m/s, rad/s): the modified point mass
    (module docstring)."""
    accel, dspin, _, _ = _forces(y, params)
    return jnp.concatenate([y[3:6], accel, dspin[None]])


class ModifiedPointMass(AbstractModel):
    """Modified point-mass trajectory (McCoy ch. 10, STANAG 4355 form): drag, lift and
    Magnus force at the yaw of repose, spin decay, gravity, wind and Coriolis (module
    docstring). Configuration [`jaxflight.SixDofConfiguration`][], initial state
    [`jaxflight.SixDofLaunch`][], solution [`jaxflight.ModifiedPointMassSolution`][];
    right-hand side [`jaxflight.modified_point_mass_rhs`][].
    """

    name: ClassVar[str] = "modified_point_mass"
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "z", "ux", "uy", "uz", "roll_rate")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "m", "m/s", "m/s", "m/s", "rad/s")
    independent_variable: ClassVar[str] = "time"
    initial_state_type: ClassVar[type] = SixDofLaunch
    dense_output: ClassVar[bool] = True
    interpolated_maxima: ClassVar[tuple[int, ...]] = (1,)  # the height: the apex
    summary_units: ClassVar[dict[str, str]] = {
        "range": "m",
        "drift": "m",
        "time_of_flight": "s",
        "max_height": "m",
        "impact_speed": "m/s",
        "impact_angle": "rad",
        "max_total_aoa_deg": "deg",
    }

    def parameters(self, config: SixDofConfiguration) -> ModifiedPointMassParameters:
        if not isinstance(config, SixDofConfiguration):
            raise TypeError(
                "The modified_point_mass model needs a SixDofConfiguration, got "
                f"{type(config).__name__}."
            )
        v = config.vehicle
        return ModifiedPointMassParameters(
            diameter=_float(v.diameter),
            mass=_float(v.mass),
            Ix=_float(v.Ix),
            aero=config.aero,
            environment=TrajectoryEnvironment.from_config(config),
        )

    def check_parameters(self, params: ModifiedPointMassParameters) -> None:
        cma = params.aero.Cma
        if not isinstance(cma, AbstractCoefficient) and is_concrete(cma):
            if np.any(np.asarray(cma) == 0.0):
                raise ValueError(
                    "`Cma` = 0: the yaw of repose of the modified point mass divides by the "
                    "overturning moment; give C_Mα (> 0 for a spin-stabilised shell)."
                )

    def init(self, params: ModifiedPointMassParameters, initial: SixDofLaunch):
        v0 = _float(initial.muzzle_velocity)
        e, az = _float(initial.elevation), _float(initial.azimuth)
        vel = v0 * jnp.stack([jnp.cos(e) * jnp.cos(az), jnp.sin(e), jnp.cos(e) * jnp.sin(az)])
        if initial.twist is not None:
            p0 = 2 * jnp.pi * v0 / (_float(initial.twist) * params.diameter)
        elif initial.roll_rate is not None:
            p0 = _float(initial.roll_rate)
        else:
            p0 = jnp.zeros_like(v0)
        zero = jnp.zeros_like(v0)
        return jnp.concatenate([jnp.stack([zero, zero, zero]), vel, p0[None]])

    def to_independent(self, params, time):
        return time

    def independent_rate(self, params):
        return jnp.ones_like(params.environment.gravity)

    def vector_field(self, t, y, params):
        return _modified_point_mass_rhs_program(t, y, params)

    def stop_events(self, params, aoa_limit):
        return ground_impact_event()

    def stop_result(self, params, t_stop, y_stop):
        return RESULTS.where(jnp.all(jnp.isfinite(y_stop)), RESULTS.successful, RESULTS.nonfinite)

    def final_result(self, params, t_stop, y_stop):
        return RESULTS.max_duration

    def solution(
        self, params: ModifiedPointMassParameters, raw: RawSolution
    ) -> ModifiedPointMassSolution:
        _, _, repose, mach = jax.vmap(lambda y: _forces(y, params))(raw.y)
        total = jnp.linalg.norm(repose, axis=1)
        return ModifiedPointMassSolution(
            time=raw.t,
            position=raw.y[:, :3],
            velocity=raw.y[:, 3:6],
            roll_rate=raw.y[:, 6],
            mach=mach,
            yaw_of_repose=repose,
            total_aoa=total,
            valid=raw.valid,
            result=raw.result,
            stop_time=raw.t_stop,
            stop_state=raw.y_stop,
            time_of_flight=raw.t_stop,
            max_height=apex_height(raw),
            max_total_aoa_deg=jnp.degrees(jnp.max(jnp.where(raw.valid, total, 0.0))),
            state=raw.y,
            stats=raw.stats,
            **impact(raw.y_stop),
        )

    def summaries(self, solution: ModifiedPointMassSolution) -> dict[str, Array]:
        return {k: getattr(solution, k) for k in self.summary_units}


_modified_point_mass_rhs_program = traced_once(modified_point_mass_rhs)

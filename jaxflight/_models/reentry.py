"""Re-entry roll dynamics of a slightly asymmetric vehicle (Nayfeh's multiple-scales note).

Body-fixed axes: x along the axis of symmetry, y to the right (horizontal transverse), z
completing the right-handed set; velocity components u, v, w, angular rates p, q, r; the
complex angle of attack in body axes δ = β + iα = (v + iw)/u. With q̄ = ½ρV², A = πd²/4,
I = I_y (transverse), γ = 1 − I_x/I, the note's eqs. (1)–(3) in SI read

    u̇ + qw − rv = −q̄ A C_D / m                                                   (1)
    I_x ṗ = q̄ A d [C_ℓ0 + C_Nα α c/d + C_ℓp p d/V]                                (2)
    δ̈ + [ip(1 + γ) + u̇/u + Q − D] δ̇
      + [iṗ + γ(p_c² − p²) + ip(γ u̇/u − D − M + γ Q)] δ − γ p_c² δ_t = 0          (3)

with γ p_c² = −q̄ A d C_mα / I, Q = q̄ A C_Nα/(m V), D = q̄ A d² C_mq/(I V),
M = q̄ A d² C_mpα/(I V) (all 1/s; rate derivatives per p d/V, q d/V as elsewhere in
jaxflight), qw − rv = u Im(Ω̄ δ) with Ω = q + ir = −i[δ̇ + (ip + Q + u̇_D/u) δ] (u̇_D the
drag deceleration: this product is already second order), and V = u (1 + |δ|²)^{1/2}.
The c.g. lies a distance c from the axis along body +y, so the normal force of α rolls
the body with +c q̄ A C_Nα α (the c C_Nα α/d term of eq. 2); the trim δ_t = β_t + iα_t is a
moment trim (the moment vanishes at δ = δ_t, the normal force stays C_Nα δ). The vehicle
flies a straight path at the angle θ below the horizontal (gravity neglected):
ḣ = −V sin θ, ρ = ρ_s exp(−h/H) (eq. 12's exponential atmosphere).

The note's nondimensional form (time unit T = [2I/(ρ_s u_e² A d)]^{1/2}, speed unit u_e,
density unit ρ_s, ε = [ρ_s I/(2Ad)]^{1/2}/B, B = m/(C_D A), ν = m d²/(2 I C_D)) follows
by t = T t̂: its D, M carry rate derivatives per q d/2V (ε ν = d/(2 T u_e)); see
[`jaxflight.reentry_scales`][]. Corrections of the OCR'd eqs., checked by integration in
`tests/test_reentry.py`: the δ̇ coefficient of (3) is εQ/u (not εQ; eq. 15 has Q₀/u₀);
the trim term of (3) is −γ p_c² δ_t (printed "−γ δ̇_i").
"""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from .._aerodynamics import as_real as _float
from .._checks import check_finite, check_positive, is_concrete
from .._custom_types import RealScalarLike
from .._jit import model_init, traced_once
from .._results import RESULTS
from .._vehicle import Vehicle
from .base import AbstractModel, RawSolution


class ReentryAerodynamics(eqx.Module):
    """Linear aerodynamics of the `reentry` model (per rad; rate derivatives per p d/V,
    q d/V; BRL signs).

    - `CD`: drag (axial force) coefficient. `CNa`: normal-force slope C_Nα.
    - `Cma`: static moment slope C_mα (< 0 statically stable). `Cmq`: C_mq + C_mα̇.
    - `Cmpa`: Magnus moment C_mpα (the note's sign: it enters eq. 3 as −ipMδ).
    - `Clp`: roll damping C_ℓp. `Cl0`: pure roll torque C_ℓ0.
    - `trim`: `(β_t, α_t)`, rad: the body-fixed moment trim δ_t = β_t + iα_t.
    """

    CD: Float[ArrayLike, ""]
    CNa: Float[ArrayLike, ""]
    Cma: Float[ArrayLike, ""]
    Cmq: Float[ArrayLike, ""] = 0.0
    Cmpa: Float[ArrayLike, ""] = 0.0
    Clp: Float[ArrayLike, ""] = 0.0
    Cl0: Float[ArrayLike, ""] = 0.0
    trim: tuple = (0.0, 0.0)

    def __check_init__(self):
        for name in ("CD", "CNa", "Cma", "Cmq", "Cmpa", "Clp", "Cl0"):
            check_finite(name, getattr(self, name), fix="Check the [aero] coefficients.")
        check_positive("CD", self.CD, fix="The drag coefficient of an entry body is > 0.")
        if not isinstance(self.trim, tuple | list) or len(self.trim) != 2:
            raise ValueError(f"`trim` must be (beta_t, alpha_t) in rad, got {self.trim!r}.")
        check_finite("trim", jnp.stack([_float(t) for t in self.trim]))


class EntryCondition(eqx.Module):
    """The entry of the `reentry` model: a straight path through an exponential atmosphere.

    - `speed`: u_e, m/s at the start. `altitude`: h₀, m at the start.
    - `path_angle`: θ, rad below the horizontal, in (0, π/2].
    - `scale_height`: H, m (ρ = ρ_s exp(−h/H); the note gives no value).
    - `sea_level_density`: ρ_s, kg/m³ (default 1.225).
    """

    speed: Float[ArrayLike, ""]
    altitude: Float[ArrayLike, ""]
    path_angle: Float[ArrayLike, ""]
    scale_height: Float[ArrayLike, ""]
    sea_level_density: Float[ArrayLike, ""] = 1.225

    def __check_init__(self):
        check_positive("speed", self.speed, unit="m/s")
        check_positive(
            "altitude", self.altitude, unit="m", fix="The entry starts above the ground."
        )
        check_positive("scale_height", self.scale_height, unit="m", fix="e.g. 7000 m.")
        check_positive("sea_level_density", self.sea_level_density, unit="kg/m^3")
        check_finite("path_angle", self.path_angle)
        if is_concrete(self.path_angle):
            t = np.asarray(self.path_angle)
            if np.any(t <= 0) or np.any(t > np.pi / 2):
                raise ValueError(
                    f"`path_angle` = {t.tolist()!r} rad must lie in (0, π/2] (rad below the "
                    "horizontal; 0.35 rad is 20 degrees)."
                )


class ReentryConfiguration(eqx.Module):
    """Dimensional configuration of the `reentry` model (SI).

    - `vehicle`: [`jaxflight.Vehicle`][] (d m, m kg, I_x, I_y kg m²).
    - `cg_offset`: c, m: the centre of gravity lies c off the axis along body +y.
    - `aero`: [`jaxflight.ReentryAerodynamics`][]; `entry`: [`jaxflight.EntryCondition`][].
    """

    vehicle: Vehicle
    aero: ReentryAerodynamics
    entry: EntryCondition
    cg_offset: Float[ArrayLike, ""] = 0.0

    def __check_init__(self):
        check_finite("cg_offset", self.cg_offset, fix="Give the c.g. offset c in m.")


class ReentryInitialState(eqx.Module):
    """Initial state of the `reentry` model.

    - `roll_rate`: p, rad/s. `roll_angle`: φ, rad (default 0).
    - `xi`: δ = β + iα in body axes, rad (default `None`: the trim δ_t).
    - `xi_rate`: δ̇, rad/s (default 0).
    """

    roll_rate: Float[ArrayLike, ""]
    roll_angle: Float[ArrayLike, ""] = 0.0
    xi: Complex[ArrayLike, ""] | None = None
    xi_rate: Complex[ArrayLike, ""] = 0.0


class ReentryParameters(eqx.Module):
    """What the `reentry` equations consume: SI scalars (see the module docstring)."""

    diameter: Float[Array, ""]
    mass: Float[Array, ""]
    Ix: Float[Array, ""]
    Iy: Float[Array, ""]
    cg_offset: Float[Array, ""]
    CD: Float[Array, ""]
    CNa: Float[Array, ""]
    Cma: Float[Array, ""]
    Cmq: Float[Array, ""]
    Cmpa: Float[Array, ""]
    Clp: Float[Array, ""]
    Cl0: Float[Array, ""]
    trim_beta: Float[Array, ""]
    trim_alpha: Float[Array, ""]
    speed: Float[Array, ""]
    altitude: Float[Array, ""]
    path_angle: Float[Array, ""]
    scale_height: Float[Array, ""]
    sea_level_density: Float[Array, ""]

    @property
    def area(self):
        """A = π d²/4, m²."""
        return jnp.pi * self.diameter**2 / 4

    @property
    def gamma(self):
        """γ = 1 − I_x/I."""
        return 1.0 - self.Ix / self.Iy

    def density(self, altitude):
        """ρ = ρ_s exp(−h/H), kg/m³."""
        return self.sea_level_density * jnp.exp(-altitude / self.scale_height)


def reentry_parameters(config: ReentryConfiguration) -> ReentryParameters:
    """[`jaxflight.ReentryParameters`][] from a [`jaxflight.ReentryConfiguration`][]."""
    v, a, e = config.vehicle, config.aero, config.entry
    return ReentryParameters(
        diameter=_float(v.diameter),
        mass=_float(v.mass),
        Ix=_float(v.Ix),
        Iy=_float(v.Iy),
        cg_offset=_float(config.cg_offset),
        CD=_float(a.CD),
        CNa=_float(a.CNa),
        Cma=_float(a.Cma),
        Cmq=_float(a.Cmq),
        Cmpa=_float(a.Cmpa),
        Clp=_float(a.Clp),
        Cl0=_float(a.Cl0),
        trim_beta=_float(a.trim[0]),
        trim_alpha=_float(a.trim[1]),
        speed=_float(e.speed),
        altitude=_float(e.altitude),
        path_angle=_float(e.path_angle),
        scale_height=_float(e.scale_height),
        sea_level_density=_float(e.sea_level_density),
    )


def reentry_rhs(
    t: RealScalarLike, y: Float[ArrayLike, " 8"], params: ReentryParameters
) -> Float[Array, " 8"]:
    """d/dt of `[u, h, p, φ, Re δ, Im δ, Re δ̇, Im δ̇]` (m/s, m, rad/s, rad, rad, rad/s):
    the note's eqs. (1)–(3) in SI with the straight entry path (module docstring)."""
    P = params
    u, h, p = y[0], y[1], y[2]
    delta = y[4] + 1j * y[5]
    ddelta = y[6] + 1j * y[7]
    speed = u * jnp.sqrt(1.0 + jnp.abs(delta) ** 2)
    rho = P.density(h)
    qbar = 0.5 * rho * speed**2
    area, d, g = P.area, P.diameter, P.gamma
    drag = qbar * area * P.CD / P.mass
    Q = qbar * area * P.CNa / (P.mass * speed)
    D = qbar * area * d**2 * P.Cmq / (P.Iy * speed)
    M = qbar * area * d**2 * P.Cmpa / (P.Iy * speed)
    gpc2 = -qbar * area * d * P.Cma / P.Iy  # γ p_c²
    omega = -1j * (ddelta + (1j * p + Q - drag / u) * delta)  # q + i r
    du = -drag - u * jnp.imag(jnp.conj(omega) * delta)
    dp = qbar * area * d * (P.Cl0 + P.CNa * jnp.imag(delta) * P.cg_offset / d) / P.Ix
    dp = dp + qbar * area * d * P.Clp * p * d / (speed * P.Ix)
    trim = P.trim_beta + 1j * P.trim_alpha
    ud = du / u
    dd = -(1j * p * (1 + g) + ud + Q - D) * ddelta
    dd = dd - (1j * dp + gpc2 - g * p**2 + 1j * p * (g * ud - D - M + g * Q)) * delta
    dd = dd + gpc2 * trim
    dh = -speed * jnp.sin(P.path_angle)
    return jnp.stack(
        [du, dh, dp, p, jnp.real(ddelta), jnp.imag(ddelta), jnp.real(dd), jnp.imag(dd)]
    )


class ReentrySolution(eqx.Module):
    """Histories of one `reentry` run (or a batch, under `vmap`).

    - `time` (s), `altitude` (m), `speed` V (m/s), `axial_speed` u (m/s).
    - `xi`: δ = β + iα in body axes, rad; `xi_rate`: δ̇, rad/s.
    - `roll_angle` φ (rad), `roll_rate` p (rad/s).
    - `valid`, `result`, `stop_time`, `stop_state`, `state`, `stats`: as for
      [`jaxflight.FlightSolution`][]. The run ends at the ground (h = 0, successful), at
      `duration` (successful) or when |δ| exceeds `aoa_limit` (diverged).
    - `p_over_omega1`: p/ω₁, ω₁ = (1 − γ)p/2 + [((1 − γ)p/2)² + γ p_c²]^{1/2} the fast
      mode's frequency in non-rolling axes; it is 1 at the roll resonance p = p_c.
    """

    time: Float[Array, " n"]
    altitude: Float[Array, " n"]
    speed: Float[Array, " n"]
    axial_speed: Float[Array, " n"]
    xi: Complex[Array, " n"]
    xi_rate: Complex[Array, " n"]
    roll_angle: Float[Array, " n"]
    roll_rate: Float[Array, " n"]
    p_over_omega1: Float[Array, " n"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    stop_state: Float[Array, " 8"]
    state: Float[Array, "n 8"]
    stats: dict

    @property
    def beta(self):
        """β = Re δ, rad (body axes)."""
        return jnp.real(self.xi)

    @property
    def alpha(self):
        """α = Im δ, rad (body axes)."""
        return jnp.imag(self.xi)

    @property
    def total_aoa(self):
        """|δ|, rad."""
        return jnp.abs(self.xi)

    def history_columns(self) -> tuple[dict, dict, dict]:
        """`(table, units, long_names)` of `jaxflight simulate --out` (reached saves only)."""
        mask = np.asarray(self.valid)
        cols = {
            "time": (self.time, "s", "time since the start of the entry"),
            "altitude": (self.altitude, "m", "altitude h above sea level"),
            "speed": (self.speed, "m/s", "speed V"),
            "beta": (self.beta, "rad", "sideslip beta = Re(delta), body axes"),
            "alpha": (self.alpha, "rad", "angle of attack alpha = Im(delta), body axes"),
            "total_aoa": (self.total_aoa, "rad", "total angle of attack |delta|"),
            "roll_angle": (self.roll_angle, "rad", "roll angle phi (unwrapped)"),
            "roll_rate": (self.roll_rate, "rad/s", "roll rate p"),
        }
        table = {k: np.asarray(v[0])[mask] for k, v in cols.items()}
        return table, {k: v[1] for k, v in cols.items()}, {k: v[2] for k, v in cols.items()}

    def summary(self) -> dict:
        """JSON-able summary with the keys of [`jaxflight.FlightSolution`][]'s summary."""
        from .._output import SUMMARY_UNITS, _finite_or_none

        code = int(self.result)
        valid = np.asarray(self.valid)
        aoa = np.asarray(self.total_aoa)
        t = np.asarray(self.time)
        stop = float(self.stop_time)
        ys = np.asarray(self.stop_state)
        stop_aoa = float(np.hypot(ys[4], ys[5]))
        cand_aoa = np.append(aoa[valid], stop_aoa)
        cand_t = np.append(t[valid], stop)
        i = int(np.argmax(cand_aoa))
        last = int(np.flatnonzero(valid)[-1]) if valid.any() else 0
        landed = code == RESULTS.code(RESULTS.successful) and abs(float(ys[1])) <= 1e-3
        return {
            "result": RESULTS.name(code),
            "message": "reached the ground" if landed else RESULTS.message(code),
            "stop_time": stop,
            "max_total_aoa_deg": _finite_or_none(np.degrees(cand_aoa[i])),
            "time_of_max_total_aoa": float(cand_t[i]),
            "final_total_aoa_deg": _finite_or_none(np.degrees(stop_aoa)),
            "final_roll_rate": _finite_or_none(ys[2]),
            "final_p_over_omega1": _finite_or_none(np.asarray(self.p_over_omega1)[last]),
            "final_time": stop,
            "num_steps": int(self.stats["num_steps"]),
            "num_rejected_steps": int(self.stats["num_rejected_steps"]),
            "units": dict(SUMMARY_UNITS),
        }


def _p_over_omega1(params, h, u, p):
    qbar = 0.5 * params.density(h) * u**2
    gpc2 = -qbar * params.area * params.diameter * params.Cma / params.Iy
    half = (1 - params.gamma) * p / 2
    w1 = half + jnp.sqrt(half**2 + gpc2)
    return p / w1


class Reentry(AbstractModel):
    """Nayfeh's re-entry roll model, eqs. (1)–(3) in SI (module docstring).

    State `[u, h, p, φ, Re δ, Im δ, Re δ̇, Im δ̇]`; configuration
    [`jaxflight.ReentryConfiguration`][], initial state
    [`jaxflight.ReentryInitialState`][], solution [`jaxflight.ReentrySolution`][];
    right-hand side [`jaxflight.reentry_rhs`][]. The multiple-scales solution of the
    same equations: [`jaxflight.reentry_multiple_scales`][].
    """

    name: ClassVar[str] = "reentry"
    state_names: ClassVar[tuple[str, ...]] = (
        "u", "altitude", "roll_rate", "roll_angle", "Re delta", "Im delta",
        "Re delta_rate", "Im delta_rate",
    )  # fmt: skip
    state_units: ClassVar[tuple[str, ...]] = (
        "m/s", "m", "rad/s", "rad", "rad", "rad", "rad/s", "rad/s",
    )  # fmt: skip
    independent_variable: ClassVar[str] = "time"
    initial_state_type: ClassVar[type] = ReentryInitialState
    summary_units: ClassVar[dict[str, str]] = {
        "max_total_aoa": "rad",
        "final_roll_rate": "rad/s",
        "max_roll_rate": "rad/s",
        "stop_time": "s",
    }

    def parameters(self, config: ReentryConfiguration) -> ReentryParameters:
        if not isinstance(config, ReentryConfiguration):
            raise TypeError(
                f"The reentry model needs a ReentryConfiguration, got {type(config).__name__}."
            )
        return reentry_parameters(config)

    def check_parameters(self, params: ReentryParameters) -> None:
        for name in ReentryParameters.__dataclass_fields__:
            check_finite(name, getattr(params, name))

    def check_initial(self, params, initial, aoa_limit) -> None:
        super().check_initial(params, initial, aoa_limit)
        y0 = model_init(self, params, initial)
        if is_concrete(y0):
            y = np.asarray(y0)
            if not np.all(np.isfinite(y)):
                raise ValueError("The initial state is not finite; check [initial].")
            if np.hypot(y[4], y[5]) > aoa_limit:
                raise ValueError(
                    f"The initial |δ| = {np.hypot(y[4], y[5]):.4g} rad exceeds `aoa_limit` = "
                    f"{aoa_limit} rad."
                )

    def init(self, params: ReentryParameters, initial: ReentryInitialState):
        if initial.xi is None:
            xi = params.trim_beta + 1j * params.trim_alpha
        else:
            xi = jnp.asarray(initial.xi, dtype=jnp.result_type(complex))
        dxi = jnp.asarray(initial.xi_rate, dtype=jnp.result_type(complex))
        return jnp.stack(
            [
                params.speed,
                params.altitude,
                _float(initial.roll_rate),
                _float(initial.roll_angle),
                jnp.real(xi),
                jnp.imag(xi),
                jnp.real(dxi),
                jnp.imag(dxi),
            ]
        )

    def to_independent(self, params, time):
        return time

    def independent_rate(self, params):
        return jnp.ones_like(params.speed)

    def vector_field(self, t, y, params):
        return _reentry_rhs_program(t, y, params)

    def stop_events(self, params, aoa_limit):
        def ground(t, y, args, **kwargs):
            return y[1]

        def diverged(t, y, args, **kwargs):
            return (jnp.hypot(y[4], y[5]) > aoa_limit) | ~jnp.all(jnp.isfinite(y))

        return diffrax.Event(
            (ground, diverged),
            root_finder=optx.Newton(rtol=1e-10, atol=1e-10),
            direction=(False, None),
        )

    def stop_result(self, params, t_stop, y_stop):
        landed = jnp.abs(y_stop[1]) <= 1e-6 * (1.0 + params.altitude)
        result = RESULTS.where(landed, RESULTS.successful, RESULTS.diverged)
        return RESULTS.where(jnp.all(jnp.isfinite(y_stop)), result, RESULTS.nonfinite)

    def solution(self, params: ReentryParameters, raw: RawSolution) -> ReentrySolution:
        y = raw.y
        xi = y[:, 4] + 1j * y[:, 5]
        return ReentrySolution(
            time=raw.t,
            altitude=y[:, 1],
            speed=y[:, 0] * jnp.sqrt(1.0 + jnp.abs(xi) ** 2),
            axial_speed=y[:, 0],
            xi=xi,
            xi_rate=y[:, 6] + 1j * y[:, 7],
            roll_angle=y[:, 3],
            roll_rate=y[:, 2],
            p_over_omega1=_p_over_omega1(params, y[:, 1], y[:, 0], y[:, 2]),
            valid=raw.valid,
            result=raw.result,
            stop_time=raw.t_stop,
            stop_state=raw.y_stop,
            state=y,
            stats=raw.stats,
        )

    def summaries(self, solution: ReentrySolution) -> dict[str, Array]:
        aoa = jnp.where(solution.valid, solution.total_aoa, 0.0)
        ys = solution.stop_state
        p = jnp.where(solution.valid, solution.roll_rate, -jnp.inf)
        return {
            "max_total_aoa": jnp.maximum(jnp.max(aoa), jnp.hypot(ys[4], ys[5])),
            "final_roll_rate": ys[2],
            "max_roll_rate": jnp.maximum(jnp.max(p), ys[2]),
            "stop_time": solution.stop_time,
        }


_reentry_rhs_program = traced_once(reentry_rhs)

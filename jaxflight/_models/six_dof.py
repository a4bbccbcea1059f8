"""The 6-DOF rigid-body trajectory of a spinning or finned projectile, muzzle to impact.

Frame: flat, non-rotating earth, origin at the muzzle, `x` downrange, `y` up, `z` to the
right. Formulation: McCoy's (*Modern Exterior Ballistics*, ch. 9), which carries the unit
vector of the projectile's axis x̂ and the angular momentum divided by the transverse
inertia, h = H/I_y, instead of a body-frame quaternion. For an axially symmetric body
H = I_x p x̂ + I_y x̂ × ẋ̂, so

    ẋ̂ = h × x̂,    ḣ = M / I_y,    p = (I_y/I_x) h·x̂,    φ̇ = p,
    ṙ = u,        u̇ = F / m + g.

Why this form: the spin p enters only through the scalar h·x̂, so nothing in the state
turns at the spin rate; the fastest motion left is the fast epicyclic (nutation) mode,
≈ (I_x/I_y) p for a gyroscopically stiff shell. A body-axis (quaternion) state turns at p
itself and needs ≈ I_y/I_x (7–10 for shells) times more steps. The roll angle φ is
integrated separately and smoothly (φ̇ = p), measured from a transverse reference vector
ê carried without roll about the axis (parallel transport, ė = −(ê·ẋ̂) x̂, Murphy's
non-rolling frame): ê turns only with the axis, never at the spin rate.

Roll-orientation terms (Maple–Synge; cruciform paper eqs. 2.18, 2.19, 4.1). With the
non-rolling pair â = ê/|ê|, b̂ = x̂ × â (body "right" and "down" at φ = 0), the complex
angle of attack ξ = (v·â + i v·b̂)/V (|ξ| = sin α_t) and z = e^{iφ}, the cubic
c₃ = δ² e^{−4iγ} ξ = conj(ξ)³ z⁴ adds

    force     q V² C_Nγδ² (Re c₃ â + Im c₃ b̂)
    moment    q d V² C_mγδ² (Re(i c₃) â + Im(i c₃) b̂) + q d V² C_ℓγδ⁴ Im(ξ⁴ z̄⁴) x̂,

the 3-D forms of the `coupled` model's `C_Nγδ²`, `C_mγδ²` and `C_ℓγδ⁴` terms (same
signs and normalisation: `coupled` is their small-yaw, constant-speed limit, checked in
the tests). When all three coefficients are zero (spin-stabilised shells) they are not
evaluated and φ enters nothing.

With the air-relative velocity v = u − w (w a constant wind), V = |v|, the total angle of
attack α_t (cos α_t = v·x̂/V) and δ = sin α_t (δ² = |v × x̂|²/V², smooth at zero yaw),
q = ρ S/2, S = π d²/4, the forces are (McCoy ch. 9, BRL signs)

    drag      −q C_D V v,                 C_D = C_D0 + C_Dδ² δ²
    lift      q C_Lα (V² x̂ − (v·x̂) v),   C_Lα = C_Lα0 + C_Lα2 δ²  (or C_Nα − C_D0)
    Magnus    q d C_Npα p (v × x̂)   (negative C_Npα: the classical p x̂ × v direction)

and the moments about the centre of gravity

    overturning     q d V C_Mα (v × x̂),              C_Mα = C_Mα0 + C_Mα2 δ²  (> 0 overturning)
    pitch damping   q d² V (C_Mq + C_Mα̇) (h − (h·x̂) x̂)
    Magnus          q d² C_Mpα p (v − (v·x̂) x̂)
    spin damping    q d² V C_ℓp p x̂
    fin cant        q d V² C_ℓ0 x̂.

C.g. offset and trim (body-fixed; the re-entry roll note's eqs. 2, 3). With the
body-fixed transverse pair ŷ_b = cos φ â + sin φ b̂, ẑ_b = x̂ × ŷ_b (`body_axes`):

    c.g. offset c along ŷ_b     −c ŷ_b × F            (F the aerodynamic force)
    moment trim (β_t, α_t)      q d V² C_Mα (β_t ẑ_b − α_t ŷ_b)/(1 + β_t² + α_t²)^{1/2}.

The aerodynamic force acts on the axis, −c ŷ_b from the c.g.; the roll part of its
moment, −c F·ẑ_b, is +c q̄ A C_Nα α for the normal force of an angle of attack α (the
note's +c C_Nα α/d of eq. 2), and the drag adds a small transverse moment. The trim term
moves the zero of the overturning moment to the body-fixed yaw δ = β_t + iα_t; the
normal force stays C_Nα δ. The inertia stays diagonal (the offset's products of inertia,
O(m c²), are neglected as in the note). When c = 0 and the trim is zero neither term is
evaluated and the shipped cases are unchanged.

At small yaw and constant speed these reduce to the yaw–roll equations of `coupled`
(Murphy's ξ, μ; C_mα = C_Mα, C_mpα = C_Mpα, rate derivatives per p d/V, q d/V), which the
tests check. Density, speed of sound, wind, gravity (constant or inverse-square) and the
optional Coriolis acceleration come from the shared trajectory environment
(`_trajectory_env`; gravity may be 0). The run stops at impact with the ground at the
muzzle altitude (interpolated to y = 0; or at `ground_altitude` below the start, e.g. for
an entry launched downwards from altitude) or at `duration`.
"""

import dataclasses
from typing import ClassVar

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._aerodynamics import (
    AbstractCoefficient,
    Coefficient,
    as_real as _float,
    coefficient_at as _coef,
)
from .._atmosphere import ISA1976, AbstractAtmosphere
from .._checks import check_finite, check_positive, is_concrete
from .._custom_types import RealScalarLike
from .._jit import model_init, traced_once
from .._results import RESULTS
from .._vehicle import Vehicle
from ._trajectory_env import (
    STANDARD_GRAVITY,
    Coriolis,
    TrajectoryEnvironment,
    WindProfile,
    apex_height,
    check_environment,
    impact,
    summary_dict,
)
from .base import AbstractModel, RawSolution


def _check_coefficient(name, c):
    if not isinstance(c, AbstractCoefficient):
        check_finite(name, c, fix="Give a finite number, a MachTable or a MachAoaTable.")


class SixDofAerodynamics(eqx.Module):
    """Aerodynamic coefficients of the 6-DOF model (McCoy/BRL signs, per rad; rate
    derivatives per p d/V, q d/V). Each is a number, a [`jaxflight.MachTable`][] or a
    [`jaxflight.MachAoaTable`][] (Mach and total angle of attack).

    - `CD`: zero-yaw drag C_D0. `CD2`: yaw drag C_Dδ² (per rad², times sin²α_t).
    - `CLa`: lift slope C_Lα0; `CLa2`: its yaw term C_Lα2 (times sin²α_t). If `CLa` is
      `None`, C_Lα0 = `CNa` − C_D0.
    - `CNa`: normal-force slope, used only when `CLa` is `None`.
    - `CNpa`: Magnus force C_Npα. `Cma`: overturning moment C_Mα0 (> 0 overturning);
      `Cma2`: its yaw term. `Cmq`: pitch damping C_Mq + C_Mα̇. `Cmpa`: Magnus moment
      C_Mpα. `Clp`: spin damping C_ℓp. `Cl0`: fin-cant roll moment C_ℓ0.
    - `CNgd2`, `Cmgd2`, `Clgd4`: the Maple–Synge roll-orientation-dependent normal
      force C_Nγδ² (per rad³), moment C_mγδ² (per rad³) and induced roll C_ℓγδ⁴
      (per rad⁴) of a cruciform finned body, as in [`jaxflight.Aerodynamics`][] (module
      docstring for their 3-D form). Zero for a body of revolution.
    - `trim`: `(β_t, α_t)`, rad: a body-fixed moment trim δ_t = β_t + iα_t (the
      overturning moment vanishes at the trim yaw, the forces are unchanged; module
      docstring). Default `(0, 0)`: no trim.
    """

    CD: Coefficient = 0.0
    CD2: Coefficient = 0.0
    CLa: Coefficient | None = None
    CLa2: Coefficient = 0.0
    CNa: Coefficient = 0.0
    CNpa: Coefficient = 0.0
    Cma: Coefficient = 0.0
    Cma2: Coefficient = 0.0
    Cmq: Coefficient = 0.0
    Cmpa: Coefficient = 0.0
    Clp: Coefficient = 0.0
    Cl0: Coefficient = 0.0
    CNgd2: Coefficient = 0.0
    Cmgd2: Coefficient = 0.0
    Clgd4: Coefficient = 0.0
    trim: tuple = (0.0, 0.0)

    def __check_init__(self):
        if np.shape(self.trim) != (2,):
            raise ValueError(
                f"`trim` must be two values (beta_t, alpha_t) in rad, got {self.trim!r}."
            )
        check_finite("trim", self.trim, fix="Give the trim (beta_t, alpha_t) in rad.")
        for f in (
            "CD", "CD2", "CLa2", "CNa", "CNpa", "Cma", "Cma2", "Cmq", "Cmpa", "Clp", "Cl0",
            "CNgd2", "Cmgd2", "Clgd4",
        ):  # fmt: skip
            _check_coefficient(f, getattr(self, f))
        if self.CLa is not None:
            _check_coefficient("CLa", self.CLa)


class SixDofConfiguration(eqx.Module):
    """Dimensional configuration of a 6-DOF trajectory.

    **Arguments:**

    - `vehicle`: [`jaxflight.Vehicle`][] (diameter m, mass kg, I_x, I_y kg m²).
    - `aero`: [`jaxflight.SixDofAerodynamics`][].
    - `atmosphere`: density and speed of sound along the path (default ISA 1976).
    - `altitude`: muzzle altitude above sea level, m (default 0).
    - `wind`: constant wind `(w_x, w_y, w_z)`, m/s, trajectory frame (default calm),
      or a [`jaxflight.WindProfile`][].
    - `gravity`: gravitational acceleration at sea level g₀, m/s² (default 9.80665);
      `gravity_model`: `"constant"` (default) or `"inverse_square"`.
    - `coriolis`: [`jaxflight.Coriolis`][] or `None` (default: non-rotating earth).
    - `cg_offset`: c, m: the centre of gravity lies c off the axis along the body-fixed
      transverse direction ŷ_b (the non-rolling "right" â at roll angle φ = 0), so that
      the aerodynamic force rolls the body (module docstring). Default 0.
    - `ground_altitude`: altitude of the ground above sea level, m, at or below
      `altitude` (default `None`: the ground at the muzzle altitude). An entry starts
      high with the ground far below.

    Every numeric leaf (tables included) is differentiable. The modified point mass
    ([`jaxflight.ModifiedPointMass`][]) flies the same configuration.
    """

    vehicle: Vehicle
    aero: SixDofAerodynamics = SixDofAerodynamics()
    atmosphere: AbstractAtmosphere = ISA1976()
    altitude: Float[ArrayLike, ""] = 0.0
    wind: Float[ArrayLike, " 3"] | tuple[float, float, float] | WindProfile = (0.0, 0.0, 0.0)
    gravity: Float[ArrayLike, ""] = STANDARD_GRAVITY
    gravity_model: str = eqx.field(static=True, default="constant")
    coriolis: Coriolis | None = None
    cg_offset: Float[ArrayLike, ""] = 0.0
    ground_altitude: Float[ArrayLike, ""] | None = None

    def __check_init__(self):
        check_finite("cg_offset", self.cg_offset, fix="Give the c.g. offset c in m.")
        if self.ground_altitude is not None:
            check_finite("ground_altitude", self.ground_altitude, fix="Give it in m.")
            if is_concrete(self.ground_altitude) and is_concrete(self.altitude):
                g, h = np.asarray(self.ground_altitude), np.asarray(self.altitude)
                if np.any(g > h):
                    raise ValueError(
                        f"`ground_altitude` = {g.tolist()!r} m lies above the launch "
                        f"`altitude` = {h.tolist()!r} m; give the ground at or below the start."
                    )
        check_environment(
            self.atmosphere,
            self.altitude,
            self.wind,
            self.gravity,
            self.gravity_model,
            self.coriolis,
        )
        if not isinstance(self.aero, SixDofAerodynamics):
            raise TypeError(f"`aero` must be a SixDofAerodynamics, got {type(self.aero).__name__}.")


class SixDofLaunch(eqx.Module):
    """Launch condition at the muzzle: the 6-DOF model's initial state.

    **Arguments:**

    - `muzzle_velocity`: V₀, m/s (> 0). `elevation`: quadrant elevation θ₀, rad, in
      (−π/2, π/2). `azimuth`: ψ₀, rad, from x towards +z (right); default 0.
      The muzzle velocity is `V₀ (cos θ₀ cos ψ₀, sin θ₀, cos θ₀ sin ψ₀)`.
    - `twist`: rifling twist, calibers per turn, > 0 right-hand, < 0 left-hand; gives
      p₀ = 2π V₀/(twist · d). Or `roll_rate`: p₀, rad/s, directly. Give at most one
      (neither: p₀ = 0).
    - `yaw`: `(β, α)`, rad: the axis leaves the muzzle velocity direction by α up (in the
      vertical plane) and β to the right, x̂₀ ∝ ê_u + tan α ê_up + tan β ê_right.
    - `yaw_rate`: `(β̇, α̇)`, rad/s: the axis' initial angular rate, right and up
      (McCoy's "muzzle yaw rate"; Ex. 9.1 uses 25 rad/s).
    - `roll_angle`: φ₀, rad (default 0).
    """

    muzzle_velocity: Float[ArrayLike, ""]
    elevation: Float[ArrayLike, ""]
    azimuth: Float[ArrayLike, ""] = 0.0
    twist: Float[ArrayLike, ""] | None = None
    roll_rate: Float[ArrayLike, ""] | None = None
    yaw: tuple = (0.0, 0.0)
    yaw_rate: tuple = (0.0, 0.0)
    roll_angle: Float[ArrayLike, ""] = 0.0

    def __check_init__(self):
        check_positive("muzzle_velocity", self.muzzle_velocity, unit="m/s")
        check_finite("azimuth", self.azimuth)
        check_finite("elevation", self.elevation)
        if self.twist is not None and self.roll_rate is not None:
            raise ValueError("Give `twist` (calibers per turn) or `roll_rate` (rad/s), not both.")
        if self.twist is not None:
            check_finite("twist", self.twist)
            if is_concrete(self.twist) and np.any(np.abs(np.asarray(self.twist)) < 1.0):
                raise ValueError(
                    f"`twist` = {np.asarray(self.twist).tolist()!r} calibers per turn is not a "
                    "rifling twist; give calibers per turn (e.g. 20), > 0 right-hand."
                )
        for name in ("yaw", "yaw_rate"):
            if np.shape(getattr(self, name)) != (2,):
                raise ValueError(f"`{name}` must be two values (beta, alpha).")
            check_finite(name, getattr(self, name))
        if is_concrete(self.elevation):
            e = float(np.asarray(self.elevation))
            if not -np.pi / 2 < e < np.pi / 2:
                raise ValueError(
                    f"`elevation` = {e!r} rad is outside (−π/2, π/2); give the quadrant "
                    "elevation in rad (or `elevation_mil` in a case file, 6400 mil per turn)."
                )


#: The optional terms of the 6-DOF right-hand side (`SixDofParameters.terms`).
OPTIONAL_TERMS = ("maple_synge", "cg_offset", "trim")


class SixDofParameters(eqx.Module):
    """What the 6-DOF equations consume (SI): diameter (m), mass (kg), I_x, I_y (kg m²),
    the aerodynamics and the environment (air, wind, gravity, Coriolis along the path,
    `_trajectory_env.TrajectoryEnvironment`), the c.g. offset c (m) and the height of the
    ground above the muzzle (m; `None`: 0).

    `terms` (static) names the optional terms that may be nonzero, of `"maple_synge"`,
    `"cg_offset"` and `"trim"`; the right-hand side skips the others.
    [`SixDof.parameters`][jaxflight.SixDof] sets it from the configuration, where a zero
    that is not dispersed or differentiated is still a number (`static_parameters` again
    from the configuration as given, when the parameters were built inside a program, as
    `simulate` does). In a solve, an ensemble or under `jit` the leaves here are traced and
    a zero can no longer be recognised, so the default (all three) computes every term.
    Replace a leaf of this pytree directly (`eqx.tree_at`) only among the terms it names;
    change the configuration otherwise."""

    diameter: Float[Array, ""]
    mass: Float[Array, ""]
    Ix: Float[Array, ""]
    Iy: Float[Array, ""]
    aero: SixDofAerodynamics
    environment: TrajectoryEnvironment
    cg_offset: Float[ArrayLike, ""] = 0.0
    ground: Float[ArrayLike, ""] | None = None
    terms: frozenset[str] = eqx.field(static=True, default=frozenset(OPTIONAL_TERMS))


class SixDofSolution(eqx.Module):
    """Histories and impact point of one 6-DOF trajectory (or a batch, under `vmap`).

    **Fields** (`n` save times; SI; x downrange, y up, z right):

    - `time` (s), `position` (m, (n, 3)), `velocity` (m/s, (n, 3)), `axis` (unit x̂,
      (n, 3)), `roll_rate` p (rad/s), `roll_angle` φ (rad), `mach`, `total_aoa` α_t (rad),
      `yaw` (n, 2): `(β, α)` of the axis relative to the air-relative velocity, rad, to
      the right and up.
    - `valid`: True where the save time was reached before impact (later entries hold
      the impact state). `result`: [`jaxflight.RESULTS`][] code.
    - `stop_time` (s), `stop_state` (16): where the run ended (impact, interpolated).
    - `range`, `drift` (m, x and z at impact), `time_of_flight` (s), `max_height` (m
      above the muzzle), `impact_speed` (m/s), `impact_angle` (rad below horizontal),
      `max_total_aoa_deg` (deg, over the save points).
    - `state` (n, 16) and `stats`.
    """

    time: Float[Array, " n"]
    position: Float[Array, "n 3"]
    velocity: Float[Array, "n 3"]
    axis: Float[Array, "n 3"]
    roll_rate: Float[Array, " n"]
    roll_angle: Float[Array, " n"]
    mach: Float[Array, " n"]
    total_aoa: Float[Array, " n"]
    yaw: Float[Array, "n 2"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    stop_state: Float[Array, " 16"]
    range: Float[Array, ""]
    drift: Float[Array, ""]
    time_of_flight: Float[Array, ""]
    max_height: Float[Array, ""]
    impact_speed: Float[Array, ""]
    impact_angle: Float[Array, ""]
    max_total_aoa_deg: Float[Array, ""]
    state: Float[Array, "n 16"]
    stats: dict

    def summary(self) -> dict:
        """JSON-able summary of one (unbatched) trajectory, as `jaxflight simulate` prints."""
        return summary_dict(self, SixDof.summary_units)


def _cross(a, b):
    return jnp.stack(
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    )


def _total_aoa(sin2):
    """α_t from sin²α_t, with a finite derivative at zero yaw (where it is held at 0).
    As `atan2(sin α_t, cos α_t)` (α_t ≤ π/2 here): the same value as `arcsin`, cheaper on
    a CPU."""
    small = sin2 < 1e-20
    s2 = jnp.where(small, 0.25, sin2)
    return jnp.where(small, 0.0, jnp.arctan2(jnp.sqrt(s2), jnp.sqrt(jnp.maximum(1.0 - s2, 0.0))))


def _depends_on_aoa(aero) -> bool:
    """Whether any coefficient of `aero` is a table over the angle of attack."""
    return any(
        getattr(getattr(aero, f.name), "depends_on_aoa", False) for f in dataclasses.fields(aero)
    )


def _is_zero(c) -> bool:
    """True for a coefficient that is a concrete zero number (its terms can be skipped)."""
    if isinstance(c, AbstractCoefficient) or not is_concrete(c):
        return False
    return bool(np.all(np.asarray(c) == 0.0))


def has_roll_orientation_terms(aero: SixDofAerodynamics) -> bool:
    """Whether the Maple–Synge roll-orientation terms of `aero` are (possibly) nonzero."""
    return not all(_is_zero(getattr(aero, k)) for k in ("CNgd2", "Cmgd2", "Clgd4"))


def maple_synge_terms(v, x_hat, reference, roll_angle, q, d, coefficients):
    """Force (N) and moment (N m) of the Maple–Synge roll-orientation-dependent terms
    (module docstring): `v` air-relative velocity (m/s), `x_hat` the unit axis,
    `reference` the non-rolling transverse vector ê, `roll_angle` φ (rad), `q` = ρS/2
    (kg/m), `d` (m), `coefficients` = (C_Nγδ², C_mγδ², C_ℓγδ⁴) at the local Mach and
    angle of attack."""
    cn, cm, cl = coefficients
    a_hat = reference - jnp.sum(reference * x_hat) * x_hat
    a_hat = a_hat / jnp.sqrt(jnp.sum(a_hat * a_hat))
    b_hat = _cross(x_hat, a_hat)
    speed2 = jnp.sum(v * v)
    xi = (jnp.sum(v * a_hat) + 1j * jnp.sum(v * b_hat)) / jnp.sqrt(speed2)
    z = jnp.exp(1j * roll_angle)
    z4 = (z * z) ** 2
    c3 = jnp.conj(xi) ** 3 * z4
    ic3 = 1j * c3
    x2 = xi * xi
    induced = jnp.imag(x2 * x2 * jnp.conj(z4))
    force = q * speed2 * cn * (jnp.real(c3) * a_hat + jnp.imag(c3) * b_hat)
    moment = (
        q
        * d
        * speed2
        * (cm * (jnp.real(ic3) * a_hat + jnp.imag(ic3) * b_hat) + cl * induced * x_hat)
    )
    return force, moment


def optional_terms(config: "SixDofConfiguration") -> frozenset[str]:
    """The optional terms (`OPTIONAL_TERMS`) that `config` may need: those whose
    coefficients or offset are not concrete zeros."""
    possible = (
        has_roll_orientation_terms(config.aero),
        not _is_zero(config.cg_offset),
        has_trim(config.aero),
    )
    return frozenset(name for name, p in zip(OPTIONAL_TERMS, possible) if p)


def has_trim(aero: SixDofAerodynamics) -> bool:
    """Whether the moment trim of `aero` is (possibly) nonzero."""
    return not all(_is_zero(t) for t in aero.trim)


def body_axes(x_hat, reference, roll_angle):
    """The body-fixed transverse pair `(ŷ_b, ẑ_b)` (unit vectors): with the non-rolling
    â = ê/|ê| (ê's part normal to x̂) and b̂ = x̂ × â, ŷ_b = cos φ â + sin φ b̂ and
    ẑ_b = x̂ × ŷ_b = cos φ b̂ − sin φ â (body "right" and "down" at φ = 0)."""
    a_hat = reference - jnp.sum(reference * x_hat) * x_hat
    a_hat = a_hat / jnp.sqrt(jnp.sum(a_hat * a_hat))
    b_hat = _cross(x_hat, a_hat)
    c, s = jnp.cos(roll_angle), jnp.sin(roll_angle)
    return c * a_hat + s * b_hat, c * b_hat - s * a_hat


def cg_offset_moment(force, y_body, offset):
    """Moment (N m) about the c.g. of the aerodynamic `force` (N, acting on the axis) when
    the c.g. lies `offset` c (m) along ŷ_b: the axis is at −c ŷ_b from the c.g., so
    M = −c ŷ_b × F. Its roll part x̂·M = −c F·ẑ_b: the normal force −q̄ A C_Nα α ẑ_b
    of an angle of attack α gives +c q̄ A C_Nα α, the re-entry note's eq. (2) term."""
    return -offset * _cross(y_body, force)


def trim_moment(q, d, speed2, cma, trim, y_body, z_body):
    """The moment (N m) that moves the zero of the overturning moment to the trim:
    with n̂_t = (x̂ + β_t ŷ_b + α_t ẑ_b)/N, N = (1 + β_t² + α_t²)^{1/2}, the
    overturning moment becomes q d V² C_Mα (v̂ − n̂_t) × x̂, which vanishes where the
    air velocity points along n̂_t (body-axis yaw δ = (v + iw)/u = β_t + iα_t); the
    added part is q d V² C_Mα (β_t ẑ_b − α_t ŷ_b)/N. `q` = ρS/2 (kg/m), `d` (m),
    `speed2` V² (m²/s²), `cma` C_Mα, `trim` (β_t, α_t) in rad."""
    beta_t, alpha_t = (_float(x) for x in trim)
    norm = jnp.sqrt(1.0 + beta_t**2 + alpha_t**2)
    return q * d * speed2 * cma * (beta_t * z_body - alpha_t * y_body) / norm


def six_dof_rhs(
    t: RealScalarLike, y: Float[ArrayLike, " 16"], params: SixDofParameters
) -> Float[Array, " 16"]:
    """d/dt of `[x, y, z, u_x, u_y, u_z, x̂_x, x̂_y, x̂_z, h_x, h_y, h_z, φ, ê_x, ê_y, ê_z]`
    (m, m/s, 1, rad/s, rad, 1): McCoy's rigid-body equations, the Maple–Synge terms when
    the aerodynamics has them, and the transport of the non-rolling reference ê (module
    docstring), with the c.g.-offset and trim moments when the configuration has them."""
    u, axis, h = y[3:6], y[6:9], y[9:12]
    x_hat = axis / jnp.sqrt(jnp.sum(axis * axis))
    env = params.environment
    rho, mach_den = env.air(y[1])
    v = u - env.wind_at(y[1])
    speed2 = jnp.sum(v * v)
    speed = jnp.sqrt(speed2)
    v_axial = jnp.sum(v * x_hat)
    v_cross_x = _cross(v, x_hat)  # |v × x̂| = V sin α_t
    sin2 = jnp.sum(v_cross_x * v_cross_x) / speed2
    a = params.aero
    # α_t enters only through tables over the angle of attack (trace-time test).
    aoa = _total_aoa(sin2) if _depends_on_aoa(a) else jnp.zeros_like(sin2)
    mach = speed / mach_den

    def c(coefficient):
        return _coef(coefficient, mach, aoa)

    cd0 = c(a.CD)
    cd = cd0 + c(a.CD2) * sin2
    cla0 = c(a.CNa) - cd0 if a.CLa is None else c(a.CLa)
    cla = cla0 + c(a.CLa2) * sin2
    cma = c(a.Cma) + c(a.Cma2) * sin2
    d = params.diameter
    spin = (params.Iy / params.Ix) * jnp.sum(h * x_hat)
    q = 0.5 * rho * jnp.pi * d**2 / 4  # ρ S / 2
    force = q * (
        -cd * speed * v + cla * (speed2 * x_hat - v_axial * v) + d * c(a.CNpa) * spin * v_cross_x
    )
    h_axial = jnp.sum(h * x_hat)
    moment = (
        q
        * d
        * (
            speed * cma * v_cross_x
            + d * speed * c(a.Cmq) * (h - h_axial * x_hat)
            + d * c(a.Cmpa) * spin * (v - v_axial * x_hat)
            + (d * speed * c(a.Clp) * spin + speed2 * c(a.Cl0)) * x_hat
        )
    )
    reference = y[13:16]
    terms = params.terms
    if "maple_synge" in terms and has_roll_orientation_terms(a):
        ms = (c(a.CNgd2), c(a.Cmgd2), c(a.Clgd4))
        f_ms, m_ms = maple_synge_terms(v, x_hat, reference, y[12], q, d, ms)
        force = force + f_ms
        moment = moment + m_ms
    offset = "cg_offset" in terms and not _is_zero(params.cg_offset)
    trimmed = "trim" in terms and has_trim(a)
    if offset or trimmed:
        y_b, z_b = body_axes(x_hat, reference, y[12])
        if offset:
            moment = moment + cg_offset_moment(force, y_b, params.cg_offset)
        if trimmed:
            moment = moment + trim_moment(q, d, speed2, cma, a.trim, y_b, z_b)
    accel = force / params.mass + env.acceleration(y[:3], u)
    dh = moment / params.Iy
    daxis = _cross(h, x_hat)
    dref = -jnp.sum(reference * daxis) * x_hat  # no roll about the axis
    return jnp.concatenate([u, accel, daxis, dh, spin[None], dref])


def _reference(x_hat):
    """The non-rolling reference ê at the muzzle: horizontal, to the right of the axis
    (x̂ × ŷ normalised; ẑ for a vertical axis), so that b̂ = x̂ × ê points "down"."""
    right = _cross(x_hat, jnp.array([0.0, 1.0, 0.0], dtype=x_hat.dtype))
    norm = jnp.sqrt(jnp.sum(right * right))
    vertical = norm < 1e-12
    fallback = jnp.array([0.0, 0.0, 1.0], dtype=x_hat.dtype)
    return jnp.where(vertical, fallback, right / jnp.where(vertical, 1.0, norm))


def _yaw_angles(vel, axis, wind):
    """Total angle of attack and `(β, α)` of the axis relative to the air velocity."""
    v = vel - wind
    v_hat = v / jnp.linalg.norm(v, axis=-1, keepdims=True)
    x_hat = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    cos_a = jnp.clip(jnp.sum(v_hat * x_hat, axis=-1), -1.0, 1.0)
    total = jnp.arctan2(jnp.linalg.norm(jnp.cross(v_hat, x_hat), axis=-1), cos_a)
    # Local frame: ê_right = v̂ × ŷ / |·| (horizontal, to the right), ê_up = ê_right × v̂.
    up = jnp.zeros_like(v_hat).at[..., 1].set(1.0)
    right = jnp.cross(v_hat, up)
    right = right / jnp.linalg.norm(right, axis=-1, keepdims=True)
    upv = jnp.cross(right, v_hat)
    beta = jnp.arctan2(jnp.sum(x_hat * right, axis=-1), cos_a)
    alpha = jnp.arctan2(jnp.sum(x_hat * upv, axis=-1), cos_a)
    return total, jnp.stack([beta, alpha], axis=-1)


class SixDof(AbstractModel):
    """6-DOF rigid-body trajectory in McCoy's axis-vector form (module docstring for the
    equations and why this form). Configuration [`jaxflight.SixDofConfiguration`][],
    initial state [`jaxflight.SixDofLaunch`][], solution [`jaxflight.SixDofSolution`][];
    right-hand side [`jaxflight.six_dof_rhs`][].

    Step: an adaptive solver follows the fast epicyclic mode, ω_F ≈ (I_x/I_y) p for a
    gyroscopically stiff shell (≈ 1,800 rad/s for the .308 bullet at the muzzle, where
    p ≈ 16,300 rad/s); the spin itself sets no step. With Maple–Synge coefficients
    (finned bodies) the forces depend on the roll orientation e^{4iφ}, so the step must
    also resolve the roll angle: a quarter of a fin-roll cycle, 4p, which for a slowly
    rolling finned missile (Table 1: p of a few rad/s) is far slower than its pitch
    frequency and costs nothing; a shell has no such terms and keeps the step above.
    """

    name: ClassVar[str] = "six_dof"
    state_names: ClassVar[tuple[str, ...]] = (
        "x", "y", "z", "ux", "uy", "uz", "axis_x", "axis_y", "axis_z", "hx", "hy", "hz",
        "roll_angle", "ref_x", "ref_y", "ref_z",
    )  # fmt: skip
    state_units: ClassVar[tuple[str, ...]] = (
        "m", "m", "m", "m/s", "m/s", "m/s", "1", "1", "1", "rad/s", "rad/s", "rad/s", "rad",
        "1", "1", "1",
    )  # fmt: skip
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

    def parameters(self, config: SixDofConfiguration) -> SixDofParameters:
        if not isinstance(config, SixDofConfiguration):
            raise TypeError(
                f"The six_dof model needs a SixDofConfiguration, got {type(config).__name__}."
            )
        v = config.vehicle
        return SixDofParameters(
            diameter=_float(v.diameter),
            mass=_float(v.mass),
            Ix=_float(v.Ix),
            Iy=_float(v.Iy),
            aero=config.aero,
            environment=TrajectoryEnvironment.from_config(config),
            cg_offset=config.cg_offset,
            ground=None
            if config.ground_altitude is None
            else _float(config.ground_altitude) - _float(config.altitude),
            terms=optional_terms(config),
        )

    def static_parameters(self, params, config):
        return dataclasses.replace(params, terms=optional_terms(config))

    def init(self, params: SixDofParameters, initial: SixDofLaunch):
        v0 = _float(initial.muzzle_velocity)
        e, az = _float(initial.elevation), _float(initial.azimuth)
        e_u = jnp.stack([jnp.cos(e) * jnp.cos(az), jnp.sin(e), jnp.cos(e) * jnp.sin(az)])
        e_right = jnp.stack([-jnp.sin(az), jnp.zeros_like(az), jnp.cos(az)])
        e_up = _cross(e_right, e_u)
        beta, alpha = (_float(x) for x in initial.yaw)
        axis = e_u + jnp.tan(alpha) * e_up + jnp.tan(beta) * e_right
        x_hat = axis / jnp.sqrt(jnp.sum(axis * axis))
        bdot, adot = (_float(x) for x in initial.yaw_rate)
        rate = adot * e_up + bdot * e_right
        rate = rate - jnp.sum(rate * x_hat) * x_hat  # ẋ̂ ⊥ x̂
        if initial.twist is not None:
            p0 = 2 * jnp.pi * v0 / (_float(initial.twist) * params.diameter)
        elif initial.roll_rate is not None:
            p0 = _float(initial.roll_rate)
        else:
            p0 = jnp.zeros_like(v0)
        h = _cross(x_hat, rate) + (params.Ix / params.Iy) * p0 * x_hat
        zero = jnp.zeros_like(v0)
        return jnp.concatenate(
            [
                jnp.stack([zero, zero, zero]),
                v0 * e_u,
                x_hat,
                h,
                _float(initial.roll_angle)[None],
                _reference(x_hat),
            ]
        )

    def check_initial(self, params, initial, aoa_limit):
        super().check_initial(params, initial, aoa_limit)
        y0 = model_init(self, params, initial)
        if is_concrete(y0) and not np.all(np.isfinite(np.asarray(y0))):
            raise ValueError("The initial state is not finite; check the launch values.")

    def to_independent(self, params, time):
        return time

    def independent_rate(self, params):
        return jnp.ones_like(params.environment.gravity)

    def vector_field(self, t, y, params):
        return _six_dof_rhs_program(t, y, params)

    def stop_events(self, params, aoa_limit):
        sin2_limit = jnp.sin(jnp.minimum(aoa_limit, jnp.pi / 2)) ** 2

        def ground(t, y, args, **kwargs):
            return y[1] if params.ground is None else y[1] - params.ground

        def diverged(t, y, args, **kwargs):
            v = y[3:6] - params.environment.wind_at(y[1])
            x_hat = y[6:9] / jnp.linalg.norm(y[6:9])
            vx = _cross(v, x_hat)
            beyond = jnp.sum(vx * vx) > sin2_limit * jnp.sum(v * v)
            backwards = jnp.sum(v * x_hat) < 0
            return beyond | (backwards & (aoa_limit < jnp.pi / 2)) | ~jnp.all(jnp.isfinite(y))

        return diffrax.Event(
            (ground, diverged),
            root_finder=optx.Newton(rtol=1e-10, atol=1e-10),
            direction=(False, None),
        )

    def stop_result(self, params, t_stop, y_stop):
        v = y_stop[3:6] - params.environment.wind_at(y_stop[1])
        x_hat = y_stop[6:9] / jnp.linalg.norm(y_stop[6:9])
        vx = _cross(v, x_hat)
        sin2 = jnp.sum(vx * vx) / jnp.sum(v * v)
        height = y_stop[1] if params.ground is None else y_stop[1] - params.ground
        landed = jnp.abs(height) <= 1e-6 * (1.0 + jnp.abs(y_stop[0]))
        result = RESULTS.where(landed & jnp.isfinite(sin2), RESULTS.successful, RESULTS.diverged)
        return RESULTS.where(jnp.all(jnp.isfinite(y_stop)), result, RESULTS.nonfinite)

    def final_result(self, params, t_stop, y_stop):
        return RESULTS.max_duration

    def solution(self, params: SixDofParameters, raw: RawSolution) -> SixDofSolution:
        pos, vel, axis, h = raw.y[:, :3], raw.y[:, 3:6], raw.y[:, 6:9], raw.y[:, 9:12]
        x_hat = axis / jnp.linalg.norm(axis, axis=1, keepdims=True)
        env = params.environment
        wind = env.wind_at(pos[:, 1])
        air = vel - wind
        sound = env.atmosphere.speed_of_sound(env.height(pos[:, 1]))
        mach = jnp.linalg.norm(air, axis=1) / sound
        total, yaw = _yaw_angles(vel, axis, wind)
        ys = raw.y_stop
        return SixDofSolution(
            time=raw.t,
            position=pos,
            velocity=vel,
            axis=x_hat,
            roll_rate=(params.Iy / params.Ix) * jnp.sum(h * x_hat, axis=1),
            roll_angle=raw.y[:, 12],
            mach=mach,
            total_aoa=total,
            yaw=yaw,
            valid=raw.valid,
            result=raw.result,
            stop_time=raw.t_stop,
            stop_state=ys,
            time_of_flight=raw.t_stop,
            max_height=apex_height(raw),
            **impact(ys),
            max_total_aoa_deg=jnp.degrees(jnp.max(jnp.where(raw.valid, total, 0.0))),
            state=raw.y,
            stats=raw.stats,
        )

    def summaries(self, solution: SixDofSolution) -> dict[str, Array]:
        return {k: getattr(solution, k) for k in self.summary_units}


_six_dof_rhs_program = traced_once(six_dof_rhs)

"""Configuration (vehicle + flight + aerodynamics) and its Murphy nondimensional form."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float

from ._aerodynamics import Aerodynamics
from ._flight import FlightCondition
from ._jit import eager_jit
from ._vehicle import Vehicle


class NondimensionalParameters(eqx.Module):
    """Murphy's nondimensional parameters: what every right-hand side consumes.

    Independent variable: arclength `s` in calibers, `ds/dt = V/d`. Starred
    coefficients `C* = (ρ A d / 2m) C` (cruciform paper eq. 2.10). All fields are
    scalar (or broadcastable, for batched ensembles) JAX arrays, so this pytree is what
    `vmap` maps over and what `grad` differentiates.

    **Fields:**

    - `kt2` = k_t⁻² = m d²/I_y, `ka2` = k_a⁻² = m d²/I_x, `inertia_ratio` = I_x/I_y.
    - `CNa, CD, Cma, Cmq, Cmad, Cmpa, CNgd2, Cmgd2, Cl0, Clp, Clgd4`: starred
      coefficients. `Cmq` here is the coefficient of μ, i.e. C*_mq = (C_mq + C_mα̇)* − C*_mα̇.
    - `trim_re`, `trim_im`: body-frame trim angle ξ_T (rad), stored as two reals so the
      pytree stays real (diffrax's complex support is experimental); see `trim`.
    - `path_rate`: flight-path turning rate per caliber, `θ̇ d/V` (rad/cal).
    - `diameter` (m), `speed` (m/s at s = 0), `sound_speed` (m/s or NaN when unknown).
    """

    kt2: Float[ArrayLike, "*#b"]
    ka2: Float[ArrayLike, "*#b"]
    inertia_ratio: Float[ArrayLike, "*#b"]
    CNa: Float[ArrayLike, "*#b"]
    CD: Float[ArrayLike, "*#b"]
    Cma: Float[ArrayLike, "*#b"]
    Cmq: Float[ArrayLike, "*#b"]
    Cmad: Float[ArrayLike, "*#b"]
    Cmpa: Float[ArrayLike, "*#b"]
    CNgd2: Float[ArrayLike, "*#b"]
    Cmgd2: Float[ArrayLike, "*#b"]
    Cl0: Float[ArrayLike, "*#b"]
    Clp: Float[ArrayLike, "*#b"]
    Clgd4: Float[ArrayLike, "*#b"]
    trim_re: Float[ArrayLike, "*#b"]
    trim_im: Float[ArrayLike, "*#b"]
    path_rate: Float[ArrayLike, "*#b"]
    diameter: Float[ArrayLike, "*#b"]
    speed: Float[ArrayLike, "*#b"]
    sound_speed: Float[ArrayLike, "*#b"]

    @property
    def trim(self) -> Complex[Array, "*b"]:
        """Body-frame trim angle ξ_T, complex, rad."""
        return self.trim_re + 1j * self.trim_im

    # --- time <-> arclength (exact for V = V0 exp(-CD* s)) -----------------------------
    def time_of(self, s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Time (s) at arclength `s` (calibers): `t = (d/V₀)(e^{C_D* s} − 1)/C_D*`."""
        s = jnp.asarray(s)
        scale = self.diameter / self.speed
        drag = self.CD
        nodrag = drag == 0.0
        safe = jnp.where(nodrag, 1.0, drag)
        return scale * jnp.where(nodrag, s, jnp.expm1(safe * s) / safe)

    def arclength_of(self, t: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Arclength (calibers) reached at time `t` (s); inverse of `time_of`."""
        u = jnp.asarray(t) * self.speed / self.diameter
        drag = self.CD
        nodrag = drag == 0.0
        safe = jnp.where(nodrag, 1.0, drag)
        return jnp.where(nodrag, u, jnp.log1p(safe * u) / safe)

    def speed_at(self, s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Airspeed (m/s) at arclength `s`: `V₀ exp(−C_D* s)`."""
        return self.speed * jnp.exp(-self.CD * jnp.asarray(s))

    # --- dimensional <-> Murphy roll rate ----------------------------------------------
    def pbar_of(
        self, roll_rate: Float[ArrayLike, "*n"], s: Float[ArrayLike, "*n"] = 0.0
    ) -> Float[Array, "*n"]:
        """p̄ = p d/V from roll rate p (rad/s) at arclength `s`."""
        return roll_rate * self.diameter / self.speed_at(s)

    def roll_rate_of(
        self, pbar: Float[ArrayLike, "*n"], s: Float[ArrayLike, "*n"] = 0.0
    ) -> Float[Array, "*n"]:
        """Roll rate p (rad/s) from p̄ = p d/V at arclength `s`."""
        return pbar * self.speed_at(s) / self.diameter

    def epicyclic_rates(
        self, pbar: Float[ArrayLike, "*n"]
    ) -> tuple[Float[Array, "*n"], Float[Array, "*n"]]:
        """Epicyclic rates φ'₁, φ'₂ (rad/cal) at spin p̄ (eq. 3.8 in arclength).

        `φ'₁,₂ = ½[P ± √(P² − 4M)]`, `P = (I_x/I_y) p̄`, `M = k_t⁻² C*_mα`; 1 is the
        nutation (fast, +) root. For a gyroscopically unstable case (P² < 4M) the root is
        complex; the real part is returned.
        """
        big_p = self.inertia_ratio * pbar
        m = self.kt2 * self.Cma
        disc = big_p**2 - 4 * m
        root = jnp.sqrt(jnp.maximum(disc, 0.0))
        return 0.5 * (big_p + root), 0.5 * (big_p - root)


class Configuration(eqx.Module):
    """A vehicle in a flight condition with its aerodynamics: the physical parameters.

    **Arguments:**

    - `vehicle`: [`jaxflight.Vehicle`][] (SI).
    - `flight`: [`jaxflight.FlightCondition`][].
    - `aero`: [`jaxflight.Aerodynamics`][].

    Differentiable end to end: `jax.grad` with respect to any leaf of this pytree flows
    through [`jaxflight.Configuration.nondimensional`][] into the right-hand sides.
    """

    vehicle: Vehicle
    flight: FlightCondition
    aero: Aerodynamics

    def nondimensional(self) -> NondimensionalParameters:
        """Murphy nondimensional parameters (coefficients at the flight Mach number)."""
        return _nondimensional(self)


@eager_jit  # one program instead of ~15 eager operations
def _nondimensional(config: Configuration) -> NondimensionalParameters:
    v, f = config.vehicle, config.flight
    mach = None if f.sound_speed is None else f.mach
    a = config.aero.at(mach)
    d = jnp.asarray(v.diameter, dtype=jnp.result_type(float))
    m = jnp.asarray(v.mass, dtype=jnp.result_type(float))
    star = jnp.asarray(f.density) * v.area * d / (2 * m)
    speed = jnp.asarray(f.speed, dtype=jnp.result_type(float))
    return NondimensionalParameters(
        kt2=m * d**2 / v.Iy,
        ka2=m * d**2 / v.Ix,
        inertia_ratio=jnp.asarray(v.Ix, dtype=jnp.result_type(float)) / v.Iy,
        CNa=star * a.CNa,
        CD=star * a.CD,
        Cma=star * a.Cma,
        Cmq=star * (a.Cmq - a.Cmad),
        Cmad=star * a.Cmad,
        Cmpa=star * a.Cmpa,
        CNgd2=star * a.CNgd2,
        Cmgd2=star * a.Cmgd2,
        Cl0=star * a.Cl0,
        Clp=star * a.Clp,
        Clgd4=star * a.Clgd4,
        trim_re=jnp.real(a.trim),
        trim_im=jnp.imag(a.trim),
        path_rate=jnp.asarray(f.path_angle_rate, dtype=jnp.result_type(float)) * d / speed,
        diameter=d,
        speed=speed,
        sound_speed=jnp.asarray(
            jnp.nan if f.sound_speed is None else f.sound_speed, dtype=jnp.result_type(float)
        ),
    )

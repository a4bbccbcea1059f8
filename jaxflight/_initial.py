"""Initial states: direct (ξ, dξ/dt) or modal (k₁, k₂, θ₁, θ₂), plus roll angle and rate."""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._checks import check_finite, check_positive
from ._jit import eager_jit
from ._parameters import NondimensionalParameters


def roll_rate_from_twist(
    twist: Float[ArrayLike, "*b"], speed: Float[ArrayLike, "*b"], diameter: Float[ArrayLike, "*b"]
) -> Float[Array, "*b"]:
    """Roll rate p (rad/s) of a projectile leaving a barrel of twist `twist` (calibers/turn).

    `p = 2π V / (twist · d)` with V in m/s and d in m.
    """
    check_positive("twist", twist, unit="calibers per turn")
    return 2 * jnp.pi * jnp.asarray(speed) / (jnp.asarray(twist) * jnp.asarray(diameter))


class AbstractInitialState(eqx.Module):
    """An initial state; `resolve` turns it into `(ξ, ξ', φ, p̄)` in Murphy variables.

    Fields are scalars for one run, or arrays of a batch of runs (the ensemble engine's
    samples); `resolve` broadcasts them.
    """

    roll_angle: eqx.AbstractVar[Float[ArrayLike, "..."]]
    roll_rate: eqx.AbstractVar[Float[ArrayLike, "..."]]

    @abc.abstractmethod
    def resolve(self, params: NondimensionalParameters):
        """`(ξ, ξ' = (d/V) dξ/dt, φ, p̄ = p d/V)` at s = 0."""


class DirectInitialState(AbstractInitialState):
    """Initial state given directly.

    **Arguments:**

    - `xi`: complex angle of attack ξ = β + iα in the non-rolling frame, rad.
    - `xi_rate`: dξ/dt, rad/s (complex).
    - `roll_angle`: φ, rad. `roll_rate`: p, rad/s.
    """

    xi: complex | ArrayLike
    xi_rate: complex | ArrayLike
    roll_angle: Float[ArrayLike, "..."] = 0.0
    roll_rate: Float[ArrayLike, "..."] = 0.0

    def __check_init__(self):
        fix = "Initial states must be finite numbers."
        for name in ("xi", "xi_rate", "roll_angle", "roll_rate"):
            check_finite(name, getattr(self, name), fix=fix)

    def resolve(self, params):
        xi = jnp.asarray(self.xi) + 0j
        dxi = (jnp.asarray(self.xi_rate) + 0j) * params.diameter / params.speed
        pbar = params.pbar_of(jnp.asarray(self.roll_rate) * 1.0)
        return xi, dxi, jnp.asarray(self.roll_angle) * 1.0, pbar


class ModalInitialState(AbstractInitialState):
    """Initial state by modal amplitudes and phases (cruciform paper eqs. 3.7, 3.8).

    `K_j = k_j e^{iθ_j}`, `ξ(0) = K₁ + K₂`, `dξ/dt(0) = i(ω₁K₁ + ω₂K₂)` with the
    nutation (1) and precession (2) frequencies ω₁,₂ of eq. 3.8 at the initial roll rate.

    **Arguments:**

    - `k1`, `k2`: nutation and precession amplitudes, rad (≥ 0).
    - `theta1`, `theta2`: their phases, rad.
    - `roll_angle`: φ₀, rad. `roll_rate`: p₀, rad/s.
    """

    k1: Float[ArrayLike, "..."] = 0.0
    k2: Float[ArrayLike, "..."] = 0.0
    theta1: Float[ArrayLike, "..."] = 0.0
    theta2: Float[ArrayLike, "..."] = 0.0
    roll_angle: Float[ArrayLike, "..."] = 0.0
    roll_rate: Float[ArrayLike, "..."] = 0.0

    def __check_init__(self):
        fix = "Initial states must be finite numbers."
        for name in ("k1", "k2", "theta1", "theta2", "roll_angle", "roll_rate"):
            check_finite(name, getattr(self, name), fix=fix)

    def modal_vectors(self):
        """`(K₁, K₂)`, complex, rad."""
        return self.k1 * jnp.exp(1j * jnp.asarray(self.theta1)), self.k2 * jnp.exp(
            1j * jnp.asarray(self.theta2)
        )

    def resolve(self, params):
        return _resolve_modal(self, params)


@eager_jit  # one program instead of ~10 eager operations
def _resolve_modal(initial: ModalInitialState, params):
    pbar = params.pbar_of(jnp.asarray(initial.roll_rate) * 1.0)
    w1, w2 = params.epicyclic_rates(pbar)
    k1, k2 = initial.modal_vectors()
    return k1 + k2, 1j * (w1 * k1 + w2 * k2), jnp.asarray(initial.roll_angle) * 1.0, pbar

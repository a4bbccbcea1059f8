"""Abstract yaw–roll model."""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._parameters import NondimensionalParameters


def pack(xi, mu, phi, pbar):
    """Real state `[Re ξ, Im ξ, Re μ, Im μ, φ, p̄]` from complex ξ, μ."""
    return jnp.stack([jnp.real(xi), jnp.imag(xi), jnp.real(mu), jnp.imag(mu), phi, pbar])


def unpack(y):
    """Inverse of `pack`: `(ξ, μ, φ, p̄)`. Works on `(6, ...)` batched states."""
    return y[0] + 1j * y[1], y[2] + 1j * y[3], y[4], y[5]


class AbstractModel(eqx.Module):
    """A yaw–roll model: a pure right-hand side in arclength plus its state layout.

    Every concrete model has a real state vector of length 6 and implements:

    - `vector_field(s, y, params)`: dy/ds, with `s` in calibers and `params` the
      [`jaxflight.NondimensionalParameters`][]. Pure; shared by [`jaxflight.simulate`][],
      ensembles and fits.
    - `initial_state(params, xi, dxi_ds, roll_angle, pbar)`: the state at s = 0 from the
      complex angle of attack ξ, its arclength rate ξ' = (d/V) dξ/dt, roll angle φ and
      spin p̄ = p d/V.
    - `observe(s, y, params)`: `(ξ, ξ', φ, p̄)` from a state.
    """

    name: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def vector_field(
        self, s: Float[Array, ""], y: Float[Array, " 6"], params: NondimensionalParameters
    ) -> Float[Array, " 6"]:
        """dy/ds."""

    @abc.abstractmethod
    def initial_state(self, params: NondimensionalParameters, xi, dxi_ds, roll_angle, pbar):
        """State at s = 0."""

    @abc.abstractmethod
    def observe(self, s, y, params: NondimensionalParameters):
        """`(ξ, ξ', φ, p̄)` at state `y`."""

    def total_aoa(self, s, y, params: NondimensionalParameters):
        """Total angle of attack |ξ| (rad) at state `y`."""
        return jnp.abs(self.observe(s, y, params)[0])

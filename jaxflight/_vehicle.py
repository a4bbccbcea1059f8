"""Mass properties of an axially symmetric vehicle."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import ArrayLike, Float

from ._checks import check_positive


class Vehicle(eqx.Module):
    """Reference geometry and mass properties (SI).

    **Arguments:**

    - `diameter`: reference diameter d, m (reference area A = π d²/4).
    - `mass`: m, kg.
    - `Ix`: axial (polar) moment of inertia, kg m².
    - `Iy`: transverse moment of inertia about the centre of gravity, kg m².

    All fields are differentiable leaves.
    """

    diameter: Float[ArrayLike, ""]
    mass: Float[ArrayLike, ""]
    Ix: Float[ArrayLike, ""]
    Iy: Float[ArrayLike, ""]

    def __check_init__(self):
        fix = "Give SI values: diameter in m, mass in kg, inertias in kg m^2."
        check_positive("diameter", self.diameter, unit="m", fix=fix)
        check_positive("mass", self.mass, unit="kg", fix=fix)
        check_positive("Ix", self.Ix, unit="kg m^2", fix=fix)
        check_positive("Iy", self.Iy, unit="kg m^2", fix=fix)

    @property
    def area(self):
        """Reference area A = π d²/4, m²."""
        return jnp.pi * jnp.asarray(self.diameter) ** 2 / 4

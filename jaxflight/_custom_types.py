"""Type aliases shared by the package (jaxtyping)."""

from typing import TypeAlias

import numpy as np
from jaxtyping import Array, ArrayLike, Complex, Float, Shaped

RealScalarLike: TypeAlias = float | int | np.floating | Float[ArrayLike, ""]
ComplexScalarLike: TypeAlias = complex | float | int | np.number | Shaped[ArrayLike, ""]
FloatScalar: TypeAlias = Float[Array, ""]
FloatVector: TypeAlias = Float[Array, " n"]
ComplexVector: TypeAlias = Complex[Array, " n"]

__all__ = [
    "RealScalarLike",
    "ComplexScalarLike",
    "FloatScalar",
    "FloatVector",
    "ComplexVector",
]

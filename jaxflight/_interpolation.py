"""`Hermite`: piecewise cubic Hermite interpolation of a solution through its step points.

The dense output handed to a model's `solution` (`RawSolution.interpolation`): `simulate`
saves the state at every accepted step and `Hermite` interpolates it with the vector
field at the two ends of the step that holds `t` (evaluated on demand: two right-hand
sides per call). Fourth-order accurate in the step, exact for cubic motion (the vacuum
parabola); it replaces diffrax's dense output, whose buffer of every step's stages
(Dopri8: 18 state vectors a step) cost ~2× the integration time of a 6-DOF ensemble.
"""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


class Hermite(eqx.Module):
    """Cubic Hermite interpolation through `(t_j, y_j, f_j)`, `t_j` nondecreasing
    (repeated nodes allowed: a zero-length interval gives its left node).

    **Arguments:**

    - `ts`: node times (the model's independent variable), `(m,)`.
    - `ys`: states at the nodes, `(m, state)`.
    - `fs`: derivatives at the nodes, `(m, state)`; or `None`, and `field(t, y, args)`
      gives them where needed.
    """

    ts: Float[Array, " m"]
    ys: Float[Array, "m state"]
    fs: Float[Array, "m state"] | None = None
    args: Any = None
    field: Callable | None = None

    def _interval(self, t):
        m = self.ts.shape[0]
        i = jnp.clip(jnp.searchsorted(self.ts, t, side="right") - 1, 0, m - 2)
        t0, t1 = self.ts[i], self.ts[i + 1]
        dt = t1 - t0
        ok = dt > 0
        safe = jnp.where(ok, dt, 1.0)
        th = jnp.where(ok, jnp.clip((t - t0) / safe, 0.0, 1.0), 0.0)
        return i, th, jnp.where(ok, dt, 0.0), safe

    def _slopes(self, i):
        if self.fs is not None:
            return self.fs[i], self.fs[i + 1]
        return (
            self.field(self.ts[i], self.ys[i], self.args),
            self.field(self.ts[i + 1], self.ys[i + 1], self.args),
        )

    def evaluate(self, t: Float[ArrayLike, ""]) -> Float[Array, " state"]:
        """The interpolated state at `t`."""
        i, th, dt, _ = self._interval(t)
        f0, f1 = self._slopes(i)
        h00 = 2 * th**3 - 3 * th**2 + 1
        h10 = th**3 - 2 * th**2 + th
        h01 = -2 * th**3 + 3 * th**2
        h11 = th**3 - th**2
        return h00 * self.ys[i] + h10 * dt * f0 + h01 * self.ys[i + 1] + h11 * dt * f1

    def derivative(self, t: Float[ArrayLike, ""]) -> Float[Array, " state"]:
        """The derivative of the interpolant at `t`."""
        i, th, dt, safe = self._interval(t)
        f0, f1 = self._slopes(i)
        d00 = (6 * th**2 - 6 * th) / safe
        d10 = 3 * th**2 - 4 * th + 1
        d01 = (-6 * th**2 + 6 * th) / safe
        d11 = 3 * th**2 - 2 * th
        value = d00 * self.ys[i] + d10 * f0 + d01 * self.ys[i + 1] + d11 * f1
        return jnp.where(dt > 0, value, f0)

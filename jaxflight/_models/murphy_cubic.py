"""Murphy's cubic model of the complex angle of attack, in arclength (calibers).

The nondimensional equation of the polar-equations report (§V.A, eq. 36, with its optional
spin terms restored):

    ξ'' + (H − iP) ξ' − (M + iPT) ξ = 0,
    H = H₀ + H₁₀₀ ξξ̄ + H₀₁₀ ξ̄ξ' + H₀₀₁ ξ'ξ̄',
    M = M₀ + M₁₀₀ ξξ̄ + M₀₁₀ ξξ̄' + M₀₀₁ ξ'ξ̄',

with ' = d/ds, s in calibers, the overbar the complex conjugate. With ξ = δ e^{iθ} and
P = T = 0 the real and imaginary parts of ξ'' + Hξ' − Mξ (divided by e^{iθ}) are the
report's polar equations (37) and (38) term by term (`docs/models.md` lists the terms;
`tests/test_circular.py` checks them numerically).
"""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from .._checks import check_finite, is_concrete
from .._custom_types import ComplexScalarLike, RealScalarLike
from .._results import RESULTS
from .base import AbstractModel, RawSolution

#: The coefficient names of a `[murphy]` case table, in order.
MURPHY_COEFFICIENTS = ("M0", "H0", "M100", "M010", "M001", "H100", "H010", "H001", "P", "T")


class MurphyCoefficients(eqx.Module):
    """Coefficients of Murphy's cubic equation (nondimensional, per caliber).

    - `M0`, `H0`: linear static moment (per cal²; M0 < 0 statically stable) and damping
      (per cal; H0 > 0 damped).
    - `M100`, `M010`, `M001`, `H100`, `H010`, `H001`: cubic coefficients of ξξ̄, ξξ̄'
      (M) or ξ̄ξ' (H), and ξ'ξ̄' (per cal² × rad⁻², per cal, and per rad², respectively
      for M; one power of cal less for H).
    - `P`, `T`: spin terms, P = (I_x/I_y) p d/V and T the lift/Magnus term (0 for no spin).
    - `calibers_per_second`: V/d (1/s) converting the report's arclength to the time axis
      of [`jaxflight.simulate`][]. The case format has no speed and uses 1, so durations
      and reported times there read in calibers.
    """

    M0: RealScalarLike
    H0: RealScalarLike
    M100: RealScalarLike = 0.0
    M010: RealScalarLike = 0.0
    M001: RealScalarLike = 0.0
    H100: RealScalarLike = 0.0
    H010: RealScalarLike = 0.0
    H001: RealScalarLike = 0.0
    P: RealScalarLike = 0.0
    T: RealScalarLike = 0.0
    calibers_per_second: RealScalarLike = 1.0


class MurphyInitialState(eqx.Module):
    """Initial ξ (rad) and ξ' = dξ/ds (rad per caliber) of the `murphy_cubic` model."""

    xi: ComplexScalarLike
    xi_prime: ComplexScalarLike


class MurphySolution(eqx.Module):
    """Histories of one `murphy_cubic` run.

    - `arclength`: s, calibers; `time`: s / (V/d), s (equal to the arclength for a case
      file, where V/d = 1).
    - `xi`: ξ, rad; `xi_prime`: ξ' = dξ/ds, rad/cal.
    - `valid`, `result`, `state`, `stats`, `stop_state`: as for
      [`jaxflight.FlightSolution`][]; `stop_arclength` (cal), `stop_time` (s), `stop_xi`,
      `stop_xi_prime`: where the integration ended.
    """

    time: Float[Array, " n"]
    arclength: Float[Array, " n"]
    xi: Complex[Array, " n"]
    xi_prime: Complex[Array, " n"]
    valid: Bool[Array, " n"]
    result: Int[Array, ""]
    stop_time: Float[Array, ""]
    stop_arclength: Float[Array, ""]
    state: Float[Array, "n 4"]
    stats: dict
    stop_state: Float[Array, " 4"]
    stop_xi: Complex[Array, ""]
    stop_xi_prime: Complex[Array, ""]

    @property
    def total_aoa(self):
        """δ = |ξ|, rad."""
        return jnp.abs(self.xi)

    @property
    def theta_rate(self):
        """θ' = Im(ξ̄ ξ') / |ξ|², the rate of the angle-of-attack plane, rad/cal."""
        return jnp.imag(jnp.conj(self.xi) * self.xi_prime) / jnp.abs(self.xi) ** 2

    def summary(self) -> dict:
        """JSON-able summary of one (unbatched) run, as `jaxflight simulate --json` prints."""
        code = int(self.result)
        aoa = np.abs(np.asarray(self.xi))[np.asarray(self.valid)]
        xs, dxs = complex(self.stop_xi), complex(self.stop_xi_prime)
        return {
            "result": RESULTS.name(code),
            "message": RESULTS.message(code),
            "stop_arclength_cal": float(self.stop_arclength),
            "max_total_aoa": float(max(aoa.max(initial=0.0), abs(xs))),
            "final_total_aoa": abs(xs),
            "final_theta_rate": (xs.conjugate() * dxs).imag / abs(xs) ** 2 if xs else 0.0,
            "num_steps": int(self.stats["num_steps"]),
            "num_rejected_steps": int(self.stats["num_rejected_steps"]),
        }


def murphy_cubic_rhs(
    s: RealScalarLike, y: Float[ArrayLike, " 4"], c: MurphyCoefficients
) -> Float[Array, " 4"]:
    """d/ds of `[Re ξ, Im ξ, Re ξ', Im ξ']` for Murphy's cubic equation (report eq. 36).

    `s` in calibers; `c` the [`jaxflight.MurphyCoefficients`][].
    """
    xi = y[0] + 1j * y[1]
    dxi = y[2] + 1j * y[3]
    xb, dxb = jnp.conj(xi), jnp.conj(dxi)
    h = c.H0 + c.H100 * xi * xb + c.H010 * xb * dxi + c.H001 * dxi * dxb
    m = c.M0 + c.M100 * xi * xb + c.M010 * xi * dxb + c.M001 * dxi * dxb
    ddxi = -(h - 1j * c.P) * dxi + (m + 1j * c.P * c.T) * xi
    return jnp.stack([jnp.real(dxi), jnp.imag(dxi), jnp.real(ddxi), jnp.imag(ddxi)])


class MurphyCubic(AbstractModel):
    """Murphy's cubic complex-angle-of-attack model (state `[Re ξ, Im ξ, Re ξ', Im ξ']`).

    Right-hand side [`jaxflight.murphy_cubic_rhs`][]; parameters
    [`jaxflight.MurphyCoefficients`][]; initial state
    [`jaxflight.MurphyInitialState`][]; solution [`jaxflight.MurphySolution`][].
    """

    name: ClassVar[str] = "murphy_cubic"
    state_names: ClassVar[tuple[str, ...]] = ("Re xi", "Im xi", "Re xi'", "Im xi'")
    state_units: ClassVar[tuple[str, ...]] = ("rad", "rad", "rad/cal", "rad/cal")
    independent_variable: ClassVar[str] = "arclength"
    initial_state_type: ClassVar[type] = MurphyInitialState
    summary_units: ClassVar[dict[str, str]] = {
        "max_total_aoa": "rad",
        "final_total_aoa": "rad",
        "stop_time": "s",
    }

    def parameters(self, config: MurphyCoefficients) -> MurphyCoefficients:
        if not isinstance(config, MurphyCoefficients):
            raise TypeError(
                f"`config` of model 'murphy_cubic' must be a MurphyCoefficients, got "
                f"{type(config).__name__}."
            )
        return config

    def check_parameters(self, params: MurphyCoefficients) -> None:
        for name in (*MURPHY_COEFFICIENTS, "calibers_per_second"):
            check_finite(name, getattr(params, name), fix="Check the [murphy] coefficients.")
        v = params.calibers_per_second
        if is_concrete(v) and np.any(np.asarray(v) <= 0):
            raise ValueError(f"`calibers_per_second` must be > 0 (V/d, 1/s), got {v}.")

    def check_initial(self, params, initial, aoa_limit) -> None:
        super().check_initial(params, initial, aoa_limit)
        check_finite("initial xi", initial.xi, fix="Give [initial] xi = [re, im] in rad.")
        check_finite(
            "initial xi_prime", initial.xi_prime, fix="Give [initial] xi_prime in rad/cal."
        )
        if is_concrete(initial.xi) and np.abs(np.asarray(initial.xi)) > aoa_limit:
            raise ValueError(
                f"The initial |ξ| = {float(np.abs(np.asarray(initial.xi))):.4g} rad exceeds "
                f"`aoa_limit` = {aoa_limit} rad; start smaller or raise `aoa_limit`."
            )

    def init(self, params, initial: MurphyInitialState):
        xi = jnp.asarray(initial.xi, dtype=complex)
        dxi = jnp.asarray(initial.xi_prime, dtype=complex)
        return jnp.stack([jnp.real(xi), jnp.imag(xi), jnp.real(dxi), jnp.imag(dxi)])

    def to_independent(self, params, time):
        return time * params.calibers_per_second

    def independent_rate(self, params):
        return jnp.asarray(params.calibers_per_second, dtype=float)

    def vector_field(self, t, y, params):
        return murphy_cubic_rhs(t, y, params)

    def stop_events(self, params, aoa_limit):
        def cond_fn(t, y, args, **kwargs):
            return (jnp.hypot(y[0], y[1]) > aoa_limit) | ~jnp.all(jnp.isfinite(y))

        return diffrax.Event(cond_fn)

    def stop_result(self, params, t_stop, y_stop):
        return RESULTS.where(jnp.all(jnp.isfinite(y_stop)), RESULTS.diverged, RESULTS.nonfinite)

    def solution(self, params, raw: RawSolution) -> MurphySolution:
        y = raw.y
        return MurphySolution(
            time=raw.t / params.calibers_per_second,
            arclength=raw.t,
            xi=y[:, 0] + 1j * y[:, 1],
            xi_prime=y[:, 2] + 1j * y[:, 3],
            valid=raw.valid,
            result=raw.result,
            stop_time=raw.t_stop / params.calibers_per_second,
            stop_arclength=raw.t_stop,
            state=y,
            stats=raw.stats,
            stop_state=raw.y_stop,
            stop_xi=raw.y_stop[0] + 1j * raw.y_stop[1],
            stop_xi_prime=raw.y_stop[2] + 1j * raw.y_stop[3],
        )

    def summaries(self, solution: MurphySolution) -> dict[str, Array]:
        aoa = jnp.where(solution.valid, solution.total_aoa, 0.0)
        return {
            "max_total_aoa": jnp.maximum(jnp.max(aoa), jnp.abs(solution.stop_xi)),
            "final_total_aoa": jnp.abs(solution.stop_xi),
            "stop_time": solution.stop_time,
        }

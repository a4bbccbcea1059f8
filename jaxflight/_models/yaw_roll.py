"""The yaw–roll family's side of the model contract (constant nondimensional coefficients).

Every yaw–roll model integrates in arclength `s` (calibers) with Murphy's nondimensional
parameters evaluated once at the initial flight condition, and returns a
[`jaxflight.FlightSolution`][]. A member declares only its state layout, its equations
(`vector_field`), its initial state in Murphy variables (`initial_state`) and `observe`.
"""

import abc
from typing import ClassVar

import diffrax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from .._checks import check_finite, is_concrete
from .._initial import AbstractInitialState
from .._parameters import Configuration, NondimensionalParameters
from .._results import RESULTS
from .._solution import FlightSolution
from .base import AbstractModel, RawSolution


class AbstractYawRollModel(AbstractModel):
    """A yaw–roll model: a pure right-hand side in arclength plus its state layout.

    Concrete members implement:

    - `vector_field(s, y, params)`: dy/ds, with `s` in calibers and `params` the
      [`jaxflight.NondimensionalParameters`][]. Pure; shared by [`jaxflight.simulate`][],
      ensembles and fits.
    - `initial_state(params, xi, dxi_ds, roll_angle, pbar)`: the state at s = 0 from the
      complex angle of attack ξ, its arclength rate ξ' = (d/V) dξ/dt, roll angle φ and
      spin p̄ = p d/V.
    - `observe(s, y, params)`: `(ξ, ξ', φ, p̄)` from a state.

    The contract's generic methods (parameters, events, solution, summaries) are
    implemented here once for the whole family.
    """

    independent_variable: ClassVar[str] = "arclength"
    initial_state_type: ClassVar[type] = AbstractInitialState
    summary_units: ClassVar[dict[str, str]] = {
        "max_total_aoa": "rad",
        "final_total_aoa": "rad",
        "final_roll_rate": "rad/s",
        "stop_time": "s",
    }

    @abc.abstractmethod
    def initial_state(
        self,
        params: NondimensionalParameters,
        xi: Complex[Array, "*b"],
        dxi_ds: Complex[Array, "*b"],
        roll_angle: Float[Array, "*b"],
        pbar: Float[Array, "*b"],
    ) -> Float[Array, " state *b"]:
        """State at s = 0 from Murphy variables."""

    @abc.abstractmethod
    def observe(self, s, y, params: NondimensionalParameters):
        """`(ξ, ξ', φ, p̄)` at state `y`."""

    def total_aoa(self, s, y, params: NondimensionalParameters):
        """Total angle of attack |ξ| (rad) at state `y`."""
        return jnp.abs(self.observe(s, y, params)[0])

    # --- the contract ----------------------------------------------------------------
    def parameters(
        self, config: Configuration | NondimensionalParameters
    ) -> NondimensionalParameters:
        """Murphy's nondimensional parameters at the initial flight condition."""
        if isinstance(config, Configuration):
            return config.nondimensional()
        if isinstance(config, NondimensionalParameters):
            return config
        raise TypeError(
            f"`config` must be a Configuration or NondimensionalParameters, got "
            f"{type(config).__name__}."
        )

    def check_parameters(self, params: NondimensionalParameters) -> None:
        for name in params.__dataclass_fields__:
            if name != "sound_speed":
                check_finite(
                    name,
                    getattr(params, name),
                    fix="Check the vehicle, flight condition and coefficients.",
                )

    def check_initial(
        self, params: NondimensionalParameters, initial: AbstractInitialState, aoa_limit
    ) -> None:
        """`ValueError` for a non-finite initial state or one already past `aoa_limit`."""
        if not isinstance(initial, AbstractInitialState):
            raise TypeError(
                f"`initial` must be a ModalInitialState or DirectInitialState, got "
                f"{type(initial).__name__}."
            )
        xi0, dxi0, _, pbar0 = initial.resolve(params)
        for name, v in (("initial xi", xi0), ("initial xi_rate", dxi0), ("initial roll", pbar0)):
            check_finite(name, v, fix="Check the initial state (and that M, P allow real ω₁,₂).")
        if is_concrete(xi0) and np.abs(np.asarray(xi0)) > aoa_limit:
            raise ValueError(
                f"The initial total angle of attack |ξ| = {float(np.abs(xi0)):.4g} rad exceeds "
                f"`aoa_limit` = {aoa_limit} rad; reduce k1 + k2 or raise `aoa_limit`."
            )

    def init(self, params: NondimensionalParameters, initial: AbstractInitialState):
        return self.initial_state(params, *initial.resolve(params))

    def to_independent(self, params: NondimensionalParameters, time):
        return params.arclength_of(time)

    def independent_rate(self, params: NondimensionalParameters):
        return params.speed / params.diameter

    def stop_events(self, params: NondimensionalParameters, aoa_limit):
        def cond_fn(t, y, args, **kwargs):
            aoa = self.total_aoa(t, y, args)
            return (aoa > aoa_limit) | ~jnp.all(jnp.isfinite(y))

        return diffrax.Event(cond_fn)

    def stop_result(self, params: NondimensionalParameters, t_stop, y_stop):
        final_aoa = self.total_aoa(t_stop, y_stop, params)
        return RESULTS.where(jnp.isfinite(final_aoa), RESULTS.diverged, RESULTS.nonfinite)

    def solution(self, params: NondimensionalParameters, raw: RawSolution) -> FlightSolution:
        s_out = raw.t
        xi, dxi, phi, pbar = self.observe(s_out, raw.y.T, params)
        w1, _ = params.epicyclic_rates(pbar)
        speed = params.speed_at(s_out)
        xi_s, dxi_s, phi_s, pbar_s = self.observe(raw.t_stop, raw.y_stop, params)
        speed_s = params.speed_at(raw.t_stop)
        return FlightSolution(
            time=params.time_of(s_out),
            arclength=s_out,
            xi=xi,
            xi_rate=dxi * speed / params.diameter,
            roll_angle=phi,
            roll_rate=pbar * speed / params.diameter,
            p_over_omega1=pbar / w1,
            valid=raw.valid,
            result=raw.result,
            stop_time=params.time_of(raw.t_stop),
            state=raw.y,
            stats=raw.stats,
            stop_state=raw.y_stop,
            stop_xi=xi_s,
            stop_xi_rate=dxi_s * speed_s / params.diameter,
            stop_roll_angle=phi_s,
            stop_roll_rate=pbar_s * speed_s / params.diameter,
        )

    def summaries(self, solution: FlightSolution) -> dict[str, Array]:
        aoa = jnp.where(solution.valid, solution.total_aoa, 0.0)
        return {
            "max_total_aoa": jnp.maximum(jnp.max(aoa), jnp.abs(solution.stop_xi)),
            "final_total_aoa": jnp.abs(solution.stop_xi),
            "final_roll_rate": solution.stop_roll_rate,
            "stop_time": solution.stop_time,
        }

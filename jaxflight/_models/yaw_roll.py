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
from .._initial import AbstractInitialState, DirectInitialState
from .._jit import eager_jit
from .._parameters import Configuration, NondimensionalParameters
from .._results import RESULTS
from .._solution import FlightSolution
from .base import AbstractModel, Quantity, RawSolution

#: Stations spanned by the roll fit of the starting-value guess, s.
_ROLL_WINDOW_S = 0.5
#: Fewest stations of a local polynomial fit of the starting-value guess.
_MIN_POINTS = 5


def _window(t, length, minimum=_MIN_POINTS):
    n = int(np.searchsorted(t, t[0] + length, side="right"))
    return max(min(minimum, t.size), n)


def _polyfit_at_zero(t, y, n, degree):
    ok = np.isfinite(y[:n])
    tt, yy = t[:n][ok], y[:n][ok]
    if tt.size == 0:
        return None
    degree = min(degree, tt.size - 1)
    if degree < 0:
        return None
    c = np.polynomial.polynomial.polyfit(tt, yy, degree)
    return c[0], (c[1] if degree >= 1 else 0.0)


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
    observable_channels: ClassVar[dict[str, Quantity]] = {
        "alpha": Quantity("rad", "angle of attack alpha = Im(xi), non-rolling frame"),
        "beta": Quantity("rad", "angle of sideslip beta = Re(xi), non-rolling frame"),
        "roll_angle": Quantity("rad", "roll angle phi (unwrapped)"),
        "roll_rate": Quantity("rad/s", "roll rate p"),
    }
    # Direct rather than modal initial states: the modal phases are undefined at zero
    # amplitude and the modal frequencies depend on C_mα, which would couple the nuisance
    # values to the coefficients being fitted; ξ₀, ξ̇₀, φ₀, p₀ are what the first stations
    # measure, so the local fit of the early motion gives them directly and the Jacobian
    # columns stay well scaled.
    nuisance_parameters: ClassVar[dict[str, Quantity]] = {
        "xi_re": Quantity("rad", "Re ξ₀ = β at the first station"),
        "xi_im": Quantity("rad", "Im ξ₀ = α at the first station"),
        "xi_rate_re": Quantity("rad/s", "Re dξ/dt at the first station"),
        "xi_rate_im": Quantity("rad/s", "Im dξ/dt at the first station"),
        "roll_angle": Quantity("rad", "roll angle φ₀ at the first station"),
        "roll_rate": Quantity("rad/s", "roll rate p₀ at the first station"),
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
        return _arclength(params, time)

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

    # --- fitting -----------------------------------------------------------------------
    def channel_values(self, solution: FlightSolution) -> Float[Array, "4 n"]:
        """`(α, β, φ, p)` (rad, rad, rad, rad/s) at the save times."""
        return jnp.stack([solution.alpha, solution.beta, solution.roll_angle, solution.roll_rate])

    def initial_from_nuisance(self, nuisance, initial=None) -> DirectInitialState:
        """[`jaxflight.DirectInitialState`][] from `(Re ξ₀, Im ξ₀, Re ξ̇₀, Im ξ̇₀, φ₀, p₀)`."""
        return DirectInitialState(
            xi=nuisance[0] + 1j * nuisance[1],
            xi_rate=nuisance[2] + 1j * nuisance[3],
            roll_angle=nuisance[4],
            roll_rate=nuisance[5],
        )

    def nuisance_from_initial(self, config, initial: AbstractInitialState):
        params = self.parameters(config)
        xi, dxi, phi, pbar = initial.resolve(params)
        rate = dxi * params.speed / params.diameter
        p = pbar * params.speed / params.diameter
        return jnp.stack([jnp.real(xi), jnp.imag(xi), jnp.real(rate), jnp.imag(rate), phi, p])

    def guess_nuisance(self, config, initial, time, values) -> np.ndarray:
        """`(Re ξ₀, Im ξ₀, Re ξ̇₀, Im ξ̇₀, φ₀, p₀)` (rad, rad/s) at the first station.

        As in range data reduction, the first stations fix the launch state: a local
        polynomial fit of the early motion gives ξ₀, ξ̇₀ (a cubic over a fifth of the
        fastest epicyclic period at the starting coefficients `config`) and φ₀, p₀ (a
        quadratic in time over the first half second, or a line through the first roll
        rates when those are observed). Unobserved channels keep the case's `initial`
        roll state (and zero yaw).
        """
        t = np.asarray(time, dtype=float)
        v = values
        phi0 = float(np.asarray(initial.roll_angle))
        p0 = float(np.asarray(initial.roll_rate))
        n_roll = _window(t, _ROLL_WINDOW_S)
        if "roll_angle" in v:
            fit = _polyfit_at_zero(t, v["roll_angle"], n_roll, 2)
            if fit is not None:
                phi0, p0 = fit
        if "roll_rate" in v:
            fit = _polyfit_at_zero(t, v["roll_rate"], n_roll, 1)
            if fit is not None:
                p0 = fit[0]
        params = config.nondimensional()
        pbar = float(p0) * float(params.diameter) / float(params.speed)
        w1, w2 = (float(w) for w in params.epicyclic_rates(pbar))
        omega = max(abs(w1), abs(w2), 1e-12) * float(params.speed) / float(params.diameter)
        n_yaw = _window(t, 0.2 * 2 * np.pi / omega)
        xi, dxi = [0.0, 0.0], [0.0, 0.0]
        for j, c in enumerate(("beta", "alpha")):
            if c in v:
                fit = _polyfit_at_zero(t, v[c], n_yaw, 3)
                if fit is not None:
                    xi[j], dxi[j] = fit
        return np.array([xi[0], xi[1], dxi[0], dxi[1], phi0, p0], dtype=float)

    def fit_time_scale(self, config: Configuration, nuisance) -> float:
        """Fastest epicyclic period, s, at the coefficients of `config` and spin `nuisance[5]`."""
        params = config.nondimensional()
        pbar = nuisance[5] * float(params.diameter) / float(params.speed)
        w = max(abs(float(x)) for x in params.epicyclic_rates(pbar))
        omega = max(w, 1e-12) * float(params.speed) / float(params.diameter)
        return 2 * np.pi / omega

    def with_fit_coefficients(self, config: Configuration, changes) -> Configuration:
        return Configuration(
            vehicle=config.vehicle, flight=config.flight, aero=config.aero.replace(**changes)
        )


@eager_jit  # one program instead of ~10 eager operations
def _arclength(params: NondimensionalParameters, time):
    return params.arclength_of(time)

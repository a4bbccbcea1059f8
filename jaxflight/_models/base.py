"""The model contract: what a model declares so that `simulate` can run it unchanged.

A model is one file holding one final subclass of [`jaxflight.AbstractModel`][]: its state
layout, its independent variable, the parameters its equations consume (and how they are
built from the dimensional configuration), its equations written once, its initial state,
its stop events and the solution it returns. [`jaxflight.simulate`][] calls only the
methods declared here; `docs/models.md` ("Adding a model") walks through an example.
"""

import abc
import dataclasses
from typing import Any, ClassVar, NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int, PyTree

from .._results import RESULTS


def pack(
    xi: Complex[ArrayLike, "*b"],
    mu: Complex[ArrayLike, "*b"],
    phi: Float[ArrayLike, "*b"],
    pbar: Float[ArrayLike, "*b"],
) -> Float[Array, " 6 *b"]:
    """Real state `[Re ξ, Im ξ, Re μ, Im μ, φ, p̄]` from complex ξ, μ."""
    return jnp.stack([jnp.real(xi), jnp.imag(xi), jnp.real(mu), jnp.imag(mu), phi, pbar])


def unpack(
    y: Float[ArrayLike, " 6 *b"],
) -> tuple[Complex[Array, "*b"], Complex[Array, "*b"], Float[Array, "*b"], Float[Array, "*b"]]:
    """Inverse of `pack`: `(ξ, μ, φ, p̄)`. Works on `(6, ...)` batched states."""
    return y[0] + 1j * y[1], y[2] + 1j * y[3], y[4], y[5]


class RawSolution(eqx.Module):
    """What the generic integration hands to [`jaxflight.AbstractModel.solution`][].

    **Fields** (`n` save points; the independent variable `t` is time or arclength, as the
    model declares):

    - `t`: save points, with entries after a stop replaced by `t_stop`; `y`: the state
      there, shape (n, state), entries after a stop holding `y_stop`.
    - `valid`: True where the save point was reached before the stop.
    - `t_stop`, `y_stop`: independent variable and state where the integration ended: the
      final point, or the stop event (interpolated to the event when the event has a
      root finder, e.g. ground impact).
    - `result`: the integer code of the run's [`jaxflight.RESULTS`][] item (int32,
      `RESULTS.code` of the model's `stop_result`/`final_result`). `stats`: the solver's
      statistics.
    - `interpolation`: when the model asked for dense output (`dense_output = True`),
      a cubic Hermite interpolation through the state at every step (`_interpolation.py`:
      fourth order in the step), else `None`; `interpolation.evaluate(t)` and
      `.derivative(t)` give the state and its rate anywhere in `[t0, t_stop]`.
    """

    t: Float[Array, " n"]
    y: Float[Array, "n state"]
    valid: Bool[Array, " n"]
    t_stop: Float[Array, ""]
    y_stop: Float[Array, " state"]
    result: Int[Array, ""]
    stats: dict
    interpolation: Any = None


class Quantity(NamedTuple):
    """A named quantity a model declares for fitting: its SI unit and a description."""

    unit: str
    doc: str


class AbstractModel(eqx.Module):
    """The model contract (abstract; concrete models are final).

    **Class-level facts:**

    - `name`: the `[run] model` name of case files.
    - `state_names`, `state_units`: the real state vector's components and their units.
    - `independent_variable`: `"time"` (s) or `"arclength"` (the model defines its unit,
      e.g. calibers for the yaw–roll family).
    - `dense_output`: whether `solution` needs the dense interpolation (e.g. to locate an
      apex between save points).
    - `interpolated_maxima`: the state components whose maximum `solution` reads from
      the dense interpolation (trajectories: the height, `(1,)`). The compiled ensemble
      path keeps only the step around each such maximum instead of every step
      (`jaxflight/_ensemble/_lockstep.py`); a model with `dense_output` and none named
      runs on the XLA path.

    **Methods** (pure; `simulate` calls exactly these, in this order):

    1. `parameters(config)`: the pytree the equations consume, built from the dimensional
       configuration (vehicle, atmosphere, aerodynamic tables, launch or flight condition).
       Differentiable in the configuration's leaves.
    2. `check_parameters(params)`, `check_initial(params, initial, aoa_limit)`:
       `ValueError` for bad concrete values, before compiling.
    3. `init(params, initial)`: the state vector at the start, from the model's own
       initial-state type (`initial_state_type`).
    4. `to_independent(params, time)`: the independent variable reached at `time` (s);
       `independent_rate(params)`: its rate at the start (per s), converting a fixed time
       step.
    5. `vector_field(t, y, params)`: the equations, written once; shared by `simulate`,
       gradients and fits.
    6. `stop_events(params, aoa_limit)`: a `diffrax.Event` (or `None`) ending the run
       early; `stop_result(params, t_stop, y_stop)`: the [`jaxflight.RESULTS`][] item of
       a run that ended on that event (traced: combine items with `RESULTS.where`);
       `final_result(params, t_stop, y_stop)`: the item of a run that reached `duration`
       (default `RESULTS.successful`). `simulate` and the engines store its integer code.
    7. `solution(params, raw)`: the model's solution from a [`RawSolution`][]: its own
       fields plus the common ones (`time`, `result`, `stop_time`, `stop_state`).

    **Per-sample summaries** (what an ensemble stores for each sample):
    `summary_units` names them with their units and `summaries(solution)` computes them
    (traceable, so it can be `vmap`ped).

    **Optional hooks** (have defaults): `engine_stop_functions(params, aoa_limit)`, the
    stop events in the form the batched contract engine
    ([`jaxflight.run_model_chunk`][]) integrates them; by default derived from
    `stop_events`. `engine_form(params)`: the model's phasor form for the fixed-step
    yaw–roll engine ([`jaxflight.run_chunk`][]); by default `None` (the model runs on
    the contract engine).

    **Fitting** ([`jaxflight.fit`][] calls only these; a model that declares no
    `observable_channels` cannot be fitted, and `fit` says so naming the model):

    - `observable_channels`: channel name → `Quantity` (unit, description), in the order
      the fitter stacks them; they are the observation files' columns
      (`docs/identification.md`). `channel_values(solution)`: their values at the save
      times, shape (channels, n), traceable.
    - `nuisance_parameters`: name → `Quantity` of each flight's fitted initial-state
      values; `initial_from_nuisance(values, initial)` builds the model's initial state
      from them (other fields from the case's `initial`; traceable);
      `guess_nuisance(config, initial, time, values)` gives their starting values from
      the observations (default: the case's initial state, `nuisance_from_initial`).
    - `fit_time_origin`: `"first_observation"` (the nuisance state refers to each
      flight's first station; times count from it) or `"launch"` (observation times
      count from the launch, t = 0, where the initial state applies).
    - `fit_coefficient(config, name)`, `with_fit_coefficients(config, changes)`: read
      and replace case-key coefficients of the configuration (default: its `aero`).
    - `fit_time_scale(config, nuisance)`: the shortest period of the motion, s, that
      sizes the fitter's growing data windows (default `None`: all the data at once).
    """

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    state_units: ClassVar[tuple[str, ...]]
    independent_variable: ClassVar[str]
    initial_state_type: ClassVar[type]
    summary_units: ClassVar[dict[str, str]]
    dense_output: ClassVar[bool] = False
    interpolated_maxima: ClassVar[tuple[int, ...]] = ()
    observable_channels: ClassVar[dict[str, Quantity]] = {}
    nuisance_parameters: ClassVar[dict[str, Quantity]] = {}
    fit_time_origin: ClassVar[str] = "first_observation"

    @abc.abstractmethod
    def parameters(self, config: Any) -> PyTree:
        """The parameters `vector_field` consumes, built from a configuration."""

    def static_parameters(self, params: PyTree, config: Any) -> PyTree:
        """`params` (built by `parameters`, possibly inside a program where the numbers of
        `config` were traced) with the static choices that need the configuration's
        concrete values, e.g. which optional terms are zero (default: `params` unchanged)."""
        return params

    def check_parameters(self, params: PyTree) -> None:
        """Raise `ValueError` for bad concrete parameter values (default: no check)."""

    def check_initial(self, params: PyTree, initial: Any, aoa_limit: float) -> None:
        """Raise for a bad initial state (wrong type, non-finite, already stopped)."""
        if not isinstance(initial, self.initial_state_type):
            raise TypeError(
                f"`initial` must be a {self.initial_state_type.__name__} for model "
                f"{self.name!r}, got {type(initial).__name__}."
            )

    @abc.abstractmethod
    def init(self, params: PyTree, initial: Any) -> Float[Array, " state"]:
        """The state vector at the start of the run."""

    @abc.abstractmethod
    def to_independent(self, params: PyTree, time: Float[Array, "*n"]) -> Float[Array, "*n"]:
        """The independent variable reached at `time` (s)."""

    @abc.abstractmethod
    def independent_rate(self, params: PyTree) -> Float[Array, ""]:
        """d(independent variable)/dt at the start, per s."""

    @abc.abstractmethod
    def vector_field(
        self, t: Float[Array, ""], y: Float[Array, " state"], params: PyTree
    ) -> Float[Array, " state"]:
        """dy/d(independent variable)."""

    @abc.abstractmethod
    def stop_events(self, params: PyTree, aoa_limit: Float[Array, ""]) -> Any:
        """A `diffrax.Event` that ends the run early (or `None`)."""

    @abc.abstractmethod
    def stop_result(
        self, params: PyTree, t_stop: Float[Array, ""], y_stop: Float[Array, " state"]
    ) -> RESULTS:
        """The [`jaxflight.RESULTS`][] item of a run that ended on a stop event."""

    def final_result(
        self, params: PyTree, t_stop: Float[Array, ""], y_stop: Float[Array, " state"]
    ) -> RESULTS:
        """The [`jaxflight.RESULTS`][] item of a run that reached the final time (default
        `successful`)."""
        return RESULTS.successful

    @abc.abstractmethod
    def solution(self, params: PyTree, raw: RawSolution) -> eqx.Module:
        """The model's solution from the raw integration output."""

    @abc.abstractmethod
    def summaries(self, solution: eqx.Module) -> dict[str, Array]:
        """Per-sample scalars, keyed as in `summary_units`."""

    def engine_stop_functions(self, params: PyTree, aoa_limit: Float[Array, ""]) -> tuple:
        """Optional hook: the stop events as the batched contract engine uses them.

        Returns `((fn, direction), ...)` with `fn(t, y, params)` a scalar. A real-valued
        `fn` ends a run where it crosses zero (`direction`: `False` from positive to
        negative, `True` from negative to positive, `None` either), located on a partial
        Runge–Kutta step from the last accepted state (e.g. ground impact); a boolean `fn`
        ends a run at the end of the step where it turns true (e.g. an angle-of-attack
        limit). Default: the `cond_fn`s and `direction`s of `stop_events`, so that the
        engine stops where `simulate` does; override only when the engine needs another
        form of the same events.
        """
        event = self.stop_events(params, aoa_limit)
        if event is None:
            return ()
        fns = event.cond_fn
        dirs = event.direction
        if not isinstance(fns, tuple | list):
            fns, dirs = (fns,), (dirs,)
        elif not isinstance(dirs, tuple | list):
            dirs = (dirs,) * len(fns)
        return tuple(zip(fns, dirs))

    def engine_form(self, params: PyTree | None = None) -> Any:
        """Optional hook: the model's phasor form for [`jaxflight.run_chunk`][], or `None`.

        A form (`jaxflight/_ensemble/engine_forms.py`) carries the roll orientation as a
        unit phasor and calls the model's own building blocks; `params` (concrete, or
        `None` when unknown) lets it drop terms that vanish. Default `None`: the model has
        no phasor form and ensembles run it on the contract engine
        ([`jaxflight.run_model_chunk`][]), which integrates `vector_field` itself.
        """
        return None

    # --- fitting -----------------------------------------------------------------------
    def channel_values(self, solution: eqx.Module) -> Float[Array, "channels n"]:
        """The observable channels at the save times, stacked in declaration order."""
        raise NotImplementedError(
            f"Model {self.name!r} declares no observable channels (`observable_channels`)."
        )

    def initial_from_nuisance(self, nuisance: Float[Array, " q"], initial: Any) -> Any:
        """The initial state from the nuisance values (other fields from `initial`)."""
        if self.nuisance_parameters:
            raise NotImplementedError(
                f"{type(self).__name__} declares nuisance parameters but cannot build its "
                "initial state from them."
            )
        return initial

    def nuisance_from_initial(self, config: Any, initial: Any) -> Float[Array, " q"]:
        """The nuisance values of an initial state (plain numbers)."""
        if self.nuisance_parameters:
            raise NotImplementedError(
                f"{type(self).__name__} declares nuisance parameters but cannot read them "
                "from an initial state."
            )
        return jnp.zeros(0)

    def guess_nuisance(
        self,
        config: Any,
        initial: Any,
        time: Float[Array, " n"],
        values: dict[str, Float[Array, " n"]],
    ) -> Float[Array, " q"]:
        """Starting nuisance values from the observations (`time` from the fit's time
        origin, s; `values`: channel → observed values, NaN unobserved). Default: those
        of the case's initial state."""
        return jnp.asarray(self.nuisance_from_initial(config, initial), dtype=float)

    def fit_coefficient(self, config: Any, name: str) -> Any:
        """The case-key coefficient `name` of the configuration (default `config.aero`)."""
        aero = getattr(config, "aero", None)
        if aero is None or not hasattr(aero, name):
            raise ValueError(
                f"Model {self.name!r} has no coefficient {name!r} to fit in its configuration "
                f"({type(config).__name__})."
            )
        return getattr(aero, name)

    def with_fit_coefficients(self, config: Any, changes: dict[str, Any]) -> Any:
        """The configuration with the named coefficients replaced (traceable)."""
        return dataclasses.replace(config, aero=config.aero.replace(**changes))

    def fit_time_scale(self, config: Any, nuisance: Any) -> float | None:
        """Shortest period of the motion, s, or `None` (no staged data windows)."""
        return None

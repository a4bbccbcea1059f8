"""`simulate`: one run of any model over diffrax, through the model contract only."""

from typing import Any

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from ._checks import check_positive, is_concrete
from ._interpolation import Hermite
from ._jit import model_init, model_parameters
from ._kept_programs import kept_program
from ._models.base import AbstractModel, RawSolution
from ._precision import warn_if_float32
from ._results import RESULTS

DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-10
DEFAULT_MAX_STEPS = 200_000
#: The solvers a case can name (`[run] solver`), for `simulate` and the contract-model
#: ensembles alike.
SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}


def _result_code(model, params, sol, t_stop, y_stop):
    """The run's [`RESULTS`][jaxflight.RESULTS] item from diffrax's, as an integer code."""
    dr = diffrax.RESULTS
    result = RESULTS.where(
        sol.result == dr.successful,
        model.final_result(params, t_stop, y_stop),
        RESULTS.solver_failed,
    )
    result = RESULTS.where(
        sol.result == dr.event_occurred, model.stop_result(params, t_stop, y_stop), result
    )
    result = RESULTS.where(sol.result == dr.max_steps_reached, RESULTS.max_steps_reached, result)
    return RESULTS.code(result)


@kept_program  # eqx.filter_jit; kept on disk between runs of a command
def _solve(model, params, y0, t_save, t1, solver, controller, dt0, max_steps, aoa_limit, adjoint):
    term = diffrax.ODETerm(model.vector_field)
    subs = [diffrax.SubSaveAt(ts=t_save), diffrax.SubSaveAt(t1=True)]
    if model.dense_output:
        # The state at every step, interpolated by `Hermite` (not diffrax's dense output,
        # which keeps every stage of every step: ~2x the cost of a 6-DOF run).
        subs.append(diffrax.SubSaveAt(t0=True, steps=True))
    saveat = diffrax.SaveAt(subs=subs)
    sol = diffrax.diffeqsolve(
        term,
        solver,
        0.0,
        t1,
        dt0,
        y0,
        args=params,
        saveat=saveat,
        stepsize_controller=controller,
        event=model.stop_events(params, aoa_limit),
        max_steps=max_steps,
        adjoint=adjoint,
        throw=False,
    )
    ts, ys = sol.ts[0], sol.ys[0]
    t_stop, y_stop = sol.ts[1][0], sol.ys[1][0]
    valid = jnp.isfinite(ts)
    ys = jnp.where(valid[:, None], ys, y_stop[None, :])
    # Keep the independent variable finite after a stop: the held state belongs to t_stop.
    t_out = jnp.where(valid, ts, t_stop)
    interpolation = None
    if model.dense_output:
        # Unused step slots hold inf: repeat the stop point there (zero-length intervals).
        steps_t, steps_y = sol.ts[2], sol.ys[2]
        used = jnp.isfinite(steps_t)
        interpolation = Hermite(
            ts=jnp.where(used, steps_t, t_stop),
            ys=jnp.where(used[:, None], steps_y, y_stop[None, :]),
            args=params,
            field=model.vector_field,
        )
    stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
    stats["max_steps"] = jnp.asarray(max_steps)
    raw = RawSolution(
        t=t_out,
        y=ys,
        valid=valid,
        t_stop=t_stop,
        y_stop=y_stop,
        result=_result_code(model, params, sol, t_stop, y_stop),
        stats=stats,
        interpolation=interpolation,
    )
    return model.solution(params, raw)


def simulate(
    model: AbstractModel,
    config: Any,
    initial: Any,
    *,
    duration: Float[ArrayLike, ""],
    save_every: float | None = None,
    ts: Float[ArrayLike, " n"] | None = None,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    aoa_limit: float = 1.0,
    adjoint: diffrax.AbstractAdjoint | None = None,
    step_size: float | None = None,
) -> eqx.Module:
    """Integrate a model from an initial state.

    **Arguments:**

    - `model`: any [`jaxflight.AbstractModel`][] (`jaxflight.MODELS` lists the shipped
      ones); `simulate` uses only the model contract.
    - `config`: what `model.parameters` accepts. Yaw–roll models: a
      [`jaxflight.Configuration`][] (SI: vehicle, flight condition, coefficients) or
      already nondimensional [`jaxflight.NondimensionalParameters`][]; the point-mass
      model: a [`jaxflight.PointMassConfiguration`][].
    - `initial`: the model's initial-state type (`model.initial_state_type`): yaw–roll
      models take [`jaxflight.ModalInitialState`][] or [`jaxflight.DirectInitialState`][],
      the point-mass model a [`jaxflight.LaunchState`][].
    - `duration`: flight time, s.
    - `save_every`: save interval, s (default `duration/2000`). Ignored if `ts` is given.
    - `ts`: explicit save times, s, increasing, within [0, duration].
    - `solver`: a diffrax solver (default `diffrax.Tsit5()`), adaptive with a PID
      controller at `rtol`, `atol` (on the model's state, `model.state_units`).
    - `max_steps`: solver step budget; exceeded → result `max_steps_reached`.
    - `aoa_limit`: total angle of attack (rad) beyond which the cubic aerodynamics are
      meaningless; the run stops with result `diverged` (default 1.0 rad). Models
      without an angle of attack ignore it.
    - `adjoint`: diffrax adjoint (default `RecursiveCheckpointAdjoint`, reverse mode).
      For forward mode (`jax.jvp`, `jax.jacfwd`, e.g. Jacobians with few parameters and
      many outputs) pass `diffrax.ForwardMode()`: the default's `custom_vjp` cannot be
      forward-differentiated.
    - `step_size`: if given, fixed steps of this many seconds (converted to the model's
      independent variable at the start, e.g. calibers at the initial speed) instead of
      adaptive stepping; `rtol`/`atol` are then unused.

    The model is integrated in its independent variable (`model.independent_variable`:
    arclength in calibers for the yaw–roll family, time for trajectories) and reported
    in time.
    `jit`-, `vmap`- and `grad`-compatible (wrap in `eqx.filter_jit` / `eqx.filter_vmap`);
    bad arguments raise `ValueError` before compiling, failed integrations are reported
    by `result` (never as silent NaN).

    **Returns:** the model's solution: a [`jaxflight.FlightSolution`][] for the yaw–roll
    family, a [`jaxflight.TrajectorySolution`][] for the point-mass model.
    """
    if not isinstance(model, AbstractModel):
        raise TypeError(f"`model` must be a jaxflight model, got {type(model).__name__}.")
    check_positive("duration", duration, unit="s")
    check_positive("aoa_limit", aoa_limit, unit="rad")
    check_positive("rtol", rtol)
    check_positive("atol", atol)
    warn_if_float32()
    params = model_parameters(model, config)
    model.check_parameters(params)
    model.check_initial(params, initial, aoa_limit)
    if ts is None:
        # Build the save grid from concrete values: under `jit` a converted `duration`
        # would be a tracer even when the caller passed a Python number.
        step = duration / 2000 if save_every is None else save_every
        check_positive("save_every", step, unit="s")
        if not (is_concrete(duration) and is_concrete(step)):
            raise ValueError("With a traced `duration`, give the save times `ts` explicitly.")
        d_val, step_val = float(np.asarray(duration)), float(np.asarray(step))
        n = int(np.floor(d_val / step_val + 1e-9)) + 1
        ts = np.minimum(np.arange(n) * step_val, d_val)
    if is_concrete(ts) and is_concrete(duration):
        t_np = np.asarray(ts)
        if t_np.ndim != 1 or t_np.size == 0:
            raise ValueError(
                f"`ts` must be a non-empty 1-D array of times, got shape {t_np.shape}."
            )
        if (
            np.any(np.diff(t_np) < 0)
            or t_np[0] < 0
            or t_np[-1] > float(np.asarray(duration)) * (1 + 1e-12)
        ):
            raise ValueError("`ts` must be increasing and lie within [0, duration] seconds.")
    duration = jnp.asarray(duration, dtype=jnp.result_type(float))
    ts = jnp.asarray(ts, dtype=jnp.result_type(float))
    y0 = model_init(model, params, initial)
    t1 = model.to_independent(params, duration)
    t_save = jnp.minimum(model.to_independent(params, ts), t1)
    solver = diffrax.Tsit5() if solver is None else solver
    if step_size is None:
        # Tolerances as arrays: a new rtol/atol reuses the compiled solve.
        real = jnp.result_type(float)
        controller = diffrax.PIDController(
            rtol=jnp.asarray(rtol, dtype=real), atol=jnp.asarray(atol, dtype=real)
        )
        dt0 = None
    else:
        check_positive("step_size", step_size, unit="s")
        controller = diffrax.ConstantStepSize()
        dt0 = jnp.asarray(step_size, dtype=jnp.result_type(float)) * model.independent_rate(params)
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    return _solve(
        model,
        params,
        y0,
        t_save,
        t1,
        solver,
        controller,
        dt0,
        max_steps,
        jnp.asarray(aoa_limit, dtype=jnp.result_type(float)),
        adjoint,
    )

"""The batched engine for any contract model: the model's own equations, batched.

The yaw–roll family runs on its phasor forms (`engine.py`); every other
[`jaxflight.AbstractModel`][] (the point-mass, modified point-mass and 6-DOF trajectories,
and any new model) runs here, on nothing but the contract: `model.vector_field` (the
equations `simulate` integrates: no second copy of the physics), `stop_events`,
`final_result`/`stop_result`, `solution` and `summaries`.

- **Default: `simulate`'s integration, vmapped** (`error_control=True`). Each sample is
  integrated by diffrax's `settings.solver` (a case's `[run] solver`; default Tsit5, as
  `simulate`) with a PID controller at the study's `rtol`/`atol` (the
  same meaning as in `simulate`: every accepted step meets the tolerance, rejected steps
  are retried shorter, so a drag table's kinks cost a few rejected steps of that sample
  only), its stop events located by diffrax's root finder, its summaries from the
  model's `solution` on 201 save points plus the step-point interpolation (an apex between
  save points is found, not sampled). Groups of 16 or 32 samples (within `_GROUP_BYTES` of
  dense-output buffers) are vmapped one after another by one program whatever the chunk
  size; samples that run out of steps are rerun with a 4× step budget (up to
  `_MAX_STEPS`), eagerly. Measured against the first
  version of this engine (fixed steps of DOP853 refined by powers of two until the error
  estimate met the tolerance): the Mach-table kinks drove whole samples to 2^7 times the
  base number of steps (7 point-mass trajectories/s), and a fixed save grid missed a
  spinning shell's yaw maxima (0.84° against 2.32°).
- **`error_control=False` (`jaxflight mc --fixed-step`): fixed steps**, no check. Every
  sample of a group takes the same number of steps of an explicit Runge–Kutta method
  (`_integrators.py`), `h = s(duration)/n`; the per-step embedded error estimate is still
  reported (`error_ratio`, RMS scaled as diffrax's `PIDController`). A real-valued stop
  function (ground impact) that changes sign over a step ends the sample; the crossing is
  located on a partial step `θh` of the same method from the last accepted state
  (Illinois regula falsi on θ), accurate to the method's order. Extrema (`max_height`,
  `max_total_aoa_deg`) come from a cubic Hermite interpolation of the segment grid only:
  use this mode for smooth, slowly varying problems whose error ratio you check.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int, PyTree

from .._interpolation import Hermite
from .._models.base import AbstractModel, RawSolution
from .._plausibility import path_extremes
from .._results import RESULTS
from .._simulate import SOLVERS
from .._threads import map_in_threads, resolve_threads
from ._integrators import TABLEAUS, error_estimates, error_ratio, materialised, rk_step
from ._lockstep import _batched_rhs, _crossed, _directions, _stop_values, locate_crossing
from .engine import EnsembleSettings

_ADAPTIVE_SAVE_POINTS = 201  # save points per sample of the adaptive path (summaries)
_FIRST_MAX_STEPS = 16_384  # step budget of a first pass; 4x per retry up to _MAX_STEPS
_MAX_STEPS = 1_048_576
_GROUP_BYTES = 256 * 1024**2  # dense-output buffers of one vmapped group of samples
# Samples vmapped together: 256 dispersed 6-DOF shots of `m1_105mm` (Dopri8, 2 threads) ran
# at 21, 38, 29 and 16 shots/s in groups of 16, 32, 64 and 128 (the buffer bound made that
# 120: three groups, one thread ran two); 1,024 shots: 60-63 (32) and 60-69 (64) shots/s.
_MAX_GROUP = 32
_ROOT_ITERATIONS = 24  # Illinois iterations locating a stop crossing on a partial step
_TRACES = {"run_model_chunk": 0}
_LANES = 16  # samples per SIMD lane group (as `engine._LANES`)
_OUTLINE_RHS = 40  # equations of a called program that the lockstep kernel makes a function

# End kinds of a sample (internal).
_RUNNING, _ROOT, _CONDITION, _NONFINITE = 0, 1, 2, 3


class ModelChunkOutputs(eqx.Module):
    """Per-sample outputs of [`run_model_chunk`][] (leading sample axis `N`).

    **Fields:**

    - `summaries`: `{name: (N,)}`, the model's `summaries` (keys and units:
      `model.summary_units`), e.g. `range`, `drift`, `time_of_flight`, `impact_speed`,
      `impact_angle` of a trajectory, computed at the located stop point.
    - `result`: [`jaxflight.RESULTS`][] codes: the model's `stop_result` for a run ended
      by a stop event, its `final_result` for one that reached `duration` (trajectories:
      `max_duration`), `nonfinite`, or `solver_failed` (error ratio above 1 at the finest
      step tried).
    - `stop_time`: where the run ended, s (the solution's `stop_time`).
    - `final_state`: the model's state there, `(N, state)`.
    - `error_ratio`: max over the sample's steps of the scaled error estimate (≤ 1: the
      tolerance was met; `inf` for a non-finite step).
    - `step_level`: `k`, the sample's step being the base step / 2^k; `refinements`:
      levels added after the error check.
    - `extremes`: `{name: (N,)}`, the path's extremes for the plausibility checks
      (`jaxflight._plausibility.path_extremes`: Mach number, altitude, total angle of
      attack; empty for a model without a Mach history).
    """

    summaries: dict[str, Float[Array, " N"]]
    result: Int[Array, " N"]
    stop_time: Float[Array, " N"]
    final_state: Float[Array, "N state"]
    error_ratio: Float[Array, " N"]
    step_level: Int[Array, " N"]
    refinements: Int[Array, " N"]
    extremes: dict[str, Float[Array, " N"]]


def trace_count() -> int:
    """How many times the contract engine's chunk function has been traced."""
    return _TRACES["run_model_chunk"]


def _tableau(settings):
    return TABLEAUS[settings.method.removesuffix("-phasor")]


def _all_finite(y):
    return jnp.all(jnp.isfinite(y), axis=-1)


def _run_impl(model, settings, level, params, y0):
    _TRACES["run_model_chunk"] += 1
    tab = _tableau(settings)
    n_samples, n_state = y0.shape
    real = y0.dtype
    rtol, atol = settings.tolerances
    # `level` is traced: one compilation serves every refinement level.
    n_seg = settings.num_segments
    seg = settings.segment_length * jnp.left_shift(jnp.asarray(1, jnp.int32), level)
    n_steps = n_seg * seg
    rhs = _batched_rhs(model)
    stops = _stop_values(model, settings.aoa_limit)
    params0 = jax.tree.map(lambda x: x[0], params)
    directions = _directions(model, params0, y0[0], settings.aoa_limit)
    s1 = jax.vmap(lambda p: model.to_independent(p, jnp.asarray(settings.duration, real)))(params)
    s1 = jnp.broadcast_to(s1, (n_samples,)).astype(real)
    h = s1 / n_steps.astype(real)
    zeros = jnp.zeros(n_samples, real)

    f0 = rhs(zeros, y0, params)
    finite0 = _all_finite(y0) & _all_finite(f0)
    g0, c0 = stops(zeros, y0, params)
    stopped0 = finite0 & jnp.any(c0, axis=1)
    carry0 = dict(
        y=y0,
        f=jnp.where(finite0[:, None], f0, 0.0),
        g=g0,
        active=finite0 & ~stopped0,
        kind=jnp.select([~finite0, stopped0], [_NONFINITE, _CONDITION], _RUNNING).astype(jnp.int32),
        root=jnp.zeros(n_samples, jnp.int32),
        t_end=zeros,
        emax=jnp.where(finite0, zeros, jnp.inf),
        steps=jnp.zeros(n_samples, jnp.int32),
        g_hit=zeros,
        n=jnp.zeros((), jnp.int32),
    )

    def step(_, c):
        t = c["n"].astype(real) * h
        gate = c["n"] >= 0  # always True; a traced predicate (see `materialised`)
        active = c["active"]
        y, f = c["y"], c["f"]
        y_new, ks = rk_step(tab, rhs, t[:, None], y, f, h[:, None], params, gate=gate)
        f_new = materialised(gate, lambda v: rhs(t + h, v, params), y_new)
        est = error_estimates(tab, h[:, None], ks, f_new)
        scale = atol + rtol * jnp.maximum(jnp.abs(y), jnp.abs(y_new))
        r = error_ratio(tab, [[e[:, j] / scale[:, j] for j in range(n_state)] for e in est])
        finite = _all_finite(y_new) & _all_finite(f_new)
        r = jnp.where(finite & jnp.isfinite(r), r, jnp.inf)
        g_new, cond = stops(t + h, y_new, params)
        cross = _crossed(c["g"], g_new, directions)
        hit_root = jnp.any(cross, axis=1) & finite
        hit_cond = jnp.any(cond, axis=1) & finite & ~hit_root
        bad = active & ~finite
        root = active & hit_root
        stop_c = active & hit_cond
        go = active & finite & ~hit_root & ~hit_cond
        advance = go | stop_c
        kind = jnp.select([bad, root, stop_c], [_NONFINITE, _ROOT, _CONDITION], c["kind"])
        first = jnp.argmax(cross, axis=1).astype(jnp.int32) if cross.shape[1] else c["root"]
        g_first = (
            jnp.take_along_axis(g_new, first[:, None], axis=1)[:, 0] if cross.shape[1] else zeros
        )
        return dict(
            y=jnp.where(advance[:, None], y_new, y),
            f=jnp.where(advance[:, None], f_new, f),
            g=jnp.where(advance[:, None], g_new, c["g"]),
            active=go,
            kind=kind.astype(jnp.int32),
            root=jnp.where(root, first, c["root"]),
            t_end=jnp.where(advance, t + h, c["t_end"]),
            emax=jnp.where(active, jnp.maximum(c["emax"], r), c["emax"]),
            steps=c["steps"] + active.astype(jnp.int32),
            g_hit=jnp.where(root, g_first, c["g_hit"]),
            n=c["n"] + 1,
        )

    def segment(ci):
        c, i, grid = ci
        c = jax.lax.fori_loop(0, seg, step, c)
        grid = grid.at[i + 1].set(c["y"])
        return c, i + 1, grid

    grid0 = jnp.zeros((n_seg + 1, n_samples, n_state), real).at[0].set(y0)
    c, _, grid = jax.lax.while_loop(
        lambda ci: (ci[1] < n_seg) & jnp.any(ci[0]["active"]), segment, (carry0, 0, grid0)
    )
    kind = c["kind"]
    t_end = jnp.where(kind == _RUNNING, s1, c["t_end"])

    # Locate the crossing of the samples that stopped on a root function: θ ∈ (0, 1] with
    # g(RK step of θh from the last accepted state) = 0 (Illinois regula falsi).
    y, f = c["y"], c["f"]
    is_root = kind == _ROOT
    gate = c["n"] >= 0

    if len(directions):
        t_stop, y_stop = locate_crossing(
            tab, rhs, stops, params, t_end, y, f, h, c["root"], c["g"], c["g_hit"], is_root, gate
        )
    else:
        y_stop, t_stop = y, t_end

    # Result codes through the model contract.
    def code(p, t, yy, k):
        result = RESULTS.where(
            k == _RUNNING, model.final_result(p, t, yy), model.stop_result(p, t, yy)
        )
        return RESULTS.code(RESULTS.where(k == _NONFINITE, RESULTS.nonfinite, result))

    result = jax.vmap(code)(params, t_stop, y_stop, kind)

    # The model's own solution and summaries, on the segment grid plus the stop point.
    t_grid = (jnp.arange(n_seg + 1, dtype=real)[:, None] * (seg.astype(real) * h)[None, :]).T
    grid = jnp.swapaxes(grid, 0, 1)  # (N, K, state)

    def summarise(p, tg, yg, ts, ys, res, steps):
        valid = tg < ts
        tg = jnp.where(valid, tg, ts)
        yg = jnp.where(valid[:, None], yg, ys[None, :])
        nodes_t = jnp.concatenate([tg, ts[None]])
        nodes_y = jnp.concatenate([yg, ys[None, :]])
        nodes_f = jax.vmap(lambda t, v: model.vector_field(t, v, p))(nodes_t, nodes_y)
        nodes_f = jnp.where(jnp.isfinite(nodes_f), nodes_f, 0.0)
        raw = RawSolution(
            t=tg,
            y=yg,
            valid=valid,
            t_stop=ts,
            y_stop=ys,
            result=res,
            stats={"num_steps": steps, "num_rejected_steps": jnp.zeros_like(steps)},
            interpolation=Hermite(nodes_t, nodes_y, nodes_f),
        )
        sol = model.solution(p, raw)
        return model.summaries(sol), sol.stop_time, path_extremes(p, sol)

    summaries, stop_time, extremes = jax.vmap(summarise)(
        params, t_grid, grid, t_stop, y_stop, result, c["steps"]
    )
    return ModelChunkOutputs(
        summaries={k: jnp.asarray(v, real) for k, v in summaries.items()},
        result=result,
        stop_time=jnp.asarray(stop_time, real) + zeros,
        final_state=y_stop,
        error_ratio=c["emax"],
        step_level=jnp.full(n_samples, level, jnp.int32),
        refinements=jnp.zeros(n_samples, jnp.int32),
        extremes={k: jnp.asarray(v, real) for k, v in extremes.items()},
    )


_jitted = eqx.filter_jit(_run_impl)


def _run(model, settings, level, params, y0):
    return _jitted(model, settings, jnp.asarray(level, jnp.int32), params, y0)


def _check_inputs(model, params, y0, settings):
    from .engine import EnsembleSettings, _check_dtype

    if not isinstance(model, AbstractModel):
        raise TypeError(f"`model` must be a jaxflight model, got {type(model).__name__}.")
    if not isinstance(settings, EnsembleSettings):
        raise TypeError(f"`settings` must be EnsembleSettings, got {type(settings).__name__}.")
    _check_dtype(settings.dtype)
    real = jnp.float64 if settings.dtype == "float64" else jnp.float32
    y0 = jnp.asarray(y0)
    if y0.ndim != 2 or y0.shape[1] != len(model.state_names):
        raise ValueError(
            f"`y0` must have shape (N, {len(model.state_names)}) (model {model.name!r}: "
            f"{', '.join(model.state_names)}), got {y0.shape}."
        )
    n = y0.shape[0]
    y0 = y0.astype(real)

    def leaf(x):
        x = jnp.asarray(x)
        if x.ndim == 0 or x.shape[0] != n:
            raise ValueError(
                f"Every parameter leaf must be batched over the {n} samples (leading axis "
                f"{n}, e.g. from `jax.vmap(model.parameters)`), got a leaf of shape "
                f"{x.shape}; broadcast shared values with "
                "`jax.tree.map(lambda x: jnp.broadcast_to(x, (N,) + jnp.shape(x)), params)`."
            )
        return x.astype(real) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree.map(leaf, params), y0


def _take(params, y0, idx, size):
    full = np.concatenate([idx, np.full(size - len(idx), idx[0])])
    return jax.tree.map(lambda x: x[full], params), y0[full]


def run_model_chunk(
    model: AbstractModel,
    params: PyTree,
    y0: Float[ArrayLike, "N state"],
    settings: EnsembleSettings,
    *,
    threads: int | None = None,
) -> ModelChunkOutputs:
    """Integrate `N` samples of any contract model in lockstep, with error control.

    **Arguments:**

    - `model`: any [`jaxflight.AbstractModel`][] (e.g. [`jaxflight.PointMass`][],
      [`jaxflight.SixDof`][]).
    - `params`: the model's parameter pytree with every leaf batched over the samples
      (leading axis `N`), e.g. `jax.vmap(model.parameters)(configs)`.
    - `y0`: initial states, `(N, state)` (`jax.vmap(model.init)(params, initial)`).
    - `settings`: [`jaxflight.EnsembleSettings`][]: `duration` (s), `aoa_limit` (rad,
      passed to the model's stop events), `method` (tableau; the `-phasor` suffix is
      ignored here), `dt` (base step, in the model's independent variable per s of
      flight), `rtol`, `atol`, `error_control`, `max_refinements`, `dtype`,
      `segment` (steps between saved states), `solver` (the adaptive path's solver).
    - `threads`: CPU threads of the adaptive path called eagerly (default: the cores
      available). The samples are vmapped in groups of one size (16 or 32 samples, the
      last padded with copies of its first sample, discarded), dealt to that many
      threads; one compiled program serves every chunk size and thread count, and
      per-sample results do not depend on either (tested bitwise). Traced, one program
      runs every sample.

    With `settings.error_control` (the default) every sample is integrated adaptively as
    `simulate` integrates it (`settings.solver`, default Tsit5 as in `simulate`, with a
    PID controller at `rtol`/`atol`; `error_ratio` is 1,
    the bound every accepted step met, or `inf` for a non-finite state); eagerly, samples
    that ran out of steps are rerun with a larger budget. Without it, fixed steps of
    `settings.method` with the error estimate reported but not acted on (module
    docstring).

    **Returns:** [`ModelChunkOutputs`][].
    """
    params, y0 = _check_inputs(model, params, y0, settings)
    threads = resolve_threads(threads)
    if settings.error_control:
        return _run_adaptive(model, settings, params, y0, threads)
    return _run(model, settings, 0, params, y0)


def _group_size(model, n, max_steps):
    # A model with dense output keeps the state at each of up to `max_steps` steps per
    # sample; groups of samples are vmapped one after another so that a chunk's buffers
    # stay within `_GROUP_BYTES`.
    per_sample = 8 * len(model.state_names) * (max_steps + 1 if model.dense_output else 64)
    return int(max(1, min(n, _MAX_GROUP, _GROUP_BYTES // max(per_sample, 1))))


def _adaptive_impl(model, settings, max_steps, group, params, y0):
    from .._simulate import _solve

    _TRACES["run_model_chunk"] += 1
    real = y0.dtype
    n = y0.shape[0]
    rtol, atol = settings.tolerances
    solver = SOLVERS[settings.solver or "tsit5"]()
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    duration = jnp.asarray(settings.duration, real)
    ts = jnp.linspace(0.0, settings.duration, _ADAPTIVE_SAVE_POINTS).astype(real)
    aoa_limit = jnp.asarray(settings.aoa_limit, real)

    def one(args):
        p, y = args
        t1 = model.to_independent(p, duration)
        t_save = jnp.minimum(model.to_independent(p, ts), t1)
        sol = _solve(
            model,
            p,
            y,
            t_save,
            t1,
            solver,
            controller,
            None,
            max_steps,
            aoa_limit,
            diffrax.RecursiveCheckpointAdjoint(),
        )
        summaries = {k: jnp.asarray(v, real) for k, v in model.summaries(sol).items()}
        extremes = {k: jnp.asarray(v, real) for k, v in path_extremes(p, sol).items()}
        result = jnp.asarray(sol.result, jnp.int32)
        return summaries, result, sol.stop_time, sol.stop_state, extremes

    pad = -n % group
    full = jnp.concatenate([jnp.arange(n), jnp.zeros(pad, jnp.int32)])
    batched = jax.tree.map(lambda x: x[full].reshape((-1, group) + x.shape[1:]), (params, y0))
    out = jax.lax.map(jax.vmap(one), batched)
    summaries, result, stop_time, stop_state, extremes = jax.tree.map(
        lambda x: x.reshape((-1,) + x.shape[2:])[:n], out
    )
    finite = jnp.all(jnp.isfinite(stop_state), axis=1)
    return ModelChunkOutputs(
        summaries=summaries,
        result=result,
        stop_time=jnp.asarray(stop_time, real),
        final_state=stop_state,
        # Adaptive steps: every accepted step met the tolerance (its ratio is at most 1).
        error_ratio=jnp.where(finite, 1.0, jnp.inf).astype(real),
        step_level=jnp.zeros(n, jnp.int32),
        refinements=jnp.zeros(n, jnp.int32),
        extremes=extremes,
    )


_adaptive = eqx.filter_jit(_adaptive_impl)


def _adaptive_in_parts(model, settings, max_steps, params, y0, threads):
    """`_adaptive` of every sample, in groups of one size dealt to up to `threads`
    threads (XLA-CPU runs one computation per core), each thread running its groups one
    after another.

    Every group has the same size (16 or `_MAX_GROUP` samples, within the dense-output
    bound; the last padded with copies of its own first sample, discarded), so one
    compiled program serves any chunk size, thread count and retry subset of a model and
    its settings, and every sample takes the same vectorised code path: results do not
    depend on the number of threads or the chunk (tested bitwise).
    """
    n = y0.shape[0]
    group = _group_size(model, _LANES * -(-n // _LANES), max_steps)
    if group >= _LANES:
        group -= group % _LANES  # whole SIMD lane groups (a remainder loop rounds apart)
    n_groups = -(-n // group)
    starts = np.arange(n_groups) * group
    index = starts[:, None] + np.arange(group)[None, :]
    index = np.where(index < n, index, starts[:, None])  # padding: the group's first sample
    params, y0 = jax.tree.map(jnp.asarray, (params, y0))
    parts = max(1, min(threads, n_groups))

    def run(i):
        outs = []
        for g in range(i, n_groups, parts):
            p, y = jax.tree.map(lambda x: x[index[g]], (params, y0))
            outs.append(jax.block_until_ready(_adaptive(model, settings, max_steps, group, p, y)))
        return outs

    first = jax.tree.map(lambda x: x[index[0]], (params, y0))
    program = (model, settings, max_steps, group, *first)
    outs = map_in_threads(run, [(i,) for i in range(parts)], program)
    ordered = [outs[g % parts][g // parts] for g in range(n_groups)]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[:n], *ordered)


def _lockstep_settings(settings):
    from . import _lockstep

    tab, order = _lockstep.diffrax_tableau(SOLVERS[settings.solver or "tsit5"]())
    rtol, atol = settings.tolerances
    return _lockstep.LockstepSettings(
        tableau=tab,
        order=order,
        rtol=float(rtol),
        atol=float(atol),
        duration=float(settings.duration),
        save_points=_ADAPTIVE_SAVE_POINTS,
        aoa_limit=float(settings.aoa_limit),
    )


def _lockstep_kernel(model, settings, params, y0):
    """The C kernel of `_lockstep.lane_group_run` for this model, settings and input
    layout (`EnsembleSettings.backend = "compiled"`), or `KernelUnavailable` saying why."""
    from . import _lockstep, compiled

    compiled.require()
    if not _lockstep.applies(model):
        raise compiled.KernelUnavailable(
            f"model {model.name!r} reads a dense output (`dense_output`) without naming the "
            "maxima it reads from it (`interpolated_maxima`); use backend = 'auto' or 'xla'."
        )
    cfg = _lockstep_settings(settings)
    lanes = compiled.lanes(settings.dtype)

    def lane(x):
        return jax.ShapeDtypeStruct((lanes,) + jnp.shape(x)[1:], jnp.result_type(x))

    spec = jax.tree.map(lane, (params, y0))
    leaves, tree = jax.tree.flatten(spec)
    try:
        key = ("lockstep", model, cfg, tree, tuple((x.shape, str(x.dtype)) for x in leaves))
        hash(key)
    except TypeError:
        raise compiled.KernelUnavailable("the model holds unhashable data") from None

    def trace():
        def flat(max_steps, *xs):
            p, y = jax.tree.unflatten(tree, xs)
            return _lockstep.lane_group_run(model, cfg, p, y, max_steps)

        closed, out_shape = jax.make_jaxpr(flat, return_shape=True)(
            jax.ShapeDtypeStruct((), jnp.int32), *leaves
        )
        return closed, jax.tree.structure(out_shape), [False] + [True] * len(leaves)

    # The right-hand side, called by every stage and the root steps, becomes one C function
    # (inlined ~30 times, a point-mass kernel took gcc 300 s); without loop-header copying
    # gcc builds the rest in 13 s instead of 120 s (its SSA update on the many small
    # loops), measured on that kernel.
    return (
        compiled.kernel(key, trace, lanes, outline=_OUTLINE_RHS, extra_flags=()),
        cfg,
    )


def _lockstep_outputs_impl(model, cfg, params, out):
    from . import _lockstep

    summaries, code, stop_time, extremes = _lockstep.raw_solutions(model, cfg, params, out)
    finite = jnp.all(jnp.isfinite(out["y_stop"]), axis=1)
    n = code.shape[0]
    real = out["t_stop"].dtype
    return ModelChunkOutputs(
        summaries=summaries,
        result=code,
        stop_time=stop_time,
        final_state=out["y_stop"],
        # Adaptive steps: every accepted step met the tolerance (its ratio is below 1).
        error_ratio=jnp.where(finite, 1.0, jnp.inf).astype(real),
        step_level=jnp.zeros(n, jnp.int32),
        refinements=jnp.zeros(n, jnp.int32),
        extremes=extremes,
    )


_lockstep_outputs = eqx.filter_jit(_lockstep_outputs_impl)


def _run_lockstep(model, settings, params, y0, threads):
    """Every sample on the compiled lockstep kernel; samples out of steps are rerun with
    a 4x budget (the same kernel: the budget is an input), up to `_MAX_STEPS`."""
    from . import _lockstep

    k, cfg = _lockstep_kernel(model, settings, params, y0)
    n = y0.shape[0]
    leaves = [np.asarray(x) for x in jax.tree.leaves((params, y0))]
    max_steps = _FIRST_MAX_STEPS
    out = {key: np.array(v) for key, v in k.run([np.int32(max_steps)] + leaves, n, threads).items()}
    while max_steps < _MAX_STEPS:
        idx = np.flatnonzero(out["kind"] == _lockstep.MAX_STEPS)
        if idx.size == 0:
            break
        max_steps *= 4
        part = k.run([np.int32(max_steps)] + [x[idx] for x in leaves], idx.size, threads)
        for key, v in part.items():
            out[key][idx] = np.asarray(v)
    # The summaries (an XLA program) on whole groups of `_LANES` (padded with sample 0):
    # a vectorised loop's remainder would round a sample differently by its position.
    full = np.concatenate([np.arange(n), np.zeros(-n % _LANES, np.int64)])
    padded = jax.tree.map(lambda x: jnp.asarray(x)[full], (params, out))
    res = _lockstep_outputs(model, cfg, *padded)
    return jax.tree.map(lambda x: x[:n], res)


def _run_adaptive(model, settings, params, y0, threads=1):
    n = y0.shape[0]
    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves((params, y0)))
    max_steps = _FIRST_MAX_STEPS
    if traced:
        return _adaptive(model, settings, max_steps, _group_size(model, n, max_steps), params, y0)
    if settings.backend == "compiled":
        return _run_lockstep(model, settings, params, y0, threads)
    out = _adaptive_in_parts(model, settings, max_steps, params, y0, threads)
    # Samples that ran out of steps are rerun with a 4x budget, up to `_MAX_STEPS`.
    while max_steps < _MAX_STEPS:
        idx = np.flatnonzero(np.asarray(out.result) == RESULTS.code(RESULTS.max_steps_reached))
        if idx.size == 0:
            break
        max_steps *= 4
        sub_p = jax.tree.map(lambda x: x[idx], params)
        part = _adaptive_in_parts(model, settings, max_steps, sub_p, y0[idx], threads)
        out = jax.tree.map(lambda a, b: jnp.asarray(a).at[idx].set(b), out, part)
    return out


__all__ = ["ModelChunkOutputs", "run_model_chunk", "trace_count"]

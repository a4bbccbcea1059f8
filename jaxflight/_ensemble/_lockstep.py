"""Adaptive Runge–Kutta of a contract model over a lane group, in plain lax primitives.

The contract engine's compiled path ([`jaxflight.run_model_chunk`][] with
`backend = "compiled"`, eager CPU calls; opt-in): `lane_group_run` integrates a small
group of samples side by side, every sample with its own time and step, as `simulate`
integrates it — the diffrax solver's own tableau (Tsit5, Dopri5, Dopri8: all
first-same-as-last), diffrax's `PIDController` at its defaults (integral control: factor
`0.9 · r^{−1/order}` clipped to `[1, 10]` after an accepted step and `[0.2, 0.9]` after a
rejected one; RMS error norm scaled by `atol + rtol · max(|y₀|, |y₁|)`) and diffrax's
initial step (Hairer's `_select_initial_step`). The group loops until its last sample has
stopped, so a sample costs the steps of the slowest sample of its group (8 float64 or 16
float32 samples; dispersed 105 mm shots differ by ~10 % in steps). The group's samples never
interact: a stopped sample's state is frozen, so results do not depend on the neighbours.

It is written in the primitives the C translation (`_codegen.py`) supports — no
diffrax, no callbacks — so `compiled.kernel` turns it into one C loop per lane group;
the same function also runs under XLA (the tests compare both, and both with diffrax).
What differs from `simulate` and why:

- **Stop events.** A real-valued stop function (ground impact) that changes sign over an
  accepted step is located on a partial step `θh` of the same method from the step's start
  (Illinois regula falsi on θ, as the fixed-step path), where diffrax runs Newton on its
  interpolant: both to far below the tolerance. A boolean stop condition ends the run at
  the end of the step where it turns true, as in diffrax.
- **Save points** are partial steps of the method from the start of the accepted step
  through them (its accuracy; one more step per save point), where diffrax uses the
  solver's own interpolant. Extremes read from save points (`max_total_aoa_deg`) are
  those of the save grid in both.
- **Dense output.** No buffer of every step: for each state component the model names in
  `interpolated_maxima` (trajectories: the height, for the apex), the step in which its
  rate turns from positive to non-positive at the highest value so far is kept, and the
  model's `solution` gets a Hermite interpolation through the save points and that step
  — on that step the very interpolant `simulate` builds through every step (the apex
  Newton of `apex_height` starts at the highest save point and converges into it).
- **The step budget** (`max_steps`) is an input, so one kernel reruns samples that ran out
  of steps with a larger one.
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from ._integrators import ButcherTableau, materialised, rk_step

# End kinds of a sample (as contract_engine's, plus the step budget).
RUNNING, ROOT, CONDITION, NONFINITE, MAX_STEPS = 0, 1, 2, 3, 4
_ROOT_ITERATIONS = 24


def _batched_rhs(model):
    def one(t, y, p):
        return model.vector_field(t, y, p)

    vf = jax.vmap(one)

    def rhs(s, y, params):
        return vf(jnp.broadcast_to(jnp.reshape(s, (-1,)), y.shape[:1]), y, params)

    return rhs


def _stop_values(model, aoa_limit):
    """`(t, y, params) -> (roots (N, r), conditions (N, c), directions)` over the batch."""

    def one(t, y, p):
        fns = model.engine_stop_functions(p, jnp.asarray(aoa_limit, y.dtype))
        vals = [fn(t, y, p) for fn, _ in fns]
        roots = [jnp.asarray(v, y.dtype) for v in vals if jnp.result_type(v) != jnp.bool_]
        conds = [jnp.asarray(v) for v in vals if jnp.result_type(v) == jnp.bool_]
        r = jnp.stack(roots) if roots else jnp.zeros((0,), y.dtype)
        c = jnp.stack(conds) if conds else jnp.zeros((0,), bool)
        return r, c

    return jax.vmap(one)


def _directions(model, params0, y0, aoa_limit):
    """Directions of the real-valued stop functions (in order), found at trace time."""
    fns = model.engine_stop_functions(params0, jnp.asarray(aoa_limit, y0.dtype))
    out = []
    for fn, d in fns:
        shape = jax.eval_shape(lambda fn=fn: fn(jnp.zeros((), y0.dtype), y0, params0))
        if shape.dtype != jnp.bool_:
            out.append(d)
    return tuple(out)


def _crossed(g_old, g_new, directions):
    """(N, r) booleans: root function j changed sign over the step in its direction."""
    cols = []
    for j, d in enumerate(directions):
        a, b = g_old[:, j], g_new[:, j]
        down = (a > 0) & (b <= 0)
        up = (a < 0) & (b >= 0)
        cols.append(down if d is False else up if d is True else down | up)
    if not cols:
        return jnp.zeros(g_old.shape[:1] + (0,), bool)
    return jnp.stack(cols, axis=1)


def diffrax_tableau(solver) -> tuple[ButcherTableau, int]:
    """The explicit FSAL tableau of a diffrax Runge–Kutta solver as a `ButcherTableau`
    (error row over the stages; its end-point slot is zero) and the controller's order."""
    import diffrax

    tab = solver.tableau
    if not tab.fsal or tab.c[-1] != 1.0:
        raise ValueError(f"{type(solver).__name__}: only first-same-as-last tableaus")
    a = ((),) + tuple(tuple(float(x) for x in row) for row in tab.a_lower)
    c = (0.0,) + tuple(float(x) for x in tab.c)
    order = int(solver.order(diffrax.ODETerm(lambda t, y, args: y)))
    error = (tuple(float(x) for x in tab.b_error) + (0.0,),)
    return (
        ButcherTableau(
            a=a,
            b=tuple(float(x) for x in tab.b_sol),
            c=c,
            order=order,
            error=error,
            error_order=order,
        ),
        order,
    )


class LockstepSettings(eqx.Module):
    """Static settings of `lane_group_run` (part of the kernel's key)."""

    tableau: ButcherTableau
    order: int = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    save_points: int = eqx.field(static=True)
    aoa_limit: float = eqx.field(static=True)


def _rms(x):
    return jnp.sqrt(jnp.sum(x * x, axis=-1) / x.shape[-1])


def _pick(x, idx):
    """`x[i, idx[i]]` for every row `i` (`x`: (B, K, ...), `idx`: (B,))."""
    return jax.vmap(lambda row, i: row[i])(x, idx)


def _put(x, idx, v, where):
    """`x[i, idx[i]] = v[i]` for the rows `where` is True."""

    def one(row, i, val, w):
        return row.at[i].set(jnp.where(w, val, row[i]))

    return jax.vmap(one)(x, idx, v, where)


def locate_crossing(tab, rhs, stops, params, t, y, f, h, root, g_old, g_hit, is_root, gate):
    """Where stop function `root` (per sample) crossed zero over the step of `h` from
    `(t, y)` (first stage `f`): `θ ∈ [0, 1]` with that function zero at the end of a partial
    step `θh` of the same method, by Illinois regula falsi (superlinear from both sides),
    for the samples `is_root`. Returns `(t + θh, the state there)`; other samples keep
    `(t, y)`. `g_old`: the stop functions at `t` (N, r); `g_hit`: `root`'s value at the
    full step."""

    def partial(theta):
        y_th, _ = rk_step(tab, rhs, t[:, None], y, f, (theta * h)[:, None], params, gate=gate)
        g_th, _ = stops(t + theta * h, y_th, params)
        return y_th, jnp.take_along_axis(g_th, root[:, None], axis=1)[:, 0]

    # Bracket [0, 1]: the root function at the step start and at the full step.
    g_a = jnp.take_along_axis(g_old, root[:, None], axis=1)[:, 0]
    g_a = jnp.where(is_root, g_a, -1.0)
    g_b = jnp.where(is_root, g_hit, 1.0)
    zero, one = jnp.zeros_like(t), jnp.ones_like(t)

    def illinois(_, st):
        th_a, g_a, th_b, g_b, side, _, _ = st
        den = g_b - g_a
        th = jnp.where(den != 0, (th_a * g_b - th_b * g_a) / jnp.where(den != 0, den, 1.0), th_b)
        th = jnp.clip(th, jnp.minimum(th_a, th_b), jnp.maximum(th_a, th_b))
        y_th, g = partial(th)
        same_a = jnp.sign(g) == jnp.sign(g_a)
        # Replace the endpoint of g's sign; halve the other's value when the same endpoint
        # is kept twice (Illinois).
        new_th_a = jnp.where(same_a, th, th_a)
        new_g_a = jnp.where(same_a, g, jnp.where(side == 1, 0.5 * g_a, g_a))
        new_th_b = jnp.where(same_a, th_b, th)
        new_g_b = jnp.where(same_a, jnp.where(side == -1, 0.5 * g_b, g_b), g)
        side = jnp.where(same_a, -1, 1).astype(jnp.int32)
        done = g == 0
        return (
            jnp.where(done, th, new_th_a),
            jnp.where(done, 0.0, new_g_a),
            jnp.where(done, th, new_th_b),
            jnp.where(done, 0.0, new_g_b),
            side,
            th,
            y_th,
        )

    st = (zero, g_a, one, g_b, jnp.zeros(t.shape, jnp.int32), one, y)
    *_, theta, y_root = jax.lax.fori_loop(0, _ROOT_ITERATIONS, illinois, st)
    theta = jnp.where(is_root, theta, 0.0)
    return t + theta * h, jnp.where(is_root[:, None], y_root, y)


def _stacked(xs, empty_shape, dtype):
    return jnp.stack(xs, axis=1) if xs else jnp.zeros(empty_shape, dtype)


def lane_group_run(model, cfg: LockstepSettings, params, y0, max_steps):
    """Integrate `B` samples (`y0`: (B, state); every `params` leaf batched over B) to
    their stop or to `cfg.duration`, at most `max_steps` steps each (a traced int32).

    Returns a dict of per-sample arrays: `t_stop`, `y_stop`, `kind` (end kind), `steps`,
    `rejected`, `saves` (B, K, state) at the save times, `n_saved` (save points reached),
    `t_save` (B, K), and for each `model.interpolated_maxima` component the kept step
    `max_t` (B, m, 2), `max_y` (B, m, 2, state), `max_found` (B, m).
    """
    tab = cfg.tableau
    order = cfg.order
    rtol, atol = cfg.rtol, cfg.atol
    b, n_state = y0.shape
    real = y0.dtype
    rhs = _batched_rhs(model)
    stops = _stop_values(model, cfg.aoa_limit)
    params0 = jax.tree.map(lambda x: x[0], params)
    directions = _directions(model, params0, y0[0], cfg.aoa_limit)
    channels = tuple(model.interpolated_maxima)
    k = cfg.save_points
    duration = jnp.asarray(cfg.duration, real)
    ts = jnp.linspace(0.0, cfg.duration, k).astype(real)
    t1 = jax.vmap(lambda p: model.to_independent(p, duration))(params)
    t1 = jnp.broadcast_to(t1, (b,)).astype(real)
    t_save = jnp.minimum(jax.vmap(lambda p: model.to_independent(p, ts))(params), t1[:, None])
    zeros = jnp.zeros(b, real)
    izeros = jnp.zeros(b, jnp.int32)
    gate = max_steps >= 0  # always True: a traced predicate for `materialised`

    # diffrax's initial step (`_select_initial_step`, RMS norm).
    f0 = rhs(zeros, y0, params)
    finite0 = jnp.all(jnp.isfinite(y0), axis=1) & jnp.all(jnp.isfinite(f0), axis=1)
    f0 = jnp.where(finite0[:, None], f0, 0.0)
    y0s = jnp.where(finite0[:, None], y0, 0.0)
    scale0 = atol + jnp.abs(y0s) * rtol
    d0 = _rms(y0s / scale0)
    d1 = _rms(f0 / scale0)
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))
    f1 = materialised(gate, lambda v: rhs(h0, v, params), y0s + h0[:, None] * f0)
    d2 = _rms((f1 - f0) / scale0) / h0
    md = jnp.maximum(d1, d2)
    h1 = jnp.where(
        md <= 1e-15,
        jnp.maximum(1e-6, h0 * 1e-3),
        (0.01 / jnp.where(md <= 1e-15, 1.0, md)) ** (1.0 / order),
    )
    h_init = jnp.minimum(jnp.minimum(100 * h0, h1), t1)

    g0, c0 = stops(zeros, y0s, params)
    stopped0 = finite0 & jnp.any(c0, axis=1)
    # Save points at t = 0 (and any at or before it).
    at0 = t_save <= 0
    saves0 = jnp.where(at0[:, :, None], y0s[:, None, :], 0.0)
    n0 = jnp.sum(at0.astype(jnp.int32), axis=1)
    carry0 = dict(
        t=zeros,
        y=y0s,
        f=f0,
        h=h_init,
        g=g0,
        active=finite0 & ~stopped0,
        kind=jnp.select([~finite0, stopped0], [NONFINITE, CONDITION], RUNNING).astype(jnp.int32),
        root=izeros,
        h_root=zeros,
        g_hit=zeros,
        steps=izeros,
        rejected=izeros,
        saves=saves0,
        n_saved=n0,
        # per interpolated maximum (lists, not one array: no scatter in the step)
        best=[jnp.full(b, -jnp.inf, real) for _ in channels],
        max_t=[jnp.zeros((b, 2), real) for _ in channels],
        max_y=[jnp.zeros((b, 2, n_state), real) for _ in channels],
        max_found=[jnp.zeros(b, bool) for _ in channels],
    )

    def save_due(c, t_end):
        nxt = _pick(t_save, jnp.minimum(c["n_saved"], k - 1))
        return (c["n_saved"] < k) & (nxt <= t_end)

    def write_saves(c, adv, t_new):
        """Save points in `(t, t_new]` of the lanes `adv`: a partial step of the method
        from the step's start (the method's accuracy; a cubic Hermite of the step was
        1e-3° off in a 6-DOF's yaw)."""

        def body(s):
            due = adv & save_due(s, t_new)
            j = jnp.minimum(s["n_saved"], k - 1)
            hh = jnp.where(due, jnp.maximum(_pick(t_save, j) - s["t"], 0.0), 0.0)
            v, _ = rk_step(
                tab, rhs, s["t"][:, None], s["y"], s["f"], hh[:, None], params, gate=gate
            )
            return dict(
                s,
                saves=_put(s["saves"], j, v, due),
                n_saved=s["n_saved"] + due.astype(jnp.int32),
            )

        return jax.lax.while_loop(lambda s: jnp.any(adv & save_due(s, t_new)), body, c)

    def step(c):
        t, y, f, h = c["t"], c["y"], c["f"], c["h"]
        act = c["active"]
        h = jnp.where(act, h, 0.0)
        y_new, ks = rk_step(tab, rhs, t[:, None], y, f, h[:, None], params, gate=gate)
        f_new = ks[-1]
        err = h[:, None] * sum(e * kk for e, kk in zip(tab.error[0], ks) if e != 0.0)
        nan = jnp.any(jnp.isnan(y_new), axis=1)
        y_cand = jnp.where(nan[:, None], y, y_new)
        r = _rms(err / (atol + rtol * jnp.maximum(jnp.abs(y), jnp.abs(y_cand))))
        finite = jnp.all(jnp.isfinite(y_new), axis=1) & jnp.all(jnp.isfinite(f_new), axis=1)
        finite = finite & jnp.isfinite(r)
        keep = act & finite & (r < 1.0)
        safe_r = jnp.where(finite & (r > 0), r, 1.0)
        factor = 0.9 * (1.0 / safe_r) ** (1.0 / order)
        factor = jnp.where(finite & (r == 0), 10.0, factor)
        factor = jnp.where(keep, jnp.clip(factor, 1.0, 10.0), jnp.clip(factor, 0.2, 0.9))
        factor = jnp.where(finite, factor, 0.2)

        t_new = jnp.where(keep & (t + h >= t1), t1, t + h)
        g_new, cond = stops(t_new, y_new, params)
        cross = _crossed(c["g"], g_new, directions) & keep[:, None]
        hit_root = jnp.any(cross, axis=1)
        hit_cond = keep & jnp.any(cond, axis=1) & ~hit_root
        adv = keep & ~hit_root
        done_t = adv & ~hit_cond & (t_new >= t1)
        steps = c["steps"] + act.astype(jnp.int32)
        out_of_steps = act & ~hit_root & ~hit_cond & ~done_t & (steps >= max_steps)
        # A step too short to move t (a non-finite state that no step fixes): stop.
        stuck = act & ~keep & (t + h * factor <= t)

        c = write_saves(c, adv, t_new)
        # The kept step of each interpolated maximum.
        best, max_t, max_y, found = [], [], [], []
        for i, ch in enumerate(channels):
            top = jnp.maximum(y[:, ch], y_new[:, ch])
            turn = adv & (f[:, ch] > 0) & (f_new[:, ch] <= 0) & (top > c["best"][i])
            best.append(jnp.where(turn, top, c["best"][i]))
            pair_t = jnp.stack([t, t_new], axis=1)
            pair_y = jnp.stack([y, y_new], axis=1)
            max_t.append(jnp.where(turn[:, None], pair_t, c["max_t"][i]))
            max_y.append(jnp.where(turn[:, None, None], pair_y, c["max_y"][i]))
            found.append(c["max_found"][i] | turn)

        first = jnp.argmax(cross, axis=1).astype(jnp.int32) if cross.shape[1] else c["root"]
        g_first = (
            jnp.take_along_axis(g_new, first[:, None], axis=1)[:, 0] if cross.shape[1] else zeros
        )
        stop_now = hit_root | hit_cond | done_t | out_of_steps | stuck
        kind = jnp.select(
            [hit_root, hit_cond, out_of_steps, stuck],
            [ROOT, CONDITION, MAX_STEPS, NONFINITE],
            c["kind"],
        ).astype(jnp.int32)
        h_next = jnp.where(adv, jnp.minimum(h * factor, t1 - t_new), h * factor)
        return dict(
            c,
            t=jnp.where(adv, t_new, t),
            y=jnp.where(adv[:, None], y_new, y),
            f=jnp.where(adv[:, None], f_new, f),
            h=jnp.where(act, h_next, c["h"]),
            g=jnp.where(adv[:, None], g_new, c["g"]),
            active=act & ~stop_now,
            kind=kind,
            root=jnp.where(hit_root, first, c["root"]),
            h_root=jnp.where(hit_root, h, c["h_root"]),
            g_hit=jnp.where(hit_root, g_first, c["g_hit"]),
            steps=steps,
            rejected=c["rejected"] + (act & ~keep).astype(jnp.int32),
            best=best,
            max_t=max_t,
            max_y=max_y,
            max_found=found,
        )

    c = jax.lax.while_loop(lambda c: jnp.any(c["active"]), step, carry0)

    # Locate the crossing on a partial step θh from the last accepted state.
    t, y, f = c["t"], c["y"], c["f"]
    kind = c["kind"]
    is_root = kind == ROOT
    h = jnp.where(is_root, c["h_root"], 0.0)
    if len(directions):
        t_stop, y_stop = locate_crossing(
            tab, rhs, stops, params, t, y, f, h, c["root"], c["g"], c["g_hit"], is_root, gate
        )
        # Save points between the last accepted step and the crossing.
        c = write_saves(c, is_root, t_stop)
    else:
        y_stop, t_stop = y, t
    return dict(
        t_stop=t_stop,
        y_stop=y_stop,
        kind=kind,
        steps=c["steps"],
        rejected=c["rejected"],
        saves=c["saves"],
        n_saved=c["n_saved"],
        t_save=t_save,
        max_t=_stacked(c["max_t"], (b, 0, 2), real),
        max_y=_stacked(c["max_y"], (b, 0, 2, n_state), real),
        max_found=_stacked(c["max_found"], (b, 0), bool),
    )


def raw_solutions(model, cfg: LockstepSettings, params, out):
    """The model's summaries, result codes, stop times and path extremes of
    `lane_group_run`'s outputs (vmapped over the samples; an XLA program)."""
    from .._interpolation import Hermite
    from .._models.base import RawSolution
    from .._plausibility import path_extremes
    from .._results import RESULTS

    real = out["t_stop"].dtype
    k = cfg.save_points

    def one(p, o):
        ts, ys = o["t_stop"], o["y_stop"]
        valid = jnp.arange(k) < o["n_saved"]
        t = jnp.where(valid, o["t_save"], ts)
        y = jnp.where(valid[:, None], o["saves"], ys[None, :])
        # Hermite nodes: the save points, the kept steps of the maxima, the stop point.
        nodes_t = [t, jnp.reshape(jnp.where(o["max_found"][:, None], o["max_t"], ts), (-1,))]
        nodes_y = [
            y,
            jnp.reshape(
                jnp.where(o["max_found"][:, None, None], o["max_y"], ys), (-1, ys.shape[0])
            ),
        ]
        nodes_t = jnp.concatenate(nodes_t + [ts[None]])
        nodes_y = jnp.concatenate(nodes_y + [ys[None, :]])
        order = jnp.argsort(nodes_t, stable=True)
        nodes_t, nodes_y = nodes_t[order], nodes_y[order]
        nodes_f = jax.vmap(lambda tt, v: model.vector_field(tt, v, p))(nodes_t, nodes_y)
        nodes_f = jnp.where(jnp.isfinite(nodes_f), nodes_f, 0.0)
        kind = o["kind"]
        result = RESULTS.where(
            kind == RUNNING, model.final_result(p, ts, ys), model.stop_result(p, ts, ys)
        )
        result = RESULTS.where(kind == MAX_STEPS, RESULTS.max_steps_reached, result)
        result = RESULTS.where(kind == NONFINITE, RESULTS.nonfinite, result)
        code = RESULTS.code(result)
        raw = RawSolution(
            t=t,
            y=y,
            valid=valid,
            t_stop=ts,
            y_stop=ys,
            result=code,
            stats={
                "num_steps": o["steps"],
                "num_accepted_steps": o["steps"] - o["rejected"],
                "num_rejected_steps": o["rejected"],
            },
            interpolation=Hermite(nodes_t, nodes_y, nodes_f),
        )
        sol = model.solution(p, raw)
        summaries = {key: jnp.asarray(v, real) for key, v in model.summaries(sol).items()}
        extremes = {key: jnp.asarray(v, real) for key, v in path_extremes(p, sol).items()}
        return summaries, code, jnp.asarray(sol.stop_time, real), extremes

    return jax.vmap(one)(params, out)


def applies(model) -> bool:
    """Whether `lane_group_run` can integrate `model`: one whose solution needs no dense
    output, or names the maxima it reads from it (`interpolated_maxima`)."""
    return (not model.dense_output) or bool(model.interpolated_maxima)


__all__ = ["LockstepSettings", "applies", "diffrax_tableau", "lane_group_run", "raw_solutions"]

"""The batched ensemble engine (`run_chunk`) against `simulate`, sample by sample.

Physics checks: every model agrees with the adaptive reference; per-sample parameters are
each sample's own; a diverging or NaN sample is flagged and cannot disturb the others; no
recompilation across chunks; pathwise gradients match finite differences; lock-in is
detected exactly at the resonance p = ω₁.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError

import jaxflight as jf
from jaxflight._ensemble import engine

CL0_RESONANCE = 0.035790026500458545  # p_ss = 3 ω₁ for the Table 1 missile (C_ℓp = −2)


def _resonance_config(case, cl0=CL0_RESONANCE):
    cfg = case.config
    return eqx.tree_at(lambda c: c.aero, cfg, cfg.aero.replace(Cl0=cl0))


def _samples(n, seed=0, k1_max=0.25, roll_rate=0.0):
    rng = np.random.default_rng(seed)
    return dict(
        k1=rng.uniform(0.02, k1_max, n),
        k2=rng.uniform(0.0, 0.05, n),
        theta1=rng.uniform(0, 2 * np.pi, n),
        theta2=rng.uniform(0, 2 * np.pi, n),
        roll_angle=rng.uniform(0, 2 * np.pi, n),
        roll_rate=np.full(n, roll_rate),
    )


def _resolve(params, s):
    init = jf.ModalInitialState(**{k: jnp.asarray(v) for k, v in s.items()})
    xi0, dxi0, phi0, pbar0 = init.resolve(params)
    n = len(s["k1"])
    return xi0, dxi0, phi0, pbar0 + jnp.zeros(n)


def _reference(model, params, s, i, duration):
    init = jf.ModalInitialState(**{k: float(v[i]) for k, v in s.items()})
    return jf.simulate(
        model,
        params,
        init,
        duration=duration,
        ts=jnp.array([0.0, duration]),
        rtol=1e-11,
        atol=1e-13,
        solver=diffrax.Dopri8(),
    )


MODELS = {
    "coupled": (jf.CoupledYawRoll(), 0.0),
    "prescribed_roll": (jf.PrescribedRoll(), 12.0),
    "prescribed_roll_spin": (jf.PrescribedRoll(spin=lambda t: 6.0 + 3.0 * t), 0.0),
    "induced_roll": (jf.InducedRoll(), 2.0),
    "linear": (jf.LinearTricyclic(), 12.0),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_matches_simulate_every_model(name, table1_case):
    model, roll_rate = MODELS[name]
    params = _resonance_config(table1_case).nondimensional()
    duration = 4.0
    s = _samples(3, seed=1, roll_rate=roll_rate)
    out = engine.run_chunk(
        model, params, *_resolve(params, s), engine.EnsembleSettings(duration=duration)
    )
    assert np.all(np.asarray(out.result) == jf.RESULTS.code("successful"))
    for i in range(3):
        ref = _reference(model, params, s, i, duration)
        assert int(ref.result) == jf.RESULTS.code("successful")
        np.testing.assert_allclose(out.final_xi[i], ref.xi[-1], rtol=0, atol=1e-6)
        np.testing.assert_allclose(out.final_roll_rate[i], ref.roll_rate[-1], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(out.final_state[i], ref.state[-1], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(out.stop_time[i], duration, rtol=1e-12)


def test_resonance_passage_accuracy_and_max_aoa(table1_case):
    """Default settings meet the benchmark target on the resonance passage (8 s, 4 samples),
    and the dense maximum of |ξ| matches a finely sampled reference."""
    params = _resonance_config(table1_case).nondimensional()
    duration = 8.0
    s = _samples(4, seed=2)
    out = engine.run_chunk(
        jf.CoupledYawRoll(),
        params,
        *_resolve(params, s),
        engine.EnsembleSettings(duration=duration),
    )
    for i in range(4):
        init = jf.ModalInitialState(**{k: float(v[i]) for k, v in s.items()})
        ref = jf.simulate(
            jf.CoupledYawRoll(),
            params,
            init,
            duration=duration,
            ts=jnp.linspace(0.0, duration, 40001),
            rtol=1e-11,
            atol=1e-13,
        )
        assert abs(out.final_xi[i] - ref.xi[-1]) < 1e-6
        assert abs(out.final_roll_rate[i] / ref.roll_rate[-1] - 1) < 1e-6
        assert abs(out.max_total_aoa[i] - np.max(np.abs(ref.xi))) < 3e-4


def test_per_sample_parameters(table1_case):
    """A leaf of shape (N,) gives each sample its own parameter: the batch equals N runs."""
    cfgs = [_resonance_config(table1_case, c) for c in (0.02, CL0_RESONANCE, 0.06)]
    plist = [c.nondimensional() for c in cfgs]
    base = plist[0]
    params = eqx.tree_at(lambda p: p.Cl0, base, jnp.stack([p.Cl0 for p in plist]))
    s = _samples(3, seed=3)
    settings = engine.EnsembleSettings(duration=3.0)
    batch = engine.run_chunk(jf.CoupledYawRoll(), params, *_resolve(params, s), settings)
    for i in range(3):
        si = {k: v[i : i + 1] for k, v in s.items()}
        one = engine.run_chunk(jf.CoupledYawRoll(), plist[i], *_resolve(plist[i], si), settings)
        np.testing.assert_allclose(batch.final_state[i], one.final_state[0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batch.max_total_aoa[i], one.max_total_aoa[0], rtol=1e-12)
    # Different roll drives give different final roll rates (the leaf really is per sample).
    assert len(set(np.round(np.asarray(batch.final_roll_rate), 3))) == 3


# Under a transformation the engine runs the base step for every sample (no refinement):
# a step at which the eager call needs none, so both run the same steps.
TRACED_DT = 0.02


def test_vmap_over_chunks_equals_loop(table1_case):
    params = _resonance_config(table1_case).nondimensional()
    settings = engine.EnsembleSettings(duration=1.0, dt=TRACED_DT)
    inits = [_resolve(params, _samples(2, seed=k)) for k in (4, 5)]
    stacked = jax.tree.map(lambda *a: jnp.stack(a), *inits)
    vm = jax.vmap(
        lambda a, b, c, d: engine.run_chunk(jf.CoupledYawRoll(), params, a, b, c, d, settings)
    )(*stacked)
    for k, init in enumerate(inits):
        loop = engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings)
        assert np.all(np.asarray(loop.step_level) == 0)
        np.testing.assert_allclose(vm.final_state[k], loop.final_state, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(vm.result[k], loop.result)


def test_traced_call_flags_samples_missing_the_tolerance(table1_case):
    """Under `jit` no sample can be refined: at a base step too long for the tolerance
    every sample is `solver_failed` (with its error ratio), never a plausible number."""
    params = _resonance_config(table1_case).nondimensional()
    init = _resolve(params, _samples(2, seed=4))
    settings = engine.EnsembleSettings(duration=1.0, dt=0.2)
    traced = jax.jit(lambda *a: engine.run_chunk(jf.CoupledYawRoll(), params, *a, settings))(*init)
    assert np.all(np.asarray(traced.error_ratio) > 1.0)
    assert np.all(np.asarray(traced.result) == jf.RESULTS.code("solver_failed"))
    eager = engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings)
    assert np.all(np.asarray(eager.result) == jf.RESULTS.code("successful"))
    assert np.all(np.asarray(eager.error_ratio) <= 1.0)
    assert np.all(np.asarray(eager.step_level) > 0)


@pytest.mark.slow
def test_diverged_and_nan_samples_are_isolated(table1_case):
    params = _resonance_config(table1_case).nondimensional()
    settings = engine.EnsembleSettings(duration=6.0, aoa_limit=0.5)
    s = _samples(4, seed=6)
    xi0, dxi0, phi0, pbar0 = _resolve(params, s)
    clean = engine.run_chunk(jf.CoupledYawRoll(), params, xi0, dxi0, phi0, pbar0, settings)
    assert np.all(np.asarray(clean.result) == jf.RESULTS.code("successful"))
    # Sample 4 starts near the limit with a large nutation: it diverges. Sample 5 is NaN.
    # Sample 6 has a NaN parameter (per-sample C_mα), which makes its state NaN.
    big = jf.ModalInitialState(k1=0.45, k2=0.04).resolve(params)
    xi_b = jnp.concatenate([xi0, jnp.array([big[0], jnp.nan + 0j, xi0[0]])])
    dxi_b = jnp.concatenate([dxi0, jnp.array([big[1], 0j, dxi0[0]])])
    phi_b = jnp.concatenate([phi0, jnp.zeros(3)])
    pbar_b = jnp.concatenate([pbar0, jnp.zeros(3)])
    cma = jnp.concatenate([jnp.full(6, params.Cma), jnp.array([jnp.nan])])
    bad_params = eqx.tree_at(lambda p: p.Cma, params, cma)
    out = engine.run_chunk(jf.CoupledYawRoll(), bad_params, xi_b, dxi_b, phi_b, pbar_b, settings)
    res = np.asarray(out.result)
    assert res[4] == jf.RESULTS.code("diverged")
    assert res[5] == jf.RESULTS.code("nonfinite") and res[6] == jf.RESULTS.code("nonfinite")
    # Same to rounding (XLA may vectorise a different batch length differently).
    np.testing.assert_allclose(out.final_state[:4], clean.final_state, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out.max_total_aoa[:4], clean.max_total_aoa, rtol=1e-13)
    # The diverged sample is frozen at its last step point within the limit, with a finite
    # state; its maximum is reported as the limit itself (never a blown-up value).
    assert abs(complex(out.final_xi[4])) <= 0.5
    assert float(out.max_total_aoa[4]) == pytest.approx(0.5, rel=1e-12)
    assert 0.0 < float(out.stop_time[4]) < 6.0
    assert np.all(np.isfinite(np.asarray(out.final_state[4])))
    # Agrees with simulate's event (stop time to within one engine step).
    ref = jf.simulate(
        jf.CoupledYawRoll(),
        params,
        jf.ModalInitialState(k1=0.45, k2=0.04),
        duration=6.0,
        ts=jnp.array([0.0, 6.0]),
        aoa_limit=0.5,
    )
    assert int(ref.result) == jf.RESULTS.code("diverged")
    assert (
        abs(float(out.stop_time[4]) - float(ref.stop_time))
        <= settings.step / settings.aoa_substeps + 1e-9
    )
    assert not np.any(np.asarray(out.lock_in[4:]))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["rk4-phasor", "dop853-phasor"])
def test_unstable_step_flagged_from_stability_function(method, table1_case):
    """A sample whose roll-damping mode σ = k_a⁻² C*_ℓp + C*_D puts hσ just outside the
    method's real stability interval (RK4: 2.785, from its stability polynomial) is not
    integrated at that step (`solver_failed`, stop time 0, without error control); just
    inside, it runs to the end. With error control both run, at a shorter step."""
    from jaxflight._ensemble._integrators import TABLEAUS

    tableau = TABLEAUS[method.removesuffix("-phasor")]
    coeffs = np.asarray(tableau.stability_polynomial())
    xs = np.linspace(0.0, 10.0, 100_001)
    boundary = xs[np.argmax(np.abs(np.polyval(coeffs[::-1], -xs)) > 1.0)]
    if method == "rk4-phasor":
        assert abs(boundary - 2.7853) < 1e-3  # the textbook value
    params = _resonance_config(table1_case).nondimensional()
    settings = engine.EnsembleSettings(duration=1.0, method=method, error_control=False)
    h = float(params.arclength_of(1.0)) / settings.num_steps
    # k_a⁻² (per sample) giving h|σ| = 0.97 and 1.03 × the boundary (C*_D ≪ k_a⁻² C*_ℓp).
    ka2 = (np.array([0.97, 1.03]) * boundary / h + params.CD) / -params.Clp
    p2 = eqx.tree_at(lambda p: p.ka2, params, jnp.asarray(ka2))
    out = engine.run_chunk(jf.CoupledYawRoll(), p2, *_resolve(p2, _samples(2, seed=7)), settings)
    assert np.asarray(out.result).tolist() == [
        jf.RESULTS.code("successful"),
        jf.RESULTS.code("solver_failed"),
    ]
    assert float(out.stop_time[1]) == 0.0 and float(out.stop_time[0]) == pytest.approx(1.0)
    controlled = engine.EnsembleSettings(duration=1.0, method=method)
    out = engine.run_chunk(jf.CoupledYawRoll(), p2, *_resolve(p2, _samples(2, seed=7)), controlled)
    # Both are integrated (sample 1 reaches large yaw with this extreme roll damping, an
    # outcome sensitive to the step: only its integration is checked).
    assert int(out.result[0]) == jf.RESULTS.code("successful")
    assert int(out.result[1]) != jf.RESULTS.code("solver_failed") and float(out.stop_time[1]) > 0.0
    assert np.all(np.asarray(out.error_ratio) <= 1.0)
    assert np.all(np.asarray(out.step_level) >= 1)


def test_no_recompilation_across_chunks(table1_case):
    params = _resonance_config(table1_case).nondimensional()
    settings = engine.EnsembleSettings(duration=0.5)
    run = engine.run_chunk
    run(jf.CoupledYawRoll(), params, *_resolve(params, _samples(5, seed=10)), settings)
    before = engine.trace_count()
    for seed in (11, 12, 13):
        p = eqx.tree_at(lambda q: q.Cl0, params, params.Cl0 * (1 + 0.01 * seed))
        out = run(jf.CoupledYawRoll(), p, *_resolve(p, _samples(5, seed=seed)), settings)
        out.final_xi.block_until_ready()
    assert engine.trace_count() == before


def _assert_outputs_equal(a, b):
    for name in (
        "final_state",
        "final_xi",
        "max_total_aoa",
        "time_of_max_aoa",
        "result",
        "final_roll_rate",
        "lock_in",
        "stop_time",
    ):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))


@pytest.mark.slow
def test_threads_do_not_change_results(table1_case):
    """A chunk split across threads (3 tiles of 64 into 2 parts: the second padded) gives
    bitwise the single-thread results, per-sample parameters included."""
    params = _resonance_config(table1_case).nondimensional()
    n = 150
    cma = params.Cma * (1 + 0.05 * jnp.sin(jnp.arange(n)))
    params = eqx.tree_at(lambda p: p.Cma, params, cma)
    init = _resolve(params, _samples(n, seed=60, k1_max=0.4))
    settings = engine.EnsembleSettings(duration=6.0, tile=64, aoa_limit=0.5)
    one = engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings, threads=1)
    res = np.asarray(one.result)
    assert np.any(res == jf.RESULTS.code("diverged")) and np.any(
        res == jf.RESULTS.code("successful")
    )
    for threads in (2, 3, 8):
        _assert_outputs_equal(
            one, engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings, threads=threads)
        )
    with pytest.raises(ValueError, match="threads"):
        engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings, threads=0)


@pytest.mark.skipif(not engine.COMPILER_OPTIONS, reason="no engine compiler options here")
def test_vector_width_option_keeps_results(table1_case):
    """The engine's 512-bit-vector compilation gives the default compilation's results:
    states bitwise, the dense maximum of |ξ| to an ulp."""
    params = _resonance_config(table1_case).nondimensional()
    init = _resolve(params, _samples(64, seed=61, k1_max=0.4))
    settings = engine.EnsembleSettings(duration=6.0, error_control=False, backend="xla")
    fast = engine.run_chunk(jf.CoupledYawRoll(), params, *init, settings, threads=1)
    params64 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), params)
    default = eqx.filter_jit(engine._run_impl)(
        engine.form_of(jf.CoupledYawRoll(), params64), settings, 0, params64, *init
    )
    np.testing.assert_array_equal(np.asarray(fast.final_state), np.asarray(default.final_state))
    np.testing.assert_array_equal(np.asarray(fast.result), np.asarray(default.result))
    np.testing.assert_allclose(fast.max_total_aoa, default.max_total_aoa, rtol=4e-16, atol=0)


@pytest.mark.slow
def test_stages_are_materialised_once(table1_case):
    """Each right-hand-side evaluation of a step is computed once (behind a conditional),
    not fused into and recomputed by every later stage: XLA's FLOP count of one DOP853
    step stays near one evaluation per stage (it was ~17× that when fused)."""
    from jaxflight._ensemble._integrators import DOP853, _combine, rk_step

    params = _resonance_config(table1_case).nondimensional()
    form = engine.form_of(jf.CoupledYawRoll())
    y, const = form.init(params, *_resolve(params, _samples(256, seed=62)))
    k = form.rhs(0.0, y, (params, const))

    def flops_per_sample(fn, *args):
        cost = jax.jit(fn).lower(*args).compile().cost_analysis()
        return (cost[0] if isinstance(cost, list) else cost)["flops"] / 256

    def step(materialise):
        def f(y, k, gate):
            if materialise:
                return rk_step(DOP853, form.rhs, 0.0, y, k, 1.0, (params, const), gate=gate)
            # Reference: the same step fused by XLA (no conditionals).
            ks = [k]
            for i in range(1, DOP853.stages):
                ks.append(form.rhs(0.0, _combine(y, 1.0, DOP853.a[i], ks), (params, const)))
            return _combine(y, 1.0, DOP853.b, ks)

        return flops_per_sample(f, y, k, jnp.asarray(True))

    c1 = flops_per_sample(lambda y: form.rhs(0.0, y, (params, const)), y)
    materialised, fused = step(True), step(False)
    # 11 evaluations plus the stage combinations (≤ 2 FLOP per tableau entry and real).
    assert materialised < 11 * c1 + 2 * 66 * 10
    assert fused > 3 * materialised


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["reverse", "forward"])
def test_gradient_of_mean_max_aoa_matches_finite_differences(mode, table1_case):
    """d mean(max α_T)/d C_ℓ0 (SI coefficient, through `nondimensional()`)."""
    s = _samples(4, seed=20)
    settings = engine.EnsembleSettings(duration=4.0, dt=TRACED_DT)

    def stat(cl0):
        cfg = table1_case.config
        cfg = eqx.tree_at(lambda c: c.aero, cfg, cfg.aero.replace(Cl0=cl0))
        params = cfg.nondimensional()
        out = engine.run_chunk(jf.CoupledYawRoll(), params, *_resolve(params, s), settings)
        return jnp.mean(out.max_total_aoa) + jnp.mean(out.final_roll_rate) * 1e-3

    x = jnp.asarray(CL0_RESONANCE)
    if mode == "reverse":
        g = jax.grad(stat)(x)
    else:
        g = jax.jvp(stat, (x,), (jnp.ones_like(x),))[1]
    eps = 1e-6
    fd = (stat(x + eps) - stat(x - eps)) / (2 * eps)
    assert abs(float(fd)) > 1e-3
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-4)


@pytest.mark.slow
def test_lock_in_at_resonance_only(table1_case):
    """With the spin held at p = ω₁(p) the sample is locked in; at p = 3ω₁ it is not."""
    params = _resonance_config(table1_case).nondimensional()
    w02 = params.kt2 * params.Cma * (params.speed / params.diameter) ** 2
    p_res = float(jnp.sqrt(-w02 / (1 - params.inertia_ratio)))
    p_3 = float(jnp.sqrt(-9 * w02 / (1 - 3 * params.inertia_ratio)))
    rates = np.array([p_res, p_3])
    s = _samples(2, seed=30, k1_max=0.05)
    s["roll_rate"] = rates
    settings = engine.EnsembleSettings(duration=8.0, lock_in_window=4.0)
    out = engine.run_chunk(jf.PrescribedRoll(), params, *_resolve(params, s), settings)
    w1 = (
        params.epicyclic_rates(params.pbar_of(jnp.asarray(rates)))[0]
        * params.speed
        / params.diameter
    )
    np.testing.assert_allclose(np.asarray(w1) * [1, 3], rates, rtol=1e-10)
    assert np.asarray(out.lock_in).tolist() == [True, False]


def test_history(table1_case):
    params = _resonance_config(table1_case).nondimensional()
    settings = engine.EnsembleSettings(duration=2.0, history_every=5)
    xi0, dxi0, phi0, pbar0 = _resolve(params, _samples(2, seed=40))
    out = engine.run_chunk(jf.CoupledYawRoll(), params, xi0, dxi0, phi0, pbar0, settings)
    n_hist = settings.num_segments + 1
    assert out.history_xi.shape == out.history_time.shape == (2, n_hist)
    np.testing.assert_allclose(out.history_time[:, 0], 0.0)
    np.testing.assert_allclose(out.history_time[:, -1], 2.0, rtol=1e-12)
    np.testing.assert_allclose(out.history_xi[:, 0], xi0)
    np.testing.assert_allclose(out.history_xi[:, -1], out.final_xi)
    np.testing.assert_allclose(out.history_roll_rate[:, -1], out.final_roll_rate)
    assert np.all(np.abs(out.history_xi) <= out.max_total_aoa[:, None] + 1e-12)


@pytest.mark.slow
def test_float32_close_to_float64(table1_case):
    params = _resonance_config(table1_case).nondimensional()
    s = _samples(8, seed=50)
    init = _resolve(params, s)
    o64 = engine.run_chunk(
        jf.CoupledYawRoll(), params, *init, engine.EnsembleSettings(duration=20.0)
    )
    o32 = engine.run_chunk(
        jf.CoupledYawRoll(), params, *init, engine.EnsembleSettings(duration=20.0, dtype="float32")
    )
    assert o32.final_xi.dtype == jnp.complex64
    ok = np.asarray(o64.result) == 0
    assert np.all(np.asarray(o32.result) == np.asarray(o64.result))
    np.testing.assert_allclose(o32.max_total_aoa, o64.max_total_aoa, rtol=0, atol=1e-4)
    np.testing.assert_allclose(
        np.asarray(o32.final_roll_rate)[ok], np.asarray(o64.final_roll_rate)[ok], rtol=1e-4
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(duration=-1.0), "duration"),
        (dict(duration=1.0, method="euler"), "method"),
        (dict(duration=1.0, dt=0.0), "dt"),
        (dict(duration=1.0, dtype="float16"), "dtype"),
        (dict(duration=1.0, history_every=0), "history_every"),
        (dict(duration=1.0, rtol=0.0), "rtol"),
        (dict(duration=1.0, atol=-1.0), "atol"),
        (dict(duration=1.0, max_refinements=-1), "max_refinements"),
    ],
)
def test_settings_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        engine.EnsembleSettings(**kwargs)


def test_bad_shapes_raise(table1_case):
    params = table1_case.config.nondimensional()
    settings = engine.EnsembleSettings(duration=1.0)
    # ValueError from run_chunk; under the test suite's runtime jaxtyping checks the
    # annotation (all arguments of one length N) refuses it first, naming it too.
    with pytest.raises((ValueError, TypeCheckError), match="pbar0"):
        engine.run_chunk(
            jf.CoupledYawRoll(),
            params,
            jnp.zeros(3) + 0j,
            jnp.zeros(3) + 0j,
            jnp.zeros(3),
            jnp.zeros(2),
            settings,
        )
    bad = eqx.tree_at(lambda p: p.Cl0, params, jnp.zeros(5))
    with pytest.raises(ValueError, match="Cl0"):
        engine.run_chunk(
            jf.CoupledYawRoll(),
            bad,
            jnp.zeros(3) + 0j,
            jnp.zeros(3) + 0j,
            jnp.zeros(3),
            jnp.zeros(3),
            settings,
        )


@pytest.mark.slow
def test_refinement_invariant_to_chunking_threads_and_tracing(table1_case):
    """With error control (default settings) a sample's result is its own: the same,
    bitwise, whether it runs in one chunk or in pieces, on 1 or 2 threads, or traced
    (`jit`, as the sharded executor runs it) and then finished by `refine_chunk`."""
    params = _resonance_config(table1_case).nondimensional()
    init = _resolve(params, _samples(24, seed=70, k1_max=0.4))
    settings = engine.EnsembleSettings(duration=3.0, tile=16)
    model = jf.CoupledYawRoll()
    whole = engine.run_chunk(model, params, *init, settings, threads=2)
    assert np.any(np.asarray(whole.step_level) > 0)  # the paths are exercised
    pieces = [
        engine.run_chunk(model, params, *(x[a:b] for x in init), settings, threads=1)
        for a, b in ((0, 5), (5, 24))
    ]
    joined = jax.tree.map(lambda *xs: jnp.concatenate(xs), *pieces)
    traced = jax.jit(lambda *a: engine.run_chunk(model, params, *a, settings))(*init)
    finished = engine.refine_chunk(model, params, *init, settings, traced)
    for other in (joined, finished):
        for name in ("max_total_aoa", "final_state", "result", "error_ratio", "step_level"):
            np.testing.assert_array_equal(
                np.asarray(getattr(whole, name)), np.asarray(getattr(other, name)), err_msg=name
            )


def test_embedded_estimates_have_their_order():
    """The error rows are consistent error estimates: on y' = iy the estimate of one step
    scales as h^{q+1} (q = `error_order`), and RK4's embedded solution b̂ = b − e
    satisfies the order-3 conditions (checked with the tableau)."""
    from jaxflight._ensemble._integrators import TABLEAUS

    for name, tab in TABLEAUS.items():
        rows = []
        for h in (0.1, 0.05):
            z, ks = 1j * h, []
            for i in range(tab.stages):
                ks.append(z * (1.0 + sum(a * k for a, k in zip(tab.a[i], ks))))
            y1 = 1.0 + sum(b * k for b, k in zip(tab.b, ks))
            ks.append(z * y1)
            rows.append([abs(sum(c * k for c, k in zip(row, ks))) for row in tab.error])
        slopes = [np.log2(a / b) for a, b in zip(*rows)]
        # DOP853 combines a 5th-order (h^6) and a 3rd-order (h^4) estimate (h^8 overall).
        expected = {"rk4": [4], "dopri5": [5], "dop853": [6, 4]}[name]
        np.testing.assert_allclose(slopes, expected, atol=0.15, err_msg=name)
    rk4 = TABLEAUS["rk4"]
    a = np.zeros((5, 5))
    for i, row in enumerate(rk4.a):
        a[i, : len(row)] = row
    a[4, :4] = rk4.b
    c = a.sum(axis=1)
    bhat = np.append(rk4.b, 0.0) - np.asarray(rk4.error[0])
    np.testing.assert_allclose(
        [bhat.sum(), bhat @ c, bhat @ c**2, bhat @ a @ c], [1, 1 / 2, 1 / 3, 1 / 6], atol=1e-15
    )


_SHARDED_SCRIPT = """
import jax
jax.config.update("jax_enable_x64", True)
import sys
import numpy as np
import jaxflight as jf
from jaxflight._ensemble.driver import run_ensemble
from jaxflight._ensemble.engine import EnsembleSettings
from jaxflight._ensemble.executors import LocalExecutor, ShardedExecutor
assert len(jax.devices()) == 2
case = jf.load_case(sys.argv[1])
s = EnsembleSettings(duration=4.0, lock_in_window=1.0)
kw = dict(n_samples=40, seed=7, settings=s, progress=False)
a = run_ensemble(case, chunk_size=16, executor=ShardedExecutor(), **kw)
b = run_ensemble(case, chunk_size=40, executor=LocalExecutor(), **kw)
assert int((a["refinements"] > 0).sum()) > 0 and int((a["step_level"] > 0).sum()) > 0
for k in ("max_total_aoa", "final_roll_rate", "result", "error_ratio", "step_level",
          "refinements", "stop_time", "final_state"):
    assert np.array_equal(a[k].values, b[k].values), k
print("OK")
"""


@pytest.mark.slow
def test_sharded_refinement_matches_local():
    """Two devices (traced chunks finished by `refine_chunk`) give the local results
    bitwise with error control active (refined samples included)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    case = Path(jf.__file__).parent / "cases" / "resonance_mc.toml"
    env = dict(os.environ, JAX_NUM_CPU_DEVICES="2")
    r = subprocess.run(
        [sys.executable, "-c", _SHARDED_SCRIPT, str(case)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]


@pytest.mark.slow
def test_certain_crossing_step_is_exempt_from_the_error_check(monkeypatch):
    """A diverging sample's last step (|ξ| blowing up through `aoa_limit`) is its least
    accurate. Its error is not counted when the step's end point lies beyond the limit by
    more than 10× its error estimate: the crossing is then certain and the state kept is the
    step's start. Resonance-mc samples at level 3: the exemption lowers diverged samples'
    error ratios (some below 1 that were above: not rerun), changes no trajectory and no
    successful sample; for those it accepts, a 4× finer step confirms the classification
    and puts the crossing within one step."""
    import math

    from .reference_flight import CASES as CASES_DIR, Raw, modal_samples

    raw = Raw.load("resonance_mc.toml")
    params = jf.load_case(CASES_DIR / "resonance_mc.toml").config.nondimensional()
    init = modal_samples(raw, 24, seed=0)
    form = engine.form_of(jf.CoupledYawRoll(), params)
    settings = engine.EnsembleSettings(duration=20.0)

    def run(level):  # a fresh jit: the module constant is read when tracing
        return eqx.filter_jit(lambda *a: engine._run_impl(*a))(form, settings, level, params, *init)

    exempt, fine = run(3), run(5)
    monkeypatch.setattr(engine, "_CROSSING_SAFETY", math.inf)
    counted = run(3)
    div = np.asarray(exempt.result) == jf.RESULTS.code("diverged")
    assert 0 < div.sum() < len(div)
    for name in ("result", "stop_time", "final_state", "max_total_aoa"):
        np.testing.assert_array_equal(getattr(exempt, name), getattr(counted, name))
    e, c = np.asarray(exempt.error_ratio), np.asarray(counted.error_ratio)
    np.testing.assert_array_equal(e[~div], c[~div])
    assert np.all(e[div] <= c[div])
    accepted = div & (e <= 1.0)
    assert np.any(accepted & (c > 1.0))  # rerun without the exemption
    np.testing.assert_array_equal(np.asarray(fine.result), np.asarray(exempt.result))
    assert np.all(np.asarray(fine.error_ratio) <= 1.0)
    step = settings.step / 2**3
    np.testing.assert_allclose(
        np.asarray(fine.stop_time)[accepted], np.asarray(exempt.stop_time)[accepted], atol=step
    )


@pytest.mark.slow
def test_refinement_groups_split_across_threads(table1_case, monkeypatch):
    """A chunk or refinement group smaller than one tile per thread runs in tiles of
    size/threads, one per thread (not on one thread alone): the results are bitwise those
    of one thread with whole tiles."""
    params = _resonance_config(table1_case).nondimensional()
    init = _resolve(params, _samples(24, seed=70, k1_max=0.4))
    settings = engine.EnsembleSettings(duration=3.0, tile=32)
    model = jf.CoupledYawRoll()
    tiles = []
    dispatch = engine._dispatch

    def recording(form, s, level, p, state, threads):
        tiles.append((level, state[0].shape[0], s.tile, threads))
        return dispatch(form, s, level, p, state, threads)

    monkeypatch.setattr(engine, "_dispatch", recording)
    two = engine.run_chunk(model, params, *init, settings, threads=2)
    assert all(tile == 16 for *_, tile, _ in tiles), tiles  # 24 samples, refined groups of 16
    tiles.clear()
    one = engine.run_chunk(model, params, *init, settings, threads=1)
    assert all(tile == 32 for *_, tile, _ in tiles), tiles
    assert np.any(np.asarray(one.refinements) > 0)
    _assert_outputs_equal(one, two)

"""The compiled backend: the engine's jaxpr translated to C (`_ensemble._codegen`).

Checks: each primitive form the translation handles gives XLA's values (complex arithmetic,
NaN-propagating max/min, first-index argmax, scans with outputs, while loops, conditionals,
float32); an unsupported primitive is named; the engine's kernel agrees with the XLA
program sample by sample (classification exactly, values to rounding); a sample's result
does not depend on its neighbours or the thread count (bitwise); one kernel serves every
step level; `backend` is validated and a missing compiler is reported, not hidden.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._ensemble import compiled, engine

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

CL0_RESONANCE = 0.035790026500458545


def _complex_ops(z, w, x):
    return (
        z * w,
        z / w,
        jnp.sqrt(z),
        jnp.abs(z),
        jnp.exp(z),
        z**3,
        w**-2,
        jnp.conj(z) + x,
        x * z - w,
        jnp.real(z) * jnp.imag(w),
        jax.lax.complex(x, jnp.real(w)),
    )


def _real_ops(a, b):
    return (
        jnp.maximum(a, b),
        jnp.minimum(a, b),
        jnp.isfinite(a),
        jnp.where(a > b, a, b * 2.0),
        jnp.expm1(a) + jnp.log1p(jnp.abs(b)),
        jnp.argmax(jnp.stack([a > 0.5, b > 0.5, a > b]), axis=0),
        jnp.any(a > 0.9),
        jax.lax.select_n(jnp.clip((a * 3).astype(jnp.int32), 0, 2), a, b, a * b),
        jnp.sign(a - b) * jnp.sqrt(jnp.abs(a)),
    )


def _structure(a, b):
    m = jnp.stack([a, b, a * b])  # (3, n)
    return (
        m.T,
        jnp.concatenate([a[:3], b[::2], m[1]]),
        m[1:, 2:5],
        jnp.broadcast_to(a[:, None], (a.shape[0], 4)).reshape(-1),
        jnp.sum(m, axis=0),
        jnp.max(m, axis=1),
        a * m,  # lax broadcasts the size-1 dimension of (1, n) against (3, n)
        jnp.where(a > 0.5, m, -m) / (1.0 + b),
    )


def _control(a, n):
    def body(c, x):
        c = c * 0.5 + x
        return c, c * c

    c, ys = jax.lax.scan(body, a[0], a)
    r, rr = jax.lax.scan(body, a[1], a, reverse=True)
    w = jax.lax.fori_loop(0, n, lambda i, v: v * 1.01 + i, a)
    k = jax.lax.cond(n > 3, lambda v: v + 1.0, lambda v: v - 1.0, a)
    j = jax.lax.switch(n % 3, [lambda v: v, lambda v: 2 * v, lambda v: -v], b := a * 3)
    return c, ys, r, rr, w, k, j + b


def _lookups(a, b, tables, j):
    """Table lookups under `vmap` (gathers with batching dimensions), total-order searches,
    scatters, and a scatter into a loop carry (written in place)."""
    xp = jnp.linspace(0.0, 1.0, 9).astype(a.dtype)

    def put_row(row, i, v):
        return row.at[i].set(v)

    def body(c):
        k, t = c
        return k + 1, jax.vmap(put_row)(t, (j + k) % 9, a * k.astype(a.dtype))

    _, looped = jax.lax.while_loop(lambda c: c[0] < 4, body, (0, tables))
    return (
        jnp.interp(a, xp, jnp.cos(xp)),
        jax.vmap(lambda x, t: jnp.interp(x, xp, t))(b, tables),
        jnp.searchsorted(xp, a, method="compare_all"),
        jnp.searchsorted(xp, b - 0.5, side="right", method="scan"),
        jnp.searchsorted(xp - 0.5, b - 0.5, method="compare_all"),
        jnp.take_along_axis(tables, j[:, None], axis=1)[:, 0],
        jnp.take(a, j - 3, mode="fill", fill_value=-1.0),
        jax.vmap(put_row)(tables, j, a),
        tables.at[:, 2].set(b),
        looped,
        # integer extrema: the accumulator starts at the dtype's own bounds
        jnp.min(j),
        jnp.max(j - 20),
    )


def _inputs(dtype, n=16, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 1, n).astype(dtype)
    b = rng.uniform(0, 1, n).astype(dtype)
    b[3], a[5], b[6] = np.nan, np.inf, -np.inf
    return a, b


def _compare(got, want, rtol):
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        w = np.asarray(w)
        assert g.shape == w.shape and g.dtype == w.dtype
        if w.dtype.kind in "biu":
            np.testing.assert_array_equal(g, w)
        else:
            scale = np.max(np.abs(w[np.isfinite(w)]), initial=1.0)
            np.testing.assert_allclose(g, w, rtol=rtol, atol=rtol * scale, equal_nan=True)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_translation_matches_xla(dtype):
    rtol = 2e-14 if dtype == "float64" else 4e-6
    cdt = np.complex128 if dtype == "float64" else np.complex64
    a, b = _inputs(dtype)
    rng = np.random.default_rng(1)
    z = (rng.normal(size=16) + 1j * rng.normal(size=16)).astype(cdt)
    w = (rng.normal(size=16) + 1j * rng.normal(size=16)).astype(cdt)
    z[0] = 0.0
    z[1] = -4.0  # sqrt on the branch cut
    x = rng.normal(size=16).astype(dtype)
    tables = rng.normal(size=(16, 9)).astype(dtype)
    j = rng.integers(0, 9, 16).astype(np.int32)
    for fn, args in (
        (_complex_ops, (z, w, x)),
        (_real_ops, (a, b)),
        (_structure, (np.nan_to_num(a), np.nan_to_num(b))),
        (_control, (np.nan_to_num(a, posinf=2.0), np.int32(5))),
        (_control, (np.nan_to_num(a, posinf=2.0), np.int32(1))),
        (_lookups, (np.where(np.arange(16) == 0, -0.0, a).astype(dtype), b, tables, j)),
    ):
        k = compiled.compile_function(fn, *args)
        _compare(k(*args), jax.jit(fn)(*args), rtol)


def test_unsupported_primitive_is_named():
    with pytest.raises(compiled.KernelUnavailable, match="sort"):
        compiled.compile_function(jnp.sort, np.zeros(16))


def _case(table1_case, n, seed, k1_max=0.4):
    cfg = table1_case.config
    cfg = eqx.tree_at(lambda c: c.aero, cfg, cfg.aero.replace(Cl0=CL0_RESONANCE))
    params = cfg.nondimensional()
    rng = np.random.default_rng(seed)
    init = jf.ModalInitialState(
        k1=jnp.asarray(rng.uniform(0.02, k1_max, n)),
        k2=jnp.asarray(rng.uniform(0.0, 0.05, n)),
        theta1=jnp.asarray(rng.uniform(0, 2 * np.pi, n)),
        theta2=jnp.asarray(rng.uniform(0, 2 * np.pi, n)),
        roll_angle=jnp.asarray(rng.uniform(0, 2 * np.pi, n)),
        roll_rate=jnp.zeros(n),
    )
    xi0, dxi0, phi0, pbar0 = init.resolve(params)
    return params, (xi0, dxi0, phi0, pbar0 + jnp.zeros(n))


@pytest.fixture(scope="module")
def resonance(table1_case):
    """40 samples through resonance, 6 s: 10 diverge and are refined (levels 2–4)."""
    params, state = _case(table1_case, 40, seed=11)
    settings = engine.EnsembleSettings(duration=6.0, lock_in_window=1.5)
    runs, traces = {}, {}
    for be in ("compiled", "xla"):
        before = engine.trace_count()
        runs[be] = engine.run_chunk(
            jf.CoupledYawRoll(), params, *state, dataclasses.replace(settings, backend=be)
        )
        traces[be] = engine.trace_count() - before
    return params, state, settings, runs, traces


def test_kernel_agrees_with_xla(resonance):
    _, _, _, runs, traces = resonance
    c, x = runs["compiled"], runs["xla"]
    # Eager XLA takes the level as data, as the kernel does: one program per sample count
    # (the chunk of 40, the refinement groups padded to 16), none per level (2, 3 and 4).
    assert traces["xla"] == 2, traces
    for name in ("result", "step_level", "refinements", "lock_in"):
        np.testing.assert_array_equal(getattr(c, name), getattr(x, name), err_msg=name)
    res = np.asarray(x.result)
    assert np.any(res == jf.RESULTS.code("diverged")) and np.any(res == 0)
    assert len(np.unique(np.asarray(x.step_level))) >= 2
    np.testing.assert_allclose(c.max_total_aoa, x.max_total_aoa, rtol=1e-12)
    np.testing.assert_allclose(c.stop_time, x.stop_time, rtol=1e-12)
    ok = res == 0
    np.testing.assert_allclose(
        np.asarray(c.final_state)[ok], np.asarray(x.final_state)[ok], rtol=1e-8, atol=1e-12
    )
    np.testing.assert_allclose(c.error_ratio, x.error_ratio, rtol=1e-5)


def test_kernel_results_do_not_depend_on_neighbours_or_threads(resonance):
    params, state, settings, runs, _ = resonance
    s = dataclasses.replace(settings, backend="compiled")
    ref = runs["compiled"]
    order = np.random.default_rng(3).permutation(40)[:27]  # another size, order, padding
    sub = jax.tree.map(lambda v: v if jnp.ndim(v) == 0 else v[order], params)
    out = engine.run_chunk(jf.CoupledYawRoll(), sub, *(v[order] for v in state), s, threads=3)
    for name in ("max_total_aoa", "final_state", "result", "error_ratio", "final_roll_rate"):
        np.testing.assert_array_equal(
            np.asarray(getattr(out, name)), np.asarray(getattr(ref, name))[order], err_msg=name
        )


def test_one_kernel_serves_every_level(table1_case):
    params, state = _case(table1_case, 20, seed=12)
    s = engine.EnsembleSettings(duration=3.0, lock_in_window=1.0, aoa_limit=0.5, backend="compiled")
    before = len(compiled._kernels)
    out = engine.run_chunk(jf.CoupledYawRoll(), params, *state, s)
    levels = set(np.asarray(out.step_level).tolist())
    out2 = engine.run_chunk(jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, tile=32))
    assert len(compiled._kernels) - before == 1
    assert levels == set(np.asarray(out2.step_level).tolist())
    np.testing.assert_array_equal(out.final_state, out2.final_state)


def test_history_agrees_with_xla(table1_case):
    params, state = _case(table1_case, 12, seed=14)
    s = engine.EnsembleSettings(duration=2.0, lock_in_window=0.5, history_every=8)
    c, x = (
        engine.run_chunk(jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, backend=be))
        for be in ("compiled", "xla")
    )
    np.testing.assert_array_equal(c.history_time, x.history_time)
    np.testing.assert_allclose(c.history_xi, x.history_xi, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(c.history_roll_rate, x.history_roll_rate, rtol=1e-10, atol=1e-13)


def test_backend_is_checked_and_a_missing_compiler_reported(table1_case, monkeypatch):
    with pytest.raises(ValueError, match="backend"):
        engine.EnsembleSettings(duration=1.0, backend="gpu")
    params, state = _case(table1_case, 4, seed=13)
    s = engine.EnsembleSettings(duration=0.5, dt=0.05, error_control=False)
    xla = engine.run_chunk(
        jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, backend="xla")
    )
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    with pytest.raises(compiled.KernelUnavailable, match="C compiler"):
        engine.run_chunk(
            jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, backend="compiled")
        )
    # `auto` without a compiler is the XLA program (same results, bitwise).
    auto = engine.run_chunk(jf.CoupledYawRoll(), params, *state, s)
    np.testing.assert_array_equal(auto.final_state, xla.final_state)


def test_a_failing_compiler_falls_back_or_is_reported(table1_case, monkeypatch):
    params, state = _case(table1_case, 4, seed=15)
    s = engine.EnsembleSettings(duration=0.37, dt=0.05, error_control=False)
    xla = engine.run_chunk(
        jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, backend="xla")
    )
    monkeypatch.setattr(compiled, "compiler", lambda: ("/bin/false", "false 1.0"))
    monkeypatch.setattr(compiled, "cache_dir", lambda: None)
    with pytest.raises(compiled.KernelUnavailable, match="compiler failed"):
        engine.run_chunk(
            jf.CoupledYawRoll(), params, *state, dataclasses.replace(s, backend="compiled")
        )
    auto = engine.run_chunk(jf.CoupledYawRoll(), params, *state, s)
    np.testing.assert_array_equal(auto.final_state, xla.final_state)

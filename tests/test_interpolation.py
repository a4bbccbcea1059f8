"""`Hermite`, the step-point interpolation of trajectory solutions: exact for cubics,
fourth order in the step, derivative fields computed on demand, padded end nodes."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight._interpolation import Hermite


def _field(t, y, args):
    # y = (sin ωt, cos ωt): y' = ω (y₁, −y₀).
    return args * jnp.stack([y[1], -y[0]])


def _nodes(h, omega=1.0, t1=3.0):
    ts = jnp.arange(0.0, t1 + 1e-12, h)
    ys = jnp.stack([jnp.sin(omega * ts), jnp.cos(omega * ts)], axis=1)
    return ts, ys


def test_exact_for_a_cubic():
    ts = jnp.array([0.0, 0.4, 1.1, 2.0])
    ys = (ts**3 - 2 * ts)[:, None]
    fs = (3 * ts**2 - 2)[:, None]
    it = Hermite(ts, ys, fs)
    for t in (0.0, 0.3, 0.77, 1.5, 2.0):
        np.testing.assert_allclose(it.evaluate(t)[0], t**3 - 2 * t, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(it.derivative(t)[0], 3 * t**2 - 2, rtol=1e-12, atol=1e-13)


def test_fourth_order_with_the_field_on_demand():
    """Max error over [0, 3] of sin/cos falls 16x per halving of the step (h⁴), below the
    h⁴/384 bound of cubic Hermite interpolation; the lazy field equals given slopes."""
    t = jnp.linspace(0.0, 3.0, 601)
    errs = []
    for h in (0.2, 0.1, 0.05):
        ts, ys = _nodes(h)
        it = Hermite(ts, ys, args=jnp.asarray(1.0), field=_field)
        got = jax.vmap(it.evaluate)(t)
        err = float(jnp.max(jnp.abs(got[:, 0] - jnp.sin(t))))
        assert err <= h**4 / 384 * 1.01, (h, err)
        errs.append(err)
        given = Hermite(ts, ys, jax.vmap(_field, (0, 0, None))(ts, ys, 1.0))
        np.testing.assert_allclose(jax.vmap(given.evaluate)(t), got, rtol=0, atol=1e-15)
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((rates > 3.8) & (rates < 4.2)), rates


def test_repeated_end_nodes_hold_the_last_state():
    """Unused step slots repeat the stop point (as `simulate` pads them): finite values,
    the stop state at and after the stop."""
    ts, ys = _nodes(0.1, t1=1.0)
    pad = 5
    ts_p = jnp.concatenate([ts, jnp.full(pad, ts[-1])])
    ys_p = jnp.concatenate([ys, jnp.repeat(ys[-1:], pad, axis=0)])
    it = Hermite(ts_p, ys_p, args=jnp.asarray(1.0), field=_field)
    for t in (float(ts[-1]), float(ts[-1]) + 0.5):
        v = it.evaluate(t)
        assert bool(jnp.all(jnp.isfinite(v)))
        np.testing.assert_allclose(v, ys[-1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(it.evaluate(0.55)[0], np.sin(0.55), atol=1e-6)

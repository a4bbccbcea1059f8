"""jit = eager, vmap = loop, grad = finite differences, for the model family."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

from .helpers import ALL_MODELS, MODEL_IDS

TS = jnp.linspace(0.0, 1.5, 16)


def _init(k1=0.12, roll_rate=6.0):
    return jf.ModalInitialState(
        k1=k1, k2=0.03, theta1=0.4, theta2=1.0, roll_angle=0.1, roll_rate=roll_rate
    )


@pytest.mark.parametrize("model", ALL_MODELS, ids=MODEL_IDS)
def test_jit_equals_eager(table1_case, model):
    # As many save points as `TS`: the jitted run is the program `test_vmap_equals_loop`'s
    # single runs use (the duration and tolerances are data).
    kw = dict(duration=0.2, ts=jnp.linspace(0.0, 0.2, TS.size), rtol=1e-8, solver=diffrax.Tsit5())
    jitted = jf.simulate(model, table1_case.config, _init(), **kw)
    with jax.disable_jit():
        eager = jf.simulate(model, table1_case.config, _init(), **kw)
    np.testing.assert_allclose(eager.xi, jitted.xi, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(eager.roll_rate, jitted.roll_rate, rtol=1e-10)


@pytest.mark.parametrize("model", ALL_MODELS, ids=MODEL_IDS)
def test_vmap_equals_loop(table1_case, model):
    k1s = jnp.array([0.05, 0.15, 0.25])
    cma = jnp.array([-4.0, -4.2, -4.5])

    def run(k1, c):
        config = eqx.tree_at(lambda cf: cf.aero.Cma, table1_case.config, c)
        return jf.simulate(model, config, _init(k1), duration=1.5, ts=TS)

    batched = eqx.filter_vmap(run)(k1s, cma)
    for i in range(3):
        single = run(k1s[i], cma[i])
        np.testing.assert_allclose(batched.xi[i], single.xi, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(batched.roll_rate[i], single.roll_rate, rtol=1e-9, atol=1e-12)
        assert int(batched.result[i]) == int(single.result)


def _loss(table1_case, theta):
    cma, cmgd2, clgd4 = theta
    aero = table1_case.config.aero.replace(Cma=cma, Cmgd2=cmgd2, Clgd4=clgd4)
    config = jf.Configuration(table1_case.config.vehicle, table1_case.config.flight, aero)
    init = jf.ModalInitialState(
        k1=0.2, k2=0.03, theta1=0.4, theta2=1.0, roll_angle=0.1, roll_rate=5.0
    )
    sol = jf.simulate(
        jf.CoupledYawRoll(),
        config,
        init,
        duration=3.0,
        ts=jnp.linspace(0, 3.0, 31),
        rtol=1e-12,
        atol=1e-14,
        solver=diffrax.Dopri8(),
    )
    return jnp.sum(sol.alpha**2 + 0.5 * sol.beta) + 1e-3 * jnp.sum(sol.roll_rate)


@pytest.mark.slow
def test_grad_matches_finite_differences(table1_case):
    theta = jnp.array([-4.2, -30.8, 10.6])
    g = jax.grad(lambda t: _loss(table1_case, t))(theta)
    fd = []
    for i in range(3):
        h = 1e-5 * max(1.0, abs(float(theta[i])))
        e = jnp.zeros(3).at[i].set(h)
        fd.append((_loss(table1_case, theta + e) - _loss(table1_case, theta - e)) / (2 * h))
    np.testing.assert_allclose(np.asarray(g), np.asarray(fd), rtol=1e-5)
    assert np.all(np.abs(np.asarray(g)) > 0)


@pytest.mark.slow
def test_grad_through_geometry_and_flight(table1_case):
    # d(final roll rate)/d(mass, density) through Vehicle and the nondimensionalisation
    # (the ISA derivative is checked against hydrostatics in test_atmosphere.py).
    def final_p(x):
        mass, rho = x
        v, f = table1_case.config.vehicle, table1_case.config.flight
        vehicle = jf.Vehicle(diameter=v.diameter, mass=mass, Ix=v.Ix, Iy=v.Iy)
        flight = jf.FlightCondition(speed=f.speed, density=rho, sound_speed=f.sound_speed)
        config = jf.Configuration(vehicle, flight, table1_case.config.aero)
        # Fixed steps: AD and central differences then differentiate the same smooth map.
        sol = jf.simulate(
            jf.CoupledYawRoll(),
            config,
            _init(),
            duration=2.0,
            ts=jnp.array([2.0]),
            step_size=0.002,
            solver=diffrax.Dopri8(),
        )
        return sol.roll_rate[-1]

    x = jnp.array([272.1, 0.66])
    g = jax.grad(final_p)(x)
    for i, h in enumerate((1.0, 1e-4)):
        e = jnp.zeros(2).at[i].set(h)
        fd = (final_p(x + e) - final_p(x - e)) / (2 * h)
        assert float(g[i]) == pytest.approx(float(fd), rel=1e-5)


def test_simulate_inside_filter_jit_with_python_duration(table1_case):
    # A Python `duration` stays static under `eqx.filter_jit`; the save grid is built from it.
    f = eqx.filter_jit(
        lambda k1: jf.simulate(
            jf.CoupledYawRoll(), table1_case.config, _init(k1), duration=1.0, save_every=0.1
        )
    )
    inside = f(jnp.asarray(0.12))
    outside = jf.simulate(
        jf.CoupledYawRoll(), table1_case.config, _init(0.12), duration=1.0, save_every=0.1
    )
    assert inside.xi.shape == (11,)
    np.testing.assert_allclose(inside.xi, outside.xi, rtol=1e-12)

"""Bad input raises clear errors before compiling; failures come back as result codes."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("mass", -1.0, "mass"),
        ("Ix", float("nan"), "Ix"),
        ("Iy", 0.0, "Iy"),
        ("diameter", float("inf"), "diameter"),
    ],
)
def test_bad_vehicle(field, value, match):
    kw = dict(diameter=0.273, mass=272.1, Ix=2.7, Iy=54.5)
    kw[field] = value
    with pytest.raises(ValueError, match=match):
        jf.Vehicle(**kw)


def test_nan_initial_state():
    with pytest.raises(ValueError, match="k1"):
        jf.ModalInitialState(k1=float("nan"))
    with pytest.raises(ValueError, match="xi"):
        jf.DirectInitialState(xi=complex("nan"), xi_rate=0.0)


def test_unknown_coefficient(table1_case):
    with pytest.raises(ValueError, match="Cmalpha"):
        table1_case.config.aero.replace(Cmalpha=-4.0)


def test_bad_simulate_arguments(table1_case):
    c = table1_case
    with pytest.raises(ValueError, match="duration"):
        jf.simulate(jf.CoupledYawRoll(), c.config, c.initial, duration=-1.0)
    with pytest.raises(ValueError, match="aoa_limit"):
        jf.simulate(jf.CoupledYawRoll(), c.config, jf.ModalInitialState(k1=1.2), duration=1.0)
    with pytest.raises(ValueError, match="ts"):
        jf.simulate(
            jf.CoupledYawRoll(), c.config, c.initial, duration=1.0, ts=jnp.array([0.5, 0.2])
        )
    with pytest.raises(TypeError, match="model"):
        jf.simulate("coupled", c.config, c.initial, duration=1.0)


def test_divergence_is_reported_not_nan(table1_case):
    # With Table 1, k1 ≳ 0.27 rad grows past 1 rad within 2 s. The run stops
    # with `diverged`; outputs stay finite and hold the state at the stop.
    init = jf.ModalInitialState(k1=0.35, k2=0.0, roll_rate=0.0)
    sol = jf.simulate(
        jf.CoupledYawRoll(), table1_case.config, init, duration=5.0, save_every=0.01, aoa_limit=1.0
    )
    assert int(sol.result) == jf.RESULTS.code("diverged")
    assert float(sol.stop_time) < 5.0
    for arr in (sol.xi, sol.roll_rate, sol.time, sol.xi_rate):
        assert np.all(np.isfinite(np.asarray(arr)))
    assert not bool(np.all(sol.valid))
    assert float(np.max(sol.total_aoa)) > 1.0
    # A stable start of the same case does not diverge (the same save grid: one program).
    ok = jf.simulate(
        jf.CoupledYawRoll(),
        table1_case.config,
        jf.ModalInitialState(k1=0.1),
        duration=5.0,
        save_every=0.01,
        aoa_limit=1.0,
    )
    assert int(ok.result) == jf.RESULTS.code("successful") and bool(np.all(ok.valid))


def test_max_steps_reported(table1_case):
    sol = jf.simulate(
        jf.CoupledYawRoll(), table1_case.config, table1_case.initial, duration=5.0, max_steps=20
    )
    assert int(sol.result) == jf.RESULTS.code("max_steps_reached")
    assert np.all(np.isfinite(np.asarray(sol.xi)))
    assert "max_steps" in jf.RESULTS.message(sol.result)


def test_nan_parameter_rejected_before_compiling(table1_case):
    params = table1_case.config.nondimensional()
    bad = params.__class__(
        **{**{k: getattr(params, k) for k in params.__dataclass_fields__}, "Cmq": jnp.nan}
    )
    with pytest.raises(ValueError, match="Cmq"):
        jf.simulate(jf.CoupledYawRoll(), bad, table1_case.initial, duration=1.0)


def test_mach_coefficient_without_sound_speed(table1_case):
    aero = table1_case.config.aero.replace(Cma=jf.MachTable([0.5, 1.0], [-4.0, -4.4]))
    flight = jf.FlightCondition(speed=246.83, density=0.66)
    with pytest.raises(ValueError, match="sound_speed"):
        jf.Configuration(table1_case.config.vehicle, flight, aero).nondimensional()

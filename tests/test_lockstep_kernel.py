"""The contract engine's compiled path (`EnsembleSettings(backend="compiled")`, the C
kernel of `jaxflight._ensemble._lockstep`) against diffrax (`simulate`'s integration, the
XLA path) and closed forms: the point-mass case of `test_trajectory_mc.py` and 6-DOF shots
of the 105 mm M1. Slow: a cold kernel takes gcc 15 s (6-DOF) to 2 min (point mass)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import jaxflight  # noqa: E402
from jaxflight._ensemble import _lockstep, compiled  # noqa: E402
from jaxflight._ensemble.contract_engine import _lockstep_kernel, run_model_chunk  # noqa: E402

from .test_trajectory_mc import (  # noqa: E402
    CD_FACTOR,
    DURATION,
    LATE,
    V0,
    VACUUM,
    _inputs,
    case as case,  # noqa: E402,F401  (module fixture)
    reference as reference,  # noqa: E402,F401
    settings as settings,  # noqa: E402,F401
)

G = 9.80665

pytestmark = pytest.mark.skipif(not compiled.available(), reason="no C compiler")


@pytest.fixture(scope="module")
def kernel_chunk(case, settings):
    params, y0 = _inputs(case, V0, CD_FACTOR)
    s = dataclasses.replace(settings, backend="compiled")
    return run_model_chunk(case.model(), params, y0, s)


@pytest.mark.slow
def test_kernel_matches_simulate_per_sample(kernel_chunk, reference):
    """Every landed shot within the global error of rtol 1e-8 (the XLA path's bound in
    `test_engine_matches_simulate_per_sample`) of an rtol 1e-11 `simulate`."""
    landed = np.arange(len(V0)) != LATE
    ok = jaxflight.RESULTS.code("successful")
    assert np.all(np.asarray(kernel_chunk.result)[landed] == ok)
    for key in ("range", "time_of_flight", "impact_speed", "impact_angle", "max_height"):
        got = np.asarray(kernel_chunk.summaries[key])[landed]
        want = np.asarray(getattr(reference, key))[landed]
        np.testing.assert_allclose(got, want, rtol=5e-6, err_msg=key)
    # the located impact is on the ground
    assert np.max(np.abs(np.asarray(kernel_chunk.final_state)[landed, 1])) < 1e-6


@pytest.mark.slow
def test_kernel_vacuum_parabola_and_max_duration(kernel_chunk):
    v, e = V0[VACUUM], 2 * math.pi * 800.0 / 6400.0
    s = {k: float(x[VACUUM]) for k, x in kernel_chunk.summaries.items()}
    assert s["range"] == pytest.approx(v**2 * math.sin(2 * e) / G, rel=1e-9)
    assert s["time_of_flight"] == pytest.approx(2 * v * math.sin(e) / G, rel=1e-9)
    # the apex from the kept step's interpolant (no buffer of every step)
    assert s["max_height"] == pytest.approx((v * math.sin(e)) ** 2 / (2 * G), rel=1e-9)
    assert int(kernel_chunk.result[LATE]) == jaxflight.RESULTS.code("max_duration")
    assert float(kernel_chunk.stop_time[LATE]) == pytest.approx(DURATION, rel=1e-12)
    vy = V0[LATE] * math.sin(e)
    assert float(kernel_chunk.final_state[LATE, 1]) == pytest.approx(
        vy * DURATION - 0.5 * G * DURATION**2, rel=1e-9
    )


@pytest.mark.slow
def test_kernel_samples_do_not_depend_on_threads_or_neighbours(case, settings, kernel_chunk):
    s = dataclasses.replace(settings, backend="compiled")
    order = np.arange(len(V0))[::-1]
    v0 = np.concatenate([V0[order], V0[:5]])
    factor = np.concatenate([CD_FACTOR[order], CD_FACTOR[:5]])
    params, y0 = _inputs(case, v0, factor)
    for threads in (1, 3):
        out = run_model_chunk(case.model(), params, y0, s, threads=threads)
        for k in kernel_chunk.summaries:
            np.testing.assert_array_equal(
                np.asarray(out.summaries[k])[: len(V0)],
                np.asarray(kernel_chunk.summaries[k])[order],
            )
        np.testing.assert_array_equal(
            np.asarray(out.final_state)[: len(V0)], np.asarray(kernel_chunk.final_state)[order]
        )


@pytest.mark.slow
def test_step_budget_is_reported_and_raised(case, settings):
    """A sample out of steps is rerun with a 4x budget on the same kernel (budget an input);
    at the engine's last budget it is `max_steps_reached`, not a silent stop."""
    params, y0 = _inputs(case, V0[:2], CD_FACTOR[:2])
    s = dataclasses.replace(settings, backend="compiled")
    k, _ = _lockstep_kernel(case.model(), s, params, y0)
    leaves = [np.asarray(x) for x in jax.tree.leaves((params, y0))]
    few = k.run([np.int32(5)] + leaves, 2, 1)
    assert np.all(np.asarray(few["kind"]) == _lockstep.MAX_STEPS)
    assert np.all(np.asarray(few["steps"]) == 5)
    full = k.run([np.int32(16384)] + leaves, 2, 1)
    assert np.all(np.asarray(full["kind"]) == _lockstep.ROOT)


def test_model_without_named_maxima_is_refused(case, settings):
    class NoMaxima(type(case.model())):
        interpolated_maxima = ()

    params, y0 = _inputs(case, V0[:2], CD_FACTOR[:2])
    s = dataclasses.replace(settings, backend="compiled")
    with pytest.raises(compiled.KernelUnavailable, match="interpolated_maxima"):
        run_model_chunk(NoMaxima(), params, y0, s)


@pytest.mark.slow
def test_six_dof_kernel_matches_diffrax_105mm():
    """Dispersed 6-DOF shots of the 105 mm M1 (Dopri8, rtol = atol = 1e-8): the kernel's
    impact points, apex and yaw against the XLA path's (diffrax) within the tolerance's
    global error (measured: range 3.6e-4 m, drift 1.6e-5 m, apex 2.2e-4 m, max yaw
    8.5e-5°)."""
    case = jaxflight.load_case("m1_105mm")
    model = case.model()
    rng = np.random.default_rng(3)
    n = 8
    v0 = 493.0 + 2.0 * rng.standard_normal(n)

    def inputs(v):
        config, initial = case.replaced({"muzzle_velocity": v})
        p = model.parameters(config)
        return p, model.init(p, initial)

    params, y0 = jax.vmap(inputs)(jnp.asarray(v0))
    base = jaxflight.EnsembleSettings(
        duration=case.run.duration, solver="dopri8", rtol=1e-8, atol=1e-8, backend="xla"
    )
    xla = run_model_chunk(model, params, y0, base)
    kern = run_model_chunk(model, params, y0, dataclasses.replace(base, backend="compiled"))
    np.testing.assert_array_equal(np.asarray(kern.result), np.asarray(xla.result))
    tol = {"range": 3e-3, "drift": 3e-4, "max_height": 3e-3, "time_of_flight": 2e-5}
    for key, atol in tol.items():
        np.testing.assert_allclose(
            np.asarray(kern.summaries[key]), np.asarray(xla.summaries[key]), atol=atol, rtol=0
        )
    np.testing.assert_allclose(
        np.asarray(kern.summaries["max_total_aoa_deg"]),
        np.asarray(xla.summaries["max_total_aoa_deg"]),
        atol=1e-3,
    )


@pytest.mark.slow
def test_kernel_against_scipy_from_raw_inputs_and_a_broken_drag_table():
    """The point-mass kernel against `solve_ivp(DOP853)` written from the shipped case's raw
    values (`test_point_mass._scipy_reference`: ISA troposphere, the C_D table), and the
    same comparison failing for a drag table doubled in the kernel's inputs."""
    from .test_point_mass import CD, DIAMETER, DURATION, ELEVATION, MACH, MASS, V0, _scipy_reference

    model = jaxflight.PointMass()
    vehicle = jaxflight.Vehicle(diameter=DIAMETER, mass=MASS, Ix=0.02326, Iy=0.23118)
    launch = jaxflight.LaunchState(muzzle_velocity=V0, elevation=ELEVATION)

    def params_of(cd):
        drag = jaxflight.MachTable(jnp.asarray(MACH), cd)
        config = jaxflight.PointMassConfiguration(vehicle=vehicle, drag=drag, wind=jnp.zeros(3))
        return model.parameters(config)

    cds = jnp.asarray(np.stack([CD] * 8 + [2.0 * CD] * 8))
    params = jax.vmap(params_of)(cds)
    y0 = jax.vmap(lambda p: model.init(p, launch))(params)
    s = jaxflight.EnsembleSettings(duration=DURATION, rtol=1e-10, atol=1e-10, backend="compiled")
    out = run_model_chunk(model, params, y0, s)
    ref = _scipy_reference((0.0, 0.0, 0.0))
    assert np.all(np.asarray(out.result) == jaxflight.RESULTS.code("successful"))
    for key in ("range", "time_of_flight", "max_height", "impact_speed"):
        got = np.asarray(out.summaries[key])
        np.testing.assert_allclose(got[:8], ref[key], rtol=1e-7, err_msg=key)
        # the doubled table is caught: far outside the same tolerance
        assert np.all(np.abs(got[8:] / ref[key] - 1.0) > 1e-2), key

"""The contract engine (`run_model_chunk`) on trajectory models, and `jaxflight mc` on
trajectory cases: engine against `simulate` per sample, the vacuum parabola in closed form,
a muzzle-velocity dispersion against the exact sensitivity, `max_duration`, batch
independence, chunking/resume."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import jaxflight  # noqa: E402
from jaxflight._case import parse_case  # noqa: E402
from jaxflight._ensemble import contract_engine  # noqa: E402
from jaxflight._ensemble.contract_engine import run_model_chunk  # noqa: E402
from jaxflight._ensemble.sampling import apply_samples_model  # noqa: E402
from jaxflight._ensemble.trajectory_stats import (  # noqa: E402
    nominal_sensitivities,
    trajectory_summary,
)

G = 9.80665
DURATION = 60.0  # s: the 493 m/s vacuum shot (72 s of flight) cannot land within it

CASE = f"""
[vehicle]
diameter = 0.1048
mass = 14.97
Ix = 0.02326
Iy = 0.23118

[launch]
muzzle_velocity = 400.0
elevation_mil = 800.0

[aero]
CD = {{mach = [0.0, 0.875, 0.925, 0.965, 0.990, 1.025, 1.085, 1.19, 1.35, 1.80], \
values = [0.124, 0.124, 0.150, 0.200, 0.350, 0.375, 0.415, 0.415, 0.385, 0.335]}}

[run]
model = "point_mass"
duration = {DURATION}
save_interval = 0.5

[dispersion]
muzzle_velocity = {{dist = "truncnormal", mean = 400.0, std = 0.05, low = 250.0}}
"""

SIGMA = 0.05
# Samples: 0-7 the small muzzle-velocity dispersion about 400 m/s (muzzle Mach 1.175, away
# from the table's nodes); 8, 9 other speeds and drags; 10 vacuum (C_D factor 0); 11 a
# vacuum shot that cannot land within DURATION.
_Z = np.array([-1.3, -0.7, -0.2, 0.1, 0.4, 0.8, 1.1, 1.6])
V_NOM = 400.0
V0 = np.concatenate([V_NOM + SIGMA * _Z, [360.0, 320.0, 150.0, 493.0]])
CD_FACTOR = np.array([1.0] * 8 + [1.05, 0.95, 0.0, 0.0])
VACUUM, LATE = 10, 11


@pytest.fixture(scope="module")
def case():
    return parse_case(CASE, source="<test>")


@pytest.fixture(scope="module")
def settings(case):
    return jaxflight.EnsembleSettings(duration=case.run.duration, rtol=1e-8, atol=1e-10)


def _inputs(case, v0, factor):
    return apply_samples_model(
        case, case.model(), {"muzzle_velocity": jnp.asarray(v0), "CD_factor": jnp.asarray(factor)}
    )


@pytest.fixture(scope="module")
def chunk(case, settings):
    params, y0 = _inputs(case, V0, CD_FACTOR)
    return run_model_chunk(case.model(), params, y0, settings)


def _simulated(case, rtol, atol, solver=None, n=None):
    """`simulate` of the first `n` samples (all by default), vmapped."""

    def one(v, f):
        config, initial = case.replaced({"muzzle_velocity": v, "CD_factor": f})
        return jaxflight.simulate(
            case.model(),
            config,
            initial,
            duration=DURATION,
            ts=jnp.linspace(0.0, DURATION, 97),
            rtol=rtol,
            atol=atol,
            solver=solver,
        )

    return jax.jit(jax.vmap(one))(jnp.asarray(V0[:n]), jnp.asarray(CD_FACTOR[:n]))


@pytest.fixture(scope="module")
def reference(case):
    """`simulate` (adaptive Tsit5, rtol 1e-11) of every sample, vmapped."""
    return _simulated(case, 1e-11, 1e-11)


@pytest.fixture(scope="module")
def same_settings(case):
    """`simulate` at the engine's tolerances (rtol 1e-8, atol 1e-10)."""
    return _simulated(case, 1e-8, 1e-10)


def test_engine_matches_simulate_per_sample(chunk, reference, same_settings):
    landed = np.arange(len(V0)) != LATE
    assert np.all(np.asarray(chunk.result)[landed] == jaxflight.RESULTS.code("successful"))
    assert np.all(np.asarray(chunk.error_ratio)[landed] <= 1.0)
    for key in ("range", "time_of_flight", "impact_speed", "impact_angle", "max_height"):
        got = np.asarray(chunk.summaries[key])[landed]
        # The engine integrates `simulate`'s equations with `simulate`'s controller: the
        # same numbers at the same tolerances, ...
        same = np.asarray(getattr(same_settings, key))[landed]
        np.testing.assert_allclose(got, same, rtol=1e-10, err_msg=key)
        # ... and within the global error of rtol 1e-8 across the drag table's kinks
        # (measured 1.35e-6 in range) of an rtol 1e-11 reference.
        want = np.asarray(getattr(reference, key))[landed]
        np.testing.assert_allclose(got, want, rtol=5e-6, err_msg=key)
    # The impact point is on the ground (diffrax's event root find).
    y_stop = np.asarray(chunk.final_state)[landed]
    assert np.max(np.abs(y_stop[:, 1])) < 1e-6


def test_vacuum_parabola_closed_form(chunk):
    v, e = V0[VACUUM], 2 * math.pi * 800.0 / 6400.0
    s = {k: float(v_[VACUUM]) for k, v_ in chunk.summaries.items()}
    assert s["range"] == pytest.approx(v**2 * math.sin(2 * e) / G, rel=1e-9)
    assert s["time_of_flight"] == pytest.approx(2 * v * math.sin(e) / G, rel=1e-9)
    assert s["max_height"] == pytest.approx((v * math.sin(e)) ** 2 / (2 * G), rel=1e-9)
    assert s["impact_speed"] == pytest.approx(v, rel=1e-9)
    assert s["impact_angle"] == pytest.approx(e, rel=1e-9)


def test_shot_that_cannot_land_is_max_duration(chunk):
    assert int(chunk.result[LATE]) == jaxflight.RESULTS.code("max_duration")
    assert float(chunk.stop_time[LATE]) == pytest.approx(DURATION, rel=1e-12)
    assert float(chunk.final_state[LATE, 1]) > 100.0  # still in the air
    # Vacuum: the state at `duration` in closed form.
    e = 2 * math.pi * 800.0 / 6400.0
    vy = V0[LATE] * math.sin(e)
    assert float(chunk.final_state[LATE, 1]) == pytest.approx(
        vy * DURATION - 0.5 * G * DURATION**2, rel=1e-9
    )


def test_batch_order_does_not_change_any_sample(case, settings, chunk):
    # Same chunk reversed: every decision (refinement level, stop) is the sample's own.
    order = np.arange(len(V0))[::-1]
    params, y0 = _inputs(case, V0[order], CD_FACTOR[order])
    rev = run_model_chunk(case.model(), params, y0, settings)
    for k in chunk.summaries:
        np.testing.assert_array_equal(
            np.asarray(rev.summaries[k]), np.asarray(chunk.summaries[k])[order]
        )
    np.testing.assert_array_equal(np.asarray(rev.result), np.asarray(chunk.result)[order])
    np.testing.assert_array_equal(np.asarray(rev.step_level), np.asarray(chunk.step_level)[order])


def test_threads_do_not_change_any_sample(case, settings, chunk):
    """A chunk split into equal parts on threads (padded to whole lane groups) gives
    bitwise the samples of one program, and so does a smaller chunk of the same samples."""
    v0 = np.concatenate([V0, V_NOM + SIGMA * np.linspace(-2.0, 2.0, 28)])  # 40: 2 parts of 32
    factor = np.concatenate([CD_FACTOR, np.ones(28)])
    params, y0 = _inputs(case, v0, factor)
    one = run_model_chunk(case.model(), params, y0, settings, threads=1)
    traced = contract_engine.trace_count()
    outs = [run_model_chunk(case.model(), params, y0, settings, threads=t) for t in (2, 3)]
    # Groups of one size dealt to the threads: one program for every thread count and for
    # a subset of the chunk (the first 24 samples).
    run_model_chunk(case.model(), *jax.tree.map(lambda x: x[:24], (params, y0)), settings)
    assert contract_engine.trace_count() == traced
    n = len(V0)  # `chunk`: the first 12 alone, default threads
    for k in chunk.summaries:
        np.testing.assert_array_equal(np.asarray(chunk.summaries[k]), one.summaries[k][:n])
    for out in outs:
        for k in chunk.summaries:
            np.testing.assert_array_equal(np.asarray(out.summaries[k]), one.summaries[k])
        np.testing.assert_array_equal(np.asarray(out.result), one.result)
        np.testing.assert_array_equal(np.asarray(out.final_state), one.final_state)
    with pytest.raises(ValueError, match="threads"):
        run_model_chunk(case.model(), params, y0, settings, threads=0)


@pytest.mark.slow
def test_range_dispersion_matches_exact_sensitivity(case):
    # Small σ: range − R(V̄) = R'(V̄)·(V − V̄) + O(σ²), so std(range) = |R'|·std(V). The
    # range differences are ~1 m: the engine runs at rtol 1e-12 so that its integration
    # error (1.3e-2 m at rtol 1e-8) stays far below the 1e-4 relative check.
    sens = nominal_sensitivities(case, ["muzzle_velocity"])
    d_range = sens["muzzle_velocity"]["range"]
    tight = jaxflight.EnsembleSettings(duration=case.run.duration, rtol=1e-12, atol=1e-12)
    params, y0 = _inputs(case, V0[:8], CD_FACTOR[:8])
    chunk = run_model_chunk(case.model(), params, y0, tight)
    r = np.asarray(chunk.summaries["range"])
    v = V0[:8]
    # (Measured: 18.72551 m per m/s from these ranges and from central differences of
    # `simulate` at rtol 1e-12; reverse mode at rtol 1e-12 gives 18.72569, 18.72742 or
    # 18.7219 as the last bits of the table values or the compiler's optimisation level
    # move the steps against the Mach table's kinks: 3e-4 is that jitter's bound.)
    assert np.std(r, ddof=1) == pytest.approx(abs(d_range) * np.std(v, ddof=1), rel=3e-4)
    np.testing.assert_allclose(r - sens["_nominal"]["range"], d_range * (v - V_NOM), atol=2e-3)
    # The exact derivative against the slope of the engine's own ranges at the nominal.
    slope = np.polyfit(v - V_NOM, r, 2)[1]
    assert d_range == pytest.approx(slope, rel=3e-4)
    assert sens["muzzle_velocity"]["drift"] == 0.0  # no wind, no azimuth: no drift


def test_trajectory_summary_estimators():
    import xarray as xr

    rng = np.random.default_rng(0)
    n = 4001
    x = 1000.0 + 3.0 * rng.standard_normal(n)
    z = 2.0 + 3.0 * rng.standard_normal(n)
    result = np.zeros(n, np.int32)
    result[0] = jaxflight.RESULTS.code("max_duration")
    ds = xr.Dataset(
        {
            "range": ("sample", x),
            "drift": ("sample", z),
            "time_of_flight": ("sample", np.ones(n)),
            "impact_speed": ("sample", np.ones(n)),
            "impact_angle": ("sample", np.ones(n)),
            "result": ("sample", result),
        },
        coords={"sample": np.arange(n)},
    )
    s = trajectory_summary(ds)
    ok = slice(1, None)
    assert s["mean_point_of_impact"]["range"] == pytest.approx(np.mean(x[ok]), rel=1e-14)
    assert s["range_std"] == pytest.approx(np.std(x[ok], ddof=1), rel=1e-12)
    assert s["drift_std"] == pytest.approx(np.std(z[ok], ddof=1), rel=1e-12)
    # Circular normal: CEP = σ √(2 ln 2) = 1.1774 σ (sampling error ~2 % at n = 4000).
    assert s["cep"] == pytest.approx(3.0 * math.sqrt(2 * math.log(2)), rel=0.04)
    assert s["counts"]["max_duration"] == 1


def test_dispersion_keys_of_trajectory_cases(case):
    from jaxflight._ensemble.dispersion import Dispersion, DispersionError

    with pytest.raises(DispersionError, match="CD_factor"):
        Dispersion({"CD": {"dist": "normal", "mean": 0.1, "std": 0.01}}).check_case(case)
    with pytest.raises(DispersionError, match="elevation_mil"):
        Dispersion({"elevation": {"dist": "normal", "mean": 0.8, "std": 0.01}}).check_case(case)
    with pytest.raises(DispersionError, match="not a key of a point_mass"):
        Dispersion({"Cma_factor": {"dist": "normal", "mean": 1, "std": 0.01}}).check_case(case)
    with pytest.raises(DispersionError, match="trajectory"):
        Dispersion({"wind_z": {"dist": "normal", "mean": 0, "std": 1}}).check_case(
            jaxflight.table1()
        )
    Dispersion({"wind_z": {"dist": "normal", "mean": 0, "std": 1}}).check_case(case)


@pytest.mark.slow
def test_loop_of_single_samples_equals_the_batch(case, settings, chunk):
    for i in (0, VACUUM, LATE):
        params, y0 = _inputs(case, V0[i : i + 1], CD_FACTOR[i : i + 1])
        one = run_model_chunk(case.model(), params, y0, settings)
        for k in chunk.summaries:
            assert float(one.summaries[k][0]) == pytest.approx(
                float(chunk.summaries[k][i]), rel=1e-12, abs=1e-12
            )
        assert int(one.result[0]) == int(chunk.result[i])


@pytest.mark.slow
def test_mc_chunking_and_resume_on_a_trajectory_case(case, tmp_path):
    import xarray as xr

    whole = jaxflight.run_ensemble(case, n_samples=6, seed=3, chunk_size=6)
    out = tmp_path / "r.nc"
    split = jaxflight.run_ensemble(case, n_samples=6, seed=3, chunk_size=3, out=out)
    for k in ("range", "drift", "time_of_flight", "impact_speed", "result", "muzzle_velocity"):
        np.testing.assert_allclose(
            np.asarray(split[k]), np.asarray(whole[k]), rtol=1e-12, err_msg=k
        )
    assert tuple(split["state"].values) == jaxflight.PointMass.state_names
    split.close()
    again = jaxflight.run_ensemble(case, n_samples=6, seed=3, chunk_size=3, out=out, resume=True)
    with xr.open_dataset(out) as ds:
        np.testing.assert_array_equal(np.asarray(ds["range"]), np.asarray(again["range"]))
    again.close()


@pytest.mark.slow
def test_six_dof_engine_matches_simulate_105mm():
    from jaxflight._case import load_case

    case = load_case(jaxflight.__path__[0] + "/cases/m1_105mm.toml")
    model = case.model()
    values = {
        "elevation_mil": jnp.asarray([30.0, 40.0]),
        "muzzle_velocity": jnp.asarray([494.0, 480.0]),
    }
    settings = jaxflight.EnsembleSettings(duration=10.0, rtol=1e-8, atol=1e-8)
    params, y0 = apply_samples_model(case, model, values)
    out = run_model_chunk(model, params, y0, settings)
    assert np.all(np.asarray(out.result) == jaxflight.RESULTS.code("successful"))
    for i in range(2):
        config, initial = case.replaced({k: v[i] for k, v in values.items()})
        ref = jaxflight.simulate(
            model, config, initial, duration=10.0, save_every=0.05, rtol=1e-10, atol=1e-10
        )
        for key in ("range", "drift", "time_of_flight", "impact_speed"):
            assert float(out.summaries[key][i]) == pytest.approx(
                float(getattr(ref, key)), rel=1e-6, abs=1e-6
            ), key


@pytest.mark.parametrize("name", ["point_mass_105mm", "m1_105mm", "mccoy_308_6dof"])
def test_replaced_with_nothing_is_the_trajectory_case(name):
    from pathlib import Path

    case = jaxflight.load_case(Path(jaxflight.__file__).parent / "cases" / f"{name}.toml")
    config, initial = case.replaced({})
    a = jax.tree.leaves((case.config, case.initial))
    b = jax.tree.leaves((config, initial))
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    # A factor of 1 and the nominal elevation in mil change nothing either; a factor does.
    mil = float(case.initial.elevation) * 6400 / (2 * math.pi)
    config2, initial2 = case.replaced({"CD_factor": 1.0, "elevation_mil": mil})
    assert float(initial2.elevation) == pytest.approx(float(case.initial.elevation), rel=1e-15)
    config3, _ = case.replaced({"CD_factor": 1.1})
    cd = case.config.drag if hasattr(case.config, "drag") else case.config.aero.CD
    cd3 = config3.drag if hasattr(config3, "drag") else config3.aero.CD
    np.testing.assert_allclose(np.asarray(cd3.values), 1.1 * np.asarray(cd.values), rtol=1e-15)


@pytest.mark.slow
def test_mc_cli_json_on_a_trajectory_case(tmp_path, capsys):
    import json

    import netCDF4

    from jaxflight._ensemble.mc_cli import main

    path = tmp_path / "case.toml"
    path.write_text(CASE)
    out = tmp_path / "r.nc"
    code = main([str(path), "--samples", "4", "--seed", "0", "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["counts"]["successful"] == 4
    assert set(summary["mean_point_of_impact"]) == {"range", "drift"}
    assert summary["cep"] >= 0 and "median" in summary["cep_estimator"]
    sens = summary["sensitivity"]
    # central differences: 18.7255; reverse mode jitters by up to 2e-4 relative across the
    # table's kinks (test_range_dispersion_matches_exact_sensitivity)
    assert sens["muzzle_velocity"]["range"] == pytest.approx(18.7255, rel=3e-4)
    with netCDF4.Dataset(out) as nc:
        assert json.loads(nc.getncattr("nominal_sensitivity")) == sens


def test_case_solver_is_the_ensemble_solver(case, chunk):
    """`[run] solver = "dopri8"`: the ensemble job takes it, and every sample equals
    `simulate` with Dopri8 at the same tolerances (not the default Tsit5's numbers)."""
    import diffrax

    from jaxflight._ensemble.job import make_job

    d8 = parse_case(CASE.replace('model = "point_mass"', 'model = "point_mass"\nsolver = "dopri8"'))
    assert dict(make_job(d8, seed=1, n_samples=4).settings)["solver"] == "dopri8"
    assert dict(make_job(case, seed=1, n_samples=4).settings)["solver"] == "tsit5"
    v, f = V0[:3], CD_FACTOR[:3]
    params, y0 = _inputs(d8, v, f)
    st = jaxflight.EnsembleSettings(duration=DURATION, rtol=1e-8, atol=1e-10, solver="dopri8")
    out = run_model_chunk(d8.model(), params, y0, st)
    one = _simulated(d8, 1e-8, 1e-10, solver=diffrax.Dopri8(), n=3)
    np.testing.assert_allclose(out.summaries["range"], one.range, rtol=1e-10)
    # Tsit5's numbers differ at the tolerance level: the solver really changed.
    assert (
        np.max(
            np.abs(np.asarray(out.summaries["range"]) - np.asarray(chunk.summaries["range"])[:3])
        )
        > 1e-9
    )

"""Ensembles of the `polar` and `reentry` models: both run through the contract engine
(`run_model_chunk`), driven by `jf.run_ensemble` from a case's `[dispersion]`; every
sample equals `jf.simulate` of the same sample, and a dispersed key changes the result."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import jaxflight as jf  # noqa: E402
from jaxflight._case import parse_case  # noqa: E402
from jaxflight._ensemble.contract_engine import _ADAPTIVE_SAVE_POINTS  # noqa: E402
from jaxflight._ensemble.dispersion import Dispersion, DispersionError  # noqa: E402
from jaxflight._ensemble.sampling import nominal_value, uses_contract_engine  # noqa: E402

N = 3


def _case(name, model, duration, dispersion):
    text = jf.cases.case_text(name).replace('model = "coupled"', f'model = "{model}"')
    lines = [ln for ln in text.splitlines() if not ln.startswith("duration")]
    text = "\n".join(lines).replace("[run]", f"[run]\nduration = {duration}")
    head = text.split("[dispersion]")[0]
    return parse_case(head + "\n[dispersion]\n" + dispersion, source=f"<{name}>")


POLAR = (
    "resonance_mc",
    "polar",
    0.5,
    'k1 = {dist = "uniform", low = 0.02, high = 0.2}\n'
    'Cma = {dist = "normal", mean = -4.2, std = 0.3}\n',
)
REENTRY = (
    "reentry_fig1",
    "reentry",
    1.0,
    'roll_rate = {dist = "normal", mean = 2.0, std = 0.5}\n'
    'Cma = {dist = "normal", mean = -0.343775, std = 0.03}\n',
)


def test_polar_and_reentry_route_to_the_contract_engine():
    # The routing is a property of the model (no phasor form), not of its name.
    assert uses_contract_engine(jf.MODELS["polar"]())
    assert uses_contract_engine(jf.MODELS["reentry"]())
    assert not uses_contract_engine(jf.MODELS["coupled"]())


def test_reentry_dispersion_keys_are_checked():
    case = _case(*REENTRY)
    assert _case(*POLAR).run.model == "polar"
    assert case.dispersion  # the [dispersion] table of a reentry case is kept
    Dispersion(case.dispersion).check_case(case)
    with pytest.raises(DispersionError, match="not a key of a reentry case"):
        Dispersion({"k1": {"dist": "uniform", "low": 0.0, "high": 0.1}}).check_case(case)
    flight = _case(*POLAR)
    with pytest.raises(DispersionError, match=r"only reentry \(\[entry\]\) cases"):
        Dispersion({"path_angle": {"dist": "uniform", "low": 0.3, "high": 0.4}}).check_case(flight)


def test_reentry_replaced_changes_only_the_named_fields():
    case = _case(*REENTRY)
    config, initial = case.replaced({"Cma": -0.3, "roll_rate": 3.0, "scale_height": 7100.0})
    assert float(config.aero.Cma) == -0.3 and float(initial.roll_rate) == 3.0
    assert float(config.entry.scale_height) == 7100.0
    assert float(config.aero.CNa) == float(case.config.aero.CNa)
    assert float(config.entry.speed) == float(case.config.entry.speed)
    assert float(initial.roll_angle) == float(case.initial.roll_angle)
    with pytest.raises(ValueError, match="cannot replace 'muzzle_velocity'"):
        case.replaced({"muzzle_velocity": 1.0})


_SIMULATORS = {}


def _simulated(case, keys, ds):
    """`jf.simulate` of every sample of `ds` (its drawn inputs), on the engine's save grid
    (one compilation per case)."""
    fn = _SIMULATORS.get(case.source)
    if fn is None:
        fn = _SIMULATORS[case.source] = _simulator(case, keys)
    return fn(*[jnp.asarray(np.asarray(ds[k])) for k in keys])


def _simulator(case, keys):
    model = case.model()
    duration = case.run.duration
    ts = jnp.linspace(0.0, duration, _ADAPTIVE_SAVE_POINTS)

    def one(*vals):
        config, initial = case.replaced(dict(zip(keys, vals)))
        sol = jf.simulate(
            model,
            config,
            initial,
            duration=duration,
            ts=ts,
            aoa_limit=case.run.aoa_limit,
            rtol=case.run.rtol,
            atol=case.run.atol,
        )
        return model.summaries(sol), sol.result, sol.stop_state

    return jax.jit(jax.vmap(one))


@pytest.mark.slow
@pytest.mark.parametrize("spec", [POLAR, REENTRY], ids=["polar", "reentry"])
def test_ensemble_equals_simulate_per_sample(spec):
    case = _case(*spec)
    ds = jf.run_ensemble(case, n_samples=N, seed=3)
    keys = sorted(case.dispersion)
    summaries, result, stop_state = _simulated(case, keys, ds)
    np.testing.assert_array_equal(ds["result"].values, np.asarray(result))
    final = ds["final_state"].values
    scale = np.maximum(np.max(np.abs(final), axis=0), 1e-300)  # per state component
    np.testing.assert_allclose(final / scale, np.asarray(stop_state) / scale, rtol=0, atol=1e-10)
    model = case.model()
    for name in model.summary_units:
        np.testing.assert_allclose(
            ds[name].values, np.asarray(summaries[name]), rtol=1e-10, atol=0, err_msg=name
        )
    # The draws are really dispersed, and each dispersed key changes the output: sample
    # 0 with that one key set back to its nominal value differs from sample 0.
    for k in keys:
        assert np.unique(ds[k].values).size == N
        values = {j: ds[j].values.copy() for j in keys}
        values[k][:] = float(nominal_value(case, k))
        _, _, back = _simulated(case, keys, values)
        change = np.abs(np.asarray(back[0]) - final[0])
        assert np.max(change / scale) > 1e-6, k

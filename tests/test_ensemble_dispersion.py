"""Dispersion specifications, per-sample draws and their application to a case."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight._ensemble.dispersion import (
    Dispersion,
    DispersionError,
    Fixed,
    LogNormal,
    Normal,
    TruncatedNormal,
    Uniform,
    parse_distribution,
)
from jaxflight._ensemble.sampling import apply_samples, check_seed, draw as _draw

# One compilation per shape instead of op-by-op dispatch.
draw = eqx.filter_jit(_draw)

TABLE = {
    "k1": {"dist": "uniform", "low": 0.02, "high": 0.4},
    "theta1": {"dist": "uniform", "low": 0.0, "high": 2 * math.pi},
    "Cl0": {"dist": "normal", "mean": 0.2, "std": 0.02},
    "k2": {"dist": "truncnormal", "mean": 0.02, "std": 0.01, "low": 0.0},
    "mass": {"dist": "lognormal", "mu": math.log(272.1), "sigma": 0.01},
    "roll_angle": 0.3,
}


def test_parse_table_all_distributions():
    d = Dispersion.from_table(TABLE)
    assert d.names == tuple(sorted(TABLE))
    assert d.distributions["k1"] == Uniform(0.02, 0.4)
    assert d.distributions["Cl0"] == Normal(0.2, 0.02)
    assert d.distributions["k2"] == TruncatedNormal(0.02, 0.01, 0.0, math.inf)
    assert isinstance(d.distributions["mass"], LogNormal)
    assert d.distributions["roll_angle"] == Fixed(0.3)
    assert Dispersion.from_table(d.to_table()) == d
    assert parse_distribution(
        "k1", {"dist": "truncated_normal", "mean": 0, "std": 1, "high": 2}
    ) == (TruncatedNormal(0.0, 1.0, -math.inf, 2.0))


@pytest.mark.parametrize(
    "table, match",
    [
        (
            {"kk1": {"dist": "uniform", "low": 0, "high": 1}},
            r"unknown key `kk1`.*Did you mean `k1`",
        ),
        ({"xi": {"dist": "uniform", "low": 0, "high": 1}}, r"Complex initial states"),
        (
            {"k1": {"dist": "uniformm", "low": 0, "high": 1}},
            r"`k1`.*unknown distribution 'uniformm'.*'uniform'",
        ),
        ({"k1": {"low": 0, "high": 1}}, r"`k1`: missing `dist`"),
        ({"k1": {"dist": "uniform", "low": 0.3}}, r"`k1`: uniform needs low, high; missing high"),
        ({"k1": {"dist": "uniform", "low": 0.3, "high": 0.1}}, r"`k1`.*low < high.*low=0.3"),
        ({"Cl0": {"dist": "normal", "mean": 0.2, "std": -1}}, r"`Cl0`.*std > 0"),
        ({"Cl0": {"dist": "normal", "mean": 0.2, "sd": 1}}, r"`Cl0`: unknown parameter `sd`"),
        (
            {"Cl0": {"dist": "normal", "mean": "a", "std": 1}},
            r"`Cl0`: parameter `mean` must be a number",
        ),
        ({"Cl0": {"dist": "lognormal", "mu": 0.0, "sigma": 0.0}}, r"`Cl0`.*sigma > 0"),
        ({"mass": {"dist": "normal", "mean": 272.0, "std": 1}}, r"`mass`: must be > 0.*lognormal"),
        ({"k1": {"dist": "uniform", "low": -0.1, "high": 0.1}}, r"`k1`: modal amplitudes are >= 0"),
        ({"altitude": {"dist": "uniform", "low": 0.0, "high": 1e6}}, r"`altitude`.*ISA 1976"),
        ({"roll_rate": 1.0, "twist": 20.0}, r"`roll_rate`.*`twist`.*not both"),
        ({"k1": [0.1]}, r"`k1`: expected a table"),
    ],
)
def test_errors_name_the_problem(table, match):
    with pytest.raises(DispersionError, match=match):
        Dispersion(table)


def test_case_compatibility(table1_case):
    with pytest.raises(DispersionError, match=r"`speed`.*`mach` and `altitude`"):
        Dispersion({"speed": Uniform(200.0, 250.0)}).check_case(table1_case)
    with pytest.raises(DispersionError, match=r"`CLa`.*disperse `CNa`"):
        Dispersion({"CLa": Normal(4.0, 0.1)}).check_case(table1_case)
    direct = jf.parse_case(
        {**table1_case.data, "initial": {"xi": [0.1, 0.0], "xi_rate": [0.0, 0.0]}}
    )
    with pytest.raises(DispersionError, match=r"`k1`.*direct"):
        Dispersion({"k1": Uniform(0.0, 0.1)}).check_case(direct)
    tabled = jf.parse_case(
        {
            **table1_case.data,
            "aero": {**table1_case.data["aero"], "Cl0": {"mach": [0.5, 1.0], "values": [0.2, 0.3]}},
        }
    )
    with pytest.raises(DispersionError, match=r"`Cl0`.*tabulates"):
        Dispersion({"Cl0": Normal(0.2, 0.01)}).check_case(tabled)
    Dispersion(TABLE).check_case(table1_case)


def test_case_file_dispersion_table(table1_case):
    text = (
        jf._case.table1_text() + '\n[dispersion]\nk1 = {dist = "uniform", low = 0.02, high = 0.4}\n'
    )
    case = jf.parse_case(text)
    assert Dispersion.from_table(case.dispersion).distributions == {"k1": Uniform(0.02, 0.4)}


def test_seed_validation():
    assert check_seed(7) == 7
    for bad in (-1, 2**32, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            check_seed(bad)


def test_draws_independent_of_chunking_and_other_keys():
    d = Dispersion(TABLE)
    full = draw(d, 11, jnp.arange(20))
    parts = [draw(d, 11, jnp.arange(a, b)) for a, b in ((0, 7), (7, 8), (8, 20))]
    for k in TABLE:
        np.testing.assert_array_equal(np.concatenate([p[k] for p in parts]), full[k])
    only_k1 = draw(Dispersion({"k1": TABLE["k1"]}), 11, jnp.arange(20))
    np.testing.assert_array_equal(only_k1["k1"], full["k1"])
    other_seed = draw(d, 12, jnp.arange(20))
    assert not np.any(other_seed["k1"] == full["k1"])
    # Draws of different keys are independent streams.
    assert abs(np.corrcoef(full["k1"], full["theta1"])[0, 1]) < 0.7


def test_draw_distributions():
    d = Dispersion(TABLE)
    x = draw(d, 3, jnp.arange(20_000))
    assert 0.02 <= x["k1"].min() and x["k1"].max() < 0.4
    assert abs(float(x["k1"].mean()) - 0.21) < 0.005
    assert abs(float(x["Cl0"].mean()) - 0.2) < 0.001 and abs(float(x["Cl0"].std()) - 0.02) < 0.001
    assert x["k2"].min() >= 0.0
    assert abs(float(np.median(x["mass"])) - 272.1) < 0.2 and x["mass"].min() > 0
    assert np.all(x["roll_angle"] == 0.3)
    assert x["k1"].dtype == jnp.float64


def test_apply_samples_matches_parse_case(table1_case):
    """A sample's engine inputs equal those of the case file with its values written in."""
    d = Dispersion(TABLE)
    x = draw(d, 5, jnp.arange(4))
    params, xi0, dxi0, phi0, pbar0 = apply_samples(table1_case, x)
    assert params.Cl0.shape == (4,) and xi0.shape == (4,)
    for i in range(4):
        data = {t: dict(v) for t, v in table1_case.data.items()}
        data["aero"]["Cl0"] = float(x["Cl0"][i])
        data["vehicle"]["mass"] = float(x["mass"][i])
        for k in ("k1", "k2", "theta1", "roll_angle"):
            data["initial"][k] = float(x[k][i])
        case = jf.parse_case(data)
        ref = case.config.nondimensional()
        got = jax.tree.map(lambda a: a[i], params)
        for name in ref.__dataclass_fields__:
            np.testing.assert_allclose(
                getattr(got, name), getattr(ref, name), rtol=1e-14, err_msg=name
            )
        r = case.initial.resolve(ref)
        for a, b in zip((xi0[i], dxi0[i], phi0[i], pbar0[i]), r):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-16)


def test_apply_samples_rate_normalization_and_flight(table1_case):
    data = {t: dict(v) for t, v in table1_case.data.items()}
    data["aero"]["rate_normalization"] = "pd/2V"
    case = jf.parse_case(data)
    params, *_ = apply_samples(case, {"Clp": jnp.array([-4.0]), "mach": jnp.array([0.7])})
    data["aero"]["Clp"] = -4.0
    data["flight"]["mach"] = 0.7
    ref = jf.parse_case(data).config.nondimensional()
    np.testing.assert_allclose(params.Clp[0], ref.Clp, rtol=1e-14)
    np.testing.assert_allclose(params.speed[0], ref.speed, rtol=1e-14)
    np.testing.assert_allclose(params.Cma[0], ref.Cma, rtol=1e-14)

"""Coefficient tables: 1-D over Mach and 2-D over (Mach, total angle of attack)."""

import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import jaxflight as jf

MACH = np.array([0.5, 0.9, 1.1, 2.0])
AOA = np.array([0.0, 0.05, 0.2])
VALUES = np.array([[0.2, 0.25, 0.5], [0.3, 0.36, 0.7], [0.45, 0.5, 0.9], [0.3, 0.33, 0.6]])
CASE = Path(jf.__file__).parent / "cases" / "point_mass_105mm.toml"


def test_bilinear_table_matches_scipy_and_holds_its_edges():
    table = jf.MachAoaTable(MACH, AOA, VALUES)
    ref = RegularGridInterpolator((MACH, AOA), VALUES, method="linear")
    rng = np.random.default_rng(4)
    m = rng.uniform(0.2, 2.5, 200)
    a = rng.uniform(-0.05, 0.3, 200)
    got = jax.vmap(table)(jnp.asarray(m), jnp.asarray(a))
    inside = np.stack([np.clip(m, MACH[0], MACH[-1]), np.clip(a, AOA[0], AOA[-1])], axis=1)
    np.testing.assert_allclose(np.asarray(got), ref(inside), rtol=1e-14, atol=1e-15)
    # Nodes reproduce the values exactly.
    assert float(table(MACH[2], AOA[1])) == VALUES[2, 1]


def test_table_gradient_in_the_values_is_the_bilinear_weight():
    table = jf.MachAoaTable(MACH, AOA, VALUES)
    m, a = 1.0, 0.1

    def at(values):
        return jf.MachAoaTable(MACH, AOA, values)(m, a)

    g = np.asarray(jax.grad(at)(jnp.asarray(VALUES)))
    u = (m - 0.9) / (1.1 - 0.9)
    w = (a - 0.05) / (0.2 - 0.05)
    want = np.zeros_like(VALUES)
    want[1, 1], want[1, 2], want[2, 1], want[2, 2] = (
        (1 - u) * (1 - w),
        (1 - u) * w,
        u * (1 - w),
        u * w,
    )
    np.testing.assert_allclose(g, want, rtol=1e-14, atol=1e-15)
    # And in the Mach number: the slope of the bracketing cell.
    dm = float(jax.grad(lambda x: table(x, a))(m))
    low = (1 - w) * VALUES[1, 1] + w * VALUES[1, 2]
    high = (1 - w) * VALUES[2, 1] + w * VALUES[2, 2]
    np.testing.assert_allclose(dm, (high - low) / 0.2, rtol=1e-12)


def test_mach_table_holds_its_ends_and_is_differentiable():
    table = jf.MachTable(MACH, VALUES[:, 0])
    assert float(table(0.1)) == VALUES[0, 0] and float(table(3.0)) == VALUES[-1, 0]
    g = jax.grad(lambda v: jf.MachTable(MACH, v)(1.0))(jnp.asarray(VALUES[:, 0]))
    np.testing.assert_allclose(np.asarray(g), [0.0, 0.5, 0.5, 0.0], rtol=1e-14)


@pytest.mark.parametrize("n", [2, 40])
def test_mach_table_interpolation_against_numpy(n):
    # MachTable against numpy's np.interp (held ends) inside, outside and on the nodes,
    # and its derivatives against central differences (x) and the hat weights (values).
    rng = np.random.default_rng(n)
    mach = np.cumsum(rng.uniform(0.05, 0.3, n))
    values = rng.normal(size=n)
    table = jf.MachTable(mach, values)
    x = np.concatenate([rng.uniform(mach[0] - 0.5, mach[-1] + 0.5, 300), mach])
    got = np.asarray(jax.vmap(table)(jnp.asarray(x)))
    np.testing.assert_allclose(got, np.interp(x, mach, values), rtol=1e-14, atol=1e-14)
    xi = rng.uniform(mach[0], mach[-1], 20)
    slope = np.asarray(jax.vmap(jax.grad(lambda m: table(m)))(jnp.asarray(xi)))
    h = 1e-7
    fd = (np.interp(xi + h, mach, values) - np.interp(xi - h, mach, values)) / (2 * h)
    np.testing.assert_allclose(slope, fd, rtol=1e-6, atol=1e-8)
    dv = np.asarray(jax.grad(lambda v: jf.MachTable(mach, v)(xi[0]))(jnp.asarray(values)))
    basis = [np.interp(xi[0], mach, e) for e in np.eye(n)]  # hat weights at xi[0]
    np.testing.assert_allclose(dv, basis, rtol=1e-12, atol=1e-14)


def test_slope_on_a_knot_is_the_slope_to_its_right():
    # On a knot both table kinds take the slope of the interval to the right, as jnp.interp
    # does (a weight clipped by jnp.clip split it: half the slope, which moved the 6-DOF's
    # exact d(range)/d(elevation) by 8.6e-6 relative). Slopes from the raw numbers.
    mach = np.array([0.0, 0.5, 1.0, 2.0])
    values = np.array([1.0, 2.0, 4.0, 3.0])
    table = jf.MachTable(mach, values)
    right = np.diff(values) / np.diff(mach)  # 2, 4, -1
    on = jnp.asarray(mach)
    got = np.asarray(jax.vmap(jax.grad(lambda m: table(m)))(on))
    np.testing.assert_allclose(got, [right[0], right[1], right[2], right[2]], rtol=1e-14)
    aoa = np.array([0.0, 0.1, 0.3])
    grid = np.array([[1.0, 1.5, 2.5], [2.0, 2.4, 3.0], [4.0, 4.1, 5.0], [3.0, 3.0, 3.5]])
    t2 = jf.MachAoaTable(mach, aoa, grid)
    # at a = 0 (a knot), the slope in a along Mach row 1 is (2.4 - 2.0)/0.1 = 4
    da = float(jax.grad(lambda a: t2(0.5, a))(0.0))
    dm = float(jax.grad(lambda m: t2(m, 0.0))(0.5))
    np.testing.assert_allclose([da, dm], [(2.4 - 2.0) / 0.1, (4.0 - 2.0) / 0.5], rtol=1e-13)


def test_one_knot_mach_table_is_a_constant():
    table = jf.MachTable([0.8], [0.31])
    np.testing.assert_array_equal(np.asarray(table(jnp.asarray([0.1, 0.8, 3.0]))), 0.31)
    assert float(jax.grad(lambda m: table(m))(0.8)) == 0.0


def test_bad_tables_are_rejected():
    with pytest.raises(ValueError, match="aoa"):
        jf.MachAoaTable(MACH, [0.0, 0.2, 0.1], VALUES)
    with pytest.raises(ValueError, match="mach"):
        jf.MachAoaTable([0.5, 0.9, 0.9, 2.0], AOA, VALUES)
    with pytest.raises(ValueError, match="one row per Mach"):
        jf.MachAoaTable(MACH, AOA, VALUES.T)
    with pytest.raises(ValueError, match="strictly increasing"):
        jf.MachTable([0.5, 0.9, 0.9], [1.0, 2.0, 3.0])


def _point_mass_case(cd):
    data = tomllib.loads(CASE.read_text())
    data["aero"]["CD"] = cd
    return jf.parse_case(data)


def test_case_file_2d_table():
    cd = {"mach": MACH.tolist(), "aoa": AOA.tolist(), "values": VALUES.tolist()}
    case = _point_mass_case(cd)
    table = case.config.drag
    assert isinstance(table, jf.MachAoaTable)
    np.testing.assert_array_equal(np.asarray(table.values), VALUES)
    ragged = dict(cd, values=[[0.2, 0.25, 0.5], [0.3, 0.36]] + VALUES[2:].tolist())
    with pytest.raises(jf.CaseError, match=r"\[aero\] CD\.values.*one row per Mach"):
        _point_mass_case(ragged)
    with pytest.raises(jf.CaseError, match=r"\[aero\] CD.*increasing"):
        _point_mass_case(dict(cd, aoa=[0.0, 0.3, 0.2]))


def test_yaw_roll_models_reject_aoa_tables(table1_case):
    aero = table1_case.config.aero.replace(Cmq=jf.MachAoaTable(MACH, AOA, -50.0 + VALUES))
    config = jf.Configuration(
        vehicle=table1_case.config.vehicle, flight=table1_case.config.flight, aero=aero
    )
    with pytest.raises(ValueError, match="MachAoaTable"):
        config.nondimensional()


def test_coefficient_registry_drives_keys_docs_and_fields():
    from jaxflight._aerodynamics import coefficient_table

    docs = (Path(jf.__file__).parent.parent / "docs" / "case-format.md").read_text()
    assert coefficient_table() in docs
    assert jf.COEFFICIENT_NAMES == tuple(jf.COEFFICIENTS)
    assert set(jf.RATE_DERIVATIVES) == {"Cmq", "Cmad", "Cmpa", "Clp"}
    fields = set(jf.Aerodynamics.__dataclass_fields__) - {"trim"}
    assert fields == set(jf.COEFFICIENTS)
    # `--free` names: each coefficient, the trim, and each coefficient's `<key>_factor`.
    factors = {f"{n}_factor" for n in jf.COEFFICIENTS}
    assert set(jf.FREE_NAMES) == set(jf.COEFFICIENTS) | {"trim"} | factors


def test_a_nan_flight_condition_gives_nan_not_a_held_value():
    # A NaN Mach number or angle of attack must reach the state (and its non-finite flag),
    # not be hidden by a table's held end.
    assert np.isnan(float(jf.MachTable(MACH, VALUES[:, 0])(jnp.nan)))
    table = jf.MachAoaTable(MACH, AOA, VALUES)
    assert np.isnan(float(table(jnp.nan, 0.1))) and np.isnan(float(table(1.0, jnp.nan)))

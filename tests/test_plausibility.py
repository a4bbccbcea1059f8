"""Plausibility warnings of trajectory runs: a Mach table cut short warns once, naming the
coefficient, the Mach range reached and the held value; a table that covers the path
does not warn; altitudes beyond ISA 1976 and total angles of attack beyond a 2-D table's
aoa range warn; the CLI prints the warning on stderr; `mc` warns from its samples."""

import types
import warnings

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import jaxflight as jf  # noqa: E402
from jaxflight._case import parse_case  # noqa: E402
from jaxflight._cli import main  # noqa: E402
from jaxflight._plausibility import plausibility_messages  # noqa: E402

V0 = 400.0  # m/s at sea level: muzzle Mach V0/a0 (ISA 1976, a0 = 340.294 m/s)
A0 = 340.294
MACH0 = V0 / A0  # 1.1755: the highest Mach of the shot (drag and gravity slow it)


def _case_text(mach, values, duration=10.0):
    return f"""
[vehicle]
diameter = 0.1048
mass = 14.97
Ix = 0.02326
Iy = 0.23118

[launch]
muzzle_velocity = {V0}
elevation_mil = 100.0

[aero]
CD = {{mach = {mach}, values = {values}}}

[run]
model = "point_mass"
duration = {duration}
save_interval = 0.5
"""


# Same table shape (one compilation): cut short at Mach 1.1, or covering the whole shot.
CUT = _case_text([0.0, 0.9, 1.1], [0.124, 0.16, 0.41])
COVERS = _case_text([0.0, 0.9, 1.6], [0.124, 0.16, 0.41])


def _plausibility(fn):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in got if issubclass(w.category, jf.PlausibilityWarning)]


def test_cut_table_warns_once_naming_coefficient_range_and_held_value():
    case = parse_case(CUT, source="<cut>")
    sol, messages = _plausibility(case.simulate)
    assert int(sol.result) == jf.RESULTS.successful  # landed, below Mach 1.1 at the end
    (msg,) = messages  # once, for the one coefficient
    assert msg.startswith("[aero] CD: the Mach number along the path reached ")
    # The range reached, from the raw inputs: the muzzle Mach is the highest.
    assert f"to {MACH0:.4g}," in msg
    low = float(np.min(np.asarray(sol.mach)))
    assert low < 1.1 and f"reached {low:.4g} to" in msg
    assert "range [0, 1.1]" in msg and "the value at Mach 1.1, 0.41, is held above it" in msg


def test_table_covering_the_path_does_not_warn():
    case = parse_case(COVERS, source="<covers>")
    _, messages = _plausibility(case.simulate)
    assert messages == []


def _fake_case(aero, atmosphere):
    return types.SimpleNamespace(
        data={"aero": aero}, config=types.SimpleNamespace(atmosphere=atmosphere)
    )


def test_altitude_outside_isa_warns_exponential_does_not():
    ext = {"mach_min": 0.5, "mach_max": 0.6, "altitude_min": 1.0e3, "altitude_max": 9.0e4}
    (msg,) = plausibility_messages(_fake_case({}, jf.ISA1976()), ext)
    assert "ISA1976" in msg and "1000 to 90000 m" in msg and "[0, 86" in msg
    (msg,) = plausibility_messages(_fake_case({}, jf.ISA1976Deviations(15.0)), ext)
    assert "ISA1976Deviations" in msg
    assert plausibility_messages(_fake_case({}, jf.ExponentialAtmosphere()), ext) == []
    inside = {**ext, "altitude_max": 8.5e4}
    assert plausibility_messages(_fake_case({}, jf.ISA1976()), inside) == []
    below = {**ext, "altitude_min": -20.0}
    assert len(plausibility_messages(_fake_case({}, jf.ISA1976()), below)) == 1


def test_two_dimensional_table_aoa_and_mach_below():
    table = {"mach": [0.5, 2.0], "aoa": [0.0, 0.1], "values": [[1.0, 2.0], [3.0, 4.0]]}
    ext = {"mach_min": np.array([0.3, 0.6]), "mach_max": np.array([1.0, 1.2])}
    ext["total_aoa_max"] = np.array([0.05, 0.2])  # batched: the extremes of all runs count
    mach, aoa = plausibility_messages(_fake_case({"Cmpa": table}, None), ext)
    assert "Cmpa: the total angle of attack reached 0.2 rad" in aoa
    assert "aoa = 0.1 rad, [2, 4] over Mach, is held" in aoa
    assert "reached 0.3 to 1.2" in mach and "the value at Mach 0.5, [1, 2], is held below" in mach
    inside = {**ext, "total_aoa_max": np.array([0.05, 0.1]), "mach_min": np.array([0.5, 1.0])}
    assert plausibility_messages(_fake_case({"Cmpa": table}, None), inside) == []


def test_cli_prints_the_warning_on_stderr(tmp_path, capsys):
    path = tmp_path / "cut.toml"
    path.write_text(CUT)
    assert main(["trajectory", str(path), "--json"]) == 0
    err = capsys.readouterr().err
    assert "jaxflight trajectory: warning: [aero] CD: the Mach number" in err
    assert err.count("[aero] CD") == 1


@pytest.mark.slow
def test_firing_table_aim_and_mc_warn():
    case = parse_case(CUT.replace("duration = 10.0", "duration = 40.0"), source="<cut>")
    _, messages = _plausibility(lambda: jf.firing_table(case, np.radians([5.0, 10.0])))
    assert len(messages) == 1 and "[aero] CD" in messages[0]
    _, messages = _plausibility(lambda: jf.aim(case, 3000.0))
    assert len(messages) == 1 and "[aero] CD" in messages[0]
    mc = parse_case(
        CUT.replace("duration = 10.0", "duration = 40.0")
        + '\n[dispersion]\nmuzzle_velocity = {dist = "uniform", low = 395.0, high = 405.0}\n',
        source="<cut mc>",
    )
    ds, messages = _plausibility(lambda: jf.run_ensemble(mc, n_samples=3, seed=1))
    assert len(messages) == 1 and "[aero] CD" in messages[0]
    # The per-sample extremes: the highest Mach is the muzzle Mach of each sample.
    np.testing.assert_allclose(ds["mach_max"].values, ds["muzzle_velocity"].values / A0, rtol=1e-5)
    assert f"to {float(ds['mach_max'].max()):.4g}," in messages[0]

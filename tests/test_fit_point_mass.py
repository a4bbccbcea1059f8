"""Fitting a trajectory model through the model contract: radar tracks of a point mass.

The synthetic radar track is made by an independent scipy integration written here from
the raw inputs of the shipped case `jaxflight/cases/point_mass_105mm.toml` (drag table,
vehicle, ISA 1976 written out in `tests/helpers.py`), with the drag table scaled by a
known factor and a launch state that differs from the case's.
"""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxflight as jf
from jaxflight._cli import main
from jaxflight._fit import data as fd
from jaxflight._fit.fitter import fit

from .helpers import G0, isa_troposphere

CASE_PATH = Path(jf.__file__).parent / "cases" / "point_mass_105mm.toml"
RAW = tomllib.loads(CASE_PATH.read_text())
MACH = np.array(RAW["aero"]["CD"]["mach"])
CD = np.array(RAW["aero"]["CD"]["values"])
DIAMETER, MASS = RAW["vehicle"]["diameter"], RAW["vehicle"]["mass"]
#: The truth: drag 6 % above the case's table, launch off the case's 493 m/s, 45°.
FACTOR, V0, ELEVATION = 1.06, 487.0, 0.77
#: Radar: 0.25 s to 8 s after launch every 0.25 s; σ 0.5 m on x, y, z and 0.1 m/s on speed.
TIMES = np.arange(1, 33) * 0.25
SIGMA = {"x": 0.5, "y": 0.5, "z": 0.5, "speed": 0.1}


def _radar_track(seed=0):
    area = np.pi * DIAMETER**2 / 4

    def rhs(t, y):
        rho, a = isa_troposphere(y[1])
        speed = np.linalg.norm(y[3:])
        cd = FACTOR * np.interp(speed / a, MACH, CD)
        acc = -rho * area / (2 * MASS) * cd * speed * y[3:]
        acc[1] -= G0
        return np.concatenate([y[3:], acc])

    y0 = [0, 0, 0, V0 * np.cos(ELEVATION), V0 * np.sin(ELEVATION), 0]
    sol = solve_ivp(rhs, (0, TIMES[-1]), y0, method="DOP853", rtol=1e-12, atol=1e-9, t_eval=TIMES)
    truth = {
        "x": sol.y[0],
        "y": sol.y[1],
        "z": sol.y[2],
        "speed": np.linalg.norm(sol.y[3:], axis=0),
    }
    rng = np.random.default_rng(seed)
    return {c: v + SIGMA[c] * rng.standard_normal(v.shape) for c, v in truth.items()}


@pytest.fixture(scope="module")
def case():
    return jf.load_case(CASE_PATH)


@pytest.fixture(scope="module")
def radar(case):
    return fd.from_arrays([TIMES], [_radar_track()], case=case, names=["radar"])


@pytest.mark.slow
def test_point_mass_drag_scale_from_radar_track(radar, tmp_path, capsys):
    """The drag-table scale and the launch state come back within 3 reported σ, and the
    σ are small enough that a 1 % wrong drag would be caught; `jaxflight fit` on the
    track written as CSV gives the same estimates."""
    res = fit(radar, free=("CD_factor",), sigma=SIGMA)
    print(res.summary())
    assert res.converged and res.sigma_basis == "given"
    assert res.initial_state_names == ("muzzle_velocity", "elevation")
    se = res.std_errors["CD_factor"]
    assert 0 < se < 0.0033, se
    assert abs(res.estimates["CD_factor"] - FACTOR) < 3 * se
    for j, true in enumerate((V0, ELEVATION)):
        z = (res.initial_states[0, j] - true) / res.initial_std_errors[0, j]
        assert abs(z) < 3, (j, res.initial_states[0], res.initial_std_errors[0])
    assert 0.5 < res.chi2_reduced < 1.6
    assert set(res.rms_channel) == {"x", "y", "z", "speed"}
    d = res.to_dict()
    assert set(d["initial_states"]["radar"]) == {"muzzle_velocity", "elevation"}

    path = tmp_path / "radar.csv"
    fd.write_csv(radar, path)
    assert path.read_text().splitlines()[0] == "flight,time[s],x[m],y[m],z[m],speed[m/s]"
    sig = ",".join(f"{c}={v}" for c, v in SIGMA.items())
    argv = ["fit", str(path), "--case", str(CASE_PATH), "--free", "CD_factor", "--sigma", sig]
    capsys.readouterr()
    assert main([*argv, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(got["estimates"]["CD_factor"], res.estimates["CD_factor"], rtol=1e-9)
    assert got["units"]["rms"] == {"x": "m", "y": "m", "z": "m", "speed": "m/s"}


def test_wrong_model_or_channel_is_refused(tmp_path, case, radar, table1_case):
    # A yaw–roll channel in a point-mass file names the point mass's channels.
    p = tmp_path / "radar.csv"
    p.write_text("time,x,alpha\n0.1,1.0,0.0\n0.2,2.0,0.0\n")
    with pytest.raises(fd.ObservationError, match=r"unknown column 'alpha'.*x, y, z, speed"):
        fd.read_csv(p, case)
    with pytest.raises(fd.ObservationError, match=r"unknown channel 'alpha'.*'point_mass'"):
        fd.from_arrays([TIMES], [{"alpha": TIMES * 0}], case=case)
    # Radar units in the header: km converts to m, deg is not a length.
    p.write_text("time[s],x[km],speed[m/s]\n0.1,0.05,480\n0.2,0.1,479\n")
    got = fd.read_csv(p, case)
    np.testing.assert_allclose(got.flights[0].values["x"], [50.0, 100.0])
    p.write_text("time,x[deg]\n0.1,1\n0.2,2\n")
    with pytest.raises(fd.ObservationError, match=r"unit 'deg' is not a unit of x \(m\)"):
        fd.read_csv(p, case)
    # Radar data fitted with a yaw–roll model (or yaw data with the point mass): the
    # channels are named before anything compiles.
    with pytest.raises(ValueError, match=r"observes 'x'.*'coupled'.*alpha, beta"):
        fit(radar, free=("CD_factor",), model="coupled")
    with pytest.raises(ValueError, match=r"no coefficient 'Cma'.*CD"):
        fit(radar, free=("Cma",))
    with pytest.raises(ValueError, match=r"Mach table.*CD_factor"):
        fit(radar, free=("CD",))
    # A model that declares no channels cannot be fitted, and says which can.
    with pytest.raises(ValueError, match=r"'six_dof' cannot be fitted.*point_mass"):
        fit(radar, free=("CD_factor",), model="six_dof")
    with pytest.raises(ValueError, match=r"`synthesize` makes yaw–roll range data"):
        jf.synthesize(case, flights=1, duration=1.0, stations=5)
    yaw = fd.from_arrays([TIMES], [{"alpha": TIMES * 0}], case=table1_case)
    with pytest.raises(ValueError, match=r"observes 'alpha'.*'point_mass'.*x, y, z, speed"):
        fit(yaw, free=("CD",), model="point_mass")


def test_every_fittable_model_declares_consistent_channels(case, table1_case):
    """Each model either declares no channels, or channels with units and a nuisance
    set whose initial state it can build (and read back); the yaw–roll family keeps its
    four channels."""
    assert fd.CHANNELS == ("alpha", "beta", "roll_angle", "roll_rate")
    fittable = {n for n, m in jf.MODELS.items() if m.observable_channels}
    assert {"coupled", "prescribed_roll", "induced_roll", "linear", "point_mass"} <= fittable
    for name in fittable:
        model = jf.MODELS[name]()
        for q in (*model.observable_channels.values(), *model.nuisance_parameters.values()):
            assert q.unit and q.doc
        assert model.fit_time_origin in ("first_observation", "launch")
        fit_case = case if name == "point_mass" else table1_case
        values = np.arange(1.0, len(model.nuisance_parameters) + 1) * 0.1
        initial = model.initial_from_nuisance(values, fit_case.initial)
        back = model.nuisance_from_initial(fit_case.config, initial)
        np.testing.assert_allclose(np.asarray(back), values, rtol=1e-12, atol=1e-15)


def test_point_mass_guesses_the_launch_from_the_early_track(case):
    """A vacuum track (x, y exactly quadratic in t) gives V₀ and θ₀ exactly; speed alone
    gives V₀ and keeps the case's elevation; no track keeps the case's launch."""
    model, t = jf.PointMass(), TIMES
    x, y = V0 * np.cos(ELEVATION) * t, V0 * np.sin(ELEVATION) * t - G0 * t**2 / 2
    got = model.guess_nuisance(case.config, case.initial, t, {"x": x, "y": y})
    np.testing.assert_allclose(got, [V0, ELEVATION], rtol=1e-9)
    speed = V0 - 3.0 * t + 0.1 * t**2
    got = model.guess_nuisance(case.config, case.initial, t, {"speed": speed})
    np.testing.assert_allclose(got, [V0, np.pi / 4], rtol=1e-9)
    got = model.guess_nuisance(case.config, case.initial, t, {"z": 0 * t})
    np.testing.assert_allclose(got, [493.0, np.pi / 4], rtol=1e-12)

"""Observation data: format, validation errors, CSV/netCDF round trips, synthetic data."""

import numpy as np
import pytest

import jaxflight as jf
from jaxflight._fit import data as fd
from jaxflight._fit.synth import station_times, synthesize

CSV_OK = """\
# simplest form: flight, time, alpha, beta, roll_angle (rad)
flight,time,alpha,beta,roll_angle
A,0.00,0.010,0.020,0.0
A,0.02,0.011,0.019,0.1
A,0.04,0.012,0.018,0.2
B,0.00,0.000,0.030,1.0
B,0.02,0.001,0.029,1.2
B,0.04,0.002,0.028,1.4
"""


def _write(tmp_path, text, name="obs.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_simplest_csv(tmp_path, table1_case):
    data = fd.read_csv(_write(tmp_path, CSV_OK), table1_case)
    assert data.names == ("A", "B")
    assert data.channels == ("alpha", "beta", "roll_angle")
    np.testing.assert_allclose(data.flights[1].values["roll_angle"], [1.0, 1.2, 1.4])
    assert data.case_of(data.flights[0]) is table1_case
    assert data.flights[0].sigma == {}


@pytest.mark.parametrize(
    "text, match",
    [
        (
            CSV_OK.replace("alpha,beta", "alpah,beta"),
            r"unknown column 'alpah'.*Did you mean 'alpha'",
        ),
        (CSV_OK.replace("flight,time", "flight,tim"), r"unknown column 'tim'.*Did you mean 'time'"),
        (CSV_OK.replace(",time,", ",stamp,"), r"unknown column 'stamp'"),
        ("flight,alpha\nA,0.1\nA,0.2\n", r"exactly one of the columns 'time'"),
        ("flight,time\nA,0.0\nA,0.1\n", r"no observation column"),
        (
            CSV_OK.replace("A,0.04,", "A,0.01,"),
            r"flight 'A'.*strictly increasing.*rows 5 \(e\.g\. 0\.02 then 0\.01\)",
        ),
        (
            CSV_OK.replace("B,0.02,0.001", "B,0.02,nan"),
            r"flight 'B'.*'alpha' is NaN or empty at rows 7",
        ),
        (
            CSV_OK.replace("B,0.02,0.001,0.029", "B,0.02,0.001,"),
            r"'beta' is NaN or empty at rows 7",
        ),
        (CSV_OK.replace("A,0.02,0.011", "A,0.02,x11"), r"row 4, column 'alpha': not a number"),
        (CSV_OK.replace("A,0.02,0.011,0.019,0.1", "A,0.02,0.011"), r"row 4 has 3 fields"),
        ("flight,time,alpha,sigma_beta\nA,0,0,1\nA,1,0,1\n", r"'sigma_beta' without the channel"),
    ],
)
def test_csv_errors_name_the_problem(tmp_path, table1_case, text, match):
    with pytest.raises(fd.ObservationError, match=match):
        fd.read_csv(_write(tmp_path, text), table1_case)


def test_nan_rows_can_be_masked_explicitly(tmp_path, table1_case):
    p = _write(tmp_path, CSV_OK.replace("B,0.02,0.001", "B,0.02,nan"))
    data = fd.read_csv(p, table1_case, missing="mask")
    v = data.flights[1].values["alpha"]
    assert np.isnan(v[1]) and np.isfinite(v[[0, 2]]).all()
    assert data.flights[1].num_observations == 8


def test_bad_sigma_and_missing_file(tmp_path, table1_case):
    p = _write(tmp_path, "time,alpha,sigma_alpha\n0,0.1,0.01\n1,0.2,-1\n")
    with pytest.raises(fd.ObservationError, match=r"sigma_alpha must be finite and > 0.*rows 3"):
        fd.read_csv(p, table1_case)
    with pytest.raises(fd.ObservationError, match="does not exist"):
        fd.read_observations(tmp_path / "nope.csv")
    with pytest.raises(fd.ObservationError, match="use a .csv or .nc"):
        fd.read_observations(tmp_path / "obs.txt")


def test_no_case_is_reported(tmp_path):
    data = fd.read_csv(_write(tmp_path, CSV_OK))
    with pytest.raises(fd.ObservationError, match="has no case"):
        data.case_of(data.flights[0])


def test_distance_column_converts_with_the_case_speed(tmp_path, table1_case):
    speed = float(table1_case.config.flight.speed)
    text = "distance,beta\n0,0.1\n10,0.2\n20,0.3\n"
    data = fd.read_csv(_write(tmp_path, text), table1_case)
    np.testing.assert_allclose(data.flights[0].time, np.array([0, 10, 20]) / speed, rtol=1e-12)
    with pytest.raises(fd.ObservationError, match="needs the case"):
        fd.read_csv(_write(tmp_path, text, "d2.csv"))


def test_per_flight_case_column(tmp_path, table1_case):
    from jaxflight._case import table1_text

    (tmp_path / "b.toml").write_text(table1_text().replace("Cl0 = 0.20", "Cl0 = 0.30"))
    text = "flight,case,time,beta\nA,,0,0.1\nA,,1,0.2\nB,b.toml,0,0.1\nB,b.toml,1,0.2\n"
    data = fd.read_csv(_write(tmp_path, text), table1_case)
    assert data.flights[0].case is None
    assert float(data.case_of(data.flights[1]).config.aero.Cl0) == 0.30


def _small_synthetic(case, **kw):
    # 81 stations over 2 s: the same compiled simulation as the fit tests' small data sets.
    return synthesize(case, flights=2, duration=2.0, stations=81, **kw)


def test_csv_and_netcdf_round_trip(tmp_path, table1_case):
    data = _small_synthetic(table1_case, channels=("alpha", "beta", "roll_angle", "roll_rate"))
    for name in ("obs.csv", "obs.nc"):
        path = tmp_path / name
        fd.write_observations(data, path)
        back = fd.read_observations(path, table1_case)
        assert back.names == data.names and back.channels == data.channels
        for f, g in zip(data.flights, back.flights):
            np.testing.assert_allclose(g.time, f.time, rtol=0, atol=1e-15)
            for c in f.values:
                np.testing.assert_allclose(g.values[c], f.values[c], rtol=0, atol=1e-15)
                np.testing.assert_allclose(g.sigma[c], f.sigma[c], rtol=0, atol=1e-15)
    # The netCDF file embeds the shared case.
    back = fd.read_netcdf(tmp_path / "obs.nc")
    assert back.case is not None
    assert float(back.case.config.aero.Cmgd2) == float(table1_case.config.aero.Cmgd2)


def test_station_times():
    np.testing.assert_allclose(station_times(1.0, stations=5), [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(station_times(0.1, spacing=0.02), [0, 0.02, 0.04, 0.06, 0.08, 0.1])
    with pytest.raises(ValueError, match="exactly one"):
        station_times(1.0)
    with pytest.raises(ValueError, match="integer >= 2"):
        station_times(1.0, stations=1)


def test_synthetic_data_is_the_model_plus_the_stated_noise(table1_case):
    clean = _small_synthetic(table1_case, noise={"alpha": 0, "beta": 0, "roll_angle": 0})
    sol = jf.simulate(
        jf.CoupledYawRoll(),
        table1_case.config,
        jf.DirectInitialState(
            **{k: clean.flights[0].truth[k] for k in ("xi", "xi_rate", "roll_angle", "roll_rate")}
        ),
        duration=2.0,
        ts=clean.flights[0].time,
        rtol=1e-10,
        atol=1e-12,
    )
    np.testing.assert_allclose(clean.flights[0].values["alpha"], np.asarray(sol.alpha), atol=1e-9)
    noisy = _small_synthetic(table1_case, outliers=0.1)
    f = noisy.flights[0]
    rows = f.truth["outlier_rows"]["beta"]
    assert rows.size == 8
    dev = (f.values["beta"] - f.truth["clean"]["beta"]) / f.sigma["beta"]
    assert np.all(np.abs(dev[rows]) >= 15)
    # Different noise seed, same flights.
    other = _small_synthetic(table1_case, noise_seed=7, outliers=0.1)
    np.testing.assert_allclose(
        other.flights[1].truth["clean"]["alpha"], noisy.flights[1].truth["clean"]["alpha"]
    )
    assert not np.allclose(other.flights[1].values["alpha"], noisy.flights[1].values["alpha"])


def test_masked_values_and_sigmas_enter_the_fit_problem(tmp_path, table1_case):
    from jaxflight._fit.problem import build_problem

    p = _write(
        tmp_path, CSV_OK.replace("B,0.02,0.001", "B,0.02,nan").replace("flight,time", "flight,time")
    )
    data = fd.read_csv(p, table1_case, missing="mask")
    problem, cases = build_problem(
        data,
        ("Cma",),
        table1_case.model(),
        sigma={"alpha": 0.01, "beta": 0.02},
        rtol=1e-8,
        atol=1e-10,
        max_steps=1000,
        aoa_limit=1.0,
    )
    obs = np.asarray(problem.observed)
    assert obs.shape == (2, len(fd.CHANNELS), 3)
    assert not obs[1, 0, 1] and obs[1, 0, [0, 2]].all()  # the NaN alpha of flight B
    assert not obs[:, fd.CHANNELS.index("roll_rate")].any()  # channel not observed
    inv = np.asarray(problem.inv_sigma)
    np.testing.assert_allclose(inv[0, 0], 100.0)
    np.testing.assert_allclose(inv[0, 1], 50.0)
    assert not np.asarray(problem.has_sigma)[:, 2].any()  # roll_angle: sigma to be estimated
    np.testing.assert_allclose(np.asarray(problem.times)[1], [0.0, 0.02, 0.04])
    with pytest.raises(ValueError, match="unknown channel 'alfa'"):
        build_problem(
            data,
            ("Cma",),
            table1_case.model(),
            sigma={"alfa": 0.01},
            rtol=1e-8,
            atol=1e-10,
            max_steps=1000,
            aoa_limit=1.0,
        )

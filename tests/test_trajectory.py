"""Firing tables, aiming and the trajectory CLIs against closed forms (vacuum), single runs
and central differences.

The default tests fly a vacuum point mass: range V²sin 2θ/g, time of flight 2V sin θ/g,
summit (V sin θ)²/2g, impact at the launch speed and angle, and the aiming elevation
½ asin(Rg/V²) (low) or its complement (high), written here from the raw inputs. The
firing-table test uses the same 24-elevation grid as `aim`'s scan, so they share one
compilation.
"""

import csv
import json

import numpy as np
import pytest

import jaxflight as jf
from jaxflight._cli import main

G0 = 9.80665
V0 = 200.0
SCAN = np.radians(np.linspace(1.0, 88.0, 24))  # `aim`'s default scan
VACUUM = f"""
[vehicle]
diameter = 0.1
mass = 10.0
Ix = 0.02
Iy = 0.2

[launch]
muzzle_velocity = {V0}
elevation_mil = 800.0

[aero]
CD = 0.0

[run]
model = "point_mass"
duration = 40.7        # s: every shot lands except the one at 88 deg (40.76 s)
save_interval = 0.1
"""


@pytest.fixture(scope="module")
def vacuum_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cases") / "vacuum.toml"
    path.write_text(VACUUM)
    return path


@pytest.fixture(scope="module")
def vacuum(vacuum_file):
    return jf.load_case(vacuum_file)


@pytest.fixture(scope="module")
def vacuum_table(vacuum):
    return jf.firing_table(vacuum, SCAN)


def test_firing_table_vacuum_closed_form(vacuum_table):
    t = vacuum_table
    tof = 2 * V0 * np.sin(SCAN) / G0
    landed = tof < 40.7
    assert landed.sum() == len(SCAN) - 1
    res = np.asarray(t.result)
    assert (res[landed] == jf.RESULTS.code("successful")).all()
    # A shot still in the air at `duration` is flagged, not truncated silently.
    assert (res[~landed] == jf.RESULTS.code("max_duration")).all()
    np.testing.assert_allclose(
        np.asarray(t.range)[landed], (V0**2 * np.sin(2 * SCAN) / G0)[landed], rtol=1e-9
    )
    np.testing.assert_allclose(np.asarray(t.time_of_flight)[landed], tof[landed], rtol=1e-9)
    summit = (V0 * np.sin(SCAN)) ** 2 / (2 * G0)
    np.testing.assert_allclose(np.asarray(t.max_height), summit, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(t.impact_speed)[landed], V0, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(t.impact_angle)[landed], SCAN[landed], rtol=1e-8)
    assert np.all(np.asarray(t.drift) == 0.0)


def test_aim_vacuum_closed_form(vacuum):
    target = 2500.0
    low = 0.5 * np.arcsin(target * G0 / V0**2)
    for high, exact in ((False, low), (True, np.pi / 2 - low)):
        sol = jf.aim(vacuum, target, high_angle=high, tolerance=1e-6)
        assert sol.branch == ("high" if high else "low")
        np.testing.assert_allclose(sol.elevation, exact, rtol=1e-9)
        np.testing.assert_allclose(sol.range, target, atol=1e-6)
        # The exact derivative Newton used: dR/dθ = 2V² cos 2θ / g.
        np.testing.assert_allclose(sol.range_slope, 2 * V0**2 * np.cos(2 * exact) / G0, rtol=1e-7)
        np.testing.assert_allclose(sol.elevation_mil, exact * 3200 / np.pi, rtol=1e-12)
        assert sol.drift == 0.0 and sol.deflection_correction == 0.0
    np.testing.assert_allclose(sol.max_range, V0**2 / G0, rtol=1e-3)
    with pytest.raises(ValueError, match="beyond the maximum range"):
        jf.aim(vacuum, 1.01 * V0**2 / G0)
    with pytest.raises(ValueError, match="positive"):
        jf.aim(vacuum, -5.0)


def test_bad_elevations_rejected_before_compiling(vacuum):
    for bad in (np.pi / 2, -2.0, np.nan):
        with pytest.raises(ValueError, match="outside"):
            jf.firing_table(vacuum, [0.3, bad])
    with pytest.raises(ValueError, match="unknown run setting"):
        jf.firing_table(vacuum, [0.3], rtool=1e-6)


def test_firing_table_cli_csv(vacuum_file, tmp_path, capsys):
    out = tmp_path / "table.csv"
    mils = ",".join(repr(float(m)) for m in SCAN * 3200 / np.pi)
    # The 88 deg shot does not land within the case's duration: exit status 3, flagged.
    assert (
        main(["firing-table", str(vacuum_file), "--elevations-mil", mils, "--out", str(out)]) == 3
    )
    assert "did not land" in capsys.readouterr().err
    with out.open() as f:
        rows = list(csv.reader(f))
    head = rows[0]
    assert head[:3] == ["elevation[rad]", "elevation_mil[mil]", "range[m]"]
    assert "time_of_flight[s]" in head and "drift[m]" in head and "impact_angle[rad]" in head
    body = rows[1:]
    assert len(body) == len(SCAN)
    assert body[-1][head.index("result[1]")] == "max_duration"
    e = np.array([float(r[0]) for r in body[:-1]])
    rng = np.array([float(r[2]) for r in body[:-1]])
    np.testing.assert_allclose(rng, V0**2 * np.sin(2 * e) / G0, rtol=1e-9)
    # Elevations outside (-1600, 1600) mil are a clear error before anything runs.
    assert main(["firing-table", str(vacuum_file), "--elevations-mil", "100:1600:500"]) == 2
    assert "outside" in capsys.readouterr().err


@pytest.mark.slow
def test_aim_cli(vacuum_file, capsys):
    assert main(["aim", str(vacuum_file), "--range", "2500", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    # The CLI's default stop: range within 0.05 m, i.e. θ within 0.05/(dR/dθ) ≈ 8e-6 rad.
    assert abs(info["range"] - 2500.0) <= 0.05
    np.testing.assert_allclose(info["elevation"], 0.5 * np.arcsin(2500 * G0 / V0**2), atol=1e-5)
    assert info["units"]["elevation_mil"] == "mil" and info["units"]["drift"] == "m"
    assert main(["aim", str(vacuum_file), "--range", "1e5"]) == 2
    assert "beyond the maximum range" in capsys.readouterr().err


def test_trajectory_cli(vacuum_file, tmp_path, capsys):
    out, plot = tmp_path / "run.csv", tmp_path / "run.png"
    assert (
        main(["trajectory", str(vacuum_file), "--json", "--out", str(out), "--plot", str(plot)])
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    e = np.pi / 4
    assert info["result"] == "successful"
    np.testing.assert_allclose(info["range"], V0**2 / G0, rtol=1e-9)
    np.testing.assert_allclose(info["time_of_flight"], 2 * V0 * np.sin(e) / G0, rtol=1e-9)
    np.testing.assert_allclose(info["max_height"], (V0 * np.sin(e)) ** 2 / (2 * G0), rtol=1e-9)
    np.testing.assert_allclose(info["impact_angle"], e, rtol=1e-8)
    assert info["max_total_aoa_deg"] is None  # a point mass has no yaw
    assert info["units"]["range"] == "m" and info["units"]["impact_angle"] == "rad"
    with out.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time[s]", "x[m]", "y[m]", "z[m]", "speed[m/s]", "mach[1]"]
    t, x, y = (np.array([float(r[i]) for r in rows[1:]]) for i in range(3))
    np.testing.assert_allclose(y, V0 * np.sin(e) * t - G0 * t**2 / 2, atol=1e-7)
    np.testing.assert_allclose(x, V0 * np.cos(e) * t, rtol=1e-10)
    assert plot.stat().st_size > 1000


def test_trajectory_cli_max_duration(tmp_path, capsys):
    # Same save-grid length as the vacuum case (408 points): the run ends in the air.
    text = VACUUM.replace("duration = 40.7", "duration = 10.0").replace(
        "save_interval = 0.1", f"save_interval = {10.0 / 407!r}"
    )
    path = tmp_path / "short.toml"
    path.write_text(text)
    assert main(["trajectory", str(path), "--json"]) == 3
    captured = capsys.readouterr()
    assert json.loads(captured.out)["result"] == "max_duration"
    assert "not at impact" in captured.err


def test_trajectory_cli_rejects_yaw_roll_case(capsys):
    assert main(["trajectory", "table1"]) == 2
    assert "[launch]" in capsys.readouterr().err


@pytest.mark.slow
def test_firing_table_with_drag_matches_single_runs():
    """McCoy's 105 mm point mass: each row of the batched table is that shot's own run
    (at tight tolerances: at rtol 1e-8 the batched and the single program round
    differently and can accept different steps, which moves the result by ~1e-6)."""
    import equinox as eqx

    case = jf.load_case("point_mass_105mm")
    e = np.radians([20.0, 45.0, 65.0])
    tight = dict(rtol=1e-12, atol=1e-12)
    table = jf.firing_table(case, e, **tight)
    ts = np.linspace(0, case.run.duration, 201)
    for i, el in enumerate(e):
        shot = eqx.tree_at(lambda s: s.elevation, case.initial, float(el))
        one = jf.simulate(
            case.model(), case.config, shot, duration=case.run.duration, ts=ts, **tight
        )
        for key in ("range", "time_of_flight", "max_height", "impact_speed", "impact_angle"):
            np.testing.assert_allclose(
                float(getattr(table, key)[i]), float(getattr(one, key)), rtol=1e-9
            )


def test_firing_table_parts_on_threads_change_nothing():
    """The shots dealt into one part per thread (padded when the count does not divide)
    give bitwise the table of one program holding every shot, in the caller's order."""
    case = jf.load_case("point_mass_105mm")
    e = np.radians([20.0, 65.0, 45.0, 5.0, 30.0])  # unsorted, 5 = 2 + 2 + padding
    one = jf.firing_table(case, e, threads=1)
    for threads in (2, 3, 8):
        dealt = jf.firing_table(case, e, threads=threads)
        for key in ("elevation", "range", "drift", "time_of_flight", "max_height", "result"):
            np.testing.assert_array_equal(np.asarray(getattr(dealt, key)), getattr(one, key))
    assert len(set(np.round(np.asarray(one.range), 3))) == 5  # every row its own shot
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            jf.firing_table(case, e, threads=bad)


# --- 6-DOF ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def m1():
    return jf.load_case("m1_105mm")


@pytest.mark.slow
def test_six_dof_firing_table_drift_sides(m1):
    """Right-hand twist drifts right, left-hand left (mirror images), in one batch each."""
    import dataclasses

    import equinox as eqx

    e = np.radians([30.0, 45.0])
    right = jf.firing_table(m1, e)
    left_case = dataclasses.replace(m1, initial=eqx.tree_at(lambda s: s.twist, m1.initial, -18.0))
    left = jf.firing_table(left_case, e)
    assert (np.asarray(right.result) == jf.RESULTS.code("successful")).all()
    assert (np.asarray(right.drift) > 50.0).all() and (np.asarray(left.drift) < -50.0).all()
    np.testing.assert_allclose(np.asarray(left.drift), -np.asarray(right.drift), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(left.range), np.asarray(right.range), rtol=1e-9)
    # McCoy Ex. 9.2, charge 7 at 45 deg: about 11 500 m.
    np.testing.assert_allclose(float(right.range[1]), 11500.0, rtol=0.03)


@pytest.mark.slow
def test_six_dof_aim_slope_and_drift_correction(m1):
    """`aim` on the 6-DOF (the case's Dopri8 at rtol 1e-8): the shot lands on the target
    and a right-drifting shell is aimed left. Its exact ∂range/∂θ, the derivative of the
    discrete solution, is that of the converged solution (a central difference at rtol
    1e-11) to 1e-5 at rtol 1e-10 (measured 3.6e-7; 8.6e-6 when a clipped table weight
    halved the derivative on a knot) and to 1e-4 at the case's 1e-8, enough for Newton
    (measured 0.7e-5, 1.3e-5 and 4.0e-5 for table lookups whose values differ only in the
    last bits: the discretisation's floor, not the derivative's). (A difference at the
    case's own tolerance measures the range's jitter between neighbouring step sequences,
    ~1e-4 m over 2h = 2e-5 rad: 5e-5 relative, not the derivative.)"""
    sol = jf.aim(m1, 9000.0)
    assert abs(sol.range - 9000.0) <= 0.05
    h = 1e-5
    pair = jf.firing_table(m1, [sol.elevation - h, sol.elevation + h], rtol=1e-11, atol=1e-11)
    fd = float(pair.range[1] - pair.range[0]) / (2 * h)
    np.testing.assert_allclose(sol.range_slope, fd, rtol=1e-4)
    fine = jf.aim(m1, 9000.0, rtol=1e-10, atol=1e-10)
    pair = jf.firing_table(m1, [fine.elevation - h, fine.elevation + h], rtol=1e-11, atol=1e-11)
    fd = float(pair.range[1] - pair.range[0]) / (2 * h)
    np.testing.assert_allclose(fine.range_slope, fd, rtol=1e-5)
    assert sol.drift > 0 and sol.deflection_correction_mil < 0
    np.testing.assert_allclose(sol.deflection_correction, -np.arctan2(sol.drift, sol.range))

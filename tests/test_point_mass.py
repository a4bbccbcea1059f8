"""The 3-DOF point-mass trajectory model against closed forms, scipy and finite differences.

Every run uses the drag table and save grid of the shipped case
`jaxflight/cases/point_mass_105mm.toml`, so that all forward runs share one compilation
(vacuum: the same table with zero values).
"""

import contextlib
import io
import json
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxflight as jf
from jaxflight._cli import main

from .helpers import G0, isa_troposphere

CASE = Path(jf.__file__).parent / "cases" / "point_mass_105mm.toml"
RAW = tomllib.loads(CASE.read_text())
MACH = np.array(RAW["aero"]["CD"]["mach"])
CD = np.array(RAW["aero"]["CD"]["values"])
DIAMETER, MASS = RAW["vehicle"]["diameter"], RAW["vehicle"]["mass"]
V0 = RAW["launch"]["muzzle_velocity"]
ELEVATION = RAW["launch"]["elevation_mil"] * 2 * np.pi / 6400
DURATION = RAW["run"]["duration"]
TS = np.linspace(0.0, DURATION, int(round(DURATION / RAW["run"]["save_interval"])) + 1)
TIGHT = dict(rtol=1e-12, atol=1e-12)


def _run(v0=V0, elevation=ELEVATION, cd=CD, wind=(0.0, 0.0, 0.0), duration=DURATION, **kw):
    vehicle = jf.Vehicle(diameter=DIAMETER, mass=MASS, Ix=0.02326, Iy=0.23118)
    config = jf.PointMassConfiguration(
        vehicle=vehicle, drag=jf.MachTable(MACH, cd), wind=jnp.asarray(wind, dtype=float)
    )
    launch = jf.LaunchState(muzzle_velocity=v0, elevation=elevation)
    ts = jnp.asarray(TS) * (duration / DURATION)
    kw = kw or TIGHT
    return jf.simulate(jf.PointMass(), config, launch, duration=duration, ts=ts, **kw)


def _scipy_reference(wind):
    area = np.pi * DIAMETER**2 / 4
    w = np.asarray(wind)

    def rhs(t, y):
        rho, a = isa_troposphere(y[1])
        air = y[3:] - w
        speed = np.linalg.norm(air)
        acc = -rho * area / (2 * MASS) * np.interp(speed / a, MACH, CD) * speed * air
        acc[1] -= G0
        return np.concatenate([y[3:], acc])

    def ground(t, y):
        return y[1] if t > 1.0 else 1.0

    ground.terminal, ground.direction = True, -1

    def apex(t, y):
        return y[4]

    y0 = [0, 0, 0, V0 * np.cos(ELEVATION), V0 * np.sin(ELEVATION), 0]
    sol = solve_ivp(
        rhs, (0, DURATION), y0, method="DOP853", rtol=1e-13, atol=1e-10, events=(ground, apex)
    )
    t_hit, y_hit = sol.t_events[0][0], sol.y_events[0][0]
    return {
        "range": y_hit[0],
        "drift": y_hit[2],
        "time_of_flight": t_hit,
        "max_height": sol.y_events[1][0][1],
        "impact_speed": np.linalg.norm(y_hit[3:]),
    }


@pytest.mark.slow
def test_vacuum_parabola():
    sol = _run(cd=np.zeros_like(CD))
    assert int(sol.result) == jf.RESULTS.successful
    vy = V0 * np.sin(ELEVATION)
    np.testing.assert_allclose(float(sol.range), V0**2 * np.sin(2 * ELEVATION) / G0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.time_of_flight), 2 * vy / G0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.max_height), vy**2 / (2 * G0), rtol=1e-9)
    np.testing.assert_allclose(float(sol.impact_speed), V0, rtol=1e-9)
    np.testing.assert_allclose(float(sol.impact_angle), ELEVATION, rtol=1e-9)
    # Past the impact the histories hold the impact state.
    assert not bool(np.all(sol.valid))
    np.testing.assert_allclose(np.asarray(sol.position[-1]), np.asarray(sol.stop_state[:3]))


@pytest.mark.parametrize("wind", [(0.0, 0.0, 0.0), (-6.0, 0.0, 4.0)])
def test_drag_against_scipy(wind):
    sol = _run(wind=wind)
    ref = _scipy_reference(wind)
    assert int(sol.result) == jf.RESULTS.successful
    for key in ("range", "time_of_flight", "max_height", "impact_speed"):
        np.testing.assert_allclose(float(getattr(sol, key)), ref[key], rtol=1e-8, err_msg=key)
    np.testing.assert_allclose(float(sol.drift), ref["drift"], rtol=1e-8, atol=1e-8)
    if wind[2] != 0.0:
        assert float(sol.drift) > 1.0  # a wind from the left carries the shell right


def test_not_landed_is_reported():
    sol = _run(duration=20.0)
    assert int(sol.result) == jf.RESULTS.max_duration
    assert float(sol.stop_time) == pytest.approx(20.0)
    assert float(sol.stop_state[1]) > 0.0


@pytest.mark.slow
def test_range_gradients_match_central_differences():
    # Fixed steps (0.01 s, 5200 Tsit5 steps): reverse mode differentiates the discrete
    # solution with its steps frozen, and a table value's sensitivity is a hat function of
    # Mach that the adaptive controller (which sees only the state's error) does not
    # resolve: with adaptive rtol = 1e-12 the C_D-node gradient is off by up to 4e-3
    # relative, with these fixed steps by < 1e-7. The drag law is linear in Mach on the
    # shipped table's nodes, so the range is smooth in the muzzle velocity.
    index = 8  # Mach 1.35: the shell passes it on the way down from Mach 1.45
    fixed = dict(step_size=0.01)

    def range_of(v0, cd):
        return _run(v0=v0, cd=cd, **fixed).range

    cd = jnp.asarray(0.40 - 0.08 * MACH)
    g_v, g_cd = jax.grad(range_of, argnums=(0, 1))(jnp.asarray(V0), cd)
    h = 1e-2
    fd_v = (float(range_of(V0 + h, cd)) - float(range_of(V0 - h, cd))) / (2 * h)
    e = jnp.zeros_like(cd).at[index].set(1e-4)
    fd_cd = (float(range_of(V0, cd + e)) - float(range_of(V0, cd - e))) / 2e-4
    np.testing.assert_allclose(float(g_v), fd_v, rtol=1e-6)
    np.testing.assert_allclose(float(g_cd[index]), fd_cd, rtol=1e-6)
    assert float(g_v) > 0 and float(g_cd[index]) < 0


def test_cli_simulate_point_mass_case(tmp_path):
    buf = io.StringIO()
    out, plot = tmp_path / "shot.csv", tmp_path / "shot.png"
    with contextlib.redirect_stdout(buf):
        code = main(["simulate", str(CASE), "--json", "--out", str(out), "--plot", str(plot)])
    info = json.loads(buf.getvalue())
    # --out and --plot go through the trajectory writers: units in the header, the save
    # points up to the impact.
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert out.read_text().splitlines()[0].startswith("time[s],x[m],y[m],z[m],speed[m/s]")
    assert plot.stat().st_size > 0
    assert info["range"] - 50.0 < rows["xm"][-1] <= info["range"] and rows["ym"][-1] >= 0.0
    assert code == 0 and info["result"] == "successful" and info["model"] == "point_mass"
    keys = ("range", "time_of_flight", "max_height", "impact_speed", "impact_angle")
    case = jf.load_case(CASE)
    sol = case.simulate()
    for key in keys:
        assert info[key] == pytest.approx(float(getattr(sol, key)), rel=1e-12)
    # McCoy Ex. 9.2's 6-DOF of this shot: about 11 500 m, > 52.5 s, summit 3460 m.
    assert info["range"] == pytest.approx(11500.0, rel=0.03)
    assert info["max_height"] == pytest.approx(3460.0, rel=0.03)


def _parse(**changes):
    data = tomllib.loads(CASE.read_text())
    for table, values in changes.items():
        data.setdefault(table, {}).update(values)
    return jf.parse_case(data)


def test_launch_table():
    case = _parse()
    assert isinstance(case.model(), jf.PointMass)
    assert float(case.initial.elevation) == pytest.approx(np.pi / 4, rel=1e-15)
    with pytest.raises(jf.CaseError, match="elevation"):
        _parse(launch={"elevation": 0.5})  # both elevation and elevation_mil
    with pytest.raises(jf.CaseError, match="elevation"):
        _parse(launch={"elevation_mil": 1700.0})  # beyond 90 deg
    with pytest.raises(jf.CaseError, match=r"\[run\] model"):
        _parse(run={"model": "coupled"})
    with pytest.raises(jf.CaseError, match=r"\[aero\] Cma"):
        _parse(aero={"Cma": 2.0})
    with pytest.raises(jf.CaseError, match="wind"):
        _parse(launch={"wind": [1.0, 2.0]})


@pytest.mark.slow
def test_vmap_over_launch_matches_a_loop_and_elevation_gradient():
    v0 = jnp.array([450.0, 493.0, 520.0])
    elev = jnp.array([0.5, ELEVATION, 1.0])
    batched = jax.vmap(lambda v, e: _run(v0=v, elevation=e).range)(v0, elev)
    looped = [float(_run(v0=float(v), elevation=float(e)).range) for v, e in zip(v0, elev)]
    # Batched, the impact root-find iterates until every sample has converged (to 1e-10
    # relative in time), so the samples agree with single runs to that tolerance.
    np.testing.assert_allclose(np.asarray(batched), looped, rtol=1e-9)
    # Gradient in elevation, on fixed steps and a kink-free drag law (see above).
    fixed = dict(step_size=0.01, cd=jnp.asarray(0.40 - 0.08 * MACH))
    g = jax.grad(lambda e: _run(elevation=e, **fixed).range)(jnp.asarray(0.6))
    h = 1e-5
    up, down = _run(elevation=0.6 + h, **fixed).range, _run(elevation=0.6 - h, **fixed).range
    np.testing.assert_allclose(float(g), (float(up) - float(down)) / (2 * h), rtol=1e-6)

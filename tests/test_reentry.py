"""Re-entry roll dynamics (Nayfeh's multiple-scales note): the `reentry` model against
independent scipy references written here from the raw SI numbers of the case file, and
the multiple-scales solution (eqs. 8–22) against the model.

Every run uses the same save-grid length and tolerances, so that one compilation of the
model and one of the slow flow serve the whole module.
"""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxflight as jf
from jaxflight._cli import main

CASE = Path(jf.__file__).parent / "cases" / "reentry_fig1.toml"
RAW = tomllib.loads(CASE.read_text())
N = 801
RTOL, ATOL = 1e-11, 1e-13


def _slope(x, y):
    return np.polyfit(np.log(x), np.log(y), 1)[0]


@pytest.fixture(scope="module")
def case():
    return jf.load_case(CASE)


def _run(config, initial, duration):
    ts = np.linspace(0.0, duration, N)
    sol = jf.simulate(jf.Reentry(), config, initial, duration=duration, ts=ts, rtol=RTOL, atol=ATOL)
    assert int(sol.result) == jf.RESULTS.code("successful")
    return ts, sol


def _raw():
    v, e, a = RAW["vehicle"], RAW["entry"], RAW["aero"]
    d = v["diameter"]
    return dict(
        d=d, A=np.pi * d**2 / 4, m=v["mass"], Ix=v["Ix"], I=v["Iy"], c=v["cg_offset"],
        rho_s=e["sea_level_density"], H=e["scale_height"], theta=e["path_angle"],
        CD=a["CD"], CNa=a["CNa"], Cma=a["Cma"], Cmq=a["Cmq"], Cmpa=a["Cmpa"], Clp=a["Clp"],
        Cl0=a["Cl0"], bt=a["trim"][0], at=a["trim"][1],
    )  # fmt: skip


def _eqs_1_3(t, y, r):
    """The note's eqs. (1)–(3), written out in SI from the raw case numbers."""
    u, h, p, phi, b, al, db, dal = y
    delta, dd = b + 1j * al, db + 1j * dal
    V = u * np.sqrt(1 + abs(delta) ** 2)
    qbar = 0.5 * r["rho_s"] * np.exp(-h / r["H"]) * V**2
    A, d, m, I, Ix = r["A"], r["d"], r["m"], r["I"], r["Ix"]
    g = 1 - Ix / I
    Q = qbar * A * r["CNa"] / (m * V)
    D = qbar * A * d**2 * r["Cmq"] / (I * V)
    M = qbar * A * d**2 * r["Cmpa"] / (I * V)
    gpc2 = -qbar * A * d * r["Cma"] / I
    drag = qbar * A * r["CD"] / m
    Om = -1j * (dd + (1j * p + Q - drag / u) * delta)
    du = -drag - u * (Om.conjugate() * delta).imag
    dp = qbar * A * d * (r["Cl0"] + r["CNa"] * al * r["c"] / d + r["Clp"] * p * d / V) / Ix
    ddd = -(1j * p * (1 + g) + du / u + Q - D) * dd
    ddd -= (1j * dp + g * (gpc2 / g - p**2) + 1j * p * (g * du / u - D - M + g * Q)) * delta
    ddd += gpc2 * (r["bt"] + 1j * r["at"])
    return [du, -V * np.sin(r["theta"]), dp, p, dd.real, dd.imag, ddd.real, ddd.imag]


def test_model_is_eqs_1_to_3(case):
    # All terms active: Magnus, roll torque, both trims, an initial yaw and yaw rate.
    r = _raw() | {"Cmpa": 0.5, "Cl0": 2e-4, "bt": 1e-3}
    a = case.config.aero
    config = jf.ReentryConfiguration(
        vehicle=case.config.vehicle,
        aero=jf.ReentryAerodynamics(
            CD=a.CD, CNa=a.CNa, Cma=a.Cma, Cmq=a.Cmq, Cmpa=0.5, Clp=a.Clp, Cl0=2e-4,
            trim=(1e-3, a.trim[1]),
        ),
        entry=case.config.entry,
        cg_offset=case.config.cg_offset,
    )  # fmt: skip
    init = jf.ReentryInitialState(roll_rate=3.0, xi=0.01 + 0.02j, xi_rate=0.1 - 0.2j)
    ts, sol = _run(config, init, 3.0)
    y0 = [RAW["entry"]["speed"], RAW["entry"]["altitude"], 3.0, 0.0, 0.01, 0.02, 0.1, -0.2]
    ref = solve_ivp(
        _eqs_1_3, (0, 3.0), y0, t_eval=ts, args=(r,), method="DOP853", rtol=1e-11, atol=1e-12
    )
    state = np.asarray(sol.state)
    np.testing.assert_allclose(state[:, 2], ref.y[2], rtol=1e-7)
    np.testing.assert_allclose(state[:, 0], ref.y[0], rtol=1e-9)
    np.testing.assert_allclose(state[:, 1], ref.y[1], rtol=1e-9)
    np.testing.assert_allclose(state[:, 4:6], ref.y[4:6].T, atol=1e-8)
    # The reference can tell a 1 % change of the c.g. offset apart.
    r_bad = r | {"c": 1.01 * r["c"]}
    bad = solve_ivp(
        _eqs_1_3, (0, 3.0), y0, t_eval=ts, args=(r_bad,), method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert np.max(np.abs(bad.y[2] - state[:, 2])) > 100 * np.max(np.abs(ref.y[2] - state[:, 2]))


def _body_axis_6dof(t, y, r):
    """A rigid-body 6-DOF in body axes about the c.g. (gravity off): velocity (u, v, w),
    rates (p, q, r), attitude quaternion body → (north, east, down), altitude. The c.g.
    lies c along body +y, so the aerodynamic force (acting on the axis) also gives the
    moment (−c Z, 0, c X); inertia diag(I_x, I, I) about the c.g."""
    u, v, w, p, q, rr, q0, q1, q2, q3, h = y
    V = np.sqrt(u * u + v * v + w * w)
    qbar = 0.5 * r["rho_s"] * np.exp(-h / r["H"]) * V**2
    A, d, m, I, Ix, c = r["A"], r["d"], r["m"], r["I"], r["Ix"], r["c"]
    X = -qbar * A * r["CD"]
    Y = -qbar * A * r["CNa"] * v / V
    Z = -qbar * A * r["CNa"] * w / V
    alpha, beta = w / u, v / u
    L = qbar * A * d * (r["Cl0"] + r["Clp"] * p * d / V) - c * Z
    My = qbar * A * d * (r["Cma"] * (alpha - r["at"]) + r["Cmq"] * q * d / V)
    Nz = qbar * A * d * (-r["Cma"] * (beta - r["bt"]) + r["Cmq"] * rr * d / V) + c * X
    du = X / m - (q * w - rr * v)
    dv = Y / m - (rr * u - p * w)
    dw = Z / m - (p * v - q * u)
    dp = L / Ix
    dq = (My - (Ix - I) * rr * p) / I
    dr = (Nz - (I - Ix) * p * q) / I
    dq0 = 0.5 * (-p * q1 - q * q2 - rr * q3)
    dq1 = 0.5 * (p * q0 + rr * q2 - q * q3)
    dq2 = 0.5 * (q * q0 - rr * q1 + p * q3)
    dq3 = 0.5 * (rr * q0 + q * q1 - p * q2)
    down = (
        2 * (q1 * q3 - q0 * q2) * u + 2 * (q2 * q3 + q0 * q1) * v
        + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * w
    )  # fmt: skip
    return [du, dv, dw, dp, dq, dr, dq0, dq1, dq2, dq3, -down]


def test_against_a_body_axis_6dof_over_the_entry(case):
    """The note's comparison: a 6-DOF with the same inputs, gravity off. Roll rate within
    1 % over the whole entry (α stays below 5°)."""
    r = _raw()
    alpha0 = r["at"] + 0.01
    init = jf.ReentryInitialState(roll_rate=2.0, xi=1j * alpha0)
    duration = 23.0  # s; the ground is reached at ≈ 23.7 s
    ts, sol = _run(case.config, init, duration)
    u0 = RAW["entry"]["speed"]
    # δ̇(0) = 0 fixes the initial rates through Ω = q + ir = −i[δ̇ + (ip + Q + u̇/u)δ].
    y0 = _eqs_1_3(0.0, [u0, RAW["entry"]["altitude"], 2.0, 0, 0, alpha0, 0, 0], r)
    qbar = 0.5 * r["rho_s"] * np.exp(-RAW["entry"]["altitude"] / r["H"]) * u0**2
    V0 = u0 * np.sqrt(1 + alpha0**2)
    Q = qbar * r["A"] * r["CNa"] / (r["m"] * V0)
    om = -1j * (1j * 2.0 + Q - qbar * r["A"] * r["CD"] / (r["m"] * u0)) * 1j * alpha0
    pitch = -r["theta"] + np.arctan(alpha0)
    y0 = [u0, 0.0, u0 * alpha0, 2.0, om.real, om.imag]
    y0 += [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0, RAW["entry"]["altitude"]]
    ref = solve_ivp(
        _body_axis_6dof,
        (0, duration),
        y0,
        t_eval=ts,
        args=(r,),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
    )
    p_ref = ref.y[3]
    aoa_ref = np.hypot(ref.y[1], ref.y[2]) / ref.y[0]
    assert np.max(aoa_ref) < np.radians(5.0)
    p = np.asarray(sol.roll_rate)
    err = np.max(np.abs(p - p_ref) / np.abs(p_ref))
    assert err < 0.01, err
    assert np.ptp(p_ref) > 10.0  # the roll rate changes by > 10 rad/s: a real check
    # The altitude follows the straight path to 0.1 % of the drop.
    drop = RAW["entry"]["altitude"] - ref.y[10][-1]
    assert abs(float(sol.altitude[-1]) - ref.y[10][-1]) < 1e-3 * drop


def test_fig1_roll_rate_from_multiple_scales(case):
    """Eqs. (9)–(12) against the integrated model over the whole entry of the Fig. 1
    case: the roll rate rises from 2 to ≈ 14.8 rad/s and falls to ≈ 9 rad/s; the
    multiple-scales roll rate is within 5e-3 rad/s (measured 1.8e-3) of it."""
    duration = 23.5
    ts, sol = _run(case.config, case.initial, duration)
    ms = jf.reentry_multiple_scales(case.config, case.initial, ts)
    assert bool(np.all(ms.valid)) and not np.isfinite(float(ms.resonance_time))
    p = np.asarray(sol.roll_rate)
    err = np.max(np.abs(p - np.asarray(ms.roll_rate)))
    assert np.ptp(p) > 12.0
    assert err < 5e-3, err
    np.testing.assert_allclose(np.asarray(ms.speed), np.asarray(sol.axial_speed), rtol=1e-3)
    np.testing.assert_allclose(np.asarray(ms.altitude), np.asarray(sol.altitude), atol=2.0)
    # Eq. (9) as corrected, written out from the raw numbers, is the slope of p₀.
    r = _raw()
    rho = r["rho_s"] * np.exp(-np.asarray(ms.altitude) / r["H"])
    u, k2 = np.asarray(ms.speed), np.asarray(ms.k) ** 2
    ours = (
        0.5
        * rho
        * u**2
        * r["A"]
        * r["d"]
        / r["Ix"]
        * (
            r["c"] / r["d"] * r["CNa"] * r["at"] / (1 - k2)
            + r["Clp"] * np.asarray(ms.slow_roll_rate) * r["d"] / u
        )
    )
    dp_num = np.gradient(np.asarray(ms.slow_roll_rate), ts)
    np.testing.assert_allclose(dp_num[5:-5], ours[5:-5], rtol=2e-3, atol=2e-3)


def _family(config, s):
    """The Fig. 1 case with every slow rate scaled by s (ε → sε at fixed fast dynamics):
    mass/s (drag and lift rates ∝ s), H/s and h₀/s (density rate ∝ s, same ρ(h₀)), damping
    and roll torques ∝ s, trim ∝ s."""
    v, a, e = config.vehicle, config.aero, config.entry
    return jf.ReentryConfiguration(
        vehicle=jf.Vehicle(diameter=v.diameter, mass=v.mass / s, Ix=v.Ix, Iy=v.Iy),
        aero=jf.ReentryAerodynamics(
            CD=a.CD, CNa=a.CNa, Cma=a.Cma, Cmq=s * a.Cmq, Cmpa=s * a.Cmpa, Clp=s * a.Clp,
            Cl0=s * a.Cl0, trim=(s * a.trim[0], s * a.trim[1]),
        ),
        entry=jf.EntryCondition(
            speed=e.speed, altitude=e.altitude / s, path_angle=e.path_angle,
            scale_height=e.scale_height / s, sea_level_density=e.sea_level_density,
        ),
        cg_offset=config.cg_offset,
    )  # fmt: skip


def test_error_scaling_in_epsilon(case):
    """As ε → 0 (the slow rates scaled by s): p₀ alone is off by O(ε), p₀ + p₁ (eq. 10)
    by O(ε²), δ relative to its size by O(ε) (measured slopes 0.9, 2.0, 1.0)."""
    scales = (1.0, 0.5, 0.25)
    err_p, err_p0, err_xi, eps = [], [], [], []
    for s in scales:
        config = _family(case.config, s)
        init = jf.ReentryInitialState(roll_rate=2.0, xi=s * (0.01 + 0.005j))
        ts, sol = _run(config, init, 22.0 / s)
        ms = jf.reentry_multiple_scales(config, init, ts)
        p = np.asarray(sol.roll_rate)
        err_p.append(np.max(np.abs(p - np.asarray(ms.roll_rate))))
        err_p0.append(np.max(np.abs(p - np.asarray(ms.slow_roll_rate))))
        err_xi.append(np.max(np.abs(np.asarray(sol.xi) - np.asarray(ms.xi))) / s)
        eps.append(float(jf.reentry_scales(config).epsilon))
    np.testing.assert_allclose(np.asarray(eps) / eps[0], scales, rtol=1e-12)
    # Fig. 1 scale: δ (trim response + the two modes, eqs. 8, 20, 21) within 2 % of the
    # initial yaw (measured 0.7 %).
    assert err_xi[0] < 0.02 * abs(0.01 + 0.005j)
    assert _slope(eps, err_p) == pytest.approx(2.0, abs=0.25)
    assert _slope(eps, err_p0) == pytest.approx(1.0, abs=0.25)
    assert _slope(eps, err_xi) == pytest.approx(1.0, abs=0.25)


def test_resonance_stops_the_first_order_theory(case):
    # A large c.g. offset drives p₀ into p_c: F and dp₀/dt grow like 1/(1 − k²) and the
    # slow flow stops at |1 − k²| = margin, before the end of the entry.
    a = case.config.aero
    config = jf.ReentryConfiguration(
        vehicle=case.config.vehicle,
        aero=a,
        entry=case.config.entry,
        cg_offset=30 * case.config.cg_offset,
    )
    ts = np.linspace(0.0, 20.0, N)
    ms = jf.reentry_multiple_scales(config, case.initial, ts)
    t_res = float(ms.resonance_time)
    assert 0.0 < t_res < 20.0
    valid = np.asarray(ms.valid)
    k = np.asarray(ms.k)[valid]
    assert k[-1] > 0.9 and np.all(np.diff(k[-20:]) > 0)
    F = np.abs(np.asarray(ms.trim_response)[valid])
    assert F[-1] > 5 * F[0]
    pc = jf.reentry_critical_roll_rate(config, ms.altitude[valid], ms.speed[valid])
    np.testing.assert_allclose(np.asarray(pc), np.asarray(ms.critical_roll_rate)[valid])


def test_scales_match_the_note(case):
    s = jf.reentry_scales(case.config)
    r = _raw()
    B = r["m"] / (r["CD"] * r["A"])
    lb_per_ft2 = 0.45359237 / 0.3048**2
    assert B / lb_per_ft2 == pytest.approx(1475.0, rel=1e-4)  # Fig. 1's B
    T = np.sqrt(2 * r["I"] / (r["rho_s"] * RAW["entry"]["speed"] ** 2 * r["A"] * r["d"]))
    assert float(s.time_unit) == pytest.approx(T)
    assert float(s.epsilon) == pytest.approx(
        np.sqrt(r["rho_s"] * r["I"] / (2 * r["A"] * r["d"])) / B
    )
    # ε ν = d/(2 T u_e): the note's damping derivatives are per p d/2V.
    assert float(s.epsilon * s.nu) == pytest.approx(r["d"] / (2 * T * RAW["entry"]["speed"]))


def test_simulate_cli_writes_the_entry_histories(tmp_path, capsys):
    out = tmp_path / "entry.csv"
    assert main(["simulate", str(CASE), "--json", "--out", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["result"] == "successful" and info["message"] == "reached the ground"
    assert set(info["units"]) >= {
        "stop_time", "max_total_aoa_deg", "final_roll_rate", "final_p_over_omega1",
    }  # fmt: skip
    header = out.read_text().splitlines()[0].split(",")
    for col in ("time[s]", "altitude[m]", "speed[m/s]", "beta[rad]", "alpha[rad]"):
        assert col in header
    for col in ("total_aoa[rad]", "roll_angle[rad]", "roll_rate[rad/s]"):
        assert col in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data[-1, 1] < 50.0 and 20.0 < info["stop_time"] < 30.0  # to the ground


def _with(text, old, new):
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("scale_height = 7000.0", "scale_height = -7000.0", r"\[entry\] scale_height"),
        ("speed = 6096.0 ", "", r"\[entry\] speed: missing"),
        ("path_angle = 0.35 ", "path_angle = -0.35 ", r"\[entry\] path_angle"),
        ("altitude = 30480.0", "altitude = -1.0", r"\[entry\] altitude"),
        ("trim = [0.0, 0.002617994]", "trim = 0.1", r"\[aero\] trim"),
        ("cg_offset = 7.62e-4", "cg_offset = 'a'", r"\[vehicle\] cg_offset"),
        ('model = "reentry"', 'model = "coupled"', r"\[run\] model"),
        ("[entry]", "[flight]", r"\[flight\] is not used"),
    ],
)
def test_bad_cases(old, new, needle):
    text = _with(CASE.read_text(), old, new)
    with pytest.raises(ValueError, match=needle):
        jf.parse_case(text)


def test_bad_python_input(case):
    e = case.config.entry
    with pytest.raises(ValueError, match="scale_height"):
        jf.EntryCondition(speed=e.speed, altitude=e.altitude, path_angle=0.3, scale_height=-1.0)
    with pytest.raises(ValueError, match="path_angle"):
        jf.EntryCondition(speed=6000.0, altitude=3e4, path_angle=2.0, scale_height=7000.0)
    with pytest.raises(TypeError, match="ReentryConfiguration"):
        jf.simulate(jf.Reentry(), jf.table1().config, case.initial, duration=1.0)


@pytest.mark.slow  # two reverse-mode compilations: minutes on a loaded machine
def test_gradients_match_central_differences(case):
    """d p(t)/d c of the model and of the multiple-scales solution, against central
    differences (the roll torque is linear in c, the response is not)."""
    import equinox as eqx
    import jax

    ts = np.linspace(0.0, 3.0, N)
    c0 = float(case.config.cg_offset)

    def with_c(c):
        return eqx.tree_at(lambda k: k.cg_offset, case.config, c)

    def model_p(c):
        sol = jf.simulate(
            jf.Reentry(), with_c(c), case.initial, duration=3.0, ts=ts, rtol=RTOL, atol=ATOL
        )
        return sol.roll_rate[-1]

    def ms_p(c):
        return jf.reentry_multiple_scales(with_c(c), case.initial, ts).roll_rate[-1]

    h = 1e-3 * c0
    for f in (model_p, ms_p):
        g = float(jax.grad(f)(c0))
        fd = (float(f(c0 + h)) - float(f(c0 - h))) / (2 * h)
        assert g == pytest.approx(fd, rel=1e-5)
        assert abs(g) > 100.0  # rad/s per m: a 0.03 in offset adds ≈ 0.16 rad/s in 3 s

"""The `reentry` model against the `six_dof` model on the same raw inputs (Nayfeh's
re-entry roll note, Fig. 1 case): the 6-DOF's c.g. offset and moment trim, gravity off,
a start at altitude with the ground far below, a downward path and the exponential
atmosphere. The 6-DOF case is written here as TOML from the raw numbers of
`jaxflight/cases/reentry_fig1.toml` (no package conversion between the two models).
"""

import tomllib
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxflight as jf

from .test_reentry import _body_axis_6dof, _raw

CASE = Path(jf.__file__).parent / "cases" / "reentry_fig1.toml"
RAW = tomllib.loads(CASE.read_text())
VEH, ENTRY, AERO = RAW["vehicle"], RAW["entry"], RAW["aero"]
D = VEH["diameter"]
AREA = np.pi * D**2 / 4
ALPHA0 = AERO["trim"][1] + 0.01  # rad: initial body-axis α = w/u (trim + 0.01)
P0 = 2.0  # rad/s


def _initial_rates():
    """V₀ and the body rates (q, r) for which the reentry model's δ̇(0) = 0 with
    δ(0) = iα₀: Ω = q + ir = −i[δ̇ + (ip + Q − a_D/u) δ] (a_D the drag deceleration),
    from the raw numbers."""
    u0 = ENTRY["speed"]
    v0 = u0 * np.sqrt(1 + ALPHA0**2)
    rho0 = ENTRY["sea_level_density"] * np.exp(-ENTRY["altitude"] / ENTRY["scale_height"])
    qbar = 0.5 * rho0 * v0**2
    lift = qbar * AREA * AERO["CNa"] / (VEH["mass"] * v0)  # Q, 1/s
    drag = qbar * AREA * AERO["CD"] / VEH["mass"]  # m/s²
    omega = -1j * (1j * P0 + lift - drag / u0) * (1j * ALPHA0)
    return v0, omega.real, omega.imag


def _six_dof_text(cg_offset=VEH["cg_offset"], duration=30.0):
    """The Fig. 1 entry as a six_dof case. The axis starts α₀' = arctan α₀ above the
    velocity (body w/u = α₀); V₀ = u₀ (1 + α₀²)^{1/2}; the path angle is the elevation
    below the horizontal. The axis' initial rate: ẋ̂ = ω × x̂ with ω = q ŷ_b + r ẑ_b
    is q "up" and r "right"; `yaw_rate` up is applied to the velocity's "up", whose part
    normal to the axis is cos α₀' long, hence q / cos α₀'."""
    v0, q, r = _initial_rates()
    tilt = float(np.arctan(ALPHA0))
    trim = ", ".join(repr(float(t)) for t in AERO["trim"])
    return f"""
[vehicle]
diameter = {D!r}
mass = {VEH["mass"]!r}
Ix = {VEH["Ix"]!r}
Iy = {VEH["Iy"]!r}
cg_offset = {float(cg_offset)!r}

[launch]
muzzle_velocity = {float(v0)!r}
elevation = {-ENTRY["path_angle"]!r}
altitude = {ENTRY["altitude"]!r}
ground_altitude = 0.0
gravity = 0.0
roll_rate = {P0!r}
yaw = [0.0, {tilt!r}]
yaw_rate = [{float(r)!r}, {float(q / np.cos(tilt))!r}]

[atmosphere]
model = "exponential"
scale_height = {ENTRY["scale_height"]!r}
sea_level_density = {ENTRY["sea_level_density"]!r}

[aero]
CD = {AERO["CD"]!r}
CNa = {AERO["CNa"]!r}
Cma = {AERO["Cma"]!r}
Cmq = {AERO["Cmq"]!r}
Clp = {AERO["Clp"]!r}
Cl0 = {AERO["Cl0"]!r}
trim = [{trim}]

[run]
model = "six_dof"
duration = {duration!r}
"""


@pytest.fixture(scope="module")
def entry_case():
    return jf.parse_case(_six_dof_text())


def test_entry_case_keys(entry_case):
    cfg, init = entry_case.config, entry_case.initial
    assert float(cfg.gravity) == 0.0
    assert float(cfg.cg_offset) == VEH["cg_offset"]
    assert tuple(cfg.aero.trim) == tuple(AERO["trim"])
    assert float(cfg.ground_altitude) == 0.0
    assert float(init.elevation) == -ENTRY["path_angle"]
    h = np.array([0.0, 12_000.0, 30_480.0])
    np.testing.assert_allclose(
        np.asarray(cfg.atmosphere.density(h)), 1.225 * np.exp(-h / 7000.0), rtol=1e-14
    )
    params = jf.SixDof().parameters(cfg)
    assert float(params.ground) == -ENTRY["altitude"]  # the ground 30.48 km below the start


def _state(phi, beta, alpha, speed=3000.0, p=0.0):
    """A 6-DOF state with the axis along x, the non-rolling reference ê = z (right), roll
    angle φ, and the air velocity at body-axis yaw (β, α): v ∝ x̂ + β ŷ_b + α ẑ_b."""
    x_hat = np.array([1.0, 0.0, 0.0])
    a_hat = np.array([0.0, 0.0, 1.0])
    b_hat = np.cross(x_hat, a_hat)  # (0, −1, 0): down
    y_b = np.cos(phi) * a_hat + np.sin(phi) * b_hat
    z_b = np.cross(x_hat, y_b)
    v = x_hat + beta * y_b + alpha * z_b
    v = speed * v / np.linalg.norm(v)
    Ix, Iy = VEH["Ix"], VEH["Iy"]
    h = (Ix / Iy) * p * x_hat
    y = np.concatenate([[0.0, 0.0, 0.0], v, x_hat, h, [phi], a_hat])
    return jnp.asarray(y), v, x_hat, y_b, z_b


def _moment(config, y):
    params = jf.SixDof().parameters(config)
    rhs = np.asarray(jf.six_dof_rhs(0.0, y, params))
    return VEH["Iy"] * rhs[9:12], rhs[3:6]


def test_cg_offset_moment_is_the_notes_roll_term(entry_case):
    """−c ŷ_b × F about the c.g., against the force written here from the raw numbers:
    roll −c Z (= +c q̄ A C_Nα α to first order, the note's eq. 2 term) and the drag's
    moment c X about ẑ_b."""
    base = eqx.tree_at(lambda c: c.aero.trim, entry_case.config, (0.0, 0.0))
    no_offset = eqx.tree_at(lambda c: c.cg_offset, base, 0.0)
    c = VEH["cg_offset"]
    y, v, x_hat, y_b, z_b = _state(phi=0.7, beta=0.0, alpha=0.02)
    m1, a1 = _moment(base, y)
    m0, a0 = _moment(no_offset, y)
    np.testing.assert_array_equal(a1, a0)  # the offset changes no force
    rho = 1.225 * np.exp(-ENTRY["altitude"] / 7000.0)  # the launch altitude
    V = np.linalg.norm(v)
    qs = 0.5 * rho * AREA
    cla = AERO["CNa"] - AERO["CD"]
    F = qs * (-AERO["CD"] * V * v + cla * (V**2 * x_hat - (v @ x_hat) * v))
    X, Z = F @ x_hat, F @ z_b
    expected = -c * Z * x_hat + c * X * z_b
    np.testing.assert_allclose(m1 - m0, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
    # First order in α: +c q̄ A C_Nα α (q̄ = ½ρV², α = w/u).
    alpha = (v @ z_b) / (v @ x_hat)
    note = c * 0.5 * rho * V**2 * AREA * AERO["CNa"] * alpha
    assert (m1 - m0) @ x_hat == pytest.approx(note, rel=1e-3)
    # A sign error would be caught: the roll part is positive for α > 0.
    assert (m1 - m0) @ x_hat > 0


def test_trim_moment_vanishes_at_the_trim_yaw(entry_case):
    """With trim (β_t, α_t) the moment vanishes where the air velocity has body-axis yaw
    δ = β_t + iα_t, the forces are unchanged, and the moment grows with C_mα (α − α_t)."""
    trim = (1.5e-3, 2.6e-3)
    cfg = eqx.tree_at(lambda c: c.cg_offset, entry_case.config, 0.0)
    cfg = eqx.tree_at(lambda c: c.aero, cfg, jf.SixDofAerodynamics(
        CD=AERO["CD"], CNa=AERO["CNa"], Cma=AERO["Cma"], trim=trim,
    ))  # fmt: skip
    untrimmed = eqx.tree_at(lambda c: c.aero.trim, cfg, (0.0, 0.0))
    for phi in (0.0, 1.1, -2.5):
        y, v, x_hat, y_b, z_b = _state(phi=phi, beta=trim[0], alpha=trim[1])
        m, acc = _moment(cfg, y)
        m_u, acc_u = _moment(untrimmed, y)
        np.testing.assert_array_equal(acc, acc_u)
        assert np.linalg.norm(m) < 1e-9 * np.linalg.norm(m_u)
        # 0.01 rad more α: the pitch moment about ŷ_b is q̄ A d C_mα sin(0.01) (≈ first
        # order; C_mα < 0: nose down).
        y2, v2, *_ = _state(phi=phi, beta=trim[0], alpha=trim[1] + 0.01)
        m2, _ = _moment(cfg, y2)
        rho = 1.225 * np.exp(-ENTRY["altitude"] / 7000.0)
        expected = 0.5 * rho * 3000.0**2 * AREA * D * AERO["Cma"] * 0.01
        assert m2 @ y_b == pytest.approx(expected, rel=2e-3)
        assert abs(m2 @ z_b) < 1e-2 * abs(expected)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("gravity = 0.0", "gravity = -1.0", r"\[launch\] gravity"),
        ("ground_altitude = 0.0", "ground_altitude = 40000.0", r"\[launch\] ground_altitude"),
        ("ground_altitude = 0.0", "ground_altitude = 'x'", r"\[launch\] ground_altitude"),
        ('model = "exponential"', 'model = "mars"', r"\[atmosphere\] model"),
        ('model = "exponential"', 'model = "isa1976"', r"\[atmosphere\] scale_height"),
        ("scale_height = 7000.0", "scale_height = -7000.0", r"\[atmosphere\] scale_height"),
        ("trim = [0.0, 0.002617994]", "trim = 0.1", r"\[aero\] trim"),
        ("trim = [0.0, 0.002617994]", "trim = [0.0, 'a']", r"\[aero\] trim"),
        ("cg_offset = 0.000762", "cg_offset = 'a'", r"\[vehicle\] cg_offset"),
        ('model = "six_dof"', 'model = "modified_point_mass"', r"\[vehicle\] cg_offset"),
    ],
)
def test_bad_entry_cases(old, new, needle):
    text = _six_dof_text()
    assert old in text
    with pytest.raises(ValueError, match=needle):
        jf.parse_case(text.replace(old, new))


def test_bad_python_input(entry_case):
    cfg = entry_case.config
    with pytest.raises(ValueError, match="gravity"):
        jf.SixDofConfiguration(vehicle=cfg.vehicle, gravity=-9.8)
    with pytest.raises(ValueError, match="ground_altitude"):
        jf.SixDofConfiguration(vehicle=cfg.vehicle, altitude=100.0, ground_altitude=200.0)
    with pytest.raises(ValueError, match="cg_offset"):
        jf.SixDofConfiguration(vehicle=cfg.vehicle, cg_offset=float("nan"))
    with pytest.raises(ValueError, match="trim"):
        jf.SixDofAerodynamics(trim=(0.0, float("inf")))
    with pytest.raises(ValueError, match="trim"):
        jf.SixDofAerodynamics(trim=(0.0, 0.1, 0.2))


TS = np.linspace(0.0, 30.0, 601)


@pytest.mark.slow  # one six_dof and one reentry compilation: ≈ 25 s on a loaded machine
def test_reentry_equals_six_dof_over_the_entry(entry_case):
    """The note's comparison: numerical `reentry` against the 6-DOF with the same inputs,
    gravity off, to the ground (≈ 23.7 s). Roll rate within 1 % while the angle of attack
    stays below 5° (measured 3.4e-3 relative, 0.031 rad/s, at the ground; α_t ≤ 0.73°),
    and against the body-axis 6-DOF of `tests/test_reentry.py` (1.1e-4);
    a c.g. offset 10 % too large in the 6-DOF is caught (9.8 % off). The c.g. offset is
    passed as an array, so both 6-DOF runs share one compilation."""
    sol_r = jf.simulate(
        jf.Reentry(),
        jf.load_case(CASE).config,
        jf.ReentryInitialState(roll_rate=P0, xi=1j * ALPHA0),
        duration=30.0,
        ts=TS,
        rtol=1e-11,
        atol=1e-13,
    )
    assert int(sol_r.result) == jf.RESULTS.code("successful")

    def six_dof(c):
        cfg = eqx.tree_at(lambda k: k.cg_offset, entry_case.config, jnp.asarray(c))
        return jf.simulate(
            jf.SixDof(), cfg, entry_case.initial, duration=30.0, ts=TS, rtol=1e-10, atol=1e-12
        )

    sol = six_dof(VEH["cg_offset"])
    assert int(sol.result) == jf.RESULTS.code("successful")  # reached the ground 30.48 km below
    assert float(sol.stop_time) == pytest.approx(float(sol_r.stop_time), abs=0.05)
    both = np.asarray(sol.valid) & np.asarray(sol_r.valid)
    small = both & (np.asarray(sol.total_aoa) < np.radians(5.0))
    assert small.sum() > 450 and small[both].all()
    p, p_r = np.asarray(sol.roll_rate), np.asarray(sol_r.roll_rate)
    err = np.max(np.abs(p - p_r)[small] / np.abs(p_r[small]))
    assert err < 0.01, err
    assert np.ptp(p_r[small]) > 10.0  # 2 → 14.8 → 9 rad/s: a real check
    # The altitude: the 6-DOF's lift bends the path, the reentry model's path is straight.
    alt = ENTRY["altitude"] + np.asarray(sol.position[:, 1])
    # (measured 2.2 m apart at most).
    np.testing.assert_allclose(alt[small], np.asarray(sol_r.altitude)[small], atol=10.0)

    # The body-axis quaternion 6-DOF of `tests/test_reentry.py` (independent of six_dof's
    # axis-vector form, same raw inputs): roll rate within 1.1e-4 relative, 1.6e-3 rad/s
    # (measured). The residual is the axial force: six_dof's drag acts along v and its
    # lift C_Lα (V² x̂ − (v·x̂) v) has an axial part C_Lα sin²α_t, 2.5e-4 of C_D at the
    # trim, where the body-axis 6-DOF has a constant axial C_D.
    v0, q, r = _initial_rates()
    pitch = -ENTRY["path_angle"] + np.arctan(ALPHA0)
    u0 = ENTRY["speed"]
    y0 = [u0, 0.0, u0 * ALPHA0, P0, q, r, np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    ref = solve_ivp(
        _body_axis_6dof,
        (0.0, 23.0),
        [*y0, ENTRY["altitude"]],
        t_eval=TS[TS <= 23.0],
        args=(_raw(),),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
    )
    n = ref.y.shape[1]
    assert np.max(np.abs(p[:n] - ref.y[3]) / ref.y[3]) < 3e-4
    assert np.max(np.abs(alt[:n] - ref.y[10])) < 5.0  # m (measured 1.6)

    bad = six_dof(1.1 * VEH["cg_offset"])
    ok = small & np.asarray(bad.valid)
    err_bad = np.max(np.abs(np.asarray(bad.roll_rate) - p_r)[ok] / np.abs(p_r[ok]))
    assert err_bad > 0.05, err_bad


def test_offset_and_trim_are_differentiable_at_zero(entry_case):
    """A traced c.g. offset or trim keeps its term even at 0 (only a concrete 0 skips it):
    ∂(roll moment)/∂c at c = 0 is −F·ẑ_b, and ∂(pitch moment about ŷ_b)/∂α_t at 0 is
    −q̄ A d C_mα/N, both against the raw numbers and central differences."""
    import jax

    y, v, x_hat, y_b, z_b = _state(phi=0.4, beta=0.003, alpha=0.02)
    cfg = eqx.tree_at(lambda c: c.aero.trim, entry_case.config, (0.0, 0.0))
    cfg = eqx.tree_at(lambda c: c.cg_offset, cfg, 0.0)

    def roll(c):
        params = jf.SixDof().parameters(eqx.tree_at(lambda k: k.cg_offset, cfg, c))
        return VEH["Iy"] * jf.six_dof_rhs(0.0, y, params)[9:12] @ jnp.asarray(x_hat)

    def pitch(alpha_t):
        k = eqx.tree_at(lambda k: k.aero.trim, cfg, (0.0, alpha_t))
        return VEH["Iy"] * jf.six_dof_rhs(0.0, y, jf.SixDof().parameters(k))[9:12] @ y_b

    rho = 1.225 * np.exp(-ENTRY["altitude"] / 7000.0)
    V = np.linalg.norm(v)
    qs = 0.5 * rho * AREA
    cla = AERO["CNa"] - AERO["CD"]
    F = qs * (-AERO["CD"] * V * v + cla * (V**2 * x_hat - (v @ x_hat) * v))
    g = float(jax.grad(roll)(0.0))
    assert g == pytest.approx(-F @ z_b, rel=1e-10)
    h = 1e-4
    assert g == pytest.approx((float(roll(h)) - float(roll(-h))) / (2 * h), rel=1e-8)
    g = float(jax.grad(pitch)(0.0))
    assert g == pytest.approx(-qs * V**2 * D * AERO["Cma"], rel=1e-10)
    h = 1e-6
    assert g == pytest.approx((float(pitch(h)) - float(pitch(-h))) / (2 * h), rel=1e-6)

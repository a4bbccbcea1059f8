"""`jaxflight.optimize`: known minima (free and on a bound), a physics objective, bad input."""

import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxflight as jf

# f(a, b) = ½ zᵀ Q z − cᵀ z with z = (a, b): minimum at Q⁻¹ c.
Q = np.array([[2.0, 1.0], [1.0, 20.0]])
C = np.array([4.0, -7.0])


def quadratic(p):
    z = jnp.stack([p["a"], p["b"]])
    return 0.5 * z @ jnp.asarray(Q) @ z - jnp.asarray(C) @ z


@pytest.mark.parametrize(
    "optimizer, steps", [(None, 3000), (optax.lbfgs(), 50)], ids=["adam", "lbfgs"]
)
def test_unconstrained_quadratic(optimizer, steps):
    r = jf.optimize(quadratic, {"a": 0.0, "b": 0.0}, optimizer=optimizer, steps=steps, gtol=1e-9)
    z = np.linalg.solve(Q, C)
    assert r.converged, r.message
    np.testing.assert_allclose([r.x["a"], r.x["b"]], z, atol=1e-6)
    assert r.value == pytest.approx(-0.5 * C @ z, abs=1e-10)
    assert r.history_value[0] == 0.0 and r.history_value[-1] == pytest.approx(r.value)
    assert len(r.history_x["a"]) == len(r.history_value) == r.n_steps + 1
    assert r.at_bound == {"a": "", "b": ""}


def test_minimum_on_a_bound_satisfies_kkt():
    # a <= 1 is active (the free minimum has a ≈ 2.4): then b minimises with a = 1 fixed,
    # 20 b + 1 = −7 → b = −0.4, and ∂f/∂a = 2·1 + b − 4 < 0 points out of the box.
    r = jf.optimize(quadratic, {"a": 0.0, "b": 0.0}, bounds={"a": (-1.0, 1.0)}, steps=3000)
    assert r.converged, r.message
    assert r.x["a"] == 1.0 and r.at_bound["a"] == "upper"
    assert r.x["b"] == pytest.approx(-0.4, abs=1e-6)
    assert r.grad["a"] == pytest.approx(2.0 - 0.4 - 4.0, abs=1e-5) and r.grad["a"] < 0
    assert abs(r.grad["b"]) < 1e-6
    assert np.all(r.history_x["a"] <= 1.0) and np.all(r.history_x["a"] >= -1.0)


def test_magnus_moment_for_neutral_nutation_damping(table1_case):
    # Physics objective with a closed-form minimum: the C_mpα at which Murphy's nutation
    # damping λ₁ = −½[H − P(2T − H)/√(P² − 4M)] vanishes at p = 30 rad/s (Table 1 missile),
    # T = (H/2)(1 + √(P² − 4M)/P) with T = C*_Nα + k_a⁻² C*_mpα (no drag), from raw inputs.
    case = table1_case
    v, fl, raw = case.config.vehicle, case.config.flight, case.data["aero"]
    d, m = v.diameter, v.mass
    V, rho = float(fl.speed), float(fl.density)
    star = rho * np.pi * d**2 / 4 * d / (2 * m)
    kt2, ka2 = m * d**2 / v.Iy, m * d**2 / v.Ix
    P = (v.Ix / v.Iy) * 30.0 * d / V
    M = kt2 * star * raw["Cma"]
    H = star * raw["CNa"] - kt2 * star * raw["Cmq"]
    T = 0.5 * H * (1 + np.sqrt(P**2 - 4 * M) / P)
    cmpa_exact = (T - star * raw["CNa"]) / (ka2 * star)

    def lambda1(cmpa):
        aero = case.config.aero.replace(Cmpa=cmpa)
        params = jf.Configuration(v, fl, aero).nondimensional()
        return jf.linear_theory(params, params.pbar_of(30.0)).lambda1

    r = jf.optimize(
        lambda p: (1e4 * lambda1(p["Cmpa"])) ** 2,  # λ₁ is O(1e-4) per caliber
        {"Cmpa": 5.0},
        bounds={"Cmpa": (0.0, 100.0)},
        optimizer=optax.lbfgs(),
        steps=50,
        # just above the projected gradient's rounding floor at the minimum (7.5e-15 or
        # 1.2e-14, by the compiler's optimisation level); the minimiser is checked below
        gtol=1e-13,
    )
    assert r.converged, r.message
    assert r.x["Cmpa"] == pytest.approx(cmpa_exact, rel=1e-8)
    assert r.history_value[-1] < 1e-12 * r.history_value[0]


@pytest.mark.slow
def test_recovers_the_fin_cant_from_a_trajectory(table1_case):
    # Physics objective: the squared error of the roll rate at t = 2 s (coupled yaw–roll
    # model, gradients through the solver) against a run with C_ℓ0 = 0.1.
    case = table1_case

    def roll_rate_at_2s(cl0):
        config = jf.Configuration(
            case.config.vehicle, case.config.flight, case.config.aero.replace(Cl0=cl0)
        )
        sol = jf.simulate(
            jf.CoupledYawRoll(), config, case.initial, duration=2.0, ts=jnp.array([2.0])
        )
        return sol.roll_rate[-1]

    target = roll_rate_at_2s(0.1)
    r = jf.optimize(
        lambda p: (roll_rate_at_2s(p["Cl0"]) - target) ** 2,
        {"Cl0": 0.25},
        bounds={"Cl0": (0.0, 0.3)},
        optimizer=optax.lbfgs(),
        steps=30,
        gtol=1e-12,
    )
    assert r.x["Cl0"] == pytest.approx(0.1, rel=1e-6), r.message
    assert r.history_value[-1] < 1e-10 * r.history_value[0]


def test_a_non_finite_objective_stops_and_says_where():
    # log a → −∞ as a → 0 and NaN below: plain gradient steps cross zero.
    r = jf.optimize(lambda p: jnp.log(p["a"]), {"a": 1.0}, optimizer=optax.sgd(0.6), steps=20)
    assert not r.converged and "non-finite" in r.message
    assert np.all(np.isfinite(r.history_value)) and r.x["a"] > 0
    assert r.value == pytest.approx(np.log(r.x["a"]))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(x0={"a": 2.0}, bounds={"a": (0.0, 1.0)}), r"x0\['a'\] = 2.0 lies outside"),
        (dict(x0={"a": 0.0}, bounds={"b": (0.0, 1.0)}), r"bounds\['b'\] names no parameter"),
        (dict(x0={"a": 0.0}, bounds={"a": (1.0, 0.0)}), "lower bound must be below"),
        (dict(x0={"a": 0.0}, steps=0), "steps must be a positive integer"),
        (dict(x0={"a": float("nan")}), r"x0\['a'\] must be finite"),
        (dict(x0={}), "non-empty dict"),
        (dict(x0={"a": 0.0}, scale={"a": -1.0}), r"scale\['a'\] must be a positive"),
    ],
)
def test_bad_input_is_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jf.optimize(lambda p: p["a"] ** 2, **kwargs)


def test_not_finite_at_the_start_raises():
    with pytest.raises(ValueError, match="not finite at x0"):
        jf.optimize(lambda p: jnp.sqrt(p["a"]), {"a": -1.0})

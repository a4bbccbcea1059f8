"""Linear motion against the closed-form epicyclic solution; convergence order."""

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf

from .helpers import epicyclic_closed_form, linear_config, rel_err


@pytest.mark.parametrize(
    "model", [jf.LinearTricyclic(), jf.CoupledYawRoll()], ids=["linear", "coupled"]
)
def test_linear_matches_epicyclic_30s(table1_case, model):
    # Issue 2: nonlinear coefficients zero, constant spin, full 30 s Table 1 flight,
    # ≤ 1e-8 relative (float64).
    config = linear_config(table1_case)
    params = config.nondimensional()
    p0 = 12.0  # rad/s, constant
    init = jf.ModalInitialState(
        k1=0.1, k2=0.05, theta1=0.3, theta2=-1.1, roll_angle=0.2, roll_rate=p0
    )
    sol = jf.simulate(
        model,
        config,
        init,
        duration=30.0,
        save_every=0.01,
        rtol=1e-12,
        atol=1e-14,
        solver=diffrax.Dopri8(),
    )
    assert int(sol.result) == jf.RESULTS.code("successful")
    xi0, dxi0, _, pbar = (np.asarray(v) for v in init.resolve(params))
    exact = epicyclic_closed_form(
        params, complex(xi0), complex(dxi0), float(pbar), np.asarray(sol.arclength)
    )
    assert rel_err(sol.xi, exact) <= 1e-8
    # Roll angle grows linearly at constant spin.
    np.testing.assert_allclose(
        sol.roll_angle, 0.2 + p0 * np.asarray(sol.time), rtol=1e-12, atol=1e-9
    )
    # The test can fail: a 0.1 % error in C_mα is far outside the tolerance.
    wrong = epicyclic_closed_form(
        params.__class__(
            **{
                **{k: getattr(params, k) for k in params.__dataclass_fields__},
                "Cma": params.Cma * 1.001,
            }
        ),
        complex(xi0),
        complex(dxi0),
        float(pbar),
        np.asarray(sol.arclength),
    )
    assert rel_err(sol.xi, wrong) > 1e-4


def test_convergence_order(table1_case):
    # Fixed-step Tsit5 (order 5) and Heun (order 2) against the exact solution: the slope of
    # log(error) against log(step) is the method's order.
    config = linear_config(table1_case)
    params = config.nondimensional()
    init = jf.ModalInitialState(k1=0.1, k2=0.05, theta1=0.3, roll_rate=20.0)
    xi0, dxi0, _, pbar = (np.asarray(v) for v in init.resolve(params))
    for solver, order, steps in (
        (diffrax.Tsit5(), 5, (0.02, 0.01, 0.005, 0.0025)),
        (diffrax.Heun(), 2, (0.004, 0.002, 0.001, 0.0005)),
    ):
        errs = []
        for h in steps:
            sol = jf.simulate(
                jf.LinearTricyclic(),
                config,
                init,
                duration=2.0,
                ts=jnp.array([2.0]),
                solver=solver,
                step_size=h,
            )
            exact = epicyclic_closed_form(
                params, complex(xi0), complex(dxi0), float(pbar), np.asarray(sol.arclength)
            )
            errs.append(abs(complex(sol.xi[-1]) - exact[-1]))
        slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
        assert slope == pytest.approx(order, abs=0.25), (solver, errs)


def test_modal_initial_state_convention(table1_params):
    # eqs. 3.7-3.8: ξ(0) = K1 + K2, dξ/dt = i(ω1 K1 + ω2 K2), ω from eq. 3.8 at p0.
    p = table1_params
    init = jf.ModalInitialState(k1=0.2, k2=0.03, theta1=0.5, theta2=2.0, roll_rate=15.0)
    xi, dxi, _, pbar = init.resolve(p)
    v_over_d = float(p.speed / p.diameter)
    p0 = 15.0 * 2.7 / 54.5
    w0sq = float(p.kt2 * p.Cma) * v_over_d**2
    w1 = 0.5 * (p0 + np.sqrt(p0**2 - 4 * w0sq))
    w2 = 0.5 * (p0 - np.sqrt(p0**2 - 4 * w0sq))
    k1, k2 = 0.2 * np.exp(0.5j), 0.03 * np.exp(2.0j)
    assert complex(xi) == pytest.approx(k1 + k2, rel=1e-14)
    assert complex(dxi) * v_over_d == pytest.approx(1j * (w1 * k1 + w2 * k2), rel=1e-12)
    assert float(pbar) == pytest.approx(15.0 / v_over_d, rel=1e-14)

"""Tetragonal (cruciform) symmetry of the full nonlinear coupled model."""

import diffrax
import numpy as np
import pytest

import jaxflight as jf

from .helpers import rel_err


def _run(case, xi, xi_rate, phi, p):
    init = jf.DirectInitialState(xi=xi, xi_rate=xi_rate, roll_angle=phi, roll_rate=p)
    return jf.simulate(
        jf.CoupledYawRoll(),
        case.config,
        init,
        duration=6.0,
        save_every=0.01,
        rtol=1e-11,
        atol=1e-13,
        solver=diffrax.Dopri8(),
    )


@pytest.mark.parametrize("phi0", [0.0, 0.37])
def test_quarter_turn_symmetry(table1_case, phi0):
    # ξ → iξ, φ → φ + π/2 maps solutions to solutions (Maple–Synge, N = 4 fins).
    xi, rate, p = 0.15 + 0.08j, 0.2 - 0.5j, 3.0
    a = _run(table1_case, xi, rate, phi0, p)
    b = _run(table1_case, 1j * xi, 1j * rate, phi0 + np.pi / 2, p)
    assert rel_err(b.xi, 1j * np.asarray(a.xi)) < 1e-7
    np.testing.assert_allclose(b.roll_rate, a.roll_rate, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b.roll_angle, np.asarray(a.roll_angle) + np.pi / 2, atol=1e-7)
    # The nonlinear motion really depends on the orientation: rotating ξ by π/4 alone is
    # not a symmetry (so the check above can fail).
    c = _run(table1_case, np.exp(1j * np.pi / 4) * xi, np.exp(1j * np.pi / 4) * rate, phi0, p)
    assert rel_err(c.xi, np.exp(1j * np.pi / 4) * np.asarray(a.xi)) > 1e-3

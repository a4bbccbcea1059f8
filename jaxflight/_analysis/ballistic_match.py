"""Ballistic match of two shells of the same shape (`yaw-of-repose-ballistic-match.md`
eqs. 10–12) as an optimisation through the 6-DOF.

Shell II differs from shell I by a shift of its centre of gravity (`cg_shift`, m, positive
aft). With the same external shape the normal-force slope is unchanged and the static
moment about the new c.g. is

    C_Mα,II = C_Mα,I + C_Nα · cg_shift / d       (BRL signs, C_Mα > 0 overturning),

at every Mach number of the C_Mα table (C_Nα = C_Lα + C_D0 of the 6-DOF's aerodynamics).
The pitch-damping and Magnus moments are left as they are (their c.g. transfer is
second order for a small shift). [`jaxflight.ballistic_match`][] then finds the roll
inertia I_x of shell II that gives shell I's drift and range, minimising

    J(I_x) = ((𝔇_II − 𝔇_I)/𝔇_I)² + ((R_II − R_I)/R_I)²

with [`jaxflight.optimize`][] (gradients by reverse-mode differentiation through the
6-DOF and its impact event), within bounds that keep the muzzle gyroscopic stability
factor s_g > 1 (eq. 12; s_g ∝ I_x²). The dampings λ₁, λ₂ of the linear theory at the muzzle
are reported for the match (eq. 12 requires both negative) and the matched I_x is
compared with eq. 11, `[I_x/(X_cg − X_cp)]_I = [I_x/(X_cg − X_cp)]_II`, with flight-averaged
static margins d C_Mα/C_Nα. The drag-to-weight ratio (eq. 12) is unchanged by construction.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._aerodynamics import MachTable
from .._models.six_dof import SixDof, SixDofConfiguration, SixDofLaunch
from .._optimize import OptimizeResult, optimize
from .._results import RESULTS
from .yaw_of_repose import _c, _theory_at


def _normal_force_slope(aero, mach):
    cd0 = _c(aero.CD, mach)
    return _c(aero.CNa, mach) if aero.CLa is None else _c(aero.CLa, mach) + cd0


def shifted_cg(config, cg_shift: float):
    """The 6-DOF configuration of the same shape with its c.g. `cg_shift` m aft."""
    aero = config.aero
    d = float(config.vehicle.diameter)
    if isinstance(aero.Cma, MachTable):
        mach = aero.Cma.mach
        cna = jax.vmap(lambda m: _normal_force_slope(aero, m))(mach)
        new = MachTable(mach, aero.Cma.values + cna * cg_shift / d)
    elif isinstance(aero.Cma, int | float) or np.ndim(aero.Cma) == 0:
        new = aero.Cma + _normal_force_slope(aero, 0.0) * cg_shift / d
    else:
        raise ValueError(
            "ballistic_match shifts the c.g. of a C_Mα given as a number or a MachTable; "
            f"got {type(aero.Cma).__name__}."
        )
    return eqx.tree_at(lambda c: c.aero.Cma, config, new)


def _muzzle_theory(model, config, launch):
    params = model.parameters(config)
    y0 = model.init(params, launch)
    x_hat = y0[6:9] / jnp.linalg.norm(y0[6:9])
    p0 = (params.Iy / params.Ix) * jnp.sum(y0[9:12] * x_hat)
    env = params.environment  # wind and altitude at the muzzle (height 0)
    lt = _theory_at(config, config.vehicle, y0[3:6] - env.wind_at(0.0), env.height(0.0), p0)[0]
    return float(lt.sg), float(lt.lambda1_time), float(lt.lambda2_time)


@dataclasses.dataclass(frozen=True)
class BallisticMatch:
    """The result of [`jaxflight.ballistic_match`][].

    - `Ix`: shell II's roll inertia that matches (kg m²); `Ix_eq11`: eq. 11's prediction.
    - `cg_shift` (m, aft). `range_I`, `drift_I`, `range_II`, `drift_II` (m): the two shells'
      impact points (shell II at `Ix`); `drift_II_unmatched`: shell II's drift with shell
      I's I_x.
    - `sg_muzzle`, `lambda1`, `lambda2` (1/s): shell II's s_g and linear-theory dampings at
      the muzzle; `stable`: s_g > 1 and λ₁, λ₂ < 0 (eq. 12).
    - `optimization`: the [`jaxflight.OptimizeResult`][].
    """

    Ix: float
    Ix_eq11: float
    cg_shift: float
    range_I: float
    drift_I: float
    range_II: float
    drift_II: float
    drift_II_unmatched: float
    sg_muzzle: float
    lambda1: float
    lambda2: float
    stable: bool
    optimization: OptimizeResult


def ballistic_match(
    model: SixDof,
    config: SixDofConfiguration,
    launch: SixDofLaunch,
    *,
    cg_shift: float,
    duration: float,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    max_steps: int = 16_384,
    steps: int = 10,
    optimizer: optax.GradientTransformation | None = None,
) -> BallisticMatch:
    """Find shell II's I_x that matches shell I's range and drift (eqs. 10–12).

    **Arguments:**

    - `model`: the 6-DOF model ([`jaxflight.SixDof`][]); `config`: shell I's
      [`jaxflight.SixDofConfiguration`][]; `launch`: the shot ([`jaxflight.SixDofLaunch`][],
      the same gun and charge for both shells).
    - `cg_shift`: shell II's c.g. position relative to shell I's, m, positive aft.
    - `duration`: longer than the time of flight, s. `rtol`, `atol`, `max_steps`: solver.
    - `steps`, `optimizer`: of [`jaxflight.optimize`][] (default `optax.lbfgs()`).

    **Returns:** a [`jaxflight.BallisticMatch`][] (module docstring for the method).
    Raises `ValueError` if shell I's shot does not land within `duration`.
    """
    from .._simulate import simulate

    ts = jnp.linspace(0.0, duration, 201)
    ix1 = float(config.vehicle.Ix)
    second = shifted_cg(config, cg_shift)

    def fly(cfg):
        sol = simulate(
            model, cfg, launch, duration=duration, ts=ts, rtol=rtol, atol=atol, max_steps=max_steps
        )
        return sol

    first = fly(config)
    if int(first.result) != RESULTS.code(RESULTS.successful):
        raise ValueError(
            f"shell I did not land ({RESULTS.name(int(first.result))}); raise `duration`."
        )
    r1, d1 = float(first.range), float(first.drift)

    def objective(x):
        cfg = eqx.tree_at(lambda c: c.vehicle.Ix, second, x["Ix"])
        sol = fly(cfg)
        return ((sol.drift - d1) / d1) ** 2 + ((sol.range - r1) / r1) ** 2

    sg_at_ix1 = _muzzle_theory(model, second, launch)[0]
    ix_min = ix1 / math.sqrt(sg_at_ix1) * 1.0001  # s_g(I_x) = s_g(I_x,I) (I_x/I_x,I)² > 1
    bounds = {"Ix": (ix_min, 3.0 * ix1)}
    result = optimize(
        objective,
        {"Ix": ix1},
        bounds=bounds,
        optimizer=optax.lbfgs() if optimizer is None else optimizer,
        steps=steps,
        gtol=1e-10,
    )
    ix2 = float(result.x["Ix"])
    matched = fly(eqx.tree_at(lambda c: c.vehicle.Ix, second, ix2))
    unmatched = fly(second)
    sg, lam1, lam2 = _muzzle_theory(model, eqx.tree_at(lambda c: c.vehicle.Ix, second, ix2), launch)
    # Eq. 11 with flight-averaged static margins d C_Mα/C_Nα along shell I's flight.
    n = int(np.asarray(first.valid).sum())
    t = np.asarray(first.time)[:n]
    mach = jnp.asarray(np.asarray(first.mach)[:n])

    def margin(cfg):
        a = cfg.aero
        ratio = jax.vmap(lambda m: _c(a.Cma, m) / _normal_force_slope(a, m))(mach)
        return float(np.trapezoid(np.asarray(ratio), t) / (t[-1] - t[0]))

    ix_eq11 = ix1 * margin(second) / margin(config)
    return BallisticMatch(
        Ix=ix2,
        Ix_eq11=ix_eq11,
        cg_shift=float(cg_shift),
        range_I=r1,
        drift_I=d1,
        range_II=float(matched.range),
        drift_II=float(matched.drift),
        drift_II_unmatched=float(unmatched.drift),
        sg_muzzle=sg,
        lambda1=lam1,
        lambda2=lam2,
        stable=bool(sg > 1 and lam1 < 0 and lam2 < 0),
        optimization=result,
    )

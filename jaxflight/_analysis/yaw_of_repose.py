"""Yaw of repose and drift along a 6-DOF trajectory (`yaw-of-repose-ballistic-match.md`).

At each save point of a [`jaxflight.SixDof`][] solution the linear (tricyclic) theory is
evaluated at the local flight condition (airspeed V, density ρ and speed of sound a at
the local altitude, the coefficients at the local Mach number and zero yaw, the local
spin p) with the flight path turning at the gravity rate of the air-relative velocity,

    γ̇ = −g cos γ / V        (γ: path angle of the air-relative velocity),

and compared with the 6-DOF's own yaw averaged over the epicyclic cycles:

- `K₄`, eq. 5, through [`jaxflight.yaw_of_repose`][] (eq. 5 written in arclength, γ̈
  dropped as the paper does for eqs. 7–9; the exact exponents σ₁σ₂ keep the lift, drag
  and damping terms the paper mentions after eq. 4);
- eqs. 7, 8 through [`jaxflight.yaw_of_repose_approx`][]; eq. 9 in SI, `β_R = p I_x γ̇/M_α`,
  `M_α = ½ρV² S d C_Mα`.

Signs: the theory's `ξ = β + iα` (Murphy's, as the yaw–roll models) has Re ξ to the
LEFT of the velocity; the 6-DOF's `yaw` is (β to the right, α up). The components here
are all given as the 6-DOF's: `right = −Re K₄`, `up = Im K₄`. A right-hand (p > 0) shell
on a descending-turning path (γ̇ < 0) has its yaw of repose to the right and slightly up.

The cycle average of the 6-DOF yaw is a centred running mean over one local fast-mode
period 2π/ω₁ followed by two over a slow-mode period 2π/ω₂: each boxcar removes its own
epicyclic arm (exactly for a constant frequency and amplitude); the second slow pass
removes most of what the slowly changing precession frequency leaves. Windows that do not fit inside the flight are NaN. It is a post-processing of
saved histories (NumPy), not differentiable; the theory columns are JAX.

Drift: eq. 17 (vacuum trajectory, constant β_R) with flight-averaged p and static margin
`X_cg − X_cp = d C_Mα/C_Lα`: the 6-DOF's lift is C_Lα, the force the repose yaw produces
(the paper's eq. 13 uses C_Nα for it; C_Nα = C_Lα + C_D0 differs by C_D0).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._aerodynamics import AbstractCoefficient, Aerodynamics
from .._flight import FlightCondition
from .._models.six_dof import SixDofConfiguration, SixDofSolution
from .._parameters import Configuration
from .linear_theory import linear_theory, vacuum_drift, yaw_of_repose, yaw_of_repose_approx


def _c(coef, mach):
    if isinstance(coef, AbstractCoefficient):
        return coef(mach, 0.0)
    return jnp.asarray(coef, dtype=jnp.result_type(float))


class ReposeHistory(eqx.Module):
    """Yaw of repose along a 6-DOF trajectory against the 6-DOF's cycle-averaged yaw.

    **Fields** (one entry per save point; angles in rad, components as the 6-DOF's
    `yaw`: `*_right` to the right of the air velocity, `*_up` up):

    - `time` (s), `valid` (before impact), `mach`, `roll_rate` p (rad/s),
      `path_angle_rate` γ̇ = −g cos γ/V (rad/s), `sg` (gyroscopic stability factor),
      `omega1`, `omega2` (epicyclic rates, rad/s), `lambda1`, `lambda2` (dampings, 1/s).
    - `k4_right`, `k4_up`: K₄ of eq. 5. `approx_right`, `approx_up`: eqs. 8, 7.
      `eq9_right`: `p I_x γ̇/M_α` (eq. 9; the sign converted to the 6-DOF's).
    - `mean_right`, `mean_up`: the 6-DOF yaw averaged over one fast-mode period and then
      twice over one slow-mode period, centred on the save point (NaN where the windows
      leave the flight).
    - `window` (s): that averaging period, 2π/ω₂.
    """

    time: Float[Array, " n"]
    valid: Array
    mach: Float[Array, " n"]
    roll_rate: Float[Array, " n"]
    path_angle_rate: Float[Array, " n"]
    sg: Float[Array, " n"]
    omega1: Float[Array, " n"]
    omega2: Float[Array, " n"]
    lambda1: Float[Array, " n"]
    lambda2: Float[Array, " n"]
    k4_right: Float[Array, " n"]
    k4_up: Float[Array, " n"]
    approx_right: Float[Array, " n"]
    approx_up: Float[Array, " n"]
    eq9_right: Float[Array, " n"]
    mean_right: Float[Array, " n"]
    mean_up: Float[Array, " n"]
    window: Float[Array, " n"]

    def relative_error(self, which: str = "k4") -> np.ndarray:
        """`|theory − mean| / |mean|` of the yaw-of-repose vector (right, up), with
        `which` one of `"k4"`, `"approx"`."""
        th = np.asarray(getattr(self, f"{which}_right")), np.asarray(getattr(self, f"{which}_up"))
        mr, mu = np.asarray(self.mean_right), np.asarray(self.mean_up)
        return np.hypot(th[0] - mr, th[1] - mu) / np.hypot(mr, mu)


def _theory_at(config, vehicle, v_air, height, p):
    """Linear theory at one point: (lt, K₄, approx, eq 9 β, mach, γ̇)."""
    atm = config.atmosphere
    rho, a = atm.density(height), atm.speed_of_sound(height)
    speed = jnp.sqrt(jnp.sum(v_air**2))
    mach = speed / a
    gamma = jnp.arctan2(v_air[1], jnp.sqrt(v_air[0] ** 2 + v_air[2] ** 2))
    gdot = -config.gravity * jnp.cos(gamma) / speed
    ae = config.aero
    cd0 = _c(ae.CD, mach)
    cla = _c(ae.CNa, mach) - cd0 if ae.CLa is None else _c(ae.CLa, mach)
    aero = Aerodynamics(
        CNa=cla + cd0,
        Cma=_c(ae.Cma, mach),
        Cmq=_c(ae.Cmq, mach),
        Cmpa=_c(ae.Cmpa, mach),
        Clp=_c(ae.Clp, mach),
        CD=cd0,
    )
    flight = FlightCondition(speed=speed, density=rho, sound_speed=a, path_angle_rate=gdot)
    params = Configuration(vehicle=vehicle, flight=flight, aero=aero).nondimensional()
    pbar = params.pbar_of(p)
    lt = linear_theory(params, pbar)
    m_alpha = 0.5 * rho * speed**2 * vehicle.area * vehicle.diameter * aero.Cma
    eq9 = p * vehicle.Ix * gdot / m_alpha
    return lt, yaw_of_repose(params, pbar), yaw_of_repose_approx(params, pbar), eq9, mach, gdot


@eqx.filter_jit
def _theory(config, solution):
    v_air = solution.velocity - jnp.asarray(config.wind)
    height = jnp.asarray(config.altitude) + solution.position[:, 1]
    return jax.vmap(lambda v, h, p: _theory_at(config, config.vehicle, v, h, p))(
        v_air, height, solution.roll_rate
    )


def _running_mean(t, y, window):
    """Centred mean of y over [t − w/2, t + w/2] (trapezoid rule on the save grid)."""
    c = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    lo, hi = t - window / 2, t + window / 2
    inside = (lo >= t[0]) & (hi <= t[-1]) & np.isfinite(window)
    lo, hi = np.clip(lo, t[0], t[-1]), np.clip(hi, t[0], t[-1])
    mean = (np.interp(hi, t, c) - np.interp(lo, t, c)) / np.where(inside, window, 1.0)
    return np.where(inside, mean, np.nan)


def repose_along_trajectory(config: SixDofConfiguration, solution: SixDofSolution) -> ReposeHistory:
    """Yaw of repose (eqs. 5, 7–9) along a 6-DOF trajectory, against its mean yaw.

    **Arguments:**

    - `config`: the [`jaxflight.SixDofConfiguration`][] the run was made with.
    - `solution`: one (unbatched) [`jaxflight.SixDofSolution`][]; save it finely enough
      to resolve the fast (nutation) mode, ≥ 10 points per period 2π/ω₁ (the running
      mean integrates the saved yaw).

    **Returns:** a [`jaxflight.ReposeHistory`][] (module docstring for the method and the
    sign convention).
    """
    if jnp.ndim(solution.result) != 0:
        raise ValueError("repose_along_trajectory needs one run, not a batch.")
    if not hasattr(solution, "yaw") or not hasattr(config, "aero"):
        raise ValueError(
            "repose_along_trajectory needs a 6-DOF solution and its SixDofConfiguration "
            "(models without yaw have no yaw of repose)."
        )
    lt, k4, approx, eq9, mach, gdot = _theory(config, solution)
    valid = np.asarray(solution.valid)
    t = np.asarray(solution.time)
    # The last valid save point and the impact: the held entries after it are dropped.
    n = int(valid.sum())
    tv = t[:n]
    yaw = np.asarray(solution.yaw)[:n]
    window = 2 * np.pi / np.abs(np.asarray(lt.omega2))
    fast = 2 * np.pi / np.abs(np.asarray(lt.omega1))
    mean_r = np.full(t.shape, np.nan)
    mean_u = np.full(t.shape, np.nan)
    for col, out in ((0, mean_r), (1, mean_u)):
        # One fast period, then twice one slow period (a triangular slow window): each
        # boxcar removes its own mode, the second slow pass what the slowly changing
        # precession frequency leaves of it.
        y, ok = yaw[:, col], np.ones(n, bool)
        for w in (fast[:n], window[:n], window[:n]):
            m = np.full(n, np.nan)
            m[ok] = _running_mean(tv[ok], y[ok], w[ok])
            y, ok = m, np.isfinite(m)
        out[:n] = y
    return ReposeHistory(
        time=solution.time,
        valid=solution.valid,
        mach=mach,
        roll_rate=solution.roll_rate,
        path_angle_rate=gdot,
        sg=lt.sg,
        omega1=lt.omega1,
        omega2=lt.omega2,
        lambda1=lt.lambda1_time,
        lambda2=lt.lambda2_time,
        k4_right=-jnp.real(k4),
        k4_up=jnp.imag(k4),
        approx_right=-jnp.real(approx),
        approx_up=jnp.imag(approx),
        eq9_right=-eq9,
        mean_right=jnp.asarray(mean_r),
        mean_up=jnp.asarray(mean_u),
        window=jnp.asarray(window),
    )


def drift_estimate(config: SixDofConfiguration, solution: SixDofSolution, elevation: float) -> dict:
    """Eq. 17 drift of a 6-DOF shot against the 6-DOF's own drift.

    `𝔇 = p I_x (sin γ₀)^{3/2}(2gR)^{1/2}(cos γ₀)^{1/2}/[W (X_cg − X_cp)]` with
    `W = m g`, R the 6-DOF's range, γ₀ = `elevation` (rad), and time averages over the
    flight of p and of the static margin `X_cg − X_cp = d C_Mα/C_Lα` at the local Mach
    number (module docstring). The sign is that of p (right-hand twist drifts right).

    **Returns:** `{"eq17": m, "six_dof": m, "relative_error": (eq17 − six_dof)/six_dof,
    "mean_roll_rate": rad/s, "static_margin": m, "dD_dIx": m/(kg m²)}` where `dD_dIx` is
    eq. 18's `C = 𝔇/I_x`.
    """
    valid = np.asarray(solution.valid)
    n = int(valid.sum())
    t = np.asarray(solution.time)[:n]
    mach = np.asarray(solution.mach)[:n]
    ae = config.aero
    cd0 = np.asarray(jax.vmap(lambda m: _c(ae.CD, m))(mach))
    if ae.CLa is None:
        cla = np.asarray(jax.vmap(lambda m: _c(ae.CNa, m))(mach)) - cd0
    else:
        cla = np.asarray(jax.vmap(lambda m: _c(ae.CLa, m))(mach))
    cma = np.asarray(jax.vmap(lambda m: _c(ae.Cma, m))(mach))
    d = float(config.vehicle.diameter)
    margin_t = d * cma / cla
    p_t = np.asarray(solution.roll_rate)[:n]

    def mean(y):
        return float(np.trapezoid(y, t) / (t[-1] - t[0]))

    p_mean, margin = mean(p_t), mean(margin_t)
    ix, mass = float(config.vehicle.Ix), float(config.vehicle.mass)
    rng = float(solution.range)
    est = float(
        vacuum_drift(p_mean, ix, mass, margin, rng, float(elevation), gravity=float(config.gravity))
    )
    six = float(solution.drift)
    return {
        "eq17": est,
        "six_dof": six,
        "relative_error": (est - six) / six,
        "mean_roll_rate": p_mean,
        "static_margin": margin,
        "dD_dIx": est / ix,
    }

"""Lunar circular motion under cubic static and side moments (polar-equations report §V.B).

The report's eqs. 54–55: the Euler-angle polar equations (α_t = α, ψ the rotation of the
angle-of-attack plane; s in calibers) of a lunar motion, p̄ = ψ' cos α (the body does not
roll relative to the angle-of-attack plane), with separate damping H₁ in the
angle-of-attack plane and H₂ normal to it (the circular-motion damping), and cubic static
(m) and side (n) moments:

    α'' − ψ'² sin α cos α (1 − r) + H₁α' − (m_α + m₂α²) α = 0
    ψ'' sin α + ψ'α' cos α (2 − r) + H₂ψ' sin α − (n_α + n₂α²) α = 0

with r = I_x/I and m, n the moments per I (V/d)² (m_α = (ρSd³/2I) C_mα, …; per rad, per
rad³). The geometric nonlinearity (sin α, cos α exact) is what makes a LINEAR side moment
produce a finite circular motion: with sin α → α, cos α → 1 the amplitude factors out.
"""

import dataclasses
import math
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float
from scipy.optimize import brentq

from .._custom_types import RealScalarLike


class SideMomentCoefficients(eqx.Module):
    """Coefficients of the report's eqs. 54–55 (per caliber; nondimensional).

    - `m_alpha`, `m2`: static moment (ρSd³/2I)(C_mα + C_m2 α²), per rad and per rad³;
      m_alpha < 0 is statically stable.
    - `n_alpha`, `n2`: side moment (ρSd³/2I)(C_nα + C_n2 α²) in the Magnus plane.
    - `h1`, `h2`: damping in and normal to the angle-of-attack plane, per caliber.
    - `inertia_ratio`: r = I_x/I.

    (Floats or 0-d arrays; `side_moment_integrate` passes them as traced arrays.)
    """

    m_alpha: float
    n_alpha: float
    h1: float
    h2: float
    inertia_ratio: float
    m2: float = 0.0
    n2: float = 0.0


def side_moment_rhs(
    s: RealScalarLike, y: Float[ArrayLike, " 4"], c: SideMomentCoefficients
) -> Float[Array, " 4"]:
    """d/ds of (α, α', ψ, ψ'), eqs. 54–55 (α = α_t in rad, ψ in rad, s in calibers)."""
    a, da, _psi, dpsi = y[0], y[1], y[2], y[3]
    sa, ca = jnp.sin(a), jnp.cos(a)
    r = c.inertia_ratio
    d2a = dpsi**2 * sa * ca * (1 - r) - c.h1 * da + (c.m_alpha + c.m2 * a**2) * a
    d2psi = (-dpsi * da * ca * (2 - r) - c.h2 * dpsi * sa + (c.n_alpha + c.n2 * a**2) * a) / sa
    return jnp.stack([da, d2a, dpsi, d2psi])


@dataclasses.dataclass(frozen=True)
class SideMomentCircularMotion:
    """One steady lunar circular motion of eqs. 54–55.

    - `alpha0` (rad), `psi_rate0` (rad/cal): eqs. 56–57, solved exactly.
    - `char_coeffs`: (B, C, D) of λ³ + Bλ² + Cλ + D (eq. 60, A = 1), `eigenvalues`.
    - `stable_routh`: B > 0, D > 0, BC − D > 0.
    - `amplitude_rate_slope`: dλ/dα at α₀ of the amplitude-plane rate λ(α) (see
      [`side_moment_amplitude_rate`]); `stable_amplitude`: slope < 0 (the quasi-linear
      criterion: a one-mode limit cycle is stable when the amplitude rate falls through 0).
    """

    alpha0: float
    psi_rate0: float
    char_coeffs: tuple[float, float, float]
    eigenvalues: np.ndarray
    stable_routh: bool
    amplitude_rate_slope: float
    stable_amplitude: bool


def _static(c, a):
    return (c.m_alpha + c.m2 * a**2) * a


def _side(c, a):
    return (c.n_alpha + c.n2 * a**2) * a


def _existence(c, a):
    # (56) with ψ'₀ from (57) substituted, times H₂² sin α / α (both > 0 on (0, π/2)):
    # (n(α)α)² cos α (1 − r) + m(α) H₂² sin²α · … written without division by zero.
    return _side(c, a) ** 2 * math.cos(a) * (1 - c.inertia_ratio) + _static(
        c, a
    ) * c.h2**2 * math.sin(a)


def side_moment_characteristic(
    c: SideMomentCoefficients, alpha0: float, psi_rate0: float
) -> tuple[RealScalarLike, RealScalarLike, RealScalarLike]:
    """(B, C, D) of eq. 60 at a circular motion: the report's A = 1, B = H₁ + H₂,
    C = H₁H₂ + J + Lψ'₀ cos α₀ (2 − r), D = JH₂ + KL with
    J = −ψ'₀² cos 2α₀ (1 − r) − (m_α + 3m₂α₀²), K = H₂ψ'₀ cos α₀ − (n_α + 3n₂α₀²),
    L = 2ψ'₀ cos α₀ (1 − r). (The OCR'd C reads "L(ψ'₀ cos α · Y₂ − I_x/I)"; the form here
    is the determinant of the linearised eqs. 54–55, checked against `jax.jacfwd`.)"""
    r, a, w = c.inertia_ratio, alpha0, psi_rate0
    j = -(w**2) * math.cos(2 * a) * (1 - r) - (c.m_alpha + 3 * c.m2 * a**2)
    k = c.h2 * w * math.cos(a) - (c.n_alpha + 3 * c.n2 * a**2)
    ell = 2 * w * math.cos(a) * (1 - r)
    return c.h1 + c.h2, c.h1 * c.h2 + j + ell * w * math.cos(a) * (2 - r), j * c.h2 + k * ell


def side_moment_amplitude_rate(c: SideMomentCoefficients, alpha: float) -> float:
    """The amplitude-plane rate λ(α) = α'/α of a one-mode (circular) motion, per caliber.

    Quasi-linear reduction (Murphy's amplitude-plane method applied to eqs. 54–55): the
    angle-of-attack plane turns at the circular rate ψ' = ω(α) of eq. 56,
    ω² = −m(α)α / (sin α cos α (1 − r)), while α drifts slowly (α'' and H₁α' dropped);
    eq. 55 with ψ'' = ω_α α' then gives
    α' [ω_α sin α + ω cos α (2 − r)] = n(α)α − H₂ ω sin α. The branch of ω takes the sign
    of the side moment (ω > 0 for n > 0, the lunar sense of a positive spin)."""

    def omega(x):
        w2 = -_static(c, x) / (math.sin(x) * math.cos(x) * (1 - c.inertia_ratio))
        return math.copysign(math.sqrt(max(w2, 0.0)), _side(c, x))

    h = 1e-6 * alpha
    w = omega(alpha)
    dw = (omega(alpha + h) - omega(alpha - h)) / (2 * h)
    den = dw * math.sin(alpha) + w * math.cos(alpha) * (2 - c.inertia_ratio)
    if den == 0.0:
        return math.nan
    return (_side(c, alpha) - c.h2 * w * math.sin(alpha)) / (alpha * den)


def side_moment_circular_motions(
    c: SideMomentCoefficients, *, samples: int = 20000
) -> list[SideMomentCircularMotion]:
    """Every lunar circular motion of eqs. 54–55 with 0 < α₀ < π/2.

    Roots of (56) with (57) substituted, bracketed on `samples` points and refined by
    Brent's method; ψ'₀ = n(α₀)α₀/(H₂ sin α₀) (eq. 57). Needs m(α) < 0 there (56) and
    H₂ ≠ 0. With n₂ = m₂ = 0 the root solves α₀/tan α₀ = −m_α H₂²/(n_α²(1 − r)) (the
    report's eq. 14 in this damping form): it exists iff n_α² (1 − r) > −m_α H₂².
    """
    if c.h2 == 0.0:
        raise ValueError("h2 = 0: eq. 57 then has no circular solution; give h2 ≠ 0.")
    grid = np.linspace(1e-6, math.pi / 2 - 1e-6, samples)
    vals = np.array([_existence(c, a) for a in grid])
    out = []
    for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        a0 = brentq(lambda a: _existence(c, a), grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
        if _static(c, a0) >= 0:
            continue  # (56) needs ψ'² > 0
        w0 = _side(c, a0) / (c.h2 * math.sin(a0))
        b, cc, d = side_moment_characteristic(c, a0, w0)
        eig = np.roots([1.0, b, cc, d])
        h = 1e-5 * a0
        slope = side_moment_amplitude_rate(c, a0 + h) - side_moment_amplitude_rate(c, a0 - h)
        slope /= 2 * h
        out.append(
            SideMomentCircularMotion(
                alpha0=float(a0),
                psi_rate0=float(w0),
                char_coeffs=(float(b), float(cc), float(d)),
                eigenvalues=eig,
                stable_routh=bool(b > 0 and d > 0 and b * cc - d > 0),
                amplitude_rate_slope=float(slope),
                stable_amplitude=bool(slope < 0),
            )
        )
    return out


def side_moment_jacobian(
    c: SideMomentCoefficients, alpha0: float, psi_rate0: float
) -> Float[np.ndarray, "3 3"]:
    """`jax.jacfwd` of eqs. 54–55 in the state (α, α', ψ') at the circular motion."""

    def f(x):
        y = jnp.stack([x[0], x[1], 0.0 * x[0], x[2]])
        d = side_moment_rhs(0.0, y, c)
        return jnp.stack([d[0], d[1], d[3]])

    x0 = jnp.asarray([alpha0, 0.0, psi_rate0], dtype=jnp.result_type(float))
    return np.asarray(jax.jacfwd(f)(x0))


def _rhs_with_bounds(s, y, args):
    return side_moment_rhs(s, y, args[0])


def _leaves_bounds(t, y, args, **kwargs):
    return (y[0] < args[1][0]) | (y[0] > args[1][1])


def side_moment_integrate(
    c: SideMomentCoefficients,
    y0: Float[ArrayLike, " 4"] | Sequence[RealScalarLike],
    duration_cal: float,
    n_save: int = 2000,
    *,
    alpha_bounds: tuple[float, float] = (1e-3, math.pi - 1e-3),
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 2_000_000,
) -> tuple[Float[np.ndarray, " n_save"], Float[np.ndarray, "n_save 4"], bool]:
    """Integrate eqs. 54–55 (diffrax Tsit5, PID control) from y0 = (α, α', ψ, ψ').

    Returns `(s, y, left)`: `y` of shape (n_save, 4), inf after a stop; `left` is True
    when α left `alpha_bounds` (rad) and the run stopped there (eq. 55 divides by sin α, so
    the bounds must lie inside (0, π))."""
    bounds = jnp.asarray(alpha_bounds, dtype=jnp.result_type(float))

    real = jnp.result_type(float)
    t1 = jnp.asarray(duration_cal, dtype=real)
    ts = jnp.linspace(0.0, t1, n_save)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs_with_bounds),
        diffrax.Tsit5(),
        jnp.asarray(0.0, dtype=real),
        t1,
        None,
        jnp.asarray(y0, dtype=real),
        # Traced arguments: one compilation serves every coefficient set and bound.
        args=(jax.tree.map(lambda v: jnp.asarray(v, dtype=real), c), bounds),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        event=diffrax.Event(_leaves_bounds),
        throw=False,
    )
    left = bool(sol.result == diffrax.RESULTS.event_occurred)
    if not left and sol.result != diffrax.RESULTS.successful:
        raise RuntimeError(f"side-moment integration failed: {sol.result}")
    return np.asarray(ts), np.asarray(sol.ys), left

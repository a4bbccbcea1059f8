"""Yaw at (or near) fundamental resonance, p ≈ ω₁: eqs. 3.20–3.28 and the phase plane of
Fig. 11."""

import functools

import diffrax
import jax
import jax.numpy as jnp
from jax import Array
from jaxtyping import Complex

from .._custom_types import (
    ComplexScalarLike,
    ComplexVector,
    FloatScalar,
    FloatVector,
    RealScalarLike,
)
from .._parameters import NondimensionalParameters
from .multiple_scales import (
    cubic_correction,
    initial_modes,
    modal_frequencies,
    resonant_gain,
    resonant_spin,
    solve_slow_flow,
)

_SKIP = ((3, 0),)


def _resonance_data(params, pbar, exact):
    w1, w2 = modal_frequencies(params, pbar, exact=exact)
    lam1 = -jnp.imag(w1)
    detune = pbar - jnp.real(w1)
    g1 = resonant_gain(params, pbar, mode=1, exact=exact)
    return w1, w2, lam1, detune, g1


def nutation_slow_flow(
    B: ComplexScalarLike,
    lam1: RealScalarLike,
    detune: RealScalarLike,
    g1: ComplexScalarLike,
    phase0: ComplexScalarLike,
) -> Complex[Array, ""]:
    """`B'` of the rotating nutation amplitude `B = K₁ e^{−iΔs}` (eq. 3.21, detuned).

    `B' = (λ₁ − iΔ) B + g₁ e^{4iφ₀} B̄³` with the detuning `Δ = p̄ − ω₁`; the nutation mode is
    `B e^{ip̄ s}`. At `Δ = 0` this is eq. 3.21 solved for `dK₁/dT₂`.
    """
    return (lam1 - 1j * detune) * B + g1 * phase0 * jnp.conj(B) ** 3


@functools.partial(jax.jit, static_argnames=("exact", "order", "rtol", "atol"))
def resonant_yaw(
    params: NondimensionalParameters,
    roll_rate: RealScalarLike,
    K1: ComplexScalarLike,
    K2: ComplexScalarLike,
    t: FloatVector | RealScalarLike,
    *,
    roll_angle: RealScalarLike = 0.0,
    exact: bool = True,
    order: int = 3,
    rtol: float = 1e-10,
    atol: float = 1e-14,
) -> ComplexVector:
    """Yaw at constant spin near fundamental resonance p ≈ ω₁ (eqs. 3.20–3.25).

    The nutation vector obeys the resonant slow flow (eq. 3.21, here with the detuning
    `Δ = p̄ − ω₁` kept so the same formula holds near resonance):
    `K₁' = λ₁K₁ + g₁ e^{4iφ₀} K̄₁³ e^{4iΔs}` (integrated with diffrax, in arclength); the
    precession vector decays linearly (eq. 3.22); the remaining three cubic combinations
    `n₁ = 4ω₁ − 3ω₂`, `n₂ = 2ω₁ − ω₂`, `n₃ = 3ω₁ − 2ω₂` (eq. 3.24) give ξ₃.

    Paper correction: eq. 3.23 (and so 3.25) has the wrong sign: with eq. 3.17's
    convention `ξ₃ = −χ₁ e^{4iφ₀} Σ C/(n² − P₀n + ω₀²)`; the sign here was confirmed by the
    O(ε⁵) convergence to the integrated model (`tests/test_multiple_scales.py`).

    **Arguments:** as [`jaxflight.nonresonant_yaw`][]; `roll_rate` should be near the
    resonant spin (see [`jaxflight.resonant_initial_modes`][] to match an initial state).
    `rtol`, `atol`: tolerances of the slow-flow integration. `order=1` omits ξ₃.

    **Returns:** complex angle of attack ξ(t), rad, non-rolling frame; NaN after the
    nutation slow flow has blown up (|K₁| > 1 rad, above the separatrix).
    """
    pbar = params.pbar_of(jnp.asarray(roll_rate, dtype=float))
    s = params.arclength_of(jnp.asarray(t, dtype=float))
    w1, w2, lam1, detune, g1 = _resonance_data(params, pbar, exact)
    phase0 = jnp.exp(4j * jnp.asarray(roll_angle, dtype=float))
    B = _integrate_nutation(jnp.asarray(K1) + 0j, s, lam1, detune, g1, phase0, rtol, atol)
    m1 = B * jnp.exp(1j * pbar * s)
    m2 = K2 * jnp.exp(1j * w2 * s)
    xi = m1 + m2
    if order >= 3:
        f1 = pbar - 1j * lam1
        x3, _ = cubic_correction(
            params,
            pbar,
            (m1, m2),
            (f1, w2),
            jnp.exp(4j * (roll_angle + pbar * s)),
            skip=_SKIP,
            exact=exact,
        )
        xi = xi + x3
    return xi


def _integrate_nutation(B0, s, lam1, detune, g1, phase0, rtol, atol):
    # diffrax's complex support is experimental: carry B and the complex args as real pairs.
    def rhs(_, y, args):
        lam, det, gr, gi, cr, ci = args
        b = y[0] + 1j * y[1]
        db = nutation_slow_flow(b, lam, det, gr + 1j * gi, cr + 1j * ci)
        return jnp.stack([jnp.real(db), jnp.imag(db)])

    ys, _ = solve_slow_flow(
        rhs,
        jnp.stack([jnp.real(B0), jnp.imag(B0)]),
        s,
        (lam1, detune, jnp.real(g1), jnp.imag(g1), jnp.real(phase0), jnp.imag(phase0)),
        rtol=rtol,
        atol=atol,
        # The cubic slow flow blows up in finite arclength above the separatrix: stop once
        # |K₁| passes 1 rad (far outside its validity); NaN from there on.
        event=diffrax.Event(lambda t, y, args, **kw: y[0] ** 2 + y[1] ** 2 > 1.0),
    )
    return ys[:, 0] + 1j * ys[:, 1]


@functools.partial(jax.jit, static_argnames=("exact",))
def resonant_initial_modes(
    params: NondimensionalParameters,
    xi0: ComplexScalarLike,
    xi_rate0: ComplexScalarLike,
    roll_rate: RealScalarLike,
    *,
    roll_angle: RealScalarLike = 0.0,
    exact: bool = True,
):
    """`(K₁, K₂)` for [`jaxflight.resonant_yaw`][] reproducing ξ(0), dξ/dt(0) (rad, rad/s)."""
    pbar = params.pbar_of(jnp.asarray(roll_rate, dtype=float))
    _, w2, lam1, _, _ = _resonance_data(params, pbar, exact)
    return initial_modes(
        params,
        xi0,
        xi_rate0,
        roll_rate,
        roll_angle,
        freqs=(pbar - 1j * lam1, w2),
        skip=_SKIP,
        exact=exact,
    )


def resonant_phase_flow(
    y: FloatVector,
    params: NondimensionalParameters,
    *,
    roll_rate: RealScalarLike | None = None,
    exact: bool = False,
) -> FloatVector:
    """The nutation slow flow at resonance in the `(k₁², β₀)` plane (eqs. 3.26–3.28).

    With `u = k₁²`, `β = 4(φ₀ − θ₁) + 4Δs` and the resonant gain `g₁`:
    `u' = 2λ₁u + 2Re(g₁e^{iβ}) u²`, `β' = 4Δ − 4Im(g₁e^{iβ}) u`. For the paper's
    `g₁ = iχ₁/(P₀ − 2ω₁)` this is eqs. 3.26–3.27 (with the factor `k₁` of the damping term,
    which the printed 3.26 has, and `dθ₁/dT₂ = χ₁k₁²cos β₀/(P₀ − 2ω₁)`). Rates per caliber.

    **Arguments:** `y = (u, β)` (rad², rad); `roll_rate` p in rad/s (default: the resonant
    spin, `Δ = 0`); `exact` as in `multiple_scales` (default the paper's coefficients).
    """
    pbar = _resonant_pbar(params, roll_rate, exact)
    _, _, lam1, detune, g1 = _resonance_data(params, pbar, exact)
    u, beta = y[0], y[1]
    ge = g1 * jnp.exp(1j * beta)
    return jnp.stack([2 * lam1 * u + 2 * jnp.real(ge) * u**2, 4 * detune - 4 * jnp.imag(ge) * u])


def _resonant_pbar(params, roll_rate, exact):
    if roll_rate is None:
        return resonant_spin(params, exact=exact)
    return params.pbar_of(jnp.asarray(roll_rate, dtype=float))


def resonant_saddle(
    params: NondimensionalParameters, *, exact: bool = False
) -> tuple[FloatScalar, FloatScalar]:
    """The saddle `(u*, β*)` of [`jaxflight.resonant_phase_flow`][] at exact resonance.

    `Im(g₁e^{iβ*}) = 0`, `Re(g₁e^{iβ*}) = |g₁|` ⇒ `β* = −arg g₁`, `u* = −λ₁/|g₁|` (positive
    for a damped nutation, λ₁ < 0). For the paper's coefficients `β* = π/2` and
    `k₁*² = λ₁(P₀ − 2ω₁)/χ₁`: nutation amplitudes above this level at the worst phase grow.
    """
    pbar = resonant_spin(params, exact=exact)
    _, _, lam1, _, g1 = _resonance_data(params, pbar, exact)
    return -lam1 / jnp.abs(g1), jnp.mod(-jnp.angle(g1), 2 * jnp.pi)


@functools.partial(jax.jit, static_argnames=("exact", "n_points"))
def resonant_separatrix(
    params: NondimensionalParameters,
    *,
    exact: bool = False,
    n_points: int = 400,
    span: RealScalarLike | None = None,
    offset: float = 1e-6,
) -> tuple[Array, Array]:
    """The separatrix of Fig. 11: the stable manifold of the resonant saddle.

    Integrated backward in arclength (fixed-step RK4 in `lax.scan`, jittable) from the saddle
    along both directions of its stable eigenvector (the eigenvector of `jax.jacfwd` of
    [`jaxflight.resonant_phase_flow`][] with the negative eigenvalue). Initial conditions
    below it (smaller `k₁²` at the same `β₀`) decay; above it the nutation grows.

    **Arguments:** `n_points` per branch; `span`: backward arclength per branch, calibers
    (default `4/|λ₁|`); `offset`: initial distance from the saddle (relative).

    **Returns:** `(u, β)`, each of shape (2, n_points): `k₁²` (rad²) and `β₀` (rad) along the
    two branches, starting at the saddle.
    """
    pbar = resonant_spin(params, exact=exact)
    _, _, lam1, _, _ = _resonance_data(params, pbar, exact)
    u0, b0 = resonant_saddle(params, exact=exact)
    y0 = jnp.stack([u0, b0])

    def field(y):
        return resonant_phase_flow(y, params, roll_rate=params.roll_rate_of(pbar), exact=exact)

    jac = jax.jacfwd(field)(y0)
    evals, evecs = jnp.linalg.eig(jac)
    idx = jnp.argmin(jnp.real(evals))
    v = jnp.real(evecs[:, idx])
    v = v / jnp.linalg.norm(v / jnp.stack([u0, 1.0]))
    total = 4.0 / jnp.abs(lam1) if span is None else span
    h = -total / (n_points - 1)

    def rk4(y, _):
        k1 = field(y)
        k2 = field(y + 0.5 * h * k1)
        k3 = field(y + 0.5 * h * k2)
        k4 = field(y + h * k3)
        yn = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        yn = jnp.stack([jnp.maximum(yn[0], 0.0), yn[1]])
        return yn, yn

    scale = jnp.stack([u0, 1.0])
    branches = []
    for sign in (1.0, -1.0):
        start = y0 + sign * offset * v * scale
        _, ys = jax.lax.scan(rk4, start, None, length=n_points - 1)
        branches.append(jnp.concatenate([y0[None], ys], axis=0))
    out = jnp.stack(branches)
    return out[..., 0], out[..., 1]

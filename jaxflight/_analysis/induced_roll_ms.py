"""Induced rolling motion under prescribed epicyclic yaw: eqs. 4.9–4.21 (ch. IV).

The yaw is `ξ = K₁e^{iψ₁} + K₂e^{iψ₂}` with constant `K_j` and `ψ_j' = ω_j(p̄)` (the
[`jaxflight.InducedRoll`][] model). Then
`Im(ξ⁴e^{−4iφ}) = Σ_{a+b=4} Im(C_ab e^{iΦ_ab})`, `C_ab = binom(4,a) K₁^a K₂^b`,
`Φ_ab = aψ₁ + bψ₂ − 4φ`, `Φ_ab' = Ω_ab = aω₁ + bω₂ − 4p̄`. Each term is singular at
`p̄ = (aω₁ + bω₂)/4`: `ω₁` (a=4), `(3ω₁+ω₂)/4` (one-half resonance, a=3),
`(ω₁+ω₂)/2 ≈ 0` (zero spin, a=2, eq. 4.12) and two negative-spin rates (a=1, 0).
"""

import functools

import jax
import jax.numpy as jnp
from jaxtyping import ArrayLike, Float

from .._custom_types import ComplexScalarLike, FloatScalar, FloatVector, RealScalarLike
from .._parameters import NondimensionalParameters
from .multiple_scales import solve_slow_flow

_TERMS = ((4, 0, 1.0), (3, 1, 4.0), (2, 2, 6.0), (1, 3, 4.0), (0, 4, 1.0))


def _rates(params, pbar):
    return params.epicyclic_rates(pbar)


def _omegas(params, pbar):
    w1, w2 = _rates(params, pbar)
    return jnp.stack([a * w1 + b * w2 - 4 * pbar for a, b, _ in _TERMS])


def _singular(params, pbar):
    w1, w2 = _rates(params, pbar)
    return jnp.stack([(a * w1 + b * w2) / 4 for a, b, _ in _TERMS])


def _active(params, pbar, matched, blend=2.0):
    """Weights `w_ab ∈ [0, 1]` of the terms carried in the slow flow (1 at their singular spin).

    The paper matches resonant and nonresonant solutions at points midway between singular
    roll rates. A hard switch makes the approximate roll rate jump there by the oscillation
    `p̄₂` of the term that changes sides (≈ 15 % of the induced-roll effect for Table 1), so
    the partition is made smooth: `w = exp(−(Ω_ab/Ω_c)²)` with `Ω_c = blend · ω₁(p̄)` (a
    term is in the slow flow within about ±blend·ω₁/4 of its singular spin). Away from the
    singular rates both representations of a term are valid, and `p̄₀ + Σ(1 − w)p̄₂` then
    solves eq. 4.1 up to O(ε⁸) and terms ∝ `w' p̄₀' p̄₂` and `∂p̄₂/∂p̄₀ · p̄₀'`, which the
    ordering takes as small (spin-up slow against the phase rates Ω) but which are not for
    Table 1 spun up to 3ω₁ (`4p̄₀'/Ω² ≈ 0.7`): measured error ≈ 5 % of the induced-roll
    effect with `blend = 2`, 24 % with the paper-like narrow `blend = 0.5`.
    """
    if not matched:
        return jnp.zeros(len(_TERMS))
    w1, _ = _rates(params, pbar)
    return jnp.exp(-((_omegas(params, pbar) / (blend * w1)) ** 2))


def induced_roll_slow_flow(
    pbar0: RealScalarLike,
    phases: Float[ArrayLike, " terms"],
    params: NondimensionalParameters,
    amps: tuple[Float[ArrayLike, " terms"], Float[ArrayLike, " terms"]],
    *,
    matched: bool = True,
    blend: RealScalarLike = 2.0,
) -> FloatScalar:
    """`p̄₀'` of the slow spin (eqs. 4.9, 4.13, 4.16, 4.18, 4.21), per caliber².

    `p̄₀' = k_a⁻²(C*_ℓ0 + C*_ℓp p̄₀) + C*_D p̄₀ + σ₁ |C_r| sin(Φ_r + arg C_r)` with
    `σ₁ = k_a⁻² C*_ℓγδ⁴`, summed over the terms near their singular spin with the weights
    of `_active` (one term at a time, in practice); nonresonant (eq. 4.9) when
    `matched=False`. Near `p̄ = ω₁` this is eq. 4.21:
    `σ₁k₁⁴ sin 4(θ₁ − φ₀ − λT₂)` with `Φ = 4(ψ̂₁ − φ)` and the detuning `λ = p̄₀ − ω₁`.
    """
    absc, argc = amps
    drive = params.ka2 * (params.Cl0 + params.Clp * pbar0) + params.CD * pbar0
    w = _active(params, pbar0, matched, blend)
    induced = params.ka2 * params.Clgd4 * jnp.sum(w * absc * jnp.sin(phases + argc))
    return drive + induced


@functools.partial(jax.jit, static_argnames=("matched", "rtol", "atol"))
def induced_roll_rate(
    params: NondimensionalParameters,
    K1: ComplexScalarLike,
    K2: ComplexScalarLike,
    t: FloatVector,
    *,
    roll_rate0: RealScalarLike = 0.0,
    roll_angle0: RealScalarLike = 0.0,
    matched: bool = True,
    blend: RealScalarLike = 2.0,
    rtol: float = 1e-9,
    atol: float = 1e-12,
):
    """Roll rate under prescribed epicyclic yaw by multiple scales (eqs. 4.9–4.21).

    `p̄ = p̄₀(s) + p̄₂(s)`: the slow spin `p̄₀` obeys [`jaxflight.induced_roll_slow_flow`][] (integrated
    with diffrax together with the five phases `Φ_ab`); the other four terms give the
    oscillation `p̄₂ = −σ₁ Σ |C_ab| cos(Φ_ab + arg C_ab)/Ω_ab` (eq. 4.10 / 4.15 / 4.17 /
    4.19). `matched=True` gives the paper's "matched" solution through resonance
    (eq. 4.20–4.21: each singular term is switched into the slow flow while `p̄₀` is nearer
    its singular rate than any other); `matched=False` gives the nonresonant eq. 4.11,
    valid only away from the singular rates.

    Paper corrections: eq. 4.14 should read `e^{2i(ψ₁ + ψ₂ − 2φ)}` (not `ψ₁ − ψ₂`); the
    zero-spin singular rate in the text after 4.15 is `(ω₁ + ω₂)/2`, not `ω₁ + ω₂`; eq. 4.19
    lacks the factor σ₁ on its last two terms; eq. 4.11 writes `e^{σ₂T₂}` terms that
    solve eq. 4.9 (not eq. 4.7).

    **Arguments:**

    - `params`: [`jaxflight.NondimensionalParameters`][] (constant speed).
    - `K1`, `K2`: constant nutation and precession modal vectors, rad (ψ_j(0) = 0).
    - `t`: increasing times, s, starting at 0.
    - `roll_rate0`: p(0), rad/s. `roll_angle0`: φ(0), rad.
    - `matched`, `rtol`, `atol`: see above; tolerances of the slow-flow integration.
    - `blend`: width of the matching partition (see `_active`; the paper switches midway
      between singular rates, which `blend → 0.5` with a hard switch resembles).

    **Returns:** `(p, p0)`: the roll rate p(t) and its slow part p₀(t), rad/s.
    """
    s = params.arclength_of(jnp.asarray(t, dtype=float))
    k1c, k2c = jnp.asarray(K1) + 0j, jnp.asarray(K2) + 0j
    coeffs = jnp.stack([m * k1c**a * k2c**b for a, b, m in _TERMS])
    amps = (jnp.abs(coeffs), jnp.angle(coeffs))
    sig = params.ka2 * params.Clgd4
    phases0 = -4 * jnp.asarray(roll_angle0, dtype=float) * jnp.ones(len(_TERMS))

    def oscillation(pbar0, phases):
        w = _active(params, pbar0, matched, blend)
        om = _omegas(params, pbar0)
        # (1 − w)/Ω → 0 at Ω = 0 for the matched weights; exactly at a singular spin the
        # nonresonant solution (matched=False) drops the singular term instead of dividing
        # by zero (a NaN would only burn the slow-flow solver's step budget).
        om = jnp.where(om == 0, jnp.inf, om)
        return -sig * jnp.sum((1 - w) * amps[0] * jnp.cos(phases + amps[1]) / om, axis=0)

    pbar_init = params.pbar_of(jnp.asarray(roll_rate0, dtype=float))
    # p̄(0) = p̄₀(0) + p̄₂(0): two fixed-point passes match the initial roll rate.
    pbar0_init = pbar_init
    for _ in range(2):
        pbar0_init = pbar_init - oscillation(pbar0_init, phases0)

    def rhs(_, y, args):
        pbar0, phases = y[0], y[1:]
        dp = induced_roll_slow_flow(pbar0, phases, params, amps, matched=matched, blend=blend)
        return jnp.concatenate([dp[None], _omegas(params, pbar0)])

    ys, _ = solve_slow_flow(
        rhs, jnp.concatenate([pbar0_init[None], phases0]), s, rtol=rtol, atol=atol
    )
    pbar0 = ys[:, 0]
    osc = jax.vmap(oscillation)(pbar0, ys[:, 1:])
    return params.roll_rate_of(pbar0 + osc), params.roll_rate_of(pbar0)

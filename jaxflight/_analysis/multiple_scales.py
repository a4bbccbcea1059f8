"""Shared pieces of the multiple-scales approximations (cruciform paper ch. III–V).

Everything here works in Murphy variables: arclength `s` in calibers, rates per caliber,
`p̄ = p d/V`. The yaw approximations are built from three ingredients, each available in
two flavours selected by the keyword `exact`:

- the **modal frequencies** `w̃_j = ω_j − iλ_j` (rad/cal, so a mode is `K_j e^{i w̃_j s}`,
  nutation j = 1, precession j = 2);
- the **cubic response** `G(ν)`: the yaw produced by the Maple–Synge forcing
  `c₃ = conj(ξ)³ e^{4iφ}` (see [`jaxflight.cubic_term`][]) at the complex frequency `ν`;
- the **resonant gain** `g_j`: how a stationary part of `c₃ e^{−iω_j s}` drives `K_j'`.

`exact=False` gives the paper's formulas: eq. 3.8 for `ω_j`, eqs. 3.13–3.14 (i.e.
`λ_j = (Hω_j − PT)/(P − 2ω_j)`) for the damping, `G(ν) = −R/(ν² − Pν + M)` (eq. 3.17),
`g₁ = iR/(P − 2ω₁)` (eq. 3.21); these keep only the moment cubic `R` of eq. 2.20 (the
paper's ch. III approximations drop `iPS_γ` and the `3C*_Nγδ²` lift term).
`exact=True` (default) gives the same construction on the *first-order (ξ, μ) system that
jaxflight integrates* ([`jaxflight.yaw_rates`][]): `w̃_j` are the eigenvalues of its linear
part, `G` is its exact frequency response to the cubic force *and* moment (so the lift term
`C*_Nγδ²` and the `C*_Nα C*_mq` coupling dropped in eq. 2.20 are kept), and `g_j` is the
modal projection of that forcing. With `exact=True` the approximations converge to the
numerical models at the rate the ordering predicts; with `exact=False` they carry an
additional O(ε) error that grows like `C*² s` (≈ 0.1 % of the Table 1 restoring moment).
"""

import diffrax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float, Inexact

from .._custom_types import FloatScalar, RealScalarLike
from .._models._equations import rate_from_xi_rate
from .._parameters import NondimensionalParameters
from .critical import resonance_pbar
from .linear_theory import exact_exponents, linear_matrix, murphy_coefficients

# Terms of conj(ξ₁)³ = Σ binom · conj(m₁)^a conj(m₂)^b: (a, b, multiplicity).
CUBIC_TERMS = ((3, 0, 1.0), (2, 1, 3.0), (1, 2, 3.0), (0, 3, 1.0))


def cubic_moment(params: NondimensionalParameters):
    """`R = −k_t⁻² C*_mγδ²` (eq. 2.24), per caliber: the paper's cubic moment coefficient."""
    return -params.kt2 * params.Cmgd2


def cubic_forcing_vector(params: NondimensionalParameters):
    """`f`: the (ξ, μ) forcing per unit `c₃ = conj(ξ)³ e^{4iφ}` in [`jaxflight.yaw_rates`][]."""
    f0 = params.CNgd2 + 0j
    f1 = 1j * params.kt2 * (params.Cmgd2 - params.Cmad * params.CNgd2)
    f0, f1 = jnp.broadcast_arrays(f0, f1)
    return jnp.stack([f0, f1], -1)


def modal_frequencies(
    params: NondimensionalParameters,
    pbar: RealScalarLike | Float[ArrayLike, "..."],
    *,
    exact: bool = True,
) -> tuple[Complex[Array, "..."], Complex[Array, "..."]]:
    """Complex modal frequencies `(w̃₁, w̃₂)`, `w̃_j = ω_j − iλ_j`, rad/cal.

    A free mode is `K_j e^{i w̃_j s}`: `ω_j` its rate (eq. 3.8), `λ_j` its damping exponent
    per caliber (eqs. 3.13–3.14, with the missing factor `k_j` restored:
    `dk_j/dT₂ = −(μ₁ω_j + μ₂) k_j/(P₀ − 2ω_j)`). `exact=True`: `w̃_j = −iσ_j` with the
    exact exponents of [`jaxflight.exact_exponents`][] (the eigenvalues of
    `linear_matrix`); j = 1 is the nutation (the larger rate).
    """
    if exact:
        s1, s2 = exact_exponents(params, pbar)
        return -1j * s1, -1j * s2
    big_p, m, h, t = murphy_coefficients(params, pbar)
    root = jnp.sqrt(jnp.maximum(big_p**2 - 4 * m, 0.0))
    out = []
    for w in (0.5 * (big_p + root), 0.5 * (big_p - root)):
        lam = (h * w - big_p * t) / (big_p - 2 * w)
        out.append(w - 1j * lam)
    return tuple(out)


def _right_vectors(params, pbar, w1, w2, exact):
    """Columns `r_j` of the modal matrix with ξ-component 1 (state (ξ, μ) or (ξ, ξ'))."""
    if exact:
        a = params.CNa - params.CD
        # First row of J: σξ = iμ − aξ with σ = i w̃.
        return -1j * (1j * w1 + a), -1j * (1j * w2 + a)
    return 1j * jnp.real(w1), 1j * jnp.real(w2)


def modal_amplitudes(params, pbar, state, *, exact: bool = True):
    """`(K₁, K₂)` with `state = K₁ r₁ + K₂ r₂`; `state = (ξ, μ)` if exact else `(ξ, ξ')`."""
    w1, w2 = modal_frequencies(params, pbar, exact=exact)
    m1, m2 = _right_vectors(params, pbar, w1, w2, exact)
    x, y = state
    k1 = (m2 * x - y) / (m2 - m1)
    return k1, x - k1


def cubic_response(
    params: NondimensionalParameters,
    pbar: RealScalarLike | Float[ArrayLike, "..."],
    nu: Inexact[ArrayLike, "..."],
    *,
    exact: bool = True,
) -> tuple[Complex[Array, "..."], Complex[Array, "..."]]:
    """State response `(ξ̂, ŷ)` to the forcing `c₃ = e^{iνs}` (particular solution).

    `exact=True`: `(iν − J)⁻¹ f` for the first-order system, `ŷ = μ̂`. `exact=False`: the
    paper's `ξ̂ = −R/(ν² − Pν + M)` at the real part of `ν` (eq. 3.17; `ω₀² → M` in
    arclength), `ŷ = iν ξ̂ = ξ̂'`.
    """
    if exact:
        jm = linear_matrix(params, pbar)
        f = cubic_forcing_vector(params)
        a00 = 1j * nu - jm[..., 0, 0]
        a01 = -jm[..., 0, 1]
        a10 = -jm[..., 1, 0]
        a11 = 1j * nu - jm[..., 1, 1]
        det = a00 * a11 - a01 * a10
        x = (a11 * f[..., 0] - a01 * f[..., 1]) / det
        y = (a00 * f[..., 1] - a10 * f[..., 0]) / det
        return x, y
    big_p, m, _, _ = murphy_coefficients(params, pbar)
    r = cubic_moment(params)
    nr = jnp.real(nu)
    x = -r / (nr**2 - big_p * nr + m) + 0j
    return x, 1j * nu * x


def resonant_gain(
    params: NondimensionalParameters,
    pbar: RealScalarLike | Float[ArrayLike, "..."],
    *,
    mode: int = 1,
    exact: bool = True,
) -> Complex[Array, "..."]:
    """`g_j`: `K_j' = λ_j K_j + g_j · [stationary part of c₃ e^{−iω_j s}]`.

    Paper (eq. 3.21, secular condition of eq. 3.20): `g₁ = iR/(P₀ − 2ω₁)`. Exact: the j-th
    modal component of the forcing vector `cubic_forcing_vector`.
    """
    w1, w2 = modal_frequencies(params, pbar, exact=exact)
    if exact:
        m1, m2 = _right_vectors(params, pbar, w1, w2, True)
        f = cubic_forcing_vector(params)
        g1 = (m2 * f[..., 0] - f[..., 1]) / (m2 - m1)
        g2 = f[..., 0] - g1
        return g1 if mode == 1 else g2
    big_p = murphy_coefficients(params, pbar)[0]
    w = jnp.real(w1 if mode == 1 else w2)
    return 1j * cubic_moment(params) / (big_p - 2 * w)


def cubic_correction(params, pbar, modes, freqs, phase4, *, skip=(), exact: bool = True):
    """ξ₃ (and its second state component) from the non-secular cubic terms (eqs. 3.17, 3.23).

    `modes = (m₁, m₂)`: the current complex mode values `K_j e^{i w̃_j s}`; `freqs`: their
    complex frequencies; `phase4 = e^{4iφ}`; `skip`: the `(a, b)` terms treated as secular.
    """
    m1, m2 = modes
    f1, f2 = freqs
    x = 0j
    y = 0j
    for a, b, mult in CUBIC_TERMS:
        nu = 4 * pbar - a * jnp.conj(f1) - b * jnp.conj(f2)
        amp = mult * jnp.conj(m1) ** a * jnp.conj(m2) ** b * phase4
        if (a, b) in skip:
            if exact:
                # The secular part drives the resonant mode (slow flow); the forcing vector's
                # component along the *other* mode is an ordinary bounded O(ε³) response.
                # (The paper's scalar form, eq. 3.20, has no such remainder: its K₁ differs
                # from the state-space one by an O(ε³) near-identity change of amplitude.)
                j = skip[(a, b)] if isinstance(skip, dict) else 1
                w1, w2 = modal_frequencies(params, pbar, exact=True)
                r1, r2 = _right_vectors(params, pbar, w1, w2, True)
                other_w, other_r = (w2, r2) if j == 1 else (w1, r1)
                g_other = resonant_gain(params, pbar, mode=3 - j, exact=True)
                a_other = g_other * amp / (1j * (nu - other_w))
                x = x + a_other
                y = y + a_other * other_r
            continue
        gx, gy = cubic_response(params, pbar, nu, exact=exact)
        x = x + gx * amp
        y = y + gy * amp
    return x, y


def initial_state_vector(params, xi, dxi_ds, roll_angle, *, exact: bool = True):
    """The state `(ξ, μ)` (exact) or `(ξ, ξ')` (paper) at s = 0 from ξ, ξ' and φ."""
    if exact:
        return xi, rate_from_xi_rate(xi, dxi_ds, jnp.exp(1j * roll_angle), params)
    return xi, dxi_ds


def match_initial(correction, state0, params, pbar, *, exact: bool, iterations: int = 3):
    """Leading-order `(K₁, K₂)` such that modes + `correction(K₁, K₂)` reproduce `state0`.

    The multiple-scales solution is `ξ₁ + ξ₃`; matching only `ξ₁` to the initial state would
    leave an O(ε³) error in the free modes. Fixed-point iteration; each pass gains O(ε²).
    """
    k1, k2 = modal_amplitudes(params, pbar, state0, exact=exact)
    for _ in range(iterations):
        cx, cy = correction(k1, k2)
        k1, k2 = modal_amplitudes(params, pbar, (state0[0] - cx, state0[1] - cy), exact=exact)
    return k1, k2


def initial_modes(
    params: NondimensionalParameters,
    xi0,
    xi_rate0,
    roll_rate,
    roll_angle,
    *,
    freqs=None,
    skip=(),
    exact: bool = True,
):
    """`(K₁, K₂)` reproducing ξ(0) (rad) and dξ/dt(0) (rad/s) with the ξ₃ part included.

    The one body behind `nonresonant_initial_modes`, `resonant_initial_modes` and
    `combined_initial_modes`. `freqs`: the complex mode frequencies used in ξ₃ (default
    [`modal_frequencies`][] at the spin); `skip`: the `(a, b)` cubic terms treated as
    secular (resonance). `roll_rate` in rad/s, `roll_angle` φ₀ in rad.
    """
    pbar = params.pbar_of(jnp.asarray(roll_rate, dtype=float))
    dxi = jnp.asarray(xi_rate0) * params.diameter / params.speed
    state0 = initial_state_vector(params, jnp.asarray(xi0) + 0j, dxi, roll_angle, exact=exact)
    if freqs is None:
        freqs = modal_frequencies(params, pbar, exact=exact)
    phase4 = jnp.exp(4j * jnp.asarray(roll_angle))

    def correction(k1, k2):
        return cubic_correction(params, pbar, (k1, k2), freqs, phase4, skip=skip, exact=exact)

    return match_initial(correction, state0, params, pbar, exact=exact)


#: Step budget of every slow-flow solve in `_analysis` (one failure policy).
SLOW_FLOW_MAX_STEPS = 200_000


def solve_slow_flow(rhs, y0, s, args=None, *, rtol: float, atol: float, event=None):
    """Integrate a slow flow `y' = rhs(s, y, args)` (Tsit5, adaptive), saving at `s`.

    The one failure policy of the analysis module: no exception; the solve stops at a
    failure, at `SLOW_FLOW_MAX_STEPS` or when `event` fires, and every saved value after
    that is NaN. **Returns:** `(ys, ok)`; `ok` is True when the solve reached `s[-1]`
    without failure or event.
    """
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs),
        diffrax.Tsit5(),
        s[0],
        s[-1],
        None,
        y0,
        args,
        saveat=diffrax.SaveAt(ts=s),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        event=event,
        max_steps=SLOW_FLOW_MAX_STEPS,
        throw=False,
    )
    ys = jnp.where(jnp.isfinite(sol.ys), sol.ys, jnp.nan)
    ok = sol.result == diffrax.RESULTS.successful
    if event is not None:
        ok = ok & ~jnp.any(jnp.isnan(ys))
    return ys, ok


def resonant_spin(params: NondimensionalParameters, *, exact: bool = True) -> FloatScalar:
    """p̄ with `ω₁(p̄) = p̄` (fundamental roll–yaw resonance), dimensionless.

    [`jaxflight.resonance_pbar`][] with the exact nutation rate by default (the rate the
    `exact=True` approximations use); `exact=False` gives the paper's
    `p̄ = √(−M/(1 − I_x/I_y))` (eq. 3.8 with `p = ω₁`).
    """
    return resonance_pbar(params, exact=exact)

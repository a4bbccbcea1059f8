"""Phasor forms of the core models, for the batched engine.

Each form carries the roll orientation (and, for the induced-roll model, the epicyclic
phases) as unit phasors `z = e^{iφ}` integrated as state, `z' = i φ' z`, so that a step
costs only multiplications and additions: sin/cos dominate XLA-CPU cost otherwise
(a phasor step measured 10× faster than one with sin/cos of 4φ in the first prototype).
The angles themselves are integrated alongside (`φ' = p̄`, a quadrature that costs one
addition per stage) so the final state keeps φ as an angle.

The physics is not re-implemented: every form calls the core building blocks
[`jaxflight.yaw_rates`][] and [`jaxflight.roll_acceleration`][] (and the model's own
`initial_state`), exactly as the core right-hand sides do.

A form maps between the model's state layout and the engine state, a tuple of `(N,)`
arrays (complex or real). `const` holds per-sample constants that are not integrated.

A model declares its form through the contract hook `engine_form(params)` (on
[`jaxflight.AbstractModel`][] it returns `None`: no phasor form, the model runs on the
contract engine [`jaxflight.run_model_chunk`][]); `form_of` only calls that hook.
"""

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._analysis.linear_theory import exact_exponents
from .._models._equations import _spin_pbar, roll_acceleration, yaw_rates
from .._models.base import pack


def _renorm(z):
    """One Newton step towards |z| = 1 (`z (3 − |z|²)/2`): multiplications only.

    The RK update of `z' = iφ'z` does not conserve |z| exactly; drift per step is
    O(h^{p+1}), so one Newton step per step keeps |z| = 1 to rounding.
    """
    r2 = jnp.real(z) ** 2 + jnp.imag(z) ** 2
    return z * (1.5 - 0.5 * r2)


def _roll_mode(params):
    """Exponent (per caliber) of the roll-damping mode, `p̄' = k_a⁻² C*_ℓp p̄ + C*_D p̄ + …`."""
    return params.ka2 * params.Clp + params.CD + 0j


def _phasor(angle):
    return jnp.exp(1j * angle)


class AbstractForm(eqx.Module):
    """Engine form of a model. Engine state: tuple of `(N,)` arrays.

    Class-level facts: `state_reals`, the real numbers per sample in the engine state and
    its constants (a complex leaf counts twice; what `engine.bytes_per_sample` sizes);
    `free_roll`, whether p̄ is integrated from the roll moment (it then relaxes towards
    its steady value, and the roll-damping mode is one of the linear modes); `phasor`,
    whether the roll phasor is integrated.
    """

    state_reals: ClassVar[int]

    @abc.abstractmethod
    def init(self, params, xi0, dxi0, phi0, pbar0):
        """`(y, const)` at s = 0 from Murphy initial values."""

    @abc.abstractmethod
    def rhs(self, s, y, args):
        """d/ds of the engine state; `args = (params, const)`."""

    @abc.abstractmethod
    def renormalise(self, y):
        """Phasors pulled back to unit modulus."""

    @abc.abstractmethod
    def linear_modes(self, params, pbar):
        """Exponents σ (per caliber, complex) of the linearised modes at spin `pbar`: a fixed
        step `h` is unstable for a sample when the method amplifies a decaying mode."""

    @abc.abstractmethod
    def error_leaves(self) -> tuple[int, ...]:
        """Indices of the engine-state leaves measured by the error norm."""

    def frozen_leaves(self) -> tuple[int, ...]:
        """Indices of engine-state leaves whose derivative is identically zero (held at
        their initial values, not integrated: `HeldForm`). Default: none."""
        return ()

    @abc.abstractmethod
    def observe(self, y, const):
        """`(ξ, p̄)`: complex angle of attack (non-rolling frame) and p d/V."""

    @abc.abstractmethod
    def xi_rate(self, k, const):
        """ξ' (per caliber) from the derivative of the engine state."""

    @abc.abstractmethod
    def model_state(self, y, const):
        """Model state layout, `(k, N)`, angles as angles."""

    @abc.abstractmethod
    def safe(self, y, active):
        """State fed to the step: inactive samples get a benign state (no overflow, no NaN
        in the discarded computation or its derivatives)."""


class YawRollForm(AbstractForm):
    """Coupled, prescribed-roll and linear models: state `(ξ, μ, z, φ, p̄)`.

    The roll rate: from [`jaxflight.roll_acceleration`][] when `free_roll`, else imposed,
    by `spin(t)` (rad/s of time in s; p̄, p̄' follow from it) or, with `spin = None`,
    constant (p̄' = 0). `nonlinear` selects the Maple–Synge cubics.
    `phasor`: whether the roll orientation enters the right-hand side (Maple–Synge terms
    or a body-frame trim). When it does not (a body of revolution without trim, the
    linear model), `z` is held at 1 and not integrated, so a spin-stabilised shell's step
    is set by its yaw modes, not by one step per spin cycle; φ is still integrated.
    """

    model: eqx.Module
    free_roll: bool = eqx.field(static=True)
    nonlinear: bool = eqx.field(static=True)
    phasor: bool = eqx.field(default=True, static=True)
    spin: Callable | None = eqx.field(default=None, static=True)
    state_reals: ClassVar[int] = 8  # ξ, μ, z complex; φ, p̄

    def init(self, params, xi0, dxi0, phi0, pbar0):
        y6 = self.model.initial_state(params, xi0, dxi0, phi0, pbar0)
        xi = y6[0] + 1j * y6[1]
        mu = y6[2] + 1j * y6[3]
        z = _phasor(y6[4]) if self.phasor else jnp.ones_like(xi)
        return (xi, mu, z, y6[4], y6[5]), ()

    def rhs(self, s, y, args):
        params, _ = args
        xi, mu, z, _, pbar = y
        if self.free_roll:
            dpbar = roll_acceleration(xi, pbar, z, params)
        elif self.spin is not None:
            pbar, dpbar = _spin_pbar(self.spin, s, params)
        else:
            dpbar = jnp.zeros_like(pbar)
        dxi, dmu = yaw_rates(xi, mu, pbar, z, params, nonlinear=self.nonlinear)
        dz = 1j * pbar * z if self.phasor else jnp.zeros_like(z)
        return (dxi, dmu, dz, pbar, dpbar)

    def renormalise(self, y):
        xi, mu, z, phi, pbar = y
        return (xi, mu, _renorm(z), phi, pbar)

    def linear_modes(self, params, pbar):
        sigma1, sigma2 = exact_exponents(params, pbar)
        if self.free_roll:
            return (sigma1, sigma2, _roll_mode(params))
        return (sigma1, sigma2)

    def error_leaves(self):
        # ξ, μ, φ, p̄ as `simulate` measures them, and the phasor when it is integrated:
        # its error is the roll-angle error seen by the e^{4iφ} forcing (absolute, rad).
        return (0, 1, 2, 3, 4) if self.phasor else (0, 1, 3, 4)

    def frozen_leaves(self):
        # z without the phasor (held at 1); p̄ at a constant imposed spin.
        frozen = () if self.phasor else (2,)
        return frozen + ((4,) if not self.free_roll and self.spin is None else ())

    def observe(self, y, const):
        return y[0], y[4]

    def xi_rate(self, k, const):
        return k[0]

    def model_state(self, y, const):
        xi, mu, _, phi, pbar = y
        return pack(xi, mu, phi, pbar)

    def safe(self, y, active):
        xi, mu, z, phi, pbar = y
        zero = jnp.zeros_like(xi)
        return (
            jnp.where(active, xi, zero),
            jnp.where(active, mu, zero),
            jnp.where(active, z, jnp.ones_like(z)),
            phi,
            jnp.where(active, pbar, jnp.zeros_like(pbar)),
        )


class InducedRollForm(AbstractForm):
    """Induced-roll model: state `(e₁, e₂, ψ₁, ψ₂, z, φ, p̄)` with `e_j = e^{iψ_j}`,
    constants `(K₁, K₂)`; `ξ = K₁e₁ + K₂e₂` (cruciform paper eqs. 4.1, 4.3, 4.4)."""

    model: eqx.Module
    state_reals: ClassVar[int] = 14  # e₁, e₂, z complex; ψ₁, ψ₂, φ, p̄; K₁, K₂ complex
    free_roll: ClassVar[bool] = True
    phasor: ClassVar[bool] = True

    def init(self, params, xi0, dxi0, phi0, pbar0):
        y8 = self.model.initial_state(params, xi0, dxi0, phi0, pbar0)
        k1 = y8[4] + 1j * y8[5]
        k2 = y8[6] + 1j * y8[7]
        y = (_phasor(y8[0]), _phasor(y8[1]), y8[0], y8[1], _phasor(y8[2]), y8[2], y8[3])
        return y, (k1, k2)

    def rhs(self, s, y, args):
        params, (k1, k2) = args
        e1, e2, _, _, z, _, pbar = y
        w1, w2 = params.epicyclic_rates(pbar)
        dpbar = roll_acceleration(k1 * e1 + k2 * e2, pbar, z, params)
        return (1j * w1 * e1, 1j * w2 * e2, w1, w2, 1j * pbar * z, pbar, dpbar)

    def renormalise(self, y):
        e1, e2, psi1, psi2, z, phi, pbar = y
        return (_renorm(e1), _renorm(e2), psi1, psi2, _renorm(z), phi, pbar)

    def linear_modes(self, params, pbar):
        # The epicyclic phasors only rotate (ψ' = ω_j): the roll mode is the damped one.
        return (_roll_mode(params),)

    def error_leaves(self):
        return tuple(range(7))

    def observe(self, y, const):
        k1, k2 = const
        return k1 * y[0] + k2 * y[1], y[6]

    def xi_rate(self, k, const):
        k1, k2 = const
        return k1 * k[0] + k2 * k[1]

    def model_state(self, y, const):
        _, _, psi1, psi2, _, phi, pbar = y
        k1, k2 = const
        return jnp.stack(
            [psi1, psi2, phi, pbar, jnp.real(k1), jnp.imag(k1), jnp.real(k2), jnp.imag(k2)]
        )

    def safe(self, y, active):
        e1, e2, psi1, psi2, z, phi, pbar = y
        one = jnp.ones_like(z)
        return (
            jnp.where(active, e1, one),
            jnp.where(active, e2, one),
            psi1,
            psi2,
            jnp.where(active, z, one),
            phi,
            jnp.where(active, pbar, jnp.zeros_like(pbar)),
        )


class HeldForm:
    """A form whose frozen leaves (`frozen_leaves`: identically zero derivative) are held
    out of the step.

    The engine integrates the remaining leaves only: the stage sums `y + h Σ a_ij k_j`,
    the update, the error estimates and the masking touch no buffer of a leaf that cannot
    change (a spin-stabilised shell's roll phasor, held at 1, and its constant p̄: 3 of
    its 8 real state components; measured 1.4× on the .308 shell,
    `benchmarks/README.md`). Held leaves keep their values at s = 0, non-finite ones
    replaced by 0 for the step like `safe` does (`raw=True` in `join`, `observe`,
    `model_state` gives them as they are, for the outputs). The form's own methods see
    the full state (`join`): the physics is the form's, and the results are bitwise
    those of integrating the frozen leaves (their RK updates add exact zeros).
    `error_leaves` indexes the reduced state; `error_zeros` counts the measured real
    components that are held (their error is exactly 0, and they stay in the RMS norm's
    count, so the ratio is unchanged).
    """

    def __init__(self, form: AbstractForm, y0):
        self.form = form
        self.frozen = frozen = form.frozen_leaves()
        self.raw = {i: y0[i] for i in frozen}
        self.held = {
            i: jnp.where(jnp.isfinite(a), a, jnp.zeros_like(a)) for i, a in self.raw.items()
        }
        kept = [i for i in range(len(y0)) if i not in frozen]
        self._position = {i: j for j, i in enumerate(kept)}
        measured = form.error_leaves()
        self._error_leaves = tuple(self._position[i] for i in measured if i not in frozen)
        self.error_zeros = sum(
            (2 if jnp.iscomplexobj(y0[i]) else 1) for i in measured if i in frozen
        )
        self.n_leaves = len(y0)

    def reduce(self, y):
        """The integrated leaves of a full state (or derivative) tuple."""
        return tuple(a for i, a in enumerate(y) if i not in self.frozen)

    def join(self, v, raw=False, derivative=False):
        """The full state from the integrated leaves `v` (a derivative: held leaves 0)."""
        out = []
        for i in range(self.n_leaves):
            if i in self.frozen:
                a = (self.raw if raw else self.held)[i]
                out.append(jnp.zeros_like(a) if derivative else a)
            else:
                out.append(v[self._position[i]])
        return tuple(out)

    def rhs(self, s, v, args):
        return self.reduce(self.form.rhs(s, self.join(v), args))

    def renormalise(self, v):
        return self.reduce(self.form.renormalise(self.join(v)))

    def safe(self, v, active):
        return self.reduce(self.form.safe(self.join(v), active))

    def error_leaves(self):
        return self._error_leaves

    def linear_modes(self, params, pbar):
        return self.form.linear_modes(params, pbar)

    def observe(self, v, const, raw=False):
        return self.form.observe(self.join(v, raw), const)

    def xi_rate(self, k, const):
        return self.form.xi_rate(self.join(k, derivative=True), const)

    def model_state(self, v, const):
        return self.form.model_state(self.join(v, raw=True), const)


def _concrete_zero(params, names) -> bool:
    """True when every named parameter is concretely zero (not traced)."""
    for name in names:
        leaf = getattr(params, name)
        if isinstance(leaf, jax.core.Tracer):
            return False
        if np.any(np.asarray(leaf) != 0):
            return False
    return True


def yaw_roll_form(
    model: eqx.Module,
    params=None,
    *,
    free_roll: bool,
    nonlinear: bool = True,
    spin: Callable | None = None,
) -> YawRollForm:
    """The `YawRollForm` of a yaw–roll model (what its `engine_form` returns). With
    concrete `params` whose roll-orientation terms vanish (the trim, and for the nonlinear
    models C*_Nγδ², C*_mγδ², C*_ℓγδ⁴, all zero) the roll phasor is not integrated."""
    names = ("trim_re", "trim_im") + (("CNgd2", "Cmgd2", "Clgd4") if nonlinear else ())
    phasor = params is None or not _concrete_zero(params, names)
    return YawRollForm(model, free_roll=free_roll, nonlinear=nonlinear, phasor=phasor, spin=spin)


def form_of(model, params=None) -> AbstractForm:
    """The engine form a model declares (`model.engine_form(params)`); `TypeError` for a
    model without one (it runs on the contract engine, [`jaxflight.run_model_chunk`][])."""
    form = model.engine_form(params)
    if form is None:
        raise TypeError(
            f"Model {model.name!r} declares no phasor engine form (`engine_form` returns "
            "None): run it with `jaxflight.run_model_chunk`, the contract engine."
        )
    return form

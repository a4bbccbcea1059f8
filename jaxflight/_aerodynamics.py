"""Aerodynamic coefficients of the cruciform Maple–Synge yaw–roll model."""

import abc
from collections.abc import Sequence
from typing import ClassVar, NamedTuple, TypeAlias

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import check_finite, is_concrete


class AbstractCoefficient(eqx.Module):
    """A coefficient that depends on the flight condition. Subclass and implement `__call__`.

    `depends_on_aoa` says whether the value changes with the total angle of attack.
    """

    depends_on_aoa: ClassVar[bool] = False

    @abc.abstractmethod
    def __call__(
        self, mach: Float[ArrayLike, "*b"], aoa: Float[ArrayLike, "*b"] = 0.0
    ) -> Float[Array, "*b"]:
        """The coefficient's value at Mach number `mach` and total angle of attack `aoa`
        (rad)."""


class MachTable(AbstractCoefficient):
    """Piecewise-linear coefficient table over Mach number.

    **Arguments:**

    - `mach`: strictly increasing Mach numbers, shape (n,).
    - `values`: coefficient values at those Mach numbers, shape (n,), differentiable.

    Outside the table the end values are held (as `jnp.interp`; a NaN Mach number gives NaN).
    """

    mach: Float[Array, " n"]
    values: Float[Array, " n"]

    def __init__(self, mach, values):
        self.mach = as_real(mach)
        self.values = as_real(values)
        if self.mach.ndim != 1 or self.mach.shape != self.values.shape:
            raise ValueError(
                f"MachTable needs 1-D `mach` and `values` of equal length, got shapes "
                f"{self.mach.shape} and {self.values.shape}."
            )
        if is_concrete(self.mach) and np.any(np.diff(np.asarray(self.mach)) <= 0):
            raise ValueError(f"MachTable `mach` must be strictly increasing: {self.mach}.")

    def __call__(self, mach, aoa=0.0):
        if self.mach.shape[0] == 1:
            return self.values[0] + 0.0 * jnp.asarray(mach)  # one knot: a constant
        i, w = _bracket(jnp.asarray(mach), self.mach)
        return (1 - w) * self.values[i] + w * self.values[i + 1]


def _strictly_increasing(name, axis, x):
    if x.ndim != 1 or x.shape[0] < 2:
        raise ValueError(f"MachAoaTable `{axis}` needs at least 2 values, got shape {x.shape}.")
    if is_concrete(x) and np.any(np.diff(np.asarray(x)) <= 0):
        raise ValueError(
            f"MachAoaTable `{axis}` must be strictly increasing (no repeated values): "
            f"{np.asarray(x).tolist()}."
        )


def _bracket(x, grid):
    """Lower index `i` and weight `w` of `x` in `grid`: `x = (1 − w) grid[i] + w grid[i+1]`,
    `w` held in [0, 1] (held ends; `i` in [0, n − 2]; NaN stays NaN).

    The index counts the interior knots at or below `x` with plain comparisons: under `vmap`
    one fused compare-and-sum over the knots, where a binary search (`jnp.searchsorted`,
    `jnp.interp`) gathers once per halving. The 105 mm's 6-DOF right-hand side (eight Mach
    tables, two Mach × α_t tables of 7 × 49 and 15 × 73) under XLA over 256 samples: 123 ns
    per sample against 181 with `jnp.interp` and a binary search on the long axes (167
    against 213 pinned to one core beside a CI run); the C kernel's 6-DOF run 1.35× faster.

    The weight is held by `where`, not `jnp.clip`: on a knot (`w` exactly 0) `clip` splits
    its derivative between the two sides and returns half the slope. `jnp.interp` takes the
    slope of the interval to the right there, and so does this. With `clip` the 6-DOF's
    exact ∂range/∂θ (`aim`, rtol 1e-10) left a central difference of converged runs by
    8.6e-6 relative; with `where`, 3.6e-7 (`jnp.interp`: 3.0e-8; at this level the two
    differ only in the last bits of the values, (1 − w)a + wb against a + w(b − a))."""
    inner = grid[1:-1]
    i = jnp.sum(x[..., None] >= inner, axis=-1, dtype=jnp.int32)
    w = (x - grid[i]) / (grid[i + 1] - grid[i])
    return i, jnp.where(w < 0.0, 0.0, jnp.where(w > 1.0, 1.0, w))


class MachAoaTable(AbstractCoefficient):
    """Coefficient table over Mach number and total angle of attack, bilinear.

    **Arguments:**

    - `mach`: strictly increasing Mach numbers, shape (n,), n ≥ 2.
    - `aoa`: strictly increasing total angles of attack α_T, rad, shape (m,), m ≥ 2.
    - `values`: shape (n, m): row i holds the values at `mach[i]`, column j at `aoa[j]`.
      Differentiable.

    Bilinear interpolation; outside the table the values at the nearest edge are held.
    """

    mach: Float[Array, " n"]
    aoa: Float[Array, " m"]
    values: Float[Array, "n m"]
    depends_on_aoa: ClassVar[bool] = True

    def __init__(self, mach, aoa, values):
        self.mach = as_real(mach)
        self.aoa = as_real(aoa)
        self.values = as_real(values)
        _strictly_increasing("MachAoaTable", "mach", self.mach)
        _strictly_increasing("MachAoaTable", "aoa", self.aoa)
        if self.values.shape != (self.mach.shape[0], self.aoa.shape[0]):
            raise ValueError(
                f"MachAoaTable `values` must have one row per Mach number and one column per "
                f"angle of attack, shape ({self.mach.shape[0]}, {self.aoa.shape[0]}); got "
                f"{self.values.shape}."
            )

    def __call__(self, mach, aoa=0.0):
        i, u = _bracket(jnp.asarray(mach), self.mach)
        j, w = _bracket(jnp.asarray(aoa), self.aoa)
        v = self.values
        low = (1 - w) * v[i, j] + w * v[i, j + 1]
        high = (1 - w) * v[i + 1, j] + w * v[i + 1, j + 1]
        return (1 - u) * low + u * high


Coefficient: TypeAlias = Float[ArrayLike, ""] | AbstractCoefficient


class CoefficientInfo(NamedTuple):
    """One entry of the coefficient registry: unit, description, rate normalisation."""

    unit: str
    doc: str
    rate_derivative: bool = False


#: The coefficient registry: one entry per coefficient. Case keys (`[aero]`), `--free`
#: names, dispersible keys, the fit CLI's help and the table in `docs/case-format.md`
#: all follow from it (a test checks the docs table and the `Aerodynamics` fields).
COEFFICIENTS: dict[str, CoefficientInfo] = {
    "CNa": CoefficientInfo("1/rad", "normal-force slope C_Nα (per rad); C_Nα ≈ C_Lα + C_D"),
    "Cma": CoefficientInfo(
        "1/rad", "static (restoring) moment slope C_mα (per rad); < 0 statically stable"
    ),
    "Cmq": CoefficientInfo("1/rad", "pitch-damping sum C_mq + C_mα̇ (per rad, q d/V)", True),
    "Cmad": CoefficientInfo(
        "1/rad", "C_mα̇ alone, when known (per rad, α̇ d/V); splits the damping sum", True
    ),
    "Cmpa": CoefficientInfo("1/rad²", "Magnus moment C_mpα (per rad², p d/V)", True),
    "CNgd2": CoefficientInfo("1/rad³", "roll-orientation-dependent normal force C_Nγδ² (per rad³)"),
    "Cmgd2": CoefficientInfo("1/rad³", "roll-orientation-dependent moment C_mγδ² (per rad³)"),
    "Cl0": CoefficientInfo("1", "roll-driving moment (fin cant) C_ℓ0"),
    "Clp": CoefficientInfo("1/rad", "roll damping C_ℓp (per rad, p d/V)", True),
    "Clgd4": CoefficientInfo("1/rad⁴", "induced roll moment C_ℓγδ⁴ (per rad⁴)"),
    "CD": CoefficientInfo("1", "drag coefficient C_D (decelerates the flight; shells)"),
    "CLa": CoefficientInfo("1/rad", "lift slope C_Lα (per rad); with C_D gives C_Nα = C_Lα + C_D"),
}
#: Canonical coefficient names, in case files, `--free` lists and dispersion tables.
COEFFICIENT_NAMES: tuple[str, ...] = tuple(COEFFICIENTS)
#: Rate derivatives, normalised by p d/V (or q d/V) here and by p d/2V in PRODAS data.
RATE_DERIVATIVES: tuple[str, ...] = tuple(n for n, c in COEFFICIENTS.items() if c.rate_derivative)
#: One-line descriptions (with units) by name.
COEFFICIENT_DOCS: dict[str, str] = {n: c.doc for n, c in COEFFICIENTS.items()}


def coefficient_table() -> str:
    """The `[aero]` coefficient table of `docs/case-format.md`, rendered from the registry."""
    rows = ["| key | unit | coefficient |", "| --- | --- | --- |"]
    rows += [f"| `{n}` | {c.unit} | {c.doc} |" for n, c in COEFFICIENTS.items()]
    return "\n".join(rows)


def as_real(x: ArrayLike | Sequence[ArrayLike] | Sequence[Sequence[ArrayLike]]) -> Array:
    """`x` (a number, an array, a sequence of numbers such as a case's wind vector, or a
    table's rows) as a JAX array of the default floating dtype (float64 when x64 is on)."""
    real = jnp.result_type(float)
    if not isinstance(x, jax.Array) and is_concrete(x):
        try:
            host = np.asarray(x)
        except (TypeError, ValueError):  # ragged or not numbers: jnp's own error below
            host = np.asarray(None)
        if host.dtype.kind in "biuf":
            # Through numpy: `jnp.asarray` of a number or list converts it with one
            # compiled program per shape (~10 ms each when a case file is read).
            return jnp.asarray(host.astype(real), dtype=real)
    return jnp.asarray(x, dtype=real)


def coefficient_at(
    c: Coefficient, mach: Float[ArrayLike, ""], aoa: Float[ArrayLike, ""] = 0.0
) -> Float[Array, ""]:
    """A coefficient at Mach number `mach` and total angle of attack `aoa` (rad): a table
    is interpolated (held at its ends), a number is returned as an array."""
    if isinstance(c, AbstractCoefficient):
        return c(mach, aoa)
    return as_real(c)


def _eval(c, mach):
    if isinstance(c, AbstractCoefficient) and c.depends_on_aoa:
        raise ValueError(
            "The yaw–roll models use constant coefficients at the initial flight condition; a "
            "table over the angle of attack (MachAoaTable) needs a model that evaluates "
            "coefficients along the path."
        )
    if isinstance(c, AbstractCoefficient):
        if mach is None:
            raise ValueError(
                "A Mach-dependent coefficient needs the Mach number: give the flight "
                "condition a `sound_speed` (or use `mach`/`altitude`)."
            )
        return c(mach)
    return as_real(c)


class Aerodynamics(eqx.Module):
    """Aerodynamic coefficients of the cruciform model (cruciform paper eqs. 2.18, 2.19, 2.29).

    Coefficients are per radian, body axes, moments about the centre of gravity, rate
    derivatives normalised by `p d/V` and `q d/V` (BRL/McCoy convention; PRODAS data in
    `p d/2V` must be converted with [`jaxflight.convert_rate_derivatives`][]). Each
    may be a number, an array leaf or a Mach-dependent [`jaxflight.MachTable`][]; all are
    differentiable.

    **Arguments:**

    - `CNa`: normal-force slope C_Nα. If `None`, C_Lα + C_D is used (shell data).
    - `Cma`: static moment slope C_mα; negative is statically stable (finned missile),
      positive needs spin (shell).
    - `Cmq`: the pitch-damping sum C_mq + C_mα̇.
    - `Cmad`: C_mα̇ alone. When given, C_mq = `Cmq − Cmad` multiplies the angular rate μ
      and C_mα̇ multiplies −iξ'; otherwise the whole sum multiplies μ (`docs/models.md`).
    - `Cmpa`: Magnus moment C_mpα.
    - `CNgd2`, `Cmgd2`: Maple–Synge roll-orientation-dependent cubic force and moment
      coefficients C_Nγδ², C_mγδ².
    - `Cl0`: roll-driving moment (fin cant). `Clp`: roll damping. `Clgd4`: induced roll
      C_ℓγδ⁴.
    - `CD`: drag coefficient. With drag, the speed decays along the flight,
      `V = V₀ exp(−C_D* s)`, and ξ, μ, p̄ pick up the `C_D*` terms of Murphy's
      linearised equations.
    - `CLa`: lift slope, used only when `CNa` is `None`.
    - `trim`: body-frame trim angle of attack (complex, rad): a configurational asymmetry
      that shifts the static moment's zero to `ξ_b = trim`.
    """

    CNa: Coefficient | None = None
    Cma: Coefficient = 0.0
    Cmq: Coefficient = 0.0
    Cmad: Coefficient = 0.0
    Cmpa: Coefficient = 0.0
    CNgd2: Coefficient = 0.0
    Cmgd2: Coefficient = 0.0
    Cl0: Coefficient = 0.0
    Clp: Coefficient = 0.0
    Clgd4: Coefficient = 0.0
    CD: Coefficient = 0.0
    CLa: Coefficient | None = None
    trim: complex | ArrayLike = 0.0

    def __check_init__(self):
        if self.CNa is None and self.CLa is None:
            raise ValueError(
                "Aerodynamics needs `CNa` (normal-force slope) or `CLa` (lift slope, with "
                "`CD`): neither was given."
            )
        for name in COEFFICIENT_NAMES:
            value = getattr(self, name)
            if not isinstance(value, AbstractCoefficient):
                check_finite(name, value)
        check_finite("trim", self.trim)

    def at(self, mach: Float[ArrayLike, ""] | None) -> "Aerodynamics":
        """All coefficients evaluated at Mach number `mach` (scalars, `CNa` filled in)."""
        vals = {
            n: _eval(getattr(self, n), mach) for n in COEFFICIENT_NAMES if n not in ("CNa", "CLa")
        }
        cla = None if self.CLa is None else _eval(self.CLa, mach)
        cna = vals["CD"] + cla if self.CNa is None else _eval(self.CNa, mach)
        return Aerodynamics(
            CNa=cna, CLa=cla, trim=jnp.asarray(self.trim, dtype=jnp.result_type(complex)), **vals
        )

    def replace(self, **changes) -> "Aerodynamics":
        """A copy with the named coefficients replaced (names as in `COEFFICIENT_NAMES`)."""
        unknown = sorted(set(changes) - set(COEFFICIENT_NAMES) - {"trim"})
        if unknown:
            raise ValueError(
                f"Unknown coefficient name(s) {unknown}; known names: "
                f"{', '.join(COEFFICIENT_NAMES)}, trim."
            )
        fields = {n: getattr(self, n) for n in (*COEFFICIENT_NAMES, "trim")}
        fields.update(changes)
        return Aerodynamics(**fields)


def convert_rate_derivatives(aero: Aerodynamics, *, source: str) -> Aerodynamics:
    """Convert rate derivatives to this package's `p d/V`, `q d/V` normalisation.

    **Arguments:**

    - `aero`: coefficients whose rate derivatives (`Cmq`, `Cmad`, `Cmpa`, `Clp`) are in
      the `source` normalisation; static coefficients are untouched.
    - `source`: `"pd/V"` (no change) or `"pd/2V"` (PRODAS/ARFDAS style). A derivative
      per `p d/2V` is twice the same derivative per `p d/V` since
      `C (p d/2V) = (C/2)(p d/V)`, so the `pd/2V` values are halved.

    **Returns:** the converted [`jaxflight.Aerodynamics`][].
    """
    if source == "pd/V":
        return aero
    if source != "pd/2V":
        raise ValueError(f"Unknown rate normalisation {source!r}; use 'pd/V' or 'pd/2V'.")
    changes = {}
    for name in RATE_DERIVATIVES:
        c = getattr(aero, name)
        if isinstance(c, MachTable):
            changes[name] = MachTable(c.mach, c.values / 2)
        elif isinstance(c, MachAoaTable):
            changes[name] = MachAoaTable(c.mach, c.aoa, c.values / 2)
        elif isinstance(c, AbstractCoefficient):
            raise ValueError(
                f"Cannot convert custom Mach-dependent coefficient `{name}`; convert its "
                "values before building it."
            )
        else:
            changes[name] = jnp.asarray(c) / 2
    return aero.replace(**changes)

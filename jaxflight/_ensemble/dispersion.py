"""Dispersion specifications: which case keys vary in an ensemble, and how.

A dispersion maps canonical case keys (`k1`, `theta1`, `Cl0`, `mass`, …; see
`docs/case-format.md`) to distributions. It is written in Python,

    Dispersion({"k1": Uniform(0.02, 0.4), "theta1": Uniform(0.0, 2 * np.pi)})

or in a case file's flat `[dispersion]` table,

    [dispersion]
    k1 = {dist = "uniform", low = 0.02, high = 0.4}
    Cl0 = {dist = "normal", mean = 0.2, std = 0.01}

Values are in the units of the case file (SI, coefficients per radian, rate derivatives in
the case's `rate_normalization`). A sampled value replaces the case's nominal value.
"""

import abc
import difflib
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from .._aerodynamics import COEFFICIENT_NAMES, AbstractCoefficient
from .._atmosphere import ISA_MAX_ALTITUDE
from .._case import FACTOR_SUFFIX, entry_keys, launch_keys
from .._initial import ModalInitialState


class DispersionError(ValueError):
    """A dispersion specification is malformed; the message names the key."""


# --- distributions ------------------------------------------------------------------------


def _real(key: str, pname: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DispersionError(
            f"dispersion `{key}`: parameter `{pname}` must be a number, got {value!r}."
        )
    if not math.isfinite(value) and pname not in ("low", "high"):
        raise DispersionError(
            f"dispersion `{key}`: parameter `{pname}` must be finite, got {value!r}."
        )
    if math.isnan(value):
        raise DispersionError(f"dispersion `{key}`: parameter `{pname}` is NaN.")
    return float(value)


class AbstractDistribution(eqx.Module):
    """A scalar distribution. `sample(key, dtype)` draws one value from one PRNG key.

    Concrete distributions are final; parameters are Python floats validated on
    construction (`DispersionError` names the bad one).
    """

    dist: ClassVar[str]

    @abc.abstractmethod
    def sample(self, key: PRNGKeyArray, dtype) -> Float[Array, ""]:
        """One draw (traceable; `vmap` over keys for many)."""

    @abc.abstractmethod
    def support(self) -> tuple[float, float]:
        """The closed interval holding every draw (may be infinite)."""

    def to_table(self) -> dict[str, Any]:
        """The case-file form, e.g. `{"dist": "uniform", "low": 0.0, "high": 1.0}`."""
        return {"dist": self.dist, **{f: getattr(self, f) for f in self.__dataclass_fields__}}


class Uniform(AbstractDistribution):
    """Uniform on `[low, high)`, `low < high`."""

    low: float
    high: float
    dist: ClassVar[str] = "uniform"

    def __check_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise DispersionError(
                f"uniform needs finite low and high, got low={self.low}, high={self.high}; "
                "for an unbounded spread use normal or truncnormal."
            )
        if not self.low < self.high:
            raise DispersionError(
                f"uniform needs low < high, got low={self.low}, high={self.high}."
            )

    def sample(self, key, dtype):
        return jax.random.uniform(key, (), dtype, self.low, self.high)

    def support(self):
        return (self.low, self.high)


class Normal(AbstractDistribution):
    """Normal with mean `mean` and standard deviation `std > 0`."""

    mean: float
    std: float
    dist: ClassVar[str] = "normal"

    def __check_init__(self):
        if not self.std > 0:
            raise DispersionError(f"normal needs std > 0, got std={self.std}.")

    def sample(self, key, dtype):
        return self.mean + self.std * jax.random.normal(key, (), dtype)

    def support(self):
        return (-math.inf, math.inf)


#: Farthest start of a truncnormal window from the mean, in std: beyond ~37 the tail mass
#: underflows in float64.
_MAX_TAIL_SIGMAS = 30.0


class TruncatedNormal(AbstractDistribution):
    """Normal(`mean`, `std`) conditioned on `low ≤ x ≤ high` (either bound may be ±inf)."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf
    dist: ClassVar[str] = "truncnormal"

    def __check_init__(self):
        if not self.std > 0:
            raise DispersionError(f"truncnormal needs std > 0, got std={self.std}.")
        if not self.low < self.high:
            raise DispersionError(
                f"truncnormal needs low < high, got low={self.low}, high={self.high}."
            )
        lo = (self.low - self.mean) / self.std
        hi = (self.high - self.mean) / self.std
        near = max(lo, -hi, 0.0)
        if near > _MAX_TAIL_SIGMAS:
            raise DispersionError(
                f"truncnormal window [{self.low}, {self.high}] starts {near:.3g} std from the "
                f"mean {self.mean} (limit {_MAX_TAIL_SIGMAS:g}): every draw would sit at the "
                "bound. Use uniform over the window, or move the mean."
            )

    def sample(self, key, dtype):
        # Inverse CDF, each side in its own tail (Φ below the median, the survival function
        # above it), so that windows far in a tail keep their spread and open bounds stay
        # finite (jax.random.truncated_normal collapses beyond ~8 std).
        from jax.scipy.special import ndtr, ndtri

        lo = (self.low - self.mean) / self.std
        hi = (self.high - self.mean) / self.std
        u = jax.random.uniform(key, (), dtype)
        cdf_lo, cdf_hi = ndtr(jnp.asarray(lo, dtype)), ndtr(jnp.asarray(hi, dtype))
        sf_lo, sf_hi = ndtr(jnp.asarray(-lo, dtype)), ndtr(jnp.asarray(-hi, dtype))
        p = cdf_lo + u * (cdf_hi - cdf_lo)
        q = sf_lo - u * (sf_lo - sf_hi)
        # The side is chosen by the window, not per draw, when the window lies in one tail.
        upper = jnp.where(lo >= 0.0, True, jnp.where(hi <= 0.0, False, p >= 0.5))
        z = jnp.where(upper, -ndtri(jnp.where(upper, q, 0.5)), ndtri(jnp.where(upper, 0.5, p)))
        return jnp.clip(self.mean + self.std * z, self.low, self.high)

    def support(self):
        return (self.low, self.high)


class LogNormal(AbstractDistribution):
    """Log-normal: `log x ~ Normal(mu, sigma)`, `sigma > 0` (median `exp(mu)`)."""

    mu: float
    sigma: float
    dist: ClassVar[str] = "lognormal"

    def __check_init__(self):
        if not self.sigma > 0:
            raise DispersionError(f"lognormal needs sigma > 0, got sigma={self.sigma}.")

    def sample(self, key, dtype):
        return jnp.exp(self.mu + self.sigma * jax.random.normal(key, (), dtype))

    def support(self):
        return (math.nextafter(0.0, 1.0), math.inf)  # open at 0


class Fixed(AbstractDistribution):
    """Always `value` (a degenerate distribution: pins a key without editing the case)."""

    value: float
    dist: ClassVar[str] = "fixed"

    def sample(self, key, dtype):
        del key
        return jnp.asarray(self.value, dtype)

    def support(self):
        return (self.value, self.value)


#: Distribution names accepted in `[dispersion]` tables.
DISTRIBUTIONS: dict[str, type[AbstractDistribution]] = {
    "uniform": Uniform,
    "normal": Normal,
    "truncnormal": TruncatedNormal,
    "truncated_normal": TruncatedNormal,
    "lognormal": LogNormal,
    "fixed": Fixed,
}
_REQUIRED = {
    Uniform: ("low", "high"),
    Normal: ("mean", "std"),
    TruncatedNormal: ("mean", "std"),
    LogNormal: ("mu", "sigma"),
    Fixed: ("value",),
}


def parse_distribution(key: str, spec) -> AbstractDistribution:
    """A distribution from its table form (`{dist = "...", ...}`) or a bare number (fixed)."""
    if isinstance(spec, AbstractDistribution):
        return spec
    if isinstance(spec, int | float) and not isinstance(spec, bool):
        return Fixed(_real(key, "value", spec))
    if not isinstance(spec, Mapping):
        raise DispersionError(
            f'dispersion `{key}`: expected a table like {{dist = "uniform", low = 0, high = 1}} '
            f"or a number, got {spec!r}."
        )
    if "dist" not in spec:
        raise DispersionError(
            f"dispersion `{key}`: missing `dist`; one of {', '.join(DISTRIBUTIONS)}."
        )
    name = spec["dist"]
    if name not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(name), DISTRIBUTIONS, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise DispersionError(
            f"dispersion `{key}`: unknown distribution {name!r}.{hint} "
            f"Known: {', '.join(DISTRIBUTIONS)}."
        )
    cls = DISTRIBUTIONS[name]
    allowed = tuple(cls.__dataclass_fields__)
    params = {k: v for k, v in spec.items() if k != "dist"}
    for p in params:
        if p not in allowed:
            raise DispersionError(
                f"dispersion `{key}`: unknown parameter `{p}` for {name}; "
                f"it takes {', '.join(allowed)}."
            )
    missing = [p for p in _REQUIRED[cls] if p not in params]
    if missing:
        raise DispersionError(
            f"dispersion `{key}`: {name} needs {', '.join(_REQUIRED[cls])}; missing "
            f"{', '.join(missing)}."
        )
    values = {p: _real(key, p, v) for p, v in params.items()}
    try:
        return cls(**values)
    except DispersionError as e:
        raise DispersionError(f"dispersion `{key}`: {e}") from None


# --- which keys may be dispersed ----------------------------------------------------------

_VEHICLE = ("diameter", "mass", "Ix", "Iy")
_FLIGHT_DIRECT = ("speed", "density")
_FLIGHT_MACH = ("mach", "altitude")
_MODAL = ("k1", "k2", "theta1", "theta2")
_ROLL = ("roll_angle", "roll_rate", "twist")

#: Every case key a dispersion may target, by table.
DISPERSIBLE_KEYS: dict[str, tuple[str, ...]] = {
    "vehicle": _VEHICLE,
    "flight": _FLIGHT_DIRECT + _FLIGHT_MACH,
    "aero": COEFFICIENT_NAMES,
    "initial": _MODAL + _ROLL,
}
# Trajectory (`[launch]`) cases: the keys the case builder replaces (`launch_keys`), those
# not already listed above (`[launch]` scalars, wind components, the 6-DOF's own
# coefficients and the coefficient factors).
_LISTED = {k for keys in DISPERSIBLE_KEYS.values() for k in keys}
DISPERSIBLE_KEYS["launch"] = tuple(
    dict.fromkeys(k for m in ("point_mass", "six_dof") for k in launch_keys(m) if k not in _LISTED)
)
_LISTED |= set(DISPERSIBLE_KEYS["launch"])
# Re-entry (`[entry]`) cases: the keys of `entry_keys` not listed above.
DISPERSIBLE_KEYS["entry"] = tuple(k for k in entry_keys() if k not in _LISTED)
_ALL_KEYS = tuple(k for keys in DISPERSIBLE_KEYS.values() for k in keys)
_TABLE_OF = {k: t for t, keys in DISPERSIBLE_KEYS.items() for k in keys}
#: Domain of each key: (lower bound, bound is strict).
_POSITIVE = (
    "diameter", "mass", "Ix", "Iy", "speed", "density", "mach", "twist", "muzzle_velocity",
    "scale_height", "sea_level_density",
)  # fmt: skip
_NONNEGATIVE = ("k1", "k2")
_UNITS = {
    "diameter": "m",
    "mass": "kg",
    "Ix": "kg m^2",
    "Iy": "kg m^2",
    "speed": "m/s",
    "density": "kg/m^3",
    "mach": "",
    "altitude": "m",
    "k1": "rad",
    "k2": "rad",
    "theta1": "rad",
    "theta2": "rad",
    "roll_angle": "rad",
    "roll_rate": "rad/s",
    "twist": "calibers/turn",
}


_UNITS.update(
    muzzle_velocity="m/s",
    elevation="rad",
    elevation_mil="mil",
    azimuth="rad",
    wind_x="m/s",
    wind_y="m/s",
    wind_z="m/s",
    cg_offset="m",
    path_angle="rad",
    scale_height="m",
    sea_level_density="kg/m^3",
)


def unit_of(key: str) -> str:
    """Unit of a dispersible case key ("1" for coefficients: per radian, nondimensional)."""
    return _UNITS.get(key, "1")


def table_of(key: str) -> str:
    """The case table (`vehicle`, `flight`, `aero`, `initial`) a key belongs to."""
    return _TABLE_OF[key]


def _check_domain(key: str, d: AbstractDistribution) -> None:
    lo, hi = d.support()
    if key in _POSITIVE and not lo > 0:
        raise DispersionError(
            f"dispersion `{key}`: must be > 0 but the {d.dist} distribution reaches {lo}; use "
            "a lognormal, a truncnormal with low > 0, or a uniform with low > 0."
        )
    if key in _NONNEGATIVE and not lo >= 0:
        raise DispersionError(
            f"dispersion `{key}`: modal amplitudes are >= 0 rad but the {d.dist} distribution "
            f"reaches {lo}; use a truncnormal with low = 0 or a uniform with low >= 0 "
            "(shift the phase theta instead of the sign)."
        )
    if key == "altitude" and (lo < -5000.0 or hi > ISA_MAX_ALTITUDE):
        raise DispersionError(
            f"dispersion `altitude`: draws must lie in the ISA 1976 range "
            f"[-5000, {ISA_MAX_ALTITUDE:.0f}] m, but the {d.dist} distribution spans "
            f"[{lo}, {hi}]; use a uniform or truncnormal inside it."
        )


class Dispersion(eqx.Module):
    """Which case keys are sampled in an ensemble, and from which distributions.

    **Arguments:**

    - `distributions`: mapping from canonical case key to an
      [`AbstractDistribution`] (`Uniform`, `Normal`, `TruncatedNormal`, `LogNormal`,
      `Fixed`), or to its table form (`{"dist": "uniform", "low": 0.0, "high": 1.0}`),
      or to a number (fixed).

    Raises `DispersionError` (a `ValueError`) naming unknown keys, unknown distributions,
    bad parameters, and distributions whose support leaves the key's domain (e.g. a
    normal on a mass). Keys are kept sorted, so equal specifications compare equal.
    """

    distributions: dict[str, AbstractDistribution] = eqx.field(static=True)

    def __init__(self, distributions: Mapping[str, Any] | None = None):
        distributions = {} if distributions is None else distributions
        if not isinstance(distributions, Mapping):
            raise DispersionError(
                f"A dispersion is a mapping from case keys to distributions, got "
                f"{type(distributions).__name__}."
            )
        parsed = {}
        for key in sorted(distributions):
            if key not in _ALL_KEYS:
                close = difflib.get_close_matches(str(key), _ALL_KEYS, n=1)
                hint = f" Did you mean `{close[0]}`?" if close else ""
                extra = ""
                if key in ("xi", "xi_rate"):
                    extra = (
                        " Complex initial states cannot be dispersed: use k1, k2, theta1, theta2."
                    )
                raise DispersionError(
                    f"dispersion: unknown key `{key}`.{hint}{extra} Dispersible keys: "
                    f"{', '.join(_ALL_KEYS)}."
                )
            dist = parse_distribution(key, distributions[key])
            _check_domain(key, dist)
            parsed[key] = dist
        if "roll_rate" in parsed and "twist" in parsed:
            raise DispersionError(
                "dispersion: give `roll_rate` (rad/s) or `twist` (calibers/turn), not both."
            )
        self.distributions = parsed

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> "Dispersion":
        """From a case file's `[dispersion]` table (already parsed TOML)."""
        return cls(table)

    def to_table(self) -> dict[str, dict[str, Any]]:
        """The `[dispersion]` table form (inverse of `from_table`)."""
        return {k: d.to_table() for k, d in self.distributions.items()}

    @property
    def names(self) -> tuple[str, ...]:
        """The dispersed keys, sorted."""
        return tuple(self.distributions)

    def __len__(self) -> int:
        return len(self.distributions)

    def check_case(self, case) -> None:
        """Raise `DispersionError` if a key cannot be dispersed in this case.

        The flight condition is dispersed in the form the case gives it (`speed`/`density`
        or `mach`/`altitude`); modal keys need a modal initial state; tabulated
        (Mach-dependent) coefficients and unused ones (`CLa` beside `CNa`) cannot be
        dispersed.
        """
        if "launch" in case.data:
            self._check_trajectory_case(case)
            return
        if "entry" in case.data:
            allowed = entry_keys()
            for key in self.distributions:
                if key not in allowed:
                    raise DispersionError(
                        f"dispersion `{key}`: not a key of a reentry case; dispersible there: "
                        f"{', '.join(allowed)}."
                    )
            return
        trajectory_only = set(DISPERSIBLE_KEYS["launch"])
        for key in self.distributions:
            if key in trajectory_only:
                raise DispersionError(
                    f"dispersion `{key}`: only trajectory ([launch]) cases take it; this "
                    "case flies a [flight] condition."
                )
            if key in DISPERSIBLE_KEYS["entry"]:
                raise DispersionError(
                    f"dispersion `{key}`: only reentry ([entry]) cases take it; this case "
                    "flies a [flight] condition."
                )
        flight = case.data.get("flight", {})
        by_mach = "mach" in flight
        aero = case.config.aero
        for key in self.distributions:
            if key in _FLIGHT_DIRECT and by_mach:
                raise DispersionError(
                    f"dispersion `{key}`: this case gives the flight condition by `mach` and "
                    "`altitude`; disperse those instead."
                )
            if key in _FLIGHT_MACH and not by_mach:
                raise DispersionError(
                    f"dispersion `{key}`: this case gives the flight condition by `speed` and "
                    "`density`; disperse those instead."
                )
            if key in _MODAL and not isinstance(case.initial, ModalInitialState):
                raise DispersionError(
                    f"dispersion `{key}`: the case's initial state is direct (xi, xi_rate); "
                    "modal keys need the modal form (k1, k2, theta1, theta2) in [initial]."
                )
            if key in COEFFICIENT_NAMES:
                nominal = getattr(aero, key)
                if isinstance(nominal, AbstractCoefficient):
                    raise DispersionError(
                        f"dispersion `{key}`: the case tabulates it over Mach number; only "
                        "scalar coefficients can be dispersed."
                    )
                if key == "CLa" and aero.CNa is not None:
                    raise DispersionError(
                        "dispersion `CLa`: the case gives `CNa`, so C_Lα is unused; "
                        "disperse `CNa` instead."
                    )

    def _check_trajectory_case(self, case) -> None:
        model = case.run.model
        allowed = launch_keys(model)
        launch = case.data.get("launch", {})
        aero = case.data.get("aero", {})
        for key in self.distributions:
            if key not in allowed:
                raise DispersionError(
                    f"dispersion `{key}`: not a key of a {model} trajectory case; dispersible "
                    f"there: {', '.join(allowed)}."
                )
            if key in ("elevation", "elevation_mil") and key not in launch:
                other = "elevation_mil" if key == "elevation" else "elevation"
                raise DispersionError(
                    f"dispersion `{key}`: this case gives the elevation as `{other}`; disperse "
                    "that instead."
                )
            if key in ("twist", "roll_rate") and key not in launch:
                raise DispersionError(
                    f"dispersion `{key}`: the case's [launch] does not give `{key}`; disperse "
                    "the spin in the form the case gives it."
                )
            if key in aero and isinstance(aero[key], Mapping):
                raise DispersionError(
                    f"dispersion `{key}`: the case tabulates it over Mach number; disperse "
                    f"`{key}{FACTOR_SUFFIX}` (a multiplier of the table, nominal 1) instead."
                )
            base = key.removesuffix(FACTOR_SUFFIX)
            if key.endswith(FACTOR_SUFFIX) and base not in aero and base != "CLa":
                raise DispersionError(f"dispersion `{key}`: the case gives no `{base}` to scale.")
            if base == "CLa" and "CLa" not in aero:
                raise DispersionError(
                    f"dispersion `{key}`: the case gives `CNa`, so C_Lα follows from it; "
                    "disperse `CNa` instead."
                )


__all__ = [
    "AbstractDistribution",
    "DISPERSIBLE_KEYS",
    "DISTRIBUTIONS",
    "Dispersion",
    "DispersionError",
    "Fixed",
    "LogNormal",
    "Normal",
    "TruncatedNormal",
    "Uniform",
    "parse_distribution",
]

"""Case files (TOML): vehicle, flight condition, coefficients, initial state, run settings.

The format is documented in `docs/case-format.md`; key names are canonical and shared by
the CLI, ensembles (`[dispersion]`) and fits (`--free`).
"""

import dataclasses
import difflib
import importlib.resources
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import equinox as eqx
import jax.numpy as jnp

from ._aerodynamics import (
    COEFFICIENT_NAMES,
    RATE_DERIVATIVES,
    AbstractCoefficient,
    Aerodynamics,
    MachAoaTable,
    MachTable,
    convert_rate_derivatives,
)
from ._atmosphere import ISA1976, ExponentialAtmosphere
from ._checks import is_concrete
from ._flight import FlightCondition
from ._initial import (
    DirectInitialState,
    ModalInitialState,
    roll_rate_from_twist,
)
from ._jit import model_parameters
from ._models import MODELS, AbstractModel, LaunchState, PointMassConfiguration
from ._models.six_dof import SixDofAerodynamics, SixDofConfiguration, SixDofLaunch
from ._parameters import Configuration
from ._plausibility import path_extremes, warn_plausibility
from ._simulate import DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL, SOLVERS, simulate
from ._vehicle import Vehicle


class CaseError(ValueError):
    """A case file is malformed; the message names the table and key."""


_TABLES = (
    "vehicle",
    "flight",
    "launch",
    "aero",
    "initial",
    "run",
    "dispersion",
    "murphy",
    "entry",
    "atmosphere",
)
_VEHICLE_KEYS = ("diameter", "mass", "Ix", "Iy")
_FLIGHT_KEYS = (
    "speed",
    "density",
    "sound_speed",
    "mach",
    "altitude",
    "atmosphere",
    "scale_height",
    "sea_level_density",
    "path_angle_rate",
)
_AERO_KEYS = (*COEFFICIENT_NAMES, "trim", "rate_normalization")
_LAUNCH_KEYS = (
    "muzzle_velocity",
    "elevation_mil",
    "elevation",
    "azimuth",
    "altitude",
    "wind",
    "gravity",
    "gravity_model",
    "coriolis",
)
#: Models flown from a `[launch]` table (trajectories) instead of a `[flight]` condition.
_TRAJECTORY_MODELS = ("point_mass", "six_dof", "modified_point_mass")
#: `[atmosphere]` keys of a trajectory case.
_ATMOSPHERE_KEYS = (
    "wind",
    "temperature_offset",
    "sea_level_pressure",
    "model",
    "scale_height",
    "sea_level_density",
    "sound_speed",
)
#: `[atmosphere]` keys of the exponential atmosphere (`model = "exponential"`).
_EXPONENTIAL_KEYS = ("scale_height", "sea_level_density", "sound_speed")
_MIL_PER_TURN = 6400.0
_INITIAL_KEYS = (
    "k1",
    "k2",
    "theta1",
    "theta2",
    "xi",
    "xi_rate",
    "roll_angle",
    "roll_rate",
    "twist",
)
_RUN_KEYS = (
    "model",
    "duration",
    "save_interval",
    "aoa_limit",
    "rtol",
    "atol",
    "max_steps",
    "solver",
    "duration_cal",
)


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """The `[run]` table: model name, duration (s), save interval (s), limits, tolerances."""

    model: str = "coupled"
    duration: float = 30.0
    save_interval: float = 0.005
    aoa_limit: float = 1.0
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    max_steps: int = DEFAULT_MAX_STEPS
    solver: str = "tsit5"
    duration_cal: float | None = None  # model "murphy_cubic" only (calibers)


@dataclasses.dataclass(frozen=True)
class Case:
    """A parsed case: the physical configuration, initial state and run settings.

    - `config`: the model's configuration (what its `parameters` consumes): a
      [`jaxflight.Configuration`][] for the yaw–roll family, a
      [`jaxflight.PointMassConfiguration`][] for a `[launch]` case, …; `initial`: the
      model's initial state (its `initial_state_type`);
      `run`: [`RunSettings`]; `dispersion`: the raw `[dispersion]` table (used by
      ensembles); `source`: where it came from; `data`: the parsed TOML.
    """

    config: eqx.Module
    initial: eqx.Module
    run: RunSettings
    dispersion: dict
    source: str
    data: dict

    def to_toml(self) -> str:
        """The case as TOML text; `parse_case(case.to_toml())` rebuilds the same case."""
        return to_toml(self.data)

    def replaced(self, values: dict) -> tuple:
        """The configuration and initial state with some case keys replaced: traceable.

        **Arguments:** `values`: `{case key: value}` in case-file units (numbers or JAX
        arrays, e.g. one sample's draws under `vmap`, or tracers under `grad`); keys not
        given keep the case's values. Dispersible keys: the `[vehicle]` keys, `speed`,
        `density` or `mach`, `altitude`, the coefficients (in the case's
        `rate_normalization`), `k1`, `k2`, `theta1`, `theta2`, `roll_angle`, `roll_rate`,
        `twist`.

        **Returns:** `(config, initial)`: a [`jaxflight.Configuration`][] and the initial
        state. This is the builder that in-process ensembles and gradients use (no TOML
        text in between). Trajectory (`[launch]`) cases take the keys of
        [`launch_keys`][] instead (muzzle velocity, elevation, azimuth, wind components,
        mass properties, coefficients and coefficient factors); `reentry` (`[entry]`)
        cases those of `entry_keys`.
        """
        if "entry" in self.data:
            return _entry_replaced(self, dict(values))
        if not isinstance(self.config, Configuration):
            return _launch_replaced(self, dict(values))
        v = dict(values)
        data = self.data
        flight_t = data.get("flight", {})
        aero_t = data.get("aero", {})
        init_t = data.get("initial", {})
        pd2v = aero_t.get("rate_normalization", "pd/V") == "pd/2V"
        base = self.config
        initial = self.initial
        veh = base.vehicle
        vehicle = Vehicle(
            **{k: v.get(k, getattr(veh, k)) for k in ("diameter", "mass", "Ix", "Iy")}
        )
        fl = base.flight
        if "mach" in v or "altitude" in v:
            flight = FlightCondition.from_mach_altitude(
                v.get("mach", flight_t.get("mach")),
                v.get("altitude", flight_t.get("altitude")),
                _atmosphere(flight_t),
                path_angle_rate=fl.path_angle_rate,
            )
        else:
            flight = FlightCondition(
                speed=v.get("speed", fl.speed),
                density=v.get("density", fl.density),
                sound_speed=fl.sound_speed,
                path_angle_rate=fl.path_angle_rate,
            )
        coeffs = {}
        for k in v:
            if hasattr(base.aero, k) and k != "trim":
                # Dispersed values are in the case file's normalisation (docs).
                coeffs[k] = v[k] / 2 if (pd2v and k in RATE_DERIVATIVES) else v[k]
        aero = base.aero.replace(**coeffs) if coeffs else base.aero
        config = Configuration(vehicle=vehicle, flight=flight, aero=aero)
        roll_angle = v.get("roll_angle", initial.roll_angle)
        if "twist" in v or ("twist" in init_t and "roll_rate" not in v):
            twist = v.get("twist", init_t.get("twist"))
            roll_rate = roll_rate_from_twist(twist, flight.speed, vehicle.diameter)
        else:
            roll_rate = v.get("roll_rate", initial.roll_rate)
        if isinstance(initial, ModalInitialState):
            state = ModalInitialState(
                **{k: v.get(k, getattr(initial, k)) for k in ("k1", "k2", "theta1", "theta2")},
                roll_angle=roll_angle,
                roll_rate=roll_rate,
            )
        else:
            state = DirectInitialState(
                xi=initial.xi, xi_rate=initial.xi_rate, roll_angle=roll_angle, roll_rate=roll_rate
            )

        return config, state

    def model(self) -> AbstractModel:
        """The model named in `[run] model`."""
        return MODELS[self.run.model]()

    def simulate(self, **overrides):
        """Run [`jaxflight.simulate`][] with this case's settings (keywords override).

        A trajectory whose path left a coefficient table's Mach or angle-of-attack range,
        or the atmosphere's altitudes, warns ([`jaxflight.PlausibilityWarning`][])."""
        kwargs = dict(
            duration=self.run.duration,
            save_every=self.run.save_interval,
            aoa_limit=self.run.aoa_limit,
            rtol=self.run.rtol,
            atol=self.run.atol,
            max_steps=self.run.max_steps,
            solver=SOLVERS[self.run.solver](),
        )
        kwargs.update(overrides)
        model = kwargs.pop("model", None) or self.model()
        sol = simulate(model, self.config, self.initial, **kwargs)
        if is_concrete(sol):
            # Trajectories: warn where the path left a table's or the atmosphere's range.
            warn_plausibility(self, path_extremes(model_parameters(model, self.config), sol))
        return sol


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"Cannot write {v!r} ({type(v).__name__}) to TOML.")


def to_toml(data: dict) -> str:
    """TOML text of a parsed case dict: one `[table]` per top-level key, nested tables
    (Mach tables, dispersion entries) inline. Floats are written with `repr`, so the text
    parses back to the same values bit for bit."""
    lines = []
    for table, body in data.items():
        if not isinstance(body, dict):
            raise TypeError(f"Case table [{table}] must be a dict, got {type(body).__name__}.")
        lines.append(f"[{_toml_key(table)}]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in body.items())
        lines.append("")
    return "\n".join(lines)


def _atmosphere(flight_table: dict):
    if flight_table.get("atmosphere", "isa1976") == "exponential":
        kw = {
            k: float(flight_table[k])
            for k in ("scale_height", "sea_level_density", "sound_speed")
            if k in flight_table
        }
        return ExponentialAtmosphere(**kw)
    return ISA1976()


def _err(table, key, msg):
    where = f"[{table}] {key}" if key else f"[{table}]"
    return CaseError(f"{where}: {msg}")


def _check_keys(table: str, got: dict, allowed) -> None:
    if not isinstance(got, dict):
        raise CaseError(f"[{table}] must be a table, got {type(got).__name__}.")
    for key in got:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" Did you mean `{close[0]}`?" if close else ""
            raise _err(table, key, f"unknown key.{hint} Allowed keys: {', '.join(allowed)}.")


def _number(table, key, value, *, positive=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _err(table, key, f"must be a number, got {value!r} ({type(value).__name__}).")
    if integer and not isinstance(value, int):
        raise _err(table, key, f"must be an integer, got {value!r}.")
    if value != value or value in (float("inf"), float("-inf")):
        raise _err(table, key, f"must be finite, got {value!r}.")
    if positive and value <= 0:
        raise _err(table, key, f"must be positive, got {value!r}.")
    return value


def _complex(table, key, value):
    if (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        return complex(value[0], value[1])
    if isinstance(value, int | float) and not isinstance(value, bool):
        return complex(value, 0.0)
    raise _err(table, key, f"must be a complex number written [re, im], got {value!r}.")


def _list(key, part, value):
    if not isinstance(value, list):
        raise _err(
            "aero",
            f"{key}.{part}",
            f"must be a list of numbers (e.g. {part} = [0.5, 0.9, 1.2]), got {value!r}.",
        )
    return value


def _coefficient(key, value):
    if isinstance(value, dict):
        _check_keys(f"aero.{key}", value, ("mach", "aoa", "values"))
        if "mach" not in value or "values" not in value:
            raise _err("aero", key, "a Mach table needs both `mach` and `values` lists.")
        mach = [_number("aero", f"{key}.mach", m) for m in _list(key, "mach", value["mach"])]
        try:
            if "aoa" not in value:
                vals = [
                    _number("aero", f"{key}.values", v)
                    for v in _list(key, "values", value["values"])
                ]
                return MachTable(mach, vals)
            aoa = [_number("aero", f"{key}.aoa", a) for a in _list(key, "aoa", value["aoa"])]
            rows = value["values"]
            if not isinstance(rows, list) or not all(
                isinstance(r, list) and len(r) == len(aoa) for r in rows
            ):
                raise _err(
                    "aero",
                    f"{key}.values",
                    f"a (Mach, aoa) table needs one row per Mach number, each with "
                    f"{len(aoa)} values (one per aoa); got {rows!r}.",
                )
            vals = [[_number("aero", f"{key}.values", v) for v in r] for r in rows]
            return MachAoaTable(mach, aoa, vals)
        except CaseError:
            raise
        except ValueError as e:
            raise _err("aero", key, str(e)) from None
    return float(_number("aero", key, value))


def _vehicle(t):
    _check_keys("vehicle", t, _VEHICLE_KEYS)
    for k in _VEHICLE_KEYS:
        if k not in t:
            raise _err("vehicle", k, "missing (required: diameter m, mass kg, Ix, Iy kg m^2).")
    vals = {k: float(_number("vehicle", k, t[k], positive=True)) for k in _VEHICLE_KEYS}
    return Vehicle(**vals)


def _flight(t):
    _check_keys("flight", t, _FLIGHT_KEYS)
    rate = float(_number("flight", "path_angle_rate", t.get("path_angle_rate", 0.0)))
    direct = "speed" in t or "density" in t
    by_mach = "mach" in t or "altitude" in t
    if direct and by_mach:
        raise CaseError(
            "[flight]: give either `speed` and `density` (m/s, kg/m^3) or `mach` and "
            "`altitude` (m), not both."
        )
    if direct:
        for k in ("speed", "density"):
            if k not in t:
                raise _err("flight", k, "missing (with `speed`/`density` give both).")
        a = t.get("sound_speed")
        return FlightCondition(
            speed=float(_number("flight", "speed", t["speed"], positive=True)),
            density=float(_number("flight", "density", t["density"], positive=True)),
            sound_speed=None
            if a is None
            else float(_number("flight", "sound_speed", a, positive=True)),
            path_angle_rate=rate,
        )
    for k in ("mach", "altitude"):
        if k not in t:
            raise _err(
                "flight", k, "missing: give `mach` and `altitude` (m), or `speed` and `density`."
            )
    atm_name = t.get("atmosphere", "isa1976")
    if atm_name == "isa1976":
        for k in ("scale_height", "sea_level_density", "sound_speed"):
            if k in t:
                raise _err("flight", k, 'only used with atmosphere = "exponential".')
        atm = ISA1976()
    elif atm_name == "exponential":
        kw = {
            k: float(_number("flight", k, t[k], positive=True))
            for k in ("scale_height", "sea_level_density", "sound_speed")
            if k in t
        }
        atm = ExponentialAtmosphere(**kw)
    else:
        raise _err(
            "flight",
            "atmosphere",
            f'unknown atmosphere {atm_name!r}; use "isa1976" or "exponential".',
        )
    mach = float(_number("flight", "mach", t["mach"], positive=True))
    alt = float(_number("flight", "altitude", t["altitude"]))
    try:
        return FlightCondition.from_mach_altitude(mach, alt, atm, path_angle_rate=rate)
    except ValueError as e:
        raise _err("flight", "altitude", str(e)) from None


def _aero(t):
    _check_keys("aero", t, _AERO_KEYS)
    if "Cma" not in t:
        raise _err("aero", "Cma", "missing: the static moment slope C_ma (per rad) is required.")
    if "CNa" not in t and "CLa" not in t:
        raise _err("aero", "CNa", "missing: give CNa, or CLa (with CD) for shell data.")
    kw = {k: _coefficient(k, t[k]) for k in COEFFICIENT_NAMES if k in t}
    if "trim" in t:
        kw["trim"] = _complex("aero", "trim", t["trim"])
    aero = Aerodynamics(**kw)
    norm = t.get("rate_normalization", "pd/V")
    if norm not in ("pd/V", "pd/2V"):
        raise _err("aero", "rate_normalization", f'must be "pd/V" or "pd/2V", got {norm!r}.')
    return convert_rate_derivatives(aero, source=norm)


def _initial(t, flight: FlightCondition, vehicle: Vehicle):
    _check_keys("initial", t, _INITIAL_KEYS)
    modal = [k for k in ("k1", "k2", "theta1", "theta2") if k in t]
    direct = [k for k in ("xi", "xi_rate") if k in t]
    if modal and direct:
        raise CaseError(
            "[initial]: give either the modal form (k1, k2, theta1, theta2) or the direct "
            f"form (xi, xi_rate), not both (got {modal + direct})."
        )
    if "roll_rate" in t and "twist" in t:
        raise CaseError("[initial]: give `roll_rate` (rad/s) or `twist` (calibers/turn), not both.")
    if "twist" in t:
        twist = _number("initial", "twist", t["twist"], positive=True)
        rate = float(roll_rate_from_twist(twist, flight.speed, vehicle.diameter))
    else:
        rate = float(_number("initial", "roll_rate", t.get("roll_rate", 0.0)))
    angle = float(_number("initial", "roll_angle", t.get("roll_angle", 0.0)))
    if direct:
        for k in ("xi", "xi_rate"):
            if k not in t:
                raise _err(
                    "initial", k, "missing: the direct form needs both xi and xi_rate ([re, im])."
                )
        return DirectInitialState(
            xi=_complex("initial", "xi", t["xi"]),
            xi_rate=_complex("initial", "xi_rate", t["xi_rate"]),
            roll_angle=angle,
            roll_rate=rate,
        )
    vals = {
        k: float(_number("initial", k, t.get(k, 0.0))) for k in ("k1", "k2", "theta1", "theta2")
    }
    for k in ("k1", "k2"):
        if vals[k] < 0:
            raise _err(
                "initial",
                k,
                f"modal amplitudes are >= 0 rad (shift the phase instead), got {vals[k]}.",
            )
    return ModalInitialState(**vals, roll_angle=angle, roll_rate=rate)


def _launch_elevation(t: dict) -> tuple[float, str]:
    """`[launch]`: the muzzle velocity must be given, and exactly one of `elevation_mil` or
    `elevation`; returns the elevation (rad) and the key it came from."""
    if "muzzle_velocity" not in t:
        raise _err("launch", "muzzle_velocity", "missing (m/s).")
    if ("elevation" in t) == ("elevation_mil" in t):
        raise CaseError(
            "[launch]: give exactly one of `elevation_mil` (quadrant elevation, 6400 mil per "
            "turn) or `elevation` (rad)."
        )
    if "elevation_mil" in t:
        mil = _number("launch", "elevation_mil", t["elevation_mil"])
        return 2 * math.pi * mil / _MIL_PER_TURN, "elevation_mil"
    else:
        return float(_number("launch", "elevation", t["elevation"])), "elevation"


def _wind_profile(w):
    """`[atmosphere] wind = {altitude = [...], downrange = [...], cross = [...]}`."""
    from ._models import WindProfile

    _check_keys("atmosphere.wind", w, ("altitude", "downrange", "cross"))
    cols = {}
    for k in ("altitude", "downrange", "cross"):
        if k not in w or not isinstance(w[k], list):
            raise _err(
                "atmosphere",
                f"wind.{k}",
                "missing or not a list: give the wind profile as altitude (m above sea level), "
                "downrange and cross (m/s) lists of one length.",
            )
        cols[k] = [float(_number("atmosphere", f"wind.{k}", x)) for x in w[k]]
    try:
        return WindProfile(**cols)
    except ValueError as e:
        raise _err("atmosphere", "wind", str(e)) from None


def _environment(t: dict, atm_t: dict) -> dict:
    """The environment of a trajectory configuration from `[launch]` (`altitude`, `wind`,
    `gravity`, `gravity_model`, `coriolis`) and `[atmosphere]` (`wind` profile,
    `temperature_offset`, `sea_level_pressure`); keyword arguments of the configuration."""
    from ._atmosphere import ISA1976Deviations
    from ._models import Coriolis
    from ._models._trajectory_env import GRAVITY_MODELS

    _check_keys("atmosphere", atm_t, _ATMOSPHERE_KEYS)
    kw: dict[str, Any] = {}
    if "wind" in atm_t and "wind" in t:
        raise CaseError(
            "[launch] wind and [atmosphere] wind: give a constant wind in [launch] or a "
            "profile in [atmosphere], not both."
        )
    if "wind" in atm_t:
        if not isinstance(atm_t["wind"], dict):
            raise _err("atmosphere", "wind", "must be a table {altitude, downrange, cross}.")
        kw["wind"] = _wind_profile(atm_t["wind"])
    else:
        wind = t.get("wind", [0.0, 0.0, 0.0])
        if not isinstance(wind, list) or len(wind) != 3:
            raise _err(
                "launch", "wind", f"must be [x downrange, y up, z right] in m/s, got {wind!r}."
            )
        kw["wind"] = tuple(float(_number("launch", "wind", w)) for w in wind)
    atm_model = atm_t.get("model", "isa1976")
    if atm_model not in ("isa1976", "exponential"):
        raise _err(
            "atmosphere",
            "model",
            f'unknown atmosphere {atm_model!r}; use "isa1976" or "exponential".',
        )
    exponential = {k: atm_t[k] for k in _EXPONENTIAL_KEYS if k in atm_t}
    if exponential and atm_model != "exponential":
        key = next(iter(exponential))
        raise _err("atmosphere", key, 'only used with model = "exponential".')
    if atm_model == "exponential":
        for k in ("temperature_offset", "sea_level_pressure"):
            if k in atm_t:
                raise _err("atmosphere", k, 'not used with model = "exponential" (ISA only).')
        kw["atmosphere"] = ExponentialAtmosphere(
            **{
                k: float(_number("atmosphere", k, val, positive=True))
                for k, val in exponential.items()
            }
        )
    if "temperature_offset" in atm_t or "sea_level_pressure" in atm_t:
        try:
            kw["atmosphere"] = ISA1976Deviations(
                temperature_offset=float(
                    _number(
                        "atmosphere", "temperature_offset", atm_t.get("temperature_offset", 0.0)
                    )
                ),
                sea_level_pressure=float(
                    _number(
                        "atmosphere",
                        "sea_level_pressure",
                        atm_t.get("sea_level_pressure", 101325.0),
                        positive=True,
                    )
                ),
            )
        except CaseError:
            raise
        except ValueError as e:
            raise _err("atmosphere", "temperature_offset", str(e)) from None
    kw["altitude"] = float(_number("launch", "altitude", t.get("altitude", 0.0)))
    kw["gravity"] = float(_number("launch", "gravity", t.get("gravity", 9.80665)))
    if kw["gravity"] < 0:
        raise _err(
            "launch", "gravity", f"must be >= 0 m/s^2 (0 turns gravity off), got {kw['gravity']!r}."
        )
    model = t.get("gravity_model", "constant")
    if model not in GRAVITY_MODELS:
        raise _err(
            "launch", "gravity_model", f"unknown {model!r}; use one of {', '.join(GRAVITY_MODELS)}."
        )
    kw["gravity_model"] = model
    if "coriolis" in t:
        c = t["coriolis"]
        _check_keys("launch.coriolis", c, ("latitude", "azimuth"))
        if "latitude" not in c:
            raise _err("launch", "coriolis.latitude", "missing (rad, north positive).")
        try:
            kw["coriolis"] = Coriolis(
                latitude=float(_number("launch", "coriolis.latitude", c["latitude"])),
                azimuth=float(_number("launch", "coriolis.azimuth", c.get("azimuth", 0.0))),
            )
        except CaseError:
            raise
        except ValueError as e:
            raise _err("launch", "coriolis.latitude", str(e)) from None
    return kw


def _launch(t, vehicle: Vehicle, aero_t: dict, atm_t: dict | None = None):
    """`[launch]` and the drag of `[aero]`: a point-mass configuration and launch state."""
    _check_keys("launch", t, _LAUNCH_KEYS)
    elevation, key = _launch_elevation(t)
    environment = _environment(t, atm_t or {})
    _check_keys("aero", aero_t, ("CD", "rate_normalization"))
    if "CD" not in aero_t:
        raise _err("aero", "CD", "missing: the point-mass model needs the drag coefficient.")
    try:
        initial = LaunchState(
            muzzle_velocity=float(
                _number("launch", "muzzle_velocity", t["muzzle_velocity"], positive=True)
            ),
            elevation=elevation,
            azimuth=float(_number("launch", "azimuth", t.get("azimuth", 0.0))),
        )
    except ValueError as e:
        raise _err("launch", key, str(e)) from None
    try:
        config = PointMassConfiguration(
            vehicle=vehicle,
            drag=_coefficient("CD", aero_t["CD"]),
            **environment,
        )
    except CaseError:
        raise
    except ValueError as e:
        raise _err("launch", "altitude", str(e)) from None
    return config, initial


_SIX_DOF_LAUNCH_KEYS = (
    "muzzle_velocity",
    "elevation_mil",
    "elevation",
    "azimuth",
    "altitude",
    "wind",
    "gravity",
    "gravity_model",
    "coriolis",
    "twist",
    "roll_rate",
    "roll_angle",
    "yaw",
    "yaw_rate",
    "ground_altitude",
)
#: `[aero]` keys of a six_dof case (SixDofAerodynamics fields; rates per p d/V, q d/V).
_SIX_DOF_AERO_KEYS = (
    "CD",
    "CD2",
    "CLa",
    "CLa2",
    "CNa",
    "CNpa",
    "Cma",
    "Cma2",
    "Cmq",
    "Cmpa",
    "Clp",
    "Cl0",
    "CNgd2",
    "Cmgd2",
    "Clgd4",
)


def _launch_pair(t, key, unit):
    value = t.get(key, [0.0, 0.0])
    if not isinstance(value, list) or len(value) != 2:
        raise _err("launch", key, f"must be [right, up] in {unit}, got {value!r}.")
    return tuple(float(_number("launch", key, x)) for x in value)


def _six_dof_launch(
    t: dict, vehicle: Vehicle, aero_t: dict, atm_t: dict | None = None, cg_offset: float = 0.0
):
    """A [`jaxflight.SixDofConfiguration`][] and [`jaxflight.SixDofLaunch`][] from the
    `[launch]` and `[aero]` tables of a case (keys: `docs/case-format.md`)."""
    _check_keys("launch", t, _SIX_DOF_LAUNCH_KEYS)
    _check_keys("aero", aero_t, (*_SIX_DOF_AERO_KEYS, "rate_normalization", "trim"))
    if aero_t.get("rate_normalization", "pd/V") != "pd/V":
        raise _err(
            "aero",
            "rate_normalization",
            "six_dof cases take rate derivatives per p d/V (McCoy); divide p d/2V values by 2.",
        )
    elevation, key = _launch_elevation(t)
    if "twist" in t and "roll_rate" in t:
        raise CaseError("[launch]: give `twist` (calibers per turn) or `roll_rate`, not both.")
    spin = {k: float(_number("launch", k, t[k])) for k in ("twist", "roll_rate") if k in t}
    try:
        initial = SixDofLaunch(
            muzzle_velocity=float(
                _number("launch", "muzzle_velocity", t["muzzle_velocity"], positive=True)
            ),
            elevation=elevation,
            azimuth=float(_number("launch", "azimuth", t.get("azimuth", 0.0))),
            yaw=_launch_pair(t, "yaw", "rad"),
            yaw_rate=_launch_pair(t, "yaw_rate", "rad/s"),
            roll_angle=float(_number("launch", "roll_angle", t.get("roll_angle", 0.0))),
            **spin,
        )
    except ValueError as e:
        raise _err("launch", key if "elevation" in str(e) else "twist", str(e)) from None
    environment = _environment(t, atm_t or {})
    coefficients = {k: _coefficient(k, aero_t[k]) for k in _SIX_DOF_AERO_KEYS if k in aero_t}
    if "CLa" not in coefficients and "CNa" not in coefficients:
        raise _err("aero", "CLa", "missing: give the lift slope `CLa` (or `CNa`).")
    coefficients.setdefault("CLa", None)
    if "trim" in aero_t:
        trim = aero_t["trim"]
        if not isinstance(trim, list) or len(trim) != 2:
            raise _err("aero", "trim", f"must be [beta_t, alpha_t] in rad, got {trim!r}.")
        coefficients["trim"] = tuple(float(_number("aero", "trim", x)) for x in trim)
    extra: dict[str, Any] = {}
    if "ground_altitude" in t:
        extra["ground_altitude"] = float(_number("launch", "ground_altitude", t["ground_altitude"]))
        if extra["ground_altitude"] > environment["altitude"]:
            raise _err(
                "launch",
                "ground_altitude",
                f"{extra['ground_altitude']!r} m lies above the launch altitude "
                f"{environment['altitude']!r} m; give the ground at or below the start.",
            )
    if cg_offset != 0.0:
        extra["cg_offset"] = cg_offset
    try:
        config = SixDofConfiguration(
            vehicle=vehicle,
            aero=SixDofAerodynamics(**coefficients),
            **environment,
            **extra,
        )
    except ValueError as e:
        raise _err("launch", "altitude", str(e)) from None
    return config, initial


#: `[launch]` keys a trajectory case may replace (sampled values, gradients): the scalars
#: of `[launch]`, the wind as its components (m/s, x downrange, y up, z right).
_LAUNCH_REPLACEABLE = {
    "point_mass": ("muzzle_velocity", "elevation", "elevation_mil", "azimuth", "altitude"),
    "six_dof": (
        "muzzle_velocity",
        "elevation",
        "elevation_mil",
        "azimuth",
        "altitude",
        "twist",
        "roll_rate",
        "roll_angle",
    ),
}
_WIND_KEYS = ("wind_x", "wind_y", "wind_z")
#: `[aero]` keys of each trajectory model (the case builder's own lists).
_TRAJECTORY_AERO = {"point_mass": ("CD",), "six_dof": _SIX_DOF_AERO_KEYS}
#: Suffix of a coefficient factor key: `CD_factor` multiplies C_D (a number or a table).
FACTOR_SUFFIX = "_factor"


def launch_keys(model: str) -> tuple[str, ...]:
    """The keys [`Case.replaced`][] accepts for a trajectory (`[launch]`) case of `model`
    (`"point_mass"`, `"six_dof"`): the `[vehicle]` keys, the `[launch]` scalars, the wind
    components `wind_x`, `wind_y`, `wind_z` (m/s), every `[aero]` key of the model (a
    number replaces a scalar coefficient) and `<key>_factor` (a multiplier of the case's
    coefficient, a number or a Mach table; nominal 1)."""
    aero = _TRAJECTORY_AERO.get(model, _SIX_DOF_AERO_KEYS)
    return (
        ("diameter", "mass", "Ix", "Iy")
        + _LAUNCH_REPLACEABLE.get(model, _LAUNCH_REPLACEABLE["six_dof"])
        + _WIND_KEYS
        + aero
        + tuple(k + FACTOR_SUFFIX for k in aero)
    )


def scaled_coefficient(c, factor):
    """Coefficient `c` (a number or a table, whose values are scaled) times `factor`."""
    if isinstance(c, AbstractCoefficient):
        return eqx.tree_at(lambda t: t.values, c, c.values * factor)
    return c * factor


def _launch_replaced(case: "Case", v: dict) -> tuple:
    """`Case.replaced` of a `[launch]` case (traceable in the values). The case's
    configuration and launch state are copied with only the named fields replaced
    (`dataclasses.replace`), so every other setting of the case is kept."""
    model = case.run.model
    allowed = launch_keys(model)
    unknown = [k for k in v if k not in allowed]
    if unknown:
        raise ValueError(
            f"{case.source}: cannot replace {', '.join(map(repr, unknown))} in a {model} "
            f"trajectory case; replaceable keys: {', '.join(allowed)}."
        )
    if "elevation" in v and "elevation_mil" in v:
        raise ValueError("Give `elevation` (rad) or `elevation_mil`, not both.")
    if "twist" in v and "roll_rate" in v:
        raise ValueError("Give `twist` (calibers per turn) or `roll_rate` (rad/s), not both.")
    cfg, init = case.config, case.initial
    changes: dict[str, Any] = {}
    veh = cfg.vehicle
    if any(k in v for k in ("diameter", "mass", "Ix", "Iy")):
        changes["vehicle"] = dataclasses.replace(
            veh, **{k: v[k] for k in ("diameter", "mass", "Ix", "Iy") if k in v}
        )
    if any(k in v for k in _WIND_KEYS):
        if not (isinstance(cfg.wind, tuple | list) or hasattr(cfg.wind, "shape")):
            raise ValueError(
                f"{case.source}: wind components can be replaced for a constant wind only; "
                f"this case gives a {type(cfg.wind).__name__}."
            )
        changes["wind"] = jnp.stack(
            [
                jnp.asarray(v.get(k, cfg.wind[i]), jnp.result_type(float))
                for i, k in enumerate(_WIND_KEYS)
            ]
        )
    if "altitude" in v:
        changes["altitude"] = v["altitude"]

    def coefficient(name, nominal):
        c = v.get(name, nominal)
        if name + FACTOR_SUFFIX in v:
            c = scaled_coefficient(c, v[name + FACTOR_SUFFIX])
        return c

    aero_keys = [k for k in v if k.removesuffix(FACTOR_SUFFIX) in _TRAJECTORY_AERO.get(model, ())]
    aero_keys = aero_keys or [k for k in v if k.removesuffix(FACTOR_SUFFIX) in _SIX_DOF_AERO_KEYS]
    names = dict.fromkeys(k.removesuffix(FACTOR_SUFFIX) for k in aero_keys)
    if names and hasattr(cfg, "aero"):
        fields = {}
        for k in names:
            nominal = getattr(cfg.aero, k)
            if nominal is None:
                raise ValueError(
                    f"{case.source}: `{k}` is not given in this case (C_Lα follows from "
                    "`CNa`); replace `CNa` instead."
                )
            fields[k] = coefficient(k, nominal)
        changes["aero"] = dataclasses.replace(cfg.aero, **fields)
    elif names:
        if set(names) != {"CD"} or not hasattr(cfg, "drag"):
            raise ValueError(f"{case.source}: cannot replace {', '.join(names)} in this case.")
        changes["drag"] = coefficient("CD", cfg.drag)
    config = dataclasses.replace(cfg, **changes) if changes else cfg

    launch: dict[str, Any] = {}
    if "elevation_mil" in v:
        launch["elevation"] = 2 * math.pi * v["elevation_mil"] / _MIL_PER_TURN
    for k in ("muzzle_velocity", "elevation", "azimuth", "roll_angle"):
        if k in v:
            launch[k] = v[k]
    if "roll_rate" in v:
        launch.update(roll_rate=v["roll_rate"], twist=None)
    elif "twist" in v:
        launch.update(twist=v["twist"], roll_rate=None)
    state = dataclasses.replace(init, **launch) if launch else init
    return config, state


def _run(t):
    _check_keys("run", t, _RUN_KEYS)
    if "duration_cal" in t:
        raise _err("run", "duration_cal", 'only for model = "murphy_cubic"; use `duration` (s).')
    kw: dict[str, Any] = {}
    if "model" in t:
        if not isinstance(t["model"], str) or t["model"] not in MODELS:
            raise _err("run", "model", f"unknown model {t['model']!r}; known: {', '.join(MODELS)}.")
        kw["model"] = t["model"]
    if "solver" in t:
        if not isinstance(t["solver"], str) or t["solver"] not in SOLVERS:
            raise _err(
                "run", "solver", f"unknown solver {t['solver']!r}; known: {', '.join(SOLVERS)}."
            )
        kw["solver"] = t["solver"]
    for k in ("duration", "save_interval", "aoa_limit", "rtol", "atol"):
        if k in t:
            kw[k] = float(_number("run", k, t[k], positive=True))
    if "max_steps" in t:
        kw["max_steps"] = _number("run", "max_steps", t["max_steps"], positive=True, integer=True)
    run = RunSettings(**kw)
    if run.save_interval > run.duration:
        raise _err(
            "run", "save_interval", f"{run.save_interval} s exceeds the duration {run.duration} s."
        )
    return run


def parse_case(data: dict | str, *, source: str = "<string>") -> Case:
    """Build a [`Case`] from a TOML string or an already-parsed dict.

    Raises `CaseError` (a `ValueError`) naming the table and key for unknown or missing
    keys, wrong types and bad values.
    """
    if isinstance(data, str):
        try:
            data = tomllib.loads(data)
        except tomllib.TOMLDecodeError as e:
            raise CaseError(f"{source}: not valid TOML: {e}") from None
    for table in data:
        if table not in _TABLES:
            close = difflib.get_close_matches(table, _TABLES, n=1)
            hint = f" Did you mean [{close[0]}]?" if close else ""
            raise CaseError(
                f"{source}: unknown table [{table}].{hint} Tables: {', '.join(_TABLES)}."
            )
    if "murphy" in data or data.get("run", {}).get("model") == "murphy_cubic":
        return _murphy_case(data, source)
    if "entry" in data or data.get("run", {}).get("model") == "reentry":
        return _reentry_case(data, source)
    trajectory = "launch" in data
    if trajectory and "flight" in data:
        raise CaseError(
            f"{source}: give [launch] (a trajectory from the muzzle) or [flight] (a yaw–roll "
            "flight condition), not both."
        )
    for table in ("vehicle", "launch" if trajectory else "flight", "aero"):
        if table not in data:
            raise CaseError(f"{source}: missing required table [{table}].")
    run = _run(data.get("run", {}))
    if trajectory != (run.model in _TRAJECTORY_MODELS):
        raise _err(
            "run",
            "model",
            f"model {run.model!r} "
            + (
                f"does not fly from a [launch] table; use one of {', '.join(_TRAJECTORY_MODELS)}."
                if trajectory
                else "needs a [launch] table (muzzle_velocity, elevation_mil, ...) instead of "
                "[flight]."
            ),
        )
    veh_t = data["vehicle"]
    cg_offset = 0.0
    if run.model == "six_dof" and isinstance(veh_t, dict) and "cg_offset" in veh_t:
        veh_t = dict(veh_t)
        cg_offset = float(_number("vehicle", "cg_offset", veh_t.pop("cg_offset")))
    vehicle = _vehicle(veh_t)
    if trajectory:
        if "initial" in data:
            raise CaseError(f"{source}: a [launch] case takes its initial state from [launch].")
        atm_t = data.get("atmosphere", {})
        if run.model == "six_dof":
            config, initial = _six_dof_launch(
                data["launch"], vehicle, data["aero"], atm_t, cg_offset
            )
        elif run.model == "modified_point_mass":
            for table, key in (("aero", "trim"), ("launch", "ground_altitude")):
                if key in data.get(table, {}):
                    raise _err(table, key, 'only for model = "six_dof".')
            config, initial = _six_dof_launch(data["launch"], vehicle, data["aero"], atm_t)
        else:
            config, initial = _launch(data["launch"], vehicle, data["aero"], atm_t)
    else:
        if "atmosphere" in data:
            raise CaseError(
                f"{source}: [atmosphere] is for trajectory ([launch]) cases; a [flight] case "
                "sets its atmosphere in [flight]."
            )
        flight = _flight(data["flight"])
        aero = _aero(data["aero"])
        initial = _initial(data.get("initial", {}), flight, vehicle)
        config = Configuration(vehicle=vehicle, flight=flight, aero=aero)
    dispersion = data.get("dispersion", {})
    if not isinstance(dispersion, dict):
        raise CaseError("[dispersion] must be a table.")
    return Case(
        config=config,
        initial=initial,
        run=run,
        dispersion=dispersion,
        source=source,
        data=data,
    )


def _murphy_case(data: dict, source: str) -> Case:
    """A `murphy_cubic` case: `[murphy]` coefficients, `[initial] xi, xi_prime`, `[run]`
    with `duration_cal` (calibers; the time axis of such a case is the arclength, V/d = 1)."""
    from ._models.murphy_cubic import (
        MURPHY_COEFFICIENTS,
        MurphyCoefficients,
        MurphyInitialState,
    )

    for table in data:
        if table not in ("murphy", "initial", "run"):
            raise CaseError(
                f'{source}: table [{table}] is not used by model "murphy_cubic" '
                "(tables: [murphy], [initial], [run])."
            )
    run_t = dict(data.get("run", {}))
    if run_t.get("model") != "murphy_cubic":
        raise _err("run", "model", 'a case with [murphy] needs model = "murphy_cubic".')
    if "murphy" not in data:
        raise CaseError(f'{source}: model "murphy_cubic" needs a [murphy] table.')
    m = data["murphy"]
    _check_keys("murphy", m, MURPHY_COEFFICIENTS)
    for k in ("M0", "H0"):
        if k not in m:
            raise _err("murphy", k, "missing (M0 per cal^2 and H0 per cal are required).")
    coeffs = MurphyCoefficients(**{k: float(_number("murphy", k, v)) for k, v in m.items()})
    init_t = data.get("initial", {})
    _check_keys("initial", init_t, ("xi", "xi_prime"))
    initial = MurphyInitialState(
        xi=_complex("initial", "xi", init_t.get("xi", [0.01, 0.0])),
        xi_prime=_complex("initial", "xi_prime", init_t.get("xi_prime", [0.0, 0.0])),
    )
    if "duration" in run_t:
        raise _err("run", "duration", 'model "murphy_cubic" takes `duration_cal` (calibers).')
    if "duration_cal" not in run_t:
        raise _err("run", "duration_cal", "missing: the run length in calibers.")
    dur = float(_number("run", "duration_cal", run_t.pop("duration_cal"), positive=True))
    run_t["duration"] = dur
    run_t.setdefault("save_interval", dur / 2000)
    run = dataclasses.replace(_run(run_t), duration_cal=dur)
    return Case(config=coeffs, initial=initial, run=run, dispersion={}, source=source, data=data)


_ENTRY_KEYS = ("speed", "altitude", "path_angle", "scale_height", "sea_level_density")
_REENTRY_AERO_KEYS = ("CD", "CNa", "Cma", "Cmq", "Cmpa", "Clp", "Cl0", "trim", "rate_normalization")


def _reentry_case(data: dict, source: str) -> Case:
    """A `reentry` case: `[vehicle]` (with `cg_offset`), `[entry]`, `[aero]` (with
    `trim = [beta_t, alpha_t]`), `[initial] roll_rate, roll_angle, xi, xi_rate`, `[run]`
    (keys: `docs/case-format.md`)."""
    from ._models.reentry import (
        EntryCondition,
        ReentryAerodynamics,
        ReentryConfiguration,
        ReentryInitialState,
    )

    for table in data:
        if table not in ("vehicle", "entry", "aero", "initial", "run", "dispersion"):
            raise CaseError(
                f'{source}: table [{table}] is not used by model "reentry" (tables: '
                "[vehicle], [entry], [aero], [initial], [run], [dispersion])."
            )
    dispersion = data.get("dispersion", {})
    if not isinstance(dispersion, dict):
        raise CaseError(f"{source}: [dispersion] must be a table.")
    for table in ("vehicle", "entry", "aero"):
        if table not in data:
            raise CaseError(f'{source}: model "reentry" needs a [{table}] table.')
    run = _run(data.get("run", {}))
    if run.model != "reentry":
        raise _err("run", "model", 'a case with [entry] needs model = "reentry".')
    veh_t = dict(data["vehicle"])
    _check_keys("vehicle", veh_t, (*_VEHICLE_KEYS, "cg_offset"))
    cg = float(_number("vehicle", "cg_offset", veh_t.pop("cg_offset", 0.0)))
    vehicle = _vehicle(veh_t)
    e = data["entry"]
    _check_keys("entry", e, _ENTRY_KEYS)
    for k in _ENTRY_KEYS[:4]:
        if k not in e:
            raise _err(
                "entry",
                k,
                "missing (required: speed m/s, altitude m, path_angle rad below the "
                "horizontal, scale_height m).",
            )
    entry_kw = {k: float(_number("entry", k, e[k])) for k in _ENTRY_KEYS if k in e}
    for k in ("speed", "altitude", "scale_height", "sea_level_density"):
        if k in entry_kw and entry_kw[k] <= 0:
            raise _err("entry", k, f"must be positive, got {entry_kw[k]!r}.")
    try:
        entry = EntryCondition(**entry_kw)
    except ValueError as err:
        raise _err("entry", "path_angle", str(err)) from None
    a = data["aero"]
    _check_keys("aero", a, _REENTRY_AERO_KEYS)
    for k in ("CD", "CNa", "Cma"):
        if k not in a:
            raise _err("aero", k, "missing (CD, CNa and Cma are required; per rad).")
    norm = a.get("rate_normalization", "pd/V")
    if norm not in ("pd/V", "pd/2V"):
        raise _err("aero", "rate_normalization", f'must be "pd/V" or "pd/2V", got {norm!r}.')
    coeffs = {k: float(_number("aero", k, a[k])) for k in _REENTRY_AERO_KEYS[:7] if k in a}
    if norm == "pd/2V":
        coeffs.update({k: coeffs[k] / 2 for k in ("Cmq", "Clp", "Cmpa") if k in coeffs})
    trim = a.get("trim", [0.0, 0.0])
    if not isinstance(trim, list) or len(trim) != 2:
        raise _err("aero", "trim", f"must be [beta_t, alpha_t] in rad, got {trim!r}.")
    trim = tuple(float(_number("aero", "trim", x)) for x in trim)
    try:
        aero = ReentryAerodynamics(**coeffs, trim=trim)
    except ValueError as err:
        raise _err("aero", "CD", str(err)) from None
    init_t = data.get("initial", {})
    _check_keys("initial", init_t, ("roll_rate", "roll_angle", "xi", "xi_rate"))
    initial = ReentryInitialState(
        roll_rate=float(_number("initial", "roll_rate", init_t.get("roll_rate", 0.0))),
        roll_angle=float(_number("initial", "roll_angle", init_t.get("roll_angle", 0.0))),
        xi=_complex("initial", "xi", init_t["xi"]) if "xi" in init_t else None,
        xi_rate=_complex("initial", "xi_rate", init_t.get("xi_rate", [0.0, 0.0])),
    )
    config = ReentryConfiguration(vehicle=vehicle, aero=aero, entry=entry, cg_offset=cg)
    return Case(
        config=config, initial=initial, run=run, dispersion=dispersion, source=source, data=data
    )


#: Scalar `[aero]` coefficients of a `reentry` case (replaceable and dispersible).
_REENTRY_COEFFICIENTS = _REENTRY_AERO_KEYS[:7]


def entry_keys() -> tuple[str, ...]:
    """The keys [`Case.replaced`][] accepts for a `reentry` (`[entry]`) case: the
    `[vehicle]` keys with `cg_offset` (m), the `[entry]` keys (speed m/s, altitude m,
    path_angle rad, scale_height m, sea_level_density kg/m³), the scalar `[aero]`
    coefficients (per rad; rate derivatives in the case's `rate_normalization`) and the
    `[initial]` `roll_rate` (rad/s) and `roll_angle` (rad)."""
    return (
        (*_VEHICLE_KEYS, "cg_offset") + _ENTRY_KEYS + _REENTRY_COEFFICIENTS
        + ("roll_rate", "roll_angle")
    )  # fmt: skip


def _entry_replaced(case: "Case", v: dict) -> tuple:
    """`Case.replaced` of a `reentry` case (traceable in the values): the configuration
    and initial state copied with only the named fields replaced."""
    allowed = entry_keys()
    unknown = [k for k in v if k not in allowed]
    if unknown:
        raise ValueError(
            f"{case.source}: cannot replace {', '.join(map(repr, unknown))} in a reentry case; "
            f"replaceable keys: {', '.join(allowed)}."
        )
    cfg, init = case.config, case.initial
    changes: dict[str, Any] = {}
    vehicle_keys = [k for k in _VEHICLE_KEYS if k in v]
    if vehicle_keys:
        changes["vehicle"] = dataclasses.replace(cfg.vehicle, **{k: v[k] for k in vehicle_keys})
    if "cg_offset" in v:
        changes["cg_offset"] = v["cg_offset"]
    entry = {k: v[k] for k in _ENTRY_KEYS if k in v}
    if entry:
        changes["entry"] = dataclasses.replace(cfg.entry, **entry)
    pd2v = case.data.get("aero", {}).get("rate_normalization", "pd/V") == "pd/2V"
    aero = {
        k: v[k] / 2 if (pd2v and k in ("Cmq", "Clp", "Cmpa")) else v[k]
        for k in _REENTRY_COEFFICIENTS
        if k in v
    }
    if aero:
        changes["aero"] = dataclasses.replace(cfg.aero, **aero)
    config = dataclasses.replace(cfg, **changes) if changes else cfg
    initial = {k: v[k] for k in ("roll_rate", "roll_angle") if k in v}
    return config, dataclasses.replace(init, **initial) if initial else init


def read_case_text(path: str | Path) -> str:
    """The text of a case file (UTF-8, an optional byte-order mark dropped), or of the
    embedded case of that name when no such file exists.

    Raises `CaseError` naming the file (and, for bytes that are not UTF-8, the line and
    column) when the file is missing, a directory, unreadable or not UTF-8 text.
    """
    # Not `from . import cases`: that asks the package's __getattr__, which imports the
    # whole public API (scipy, xarray: ~1 s) before the case is read.
    _cases = importlib.import_module("jaxflight.cases")

    if not Path(path).exists() and _cases._resolve(str(path)) is not None:
        return _cases.case_text(str(path))
    path = Path(path)
    if path.is_dir():
        raise CaseError(f"Case file {str(path)!r} is a directory; give the .toml file inside it.")
    if not path.exists():
        raise CaseError(
            f"Case file {str(path)!r} does not exist and is not an embedded case name "
            f"(known: {', '.join(_cases.case_names())})."
        )
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise CaseError(f"Case file {str(path)!r} cannot be read: {e.strerror}.") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        start = e.start + (3 if raw.startswith(b"\xef\xbb\xbf") else 0)
        line = raw[:start].count(b"\n") + 1
        col = start - (raw.rfind(b"\n", 0, start) + 1) + 1
        raise CaseError(
            f"{path}:{line}:{col}: byte 0x{raw[start]:02x} is not UTF-8 text; save the case "
            "file as UTF-8 (TOML requires it)."
        ) from None


def load_case(path: str | Path) -> Case:
    """Load a case file (TOML), or an embedded case by name (`"mccoy_308"`).

    A name resolves to the embedded `jaxflight/cases/NAME.toml` only when no file `path`
    exists; [`jaxflight.list_cases`][] lists them. The format: `docs/case-format.md`.
    """
    # Not `from . import cases`: that asks the package's __getattr__, which imports the
    # whole public API (scipy, xarray: ~1 s) before the case is read.
    _cases = importlib.import_module("jaxflight.cases")

    if not Path(path).exists() and _cases._resolve(str(path)) is not None:
        return parse_case(_cases.case_text(str(path)), source=_cases.case_source(str(path)))
    return parse_case(read_case_text(path), source=str(path))


def table1_text() -> str:
    """The TOML text of the embedded default case (Table 1 missile)."""
    return importlib.resources.files("jaxflight.cases").joinpath("table1.toml").read_text()


def table1() -> Case:
    """The embedded default case: the Table 1 missile of the cruciform paper.

    Assumes 6000 m geometric altitude, ISA 1976 (ρ = 0.66011 kg/m³, a = 316.45 m/s,
    V = 246.83 m/s): the paper's "6000 km" is a misprint.
    """
    return parse_case(table1_text(), source="jaxflight/cases/table1.toml")


__all__ = [
    "Case",
    "CaseError",
    "RunSettings",
    "load_case",
    "parse_case",
    "read_case_text",
    "table1",
    "to_toml",
]

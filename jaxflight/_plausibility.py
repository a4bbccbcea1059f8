"""Plausibility warnings: a computed trajectory that left the range of its inputs.

A coefficient table is held at its ends (`docs/case-format.md`) and an atmosphere model
holds only over its altitudes (ISA 1976: 0–86 km geometric). A run that flies beyond them
is computed as documented, but on extrapolated inputs: after the run, the extremes of the
path (from the solution's saved histories, whose entries after a stop hold the stop
state) are compared with the case's tables and atmosphere, and each input left produces
one [`jaxflight.PlausibilityWarning`][] naming it, the range reached and the value held.
"""

import math
import warnings
from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, PyTree

from ._checks import is_concrete

#: Names and units of the path extremes (`path_extremes`).
EXTREME_UNITS = {
    "mach_min": "1",
    "mach_max": "1",
    "altitude_min": "m",
    "altitude_max": "m",
    "total_aoa_max": "rad",
}


_ALTITUDE_SLACK = 1e-3  # m


class PlausibilityWarning(UserWarning):
    """A result computed outside the range of its inputs: a coefficient table's Mach or
    angle-of-attack range left (its end values held), an altitude outside the
    atmosphere model's validity. Not an error: check the result or extend the input."""


def path_extremes(params: PyTree, solution) -> dict[str, Array]:
    """Extremes along a computed trajectory, for the plausibility checks (traceable).

    **Arguments:** the model's parameters and its solution (one run, or a batch under
    `vmap`). A solution with a Mach history (`mach`) gives `mach_min`, `mach_max`; with
    `position` (m, height above the muzzle in column 1) and parameters with an
    `environment` (muzzle altitude), `altitude_min`, `altitude_max` (m above sea level);
    with `total_aoa` (rad), `total_aoa_max`. Every saved entry counts: those after a
    stop hold the stop state. Other solutions give `{}`.
    """
    mach = getattr(solution, "mach", None)
    if mach is None:
        return {}
    out = {"mach_min": jnp.min(mach, axis=-1), "mach_max": jnp.max(mach, axis=-1)}
    env = getattr(params, "environment", None)
    position = getattr(solution, "position", None)
    if env is not None and position is not None:
        h = jnp.asarray(env.altitude)[..., None] + position[..., 1]
        out.update(altitude_min=jnp.min(h, axis=-1), altitude_max=jnp.max(h, axis=-1))
    aoa = getattr(solution, "total_aoa", None)
    if aoa is not None:
        out["total_aoa_max"] = jnp.max(aoa, axis=-1)
    return out


def _held(values) -> str:
    v = np.asarray(values, dtype=float)
    if v.ndim == 0:
        return f"{float(v):g}"
    return "[" + ", ".join(f"{x:g}" for x in v.ravel()) + "]"


def plausibility_messages(case, extremes: Mapping[str, Any]) -> list[str]:
    """The plausibility problems of a run of `case` with these path extremes.

    **Arguments:** `case`: the [`jaxflight.Case`][] that was run; `extremes`: the
    `path_extremes` of its run(s) (any shape: all entries count, NaN ignored).

    **Returns:** one message per input left: each Mach table of `[aero]` whose range the
    path left (1-D tables: the held value; 2-D tables: the held row over angle of attack),
    each 2-D table whose angle-of-attack range the total angle of attack left, and the
    atmosphere when the altitudes left its `valid_altitudes`.
    """
    ext = {}
    for k, v in extremes.items():
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            ext[k] = float(np.min(v)) if k.endswith("_min") else float(np.max(v))
    out = []
    aero = case.data.get("aero", {})
    if "mach_min" in ext:
        lo_m, hi_m = ext["mach_min"], ext["mach_max"]
        for name, table in aero.items():
            if not isinstance(table, Mapping) or "mach" not in table:
                continue
            mach = np.asarray(table["mach"], dtype=float)
            values = np.asarray(table["values"], dtype=float)
            ends = []
            if lo_m < mach[0]:
                ends.append(f"the value at Mach {mach[0]:g}, {_held(values[0])}, is held below it")
            if hi_m > mach[-1]:
                ends.append(
                    f"the value at Mach {mach[-1]:g}, {_held(values[-1])}, is held above it"
                )
            if ends:
                out.append(
                    f"[aero] {name}: the Mach number along the path reached {lo_m:.4g} to "
                    f"{hi_m:.4g}, outside the table's range [{mach[0]:g}, {mach[-1]:g}]; "
                    f"{' and '.join(ends)}. Extend the table."
                )
    if "total_aoa_max" in ext:
        a_max = ext["total_aoa_max"]
        for name, table in aero.items():
            if not isinstance(table, Mapping) or "aoa" not in table:
                continue
            aoa = np.asarray(table["aoa"], dtype=float)
            if a_max > aoa[-1]:
                values = np.asarray(table["values"], dtype=float)
                out.append(
                    f"[aero] {name}: the total angle of attack reached {a_max:.4g} rad "
                    f"({math.degrees(a_max):.3g} deg), beyond the table's aoa range "
                    f"[{aoa[0]:g}, {aoa[-1]:g}] rad; the column at aoa = {aoa[-1]:g} rad, "
                    f"{_held(values[:, -1])} over Mach, is held. Extend the table."
                )
    atmosphere = getattr(case.config, "atmosphere", None)
    valid = getattr(atmosphere, "valid_altitudes", None)
    if valid is not None and "altitude_min" in ext:
        lo_h, hi_h = ext["altitude_min"], ext["altitude_max"]
        # (1 mm of slack: an impact on the muzzle's level at sea level is located to
        # ~1e-10 m, on either side of 0.)
        if lo_h < valid[0] - _ALTITUDE_SLACK or hi_h > valid[1] + _ALTITUDE_SLACK:
            out.append(
                f"atmosphere {type(atmosphere).__name__}: the path reached altitudes "
                f"{lo_h:.6g} to {hi_h:.6g} m, outside the model's validity "
                f"[{valid[0]:g}, {valid[1]:g}] m (geometric); its values there are "
                "extrapolated or clamped. Check [launch] altitude and the trajectory."
            )
    return out


def warn_plausibility(case, extremes: Mapping, *, stacklevel: int = 2) -> list[str]:
    """Issue a [`jaxflight.PlausibilityWarning`][] for each of
    `plausibility_messages``(case, extremes)`; returns the messages. Nothing happens
    for traced extremes (under `jit`/`vmap`: check after the computation)."""
    if not extremes or not is_concrete(dict(extremes)):
        return []
    messages = plausibility_messages(case, extremes)
    for message in messages:
        warnings.warn(message, PlausibilityWarning, stacklevel=stacklevel + 1)
    return messages


__all__ = [
    "EXTREME_UNITS",
    "PlausibilityWarning",
    "path_extremes",
    "plausibility_messages",
    "warn_plausibility",
]

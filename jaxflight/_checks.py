"""Validation of user input before tracing.

Checks run only on concrete values: under `jit`/`vmap`/`grad` the values are tracers,
and the caller is responsible for having validated them (the case loader and the
public entry points validate before they trace).
"""

import jax
import numpy as np


def is_concrete(x) -> bool:
    """True when `x` holds a concrete value (not a JAX tracer)."""
    leaves = jax.tree_util.tree_leaves(x)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def check_finite(name: str, value, *, fix: str = "") -> None:
    """Raise `ValueError` naming `name` if a concrete `value` has NaN or inf entries."""
    if value is None or not is_concrete(value):
        return
    arr = np.asarray(value)
    if arr.dtype == object:
        return
    if not np.all(np.isfinite(arr)):
        msg = f"`{name}` must be finite, got {arr.tolist()!r}."
        if fix:
            msg += " " + fix
        raise ValueError(msg)


def check_positive(name: str, value, *, unit: str = "", fix: str = "") -> None:
    """Raise `ValueError` naming `name` if a concrete `value` is not finite and > 0."""
    if value is None or not is_concrete(value):
        return
    check_finite(name, value, fix=fix)
    arr = np.asarray(value)
    if np.any(arr <= 0):
        u = f" {unit}" if unit else ""
        msg = f"`{name}` must be positive, got {arr.tolist()!r}{u}."
        if fix:
            msg += " " + fix
        raise ValueError(msg)

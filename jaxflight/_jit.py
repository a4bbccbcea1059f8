"""`jit_numbers`: one compiled program for a small pure function of physical values.

Case set-up (the atmosphere at an altitude, the nondimensional parameters, the initial
state) is a few dozen scalar operations. Run eagerly, each is its own dispatch (~10 ms
each at a command's start, most of it looking the program up in the compilation cache);
jitted, they are one. Python numbers become arrays first, so that one program serves every
case: `eqx.filter_jit` alone would treat them as static and compile once per value.
"""

import functools
from collections.abc import Callable
from typing import TypeVar

import equinox as eqx
import jax
import jax.numpy as jnp

_F = TypeVar("_F", bound=Callable)


def _as_array(x):
    if isinstance(x, float | complex) and not isinstance(x, bool):
        return jnp.asarray(x)
    return x


def jit_numbers(fn: _F) -> _F:
    """`fn` under `eqx.filter_jit`, with its Python float and complex arguments (at any
    depth of a pytree) passed as arrays. Integers, strings and `None` stay static."""
    jitted = eqx.filter_jit(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        args, kwargs = jax.tree.map(_as_array, (args, kwargs))
        return jitted(*args, **kwargs)

    return wrapper

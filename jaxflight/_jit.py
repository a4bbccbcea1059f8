"""How set-up code and vector fields become compiled programs: start-up cost.

A command's start is dominated by JAX's per-program overhead, not by computing:

- `eager_jit`: case set-up (the atmosphere at an altitude, the nondimensional parameters,
  the initial state) is a few dozen scalar operations. Run eagerly, each is its own
  dispatch (~10 ms each at a command's start, most of it looking the program up in the
  compilation cache); jitted, they are one. Under a caller's trace (`jit`, `vmap`, `grad`)
  the function is called as it is, so the caller's compiled program is exactly what it was
  without this wrapper: a nested `jit` there would change results in the last bits (XLA
  fuses across the call differently), and recorded ensemble outputs would no longer
  reproduce.
- `traced_once`: a model's vector field as a nested program, traced once per solve.
- `forward_solve`: the adjoint of a solve that is not differentiated.
"""

import functools
from collections.abc import Callable
from typing import TypeVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._kept_programs import kept_program, tracing

_F = TypeVar("_F", bound=Callable)


def _as_array(x):
    # Python floats as arrays, so that one program serves every case (`eqx.filter_jit`
    # would treat them as static and compile once per value). bool is an int: static.
    # A NumPy float64/complex128 scalar (a float subclass: `np.radians(45.0)`) is taken as
    # the Python number, weakly typed like it: otherwise 1.0 and np.float64(1.0) would
    # differ in weak type and compile two programs.
    if isinstance(x, float):
        return jnp.asarray(float(x))
    if isinstance(x, complex):
        return jnp.asarray(complex(x))
    return x


def eager_jit(fn: _F) -> _F:
    """`fn` under `eqx.filter_jit` when called outside any JAX transformation, else `fn`
    itself.

    Python float and complex arguments (at any depth of a pytree) are passed as arrays;
    integers, strings and `None` stay static. A command keeps these programs on disk
    (`_kept_programs`)."""
    jitted = kept_program(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if tracing((args, kwargs)):
            return fn(*args, **kwargs)
        args, kwargs = jax.tree.map(_as_array, (args, kwargs))
        return jitted(*args, **kwargs)

    return wrapper


@eager_jit
def _parameters_program(model, config):
    return model.parameters(config)


def model_parameters(model, config):
    """`model.parameters(config)`, as one program when called eagerly, with the model's
    static choices made from `config` as given (`AbstractModel.static_parameters`): inside
    the program its numbers are traced, and a zero term could not be recognised."""
    return model.static_parameters(_parameters_program(model, config), config)


@eager_jit
def model_init(model, params, initial):
    """`model.init(params, initial)`, as one program when called eagerly."""
    return model.init(params, initial)


def traced_once(fn: _F) -> _F:
    """`fn` (a model's vector field) as a nested program, so that its jaxpr is traced
    once per solve instead of once per use: a diffrax solve traces the vector field ~11
    times (solver step, error estimate, events, dense output, the solution's rates),
    ~0.1 s each for a 6-DOF model. XLA inlines the call, so results are bitwise equal
    (tests/test_startup.py: point-mass, modified-point-mass, 6-DOF and re-entry cases)."""
    return eqx.filter_jit(fn)


def forward_solve():
    """The adjoint for a solve that is not differentiated (a command's single run):
    `diffrax.ForwardMode()` runs the solver as a plain `while` loop, which traces in
    0.2–0.3 s less than the default checkpointed loop, with bitwise the same result."""
    return diffrax.ForwardMode()

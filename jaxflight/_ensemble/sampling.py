"""Sampling a dispersion and turning the draws into batched engine inputs.

Sample `i` of a study with seed `S` uses the key `fold_in(key(S), i)`, and each dispersed
case key `name` within it the key `fold_in(that, crc32(name))`. Every draw therefore
depends only on (seed, global sample index, key name): not on the chunking, the device
count, the executor, or which other keys are dispersed.
"""

import zlib
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .dispersion import Dispersion

#: Largest seed and sample index (both enter `fold_in` as uint32).
MAX_INDEX = 2**32 - 1


def check_seed(seed) -> int:
    """Validate a seed (`0 ≤ seed < 2³²`) before tracing; returns it as `int`."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"`seed` must be an integer, got {seed!r}.")
    if not 0 <= int(seed) <= MAX_INDEX:
        raise ValueError(f"`seed` must lie in [0, 2**32 - 1], got {seed}.")
    return int(seed)


def _name_id(name: str) -> np.uint32:
    return np.uint32(zlib.crc32(name.encode()))


def sample_keys(seed, indices: Int[Array, " n"]):
    """Per-sample PRNG keys `fold_in(key(seed), index)` (traceable in `indices`)."""
    base = jax.random.key(jnp.asarray(seed, dtype=jnp.uint32))
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.asarray(indices, jnp.uint32))


def draw(dispersion: Dispersion, seed, indices, *, dtype=None) -> dict[str, Float[Array, " n"]]:
    """Draw every dispersed key for the global sample `indices`.

    **Arguments:**

    - `dispersion`: the [`Dispersion`].
    - `seed`: integer seed of the study (or a traced uint32 scalar).
    - `indices`: global sample indices, shape (n,).
    - `dtype`: floating dtype of the draws (default: JAX's default float).

    **Returns:** `{case key: (n,) array}` in the case file's units.
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    keys = sample_keys(seed, indices)
    out = {}
    for name, dist in dispersion.distributions.items():
        tag = _name_id(name)
        out[name] = jax.vmap(lambda k, d=dist, t=tag: d.sample(jax.random.fold_in(k, t), dtype))(
            keys
        )
    return out


def nominal_value(case, key: str):
    """The case's nominal value of a dispersible key, in case-file units."""
    data = case.data
    for table in ("vehicle", "flight", "aero", "initial"):
        if key in data.get(table, {}):
            return data[table][key]
    cfg = case.config
    if hasattr(cfg.aero, key):
        return getattr(cfg.aero, key)
    if hasattr(case.initial, key):
        return getattr(case.initial, key)
    raise KeyError(key)


def apply_samples(case, values: Mapping[str, Array], *, n: int | None = None):
    """Batched engine inputs from a case with some keys replaced.

    **Arguments:**

    - `case`: the nominal [`jaxflight.Case`][].
    - `values`: `{case key: (n,) array}` of replacement values in case-file units (the
      draws of [`draw`], possibly plus nominal overrides for gradients). Every array
      must have the same length n; scalars broadcast.
    - `n`: the sample count (needed only when no value is an (n,) array).

    **Returns:** `(params, xi0, dxi0_ds, roll_angle0, pbar0)`: batched
    [`jaxflight.NondimensionalParameters`][] (leaves of shape (n,)) and the Murphy initial
    state, each (n,). Traceable and differentiable in `values`.
    """
    names = tuple(values)
    arrays = tuple(jnp.asarray(values[k]) for k in names)
    if n is None:
        n = max((a.shape[0] for a in arrays if a.ndim == 1), default=1)
    arrays = tuple(jnp.broadcast_to(a, (n,)) for a in arrays)

    def one(*vals):
        v = dict(zip(names, vals))
        config, state = case.replaced(v)
        params = config.nondimensional()
        xi0, dxi0, phi0, pbar0 = state.resolve(params)
        dtype = jnp.result_type(float)
        return params, xi0, dxi0, jnp.asarray(phi0, dtype), jnp.asarray(pbar0, dtype)

    if not names:
        return _broadcast(one(), n)
    return jax.vmap(one)(*arrays)


def apply_samples_model(case, model, values: Mapping[str, Array], *, n: int | None = None):
    """Batched inputs of the contract engine ([`jaxflight.run_model_chunk`][]) from a case
    of any model with some keys replaced.

    **Arguments:** as [`apply_samples`], plus `model`, the case's model instance.

    **Returns:** `(params, y0)`: the model's parameter pytree with every leaf batched over
    the n samples, and the initial states `(n, state)`; built per sample by
    `case.replaced` → `model.parameters` → `model.init` (traceable, differentiable).
    """
    names = tuple(values)
    arrays = tuple(jnp.asarray(values[k]) for k in names)
    if n is None:
        n = max((a.shape[0] for a in arrays if a.ndim == 1), default=1)
    arrays = tuple(jnp.broadcast_to(a, (n,)) for a in arrays)

    def one(*vals):
        config, initial = case.replaced(dict(zip(names, vals)))
        params = model.parameters(config)
        y0 = model.init(params, initial)
        return jax.tree.map(jnp.asarray, params), y0

    if not names:
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), one())
    return jax.vmap(one)(*arrays)


def uses_contract_engine(model) -> bool:
    """Whether ensembles of `model` run on the contract engine
    ([`jaxflight.run_model_chunk`][]): every model without a phasor form
    (`engine_form()` is `None`), e.g. the trajectory, re-entry and polar models."""
    return model.engine_form() is None


def _broadcast(tree, n):
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), tree)


__all__ = [
    "apply_samples",
    "apply_samples_model",
    "check_seed",
    "draw",
    "nominal_value",
    "sample_keys",
    "uses_contract_engine",
]

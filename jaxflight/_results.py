"""Result codes of an integration: an `equinox.Enumeration`, one item per outcome."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Int, Shaped


class _ResultsMeta(type(eqx.Enumeration)):
    """Adds the integer-code helpers to the enumeration class (not as items)."""

    @property
    def names(cls) -> tuple[str, ...]:
        """The item names, in code order (`names[code]`)."""
        return tuple(cls._name_to_item)

    @property
    def messages(cls) -> tuple[str, ...]:
        """The item messages, in code order (`messages[code]`)."""
        return tuple(cls._index_to_message)

    def code(cls, item) -> Int[Array | np.ndarray, "*batch"]:
        """The integer code(s) of an item, or of an item name (`RESULTS.code("diverged")`).

        The one conversion from the enumeration to the integer codes that batched
        outputs, netCDF and JSON store: int32, a NumPy array for a concrete item.
        """
        if isinstance(item, str):
            if item not in cls._name_to_item:
                raise ValueError(
                    f"{item!r} is not a result name; the names are {', '.join(cls.names)}."
                )
            item = cls._name_to_item[item]
        if not isinstance(item, cls):
            raise TypeError(
                f"RESULTS.code needs a RESULTS item or name, got {type(item).__name__}; "
                "integer codes are already codes."
            )
        return item._value

    def item(cls, code: Shaped[ArrayLike, "*batch"]) -> "RESULTS":
        """The item(s) of integer code(s): the inverse of [`code`][jaxflight.RESULTS]."""
        if isinstance(code, cls):
            return code
        if not isinstance(code, jax.core.Tracer):
            bad = np.asarray(code)
            if not np.issubdtype(bad.dtype, np.integer) or np.any((bad < 0) | (bad >= len(cls))):
                raise ValueError(f"result codes must be integers in [0, {len(cls)}), got {code!r}.")
        item_type = type(next(iter(cls._name_to_item.values())))
        return item_type(jnp.asarray(code, dtype=jnp.int32), cls)

    def _index(cls, code) -> int:
        if isinstance(code, cls):
            code = code._value
        index = int(code)
        if not 0 <= index < len(cls):
            raise ValueError(f"result codes are integers in [0, {len(cls)}), got {index}.")
        return index

    def name(cls, code) -> str:
        """Name of one concrete result (integer code or item)."""
        return cls.names[cls._index(code)]

    def message(cls, code) -> str:
        """Human-readable message of one concrete result (integer code or item)."""
        return cls.messages[cls._index(code)]

    def counts(cls, codes) -> dict[str, int]:
        """Number of trajectories per result name, from integer codes (any shape)."""
        if isinstance(codes, cls):
            codes = codes._value
        codes = np.asarray(codes).ravel()
        return {n: int(np.sum(codes == i)) for i, n in enumerate(cls.names)}


class RESULTS(eqx.Enumeration, metaclass=_ResultsMeta):
    """The outcome of an integration, an [`equinox.Enumeration`](https://docs.kidger.site/equinox/api/enumerations/)
    (as `diffrax.RESULTS`). Items, with their integer codes and messages:

    - `successful` (0): reached the final time.
    - `diverged` (1): stopped because |ξ| exceeded `aoa_limit` (the cubic aerodynamics
      are only valid at moderate yaw). The state at the stop is kept.
    - `max_steps_reached` (2): the adaptive solver ran out of steps; try increasing
      `max_steps` or loosening `rtol`.
    - `nonfinite` (3): the state became NaN or infinite (bad parameters).
    - `solver_failed` (4): any other solver failure (e.g. step size collapsed).
    - `max_duration` (5): a trajectory had not reached the ground at `duration`; increase
      the duration.

    Inside traced code the items are used as an enumeration: `RESULTS.where(pred, a, b)`,
    `a == RESULTS.diverged`, `RESULTS[item]` (the message).

    Solutions and batched outputs store the **integer codes** (`sol.result`, an int32
    array, so runs can be stacked, written to netCDF/JSON and compared with NumPy).
    Helpers on the class convert between the two:

    - `RESULTS.code(item_or_name)`: the integer code(s) of an item (or of a name), e.g.
      `out.result == RESULTS.code(RESULTS.diverged)`.
    - `RESULTS.item(codes)`: integer codes back to an item, e.g.
      `RESULTS.item(sol.result) == RESULTS.successful`.
    - `RESULTS.name(code)`, `RESULTS.message(code)`: name and message of one concrete
      code (or item); `RESULTS.names`, `RESULTS.messages`: all of them in code order.
    - `RESULTS.counts(codes)`: number of trajectories per result name.
    """

    successful = "reached the final time"
    diverged = "stopped: total angle of attack exceeded aoa_limit"
    max_steps_reached = "stopped: maximum number of solver steps reached; increase `max_steps`"
    nonfinite = "stopped: the state became NaN or infinite"
    solver_failed = "stopped: the solver failed (step size collapsed?)"
    max_duration = "stopped at `duration` before reaching the ground; increase `duration`"

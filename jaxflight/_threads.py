"""Independent parts of a batch on CPU threads.

XLA-CPU runs one computation on one core, but computations launched from different Python
threads run concurrently: a batch whose members are independent (ensemble samples, the
shots of a firing table) runs as equal parts, one per core (measured 1.9× on 2 cores for
both, `docs/ensemble-engine.md`, `jaxflight.firing_table`).
"""

import concurrent.futures
import os
import threading
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import jax

_LOCK = threading.Lock()
_WARM: set = set()  # signatures whose program has been compiled (see `map_in_threads`)


def default_threads() -> int:
    """CPU cores this process may use (`os.sched_getaffinity`): the default number of
    threads of [`jaxflight.run_chunk`][] and [`jaxflight.firing_table`][]."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def resolve_threads(threads: Any) -> int:
    """`threads` checked (a positive integer), or `default_threads()` for None. (Any
    value is accepted here, so that a bad one gets this message, not a type-check error.)"""
    if threads is None:
        return default_threads()
    if not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1):
        raise ValueError(f"`threads` must be a positive integer or None, got {threads!r}.")
    return threads


def signature(args: Any) -> Hashable:
    """What a compiled program of `args` depends on: their tree structure, the shape and
    dtype of every array leaf and the other leaves themselves."""
    leaves, treedef = jax.tree.flatten(args)
    return treedef, tuple((x.shape, x.dtype) if hasattr(x, "shape") else x for x in leaves)


def map_in_threads(
    fn: Callable[..., Any], parts: Sequence[tuple], program: Any = None, *, compiles: bool = True
) -> list:
    """`[fn(*p) for p in parts]`, the parts run concurrently, one thread each.

    `fn` should return computed values (block until ready), so that the threads overlap
    the computation itself. `program`: the arguments that determine the compiled program
    the parts share (every part the same shapes; see `signature`). The first call for a
    program runs its first part alone, so that concurrent threads do not compile it twice
    (also when its signature cannot be hashed). `compiles=False`: `fn` compiles nothing
    (an already built kernel); every part runs concurrently from the start.
    """
    sig = signature(program)
    try:
        with _LOCK:
            first = compiles and sig not in _WARM
    except TypeError:  # an unhashable leaf
        first, sig = True, None
    outs = {}
    if first:
        outs[0] = fn(*parts[0])
        if sig is not None:
            with _LOCK:
                _WARM.add(sig)
    rest = [i for i in range(len(parts)) if i not in outs]
    if rest:
        with concurrent.futures.ThreadPoolExecutor(len(rest)) as pool:
            outs.update(zip(rest, pool.map(lambda i: fn(*parts[i]), rest)))
    return [outs[i] for i in range(len(parts))]

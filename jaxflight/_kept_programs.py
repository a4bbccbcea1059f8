"""Compiled programs kept on disk between runs of a command: a repeated command skips tracing.

JAX's persistent compilation cache skips XLA's compilation, but each new process still
traces and lowers a program to find its cache key: 0.5–0.7 s for a yaw–roll `simulate`,
the largest part of a repeated command's start. Here a command's top-level program is
keyed by everything that determines it, without tracing it:

- the static part of its arguments (pickled: model and solver types, settings, names)
  and the shape, dtype and weak type of every array argument;
- the package's own source (every `.py` file), the versions of Python, jax, jaxlib,
  equinox, diffrax, lineax, optimistix and numpy, every `jax.config` value, the `JAX_*`, `XLA_*` and `EQX_*`
  environment variables, and the machine (platform, backend version, CPU flags);

and its executable is stored and loaded with `jax.experimental.serialize_executable`.
A program that cannot be kept is compiled as usual: host callbacks (`--debug`), a custom
call other than LAPACK's, an argument that does not pickle or whose code is outside the
package and its dependencies (a user's own model class: its edits would not change the
key), a closure, a backend other than the CPU. An entry that fails to load is deleted and rebuilt.

Only the CLI turns this on (`enable`, with the compilation cache, `--no-cache` turns both
off); the Python API compiles as `eqx.filter_jit` does. Entries are pickles from the
user's own cache directory, trusted as JAX's own cache is.
"""

import functools
import hashlib
import io
import os
import pickle
import platform
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import equinox as eqx
import jax
from jax._src import core as _jax_core

from ._files import atomic_output

_F = TypeVar("_F", bound=Callable)
_FORMAT = 2
_PROTOCOL = 4
#: Entries kept; beyond that the least recently used are deleted (10 kB–3.4 MB each).
MAX_ENTRIES = 64

_directory: Path | None = None


class _Slot:
    """Where an array of a program's output goes."""

    def __eq__(self, other):  # equal after unpickling
        return isinstance(other, _Slot)

    def __hash__(self):
        return 0


_SLOT = _Slot()
#: What happened to the calls in this process that looked for a kept program (for tests).
counts = {"loaded": 0, "stored": 0, "not_stored": 0}
_in_memory: dict = {}


def enable(directory: Path | None) -> None:
    """Keep programs under `directory` (None: off, the default)."""
    global _directory
    _directory = None if directory is None else Path(directory)


def directory() -> Path | None:
    """Where programs are kept in this process, or None when off."""
    return _directory


@functools.cache
def _source_digest() -> bytes:
    root = Path(__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.digest()


def _cpu_flags() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("flags", "Features")):
                    return line
    except OSError:
        pass
    return platform.processor()


@functools.cache
def _machine_digest() -> bytes:
    from importlib import metadata

    versions = []
    for name in ("jax", "jaxlib", "equinox", "diffrax", "lineax", "optimistix", "numpy"):
        try:
            versions.append(metadata.version(name))
        except metadata.PackageNotFoundError:
            versions.append(None)
    client = jax.devices()[0].client
    devices = [d.device_kind for d in jax.devices()]
    parts = (sys.version, platform.machine(), versions, client.platform)
    parts += (client.platform_version, devices, _cpu_flags())
    return hashlib.sha256(repr(parts).encode()).digest()


def _settings_digest() -> bytes:
    # Read at every call: a command may change the configuration after the first program.
    env = sorted((k, v) for k, v in os.environ.items() if k.startswith(("JAX_", "XLA_", "EQX_")))
    config = sorted((k, repr(v)) for k, v in jax.config.values.items())
    return hashlib.sha256(repr((env, config)).encode()).digest()


#: Code a kept program may depend on: covered by the source digest or the versions. A
#: static argument from anywhere else (a user's own model class) is not kept: its code
#: could change without changing the key.
_KNOWN_CODE = ("jaxflight", "diffrax", "equinox", "lineax", "optimistix", "jax", "jaxlib")
_KNOWN_CODE += ("nanobind", "numpy", "builtins", "copyreg", "collections", "functools", "_codecs")


class _KeyPickler(pickle.Pickler):
    """A pickle of the static arguments that refuses code from outside `_KNOWN_CODE`."""

    def persistent_id(self, obj):
        for owner in (type(obj), obj) if callable(obj) else (type(obj),):
            module = getattr(owner, "__module__", None) or "builtins"
            if module.split(".")[0] not in _KNOWN_CODE:
                raise ValueError(f"code outside the package: {module}")
        return None  # pickled as usual


def _pickle_static(static) -> bytes:
    buffer = io.BytesIO()
    _KeyPickler(buffer, protocol=_PROTOCOL).dump(static)
    return buffer.getvalue()


def _key(fn, leaves, treedef, static) -> str:
    if fn.__closure__ or "<locals>" in fn.__qualname__:
        raise ValueError("a closure: its captured values are not in the key")
    if fn.__module__.split(".")[0] not in _KNOWN_CODE:
        raise ValueError(f"code outside the package: {fn.__module__}")
    h = hashlib.sha256()
    h.update(repr((_FORMAT, fn.__module__, fn.__qualname__)).encode())
    h.update(_source_digest())
    h.update(_machine_digest())
    h.update(_settings_digest())
    h.update(_pickle_static((static, treedef)))
    avals = [(x.shape, x.dtype.str, bool(getattr(x, "weak_type", False))) for x in leaves]
    h.update(repr(avals).encode())
    return h.hexdigest()


def _lapack_calls(compiled) -> bool | None:
    """Whether the program calls LAPACK; None if it makes any other custom call.

    A CPU program calls LAPACK (QR, triangular solves: an event's root find) through
    handlers that JAX initialises when it lowers such a call, and a loaded program is not
    lowered: `_initialise_handlers` does it, as `jax.export` does (without it the first
    loaded point-mass run segfaulted). Programs with any other custom call (host
    callbacks, other libraries) are not stored."""
    targets = set(re.findall(r'custom_call_target="([^"]+)"', compiled.as_text()))
    return bool(targets) if all(t.startswith("lapack_") for t in targets) else None


def _initialise_handlers() -> bool:
    try:
        from jax._src.lax.linalg import initialize_lapack
    except ImportError:  # a JAX without it: nothing is loaded (a segfault otherwise)
        return False
    initialize_lapack()
    return True


def _load(path: Path, key: str):
    from jax.experimental.serialize_executable import deserialize_and_load

    try:
        data = path.read_bytes()
    except OSError:  # not stored yet, or an unreadable directory: compile
        return None
    try:
        fmt, stored_key, payload, skeleton, lapack = pickle.loads(data)
        if (fmt, stored_key) != (_FORMAT, key):
            raise ValueError("entry of another key")
        if lapack and not _initialise_handlers():  # (imports scipy.linalg: 0.2 s)
            return None
        compiled = deserialize_and_load(*payload)
    except Exception:  # truncated, corrupt or foreign: rebuilt by this call
        return None
    try:
        os.utime(path)  # recently used
    except OSError:
        pass
    return compiled, skeleton


def _store(path: Path, key: str, compiled, skeleton, lapack: bool) -> bool:
    from jax.experimental.serialize_executable import serialize

    try:
        entry = (_FORMAT, key, serialize(compiled), skeleton, lapack)
        data = pickle.dumps(entry, protocol=_PROTOCOL)
    except Exception:  # host callbacks, or an output that does not pickle
        return False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp:  # never a half-written entry under the key's name
            tmp.write_bytes(data)
        entries = sorted(path.parent.glob("*.pkl"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-MAX_ENTRIES]:
            old.unlink(missing_ok=True)
    except OSError:  # a full or read-only cache: the command goes on without it
        return False
    return True


def tracing(tree) -> bool:
    """Whether a JAX transformation is active (`jit`, `vmap`, `grad`, `eval_shape`), even
    when `tree` itself holds concrete values closed over by the traced function."""
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(tree)):
        return True
    # No public API says whether a trace is active; without this one, assume one is
    # (the plain function: correct, only slower when eager).
    clean = getattr(_jax_core, "trace_state_clean", None)
    return clean is None or not clean()


def _rebuild(skeleton, arrays):
    arrays = iter(arrays)
    slots, tree = jax.tree.flatten(skeleton)
    return jax.tree.unflatten(tree, [next(arrays) if isinstance(x, _Slot) else x for x in slots])


_cache_hits = 0  # JAX's persistent-cache hits in this process, once `_compile` listens
_listening = False


def _count_cache_hit(event: str, **kwargs) -> None:
    global _cache_hits
    if event == "/jax/compilation_cache/cache_hits":
        _cache_hits += 1


def _compile(lowered):
    """The compiled program, and whether it calls LAPACK (None: it cannot be kept, for a
    custom call other than LAPACK's or because JAX's persistent cache gave it).

    An executable that JAX's persistent cache loaded serialises without its machine code
    (jax 0.10.2: "Function ... not found" when the stored copy runs), so a program that
    can be kept is compiled past that cache, through a private switch of JAX (without it,
    the program is compiled as usual and not kept). Which custom calls a program makes is
    read from its lowering, so a program that cannot be kept still uses the cache."""
    from jax._src import compilation_cache as cc

    global _listening
    if not _listening:
        jax.monitoring.register_event_listener(_count_cache_hit)
        _listening = True
    lowered_calls = set(re.findall(r"custom_call @([\w.$-]+)", lowered.as_text()))
    keepable = all(t.startswith("lapack_") for t in lowered_calls)
    switch = keepable and hasattr(cc, "is_cache_used") and hasattr(cc, "_cache_used")
    if switch:
        cc.is_cache_used(jax.devices()[0].client)  # settle JAX's once-per-process check
        used, cc._cache_used = cc._cache_used, False
    hits = _cache_hits
    try:
        compiled = lowered.compile()
    finally:
        if switch:
            cc._cache_used = used
    if not keepable or _cache_hits != hits:
        return compiled, None
    return compiled, _lapack_calls(compiled)


def kept_program(fn: _F) -> _F:
    """`eqx.filter_jit(fn)`, whose compiled program is kept on disk while `enable`d.

    For a command's programs called outside any JAX transformation; under a trace, or
    while off, it is `eqx.filter_jit(fn)`."""
    jitted = eqx.filter_jit(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        # CPU only: the one backend whose loaded programs were checked (custom calls).
        if _directory is None or tracing((args, kwargs)) or jax.default_backend() != "cpu":
            return jitted(*args, **kwargs)
        dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        try:
            key = _key(fn, leaves, treedef, static)
        except Exception:  # a closure, or a static argument that does not pickle or whose
            return jitted(*args, **kwargs)  # code is outside the package
        if key in _in_memory:  # loaded or compiled earlier in this process
            compiled, skeleton = _in_memory[key]
            return _rebuild(skeleton, compiled(*leaves))
        path = _directory / f"{key}.pkl"
        entry = _load(path, key)
        if entry is not None:
            try:
                # Run to the end here: a loaded program that fails does so at its first
                # run (the CPU runs asynchronously); it is then compiled afresh.
                arrays = jax.block_until_ready(entry[0](*leaves))
            except Exception:
                path.unlink(missing_ok=True)
            else:
                counts["loaded"] += 1
                _in_memory[key] = entry
                return _rebuild(entry[1], arrays)
        box = {}

        def flat(*flat_leaves):
            a, k = eqx.combine(jax.tree.unflatten(treedef, flat_leaves), static)
            out = fn(*a, **k)
            # The output's structure as a pytree with a slot per array, pickled whole (the
            # pickle of a treedef drops equinox's static fields).
            box["skeleton"] = jax.tree.map(lambda x: _SLOT if eqx.is_array(x) else x, out)
            return tuple(x for x in jax.tree.leaves(out) if eqx.is_array(x))

        compiled, lapack = _compile(jax.jit(flat).lower(*leaves))
        stored = lapack is not None and _store(path, key, compiled, box["skeleton"], lapack)
        counts["stored" if stored else "not_stored"] += 1
        _in_memory[key] = (compiled, box["skeleton"])
        return _rebuild(box["skeleton"], compiled(*leaves))

    return wrapper

"""jaxflight: differentiable, vmappable pitch–yaw–roll dynamics of spinning and finned
projectiles, with roll-orientation-dependent (Maple–Synge) aerodynamics.

Importing jaxflight never changes JAX's global configuration: enable float64 yourself
with `jax.config.update("jax_enable_x64", True)` (the CLI and the tests do).
"""

# The public names live in `_api` (explicit `from ._x import f as f` re-exports) and are
# loaded on first access (PEP 562), so that the command line starts without importing JAX.
import importlib as _importlib
import types as _types
import typing as _typing

from ._version import __version__ as __version__

if _typing.TYPE_CHECKING:
    from ._api import *  # noqa: F403


def _load_api() -> _types.ModuleType:
    # import_module, not `from . import _api`: the latter calls this module's __getattr__.
    return _importlib.import_module(f"{__name__}._api")


def _public_names() -> list[str]:
    return [n for n in vars(_load_api()) if not n.startswith("_")]


def __getattr__(name: str) -> _typing.Any:
    if name == "__all__":
        return _public_names()
    if name.startswith("__"):
        raise AttributeError(name)
    api = _load_api()
    try:
        # A submodule (e.g. `_case`) is bound here by importing `_api`.
        value = globals()[name] if name in globals() else getattr(api, name)
    except AttributeError:
        raise AttributeError(f"module 'jaxflight' has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_public_names()})

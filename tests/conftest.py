"""Test configuration: float64 everywhere (accuracy tests), shared fixtures, and JAX's
persistent compilation cache for the test session."""

import os

_CACHE = os.environ.get("JAXFLIGHT_TEST_NO_CACHE", "").strip() in ("", "0")
if _CACHE:
    # diffrax's runtime input checks are host callbacks, and programs with callbacks are
    # never cached; `simulate` makes the same checks in Python before compiling, so the
    # session runs equinox's checks in "nan" mode (non-finite results still fail tests).
    os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import jaxflight as jf  # noqa: E402


def test_cache_dir():
    """Where the test session keeps compiled programs: `$JAXFLIGHT_TEST_CACHE_DIR`, else
    `jax-tests` beside the CLI's cache (`$XDG_CACHE_HOME/jaxflight/jax-tests`, default
    `~/.cache/jaxflight/jax-tests`). Outside the checkout, so a fresh clone on a machine
    that ran the suite before starts warm; JAX keys every entry by the program itself, so
    an edited function compiles anew."""
    from pathlib import Path

    from jaxflight._cli import cache_dir

    if os.environ.get("JAXFLIGHT_TEST_CACHE_DIR"):
        return Path(os.environ["JAXFLIGHT_TEST_CACHE_DIR"]).expanduser()
    return cache_dir().parent / "jax-tests"


test_cache_dir.__test__ = False  # a helper, not a test


def _compile_without_llvm_passes(config):
    """The default suite (`-m "not slow"`, also the jaxtyping pass) compiles XLA at LLVM -O0.

    It is compile-bound and its runs are small: LLVM's optimisation passes cost more than
    they save (the default suite cold 471 -> 362 s on 2 cores; XLA's backend compilation of
    two test modules 57 -> 38 s). XLA's HLO passes still run; results are IEEE arithmetic at
    either level (no fast-math) and every bitwise invariance test holds; an adaptive solve
    can move in the last bits, so the recorded outputs are computed at the default level in
    a child process (tests/test_recorded_outputs.py). The slow tests are compute-bound and
    keep the default level. `JAXFLIGHT_TEST_FULL_OPT=1` keeps it for every run. The backend
    is not initialised yet here (nothing has computed), so `XLA_FLAGS` still applies.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    # what the user had, for the tests that run the program as users do (child processes)
    os.environ.setdefault("JAXFLIGHT_TEST_USER_XLA_FLAGS", flags)
    if os.environ.get("JAXFLIGHT_TEST_FULL_OPT", "").strip() not in ("", "0"):
        return
    if (config.getoption("markexpr", "") or "").replace(" ", "") != "notslow":
        return
    if "xla_backend_optimization_level" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_backend_optimization_level=0".strip()


def pytest_configure(config):
    """Keep compiled programs between test runs in `test_cache_dir()`, shared by xdist
    workers: a cache size limit switches on JAX's file lock (the `filelock` package), so
    two workers never read a half-written entry. `JAXFLIGHT_TEST_NO_CACHE=1` switches it
    off (and keeps equinox's runtime checks raising); a `JAX_COMPILATION_CACHE_DIR` set by
    the user is left alone.
    """
    _compile_without_llvm_passes(config)
    if not _CACHE or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    path = test_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # no writable cache directory: compile every program
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.05)
    try:
        import filelock  # noqa: F401
    except ImportError:
        # No lock without filelock: one directory per worker is then the safe choice.
        worker = os.environ.get("PYTEST_XDIST_WORKER")
        if worker:
            jax.config.update("jax_compilation_cache_dir", str(path / worker))
    else:
        jax.config.update("jax_compilation_cache_max_size", 4 * 1024**3)


@pytest.fixture(scope="session")
def table1_case():
    """The embedded Table 1 case."""
    return jf.table1()


@pytest.fixture(scope="session")
def table1_params(table1_case):
    """Nondimensional parameters of the Table 1 missile."""
    return table1_case.config.nondimensional()

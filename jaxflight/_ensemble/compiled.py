"""The engine's tile function as a C kernel compiled from its own jaxpr (CPU, eager calls).

[`EnsembleSettings`][jaxflight.EnsembleSettings]`.backend` selects it: `"auto"` (default)
uses it for eager CPU calls when a C compiler is found (`$CC`, else `cc`/`gcc`), `"xla"`
never, `"compiled"` always (an error naming the cause if it cannot). Under a JAX
transformation (`jit`, `grad`, `vmap`) the XLA program runs: the kernel has no derivative.

One kernel serves every step level (the level is an argument) of a model form, settings,
parameter layout and dtype. The C source comes from `_codegen.translate` of the same
`_run_tile` jaxpr XLA compiles, for one lane group of 16 samples, so the physics, the error
estimate, the dense maximum, masking and flags are the engine's own. It is compiled with
`-O1 -ftree-vectorize -march=native -ffp-contract=fast -fno-math-errno -fno-trapping-math` (no fast-math:
NaN and infinity tests keep their meaning) and kept in `$XDG_CACHE_HOME/jaxflight/kernels`
(or `$JAXFLIGHT_KERNEL_CACHE`; `JAXFLIGHT_KERNEL_CACHE=off` keeps none), keyed by the
source and the compiler's identity; a repeated run loads it in milliseconds.

Results agree with the XLA program's to rounding (the compiler contracts multiply-adds
differently), not bitwise; per sample they depend on nothing but the sample, so they do not
change with the chunk size, the position in the chunk or the thread count.
"""

import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._files import user_cache_root
from .._kept_programs import _cpu_flags
from .._threads import map_in_threads
from . import _codegen


def has_avx512() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return any(line.startswith("flags") and " avx512f" in line for line in f)
    except OSError:
        return False


#: Bytes of one SIMD register: a lane group is one register of samples (8 float64 or 16
#: float32 with AVX-512). Measured on resonance-mc (one thread, float64): 8 samples per group
#: 15,100–17,500 trajectories/s, 16 samples 11,700–12,900 (temporaries spill), 4 samples
#: 10,900; float32 16 samples 42,000–45,500, 8 samples 34,000.
VECTOR_BYTES = 64 if has_avx512() else 32


def lanes(dtype) -> int:
    """Samples per lane group of a kernel in `dtype` (one vector register of them)."""
    return max(1, VECTOR_BYTES // np.dtype(dtype).itemsize)


CFLAGS = (
    "-O1",
    "-ftree-vectorize",
    "-march=native",
    "-ffp-contract=fast",
    "-fno-math-errno",
    "-fno-trapping-math",
    "-fPIC",
    "-shared",
)
CACHE_ENV = "JAXFLIGHT_KERNEL_CACHE"
BACKENDS = ("auto", "xla", "compiled")

_lock = threading.Lock()
_kernels: dict = {}
_unsupported: dict = {}
_noted: set = set()
_log = logging.getLogger(__name__)
stats = {"built": 0, "loaded": 0, "translated": 0}


class KernelUnavailable(RuntimeError):
    """The compiled backend cannot run here (no C compiler, an unsupported primitive)."""


@functools.cache
def compiler() -> tuple[str, str] | None:
    """`(path, version line)` of the C compiler, or None."""
    for name in [os.environ.get("CC"), "cc", "gcc", "clang"]:
        if not name:
            continue
        path = shutil.which(name)
        if path is None:
            continue
        try:
            out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            continue
        if out.returncode == 0:
            return path, (out.stdout.splitlines() or [""])[0]
    return None


def note_fallback(reason: str) -> None:
    """Log, once per reason, that `backend = "auto"` runs the XLA program instead (the
    results are as valid; only slower)."""
    with _lock:
        if reason in _noted:
            return
        _noted.add(reason)
    _log.info("jaxflight: compiled engine backend not used (%s): running the XLA program.", reason)


def cache_dir() -> Path | None:
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.strip().lower() in ("", "0", "off", "none") else Path(env)
    return user_cache_root() / "kernels"


def require() -> None:
    """`KernelUnavailable` naming the cause unless a kernel can run (`backend =
    "compiled"`: a C compiler and the CPU backend)."""
    if not available():
        raise KernelUnavailable(
            "`backend = 'compiled'` needs a C compiler and the CPU backend "
            f"(compiler: {compiler()}, JAX backend: {jax.default_backend()}); use "
            "backend = 'auto' or 'xla'."
        )


def available() -> bool:
    """Whether eager CPU chunks can use the compiled kernel on this machine."""
    return compiler() is not None and jax.default_backend() == "cpu"


class Kernel:
    """A loaded kernel: `run(leaves, n)` on flat input leaves of `n` samples."""

    def __init__(self, lib, in_avals, out_avals, out_tree, per_sample, lanes=1):
        self._fn = lib.kernel_groups
        self._fn.restype = None
        self._fn.argtypes = [ctypes.c_int64, ctypes.c_int64] + [ctypes.c_void_p] * 6
        self.in_avals = in_avals
        self.out_avals = out_avals
        self.out_tree = out_tree
        self.per_sample = per_sample
        self.lanes = lanes

    def run(self, leaves, n, threads):
        L = self.lanes
        groups = -(-n // L)
        pad = groups * L - n
        ins, in_stride = [], []
        for x, aval, ps in zip(leaves, self.in_avals, self.per_sample):
            x = np.asarray(x, dtype=aval.dtype)
            if ps:
                if pad:
                    x = np.concatenate([x, np.broadcast_to(x[:1], (pad,) + x.shape[1:])])
                x = np.ascontiguousarray(x)
                in_stride.append(x.strides[0] * L)
            else:
                x = np.ascontiguousarray(x)
                in_stride.append(0)
            ins.append(x)
        outs = [np.empty((groups * L,) + tuple(a.shape[1:]), a.dtype) for a in self.out_avals]
        out_stride = [o.strides[0] * L if o.ndim else 0 for o in outs]
        p_in = (ctypes.c_void_p * len(ins))(*[x.ctypes.data for x in ins])
        p_out = (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])
        s_in = (ctypes.c_int64 * len(ins))(*in_stride)
        s_out = (ctypes.c_int64 * len(outs))(*out_stride)
        n_in, n_out = len(ins), len(outs)

        def part(g0, g1):
            # ctypes releases the GIL: parts run on all cores at once
            self._fn(g0, g1, p_in, s_in, n_in, p_out, s_out, n_out)

        parts = max(1, min(threads, groups))
        bounds = [groups * k // parts for k in range(parts + 1)]
        map_in_threads(part, list(zip(bounds[:-1], bounds[1:])), compiles=False)
        return jax.tree.unflatten(self.out_tree, [jnp.asarray(o[:n]) for o in outs])

    def __call__(self, *leaves):
        """One call of the kernel on whole arrays (no lane groups): outputs as numpy."""
        ins = [
            np.require(np.asarray(x, a.dtype), requirements="C")
            for x, a in zip(leaves, self.in_avals)
        ]
        for x, a in zip(ins, self.in_avals):
            if x.shape != tuple(a.shape):
                raise ValueError(f"argument of shape {x.shape}, expected {tuple(a.shape)}")
        outs = [np.empty(a.shape, a.dtype) for a in self.out_avals]
        p_in = (ctypes.c_void_p * max(1, len(ins)))(*[x.ctypes.data for x in ins])
        p_out = (ctypes.c_void_p * max(1, len(outs)))(*[o.ctypes.data for o in outs])
        zeros_in = (ctypes.c_int64 * max(1, len(ins)))()
        zeros_out = (ctypes.c_int64 * max(1, len(outs)))()
        self._fn(0, 1, p_in, zeros_in, len(ins), p_out, zeros_out, len(outs))
        return jax.tree.unflatten(self.out_tree, outs)


def compile_function(fn, *args) -> Kernel:
    """`fn` (traceable, static shapes) translated to C and compiled: a callable on numpy
    arrays shaped like `args` (for tests of the translation). Raises `KernelUnavailable`."""
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(*args)
    try:
        source, _ = _codegen.translate(closed)
    except _codegen.Unsupported as e:
        raise KernelUnavailable(str(e)) from e
    return Kernel(
        _build(source),
        [v.aval for v in closed.jaxpr.invars],
        [v.aval for v in closed.jaxpr.outvars],
        jax.tree.structure(out_shape),
        [False] * len(closed.jaxpr.invars),
    )


def _build(source: str, extra_flags: tuple[str, ...] = ()) -> ctypes.CDLL:
    cc = compiler()
    if cc is None:
        raise KernelUnavailable("no C compiler found (set $CC, or install gcc)")
    # `-march=native`: the CPU's features are part of the key (a shared cache directory
    # must not hand one machine's kernel to another)
    flags = (*CFLAGS, *extra_flags)
    ident = "\0".join([source, " ".join(flags), cc[1], _cpu_flags(), platform.machine()])
    key = hashlib.sha256(ident.encode()).hexdigest()
    where = cache_dir()
    if where is not None:
        so = where / f"engine_{key[:32]}.so"
        if so.exists():
            try:
                lib = ctypes.CDLL(str(so))
                stats["loaded"] += 1
                return lib
            except OSError:
                so.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="jaxflight-kernel-") as tmp:
        c_file = Path(tmp) / "kernel.c"
        c_file.write_text(source)
        out = Path(tmp) / "kernel.so"
        proc = subprocess.run(
            [cc[0], *flags, "-o", str(out), str(c_file), "-lm"],
            capture_output=True,
            text=True,
            timeout=900,
        )
        if proc.returncode != 0:
            raise KernelUnavailable(f"the C compiler failed: {proc.stderr.strip()[:2000]}")
        stats["built"] += 1
        if where is not None:
            try:
                where.mkdir(parents=True, exist_ok=True)
                fd, tmp_so = tempfile.mkstemp(dir=where, suffix=".so.tmp")
                os.close(fd)
                shutil.copyfile(out, tmp_so)
                os.replace(tmp_so, so)
                return ctypes.CDLL(str(so))
            except OSError:
                pass  # an unwritable cache: use the temporary build
        # dlopen keeps the mapping after the file is removed
        return ctypes.CDLL(str(out))


def kernel(key, trace, lanes, outline=None, extra_flags=()) -> Kernel:
    """The kernel for `key` (hashable), built from `trace()` → (closed jaxpr, out tree,
    per-sample flags of the inputs) on first use; called programs of at least `outline`
    equations become C functions (`_codegen.translate`), `extra_flags` follow `CFLAGS`.
    Raises `KernelUnavailable`."""
    with _lock:
        if key in _kernels:
            return _kernels[key]
        if key in _unsupported:
            raise KernelUnavailable(_unsupported[key])
        try:
            closed, out_tree, per_sample = trace()
            source, _ = _codegen.translate(closed, outline=outline)
            stats["translated"] += 1
        except _codegen.Unsupported as e:
            _unsupported[key] = f"the engine's program uses {e}, which the C translation lacks"
            raise KernelUnavailable(_unsupported[key]) from e
        try:
            lib = _build(source, tuple(extra_flags))
        except (OSError, subprocess.SubprocessError) as e:
            # no temporary directory, a compiler that cannot run or hangs: XLA instead
            _unsupported[key] = f"building the kernel failed: {type(e).__name__}: {e}"
            raise KernelUnavailable(_unsupported[key]) from e
        except KernelUnavailable as e:
            _unsupported[key] = str(e)
            raise
        k = Kernel(
            lib,
            [v.aval for v in closed.jaxpr.invars],
            [v.aval for v in closed.jaxpr.outvars],
            out_tree,
            per_sample,
            lanes,
        )
        _kernels[key] = k
        return k

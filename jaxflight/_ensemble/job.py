"""An ensemble study as a job, and computing one chunk of it.

A study is described by an [`EnsembleJob`]: plain data (the case as TOML text, the
dispersion table, the seed, the sample count, the chunk size, the model name and the
engine settings) that pickles to any worker. Chunk `c` holds the global samples
`[c·C, min((c+1)·C, N))`; its inputs are drawn from `fold_in(key(seed), index)`
(`sampling.py`), so a sample's result does not depend on the chunk it falls in, on the
device count, or on the executor. Every chunk is computed at the full chunk size (the
tail of the last one is padded with the next global indices and discarded), so one
compilation serves the whole run.

This module holds the job and the chunk functions only; the run loop (`driver.py`) and
the executors (`executors.py`) import it, and it imports neither.
"""

import concurrent.futures
import dataclasses
import hashlib
import json
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._case import Case, parse_case, to_toml
from .._models import MODELS
from .dispersion import Dispersion
from .sampling import apply_samples, apply_samples_model, check_seed, draw, uses_contract_engine

#: Default number of samples per chunk.
DEFAULT_CHUNK_SIZE = 4096
#: Largest study: sample indices (and the padding of the last chunk) must fit in uint32.
MAX_SAMPLES = 2**31


# --- the job ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class EnsembleJob:
    """Everything needed to compute any chunk of a study, as plain (picklable) data.

    - `case_text`: the case as TOML; its `[dispersion]` table is the dispersion used.
    - `seed`: study seed, `0 ≤ seed < 2³²`. `n_samples`: N. `chunk_size`: C.
    - `model`: model name (`jaxflight.MODELS`). `settings`: engine settings as keywords of
      `EnsembleSettings`.
    """

    case_text: str
    seed: int
    n_samples: int
    chunk_size: int
    model: str
    settings: tuple[tuple[str, Any], ...]

    @property
    def n_chunks(self) -> int:
        return -(-self.n_samples // self.chunk_size)

    def chunk_range(self, index: int) -> tuple[int, int]:
        """Global sample range `[start, stop)` of chunk `index`."""
        start = index * self.chunk_size
        return start, min(start + self.chunk_size, self.n_samples)

    def describe(self) -> dict:
        """JSON-safe description (what the manifest stores and resume compares)."""
        return {
            "case_sha256": hashlib.sha256(self.case_text.encode()).hexdigest(),
            "seed": self.seed,
            "n_samples": self.n_samples,
            "chunk_size": self.chunk_size,
            "model": self.model,
            "settings": {k: v for k, v in self.settings},
        }

    @property
    def fingerprint(self) -> str:
        """Hash of `describe()`: equal fingerprints mean identical studies."""
        return hashlib.sha256(json.dumps(self.describe(), sort_keys=True).encode()).hexdigest()

    @property
    def compile_key(self) -> str:
        """What the compiled chunk function depends on (not the seed or N)."""
        d = self.describe()
        key = (d["case_sha256"], d["model"], d["settings"], self.chunk_size)
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def _settings_kwargs(settings) -> tuple[tuple[str, Any], ...]:
    # `solver` (contract engine only) is left out while unset, so that yaw–roll studies keep
    # the fingerprints they had before it existed (their run directories stay resumable).
    return tuple(
        (f.name, getattr(settings, f.name))
        for f in dataclasses.fields(settings)
        if not (f.name == "solver" and settings.solver is None)
    )


def make_job(
    case: Case,
    *,
    n_samples: int,
    seed: int,
    dispersion: Dispersion | Mapping | None = None,
    chunk_size: int | None = None,
    settings=None,
    model: str | None = None,
) -> EnsembleJob:
    """Validate a study's arguments (before any tracing) and package them as a job.

    **Arguments:** as [`run_ensemble`].
    """
    from .engine import EnsembleSettings

    if not isinstance(case, Case):
        raise TypeError(f"`case` must be a jaxflight Case, got {type(case).__name__}.")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) or n_samples < 1:
        raise ValueError(f"`n_samples` must be a positive integer, got {n_samples!r}.")
    seed = check_seed(seed)
    if n_samples > MAX_SAMPLES:
        raise ValueError(
            f"`n_samples` (--samples) must be at most 2**31 = {MAX_SAMPLES}, got {n_samples}; "
            "split the study into several runs with different seeds."
        )
    chunk_size = DEFAULT_CHUNK_SIZE if chunk_size is None else chunk_size
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, int | np.integer)
        or chunk_size < 1
    ):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    chunk_size = int(min(chunk_size, n_samples))
    if dispersion is None:
        dispersion = Dispersion.from_table(case.dispersion)
    elif not isinstance(dispersion, Dispersion):
        dispersion = Dispersion(dispersion)
    dispersion.check_case(case)
    model = case.run.model if model is None else model
    if model not in MODELS:
        raise ValueError(f"Unknown model {model!r}; known: {', '.join(MODELS)}.")
    if settings is None:
        settings = EnsembleSettings(
            duration=case.run.duration,
            aoa_limit=case.run.aoa_limit,
            rtol=case.run.rtol,
            atol=case.run.atol,
        )
    elif not isinstance(settings, EnsembleSettings):
        raise TypeError(f"`settings` must be an EnsembleSettings, got {type(settings).__name__}.")
    # Tolerances left at None mean the defaults: state them, so that the same study asked
    # for through the CLI ([run] rtol/atol) and through Python has one fingerprint.
    rtol, atol = settings.tolerances
    settings = dataclasses.replace(settings, rtol=rtol, atol=atol)
    if settings.solver is None:  # the contract engine integrates as the case's `simulate`
        settings = dataclasses.replace(settings, solver=_contract_solver(case, model))
    data = {k: v for k, v in case.data.items() if k != "dispersion"}
    if len(dispersion):
        data["dispersion"] = dispersion.to_table()
    return EnsembleJob(
        case_text=to_toml(data),
        seed=seed,
        n_samples=int(n_samples),
        chunk_size=chunk_size,
        model=model,
        settings=_settings_kwargs(settings),
    )


# --- computing one chunk --------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Prepared:
    case: Case
    dispersion: Dispersion
    model: Any
    settings: Any
    dtype: Any


_PREPARED: dict[str, _Prepared] = {}
_COMPILED: dict[tuple, Any] = {}
# Runs the chunk in flight (its engine threads are its own), so that the driver writes the
# previous chunk meanwhile.
_BACKGROUND = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="jaxflight-chunk")


def prepare(job: EnsembleJob, *, enable_x64: bool = False) -> _Prepared:
    """Parse a job's case, dispersion, model and settings (cached per process).

    A float64 job needs `jax_enable_x64`: with `enable_x64` (fresh worker processes)
    it is switched on, otherwise its absence raises `ValueError`.
    """
    got = _PREPARED.get(job.compile_key)
    if got is None:
        from .engine import EnsembleSettings

        settings = EnsembleSettings(**dict(job.settings))
        if getattr(settings, "dtype", "float64") == "float64" and not jax.config.jax_enable_x64:
            if not enable_x64:
                raise ValueError(
                    "The ensemble runs in float64 (settings.dtype) but JAX is in float32 "
                    "mode: call `jax.config.update('jax_enable_x64', True)` first, or use "
                    "dtype='float32'."
                )
            jax.config.update("jax_enable_x64", True)
        case = parse_case(job.case_text, source="<ensemble job>")
        got = _Prepared(
            case=case,
            dispersion=Dispersion.from_table(case.dispersion),
            model=MODELS[job.model](),
            settings=settings,
            dtype=jnp.dtype(getattr(settings, "dtype", "float64")),
        )
        _PREPARED[job.compile_key] = got
    return got


def inputs_function(prep: _Prepared):
    """`g(seed, indices) -> (draws, inputs)`: the chunk's sampled values and the engine's
    inputs `(params, ξ₀, ξ'₀, φ₀, p̄₀)`."""

    def g(seed, indices):
        draws = draw(prep.dispersion, seed, indices, dtype=prep.dtype)
        if uses_contract_engine(prep.model):
            inputs = apply_samples_model(prep.case, prep.model, draws, n=indices.shape[0])
        else:
            inputs = apply_samples(prep.case, draws, n=indices.shape[0])
        inputs = jax.tree.map(
            lambda x: x.astype(prep.dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, inputs
        )
        return draws, inputs

    return g


def _contract_solver(case, model: str) -> str | None:
    """The case's `[run] solver` for models on the contract engine (None otherwise: the
    yaw–roll engine's method is `EnsembleSettings.method`)."""
    return case.run.solver if uses_contract_engine(MODELS[model]()) else None


def chunk_function(prep: _Prepared, *, threads: int | None = None):
    """`f(seed, indices) -> (draws, ChunkOutputs)`: sampling, inputs and the engine.

    Called eagerly, the sampling runs as one jitted computation and the engine splits the
    chunk across `threads` CPU threads; traced (under `jit`/`shard_map`), it is one program
    and the engine runs on one thread.
    """
    from .engine import run_chunk

    g = jax.jit(inputs_function(prep))
    if uses_contract_engine(prep.model):
        from .contract_engine import run_model_chunk

        def f(seed, indices):
            draws, inputs = g(seed, indices)
            return draws, run_model_chunk(prep.model, *inputs, prep.settings, threads=threads)

        return f

    def f(seed, indices):
        draws, inputs = g(seed, indices)
        return draws, run_chunk(prep.model, *inputs, prep.settings, threads=threads)

    return f


def _compiled(job: EnsembleJob, devices, threads=None):
    from .engine import COMPILER_OPTIONS

    key = (job.compile_key, None if devices is None else tuple(d.id for d in devices), threads)
    fn = _COMPILED.get(key)
    if fn is None:
        prep = prepare(job)
        if devices is None or uses_contract_engine(prep.model):
            # (Contract-engine chunks run on the default device: its step-budget
            # retries are eager.)
            # Called eagerly, so that the engine can use several threads.
            fn = chunk_function(prep, threads=threads)
        else:
            from jax.sharding import AxisType, PartitionSpec as P

            mesh = jax.make_mesh(
                (len(devices),), ("sample",), axis_types=(AxisType.Auto,), devices=devices
            )
            sharded = jax.jit(
                jax.shard_map(
                    chunk_function(prep),
                    mesh=mesh,
                    in_specs=(P(), P("sample")),
                    out_specs=P("sample"),
                    check_vma=False,
                ),
                compiler_options=COMPILER_OPTIONS,
            )
            fn = _refined_after(sharded, prep)
        _COMPILED[key] = fn
    return fn


def _refined_after(sharded, prep):
    """The sharded chunk, then (eagerly) the engine's per-sample step refinement, which a
    traced program cannot do: results equal the local path's."""
    from .engine import refine_chunk

    inputs = jax.jit(inputs_function(prep))

    def fn(seed, indices):
        draws, out = sharded(seed, indices)
        _, args = inputs(seed, indices)
        return draws, refine_chunk(prep.model, *args, prep.settings, out)

    return fn


def padded_size(job: EnsembleJob, n_devices: int = 1) -> int:
    """Chunk length actually computed: C rounded up to a multiple of the device count."""
    return -(-job.chunk_size // n_devices) * n_devices


def launch_chunk(job: EnsembleJob, index: int, *, devices=None, threads: int | None = None):
    """Start chunk `index` in the background and return a handle for [`collect_chunk`].

    `devices`: `None` (JAX's default device; the engine uses `threads` CPU threads,
    default all cores) or a sequence of local devices to shard the samples across.
    """
    if not 0 <= index < job.n_chunks:
        raise ValueError(f"chunk index {index} outside [0, {job.n_chunks}).")
    start, _ = job.chunk_range(index)
    fn = _compiled(job, devices, threads)
    size = padded_size(job, 1 if devices is None else len(devices))
    indices = np.arange(start, start + size, dtype=np.uint32)
    args = (jnp.asarray(job.seed, dtype=jnp.uint32), jnp.asarray(indices))
    if devices is not None:
        return index, fn(*args)  # asynchronous dispatch
    return index, _BACKGROUND.submit(fn, *args)


def collect_chunk(job: EnsembleJob, handle) -> dict[str, np.ndarray]:
    """Wait for a launched chunk and return `{variable: numpy array}` for its samples."""
    index, result = handle
    draws, out = result.result() if isinstance(result, concurrent.futures.Future) else result
    start, stop = job.chunk_range(index)
    n = stop - start
    arrays = {k: np.asarray(v)[:n] for k, v in draws.items()}
    if not hasattr(out, "final_xi"):  # the contract engine
        arrays.update({k: np.asarray(v)[:n] for k, v in out.summaries.items()})
        arrays.update(
            result=np.asarray(out.result, dtype=np.int32)[:n],
            stop_time=np.asarray(out.stop_time)[:n],
            error_ratio=np.asarray(out.error_ratio)[:n],
            step_level=np.asarray(out.step_level, dtype=np.int32)[:n],
            refinements=np.asarray(out.refinements, dtype=np.int32)[:n],
            final_state=np.asarray(out.final_state)[:n],
        )
        arrays.update({k: np.asarray(v)[:n] for k, v in out.extremes.items()})
        return arrays
    final_xi = np.asarray(out.final_xi)[:n]
    arrays.update(
        max_total_aoa=np.asarray(out.max_total_aoa)[:n],
        time_of_max_aoa=np.asarray(out.time_of_max_aoa)[:n],
        final_roll_rate=np.asarray(out.final_roll_rate)[:n],
        final_alpha=final_xi.imag.copy(),
        final_beta=final_xi.real.copy(),
        lock_in=np.asarray(out.lock_in, dtype=bool)[:n],
        result=np.asarray(out.result, dtype=np.int32)[:n],
        stop_time=np.asarray(out.stop_time)[:n],
        error_ratio=np.asarray(out.error_ratio)[:n],
        step_level=np.asarray(out.step_level, dtype=np.int32)[:n],
        refinements=np.asarray(out.refinements, dtype=np.int32)[:n],
        final_state=np.asarray(out.final_state)[:n],
    )
    if out.history_xi is not None:
        hxi = np.asarray(out.history_xi)[:n]
        arrays.update(
            history_time=np.asarray(out.history_time)[:n],
            history_alpha=hxi.imag.copy(),
            history_beta=hxi.real.copy(),
            history_roll_rate=np.asarray(out.history_roll_rate)[:n],
        )
    return arrays


def compute_chunk(
    job: EnsembleJob, index: int, *, devices=None, threads: int | None = None
) -> dict[str, np.ndarray]:
    """Compute chunk `index` of `job`; returns `{variable: numpy array}` for its samples.

    **Arguments:**

    - `job`: the [`EnsembleJob`].
    - `index`: chunk number, `0 ≤ index < job.n_chunks`.
    - `devices`: `None` to run on the default device, or a sequence of local devices to
      shard the chunk's samples across (`shard_map`).
    - `threads`: CPU threads for the engine on the default device (default: all cores).

    Inputs appear under their case keys; outputs as in `output.OUTPUT_VARIABLES`.
    """
    return collect_chunk(job, launch_chunk(job, index, devices=devices, threads=threads))


__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "MAX_SAMPLES",
    "EnsembleJob",
    "chunk_function",
    "collect_chunk",
    "compute_chunk",
    "inputs_function",
    "launch_chunk",
    "make_job",
    "padded_size",
    "prepare",
]

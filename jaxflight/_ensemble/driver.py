"""Chunked Monte Carlo runs: compute chunk by chunk, write as they finish, resume.

The study and its chunks (`EnsembleJob`, `make_job`, `prepare`, the chunk functions) are
in `job.py`; this module is the run loop: it hands the job's chunks to an executor
(`executors.py`), writes each finished chunk with a manifest, and resumes or merges.
"""

import json
import shutil
import time
from collections.abc import Mapping
from pathlib import Path

import jax
import numpy as np
import xarray as xr

from .._case import Case, parse_case
from .._models import MODELS
from .._plausibility import EXTREME_UNITS, warn_plausibility
from .dispersion import Dispersion
from .engine import EnsembleSettings
from .executors import AbstractExecutor
from .job import (
    DEFAULT_CHUNK_SIZE as DEFAULT_CHUNK_SIZE,
    EnsembleJob as EnsembleJob,
    collect_chunk as collect_chunk,
    compute_chunk as compute_chunk,
    launch_chunk as launch_chunk,
    make_job as make_job,
    prepare as prepare,
)
from .output import (
    chunk_dataset,
    data_digest,
    encode_attrs,
    merge_chunks,
    write_json,
    write_netcdf,
)
from .sampling import uses_contract_engine

_MANIFEST = "manifest.json"
_FORMAT = 1


# --- the run ------------------------------------------------------------------------------


def versions() -> dict[str, str]:
    """Versions recorded in every output file."""
    import diffrax
    import equinox

    from .._version import __version__

    return {
        "jaxflight_version": __version__,
        "jax_version": jax.__version__,
        "diffrax_version": diffrax.__version__,
        "equinox_version": equinox.__version__,
    }


def output_attrs(job: EnsembleJob) -> dict:
    """Global attributes of the output: the case text, the study and the versions."""
    prep_table = parse_case(job.case_text).dispersion
    return {
        "Conventions": "CF-1.10",
        "title": "jaxflight Monte Carlo ensemble",
        "source": "jaxflight run_ensemble",
        "job_fingerprint": job.fingerprint,
        "case": job.case_text,
        "seed": job.seed,
        "n_samples": job.n_samples,
        "chunk_size": job.chunk_size,
        "model": job.model,
        "dispersion": prep_table,
        "settings": {k: v for k, v in job.settings},
        "result_codes": {n: i for i, n in enumerate(_result_names())},
        **versions(),
    }


def _result_names():
    from .._results import RESULTS

    return RESULTS.names


def run_directory(out: str | Path) -> Path:
    """The run directory of an output file: `results.nc` → `results.chunks/`."""
    out = Path(out)
    return out.with_name(out.stem + ".chunks")


def _chunk_file(run_dir: Path, index: int) -> Path:
    return run_dir / f"chunk_{index:06d}.nc"


class ResumeError(ValueError):
    """A run directory cannot be resumed safely; the message names the file and the fix."""


def _check_run_directory(out: Path, run_dir: Path) -> None:
    """Checks of `out` and its run directory before any computing."""
    from .._files import check_output_path

    check_output_path(out, suffixes=(".nc", ".nc4", ".cdf", ".netcdf"), what="output file")
    if run_dir.is_symlink():
        raise ResumeError(
            f"Run directory {str(run_dir)!r} is a symbolic link: chunk files are written and "
            "deleted there, so it must be a real directory. Remove the link or choose another "
            "output name."
        )
    if run_dir.exists() and not run_dir.is_dir():
        raise ResumeError(
            f"{str(run_dir)!r} (the run directory of {str(out)!r}) is a file; move it away or "
            "choose another output name."
        )


def _read_manifest(path: Path) -> dict:
    fix = "delete the run directory to start afresh"
    if path.is_dir() or path.is_symlink():
        raise ResumeError(f"Manifest {str(path)!r} is not a regular file; {fix}.")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ResumeError(f"Manifest {str(path)!r} is unreadable ({e}); {fix}.") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.setdefault("completed", {}), dict):
        raise ResumeError(f"Manifest {str(path)!r} is not a jaxflight manifest; {fix}.")
    return manifest


def verify_chunk(job: EnsembleJob, run_dir: Path, index: int, manifest: dict | None) -> dict:
    """Check that a chunk file belongs to `job` and is intact; returns its manifest entry.

    A chunk file carries the job's fingerprint (hash of the case text, seed, sample count,
    chunk size, model and settings), its index and a SHA-256 of its data; the manifest,
    when it lists the chunk, must agree. Raises `ResumeError` naming the file otherwise.
    """
    import netCDF4

    path = _chunk_file(run_dir, index)
    fix = "delete it and run again with --resume (resume=True) to recompute it"
    if path.is_symlink() or not path.is_file():
        raise ResumeError(f"Chunk {str(path)!r} is not a regular file; {fix}.")
    try:
        with netCDF4.Dataset(path, "r") as nc:
            attrs = {a: nc.getncattr(a) for a in nc.ncattrs()}
            digest = data_digest(nc)
            n = len(nc.dimensions["sample"]) if "sample" in nc.dimensions else -1
    except (OSError, RuntimeError, ValueError, KeyError) as e:
        raise ResumeError(f"Chunk {str(path)!r} is unreadable or truncated ({e}); {fix}.") from None
    if attrs.get("job_fingerprint") != job.fingerprint:
        raise ResumeError(
            f"Chunk {str(path)!r} belongs to another study (seed {_plain(attrs.get('seed'))}, other "
            f"case or settings), not to this one (seed {job.seed}); delete the run directory "
            "or use another output name."
        )
    start, stop = job.chunk_range(index)
    if int(attrs.get("chunk_index", -1)) != index or n != stop - start:
        raise ResumeError(f"Chunk {str(path)!r} holds another chunk's samples; {fix}.")
    if attrs.get("data_sha256") != digest:
        raise ResumeError(f"Chunk {str(path)!r} fails its checksum (modified?); {fix}.")
    entry = (manifest or {}).get("completed", {}).get(str(index))
    if entry is not None and entry.get("data_sha256") not in (None, digest):
        raise ResumeError(f"Chunk {str(path)!r} differs from the manifest's record; {fix}.")
    return {
        "file": path.name,
        "data_sha256": digest,
        "start": start,
        "stop": stop,
        **({"counts": entry["counts"]} if entry and "counts" in entry else {}),
    }


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def _check_foreign_files(run_dir: Path, job: EnsembleJob) -> None:
    # Chunk files beyond this study's chunk count cannot be ours: refuse rather than guess.
    for p in run_dir.glob("chunk_*.nc"):
        try:
            index = int(p.stem.split("_", 1)[1])
        except ValueError:
            continue
        if not 0 <= index < job.n_chunks:
            raise ResumeError(
                f"Chunk {str(p)!r} is outside this study's {job.n_chunks} chunks; delete the "
                "run directory or use another output name."
            )


def run_ensemble(
    case: Case,
    *,
    n_samples: int,
    seed: int,
    dispersion: Dispersion | Mapping | None = None,
    chunk_size: int | None = None,
    out: str | Path | None = None,
    executor: str | AbstractExecutor | None = None,
    resume: bool = False,
    settings: EnsembleSettings | None = None,
    model: str | None = None,
    progress: bool = False,
    keep_chunks: bool = False,
    report: dict | None = None,
) -> xr.Dataset:
    """Run a Monte Carlo dispersion study of a case, chunk by chunk.

    **Arguments:**

    - `case`: the nominal [`jaxflight.Case`][].
    - `n_samples`: number of samples N. `seed`: integer seed (`0 ≤ seed < 2³²`).
    - `dispersion`: a [`Dispersion`] (or its table form); default the case's
      `[dispersion]` table.
    - `chunk_size`: samples per chunk (default 4096, at most N); memory is bounded by
      the chunk.
    - `out`: netCDF file for the merged results. With `out`, each finished chunk is
      written to the run directory `<out stem>.chunks/` with a manifest, merged into
      `out` at the end, and the run directory removed (unless `keep_chunks`). Without
      `out`, everything stays in memory.
    - `executor`: `"local"` (default), `"sharded"`, `"dask"`, or an executor object from
      `executors.py`.
    - `resume`: continue an interrupted run: finished chunks in the run directory are
      skipped (the job must match, else `ValueError`).
    - `settings`: engine `EnsembleSettings` (default: the case's duration and
      `aoa_limit`). `model`: model name (default: the case's `[run] model`).
    - `progress`: show a tqdm progress bar. `report`: a dict filled with bookkeeping
      (chunks computed/skipped, per-chunk wall and write times).

    **Returns:** an `xarray.Dataset` over `sample`: the sampled inputs under their case
    keys, `max_total_aoa` (rad), `time_of_max_aoa` (s), `final_roll_rate` (rad/s),
    `final_alpha`, `final_beta` (rad), `lock_in`, `result` (`jaxflight.RESULTS` codes),
    `stop_time` (s), `final_state`, and the histories if asked for (models on the contract
    engine: their summaries and, for trajectories, the path extremes `mach_min`,
    `mach_max`, `altitude_min`, `altitude_max`, `total_aoa_max`, from which a
    [`jaxflight.PlausibilityWarning`][] names each table or atmosphere range left); attributes hold the
    case (TOML text), the study and the versions of jaxflight, jax and diffrax. With
    `out`, the dataset is opened lazily from the file.
    """
    from .executors import AbstractExecutor, get_executor

    job = make_job(
        case,
        n_samples=n_samples,
        seed=seed,
        dispersion=dispersion,
        chunk_size=chunk_size,
        settings=settings,
        model=model,
    )
    if dict(job.settings).get("dtype", "float64") == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "The ensemble runs in float64 (settings.dtype) but JAX is in float32 mode: call "
            "`jax.config.update('jax_enable_x64', True)` first, or use dtype='float32'."
        )
    owned = not isinstance(executor, AbstractExecutor)
    executor = get_executor(executor)
    try:
        ds = _run(job, executor, out, resume, progress, keep_chunks, report)
    finally:
        if owned:
            executor.close()
    # Samples whose path left a coefficient table's or the atmosphere's range: one warning
    # per input, over the whole study.
    warn_plausibility(case, {k: ds[k].values for k in EXTREME_UNITS if k in ds})
    return ds


def _run(job, executor, out, resume, progress, keep_chunks, report):
    attrs = encode_attrs(output_attrs(job))
    info = report if report is not None else {}
    info.update(computed=[], skipped=[], chunk_wall_s={}, chunk_write_s={}, failed_samples=[])

    all_chunks = list(range(job.n_chunks))
    todo = all_chunks
    run_dir = None
    manifest = None
    if out is not None:
        out = Path(out)
        run_dir = run_directory(out)
        manifest_path = run_dir / _MANIFEST
        _check_run_directory(out, run_dir)
        if run_dir.exists() and not resume:
            raise FileExistsError(
                f"Run directory {str(run_dir)!r} exists (an interrupted run?): pass "
                "`resume=True` (CLI: --resume) to continue it, or delete it."
            )
        run_dir.mkdir(exist_ok=True)
        if manifest_path.exists() or manifest_path.is_symlink():
            manifest = _read_manifest(manifest_path)
            if manifest.get("fingerprint") != job.fingerprint:
                raise ValueError(
                    f"Cannot resume: {str(run_dir)!r} belongs to a different study "
                    f"({manifest.get('job')}); this one is {job.describe()}. Use another "
                    "`out` or delete the run directory."
                )
        else:
            manifest = {
                "format": _FORMAT,
                "fingerprint": job.fingerprint,
                "job": job.describe(),
                "n_chunks": job.n_chunks,
                "completed": {},
                "versions": versions(),
            }
        done = [c for c in all_chunks if _chunk_file(run_dir, c).exists()]
        for c in done:
            # A chunk is only reused when it provably belongs to this study and is intact.
            manifest["completed"][str(c)] = verify_chunk(job, run_dir, c, manifest)
        _check_foreign_files(run_dir, job)
        write_json(manifest, manifest_path)
        info["skipped"] = done
        todo = [c for c in all_chunks if c not in set(done)]

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=job.n_samples, unit="sample", desc="mc", dynamic_ncols=True)
        bar.update(sum(np.subtract(*job.chunk_range(c)[::-1]) for c in info["skipped"]))
    in_memory: dict[int, xr.Dataset] = {}
    parsed = parse_case(job.case_text)
    inputs = tuple(parsed.dispersion)
    # Contract-engine studies label the final state with the model's own component names.
    model = MODELS[job.model]()
    labels = model.state_names if uses_contract_engine(model) else None
    t_last = time.perf_counter()
    try:
        for index, arrays in executor.map_chunks(job, todo):
            now = time.perf_counter()
            info["chunk_wall_s"][index] = now - t_last
            start, stop = job.chunk_range(index)
            bad = np.flatnonzero(np.isin(arrays["result"], (2, 3, 4)))
            info["failed_samples"].extend((start + bad).tolist())
            ds = chunk_dataset(arrays, start, inputs=inputs, attrs=attrs, state_labels=labels)
            if run_dir is not None:
                ds.attrs["chunk_index"] = index
                digest = write_netcdf(ds, _chunk_file(run_dir, index), digest=True)
                manifest["completed"][str(index)] = {
                    "file": _chunk_file(run_dir, index).name,
                    "data_sha256": digest,
                    "start": start,
                    "stop": stop,
                    "counts": {
                        n: int(np.sum(arrays["result"] == i)) for i, n in enumerate(_result_names())
                    },
                }
                write_json(manifest, run_dir / _MANIFEST)
            else:
                in_memory[index] = ds
            info["computed"].append(index)
            t_last = time.perf_counter()
            info["chunk_write_s"][index] = t_last - now
            if bar is not None:
                bar.update(stop - start)
    finally:
        if bar is not None:
            bar.close()

    if run_dir is None:
        ds = xr.concat([in_memory[c] for c in all_chunks], dim="sample", combine_attrs="override")
        ds.attrs.update(attrs)
        return ds
    t0 = time.perf_counter()
    for c in all_chunks:
        verify_chunk(job, run_dir, c, manifest)
    merge_chunks(
        [_chunk_file(run_dir, c) for c in all_chunks], out, n_samples=job.n_samples, attrs=attrs
    )
    info["merge_s"] = time.perf_counter() - t0
    if not keep_chunks:
        shutil.rmtree(run_dir)
    return xr.open_dataset(out)


__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "EnsembleJob",
    "compute_chunk",
    "make_job",
    "run_directory",
    "run_ensemble",
]

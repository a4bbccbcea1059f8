"""Executors: where the chunks of an ensemble run.

Every executor has one method, `map_chunks(job, indices)`, yielding `(index, arrays)` as
chunks finish (in any order); the driver writes each as it arrives. All three compute a
chunk with the same function of the same global sample indices, so the per-sample results
are identical whichever runs them.

- [`LocalExecutor`]: one process, the default device, chunks in order.
- [`ShardedExecutor`]: one process, each chunk's samples split across local devices with
  `shard_map` (on CPU: set `JAX_NUM_CPU_DEVICES` before JAX starts).
- [`DaskExecutor`]: chunks as tasks on a Dask distributed cluster; a chunk whose worker
  dies or raises is retried on another worker.
"""

import abc
import functools
import logging
import os
from collections.abc import Callable, Iterator, Sequence

import jax
import numpy as np

from .job import EnsembleJob, collect_chunk, compute_chunk, launch_chunk, prepare

_log = logging.getLogger(__name__)


class ChunkError(RuntimeError):
    """A chunk failed on every try; the message names it (finished chunks are kept)."""


class AbstractExecutor(abc.ABC):
    """Runs chunks of an [`EnsembleJob`]."""

    @abc.abstractmethod
    def map_chunks(
        self, job: EnsembleJob, indices: Sequence[int]
    ) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """Yield `(chunk index, {variable: array})` for each chunk as it finishes."""

    def close(self) -> None:
        """Release resources (clusters started by the executor)."""


def _chunk_error(job, index, tries, e):
    return ChunkError(
        f"chunk {index} (samples {job.chunk_range(index)}) failed {tries} time(s): "
        f"{type(e).__name__}: {e}. Finished chunks are kept; rerun with --resume after "
        "fixing the cause."
    )


def _with_retries(fn, job, index, retries, **kw):
    for attempt in range(retries + 1):
        try:
            return fn(job, index, **kw)
        except Exception as e:  # a chunk's failure is retried, then reported by name
            if attempt == retries:
                raise _chunk_error(job, index, retries + 1, e) from e
            _log.warning("chunk %d failed (%s); retrying", index, e)


def _pipelined(job, indices, retries, devices, threads=None):
    # Dispatch chunk i+1 before collecting chunk i: the device computes while the driver
    # converts and writes the previous chunk (two chunks in flight at most).
    pending = None
    for index in [*indices, None]:
        handle = None
        if index is not None:
            try:
                handle = launch_chunk(job, index, devices=devices, threads=threads)
            except Exception:
                handle = None  # retried synchronously below
        if pending is not None:
            p_index, p_handle = pending
            try:
                if p_handle is None:
                    raise RuntimeError("launch failed")
                arrays = collect_chunk(job, p_handle)
            except Exception as e:
                if retries == 0:
                    raise _chunk_error(job, p_index, 1, e) from e
                _log.warning("chunk %d failed (%s); retrying", p_index, e)
                arrays = _with_retries(
                    compute_chunk, job, p_index, retries - 1, devices=devices, threads=threads
                )
            yield p_index, arrays
        pending = None if index is None else (index, handle)


class LocalExecutor(AbstractExecutor):
    """Chunks one after another on JAX's default device, each split across CPU threads.

    The next chunk starts before the previous one is written, so writing overlaps
    computing (at most two chunks in memory).

    **Arguments:**

    - `retries`: how many times a chunk that raises is tried again (default 1).
    - `task`: the chunk function `(job, index) -> arrays` (default
      [`compute_chunk`], pipelined; a custom task runs synchronously — for testing).
    - `threads`: CPU threads for the engine (default: the cores available, see
      `jaxflight._threads.default_threads`); per-sample results do not depend on it.
    """

    def __init__(
        self, *, retries: int = 1, task: Callable | None = None, threads: int | None = None
    ):
        if threads is not None and not (isinstance(threads, int) and threads >= 1):
            raise ValueError(f"`threads` must be a positive integer or None, got {threads!r}.")
        self.retries = retries
        self.task = task
        self.threads = threads

    def map_chunks(self, job, indices):
        if self.task is None:
            yield from _pipelined(job, indices, self.retries, None, self.threads)
            return
        for index in indices:
            yield index, _with_retries(self.task, job, index, self.retries)


class ShardedExecutor(AbstractExecutor):
    """Each chunk's samples split across local devices (`jax.shard_map`, mesh axis
    `sample`, `AxisType.Auto`), pipelined like [`LocalExecutor`].

    **Arguments:**

    - `devices`: the devices (default all of `jax.devices()`). The chunk is padded up to a
      multiple of their number.
    - `retries`: as for [`LocalExecutor`].
    """

    def __init__(self, devices=None, *, retries: int = 1):
        self.devices = tuple(jax.devices() if devices is None else devices)
        if not self.devices:
            raise ValueError("ShardedExecutor needs at least one device.")
        self.retries = retries

    def map_chunks(self, job, indices):
        yield from _pipelined(job, indices, self.retries, self.devices)


def _dask_task(task, job, index):
    # Runs on a worker process: a float64 job switches JAX to float64 there.
    prepare(job, enable_x64=True)
    return index, task(job, index)


class DaskExecutor(AbstractExecutor):
    """Chunks as tasks on a Dask distributed cluster.

    **Arguments:**

    - `client`: a `distributed.Client`. If omitted, one is made for `address` (a
      scheduler address), or else for a new `LocalCluster(processes=True,
      n_workers=n_workers, threads_per_worker=1)`, closed by `close()`.
    - `retries`: how many times Dask reruns a task that raised (worker deaths are
      rescheduled by the scheduler itself, up to its `allowed-failures`).
    - `task`: the chunk function `(job, index) -> arrays` (default [`compute_chunk`] with
      one engine thread per task: a worker runs as many chunks at once as it has threads).

    Workers need jaxflight importable; each compiles the chunk function once per job.
    Results come back to the client, so no shared file system is needed.
    """

    def __init__(
        self,
        client=None,
        *,
        address: str | None = None,
        n_workers: int | None = None,
        retries: int = 2,
        task: Callable | None = None,
    ):
        self._owned = []
        if client is None:
            from distributed import Client, LocalCluster

            if address is not None:
                client = Client(address)
            else:
                cluster = LocalCluster(
                    processes=True,
                    n_workers=n_workers or min(2, os.cpu_count() or 1),
                    threads_per_worker=1,
                    dashboard_address=None,
                )
                self._owned.append(cluster)
                client = Client(cluster)
            self._owned.insert(0, client)
        self.client = client
        self.retries = retries
        self.task = functools.partial(compute_chunk, threads=1) if task is None else task

    def map_chunks(self, job, indices):
        from distributed import as_completed

        futures = [
            self.client.submit(
                _dask_task,
                self.task,
                job,
                index,
                retries=self.retries,
                pure=False,
                key=f"jaxflight-chunk-{job.fingerprint[:12]}-{index}",
            )
            for index in indices
        ]
        try:
            for future in as_completed(futures):
                try:
                    index, arrays = future.result()
                except Exception as e:
                    raise ChunkError(
                        f"chunk {future.key} failed on the cluster after {self.retries} "
                        f"retries: {type(e).__name__}: {e}. Finished chunks are kept; rerun "
                        "with --resume."
                    ) from e
                yield index, arrays
        finally:
            for f in futures:
                f.cancel()

    def close(self):
        for obj in self._owned:
            obj.close()
        self._owned = []


#: Executor names accepted by the CLI.
EXECUTORS = {"local": LocalExecutor, "sharded": ShardedExecutor, "dask": DaskExecutor}


def get_executor(executor) -> AbstractExecutor:
    """An executor from a name (`"local"`, `"sharded"`, `"dask"`), an instance, or `None`."""
    if executor is None:
        return LocalExecutor()
    if isinstance(executor, AbstractExecutor):
        return executor
    if isinstance(executor, str):
        if executor not in EXECUTORS:
            raise ValueError(f"Unknown executor {executor!r}; known: {', '.join(EXECUTORS)}.")
        return EXECUTORS[executor]()
    raise TypeError(f"`executor` must be a name or an executor, got {type(executor).__name__}.")


__all__ = [
    "AbstractExecutor",
    "ChunkError",
    "DaskExecutor",
    "EXECUTORS",
    "LocalExecutor",
    "ShardedExecutor",
    "get_executor",
]

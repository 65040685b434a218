"""Where a sweep's cases run: local processes, or a Dask cluster.

Both engines call the same module-level function on plain data (the scenario dataclass,
the settings, the case), so a case gives bit-identical numbers whichever engine or
worker runs it. The MuJoCo model is built inside the worker (models do not pickle); a
worker keeps the robot stack it loaded (modules, compiled kernels, the Pinocchio
model) for every later run, so a run costs its simulation, not the start-up.

Workers run with one BLAS / OpenMP thread each (as Dask's nanny sets for its workers):
the loop's matrices are small, and two processes each with a pool of spinning BLAS
threads on two cores ran slower together than one alone.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from biped_dcm.errors import RunError, UsageError

ENGINES = ("process", "dask")
#: Environment of a worker process: one thread per numerical library.
WORKER_ENVIRON = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def load_robot_stack(backend: str) -> None:
    """Import the loop and, for the robot, build the model and load its compiled kernels,
    so that forked workers inherit them instead of each loading them again."""
    import biped_dcm.loop  # noqa: F401
    import biped_dcm.results  # noqa: F401

    if backend == "mujoco":
        import biped_dcm.backends.mujoco  # noqa: F401
        from biped_dcm.backends.mujoco_kernels import load_kernels

        load_kernels()


def _worker_start(backend: str) -> None:
    """A worker's start: Ctrl-C is the parent's to handle (it stops the pool, with no
    traceback from every worker), then the robot stack."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    load_robot_stack(backend)


def warm_up(seconds: float = 1.0) -> None:
    """A task that holds its worker for ``seconds``: ``jobs`` of them reach every worker
    once it has loaded the robot stack (benchmarks time warm workers)."""
    import time

    time.sleep(seconds)


def _indexed_call(job: tuple) -> tuple[int, Any]:
    i, fn, args = job
    return i, fn(*args)


class ProcessEngine:
    """``jobs`` local worker processes, each loading the robot stack once
    (:func:`load_robot_stack`) with one thread per numerical library
    (:data:`WORKER_ENVIRON`); one job runs in this process unless ``in_process`` is
    false."""

    name = "process"

    def __init__(self, jobs: int, backend: str, in_process: bool = True) -> None:
        self.jobs = jobs
        self.backend = backend
        self.in_process = in_process  # one job: run here, not in one worker process
        self._pool = None

    def __enter__(self) -> ProcessEngine:
        if self.jobs <= 1 and self.in_process:
            load_robot_stack(self.backend)
            return self
        saved = {k: os.environ.get(k) for k in WORKER_ENVIRON}
        os.environ.update(WORKER_ENVIRON)
        try:
            ctx = multiprocessing.get_context("spawn")
            self._pool = ctx.Pool(self.jobs, initializer=_worker_start, initargs=(self.backend,))
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._pool is not None:
            if exc_type is None:
                self._pool.close()
            else:
                # Interrupted or failed: the running cases are abandoned at once (the
                # finished ones are already stored by the caller).
                self._pool.terminate()
            self._pool.join()
            self._pool = None

    def map_unordered(
        self, fn: Callable[..., Any], calls: Sequence[tuple]
    ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(*calls[index]))`` as each finishes."""
        if self._pool is None:
            for i, args in enumerate(calls):
                yield i, fn(*args)
            return
        jobs = [(i, fn, args) for i, args in enumerate(calls)]
        yield from self._pool.imap_unordered(_indexed_call, jobs, chunksize=1)


class DaskEngine:
    """A dask.distributed cluster: an existing one at ``scheduler`` (Slurm via
    dask-jobqueue, Kubernetes, ``dask scheduler``), or a LocalCluster of ``jobs``
    single-threaded worker processes."""

    name = "dask"

    def __init__(self, jobs: int, scheduler: str | None) -> None:
        self.jobs = jobs
        self.scheduler = scheduler
        self._client = None
        self._cluster = None

    def __enter__(self) -> DaskEngine:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise UsageError(
                "--engine dask needs dask.distributed: pip install 'biped-dcm[dask]'"
            ) from exc
        import logging

        if self.scheduler:
            try:
                self._client = Client(self.scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise RunError(f"--scheduler {self.scheduler}: cannot connect ({exc})") from exc
        else:
            self._cluster = LocalCluster(
                n_workers=self.jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = Client(self._cluster)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def map_unordered(
        self, fn: Callable[..., Any], calls: Sequence[tuple]
    ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(*calls[index]))`` as each finishes, one task per call."""
        from dask.distributed import as_completed

        futures = {}
        for i, args in enumerate(calls):
            futures[self._client.submit(fn, *args, pure=False, key=f"sweep-case-{i}")] = i
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def make_engine(name: str, jobs: int, backend: str, scheduler: str | None = None):
    """The engine called ``name`` (:data:`ENGINES`)."""
    if name == "process":
        if scheduler:
            raise UsageError("--scheduler is for --engine dask")
        return ProcessEngine(jobs, backend)
    if name == "dask":
        return DaskEngine(jobs, scheduler)
    raise UsageError(f"--engine must be one of {', '.join(ENGINES)}, got {name!r}")

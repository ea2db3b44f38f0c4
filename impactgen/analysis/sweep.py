"""Parameter sweeps: independent points run in chunks, saved as they finish, resumable after a kill.

A :class:`Sweep` is a task function, a list of points and a seed.  The task is a
module-level (picklable) callable ``task(point, seed) -> dict``: ``point`` is one
dict of JSON parameters, ``seed`` a 64-bit integer derived from the sweep seed and
the point's index alone (``numpy.random.SeedSequence(seed, spawn_key=(index,))``,
the same as ``SeedSequence(seed).spawn(n)[index]``), so a point's result depends
neither on the scheduling nor on how often the sweep was interrupted.  Use it as
``numpy.random.default_rng(seed)``.  The result must be a dict of strict JSON
(no NaN or infinity: return ``None`` for a failed value).

:func:`run_sweep` writes the output directory ``OUT``::

    OUT/manifest.json            impactgen's manifest (see impactgen.runtime.output): lists every file below
    OUT/sweep.json               what the sweep is: task, points' SHA-256, seed, chunk size
    OUT/points.json              the points, canonical JSON, in index order
    OUT/chunks/chunk-000012.json one finished chunk: its point indices, seeds and results

The directory follows :mod:`impactgen.runtime.output`'s ownership rules, and it is
impactgen's own output at every instant, even after a kill:

* the writer holds the directory's lock (``.OUT.impactgen-lock`` beside it) for the
  whole run, so two sweeps never write one directory;
* every file is written to a temporary at the top of ``OUT``
  (``.NAME.impactgen-tmp-PID-XXXXXXXX``, impactgen's by its name) and renamed into
  place, so a file is never seen half written;
* the manifest is updated to list a chunk (with its hash, known in advance because
  a chunk's bytes are deterministic) *before* the chunk is renamed into place: a kill
  in between leaves a listed file missing, never a file no manifest lists.

Resuming (``resume=True``) verifies that ``sweep.json`` describes the same sweep
(else the mismatching fields are named), keeps every finished chunk as it is,
and computes only the missing ones.  A chunk that is not a valid chunk of this sweep
any more (truncated, garbled) is damaged output and is recomputed; a chunk that is
valid but differs from the hash its manifest recorded was edited, and the resume
is refused rather than mixing edited results in or overwriting them.  Files
impactgen did not write are never changed or removed: such a directory is refused.

Executors run the chunks: ``"inprocess"`` (one after another, in this process),
``"processes"`` (a local :class:`concurrent.futures.ProcessPoolExecutor`, ``spawn``
context by default) and ``"dask"`` (:class:`DaskExecutor`: a Dask cluster reached at
``tcp://HOST:PORT``, or a ``LocalCluster`` on loopback that the executor starts and
stops; needs the ``dask`` extra, ``pip install impactgen[dask]``, imported only when
used).  Anything implementing :class:`Executor` can be passed instead.

:func:`run_sweep` shows a progress bar (points done of all, rate, ETA; the ``progress``
extra, tqdm) when stderr is a terminal, or when asked to.  Commands that run sweeps add
the common options with :func:`impactgen.cli.common.add_sweep_arguments` and get the
executor from :func:`executor_from_args`.
"""

from __future__ import annotations

import abc
import argparse
import asyncio
import contextlib
import json
import math
import multiprocessing
import os
import pickle
import re
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Self, TypeVar

import numpy as np

from impactgen.analysis.progress import progress as show_progress
from impactgen.runtime.output import (
    GENERATOR,
    MANIFEST,
    TMP_FILE,
    OutputError,
    check_path,
    foreign_files,
    locked,
    read_manifest,
    refusal,
    sha256,
    write_file_atomic,
)

#: Version of the layout of sweep.json and the chunk files.
FORMAT = 1
SWEEP_FILE = "sweep.json"
POINTS_FILE = "points.json"
CHUNK_DIR = "chunks"

TaskFn = Callable[[dict[str, Any], int], dict[str, Any]]
Progress = Callable[[int, int], object]
T = TypeVar("T")
R = TypeVar("R")


class SweepError(OutputError):
    """A sweep that cannot run or continue (one-line message)."""


class SweepTaskError(SweepError):
    """The task raised (or returned something that is not a JSON dict) at one point."""

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index


class SweepWorkerError(SweepError):
    """An executor could not run a job: a worker died or could not load the task (not the task's own error).

    :func:`run_sweep` re-raises it as a :class:`SweepError` that says how many chunks are saved.
    """


def _canonical(value: Any) -> str:
    """Strict, canonical JSON text (sorted keys, no NaN)."""
    return json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":"))


def point_seed(seed: int, index: int) -> int:
    """The seed of point ``index`` of a sweep seeded ``seed`` (a 64-bit integer)."""
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1, np.uint64)[0])


def perturbation_seeds(seed: int, count: int) -> list[int]:
    """The seeds of ``count`` random perturbations drawn for a sweep point seeded ``seed``:
    ``numpy.random.default_rng(seed).integers(0, 2**63 - 1, size=count)``, in order."""
    rng = np.random.default_rng(seed)
    return [int(s) for s in rng.integers(0, 2**63 - 1, size=count, dtype=np.int64)]


def task_name(task: Callable[..., Any]) -> str:
    """``module:qualname`` of a module-level task (what sweep.json records)."""
    module = getattr(task, "__module__", None)
    qualname = getattr(task, "__qualname__", None)
    if not isinstance(module, str) or not isinstance(qualname, str) or "<" in qualname:
        raise SweepError(
            f"the sweep task {task!r} is not a module-level function (a lambda, a local function or "
            "another object); define it at the top level of an importable module"
        )
    return f"{module}:{qualname}"


@dataclass(frozen=True)
class Sweep:
    """What a sweep computes: ``task(point, point_seed(seed, index))`` for each point.

    Attributes:
        task: a module-level function ``(point dict, seed int) -> dict of JSON results``.
        points: the points, each a dict of JSON parameters; a point's index is its position.
        chunk_size: points per chunk (per saved file and per unit of work handed to a worker).
        seed: the sweep seed (a non-negative integer).
    """

    task: TaskFn
    points: Sequence[Mapping[str, Any]]
    chunk_size: int = 16
    seed: int = 0
    _canonical_points: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        task_name(self.task)
        if not isinstance(self.chunk_size, int) or isinstance(self.chunk_size, bool) or self.chunk_size < 1:
            raise SweepError(f"chunk_size must be a positive integer, not {self.chunk_size!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise SweepError(f"seed must be a non-negative integer, not {self.seed!r}")
        canon = []
        for i, p in enumerate(self.points):
            if not isinstance(p, Mapping) or not all(isinstance(k, str) for k in p):
                raise SweepError(f"point {i} is not a dict with string keys: {p!r}")
            try:
                canon.append(_canonical(dict(p)))
            except (TypeError, ValueError) as exc:
                raise SweepError(f"point {i} is not JSON-serialisable: {exc}") from None
        object.__setattr__(self, "_canonical_points", tuple(canon))

    @property
    def n_chunks(self) -> int:
        return math.ceil(len(self.points) / self.chunk_size)

    def chunk_indices(self, chunk: int) -> range:
        return range(chunk * self.chunk_size, min((chunk + 1) * self.chunk_size, len(self.points)))

    def points_json(self) -> bytes:
        """The canonical points file (its SHA-256 is the points' hash in sweep.json)."""
        return ("[\n" + ",\n".join(self._canonical_points) + "\n]\n").encode()

    def description(self) -> dict[str, Any]:
        """The fields of sweep.json (what must match for a resume)."""
        return {
            "generator": GENERATOR,
            "kind": "sweep",
            "format": FORMAT,
            "task": task_name(self.task),
            "points": len(self.points),
            "points_sha256": sha256(self.points_json()),
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "chunks": self.n_chunks,
        }

    def sweep_json(self) -> bytes:
        return (json.dumps(self.description(), indent=2, sort_keys=True) + "\n").encode()

    def job(self, chunk: int) -> ChunkJob:
        idx = list(self.chunk_indices(chunk))
        return ChunkJob(
            task=self.task,
            chunk=chunk,
            indices=idx,
            points=[json.loads(self._canonical_points[i]) for i in idx],
            seeds=[point_seed(self.seed, i) for i in idx],
        )


# ------------------------------------------------------------------ the unit of work


@dataclass(frozen=True)
class ChunkJob:
    """One chunk to compute (picklable: the task travels by its qualified name)."""

    task: TaskFn
    chunk: int
    indices: list[int]
    points: list[dict[str, Any]]
    seeds: list[int]


@dataclass(frozen=True)
class ChunkOutcome:
    """The results of a chunk in index order, or the first point that failed and why."""

    chunk: int
    results: list[dict[str, Any]] | None
    failed_index: int | None = None
    error: str | None = None


def batch_task(fn: Callable[[list[dict[str, Any]], list[int]], list[dict[str, Any]]]) -> Any:
    """Mark a module-level function ``fn(points, seeds) -> results`` as a *batched* task: it is
    called once per chunk with the chunk's points and seeds (in index order) and returns one result
    dict per point, so that it can solve the whole chunk at once (e.g. in lockstep, vectorised).
    The seeds are the same per-point seeds as for a per-point task."""
    fn.batched = True  # type: ignore[attr-defined]
    return fn


def _error_text(exc: Exception) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}".rstrip(": ")


def run_chunk(job: ChunkJob) -> ChunkOutcome:
    """Compute one chunk (runs in the worker).  Errors are returned, not raised, so that no
    exception object or traceback has to cross a process boundary."""
    if getattr(job.task, "batched", False):
        try:
            out = job.task(job.points, job.seeds)  # type: ignore[arg-type]
            if not isinstance(out, list) or len(out) != len(job.points):
                raise TypeError(
                    f"the batched task returned {type(out).__name__}, not a list of {len(job.points)} dicts"
                )
            for r in out:
                if not isinstance(r, dict):
                    raise TypeError(f"the batched task returned a {type(r).__name__}, not a dict")
            return ChunkOutcome(job.chunk, [json.loads(_canonical(r)) for r in out])
        except Exception as exc:
            return ChunkOutcome(
                job.chunk,
                None,
                job.indices[0],
                f"(chunk of points {job.indices[0]}..{job.indices[-1]}) {_error_text(exc)}",
            )
    results = []
    for i, point, seed in zip(job.indices, job.points, job.seeds, strict=True):
        try:
            r = job.task(point, seed)
            if not isinstance(r, dict):
                raise TypeError(f"the task returned {type(r).__name__}, not a dict")
            results.append(json.loads(_canonical(r)))  # what a resumed run reads back
        except Exception as exc:
            return ChunkOutcome(job.chunk, None, i, _error_text(exc))
    return ChunkOutcome(job.chunk, results)


# ------------------------------------------------------------------ executors


class Executor(abc.ABC):
    """Runs independent jobs; the only thing :func:`run_sweep` needs from a scheduler.

    A new executor (e.g. Dask: ``futures = client.map(fn, items, pure=False)``, then
    ``distributed.as_completed(futures)``, and ``client.cancel(futures)`` in a
    ``finally``) implements :meth:`map_unordered`.  ``fn`` is the module-level
    :func:`run_chunk` and each item a :class:`ChunkJob`; both pickle by reference to
    importable modules, so workers need the task's module on their path.  All file
    writing stays in the calling process: workers only compute.
    """

    #: Whether jobs cross a process boundary (the task must then be picklable).
    pickles: bool = True

    def __enter__(self) -> Self:
        """Acquire what the executor needs (a cluster, a connection) for several runs; a no-op here.

        :func:`run_sweep` enters its executor before it computes anything, so an executor
        that cannot start fails before the first chunk; entering again is allowed.
        """
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Release what :meth:`__enter__` acquired."""
        return None

    @abc.abstractmethod
    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        """Yield ``fn(item)`` for every item as each finishes, in any order.

        Closing the iterator early (an error, an interrupt) must cancel the jobs not yet
        started; jobs already running may finish, their results are discarded.
        """


class InProcessExecutor(Executor):
    """One job after another in this process (debugging, tiny sweeps)."""

    pickles = False

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        for item in items:
            yield fn(item)


class ProcessExecutor(Executor):
    """A local pool of ``workers`` processes (default: the CPUs this process may use)."""

    def __init__(self, workers: int | None = None, context: Literal["spawn", "fork", "forkserver"] = "spawn") -> None:
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise SweepError(f"workers must be a positive integer, not {workers!r}")
        self.workers = workers
        self.context = context

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        if not items:
            return
        workers = self.workers or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
        workers = max(1, min(workers or 1, len(items)))
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(self.context))
        futures: set[Future[R]] = set()
        try:
            futures = {pool.submit(fn, item) for item in items}
            while futures:
                done, futures = wait(futures, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        finally:
            for f in futures:
                f.cancel()
            pool.shutdown(wait=True, cancel_futures=True)


DASK_MISSING = "the Dask executor needs dask and distributed: pip install impactgen[dask]"
#: Seconds to connect to a Dask scheduler (and to wait for its first worker) by default.
DASK_CONNECT_TIMEOUT = 10.0
_SCHEDULER = re.compile(r"\A(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):([0-9]{1,5})\Z")


def _distributed() -> Any:
    """The ``distributed`` module, imported on first use (the ``dask`` extra is optional)."""
    try:
        import distributed
    except ImportError as exc:
        raise SweepError(f"{DASK_MISSING} ({exc})") from None
    return distributed


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    text = lines[0].strip() if lines else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _positive(name: str, value: object) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise SweepError(f"{name} must be a positive integer, not {value!r}")
    return value


def scheduler_address_problem(address: object) -> str | None:
    """Why ``address`` is not a Dask scheduler address ``tcp://HOST:PORT`` / ``tls://HOST:PORT``; None if it is one."""
    if not isinstance(address, str):
        return f"the Dask scheduler address must be a string, not {address!r}"
    m = _SCHEDULER.match(address)
    if m is None:
        return f"{address!r} is not a Dask scheduler address (expected tcp://HOST:PORT or tls://HOST:PORT)"
    if not 1 <= int(m.group(3)) <= 65535:
        return f"{address!r}: the port must be between 1 and 65535"
    return None


class DaskExecutor(Executor):
    """Chunks as Dask tasks: on an existing cluster (``scheduler``) or on a local one it owns.

    Args:
        scheduler: ``tcp://HOST:PORT`` (or ``tls://``) of a running Dask scheduler.  Its
            workers must be able to import impactgen and the task's module (jobs travel
            pickled by reference).  ``threads_per_worker`` does not apply: the cluster's
            workers are what they are.
        local_workers: without ``scheduler``, the number of worker processes of the
            ``distributed.LocalCluster`` (one thread each, on 127.0.0.1, no dashboard) that
            the executor starts and closes (default: ``os.cpu_count()``).
        threads_per_worker: threads of each local worker (1: the tasks are CPU-bound Python).
        connect_timeout: seconds to reach the scheduler and to see its first worker, after
            which a :class:`SweepError` names the address.

    The cluster (or the connection) is set up when the executor is entered (``with
    DaskExecutor(...) as ex:``, for several sweeps on one cluster) or, if it is not, for
    each :meth:`map_unordered` (each :func:`run_sweep`) and torn down afterwards.  Jobs
    are submitted with ``client.map(fn, items, pure=False)`` and their results yielded as
    they complete; closing the iterator (an error, an interrupt, a kill of the caller)
    cancels every job not finished, so nothing of the sweep runs on afterwards.  A task's
    own exception is reported by :func:`run_chunk` like with any executor; a job that a
    worker cannot run at all (a missing module, a worker killed three times) raises
    :class:`SweepWorkerError`.  Importing dask happens here, not with this module: if it
    is missing the constructor raises a :class:`SweepError` saying to install
    ``impactgen[dask]``.
    """

    def __init__(
        self,
        scheduler: str | None = None,
        local_workers: int | None = None,
        threads_per_worker: int = 1,
        connect_timeout: float = DASK_CONNECT_TIMEOUT,
    ) -> None:
        if scheduler is not None and local_workers is not None:
            raise SweepError("give a Dask scheduler address or a number of local workers, not both")
        if scheduler is not None:
            problem = scheduler_address_problem(scheduler)
            if problem:
                raise SweepError(problem)
        if local_workers is not None:
            _positive("local_workers", local_workers)
        _positive("threads_per_worker", threads_per_worker)
        if (
            not isinstance(connect_timeout, int | float)
            or isinstance(connect_timeout, bool)
            or not math.isfinite(connect_timeout)
            or connect_timeout <= 0
        ):
            raise SweepError(f"connect_timeout must be a positive number of seconds, not {connect_timeout!r}")
        _distributed()  # fail now, before any output is written, if the extra is not installed
        self.scheduler = scheduler
        self.local_workers = local_workers
        self.threads_per_worker = threads_per_worker
        self.connect_timeout = float(connect_timeout)
        self.client: Any = None
        self.cluster: Any = None
        self._depth = 0

    def __repr__(self) -> str:
        where = self.scheduler or f"local_workers={self.local_workers or os.cpu_count()}"
        return f"DaskExecutor({where})"

    def __enter__(self) -> Self:
        if self._depth == 0:
            self._open()
        self._depth += 1
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._depth -= 1
        if self._depth == 0:
            self._close()

    def _open(self) -> None:
        distributed = _distributed()
        if self.scheduler is not None:
            where = f"the Dask scheduler at {self.scheduler}"
            try:
                self.client = distributed.Client(self.scheduler, timeout=self.connect_timeout, set_as_default=False)
            except (Exception, asyncio.CancelledError) as exc:
                self._close()
                raise SweepError(f"cannot connect to {where}: {_one_line(exc)}") from None
        else:
            n = self.local_workers or os.cpu_count() or 1
            where = f"the local Dask cluster of {n} workers"
            try:
                self.cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=self.threads_per_worker,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
                self.client = distributed.Client(self.cluster, timeout=self.connect_timeout, set_as_default=False)
            except (Exception, asyncio.CancelledError) as exc:
                self._close()
                raise SweepError(f"cannot start a local Dask cluster of {n} workers: {_one_line(exc)}") from None
        try:
            self.client.wait_for_workers(1, timeout=self.connect_timeout)
        except (Exception, asyncio.CancelledError):
            self._close()
            raise SweepError(f"{where} has no worker after {self.connect_timeout:g} s") from None

    def _close(self) -> None:
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close()
                except (Exception, asyncio.CancelledError):
                    pass  # already gone: nothing of ours is left to stop

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        if not items:
            return
        distributed = _distributed()
        with self:
            # A worker that cannot unpickle a job breaks its connection and the job waits forever
            # (distributed's behaviour): load one on every worker first, with nothing but pickle.
            probe = (fn, items[0].task if isinstance(items[0], ChunkJob) else items[0])
            try:
                self.client.run(pickle.loads, pickle.dumps(probe))
            except (Exception, asyncio.CancelledError) as exc:
                raise SweepWorkerError(
                    f"the Dask workers cannot load the job ({_one_line(exc)}); they must be able to import "
                    "impactgen and the task's module"
                ) from None
            futures = self.client.map(fn, list(items), pure=False)
            try:
                for future in distributed.as_completed(futures, loop=self.client.loop):
                    try:
                        result = future.result()
                    except (Exception, asyncio.CancelledError) as exc:
                        raise SweepWorkerError(
                            f"a Dask worker could not run a job ({_one_line(exc)}); the workers must be able to "
                            "import impactgen and the task's module"
                        ) from None
                    yield result
            finally:
                try:
                    self.client.cancel(futures)
                except (Exception, asyncio.CancelledError):
                    pass  # the connection is gone, and with it the futures


#: The names :func:`make_executor` and ``--executor`` accept.
EXECUTORS = ("inprocess", "processes", "dask")


def make_executor(executor: str | Executor, workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor named ``executor`` (an :class:`Executor` is returned as it is).

    ``"processes"`` gets a pool of ``workers`` processes; ``"dask"`` connects to
    ``scheduler`` if given, else starts a ``LocalCluster`` of ``workers`` workers.
    """
    if isinstance(executor, Executor):
        return executor
    if scheduler is not None and executor != "dask":
        raise SweepError(f"a Dask scheduler address needs the 'dask' executor, not {executor!r}")
    if executor == "inprocess":
        return InProcessExecutor()
    if executor == "processes":
        return ProcessExecutor(workers)
    if executor == "dask":
        return DaskExecutor(scheduler=scheduler, local_workers=None if scheduler is not None else workers)
    raise SweepError(f"unknown executor {executor!r}; choose 'inprocess', 'processes' or 'dask'")


# ------------------------------------------------------------------ command-line helpers


def executor_from_args(args: argparse.Namespace, parser: argparse.ArgumentParser | None = None) -> Executor:
    """The executor that the options of :func:`add_sweep_arguments` describe.

    ``--executor inprocess`` or ``processes`` together with ``--scheduler`` or
    ``--dask-local`` contradict each other: ``parser.error`` (exit 2) if ``parser`` is
    given, else a :class:`SweepError`.  The Dask executor is not started here:
    :func:`run_sweep` starts it (or use it as a context manager).
    """
    workers = getattr(args, "workers", None)
    scheduler = getattr(args, "scheduler", None)
    local = getattr(args, "dask_local", None)
    name = getattr(args, "executor", None)
    if name is None:
        name = "dask" if scheduler is not None or local is not None else "processes"
    try:
        if name != "dask" and (scheduler is not None or local is not None):
            option = "--scheduler" if scheduler is not None else "--dask-local"
            raise SweepError(f"{option} runs on Dask; it contradicts --executor {name}")
        if name == "dask":
            if scheduler is not None:
                return DaskExecutor(scheduler=scheduler)
            return DaskExecutor(local_workers=local if local is not None else workers)
        return make_executor(name, workers)
    except SweepError as exc:
        if parser is not None:
            parser.error(str(exc))
        raise


# ------------------------------------------------------------------ the directory


def _chunk_rel(chunk: int) -> str:
    return f"{CHUNK_DIR}/chunk-{chunk:06d}.json"


def _chunk_bytes(sweep_id: str, job: ChunkJob, results: list[dict[str, Any]]) -> bytes:
    body = {
        "format": FORMAT,
        "sweep": sweep_id,
        "chunk": job.chunk,
        "indices": job.indices,
        "seeds": job.seeds,
        "results": results,
    }
    return (_canonical(body) + "\n").encode()


def _read_chunk(path: Path, sweep_id: str, chunk: int, indices: range) -> list[dict[str, Any]] | None:
    """The results in a chunk file, or None if it is not a complete chunk ``chunk`` of this sweep."""
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("sweep") != sweep_id:
        return None
    results = data.get("results")
    if data.get("chunk") != chunk or data.get("indices") != list(indices) or not isinstance(results, list):
        return None
    if len(results) != len(indices) or not all(isinstance(r, dict) for r in results):
        return None
    return results


class _Directory:
    """The sweep's output directory, written under its lock."""

    def __init__(self, out: Path, sweep: Sweep) -> None:
        self.out = out
        self.sweep = sweep
        self.sweep_bytes = sweep.sweep_json()
        self.sweep_id = sha256(self.sweep_bytes)
        self.listed: dict[str, str] = {}

    def _put(self, rel: str, data: bytes) -> None:
        """Rename ``data`` into ``rel`` through a temporary at the top of the directory (where
        recovery looks for leftovers)."""
        target = self.out / rel
        target.parent.mkdir(exist_ok=True)
        write_file_atomic(target, data, directory=self.out)

    def _write_manifest(self) -> None:
        body = {
            "generator": GENERATOR,
            "generated": "generated by impactgen; do not edit",
            "kind": "sweep",
            "files": dict(sorted(self.listed.items())),
        }
        write_file_atomic(self.out / MANIFEST, (json.dumps(body, indent=2) + "\n").encode())

    def _write_listed(self, files: Mapping[str, bytes]) -> None:
        """List ``files`` in the manifest, then write them."""
        self.listed.update({rel: sha256(data) for rel, data in files.items()})
        self._write_manifest()
        for rel, data in files.items():
            self._put(rel, data)

    def start(self) -> None:
        os.makedirs(self.out, exist_ok=True)
        self._write_listed({POINTS_FILE: self.sweep.points_json(), SWEEP_FILE: self.sweep_bytes})

    def save_chunk(self, job: ChunkJob, results: list[dict[str, Any]]) -> None:
        self._write_listed({_chunk_rel(job.chunk): _chunk_bytes(self.sweep_id, job, results)})

    def _mismatch(self, found: bytes) -> str | None:
        """How the sweep described by ``found`` (sweep.json bytes) differs from ours; None if it does not."""
        try:
            theirs = json.loads(found.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return f"{SWEEP_FILE} is not valid JSON"
        if not isinstance(theirs, dict):
            return f"{SWEEP_FILE} is not a sweep description"
        ours = self.sweep.description()
        diffs = [f"{k}: {theirs.get(k)!r} there, {v!r} here" for k, v in ours.items() if theirs.get(k) != v]
        return "; ".join(diffs) if diffs else None

    def resume(self) -> dict[int, list[dict[str, Any]]]:
        """Check that the directory holds this sweep; return its finished chunks (chunk -> results)."""
        out = self.out
        listed = read_manifest(out / MANIFEST)
        if listed is None or SWEEP_FILE not in listed:
            problems = foreign_files(out)
            if problems:
                raise refusal(out, problems)
            raise SweepError(f"{out} holds impactgen output that is not a sweep; choose a new or empty directory")
        sweep_path = out / SWEEP_FILE
        if sweep_path.is_file() and not sweep_path.is_symlink():
            why = self._mismatch(sweep_path.read_bytes())
            if why:
                raise SweepError(f"{out} holds a different sweep ({why}); choose a new or empty directory for this one")
        elif listed[SWEEP_FILE] != self.sweep_id:
            # Killed right after the manifest was first written: that one named another sweep.
            raise SweepError(
                f"{out} holds the start of a different sweep (its manifest lists another {SWEEP_FILE}); "
                "choose a new or empty directory for this one"
            )
        finished: dict[int, list[dict[str, Any]]] = {}
        damaged: set[str] = set()
        for c in range(self.sweep.n_chunks):
            rel = _chunk_rel(c)
            path = out / rel
            if not path.is_file() or path.is_symlink():
                continue
            results = _read_chunk(path, self.sweep_id, c, self.sweep.chunk_indices(c))
            if results is not None:
                finished[c] = results
            elif rel in listed:
                damaged.add(rel)  # ours by the manifest, but no longer a complete chunk: recompute it
        problems = [p for p in foreign_files(out) if not any(p.startswith(f"{rel} (") for rel in damaged)]
        if problems:
            raise refusal(out, problems)
        # Under the lock no other writer is alive: temporaries are leftovers of a killed run.
        for p in out.iterdir():
            if TMP_FILE.match(p.name) and p.is_file() and not p.is_symlink():
                p.unlink()
        self.listed = dict(listed)
        missing = {
            rel: data
            for rel, data in ((POINTS_FILE, self.sweep.points_json()), (SWEEP_FILE, self.sweep_bytes))
            if not (out / rel).exists()
        }
        if missing:
            self._write_listed(missing)
        return finished


def _has_sweep(out: Path) -> bool:
    listed = read_manifest(out / MANIFEST)
    return (out / SWEEP_FILE).exists() or (listed is not None and SWEEP_FILE in listed)


# ------------------------------------------------------------------ running


def fresh_work_dir(work: Path, resume: bool) -> None:
    """Without --resume, an earlier sweep of impactgen's own in ``work`` is removed first (a
    directory holding anything impactgen did not write is refused, untouched)."""
    if resume or not work.exists():
        return
    with locked(work):  # not while another impactgen process writes it
        problems = foreign_files(work)
        if problems:
            raise OutputError(
                f"{work} holds files impactgen did not write ({'; '.join(problems[:3])}); choose another --work"
            )
        shutil.rmtree(work)


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike[str],
    *,
    executor: str | Executor = "inprocess",
    workers: int | None = None,
    resume: bool = False,
    progress: bool | Progress | None = None,
) -> list[dict[str, Any]]:
    """Run ``sweep``, saving each chunk in ``out_dir`` as it finishes; return the results in point order.

    Args:
        executor: ``"inprocess"``, ``"processes"`` (a local pool of ``workers`` processes),
            or an :class:`Executor`.
        resume: continue the same sweep in ``out_dir``: finished chunks are read, not
            recomputed.  On a missing or empty ``out_dir`` it simply starts.
        progress: the progress bar on stderr (tqdm: points done of all, rate, ETA; a
            resumed run starts at the points already done): ``None`` shows it when
            stderr is a terminal, ``True`` always, ``False`` never
            (:mod:`impactgen.analysis.progress`).  A callable instead gets ``progress(done_points, total_points)``
            once at the start (counting the points resumed) and after each chunk is saved,
            and no bar is shown.

    Raises:
        SweepTaskError: the task failed at a point (the message names it); the chunks
            finished before are kept, and ``resume=True`` continues from them.
        SweepError: ``out_dir`` holds another sweep or other output, a worker died, or
            the executor could not start (e.g. an unreachable Dask scheduler: nothing is
            written then).
        OutputError: ``out_dir`` cannot be written or holds files impactgen did not write.
        OutputLockedError: another impactgen process is writing ``out_dir``.
    """
    ex = make_executor(executor, workers)
    name = task_name(sweep.task)
    if ex.pickles:
        try:
            pickle.dumps(sweep.task)
        except Exception as exc:
            raise SweepError(f"the sweep task {name} cannot be sent to worker processes: {exc}") from None
    out = check_path(out_dir)
    try:
        os.makedirs(out.parent, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create {out.parent}: {exc.strerror}") from None
    total = len(sweep.points)
    with locked(out):
        d = _Directory(out, sweep)
        empty = not out.exists() or not any(out.iterdir())
        finished: dict[int, list[dict[str, Any]]] = {}
        if empty:
            pass  # started below, once the executor is up: a failed start leaves nothing behind
        elif resume:
            finished = d.resume()
        else:
            if _has_sweep(out):
                raise SweepError(
                    f"{out} holds a previous sweep; resume it (resume=True / --resume) or choose a new or empty directory"
                )
            problems = foreign_files(out)
            if problems:
                raise refusal(out, problems)
            raise SweepError(f"{out} holds impactgen output that is not a sweep; choose a new or empty directory")
        jobs = [sweep.job(c) for c in range(sweep.n_chunks) if c not in finished]
        with ex if jobs else contextlib.nullcontext(ex):
            if empty:
                d.start()
            done = sum(len(r) for r in finished.values())
            callback = progress if callable(progress) else None
            bar = show_progress(
                total,
                unit="point",
                desc="sweep",
                initial=done,
                enabled=True if progress is True else (None if progress is None else False),
                leave=True,
            )
            if callback is not None:
                callback(done, total)
            jobs_by_chunk = {j.chunk: j for j in jobs}
            try:
                outcomes = ex.map_unordered(run_chunk, jobs)
                try:
                    for outcome in outcomes:
                        if outcome.results is None:
                            assert outcome.failed_index is not None
                            saved = len(finished)
                            raise SweepTaskError(
                                f"sweep task {name} failed at point {outcome.failed_index}: {outcome.error} "
                                f"({saved} of {sweep.n_chunks} chunks are saved in {out}; "
                                "fix the task or the point and resume)",
                                outcome.failed_index,
                            )
                        d.save_chunk(jobs_by_chunk[outcome.chunk], outcome.results)
                        finished[outcome.chunk] = outcome.results
                        done += len(outcome.results)
                        bar.advance(len(outcome.results))
                        if callback is not None:
                            callback(done, total)
                finally:
                    close = getattr(outcomes, "close", None)
                    if callable(close):
                        close()  # cancels the chunks not started
            except (BrokenProcessPool, SweepWorkerError) as exc:
                why = (
                    "a worker process of the sweep died (killed, or out of memory)"
                    if isinstance(exc, BrokenProcessPool)
                    else str(exc)
                )
                raise SweepError(
                    f"{why}; {len(finished)} of {sweep.n_chunks} chunks are saved in {out}; resume to continue"
                ) from None
            finally:
                bar.close()
    return [r for c in range(sweep.n_chunks) for r in finished[c]]


def load_sweep(out_dir: str | os.PathLike[str]) -> tuple[dict[str, Any], list[dict[str, Any] | None]]:
    """Read a sweep directory without running anything: (sweep.json fields, results by index, None where missing)."""
    out = Path(out_dir)
    desc = json.loads((out / SWEEP_FILE).read_bytes())
    sweep_id = sha256((out / SWEEP_FILE).read_bytes())
    n, size = int(desc["points"]), int(desc["chunk_size"])
    results: list[dict[str, Any] | None] = [None] * n
    for c in range(int(desc["chunks"])):
        idx = range(c * size, min((c + 1) * size, n))
        got = _read_chunk(out / _chunk_rel(c), sweep_id, c, idx)
        if got is not None:
            results[idx.start : idx.stop] = got
    return desc, results


# ------------------------------------------------------------------ an example task


def example_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """A toy sweep task: a Newton solve and a seeded Monte-Carlo estimate.

    ``point = {"a": a, "samples": n}``: solves ``x**3 + a*x - 1 = 0`` by Newton's method
    from ``x = 1`` and estimates ``E[exp(-a*U**2)]`` for ``U ~ uniform(0, 1)`` from ``n``
    samples drawn with ``numpy.random.default_rng(seed)``.
    """
    a = float(point["a"])
    x = 1.0
    iterations = 0
    for iterations in range(1, 51):  # noqa: B007 (reported below)
        step = (x**3 + a * x - 1.0) / (3.0 * x**2 + a)
        x -= step
        if abs(step) < 1e-14:
            break
    rng = np.random.default_rng(seed)
    u = rng.random(int(point.get("samples", 1000)))
    return {"root": x, "iterations": iterations, "mc": float(np.mean(np.exp(-a * u**2)))}


__all__ = [
    "DASK_MISSING",
    "EXECUTORS",
    "ChunkJob",
    "ChunkOutcome",
    "DaskExecutor",
    "Executor",
    "InProcessExecutor",
    "ProcessExecutor",
    "Sweep",
    "SweepError",
    "SweepTaskError",
    "SweepWorkerError",
    "example_task",
    "executor_from_args",
    "fresh_work_dir",
    "load_sweep",
    "make_executor",
    "point_seed",
    "run_chunk",
    "run_sweep",
    "scheduler_address_problem",
    "task_name",
]

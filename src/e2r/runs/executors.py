"""Executors: where the rollouts of a batch run. One interface, three engines.

``executor.evaluate(genomes (n, d)) -> Outcomes`` (rows in genome order) and ``close()``.

A Python exception raised by a rollout stops the batch in every executor, as in the serial one:
the process pool and Dask re-raise it in the caller (same type when it can be rebuilt, else
:class:`RolloutError`), naming the genome's row in the batch and carrying the worker's traceback.
Only a worker *process* that dies counts as a crash (below).

- :class:`SerialExecutor`: this process, one world.
- :class:`ProcessExecutor`: ``workers`` local processes, each building its world once (then only
  restoring state); genomes go out in chunks, every rollout's outcome streams back as soon as it
  is done and is written into its row. A worker that dies mid-chunk (segfault, OOM kill, ...) is
  replaced; the genome it was running is re-run, the rest of its chunk is queued again, and a
  genome that has killed ``max_crashes`` (2) workers is marked invalid and logged.
- :class:`DaskExecutor`: a ``dask.distributed`` cluster (a ``LocalCluster`` of ``workers``
  single-threaded processes, or an existing scheduler's address); each Dask worker caches its
  world. A chunk lost with its worker is re-run by Dask; a chunk that keeps killing workers
  (``KilledWorker``) is re-run one genome at a time, alone on the cluster, and the genomes that
  still kill are marked invalid.

A rollout depends only on its genome (the world's reset is bit-identical), so all three give
bit-identical outcomes for the same genomes (tested).
"""

from __future__ import annotations

import collections
import logging
import math
import multiprocessing as mp
import os
import pickle
import time
import traceback
from dataclasses import fields
from multiprocessing.connection import wait

import numpy as np

from e2r.errors import E2RError
from e2r.outcome import Outcomes, empty_outcomes

log = logging.getLogger(__name__)

EXECUTORS = ("serial", "process", "dask")
_FIELDS = [f.name for f in fields(Outcomes)]


class RolloutError(RuntimeError):
    """A rollout raised a Python exception in a worker whose type could not be rebuilt in the
    caller; the message names the genome's row and the original type (``genome_index`` attribute)."""


def _error_payload(exc: BaseException) -> tuple:
    """What a worker sends back for an exception: (pickled exception or None, type name, text, traceback)."""
    try:
        blob = pickle.dumps(exc)
        pickle.loads(blob)
    except Exception:  # unpicklable exception (e.g. holds a handle): send its text only
        blob = None
    return blob, f"{type(exc).__module__}.{type(exc).__qualname__}", str(exc), traceback.format_exc()


def _rollout_exception(i: int, payload: tuple, where: str) -> BaseException:
    """The exception to raise in the caller for genome ``i`` from a worker's :func:`_error_payload`:
    the original type with the genome's row in its message (``__cause__``: the original, a note:
    the worker's traceback), or :class:`RolloutError` when that type cannot be rebuilt."""
    blob, tname, text, tb = payload
    msg = f"the rollout of genome {i} (row {i} of the batch, on {where}) raised {tname}: {text}"
    original = None
    if blob is not None:
        try:
            original = pickle.loads(blob)
        except Exception:  # pragma: no cover - checked when sent
            original = None
    new: BaseException | None = None
    if original is not None:
        try:
            new = type(original)(msg)
            if type(new) is not type(original) or str(new).find(f"genome {i}") < 0:
                new = None
        except Exception:  # a constructor that does not take one message
            new = None
    if new is None:
        new = RolloutError(msg)
    try:
        new.genome_index = i
    except AttributeError:  # pragma: no cover - slotted exception types
        pass
    new.add_note(f"worker traceback:\n{tb}")
    new.__cause__, new.__suppress_context__ = original, True
    return new


def _put_row(out: Outcomes, i: int, one: Outcomes, j: int = 0) -> None:
    for name in (_FIELDS if type(out) is Outcomes else [f.name for f in fields(out)]):
        getattr(out, name)[i] = getattr(one, name)[j]


def check_executor_args(executor: str | None = None, workers: int = 1, chunk_size: int | None = None) -> None:
    """E2RError (one line naming the option) for an unknown executor, ``workers`` below 1 or a
    ``chunk_size`` below 1 (None is the default split): a negative chunk size would split a batch
    into no chunk at all and a run would "finish" without simulating anything."""
    if executor is not None and executor not in EXECUTORS:
        raise E2RError(f"unknown executor {executor!r}; choose from {', '.join(EXECUTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise E2RError(f"--workers must be >= 1, got {workers}")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer))
                                   or chunk_size < 1):
        raise E2RError(f"--chunk-size must be >= 1 genome per work message, got {chunk_size}; leave it out for the "
                       "default (about 4 chunks per worker per batch)")


def _batch(task, genomes: np.ndarray, chunk_size: int | None, workers: int) -> tuple[np.ndarray, Outcomes, list[np.ndarray]]:
    """Checked genomes (n, d), their empty outcome rows, and the genome indices split in chunks of
    ``chunk_size`` (default: about 4 chunks per worker)."""
    g = task.controller.check(genomes)
    n = len(g)
    size = chunk_size or max(1, math.ceil(n / (4 * workers)))
    idx = np.arange(n)
    empty = getattr(task, "empty_outcomes", empty_outcomes)  # a task may return an Outcomes subclass
    return g, empty(n, task.controller.T), [idx[a : a + size] for a in range(0, n, size)]


class _Executor:
    """Context-manager protocol shared by the executors (``with ... as ex``: closed on exit)."""

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SerialExecutor(_Executor):
    """Rollouts in this process (the task's own world)."""

    name = "serial"
    workers = 1

    def __init__(self, task) -> None:
        self.task = task
        self.stats = {"crashes": 0, "invalid_after_crash": 0}

    def evaluate(self, genomes: np.ndarray, on_rollout=None) -> Outcomes:
        """Outcomes of ``genomes`` (n, d); ``on_rollout(i)`` is called as each row is filled in."""
        if on_rollout is None:
            return self.task.evaluate(genomes)
        g, out, _ = _batch(self.task, genomes, None, 1)
        for i in range(len(g)):
            _put_row(out, i, self.task.evaluate(g[i : i + 1]))
            on_rollout(i)
        return out


# ----------------------------------------------------------------------------------------------
# local process pool


def _worker_main(conn, task) -> None:  # pragma: no cover - runs in the worker process
    """Worker loop: receive (chunk id, indices, genomes), stream one outcome per genome, then "done"."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and closes the pool
    try:
        try:
            task.world  # build and settle once, before the first chunk
        except Exception as exc:  # a scene that cannot be built is the user's error, not a crash
            conn.send(("fatal", -1, -1, f"{type(exc).__name__}: {exc}"))
            return
        while True:
            msg = conn.recv()
            if msg is None:
                break
            cid, idx, genomes = msg
            for i, g in zip(idx, genomes):
                try:
                    one = task.evaluate(g[None])
                except Exception as exc:  # the rollout's own error: reported, not a crash; rest of chunk skipped
                    conn.send(("error", cid, int(i), _error_payload(exc)))
                    break
                conn.send(("row", cid, int(i), one))
            conn.send(("done", cid, None, None))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        task.close()


class _Worker:
    def __init__(self, ctx, task, wid: int) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child, task), name=f"e2r-worker-{wid}", daemon=True)
        self.process.start()
        child.close()
        self.chunk: list[int] | None = None  # genome indices still owed by this worker, in order
        self.cid = -1


class ProcessExecutor(_Executor):
    """A pool of ``workers`` persistent local processes (see the module docstring).

    ``chunk_size``: genomes per message (default: a batch split in about 4 chunks per worker);
    ``start_method``: multiprocessing start method ("spawn" default: no inherited simulator or
    threads); ``max_crashes``: worker deaths a genome may cause before it is marked invalid.
    """

    name = "process"

    def __init__(self, task, workers: int = 2, chunk_size: int | None = None, start_method: str = "spawn",
                 max_crashes: int = 2) -> None:
        check_executor_args("process", workers, chunk_size)
        self.task, self.workers, self.chunk_size, self.max_crashes = task, workers, chunk_size, max_crashes
        self._ctx = mp.get_context(start_method)
        self._next_id = 0
        self._pool = [self._spawn() for _ in range(workers)]
        self.stats = {"crashes": 0, "invalid_after_crash": 0, "replaced_workers": 0}

    def _spawn(self) -> _Worker:
        self._next_id += 1
        return _Worker(self._ctx, self.task, self._next_id)

    def evaluate(self, genomes: np.ndarray, on_rollout=None) -> Outcomes:
        """Outcomes of ``genomes`` (n, d); ``on_rollout(i)`` is called as each row streams back."""
        g, out, chunks = _batch(self.task, genomes, self.chunk_size, self.workers)
        if not chunks:
            return out
        n = len(g)
        queue: collections.deque[list[int]] = collections.deque(c.tolist() for c in chunks)
        crashes = collections.Counter()
        remaining = n
        cid = 0
        error: tuple[int, tuple] | None = None  # (genome index, payload) of the first rollout exception
        while remaining:
            if error is not None:  # hand out nothing more; wait for the busy workers' chunks, then raise
                if not any(w.chunk is not None for w in self._pool):
                    break
                queue.clear()
            for i, w in enumerate(self._pool):  # hand out work to idle workers
                if w.chunk is None and queue and not w.process.is_alive():  # died idle: replace, blame nobody
                    self.stats["crashes"] += 1
                    self._pool[i] = w = self._spawn()
                    self.stats["replaced_workers"] += 1
                if w.chunk is None and queue:
                    chunk = queue.popleft()
                    cid += 1
                    w.chunk, w.cid = list(chunk), cid
                    try:
                        w.conn.send((cid, np.asarray(chunk), g[chunk]))
                    except (BrokenPipeError, OSError):
                        pass  # it died idle; found below through its sentinel
            busy = [w for w in self._pool if w.chunk is not None]
            if not busy:  # pragma: no cover - defensive
                raise RuntimeError("executor stalled with work left")
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for w in busy:
                alive = True
                if w.conn in ready or w.process.sentinel in ready:
                    try:
                        while w.conn.poll():
                            kind, c, i, one = w.conn.recv()
                            if c != w.cid and kind != "fatal":
                                continue
                            if kind == "fatal":
                                raise E2RError(f"a worker could not build the simulation: {one}")
                            if kind == "row":
                                _put_row(out, i, one)
                                w.chunk.remove(i)
                                remaining -= 1
                                if on_rollout is not None:
                                    on_rollout(i)
                            elif kind == "error":
                                if error is None:
                                    error = (i, one)
                            else:  # done
                                w.chunk = None
                                break
                    except (EOFError, OSError, ConnectionResetError):
                        alive = False
                    if w.process.sentinel in ready and not w.process.is_alive():
                        alive = False
                if not alive:
                    remaining -= self._recover(w, queue, crashes, out)
        if error is not None:
            raise _rollout_exception(error[0], error[1], "a process-pool worker")
        return out

    def _recover(self, w: _Worker, queue, crashes, out: Outcomes) -> int:
        """Replace dead worker ``w``; requeue what it owed. Returns genomes given up on (marked invalid)."""
        w.process.join(timeout=5)
        code = w.process.exitcode
        self.stats["crashes"] += 1
        given_up = 0
        owed = list(w.chunk or [])
        if owed:
            culprit, rest = owed[0], owed[1:]
            crashes[culprit] += 1
            if crashes[culprit] >= self.max_crashes:
                log.warning("genome %d killed %d workers (last exit code %s): marked invalid", culprit,
                            crashes[culprit], code)
                self.stats["invalid_after_crash"] += 1
                given_up = 1  # its row stays the empty (invalid) outcome
            else:
                log.warning("worker died (exit code %s) while running genome %d: re-running it", code, culprit)
                queue.appendleft([culprit])
            if rest:
                queue.append(rest)
        try:
            w.conn.close()
        except OSError:  # pragma: no cover
            pass
        i = self._pool.index(w)
        self._pool[i] = self._spawn()
        self.stats["replaced_workers"] += 1
        return given_up

    def close(self) -> None:
        for w in self._pool:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + 10
        for w in self._pool:
            w.process.join(timeout=max(0.1, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(timeout=5)
            try:
                w.conn.close()
            except OSError:  # pragma: no cover
                pass
        self._pool = []

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            if self._pool:
                self.close()
        except Exception:
            pass


# ----------------------------------------------------------------------------------------------
# Dask

_DASK_TASKS: dict = {}


def _dask_evaluate(task, genomes: np.ndarray) -> Outcomes:  # pragma: no cover - runs on a Dask worker
    """Evaluate a chunk on a Dask worker, reusing that worker's world for the same task."""
    import pickle

    key = pickle.dumps(task.__getstate__())
    cached = _DASK_TASKS.get(key)
    if cached is None:
        cached = _DASK_TASKS[key] = task
    parts = []
    for j in range(len(genomes)):  # one at a time, so that an exception names its genome
        try:
            parts.append(cached.evaluate(genomes[j : j + 1]))
        except Exception as exc:  # the rollout's own error, sent back as data (Dask would retry nothing)
            return ("error", j, _error_payload(exc))
    return Outcomes.concatenate(parts)


def _dask_part(part, rows) -> Outcomes:
    """A chunk's Outcomes, or the rollout exception it reports (for genome ``rows[j]``) raised."""
    if isinstance(part, tuple) and part and part[0] == "error":
        raise _rollout_exception(int(rows[part[1]]), part[2], "a Dask worker")
    return part


class DaskExecutor(_Executor):
    """Rollouts on a ``dask.distributed`` cluster.

    ``scheduler``: address of a running scheduler (``tcp://HOST:PORT``, e.g. one started by
    dask-jobqueue on SLURM); None starts a ``LocalCluster`` of ``workers`` processes with one
    thread each. ``chunk_size`` as for :class:`ProcessExecutor`.
    """

    name = "dask"

    def __init__(self, task, workers: int = 2, scheduler: str | None = None, chunk_size: int | None = None,
                 dashboard: str | None = None) -> None:
        check_executor_args("dask", 1 if scheduler else workers, chunk_size)
        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise E2RError("the dask executor needs dask.distributed: pip install 'e2r[dask]'") from None
        self.task, self.chunk_size = task, chunk_size
        self._cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise E2RError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); check the address "
                               "(tcp://HOST:PORT) and that the scheduler is running") from None
            except ValueError as exc:  # not an address (unknown scheme, no port)
                raise E2RError(f"--scheduler {scheduler} is not a Dask scheduler address ({exc}); write it as "
                               "tcp://HOST:PORT") from None
        else:
            with dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.worker.daemon": False}):
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                             dashboard_address=dashboard, silence_logs=logging.ERROR)
            self.client = Client(self._cluster)
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})) or workers)
        self._task = task  # sent with every chunk (a few kB of specs): scattered data would die with its workers
        self.stats = {"crashes": 0, "invalid_after_crash": 0}

    def evaluate(self, genomes: np.ndarray, on_rollout=None) -> Outcomes:
        """Outcomes of ``genomes`` (n, d); ``on_rollout(i)`` is called for each row of a chunk as it comes back."""
        from dask.distributed import KilledWorker, as_completed

        try:
            from distributed.client import FutureCancelledError as Cancelled
        except ImportError:  # pragma: no cover - older distributed
            from concurrent.futures import CancelledError as Cancelled

        g, out, chunks = _batch(self.task, genomes, self.chunk_size, self.workers)
        if not chunks:
            return out
        futures = {self.client.submit(_dask_evaluate, self._task, g[c], pure=False): c for c in chunks}
        lost: list[int] = []
        for fut in as_completed(list(futures)):
            c = futures[fut]
            try:
                part = fut.result()
            except (KilledWorker, Cancelled):  # lost with its worker(s); Dask already retried it once
                self.stats["crashes"] += 1
                lost.extend(int(i) for i in c)
                continue
            try:
                part = _dask_part(part, c)
            except BaseException:
                self.client.cancel(list(futures))
                raise
            for j, i in enumerate(c):
                _put_row(out, int(i), part, j)
                if on_rollout is not None:
                    on_rollout(int(i))
        # Re-run the lost genomes one at a time, alone on the cluster, so that an innocent genome
        # cannot be taken down by another; a genome that still kills (twice: allowed-failures 1) is invalid.
        for i in sorted(lost):
            for attempt in range(3):
                self.client.wait_for_workers(1, timeout=120)
                try:
                    part = self.client.submit(_dask_evaluate, self._task, g[[i]], pure=False).result()
                    _put_row(out, i, _dask_part(part, [i]))
                    if on_rollout is not None:
                        on_rollout(i)
                    break
                except KilledWorker:
                    log.warning("genome %d keeps killing Dask workers: marked invalid", i)
                    self.stats["invalid_after_crash"] += 1
                    break
                except Cancelled:  # the cluster had no worker left (restarting): try again
                    if attempt == 2:
                        raise
        return out

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()


def make_executor(task, executor: str | None = None, workers: int = 1, scheduler: str | None = None,
                  chunk_size: int | None = None, dashboard: str | None = None):
    """The executor named ``executor`` (None: "process" when ``workers`` > 1 else "serial";
    "dask" when a ``scheduler`` address is given). ``dashboard``: address of the Dask dashboard of a
    self-started cluster (e.g. ":8787"; default: no dashboard)."""
    check_executor_args(executor, workers, chunk_size)
    if executor is None:
        executor = "dask" if scheduler else ("process" if workers > 1 else "serial")
    if executor == "serial":
        return SerialExecutor(task)
    if executor == "process":
        return ProcessExecutor(task, workers=workers, chunk_size=chunk_size)
    if executor == "dask":
        return DaskExecutor(task, workers=workers, scheduler=scheduler, chunk_size=chunk_size, dashboard=dashboard)
    raise E2RError(f"unknown executor {executor!r}; choose from {', '.join(EXECUTORS)}")


def default_workers() -> int:
    """Usable cores of this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1

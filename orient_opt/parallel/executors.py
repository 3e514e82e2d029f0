"""The engines behind ``--workers``: serial, a local process pool, a Dask cluster.

Every executor has :meth:`Executor.map`: ``fn`` over ``items`` in order, optionally
with a :class:`~.shared.Shared` object as the first argument, the results in the
order of ``items``; and :meth:`Executor.submit`: one such call as a :class:`Task`,
started as soon as a process is free and collected later (work a later stage needs,
started as soon as its inputs exist, beside the stages in between);
:meth:`Executor.gather` collects tasks, running here those no process has started.
The chunks and tasks are chosen by the caller, never from the worker count, so a plan
is the same whichever executor runs it.

- :class:`SerialExecutor` (``workers = 1``): in this process, one item after the other.
- :class:`ProcessExecutor`: the standard library's ``ProcessPoolExecutor``. With
  the ``fork`` start method (Linux) the workers inherit the shared objects already
  built here; the pool is forked again when an object was shared after its start
  (submitted calls still running finish in the old one). Submitted calls wait in
  this process until a pool process is free (one done-callback hands on the next), so
  this process can still take them itself.
  Elsewhere (``spawn``) each worker rebuilds the shared objects from their recipes.
  A large result (a baseline's poses, a program's text) comes back through a file of
  the pool's own temporary folder (in memory where ``/dev/shm`` exists), read by the
  process that asks for it, not through the pool's pipe: the pipe is read in ~64 kB
  pieces by the pool's thread, each waiting for the interpreter lock while this
  process computes, and the pool process cannot start its next call until it is read.
- :class:`DaskExecutor`: a Dask ``distributed`` client (``cluster = tcp://...``);
  shared objects are scattered to every worker once (``broadcast``) and built there
  on first use.

Workers run BLAS and OpenMP single-threaded (threadpoolctl), and this process,
when it is one of the workers, its share of the cores: the parallelism is the
pool's, and ``workers`` BLAS pools of ``cores`` threads each would oversubscribe the
machine.
"""

from __future__ import annotations

import contextlib
import contextvars
import itertools
import os
import pickle
import shutil
import tempfile
import threading
import time
from collections import defaultdict, deque

from . import shared as _shared
from . import timeline as _timeline
from .options import ParallelOptions

__all__ = ["Executor", "Task", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "WorkerError",
           "make_executor", "current", "use", "serial"]

_ONE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


class WorkerError(RuntimeError):
    """A worker process died (killed, out of memory, a crash in compiled code)."""


def _run(fn, handle, item):
    """Task body in a worker: ``fn([shared,] item)`` with its process id, CPU time, and
    start and end on the monotonic clock (:mod:`.timeline`)."""
    t, w = time.thread_time(), _timeline.clock()
    out = fn(handle.get(), item) if handle is not None else fn(item)
    return out, os.getpid(), time.thread_time() - t, w, _timeline.clock()


#: Pickled results from this many bytes come back from a pool process through a file.
SPILL_BYTES = 1 << 20


class _Spilled:
    """A pool call's result left in a file (``path``) of the pool's spill folder."""

    __slots__ = ("path",)

    def __init__(self, path: str):
        self.path = path


def _run_pooled(spill, fn, handle, item):
    """:func:`_run` in a pool process; a result that pickles to ``SPILL_BYTES`` or more is
    written to a file in the folder ``spill`` and handed back as a :class:`_Spilled`
    (through the pipe after all when the file cannot be written: a full or missing folder)."""
    value, pid, cpu, t0, _ = _run(fn, handle, item)
    if spill is not None:
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) >= SPILL_BYTES:
            path = None
            try:
                fd, path = tempfile.mkstemp(dir=spill, suffix=".pickle")
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                value = _Spilled(path)
            except OSError:
                if path is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(path)
    return value, pid, cpu, t0, _timeline.clock()


def _unspill(outcome):
    """A pool call's ``(value, pid, cpu, start, end)`` with a spilled value read back
    (and its file removed); anything else as it is."""
    if isinstance(outcome, tuple) and outcome and isinstance(outcome[0], _Spilled):
        path = outcome[0].path
        try:
            with open(path, "rb") as fh:
                value = pickle.loads(fh.read())
        finally:
            with contextlib.suppress(OSError):
                os.unlink(path)
        return (value, *outcome[1:])
    return outcome


_SPILL_PREFIX = "orient-opt-results-"


def _spill_folder() -> str:
    """A new folder for the spilled results of one pool: in ``/dev/shm`` (memory) when
    it is a writable folder, else the system's temporary folder; named by this process,
    so that the folders of processes that died without removing theirs (killed) are
    removed here."""
    root = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()
    with contextlib.suppress(OSError):
        for name in os.listdir(root):
            pid = name[len(_SPILL_PREFIX):].split("-", 1)[0]
            if name.startswith(_SPILL_PREFIX) and pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(os.path.join(root, name), ignore_errors=True)
    return tempfile.mkdtemp(prefix=f"{_SPILL_PREFIX}{os.getpid()}-", dir=root)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:                 # another user's process
        return True
    return True


def _task_name(fn, label, k=None) -> str:
    name = getattr(fn, "__name__", str(fn))
    if label is None:
        return name if k is None else f"{name}[{k}]"
    if isinstance(label, str):
        return f"{name}:{label}" if k is None else f"{name}:{label}[{k}]"
    return f"{name}:{label[k]}"


def _run_here(fn, handle, item):
    """:func:`_run` in this process, serial inside as in a worker."""
    token = _CURRENT.set(None)
    try:
        return _run(fn, handle, item)
    finally:
        _CURRENT.reset(token)


class Executor:
    """Base of the engines; see the module docstring."""

    workers: int = 1
    name: str = "serial"

    def __init__(self):
        self.cpu_s: dict = defaultdict(float)        # worker pid -> CPU seconds of its tasks
        self.tasks = 0

    @property
    def parallel(self) -> bool:
        return self.workers > 1

    def map(self, fn, items, *, shared=None, return_exceptions: bool = False, label=None) -> list:
        """``[fn([shared.get(),] item) for item in items]``, possibly in other processes.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled by reference).
        items : sequence
            One task each.
        shared : Shared, optional
            Passed (as its object) as the first argument of every call.
        return_exceptions : bool
            Put a failed task's exception in its place instead of raising the first.
        label : str or sequence of str, optional
            The tasks' name in a :mod:`.timeline` (one for all, or one per item).
        """
        items = list(items)
        outs = self._map(fn, items, shared, return_exceptions)
        res = []
        for k, o in enumerate(outs):
            if isinstance(o, BaseException):
                if not return_exceptions:
                    raise o
                res.append(o)
                continue
            value, pid, cpu, t0, t1 = o
            self.cpu_s[pid] += cpu
            _timeline.task(_task_name(fn, label, k), pid, t0, t1, cpu)
            res.append(value)
        self.tasks += len(items)
        return res

    def submit(self, fn, item, *, shared=None, label=None) -> "Task":
        """``fn([shared.get(),] item)`` as a :class:`Task`: started when a process is free,
        its value from :meth:`Task.result` (or :meth:`gather`).

        On the serial path the call runs when its result is asked for; a process pool
        hands it to one of its processes as soon as one is free (never queued ahead of
        a busy one), and a call no process has started when its result is asked for
        runs in this process instead.
        """
        return Task(self, call=(fn, shared, item), name=_task_name(fn, label))

    def gather(self, tasks, *, return_exceptions: bool = False) -> list:
        """The results of ``tasks`` (from :meth:`submit`) in their order.

        The calls no process has started run here first, the latest submitted first
        (the pool takes the earliest), then the others are waited for.
        """
        tasks = list(tasks)
        while True:
            queued = [t for t in tasks if t.queued()]
            if not queued:
                break
            max(queued, key=lambda t: t.seq).run_here()
        out = []
        for t in tasks:
            try:
                out.append(t.result())
            except Exception as exc:  # noqa: BLE001 - handed back, or raised below
                if not return_exceptions:
                    raise
                out.append(exc)
        return out

    def _claim(self, task):
        """``task``'s call if no process has started it (it is then this process's)."""
        call, task._call = task._call, None
        return call

    def _queue(self, task) -> None:
        """A submitted call: the serial path runs it when its result is asked for."""

    def _drop_queued(self, first: int) -> None:
        """Forget the queued calls submitted since task number ``first``."""

    def _map(self, fn, items, shared, return_exceptions):
        out = []
        for it in items:
            try:
                out.append(_run(fn, shared, it))
            except Exception as exc:  # noqa: BLE001 - handed back to map
                if not return_exceptions:
                    raise
                out.append(exc)
        return out

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers}


class Task:
    """A call of :meth:`Executor.submit`: queued, running in a pool process, or done.
    :meth:`result` returns its value or raises its exception (running it here when no
    process has started it); its CPU seconds count on the executor."""

    _seq = itertools.count()

    def __init__(self, executor, *, call=None, future=None, outcome=None, name: str = "task"):
        self._executor, self._call, self._future, self._outcome = executor, call, future, outcome
        self._counted = False
        self.name = name
        self.seq = next(Task._seq)
        if call is not None:
            executor._queue(self)

    def queued(self) -> bool:
        """No process has started the call yet."""
        return self._call is not None

    def done(self) -> bool:
        return self._call is None and (self._future is None or self._future.done())

    def cancel(self) -> None:
        """Drop the call if no process has started it (its result is then an error); a
        call already running or done is left as it is, its result never asked for."""
        if self._executor._claim(self) is not None:
            self._outcome = RuntimeError(f"{self.name}: cancelled before it ran")

    def run_here(self) -> None:
        """Run the call in this process (serial inside) if no process has started it."""
        call = self._executor._claim(self)
        if call is not None:
            try:
                self._outcome = _run_here(*call)
            except Exception as exc:  # noqa: BLE001 - raised by result
                self._outcome = exc

    def result(self):
        self.run_here()
        if self._future is not None:
            with _timeline.span(f"wait: {self.name}", "wait"):
                self._outcome, self._future = self._executor._settle(self._future), None
            self._outcome = _unspill(self._outcome)
        o = self._outcome
        if isinstance(o, BaseException):
            raise o
        value, pid, cpu, t0, t1 = o
        if not self._counted:
            self._counted = True
            self._executor.cpu_s[pid] += cpu
            self._executor.tasks += 1
            _timeline.task(self.name, pid, t0, t1, cpu)
        return value


class SerialExecutor(Executor):
    """Everything in this process (``workers = 1``, today's serial path)."""


def _limit_threads() -> None:
    for k in _ONE_THREAD_ENV:
        os.environ[k] = "1"
    try:
        from threadpoolctl import threadpool_limits
        _worker_state["limits"] = threadpool_limits(limits=1)
    except Exception:  # noqa: BLE001 - a missing BLAS introspection leaves defaults
        pass


_worker_state: dict = {}


def _init_worker(recipes) -> None:
    """Process-pool worker start: one BLAS thread, serial inside, the shared recipes."""
    _limit_threads()
    _CURRENT.set(None)
    if recipes:
        _shared.install(recipes)


class ProcessExecutor(Executor):
    """A local pool of ``workers`` processes (``concurrent.futures``).

    Parameters
    ----------
    workers : int
        Processes working on the tasks.
    start_method : {"fork", "spawn", "forkserver"}, optional
        Default ``fork`` where the platform has it: the workers then inherit the
        shared objects built in this process.
    participate : bool
        This process is one of the ``workers``: the pool has ``workers - 1``
        processes and, while it waits, this process runs the tasks no pool process
        has started yet (from the end of the list). Off, the pool has ``workers``
        processes and a task's crash never reaches this process (batches).
    """

    name = "processes"

    def __init__(self, workers: int, start_method: str | None = None, *, participate: bool = True):
        import multiprocessing as mp
        super().__init__()
        self.workers = int(workers)
        self.participate = bool(participate) and self.workers > 1
        self._pool_size = self.workers - 1 if self.participate else self.workers
        methods = mp.get_all_start_methods()
        self.start_method = start_method or ("fork" if "fork" in methods else "spawn")
        self._ctx = mp.get_context(self.start_method)
        self._pool = None
        self._pool_version = -1
        self._submitted: list = []       # futures of submitted calls: pool processes they occupy
        self._queued: deque = deque()    # submitted calls no process has started
        self._lock = threading.RLock()   # the two above; done-callbacks run in the pool's thread
        self._mapping = False
        self._spill = None               # the folder of results handed back through files
        self.pool_starts = 0
        self.pool_start_s = 0.0

    def _ensure_pool(self):
        v = _shared.version()
        if self._pool is not None and self._pool_version == v:
            return self._pool
        from concurrent.futures import ProcessPoolExecutor
        with _timeline.span("pool start", "wait"):
            if self._pool is not None:
                # submitted calls still running finish in the old pool, beside the new one
                self._pool.shutdown(wait=not self._running())
            t = time.perf_counter()
            if self._spill is None:
                self._spill = _spill_folder()
            recipes = () if self.start_method == "fork" else tuple(_shared.recipes())
            self._pool = ProcessPoolExecutor(self._pool_size, mp_context=self._ctx, initializer=_init_worker,
                                             initargs=(recipes,))
            # a fork pool forks all its processes at its first submit: do it here, in this
            # thread, and not later in a done-callback's thread while this one may hold a
            # lock the children then wait on forever (numba's compiler lock)
            self._pool.submit(int)
        self._pool_version = v
        self.pool_starts += 1
        self.pool_start_s += time.perf_counter() - t
        return self._pool

    def _queue(self, task) -> None:
        with self._lock:
            self._queued.append(task)
        self._dispatch(self._ensure_pool())

    def _claim(self, task):
        with self._lock:
            if task._call is None:
                return None
            self._queued.remove(task)
            return super()._claim(task)

    def _drop_queued(self, first: int) -> None:
        with self._lock:
            for task in [t for t in self._queued if t.seq >= first]:
                self._queued.remove(task)
                task._call, task._outcome = None, RuntimeError(f"{task.name}: not run, the work it was "
                                                               "submitted for ended first")

    def _dispatch(self, pool) -> None:
        """Hand queued calls to free pool processes, none ahead of a busy one (so that
        this process can still take them); not while a :meth:`map` has the pool."""
        with self._lock:
            while pool is self._pool and not self._mapping and self._queued and self._free_processes() > 0:
                task = self._queued.popleft()
                fn, shared, item = task._call
                try:
                    fut = pool.submit(_run_pooled, self._spill, fn, shared, item)
                except RuntimeError:                 # the pool is shutting down
                    self._queued.appendleft(task)
                    return
                task._call, task._future = None, fut
                self._submitted.append(fut)
                fut.add_done_callback(self._on_done)

    def _on_done(self, _fut) -> None:
        """A submitted call ended (in the pool's thread): the next queued one may start."""
        pool = self._pool
        if pool is not None and self._pool_version == _shared.version():
            self._dispatch(pool)

    def _running(self) -> int:
        with self._lock:
            return sum(not f.done() for f in self._submitted)

    def _settle(self, fut):
        """A submitted future's ``(value, pid, cpu, start, end)``, or its exception."""
        from concurrent.futures.process import BrokenProcessPool
        try:
            return fut.result()
        except BrokenProcessPool as exc:
            self._discard()
            return WorkerError(f"a worker process died: {exc}")
        except Exception as exc:  # noqa: BLE001 - raised by Task.result
            return exc
        finally:
            with self._lock:
                if fut in self._submitted:
                    self._submitted.remove(fut)

    def _free_processes(self) -> int:
        """Pool processes not taken by a submitted call still running."""
        with self._lock:
            self._submitted = [f for f in self._submitted if not f.done()]
            return self._pool_size - len(self._submitted)

    def _map(self, fn, items, shared, return_exceptions):
        pool = self._ensure_pool()
        with self._lock:
            self._mapping = True
        try:
            return self._map_on(pool, fn, items, shared, return_exceptions)
        finally:
            with self._lock:
                self._mapping = False
            if self._pool is not None:
                self._dispatch(self._ensure_pool())

    def _map_on(self, pool, fn, items, shared, return_exceptions):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        # the pool takes items from the front, one per idle process (nothing queued ahead,
        # so that this process, taking items from the back, gets its share)
        todo, inflight, out = deque(range(len(items))), {}, [None] * len(items)
        first_error = None

        def settle(f):
            k = inflight.pop(f)
            try:
                out[k] = _unspill(f.result())
            except BrokenProcessPool as exc:
                self._discard()
                out[k] = WorkerError(f"a worker process died: {exc}")
            except Exception as exc:  # noqa: BLE001 - handed back to map
                out[k] = exc
            return out[k]

        while todo or inflight:
            while todo and len(inflight) < self._free_processes() and first_error is None:
                k = todo.popleft()
                inflight[pool.submit(_run_pooled, self._spill, fn, shared, items[k])] = k
            if self.participate and todo and first_error is None:
                k = todo.pop()
                try:
                    out[k] = _run_here(fn, shared, items[k])
                except Exception as exc:  # noqa: BLE001 - handed back to map
                    out[k] = exc
                done = [f for f in inflight if f.done()]
            elif inflight:
                with _timeline.span(f"wait: {getattr(fn, '__name__', 'task')}", "wait"):
                    done = wait(inflight, return_when=FIRST_COMPLETED).done
            elif todo and first_error is None and self._running():
                with self._lock:
                    running = list(self._submitted)
                with _timeline.span("wait: submitted", "wait"):
                    wait(running, return_when=FIRST_COMPLETED)     # every process taken by submit()
                continue
            else:
                break
            for f in done:
                settle(f)
            if self._pool is None:                           # the pool died: its tasks are lost
                for f in list(inflight):
                    settle(f)
                while todo:
                    out[todo.pop()] = WorkerError("a worker process died before this task ran")
            if not return_exceptions and first_error is None:
                first_error = next((o for o in out if isinstance(o, BaseException)), None)
        if first_error is not None:
            for f in list(inflight):
                f.cancel()
            raise first_error
        return out

    def _discard(self):
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._spill is not None:
            shutil.rmtree(self._spill, ignore_errors=True)     # results nobody asked for
            self._spill = None

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "pool_processes": self._pool_size,
                "start_method": self.start_method,
                "pool_starts": self.pool_starts, "pool_start_s": self.pool_start_s}


class DaskExecutor(Executor):
    """Tasks on a Dask ``distributed`` cluster (the optional extra ``cluster``).

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``).
    client : distributed.Client, optional
        An existing client instead (not closed by :meth:`close`).
    timeout : float
        Seconds to wait for the scheduler.
    """

    name = "dask"

    def __init__(self, address: str | None = None, *, client=None, timeout: float = 30.0):
        super().__init__()
        try:
            from ._dask import connect
        except ImportError as exc:
            from ..errors import MissingDependencyError
            raise MissingDependencyError(f"a cluster needs Dask distributed, the optional extra 'cluster' "
                                         f"(pip install 'orient_opt[cluster]'): {exc}") from None
        self._client, self._own = (client, False) if client is not None else (connect(address, timeout), True)
        self.address = self._client.scheduler.address
        self._scattered: dict = {}
        info = self._client.scheduler_info()
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def _ref(self, handle):
        fut = self._scattered.get(handle.token)
        if fut is None:
            fut = self._client.scatter(_shared.recipe_of(handle), broadcast=True, hash=False)
            self._scattered[handle.token] = fut
        return fut

    def _map(self, fn, items, shared, return_exceptions):
        from ._dask import run_task
        if not items:
            return []
        kw = {} if shared is None else {"recipe": self._ref(shared)}
        futs = self._client.map(run_task, [fn] * len(items), items, pure=False, **kw)
        if not return_exceptions:
            return self._client.gather(futs)
        res = []
        for f in futs:          # Future.result waits on its own client (no default client needed)
            try:
                res.append(f.result())
            except Exception as exc:  # noqa: BLE001 - the task's error, a lost worker, a cancelled task
                res.append(exc)
        return res

    def submit(self, fn, item, *, shared=None, label=None) -> Task:
        from ._dask import run_task
        kw = {} if shared is None else {"recipe": self._ref(shared)}
        return Task(self, future=self._client.submit(run_task, fn, item, pure=False, **kw),
                    name=_task_name(fn, label))

    def _settle(self, fut):
        try:
            return fut.result()
        except Exception as exc:  # noqa: BLE001 - the task's error, a lost worker
            return exc

    def close(self) -> None:
        for fut in self._scattered.values():
            with contextlib.suppress(Exception):
                fut.release()
        self._scattered.clear()
        if self._own:
            with contextlib.suppress(Exception):
                self._client.close()

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "address": self.address}


def make_executor(options: ParallelOptions | None = None, *, workers=None, cluster=None) -> Executor:
    """The executor of ``options`` (or of ``workers`` / ``cluster``): Dask when a cluster
    address is given, else serial for one worker, else a process pool."""
    if options is None:
        options = ParallelOptions(workers=workers, cluster=cluster)
    if options.cluster is not None:
        return DaskExecutor(options.cluster)
    n = options.resolved_workers
    return SerialExecutor() if n == 1 else ProcessExecutor(n)


# ---------------------------------------------------------------------------- the executor in use
_CURRENT: contextvars.ContextVar = contextvars.ContextVar("orient_opt_executor", default=None)
_SERIAL = SerialExecutor()


def serial() -> SerialExecutor:
    return _SERIAL


def current() -> Executor:
    """The executor the stages of the running plan use (serial outside :func:`use` and
    always inside a worker)."""
    ex = _CURRENT.get()
    return _SERIAL if ex is None else ex


@contextlib.contextmanager
def use(executor: Executor):
    """Run the enclosed stages on ``executor``; objects shared inside are released at the
    end, and calls submitted inside that no process has started are dropped (a plan
    that ended early leaves no work for the pool)."""
    token = _CURRENT.set(executor)
    first = next(Task._seq)
    try:
        with _shared.scope(), _blas_share(executor):
            yield executor
    finally:
        _CURRENT.reset(token)
        executor._drop_queued(first)


@contextlib.contextmanager
def _blas_share(executor: Executor):
    """This process's BLAS / OpenMP threads while it is one of a local pool's workers:
    its share of the cores, so that workers x threads stays within them."""
    if not (isinstance(executor, ProcessExecutor) and executor.participate):
        yield
        return
    from threadpoolctl import threadpool_limits

    from .options import machine_cores
    with threadpool_limits(limits=max(1, machine_cores() // executor.workers)):
        yield

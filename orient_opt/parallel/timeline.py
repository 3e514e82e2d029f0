"""A timeline of a plan's work: which process ran each stage, step and task, and when.

Off by default (nothing is kept, a :func:`span` costs one test). Inside
``with timeline.record() as tl:`` this process keeps:

- the planner's stages and the steps inside them (:func:`span`, this process);
- every executor task, with the process that ran it, its start, end and CPU time as
  measured in that process (:func:`task`, called by the executors when a task's
  result comes back).

Times are on the monotonic clock, which every process of one machine shares, so the
tasks of a local pool line up with this process's stages; a remote cluster worker's
clock is its own machine's. The events are plain data (``Timeline.to_dict``) for the
benchmarks (``benchmarks/bench_parallel.py`` writes them with each run and derives
per-process busy and idle time per stage).
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import asdict, dataclass, field

__all__ = ["Event", "Timeline", "record", "span", "spanned", "task", "active", "clock"]

clock = time.monotonic


@dataclass(frozen=True)
class Event:
    """One interval of work.

    Attributes
    ----------
    name : str
        Stage, step or task name (a task: its function, and a label when given).
    kind : {"stage", "step", "task", "wait"}
        ``wait``: this process waiting for other processes' tasks.
    pid : int
        The process that ran it.
    start, end : float
        Monotonic-clock seconds.
    cpu : float or None
        CPU seconds of the thread that ran it: a task's in its process; a stage's,
        step's or wait's in this process (tasks run here inside it included).
    """

    name: str
    kind: str
    pid: int
    start: float
    end: float
    cpu: float | None = None


@dataclass
class Timeline:
    """The events recorded by :func:`record` (in the order they ended)."""

    origin: float
    pid: int
    events: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """``{"pid", "events": [...]}``, times in seconds from the start of the recording."""
        return {"pid": self.pid,
                "events": [dict(asdict(e), start=round(e.start - self.origin, 6), end=round(e.end - self.origin, 6),
                                cpu=None if e.cpu is None else round(e.cpu, 6))
                           for e in sorted(self.events, key=lambda e: (e.start, e.end))]}


_ACTIVE: list = []


def active() -> bool:
    return bool(_ACTIVE)


@contextlib.contextmanager
def record():
    """Record the events of the enclosed work in this process; yields the :class:`Timeline`."""
    tl = Timeline(origin=clock(), pid=os.getpid())
    _ACTIVE.append(tl)
    try:
        yield tl
    finally:
        _ACTIVE.remove(tl)


@contextlib.contextmanager
def span(name: str, kind: str = "step"):
    """Record the enclosed block as an event of this process (nothing when not recording)."""
    if not _ACTIVE:
        yield
        return
    t, c = clock(), time.thread_time()
    try:
        yield
    finally:
        _add(Event(name, kind, os.getpid(), t, clock(), time.thread_time() - c))


def task(name: str, pid: int, start: float, end: float, cpu: float) -> None:
    """Record a finished executor task (nothing when not recording)."""
    if _ACTIVE:
        _add(Event(name, "task", int(pid), float(start), float(end), float(cpu)))


def _add(event: Event) -> None:
    for tl in _ACTIVE:
        tl.events.append(event)


def spanned(name: str, kind: str = "step"):
    """Decorator: every call of the function is a :func:`span`."""
    import functools

    def wrap(fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            with span(name, kind):
                return fn(*args, **kwargs)
        return inner
    return wrap

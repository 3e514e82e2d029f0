"""Adaptive toolpath passes ahead of the serial search, on the other workers.

The adaptive strategy places pass ``k + 1`` from pass ``k``: a step from the
step-over estimate times a correction, a candidate pass there, its measured scallop
to pass ``k``, and only if that scallop misses ``[0.9 h, h]`` more candidates. The
first candidate is almost always taken, and then the correction is unchanged, so the
chain ``w_(k+1) = w_k + min(est(w_k) corr, span)`` predicts the next passes. The
prefetcher computes a window of those candidate passes, then their gaps, as parallel
tasks, and hands them to the serial search as ready answers for exactly those
``(previous pass, w)`` pairs; the search runs unchanged and asks for anything else
itself. While the search works through a window, the tasks of the window after it
(the chain continued from the window's end) are already submitted, so the other
workers do not wait for the search between windows; they are used if the search
arrives where the chain said, else dropped. A pass and a gap are deterministic
functions of their inputs, so the toolpath is the serial one.
"""

from __future__ import annotations

import copy

from .executors import current

__all__ = ["PassPrefetch", "prefetcher"]


def _light(builder):
    """The builder without its prefetch state (what a task needs, pickled)."""
    b = copy.copy(builder)
    b.prefetch, b.ahead, b._est, b.info = None, {}, {}, {"candidates": 0, "gap_scallop": []}
    b.progress = None
    return b


def _segment_task(item):
    """Candidate passes at ``ws`` and the gaps along ``[first, *passes]``; ``first`` is the
    pass before them, or its ``w`` (then built here as well)."""
    builder, first, ws = item
    if not hasattr(first, "pieces"):
        first = builder.adaptive_pass(first)
    chain = [first] + [builder.adaptive_pass(w) for w in ws]
    return chain[1:], [builder.gap(a, b) for a, b in zip(chain, chain[1:])]


class PassPrefetch:
    """``prefetch(builder, prev, w, corr)`` hook of the adaptive search (see the module
    docstring): windows of ``segments`` tasks of ``per_task`` consecutive candidate
    passes each (a task rebuilds the pass before its segment rather than wait for it),
    the next window submitted while the search uses the current one."""

    def __init__(self, executor, segments: int, per_task: int = 8, lookahead: bool = True):
        self.executor = executor
        self.segments = int(segments)
        self.per_task = int(per_task)
        self.lookahead = bool(lookahead)     # False: no window submitted ahead (benchmarks)
        self.windows = 0
        self.prefetched = 0
        self.ahead_used = 0              # windows whose tasks were submitted one window ahead
        self._next = None                # (pairs, tasks) of the window submitted ahead

    def chain(self, builder, w, corr, n):
        """Predicted ``[(w_prev, w_next), ...]`` (up to ``n``) if every first candidate is
        taken, and the correction after the last of them."""
        span = builder.w1 - builder.w0
        out = []
        for _ in range(n):
            if not w < builder.w1 - 1e-12 * span:
                break
            est = builder.estimate(w)
            step = min(est * corr, span)
            wn = float(min(w + step, builder.w1))
            out.append((w, wn))
            corr = step / est if est > 0 else 1.0
            w = wn
        return out, corr

    def _submit(self, light, first, pairs):
        """Tasks of the window ``pairs``; ``first``: the pass before it, or its ``w``."""
        per = max(1, -(-len(pairs) // self.segments))
        return [self.executor.submit(_segment_task, (light, first if a == 0 else pairs[a][0],
                                                     [wn for _, wn in pairs[a:a + per]]), label="passes")
                for a in range(0, len(pairs), per)]

    def __call__(self, builder, prev, w, corr):
        n = self.segments * self.per_task
        nxt, corr_end = self.chain(builder, w, corr, n)
        if not nxt or (prev.w, nxt[0][1]) in builder.ahead:
            return
        builder.ahead.clear()                     # answers of a chain the search left
        light = _light(builder)
        pending, self._next = self._next, None
        if pending is not None and pending[0] == nxt:
            tasks = pending[1]
            self.ahead_used += 1
        else:
            for t in pending[1] if pending is not None else ():
                t.cancel()
            tasks = self._submit(light, prev, nxt)
        following, _ = self.chain(builder, nxt[-1][1], corr_end, n) if self.lookahead else ([], corr_end)
        if following:                             # queued behind this window's tasks
            self._next = (following, self._submit(light, following[0][0], following))
        before = prev
        for cands, gaps in self.executor.gather(tasks):
            for cand, hm in zip(cands, gaps):
                builder.ahead[(before.w, cand.w)] = (cand, hm)
                before = cand
        self.windows += 1
        self.prefetched += len(nxt)


def prefetcher():
    """A :class:`PassPrefetch` on the executor in use, or None when it is serial."""
    ex = current()
    if not ex.parallel:
        return None
    return PassPrefetch(ex, ex.workers)

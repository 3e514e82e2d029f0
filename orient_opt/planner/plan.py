"""The planned toolpath (:class:`Plan`) and its output files.

``plan.json`` (:meth:`Plan.to_dict`), ``toolpath.csv`` (:meth:`Plan.toolpath_csv`),
the G-code program (:meth:`Plan.program`, through :mod:`orient_opt.post`) and
``report.html`` (:mod:`orient_opt.report`), written together by :meth:`Plan.write`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._files import atomic_write, check_output_dir, write_output_set
from .._validate import jsonable as _jsonable

__all__ = ["Plan"]


@dataclass(frozen=True)
class Plan:
    """A planned five-axis toolpath and its verification.

    Attributes
    ----------
    job_name : str
    machine : Machine
    status : str
        ``"ok"`` or ``"infeasible"``.
    reasons : list of str
        Why the plan is infeasible (empty when ok).
    joints : (N, 5) float
        Machine joints X, Y, Z (mm), rotary1, rotary2 (rad), after densification.
    tip : (N, 3) float
        Tool tip in the machine's workpiece (rotary-table) frame, the part placed by
        the job's setup; ``machine.forward(joints)`` gives ``(tip, tool_axes)`` exactly.
    tool_axes : (N, 3) float
        Unit tool axes in the same frame.
    cc_points : (N, 3) float
        Cutter-contact points in the same frame (interpolated for densified poses).
    pass_index : (N,) int
    retract_before : (N,) bool
        True where the tool retracts and rapids before pose i.
    inserted : (N,) bool
        True for poses inserted by densification.
    block_times : (N-1,) float
        Seconds per block from the feed schedule.
    metrics : dict
        DESIGN.md §8 metrics of this plan.
    baselines : dict
        name -> metrics of the baselines (``normals``, ``moving-average``, ``uniform``).
    timings : dict
        Stage -> seconds, plus ``total``.
    warnings : list of str
        What the plan rests on that the user should know (e.g. a STEP part meshed
        without its solids united); shown in the report.
    """

    job_name: str
    machine: object
    tool: object
    status: str
    reasons: list
    joints: np.ndarray
    tip: np.ndarray
    tool_axes: np.ndarray
    cc_points: np.ndarray
    pass_index: np.ndarray
    retract_before: np.ndarray
    inserted: np.ndarray
    block_times: np.ndarray
    feed_mm_min: float
    metrics: dict
    baselines: dict
    timings: dict
    collision: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict)
    smoothing: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    dialect: str = "linuxcnc-joint"
    tool_number: int = 1
    part_mesh: object = None
    program_options: dict = field(default_factory=dict)
    #: name -> Poses of each baseline (table frame, with joints), for re-timing them with links
    baseline_poses: dict = field(default_factory=dict, repr=False, compare=False)

    # --- serialisation ---------------------------------------------------------------
    def to_dict(self) -> dict:
        """The ``plan.json`` content (DESIGN.md §8 key names)."""
        return {
            "job": self.job_name,
            "machine": getattr(self.machine, "name", str(self.machine)),
            "axis_names": list(self.machine.axis_names),
            "status": self.status,
            "reasons": list(self.reasons),
            "warnings": list(self.warnings),
            "timings_s": {k: round(float(v), 6) for k, v in self.timings.items()},
            "metrics": _jsonable(self.metrics),
            "baselines": _jsonable(self.baselines),
            "collision": _jsonable(self.collision),
            "smoothing": _jsonable(self.smoothing),
            "series": _jsonable(self.series),
        }

    def toolpath_csv(self) -> str:
        """One row a pose: pass, cc, tip, axis, joints (degrees for rotaries), feed."""
        return self._csv_header() + self._csv_rows(0, len(self.joints))

    def _csv_header(self) -> str:
        names = list(self.machine.axis_names)
        header = ["index", "pass", "inserted", "retract_before", "cc_x", "cc_y", "cc_z",
                  "tip_x", "tip_y", "tip_z", "axis_i", "axis_j", "axis_k",
                  *(f"{n}_mm" for n in names[:3]), *(f"{n}_deg" for n in names[3:]),
                  "block_time_s", "feed_mm_min"]
        return ",".join(header) + "\n"

    def _csv_rows(self, start: int, stop: int) -> str:
        """The lines of ``toolpath.csv`` of poses ``start..stop-1`` (consecutive ranges
        join into the whole body)."""
        n = len(self.joints)
        seg = np.linalg.norm(np.diff(self.tip, axis=0), axis=1)
        feeds = np.where(self.block_times > 0, seg / np.maximum(self.block_times, 1e-12) * 60, 0)
        n_rot = self.joints.shape[1] - 3
        cols = [np.arange(n), np.asarray(self.pass_index, int), np.asarray(self.inserted, int),
                np.asarray(self.retract_before, int), *np.asarray(self.cc_points, float).T,
                *np.asarray(self.tip, float).T, *np.asarray(self.tool_axes, float).T,
                *self.joints[:, :3].T, *np.degrees(self.joints[:, 3:]).T,
                np.r_[0.0, self.block_times], np.r_[0.0, feeds]]
        # one %-format per row: no field needs csv quoting, and a row is one C-level format
        row = ",".join(["%d"] * 4 + ["%.5f"] * 6 + ["%.7f"] * 3 + ["%.5f"] * (3 + n_rot)
                       + ["%.6f", "%.3f"]) + "\n"
        return "".join(row % r for r in zip(*(c[start:stop].tolist() for c in cols)))

    def program(self, dialect: str | None = None, allow_infeasible: bool = False) -> tuple[str, str]:
        """Render the G-code program; returns ``(text, extension)``.

        Raises
        ------
        PostError
            For an infeasible plan unless ``allow_infeasible`` (then the header says why).
        """
        from ..errors import PostError
        from ..post import ProgramData, get_dialect, write_program

        name = dialect or self.dialect
        d = get_dialect(name)
        if self.status != "ok" and not allow_infeasible:
            raise PostError(f"plan is {self.status} ({'; '.join(self.reasons)}); no G-code written. "
                            "Pass allow_infeasible=True (--allow-infeasible) to write it anyway.")
        warnings = [] if self.status == "ok" else [f"INFEASIBLE PLAN: {r}" for r in self.reasons]
        data = ProgramData(
            job_name=self.job_name, machine=self.machine,
            tool=_tool_description(self.tool), tool_number=self.tool_number,
            tool_length=float(getattr(self.tool, "gauge_length", 0.0)),
            joints=self.joints, tips=self.tip, tool_axes=self.tool_axes,
            block_times=self.block_times, feed_mm_min=self.feed_mm_min,
            passes=self.pass_index, retract_before=self.retract_before,
            header_metrics={k: v for k, v in self.metrics.items() if v is not None},
            warnings=warnings, **self.program_options)
        if name != self.dialect and "cycle_time_s" in data.header_metrics:
            # the metrics time the job's dialect; another dialect's controller differs
            import dataclasses
            from ..post.timing import program_timing
            hm = dict(data.header_metrics, cycle_time_s=program_timing(data, name).cycle_time_s)
            data = dataclasses.replace(data, header_metrics=hm)
        return write_program(data, name), d.extension

    def write(self, out_dir: str | Path, dialect: str | None = None, allow_infeasible: bool = False,
              report: bool = True, workers: int = 1) -> dict[str, Path]:
        """Write ``plan.json``, the G-code program, ``toolpath.csv`` and the report as one set.

        The arguments are checked and the program rendered before anything is
        written; the files are written into a staging folder and swapped in whole
        (:func:`orient_opt._files.write_output_set`), so ``out_dir`` holds the
        previous complete plan or this one, never a mix; ``plan.json`` records the
        size and SHA-256 of every other file. The G-code program is written only for a
        clean plan, or with ``allow_infeasible`` (its header then lists what is wrong).
        With ``workers`` > 1 (and at least ``PARALLEL_WRITE_POSES`` poses) a second
        process renders the program while this one encodes ``plan.json``, and both make
        ``toolpath.csv``'s rows in pieces (the same bytes). Returns name -> path of the
        files written.

        Raises
        ------
        OutputError
            ``out_dir`` is a file or cannot be created.
        PostError
            Unknown ``dialect``.
        """
        from ..parallel import timeline
        from ..post import get_dialect
        out = check_output_dir(out_dir)
        get_dialect(dialect or self.dialect)
        program_args = (dialect, allow_infeasible) if self.status == "ok" or allow_infeasible else None
        with _texts(self, workers, program_args) as texts:
            with timeline.span("write: plan data"):
                data = self.to_dict()
            program, csv, data_text = texts.results(data)   # the program rendered before writing

        @timeline.spanned("write: files")
        def write_files(folder: Path) -> dict[str, Path]:
            written = {"toolpath.csv": folder / "toolpath.csv"}
            atomic_write(folder / "toolpath.csv", csv)
            if program is not None:
                text, ext = program
                written["program"] = folder / f"program.{ext}"
                atomic_write(written["program"], text)
            if report:
                from ..report import write_plan_report
                written.update(write_plan_report(self, folder, data))   # report_data.npz, report.html
            return written

        with timeline.span("write: output set"):
            return write_output_set(out, write_files, data, manifest_text=data_text)


#: Poses from which :meth:`Plan.write` with ``workers`` > 1 makes its texts in two processes
#: (a small plan's are made in less time than a process starts).
PARALLEL_WRITE_POSES = 20_000
#: Rows of ``toolpath.csv`` per piece made by one task of :meth:`Plan.write` with two processes.
CSV_PIECE_ROWS = 20_000


class _Here:
    """The serial path's texts: the program and ``toolpath.csv`` made in this process;
    ``plan.json`` encoded by the writer of the output set."""

    def __init__(self, plan, program_args):
        self._plan, self._program_args = plan, program_args

    def results(self, data) -> tuple:
        from ..parallel import timeline
        program = None
        if self._program_args is not None:
            dialect, allow_infeasible = self._program_args
            with timeline.span("write: program"):
                program = self._plan.program(dialect, allow_infeasible=allow_infeasible)
        with timeline.span("write: toolpath.csv"):
            return program, self._plan.toolpath_csv(), None


class _Beside:
    """The texts made by the tasks of a local pool of two: the program first (the pool
    process takes it), then ``toolpath.csv`` in pieces of :data:`CSV_PIECE_ROWS` rows;
    this process encodes ``plan.json`` (without its record of the files), then makes
    the pieces no process has started, from the last."""

    def __init__(self, executor, header: str, program, pieces):
        self._executor, self._header, self._program, self._pieces = executor, header, program, pieces

    def results(self, data) -> tuple:
        from .._json import dumps_indented
        from ..parallel import timeline
        with timeline.span("write: plan.json"):
            data_text = dumps_indented(data, indent=1)
        with timeline.span("write: program, toolpath.csv"):
            tasks = ([] if self._program is None else [self._program]) + self._pieces
            out = self._executor.gather(tasks)
        program = None if self._program is None else out[0]
        return program, self._header + "".join(out[len(out) - len(self._pieces):]), data_text


def _program_task(plan, item) -> tuple[str, str]:
    dialect, allow_infeasible = item
    return plan.program(dialect, allow_infeasible=allow_infeasible)


def _csv_task(plan, item) -> str:
    start, stop = item
    return plan._csv_rows(start, stop)


def _same(plan):
    return plan


@contextlib.contextmanager
def _texts(plan, workers: int, program_args):
    """``.results(plan_data)`` -> the program (``(text, extension)`` or None when
    ``program_args`` is None), the ``toolpath.csv`` text and the ``plan.json`` text (or
    None): made with a process of a local pool of two (started on entering), or in
    this process when asked for (one worker, a small plan, or inside a pool worker,
    which may start no processes)."""
    import multiprocessing as mp
    if int(workers) < 2 or len(plan.joints) < PARALLEL_WRITE_POSES or mp.current_process().daemon:
        yield _Here(plan, program_args)
        return
    from .. import parallel
    with parallel.ProcessExecutor(2) as ex, parallel.use(ex):
        # a forked process inherits the plan (nothing pickled); a spawned one gets it once
        handle = parallel.share(plan, _same, plan)
        program = (None if program_args is None
                   else ex.submit(_program_task, program_args, shared=handle, label="program"))
        n = len(plan.joints)
        cuts = list(range(0, n, CSV_PIECE_ROWS)) + [n]
        pieces = [ex.submit(_csv_task, (a, b), shared=handle, label=f"toolpath.csv rows {a}-{b}")
                  for a, b in zip(cuts, cuts[1:])]
        yield _Beside(ex, plan._csv_header(), program, pieces)


def _tool_description(tool) -> str:
    c = getattr(tool, "cutter", None)
    if c is None:
        return str(tool)
    kind = type(c).__name__
    r = getattr(c, "radius", 0.0)
    extra = f" r{getattr(c, 'corner_radius'):g}" if hasattr(c, "corner_radius") else ""
    return f"{kind} D{2 * r:g}{extra} gauge {getattr(tool, 'gauge_length', 0):g} mm"

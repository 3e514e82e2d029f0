"""The ``orient-opt`` command line (also ``python -m orient_opt``).

Exit codes: 0 a clean plan (or a successful command), 1 the plan is infeasible
(collisions or limit violations remain; no G-code is written unless
``--allow-infeasible``), 2 bad input (one line on stderr, no traceback, nothing
written), 3 an internal error (a bug; one line), 130 interrupted (Ctrl-C; one line).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import warnings
from pathlib import Path

from .errors import OrientOptError

EXIT_OK, EXIT_INFEASIBLE, EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2, like every bad input); ``-h`` shows the usage."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"orient-opt: error: {self.prog.removeprefix('orient-opt ')}: {message}\n"
                  if self.prog != "orient-opt" else f"orient-opt: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="orient-opt", description="Five-axis tool-orientation planner")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    pl = sub.add_parser("plan", help="plan a job and write plan.json, G-code, toolpath.csv, report.html")
    pl.add_argument("job", nargs="?", help="job file (TOML); default: the bundled demo job")
    pl.add_argument("--out", default="out", help="output folder (default: ./out)")
    pl.add_argument("--dialect", help="G-code dialect (overrides the job's output.dialect)")
    pl.add_argument("--allow-infeasible", action="store_true",
                    help="write G-code even when collisions or limit violations remain "
                         "(the program header then lists them)")
    pl.add_argument("--max-cc-points", type=_positive_int, metavar="N",
                    help="refuse a toolpath estimated above N CC points (overrides the job's "
                         "toolpath.max_cc_points; default 2000000)")
    pl.add_argument("--no-report", action="store_true", help="skip report.html")
    pl.add_argument("--quiet", action="store_true", help="no progress output")
    _parallel_args(pl)
    _cache_arg(pl)

    bt = sub.add_parser("batch", help="plan many jobs, each into its own folder, with one summary table "
                                      "(exit 1 when a job fails or is infeasible)")
    bt.add_argument("jobs", nargs="+", metavar="JOB", help="job files (TOML)")
    bt.add_argument("--out", required=True, help="output folder: DIR/<job>/, DIR/summary.json, DIR/summary.md")
    bt.add_argument("--dialect", help="G-code dialect (overrides each job's output.dialect)")
    bt.add_argument("--allow-infeasible", action="store_true", help="write G-code of infeasible plans too")
    bt.add_argument("--no-report", action="store_true", help="skip report.html")
    _parallel_args(bt, what="jobs planned at once")
    _cache_arg(bt)

    rq = sub.add_parser("replan", help="re-optimise an existing five-axis program (APT CL or G-code) "
                                       "for a machine and write the same outputs as plan")
    rq.add_argument("program", help="APT CL file (.cl .cls .apt ...) or G-code program")
    rq.add_argument("--machine", required=True, help="machine preset (orient-opt machines)")
    rq.add_argument("--part", help="part mesh (STL/OBJ/PLY or STEP) to check collisions against; "
                                   "without one no collision check is possible")
    rq.add_argument("--tool", help="key=value,... of a [tool] table (type=ball,diameter=6,gauge_length=60) "
                                   "or a TOML file with a [tool] table; default: the program's cutter")
    rq.add_argument("--feed", type=float, metavar="MM_MIN",
                    help="tip feed; default: the program's own feeds cap the new ones")
    rq.add_argument("--form", choices=("auto", "tcp", "joint"), default="auto",
                    help="G-code form: X Y Z are tips (tcp) or machine joints (joint)")
    rq.add_argument("--lines", type=int, nargs=2, metavar=("FIRST", "LAST"),
                    help="use only this contiguous part of the program")
    rq.add_argument("--max-deviation", type=float, metavar="DEG",
                    help="cone the new tool axes may leave the program's by (default 3)")
    rq.add_argument("--gouge-tol", type=float, metavar="MM",
                    help="cutter overlap with the part mesh allowed away from the contact (default 0.02; add "
                         "the mesh's own tessellation error)")
    rq.add_argument("--out", required=True, help="output folder")
    rq.add_argument("--dialect", help="G-code dialect of the output (default linuxcnc-joint)")
    rq.add_argument("--allow-infeasible", action="store_true",
                    help="write G-code even when collisions or limit violations remain")
    rq.add_argument("--no-report", action="store_true", help="skip report.html")
    rq.add_argument("--quiet", action="store_true", help="no progress output")
    _parallel_args(rq)
    _cache_arg(rq)

    ck = sub.add_parser("check", help="validate a job file without planning")
    ck.add_argument("job")

    rp = sub.add_parser("report", help="regenerate report.html from a plan folder's saved report data")
    rp.add_argument("dir")
    rp.add_argument("--out", default=None, help="write here instead of DIR/report.html")

    bn = sub.add_parser("bench", help="plan every job of the bundled problem suite and write the results "
                                      "(exit 1 when a plan is infeasible)")
    bn.add_argument("--quick", action="store_true", help="reduced sizes (the test run's)")
    bn.add_argument("--only", nargs="+", metavar="CASE", help="only these cases (job names)")
    bn.add_argument("--out", default="bench-results", help="results folder (default: ./bench-results)")
    bn.add_argument("--no-plots", action="store_true", help="skip the per-case plots")
    _cache_arg(bn)

    sub.add_parser("machines", help="list the bundled machine presets")
    sub.add_parser("dialects", help="list the G-code dialects")
    return p


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1; received {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1; received {text!r}")
    return n


def _cmd_replan(args) -> int:
    from ._files import check_output_dir, verify_plan_member
    from .operations import parse_tool_option, replan_job

    out = check_output_dir(args.out, "--out")         # every argument checked before any work
    verify_plan_member(args.program)                  # a plan folder's program only if the set agrees
    tool = parse_tool_option(args.tool) if args.tool else None
    job = replan_job(args.program, machine=args.machine, part=args.part, tool=tool, feed=args.feed,
                     form=args.form, lines=args.lines, max_deviation_deg=args.max_deviation,
                     dialect=args.dialect, gouge_tol=args.gouge_tol)
    return _plan_and_write(job, out, args)


def _parallel_args(p, what: str = "processes for the per-pass and per-pose work") -> None:
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help=f"{what} (default: $ORIENT_OPT_WORKERS, else the machine's cores; 1: serial)")
    p.add_argument("--cluster", metavar="ADDRESS",
                   help="run on a Dask cluster instead, e.g. tcp://host:8786 (extra 'cluster')")


def _cache_arg(p) -> None:
    p.add_argument("--no-cache", action="store_true",
                   help="neither read nor write the on-disk cache of STEP reads (same as ORIENT_OPT_CACHE=0)")


def _cmd_plan(args) -> int:
    from ._files import check_output_dir
    from .job import load_job

    out = check_output_dir(args.out, "--out")         # every argument checked before any work
    job = load_job(args.job)
    if args.max_cc_points is not None:
        job = job.with_values(toolpath={"max_cc_points": args.max_cc_points})
    return _plan_and_write(job, out, args)


def _plan_and_write(job, out, args) -> int:
    from .planner import plan

    job.preflight(args.dialect)
    result = plan(job, progress=not args.quiet, workers=args.workers, cluster=args.cluster)
    from .collision.cache import clear_checkers
    clear_checkers()                                  # one plan per command: its checker freed before writing
    _Interrupts.check()                               # nothing written after a swallowed Ctrl-C
    from .parallel import resolve_workers
    result.write(out, dialect=args.dialect, allow_infeasible=args.allow_infeasible,
                 report=not args.no_report, workers=1 if args.cluster else resolve_workers(args.workers))
    if not args.quiet:
        m = result.metrics
        print(f"{job.name}: status={result.status} poses={len(result.joints)} "
              f"collisions={m.get('collisions')} limit_violations={m.get('limit_violations')} "
              f"cycle_time_s={m.get('cycle_time_s')} -> {args.out}")
    if result.status != "ok":
        reasons = "; ".join(result.reasons) or "see plan.json"
        tail = ("" if args.allow_infeasible else " (no G-code written; --allow-infeasible to force)")
        print(f"orient-opt: plan infeasible: {reasons}{tail}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return EXIT_OK


def _cmd_check(args) -> int:
    from .job import load_job

    job = load_job(args.job)
    job.preflight()
    more = f", {len(job.operations())} operations" if len(job.operations()) > 1 else ""
    print(f"{job.path}: ok ({job.name}{more})")
    return EXIT_OK


def _cmd_report(args) -> int:
    from ._files import verify_output_set
    from .report import regenerate

    d = Path(args.dir)
    if (d / "plan.json").is_file():       # the files it reads must belong to that plan
        verify_output_set(d, complete=False, unlisted_ok=("report.html",))
    print(regenerate(d, args.out))
    return EXIT_OK


def _cmd_bench(args) -> int:
    from .errors import InputError
    from .suite import bench, load_suite

    names = [Path(c["job"]).stem for c in load_suite()]
    unknown = sorted(set(args.only or ()) - set(names))
    if unknown:
        raise InputError(f"bench --only: unknown case(s) {', '.join(unknown)}; the suite has {', '.join(names)}")
    payload = bench(Path(args.out), quick=args.quick, only=args.only, plots=not args.no_plots)
    bad = [r["case"] for r in payload["records"] if r["status"] != "ok"]
    if bad:
        print(f"orient-opt: bench: infeasible plans: {', '.join(bad)}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return EXIT_OK


def _cmd_batch(args) -> int:
    from .parallel.batch import batch

    res = batch(args.jobs, Path(args.out), workers=args.workers, cluster=args.cluster, dialect=args.dialect,
                allow_infeasible=args.allow_infeasible, report=not args.no_report)
    for r in res.records:
        if r["status"] != "ok":
            print(f"orient-opt: batch: {r['source']}: {r['status']}: {r['reason']}", file=sys.stderr)
    c = res.counts()
    print(f"{len(res.records)} jobs: {c['ok']} ok, {c['infeasible']} infeasible, {c['error']} failed "
          f"-> {Path(args.out) / 'summary.md'}")
    return EXIT_OK if res.ok else EXIT_INFEASIBLE


def _cmd_machines(args) -> int:
    from .kinematics import list_presets, load_machine

    for name in list_presets():
        m = load_machine(name)
        print(f"{name:24s} {m.kind:24s} {''.join(m.axis_names)}")
    return EXIT_OK


def _cmd_dialects(args) -> int:
    from .post import DIALECTS

    for name, d in DIALECTS.items():
        print(f"{name:18s} .{d.extension:5s} {d.description}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit code (module docstring)."""
    with _Interrupts() as interrupts:
        try:
            args = _parser().parse_args(argv)
        except KeyboardInterrupt:
            args = None
        if args is None or interrupts.seen:
            print("orient-opt: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        rc, message, caught = _run_command(args)
        if interrupts.seen:
            # whatever happened after a Ctrl-C (a library that swallowed the interrupt
            # and failed later) is not the command's outcome
            print("orient-opt: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
    if message:
        print(message, file=sys.stderr)
        return rc
    seen = set()
    for w in caught:
        text = f"orient-opt: warning: {_one_line(w.message)}"
        if text not in seen:
            seen.add(text)
            print(text, file=sys.stderr)
    return rc


def run() -> None:
    """The console script and ``python -m orient_opt``: :func:`main`, then exit.

    An interrupted run ends with ``os._exit(130)``: CPython otherwise re-sends itself
    SIGINT at exit when a KeyboardInterrupt passed through C code on its way to
    :func:`main` (exit status -2 instead of 130).
    """
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if rc == EXIT_INTERRUPTED:
        os._exit(rc)
    sys.exit(rc)


class _Interrupts:
    """SIGINT raises KeyboardInterrupt as usual and is also remembered: some libraries
    import optional modules under ``except BaseException`` and so swallow it."""

    _active = None

    def __init__(self):
        self.seen = False
        self._old = None

    @classmethod
    def check(cls) -> None:
        """Raise KeyboardInterrupt if a SIGINT arrived (and was perhaps swallowed)."""
        if cls._active is not None and cls._active.seen:
            raise KeyboardInterrupt

    def _handler(self, signum, frame):
        self.seen = True
        raise KeyboardInterrupt

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:          # not the main thread: leave signals alone
            self._old = None
        _Interrupts._active = self
        return self

    def __exit__(self, *exc):
        _Interrupts._active = None
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _run_command(args):
    """``(exit code, error line or "", warnings)`` of one command."""
    handler = {"plan": _cmd_plan, "replan": _cmd_replan, "batch": _cmd_batch, "check": _cmd_check, "report": _cmd_report, "bench": _cmd_bench,
               "machines": _cmd_machines, "dialects": _cmd_dialects}[args.command]
    # warnings are shown once the command has ended (not on a bad-input exit, which is one line)
    with warnings.catch_warnings(record=True) as caught, _cache_off(getattr(args, "no_cache", False)):
        warnings.simplefilter("default")
        try:
            return handler(args), "", caught
        except OrientOptError as exc:
            return EXIT_INPUT, f"orient-opt: error: {type(exc).__name__}: {_one_line(exc)}", caught
        except KeyboardInterrupt:
            return EXIT_INTERRUPTED, "orient-opt: interrupted", caught
        except Exception as exc:
            if os.environ.get("ORIENT_OPT_TRACEBACK"):
                raise
            return EXIT_INTERNAL, (f"orient-opt: internal error: {type(exc).__name__}: {_one_line(exc)} "
                                   "(a bug: please report it with the job file; ORIENT_OPT_TRACEBACK=1 "
                                   "shows the traceback)"), caught


@contextlib.contextmanager
def _cache_off(off: bool):
    """``--no-cache``: ``ORIENT_OPT_CACHE=0`` for the command (and the workers it starts)."""
    if not off:
        yield
        return
    old = os.environ.get("ORIENT_OPT_CACHE")
    os.environ["ORIENT_OPT_CACHE"] = "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ORIENT_OPT_CACHE", None)
        else:
            os.environ["ORIENT_OPT_CACHE"] = old


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    run()

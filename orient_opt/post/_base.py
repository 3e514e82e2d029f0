"""Number formatting, header text and the dialect base class shared by the posts."""

from __future__ import annotations

import dataclasses
import math
import re
import textwrap
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import program as pg
from ..errors import UnsupportedMachineError
from .program import COOLANTS, SPINDLE_DIRECTIONS, ProgramData, build_motion, verify_consistency

#: Decimals written: linear positions (mm), rotary angles (deg), unit-vector components.
MM_DECIMALS = 4
DEG_DECIMALS = 4
VEC_DECIMALS = 6
#: Comment text is wrapped to this width (every control accepts it).
COMMENT_WIDTH = 72


def fmt(value: float, decimals: int) -> str:
    """Fixed-point text with a decimal point, no exponent and no negative zero.

    ``fmt(-0.00001, 4) == "0.0000"``; ``fmt(12, 3) == "12.000"``.  Fanuc reads a
    number without a decimal point in least input increments, so one is always written.
    """
    v = round(float(value), decimals) + 0.0    # + 0.0 turns -0.0 into 0.0
    return f"{v:.{decimals}f}"


def fmt_signed(value: float, decimals: int) -> str:
    """As :func:`fmt` with an explicit sign (Heidenhain style: ``+1.5000``, ``-0.2500``)."""
    s = fmt(value, decimals)
    return s if s.startswith("-") else "+" + s


def fmt_sig(value: float, significant: int = 9, min_decimals: int = 4) -> str:
    """Fixed-point text carrying at least ``significant`` significant digits (no exponent).

    Used for inverse-time feed words, which span many decades (a 5 ms block is
    F12000, a 10 min block F0.1) and must give the block time back to ~1e-8.
    """
    v = float(value)
    mag = math.floor(math.log10(abs(v))) if v != 0 else 0
    decimals = max(min_decimals, significant - 1 - mag)
    return fmt(v, decimals)


def _exact_by_percent(values: np.ndarray, decimals) -> np.ndarray:
    """Where C-level ``%.Nf`` text equals :func:`fmt`'s: finite values, but for the
    negative ones that round to zero (``fmt`` writes no negative zero).

    ``round(x, N)`` is the double nearest the decimal ``D`` that ``x`` rounds to (both
    round the exact binary value half to even); ``x`` itself lies within half a unit
    of ``D``, so that nearest double does too and formats back to ``D`` (at a tie, to
    the even ``D`` again): ``fmt(x)`` is ``%.Nf`` of ``x`` itself.
    """
    unit = 10.0 ** -np.asarray(decimals, float)
    with np.errstate(invalid="ignore"):
        neg_zero = np.signbit(values) & (values > -unit)
    return np.isfinite(values) & ~neg_zero


def format_rows(values, words, signed: bool = False) -> list[str]:
    """``" ".join(prefix + fmt(v, decimals))`` of every row of ``values`` at once.

    Parameters
    ----------
    values : (N, K) float
    words : sequence of K ``(prefix, decimals)``
        The letter (or ``"A3="``) and decimals of each column.
    signed : bool
        :func:`fmt_signed` instead of :func:`fmt` (an explicit ``+``).

    Returns
    -------
    list of N str
        Equal to the per-value :func:`fmt` text: a row is one C-level ``%``-format,
        and the rows holding a value :func:`_exact_by_percent` cannot vouch for
        (a negative zero, a non-finite value) are written value by value with :func:`fmt`.
    """
    a = np.asarray(values, float).reshape(-1, len(words))
    sign = "+" if signed else ""
    row = " ".join(f"{p.replace('%', '%%')}%{sign}.{d}f" for p, d in words)
    out = [row % tuple(r) for r in a.tolist()]
    bad = np.flatnonzero(~_exact_by_percent(a, [d for _, d in words]).all(axis=1))
    one = fmt_signed if signed else fmt
    for i in bad.tolist():
        out[i] = " ".join(p + one(v, d) for (p, d), v in zip(words, a[i].tolist()))
    return out


def format_sig_values(values, significant: int = 9, min_decimals: int = 4) -> list[str]:
    """:func:`fmt_sig` of every value of a 1-D array, each a C-level ``%.*f`` (a
    non-finite value raises as :func:`fmt_sig` does)."""
    v = np.asarray(values, float).ravel()
    out = [None] * len(v)
    vals = v.tolist()
    floor, log10 = math.floor, math.log10
    dec = [max(min_decimals, significant - 1 - (floor(log10(abs(x))) if x != 0 else 0))
           if x - x == 0 else min_decimals for x in vals]
    ok = _exact_by_percent(v, dec)
    for i, (x, d, good) in enumerate(zip(vals, dec, ok.tolist())):
        out[i] = "%.*f" % (d, x) if good else fmt_sig(x, significant, min_decimals)
    return out


def format_metric(value) -> str:
    """Text of one header metric value (floats to 6 significant digits)."""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value)).lower()
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    if value is None:
        return "n/a"
    text = str(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 60 else text[:57] + "..."


def _flatten(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.extend(_flatten(v, key + "."))
        else:
            out.append((key, v))
    return out


def header_text(program: ProgramData, dialect) -> list[str]:
    """The header as plain text lines (the dialect turns each into a comment).

    Warnings come first, in a banner, so that nobody reads past them; then the
    job, machine, tool, pass structure, the plan's verified metrics and the
    dialect's assumptions.
    """
    from .. import __version__

    p = program
    lines: list[str] = []
    if p.warnings:
        bar = "!" * 60
        lines += [bar, f"!!! WARNING: {len(p.warnings)} PROBLEM(S) WITH THIS PLAN - READ BEFORE RUNNING"]
        for w in p.warnings:
            wrapped = textwrap.wrap(w, COMMENT_WIDTH - 16) or [""]
            lines.append(f"!!! WARNING: {wrapped[0]}")
            lines += [f"!!!          {t}" for t in wrapped[1:]]
        lines.append(bar)
    axes = " ".join(p.machine.axis_names)
    n_retracts = int(np.count_nonzero(p.retract_before[1:]))
    lines += [
        f"orient_opt {__version__} post {dialect.name} (.{dialect.extension})",
        f"job: {p.job_name}",
        f"machine: {p.machine.name} (axes {axes})",
        f"tool: T{p.tool_number} {p.tool}",
        f"tool gauge length: {fmt(p.tool_length, 3)} mm; kinematics tool length "
        f"{fmt(getattr(p.machine, 'tool_length', 0.0), 3)} mm",
        f"poses: {p.n_poses} in {len(np.unique(p.passes))} passes, {n_retracts} retracts",
        f"feed: {fmt(p.feed_mm_min, 1)} mm/min; retract {fmt(p.retract, 3)} mm along the tool axis; "
        f"safe Z {fmt(p.safe_z, 3)} mm (machine)",
    ]
    if p.start_joints is not None:
        q = np.r_[p.start_joints[:3], np.degrees(p.start_joints[3:])]
        where = " ".join(f"{a}{fmt(v, 3)}" for a, v in zip(p.machine.axis_names, q))
        lines.append(f"start: THE MACHINE MUST STAND AT {where} (machine joints) AT CYCLE START: "
                     "the first move is one rapid from there to the first approach point")
    if p.spindle_rpm is not None:
        lines.append(f"spindle: {fmt(p.spindle_rpm, 0)} rpm {p.spindle_direction.upper()} "
                     f"(M{SPINDLE_DIRECTIONS[p.spindle_direction]}), {fmt(p.spin_up_s, 1)} s spin-up")
    else:
        lines.append("spindle: NOT PROGRAMMED (no speed given): start it by hand")
    lines += [f"coolant: {p.coolant}",
              f"plunge feed {fmt(p.plunge_mm_min, 1)} mm/min along the tool axis",
              f"controller contour tolerance {fmt(p.blend_tol, 4)} mm"]
    lines += dialect.notes(p)
    lines.append("verified metrics:")
    metrics = _flatten(p.header_metrics)
    lines += [f"  {k} = {format_metric(v)}" for k, v in metrics] or ["  (none given)"]
    lines.append("assumptions:")
    for a in dialect.assumptions:
        wrapped = textwrap.wrap(a, COMMENT_WIDTH - 4) or [""]
        lines.append(f"  {wrapped[0]}")
        lines += [f"    {t}" for t in wrapped[1:]]
    out = []
    for line in lines:     # wrap anything still too long (job names, tool text)
        out += textwrap.wrap(line, COMMENT_WIDTH, subsequent_indent="    ") \
            if len(line) > COMMENT_WIDTH else [line]
    return out


_ACTIVE_COMMENT = re.compile(r"^\s*(msg|debug|print|log\w*|probe\w*|py|abort)\s*,", re.IGNORECASE)


def paren_comment(text: str) -> str:
    """``(text)`` for controls with parenthesis comments (LinuxCNC, Fanuc).

    Parentheses inside become brackets (no nesting is allowed), non-ASCII becomes
    ``?``, and text that LinuxCNC would treat as an active comment (``MSG,``,
    ``DEBUG,``, ``PRINT,``, ``LOG...,``, ``PROBE...,``, ``py,``, ``abort,``) is defused.
    ``%`` (end of tape on Fanuc) becomes ``pct``.
    """
    t = text.replace("(", "[").replace(")", "]").replace("%", " pct")
    t = t.encode("ascii", "replace").decode("ascii")
    if _ACTIVE_COMMENT.match(t):
        t = "_" + t
    return f"({t})"


def semicolon_comment(text: str) -> str:
    """``; text`` for controls with end-of-line comments (Siemens, Heidenhain)."""
    return "; " + text.encode("ascii", "replace").decode("ascii")


class Move(NamedTuple):
    """One move of the shared motion sequence, as the dialect hooks see it."""

    kind: int
    joints: np.ndarray      # (5,) machine joints at the end (rotaries in rad; NaN: not commanded)
    tip: np.ndarray         # (3,) tool tip at the end, workpiece coordinates (NaN for lifts)
    axis: np.ndarray        # (3,) unit tool axis at the end
    time_s: float           # duration of feed moves (NaN for rapids)
    index: int              # position in the motion sequence
    pose: int = -1          # the plan's pose the move ends on (-1: an auxiliary point)


@dataclass
class RenderState:
    """What a dialect's hooks share while one program is written.

    ``modal`` is the dialect's own modal memory (e.g. whether inverse-time feed or
    tool centre point control is on); it starts empty for every program.
    """

    program: ProgramData
    letters: tuple
    modal: dict = field(default_factory=dict)
    #: The whole move sequence (:func:`~orient_opt.post.program.build_motion`).
    motion: object = None
    _rows: dict = field(default_factory=dict, repr=False)

    def rows(self, name: str, make) -> list:
        """``make(motion)`` -- e.g. every move's coordinate words, formatted at once --
        computed on first use and kept for the rest of this program; index it with
        ``Move.index``."""
        if name not in self._rows:
            self._rows[name] = make(self.motion)
        return self._rows[name]


class Dialect:
    """Base of the G-code posts, a template method: ``render(program) -> str``.

    :meth:`render` walks the shared motion sequence
    (:func:`~orient_opt.post.program.build_motion`) and asks the dialect's hooks for
    the lines of each part of the program, in this order::

        begin                     program start (%, O-number, BEGIN PGM)
        header comments           job, machine, tool, budget, metrics, assumptions
        safe_start                units, plane, absolute, cancel compensations, work offset
        warnings                  operator messages and a stop (only with warnings)
        tool_change
        START_LIFT   -> joint_mode, lift         clearance plane in machine coordinates
        START_ROTATE -> rotate, spindle_start, contour_mode
        ABOVE        -> above (default: tcp_on, rapid)
        START_AT     -> start_at (default: joint_mode, spindle_start, contour_mode, tcp_on)
        APPROACH / RETRACT -> rapid
        PLUNGE       -> plunge                   along the tool axis at the plunge feed
        CUT          -> cut
        END_LIFT     -> tcp_off, lift, spindle_stop
        end                       contour mode off, program end
        finish(lines)             whole-program rewrite (block numbers)

    A dialect sets ``name``, ``extension`` (no dot), ``description``, ``assumptions``
    (header lines), ``families`` (the machine families it can drive, None: every
    family) and implements the hooks it needs; each hook returns a list of lines.
    """

    name: str = ""
    extension: str = ""
    description: str = ""
    assumptions: tuple[str, ...] = ()
    #: Machine families (``Machine.family``) this dialect can drive; None: all.
    families: tuple[str, ...] | None = None
    #: The controller's kinematics mode the program runs in ("joint" or "tcp").
    mode: str = "tcp"
    #: The model of the controller's motion (:mod:`orient_opt.post.timing`).
    controller: str = "look-ahead"

    # --- the template -----------------------------------------------------------------
    def render(self, program: ProgramData, verify: bool = True) -> str:
        """The whole program text (ends with a newline).

        Parameters
        ----------
        program : ProgramData
        verify : bool
            First check that the joints and the tips/axes describe the same poses
            (:func:`~orient_opt.post.program.verify_consistency`).

        Raises
        ------
        UnsupportedMachineError
            When the machine's family is not one this dialect can drive.
        PostError
            When the joints and the tips disagree (``verify``).
        """
        self.check_machine(program.machine)
        self.check(program)
        if verify:
            verify_consistency(program)
        program = self.prepare(program)
        motion = build_motion(program)
        st = RenderState(program=program, letters=tuple(program.machine.axis_names), motion=motion)
        out = list(self.begin(st))
        out += [self.comment(t) for t in header_text(program, self)]
        out += self.safe_start(st)
        if program.warnings:
            out += self.warnings(st)
        out += self.tool_change(st)
        # the next tool's number, length and machine; the pose arrays stay the whole program's
        next_tools = [dataclasses.replace(program, tool_number=c.tool_number, tool=c.tool,
                                          tool_length=c.tool_length, machine=c.machine, tool_changes=())
                      for c in program.tool_changes]
        kinds, times, poses = (np.asarray(a).tolist() for a in (motion.kind, motion.time_s, motion.pose))
        for i, (k, j, tip, ax, t, pose) in enumerate(zip(kinds, motion.joints, motion.tips,
                                                         motion.axes, times, poses)):
            mv = Move(int(k), j, tip, ax, float(t), i, int(pose))
            if k == pg.CUT:
                out += self.cut(st, mv)
            elif k == pg.START_LIFT:
                out += self.joint_mode(st) + self.lift(st, mv)
            elif k == pg.START_ROTATE:
                out += self.rotate(st, mv) + self.spindle_start(st) + self.contour_mode(st)
            elif k == pg.ABOVE:
                out += self.above(st, mv)
            elif k == pg.START_AT:
                out += self.start_at(st)
            elif k == pg.PLUNGE:
                out += self.plunge(st, mv)
            elif k == pg.END_LIFT:
                out += self.tcp_off(st) + self.lift(st, mv) + self.spindle_stop(st)
            elif k == pg.TOOL_CHANGE:
                st.program = next_tools.pop(0)
                out += self.tool_change(st)
            else:
                out += self.rapid(st, mv)
        out += self.end(st)
        return "\n".join(self.finish(st, out)) + "\n"

    def supports(self, machine) -> bool:
        """Whether this dialect can drive ``machine`` (its family is in ``families``)."""
        return self.families is None or getattr(machine, "family", None) in self.families

    def check_machine(self, machine) -> None:
        """Refuse a machine family the dialect cannot drive (UnsupportedMachineError)."""
        if not self.supports(machine):
            fam = getattr(machine, "family", None) or type(machine).__name__
            raise UnsupportedMachineError(
                f"dialect {self.name!r} cannot drive machine {getattr(machine, 'name', '?')!r} of "
                f"family {fam!r}; it supports {', '.join(self.families)}. Choose another dialect "
                f"(orient-opt dialects) or machine preset")

    def check(self, program: ProgramData) -> None:
        """Dialect-specific checks of the program before anything is written."""

    def prepare(self, program: ProgramData) -> ProgramData:
        """The program as this dialect writes it (e.g. block times the controller needs)."""
        return program

    def exact_stops(self, program: ProgramData) -> np.ndarray:
        """(N,) bool: poses the program stops at exactly (the feed move ending on the pose
        is not blended with the next one); none by default."""
        return np.zeros(program.n_poses, bool)

    #: Header notes of a tool-centre-point control (``notes``): its kinematics, where
    #: the work offset must be, and the register holding the tool length
    #: (``{n}``: the tool number).
    kinematics_note: str = ""
    work_offset_note: str = ("G54 must hold the table frame (rotary table centre); the plan's "
                             "setup is in X Y Z")
    tool_length_note: str = "H{n}"

    def notes(self, program: ProgramData) -> list[str]:
        """Header lines on the kinematics mode, the work offset and the tool length."""
        reg = self.tool_length_note.format(n=program.tool_number)
        return [f"kinematics: {self.kinematics_note}", f"work offsets: {self.work_offset_note}",
                f"tool length: {reg} must hold the gauge length {fmt(program.tool_length, 3)} mm"]

    # --- hooks (defaults write nothing) ---------------------------------------------------
    def comment(self, text: str) -> str:
        return paren_comment(text)

    def begin(self, st: RenderState) -> list[str]:
        return []

    def safe_start(self, st: RenderState) -> list[str]:
        return []

    def warnings(self, st: RenderState) -> list[str]:
        return []

    def tool_change(self, st: RenderState) -> list[str]:
        return [f"T{st.program.tool_number} {self.m_word(6)}"]

    def joint_mode(self, st: RenderState) -> list[str]:
        """Select joint-space kinematics before the machine-coordinate lift."""
        return []

    def lift(self, st: RenderState, mv: Move) -> list[str]:
        return []

    def contour_mode(self, st: RenderState) -> list[str]:
        """Continuous-path mode with the program's blend tolerance."""
        return []

    def tcp_on(self, st: RenderState) -> list[str]:
        return []

    def above(self, st: RenderState, mv: Move) -> list[str]:
        """Tool centre point control on, then the rapid above the first approach point."""
        return self.tcp_on(st) + self.rapid(st, mv)

    def start_at(self, st: RenderState) -> list[str]:
        """The start where the machine stands (``ProgramData.start_joints``): its
        kinematics mode, spindle, contour mode and tool centre point control; the next
        move is the rapid to the first approach point."""
        return self.joint_mode(st) + self.spindle_start(st) + self.contour_mode(st) + self.tcp_on(st)

    def tcp_off(self, st: RenderState) -> list[str]:
        return []

    def end(self, st: RenderState) -> list[str]:
        return []

    def finish(self, st: RenderState, lines: list[str]) -> list[str]:
        return lines

    # --- shared spelling (ISO style; Heidenhain overrides) ---------------------------------
    #: How an M code is written (Fanuc pads it: ``M03``).
    m_format: str = "M{}"

    def m_word(self, code: int) -> str:
        return self.m_format.format(code)

    def spindle_words(self, program: ProgramData) -> tuple[str, str, str | None]:
        """``("S12000", "M3", "M8")``: speed, direction and coolant words."""
        s = f"S{fmt(program.spindle_rpm, 0).rstrip('.')}" if program.spindle_rpm is not None else ""
        m = self.m_word(SPINDLE_DIRECTIONS[program.spindle_direction])
        c = COOLANTS[program.coolant]
        return s, m, (self.m_word(c) if c is not None else None)

    def dwell(self, seconds: float) -> str:
        """The dwell block of ``seconds``."""
        raise NotImplementedError

    def motion_words(self, st: RenderState, mv: Move) -> str:
        """The coordinate words of a move (``X.. Y.. Z.. A.. C..`` or a tool vector)."""
        raise NotImplementedError

    def rotate(self, st: RenderState, mv: Move) -> list[str]:
        """Rapid of the rotaries alone to the first pose (``G0 A.. C..``)."""
        return [f"G0 {st.letters[3]}{fmt(np.degrees(mv.joints[3]), DEG_DECIMALS)} "
                f"{st.letters[4]}{fmt(np.degrees(mv.joints[4]), DEG_DECIMALS)}"]

    def spindle_start(self, st: RenderState) -> list[str]:
        """``S.. M3``, the coolant and the spin-up dwell (nothing without a speed)."""
        p = st.program
        if p.spindle_rpm is None:
            return []
        s, m, c = self.spindle_words(p)
        return [f"{s} {m}"] + ([c] if c else []) + ([self.dwell(p.spin_up_s)] if p.spin_up_s > 0 else [])

    def spindle_stop(self, st: RenderState) -> list[str]:
        p = st.program
        return ([self.m_word(9)] if p.coolant != "off" else []) + \
            ([self.m_word(5)] if p.spindle_rpm is not None else [])

    def rapid(self, st: RenderState, mv: Move) -> list[str]:
        return [f"G0 {self.motion_words(st, mv)}"]

    def plunge(self, st: RenderState, mv: Move) -> list[str]:
        st.modal["feed"] = "plunge"
        return [f"G1 {self.motion_words(st, mv)} F{fmt(st.program.plunge_mm_min, 3)}"]

    def cut(self, st: RenderState, mv: Move) -> list[str]:
        """``G1`` at the cut feed -- the block's own where ``block_feeds`` lowers it --
        with an F word where the feed changes (F is modal)."""
        p = st.program
        if p.block_feeds is None:
            f = st.rows("cut_feed", lambda m: fmt(p.feed_mm_min, 3))
        else:
            f = st.rows("cut_feeds", lambda m: format_rows(
                np.asarray(p.block_feeds, float)[np.maximum(m.pose, 1) - 1], [("", 3)]))[mv.index]
        line = f"G1 {self.motion_words(st, mv)}"
        if st.modal.get("feed") != f:
            st.modal["feed"] = f
            line += f" F{f}"
        return [line]

    def __repr__(self) -> str:
        return f"<dialect {self.name} .{self.extension}>"

"""Number formatting, header text and the dialect base class shared by the posts."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np

from .program import Motion, ProgramData, build_motion, verify_consistency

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
    if p.spindle_rpm is not None:
        lines.append(f"spindle: {fmt(p.spindle_rpm, 0)} rpm")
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


class Dialect:
    """Base of the G-code posts: ``render(program) -> str``.

    Subclasses set ``name``, ``extension`` (without the dot), ``description``,
    ``assumptions`` (header lines) and implement :meth:`lines`.
    """

    name: str = ""
    extension: str = ""
    description: str = ""
    assumptions: tuple[str, ...] = ()

    def comment(self, text: str) -> str:
        return paren_comment(text)

    def render(self, program: ProgramData, verify: bool = True) -> str:
        """The whole program text (ends with a newline).

        Parameters
        ----------
        program : ProgramData
        verify : bool
            First check that the joints and the tips/axes describe the same poses
            (:func:`~orient_opt.post.program.verify_consistency`).
        """
        if verify:
            verify_consistency(program)
        motion = build_motion(program)
        header = [self.comment(t) for t in header_text(program, self)]
        return "\n".join(self.lines(program, motion, header)) + "\n"

    def lines(self, program: ProgramData, motion: Motion, header: list[str]) -> list[str]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<dialect {self.name} .{self.extension}>"


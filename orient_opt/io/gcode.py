"""Five-axis G-code programs in: tips, tool axes and feeds of a posted program.

:func:`read_gcode` reads an RS274/ISO program as CAM posts write it for five-axis
machines and returns an :class:`~orient_opt.io.external.ExternalToolpath`.

Forms
-----
* **TCP, rotary words** (``form="tcp"``; Fanuc ``G43.4``, Heidenhain ISO ``M128``,
  LinuxCNC TCP kinematics): X Y Z are the tool tip in work coordinates, the rotary
  words (the machine's letters, e.g. A C or B C, in degrees) the joint angles;
  the tool axis is ``machine.axis_from_rotary``.  Needs ``machine``.
* **TCP, tool vectors** (Fanuc ``G43.5``): X Y Z tip and I J K tool vector on the
  linear moves (normalised); no machine needed.
* **Joint form** (``form="joint"``): X Y Z and the rotary words are the machine's
  joint positions (G54 offset zero, the tool length inside the machine's
  kinematics, as ``linuxcnc-joint`` writes them); tips and axes are
  ``machine.forward(joints)``.
* **Three-axis**: no rotary or vector word anywhere; the axis is +Z.

``form="auto"`` (the default) takes the vector form when linear moves carry
I J K, the TCP form when the program switches TCP on (``G43.4``, ``G43.5``,
``M128``) -- then only the moves while it is on are points, the others are breaks
-- and the three-axis form without rotary words; a program with rotary words and
no TCP code is ambiguous and must name its form.

What is read
------------
Comments in parentheses and after ``;``; ``N`` line numbers; ``%``; block delete
``/`` lines (executed, as LinuxCNC does with its switch off); G0 G1 G2 G3 (arcs in
G17/G18/G19 with I J K offsets, G90.1/G91.1, or R; helices; P turns, replaced by a
polyline within ``arc_tol``), G80, G90 G91, G20 G21, G93 G94 G95, G17 G18 G19,
G40, G43 G43.1 G49, G43.4 G43.5, G54-G59.3, G61 G61.1 G64, G4, G98 G99, G53 (a
move in machine coordinates: a break in the TCP forms; in the joint form machine
coordinates are the joints), G28 G30 (home: a break), F, S, M3 M4 M5, T, M6, M61,
M7 M8 M9, M0 M1 M60, M2 M30 (the end); CAM tool comments ``(T1 D=6 CR=3 ...)``
give the cutter's size.  Modal state as LinuxCNC keeps it; every word's units
follow G20/G21 at that block.

Errors
------
Words that change the path in ways not modelled here (G41/G42 cutter
compensation, G10, G52, G92 offsets, G68 rotation, G51 scaling, canned cycles,
splines, probing, threading), O-words, parameters and expressions, unknown G
codes, unknown letters, repeated words, axis words without a motion mode, a G1
without a feed, a number that does not parse or is not finite raise
:class:`~orient_opt.errors.GCodeFileError` naming the line and the word.
Machine-specific M codes (clamps, user M100-M199, kinematics switches) go to the
warnings with their lines.

No G-code parser on PyPI fits (evaluated: ``gcodeparser`` 0.3 is a 3D-printer
regex tokenizer that skips blocks without a G/M/T word -- the modal motion lines
CAM output is made of -- and has no parenthesis comments; ``pygcode`` 0.2.1,
last released 2017, rejects I J K on G1 and G43.4/G43.5 and needs the
unmaintained ``euclid3``; ``gcode-machine`` is a three-axis grbl state machine),
so the tokenizer and the modal state are written here; LinuxCNC's ``rs274`` is
the oracle of the tests.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import GCodeFileError, InputError
from .external import (ARC_CHORD_TOL, INCH, ExternalToolpath, PointSink, ToolInfo, arc_polyline,
                       check_arc, read_text)

_NAN3 = np.full(3, np.nan)
_WORD = re.compile(r"([A-Z])([+-]?(?:\d+\.?\d*|\.\d+))")
_TOOL_COMMENT = re.compile(r"^\s*T(\d+)\s+D=(\d+\.?\d*|\.\d+)\s+CR=(\d+\.?\d*|\.\d+)", re.IGNORECASE)
_LETTERS = set("NGMTSFXYZABCIJKRPQHDL")

# G codes by what they do (values are code * 10, e.g. 434 for G43.4).
_MOTION = {0, 10, 20, 30, 800}
#: G codes read as no-ops here: plane, units, feed and distance modes are handled in
#: the reader; these change nothing a toolpath holds (cutter comp off, tool length,
#: path blending, cycle return, spindle mode, rotation/scaling/polar off, offset cancels).
_HARMLESS_G = {400, 430, 431, 432, 490, 610, 611, 640, 980, 990, 960, 970, 690, 500, 150, 921, 922}
_HANDLED_G = {170, 180, 190, 200, 210, 900, 910, 901, 911, 930, 940, 950, 40, 530, 280, 281, 300, 301}
_UNSUPPORTED_G = {
    410: "cutter radius compensation (G41) moves the tool off the programmed tips",
    420: "cutter radius compensation (G42) moves the tool off the programmed tips",
    411: "cutter radius compensation (G41.1) moves the tool off the programmed tips",
    421: "cutter radius compensation (G42.1) moves the tool off the programmed tips",
    100: "G10 changes offsets or tool data; export the program with fixed offsets",
    520: "G52 local offsets are not applied", 920: "G92 offsets are not applied",
    680: "G68 coordinate rotation is not applied", 682: "G68.2 tilted work planes are not applied",
    510: "G51 scaling is not applied", 511: "G51.1 mirroring is not applied",
    923: "G92.3 restores G92 offsets, which are not applied",
    160: "G16 polar coordinates are not supported",
    50: "G5 splines are not expanded", 51: "G5.1 splines are not expanded", 52: "G5.2 NURBS are not expanded",
    330: "G33 threading is not supported", 331: "G33.1 rigid tapping is not supported",
    760: "G76 threading cycles are not supported", 70: "G7 lathe diameter mode is not supported",
    80 * 1: "G8 lathe radius mode is not supported",
}
for _c in (730, 810, 820, 830, 840, 850, 860, 870, 880, 890):
    _UNSUPPORTED_G[_c] = f"canned cycle G{_c // 10} is not expanded; split the drilling operations off"
for _c in (382, 383, 384, 385):
    _UNSUPPORTED_G[_c] = f"probing move G38.{_c % 10} is not a machining motion"
_WORK = {540: "G54", 550: "G55", 560: "G56", 570: "G57", 580: "G58", 590: "G59", 591: "G59.1",
         592: "G59.2", 593: "G59.3"}
_TCP_ON = {434, 435}
_COOLANT = {7: "mist", 8: "flood", 9: "off"}
_KNOWN_M = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 30, 48, 49, 50, 51, 52, 53, 60, 61, 62, 63, 64, 65, 66, 67, 68,
            70, 71, 72, 73, 128, 129}
#: Modal groups of G codes (two codes of one group in a block are an error, as in LinuxCNC).
_GROUPS = {
    "motion": {0, 10, 20, 30, 800, 730, 810, 820, 830, 840, 850, 860, 870, 880, 890, 330, 331, 382, 383,
               384, 385, 50, 51, 52, 760},
    "plane": {170, 180, 190}, "distance": {900, 910}, "arc distance": {901, 911},
    "feed mode": {930, 940, 950}, "units": {200, 210}, "cutter comp": {400, 410, 420, 411, 421},
    "tool length": {430, 431, 432, 490, 434, 435}, "work offset": set(_WORK) | {541},
    "path": {610, 611, 640},
}


@dataclass
class _Block:
    line: int
    words: dict            # letter -> float (G and M excluded)
    g: list                # G codes * 10 (ints)
    m: list                # M codes (ints)
    comments: list


def _code(value: float) -> int:
    return int(round(value * 10))


def _gname(c: int) -> str:
    return f"G{c // 10}" + (f".{c % 10}" if c % 10 else "")


def tokenize(text: str, source: str = "<text>") -> list[_Block]:
    """The blocks of a program: words by letter, G and M codes, comments; one per non-empty line.

    Raises GCodeFileError for an unclosed comment, an unknown letter, a repeated
    word, a number that does not parse, O-words, parameters and expressions.
    """
    blocks = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        def err(msg, field="", lineno=lineno):
            return GCodeFileError(msg, source=source, line=lineno, field=field)

        comments, body, k, s = [], [], 0, raw
        while True:                        # split off ( ) and ; comments
            p, q, c = s.find("(", k), s.find(";", k), s.find(")", k)
            nxt = min((x for x in (p, q, c) if x >= 0), default=-1)
            if nxt < 0:
                body.append(s[k:])
                break
            body.append(s[k:nxt])
            if nxt == c:
                raise err("')' without an opening '('", "comment")
            if nxt == q:
                comments.append(s[q + 1:])
                break
            end = s.find(")", p + 1)
            if end < 0:
                raise err("a comment opened with '(' is not closed on its line", "comment")
            comments.append(s[p + 1:end])
            k = end + 1
        code = "".join("".join(body).split()).upper()
        code = code.removeprefix("/")
        if code in ("", "%"):
            if comments:
                blocks.append(_Block(lineno, {}, [], [], comments))
            continue
        if re.fullmatch(r"[O:]\d+", code):        # Fanuc program number
            blocks.append(_Block(lineno, {}, [], [], comments + [f"program {code}"]))
            continue
        if code.startswith("%"):
            raise err(f"'%' must stand alone on its line; received {code[:30]!r}", "%")
        for bad, what in (("#", "parameters (#)"), ("[", "expressions ([...])"), ("O", "O-words (subroutines, loops)")):
            if bad in code:
                raise err(f"{what} are not supported: export the program expanded to plain moves", bad)
        words, g, m, pos = {}, [], [], 0
        for mt in _WORD.finditer(code):
            if mt.start() != pos:
                raise err(f"unexpected text {code[pos:mt.start()][:30]!r}; expected a letter and a number",
                          code[pos:mt.start()][:10])
            pos = mt.end()
            letter, num = mt.group(1), mt.group(2)
            v = float(num)
            if not math.isfinite(v):
                raise err(f"the number {num[:30]!r} is not finite", letter)
            if letter not in _LETTERS:
                raise err(f"unknown word letter {letter!r} (U V W and other letters are not read)", letter)
            if letter == "G":
                c = _code(v)
                if abs(v * 10 - c) > 1e-6 or v < 0:
                    raise err(f"a G code has at most one decimal; received G{num}", "G")
                g.append(c)
            elif letter == "M":
                if v != int(v) or v < 0:
                    raise err(f"an M code is a non-negative integer; received M{num}", "M")
                m.append(int(v))
            else:
                if letter in words:
                    raise err(f"the word {letter} appears twice in the block", letter)
                words[letter] = v
        if pos != len(code):
            raise err(f"unexpected text {code[pos:][:30]!r}; expected a letter and a number", code[pos:][:10])
        for name, members in _GROUPS.items():
            hit = [c for c in g if c in members]
            if len(hit) > 1:
                raise err(f"two G codes of the {name} group in one block: "
                          f"{', '.join(_gname(c) for c in hit)}", _gname(hit[1]))
        blocks.append(_Block(lineno, words, g, m, comments))
    return blocks


@dataclass
class _State:
    units: str = "mm"
    absolute: bool = True
    arc_absolute: bool = False
    feed_mode: str = "pm"
    feed: float | None = None          # mm/min (pm), mm/rev (pr); inverse time is per block
    motion: int | None = None
    plane: int = 170
    tcp: bool = False
    tool_index: int = -1
    selected_tool: int | None = None
    spindle_rpm: float = float("nan")
    spindle_dir: int = 0
    coolant: str = "off"
    work_offset: str = "G54"
    break_next: bool = True


class _Reader:
    def __init__(self, blocks, *, source, machine, form, arc_tol):
        self.blocks, self.source, self.machine, self.arc_tol = blocks, source, machine, arc_tol
        self.st = _State()
        self.sink = PointSink()
        self.tools: list[ToolInfo] = []
        self.tool_comments: dict[int, tuple] = {}
        self.comments: list[tuple[int, str]] = []
        self.warnings: list[str] = []
        self.skipped: list[int] = []
        self.outside_tcp: list[int] = []
        self.units_seen: set[str] = set()
        self.ignored_m: dict[int, list[int]] = {}
        self.form = self._resolve_form(form)
        letters = tuple(machine.axis_names) if machine is not None else ("X", "Y", "Z", "A", "C")
        self.rot_letters = letters[3:]
        self.xyz = np.full(3, np.nan)
        self.rot = np.full(2, np.nan)          # degrees, the program's values
        self.vec = np.array([0.0, 0.0, 1.0]) if self.form != "gcode-tcp-vector" else np.full(3, np.nan)
        self.st.tcp = not self.auto_tcp

    def err(self, msg, line, field="") -> GCodeFileError:
        return GCodeFileError(msg, source=self.source, line=line, field=field)

    # --- form ---------------------------------------------------------------------------
    def _resolve_form(self, form: str) -> str:
        if form not in ("auto", "tcp", "joint"):
            raise InputError(f"form must be 'auto', 'tcp' or 'joint'; received {form!r}")
        rot_used, vector_line, tcp_codes, motion = {}, None, False, None
        for b in self.blocks:                  # a light pass with the modal motion code
            motion = next((c for c in b.g if c in _MOTION), motion)
            for L in "ABC":
                if L in b.words:
                    rot_used.setdefault(L, b.line)
            if vector_line is None and motion in (0, 10) and {"I", "J", "K"} & set(b.words):
                vector_line = b.line
            tcp_codes = tcp_codes or bool(set(b.g) & _TCP_ON) or 128 in b.m
        self.auto_tcp = False
        if self.machine is not None and rot_used:
            extra = sorted(set(rot_used) - set(self.machine.axis_names[3:]))
            if extra:
                raise self.err(f"rotary word {extra[0]} is not an axis of machine {self.machine.name!r} "
                               f"(axes {''.join(self.machine.axis_names)})", rot_used[extra[0]], extra[0])
        if form == "joint":
            if vector_line is not None:
                raise self.err("I J K tool vectors have no meaning in a joint-form program", vector_line, "I")
            result = "gcode-joint"
        elif vector_line is not None:
            both = next((b for b in self.blocks if {"I", "J", "K"} & set(b.words) and set("ABC") & set(b.words)
                         and not set(b.g) & {20, 30}), None)
            if both is not None:
                L = min(set("ABC") & set(both.words))
                raise self.err("a block with both an I J K tool vector and a rotary word; expected one of "
                               "the two", both.line, L)
            self.auto_tcp = form == "auto" and tcp_codes
            result = "gcode-tcp-vector"
        elif not rot_used:
            result = "gcode-3axis"
        elif form == "tcp":
            result = "gcode-tcp"
        elif tcp_codes:
            self.auto_tcp = True
            result = "gcode-tcp"
        else:
            L = min(rot_used)
            raise self.err("the program has rotary words but never switches tool centre point control "
                           "on (G43.4, G43.5, M128): give form='tcp' (X Y Z are tips) or form='joint' "
                           "(X Y Z are machine joints)", rot_used[L], L)
        if result in ("gcode-joint", "gcode-tcp") and self.machine is None:
            raise InputError(f"the program is read in {result[6:]} form with rotary words: give the machine "
                             "it was written for (machine=load_machine(...))")
        return result

    # --- execution ----------------------------------------------------------------------
    def run(self) -> ExternalToolpath:
        end_line, after_end = None, []
        for b in self.blocks:
            if end_line is not None:
                if b.words or b.g or b.m:
                    after_end.append(b.line)
                continue
            if self.block(b):
                end_line = b.line
        if len(self.sink) == 0:
            raise GCodeFileError("no motion with known tip and tool axis in the program", source=self.source,
                                 field="motion")
        w = list(self.warnings)
        if self.skipped:
            w.append(f"{len(self.skipped)} move(s) whose coordinates were not all known (the start, after "
                     f"G53/G28 or a TCP switch) are breaks, not points (lines {_ranges(self.skipped)})")
        if self.outside_tcp:
            w.append(f"{len(self.outside_tcp)} move(s) outside tool centre point control are breaks "
                     f"(lines {_ranges(self.outside_tcp)})")
        for code, lines in sorted(self.ignored_m.items()):
            w.append(f"M{code}: {len(lines)} block(s) not interpreted (machine-specific M code; first on "
                     f"line {lines[0]})")
        if after_end:
            w.append(f"{len(after_end)} block(s) after the program end (line {end_line}) not read "
                     f"(first on line {after_end[0]})")
        units = "mixed" if len(self.units_seen) > 1 else (next(iter(self.units_seen)) if self.units_seen
                                                           else "mm")
        tools = tuple(self._tool_geometry(t, units) for t in self.tools)
        return self.sink.build(**self._batch_kinematics(), tools=tools, units=units, form=self.form, source=self.source,
                               machine=None if self.machine is None else self.machine.name,
                               comments=tuple(self.comments), warnings=tuple(w))

    def _tool_geometry(self, t: ToolInfo, units: str) -> ToolInfo:
        c = self.tool_comments.get(t.number)
        if c is None:
            return t
        d, r, u = c
        s = INCH if (u or ("inch" if units == "inch" else "mm")) == "inch" else 1.0
        return ToolInfo(number=t.number, name=t.name, diameter=d * s, corner_radius=r * s, length=t.length,
                        line=t.line)

    def block(self, b: _Block) -> bool:
        """Execute one block in LinuxCNC's order; True at the program end."""
        st, line, w = self.st, b.line, b.words
        for c in b.comments:
            text = c.strip()
            if text:
                self.comments.append((line, text))
                mt = _TOOL_COMMENT.match(text)
                if mt:
                    self.tool_comments.setdefault(int(mt.group(1)), (float(mt.group(2)), float(mt.group(3)),
                                                                     None if not self.units_seen else st.units))
        g = set(b.g)
        if 51 in g and "Q" in w and not set(w) & set("XYZABCIJK"):
            g.discard(51)           # Fanuc G05.1 Q1/Q0: AI contour control on/off, no motion
        for c in g:
            if c in _UNSUPPORTED_G:
                raise self.err(f"{_gname(c)} is not supported: {_UNSUPPORTED_G[c]}", line, _gname(c))
            if not (c in _MOTION or c in _HARMLESS_G or c in _HANDLED_G or c in _WORK or c in _TCP_ON
                    or c == 541):
                raise self.err(f"unknown G code {_gname(c)}", line, _gname(c))
        # units first, so that F and the coordinates of this block are read in them
        if 200 in g or 210 in g:
            st.units = "inch" if 200 in g else "mm"
            self.units_seen.add(st.units)
        scale = INCH if st.units == "inch" else 1.0
        if 930 in g:
            st.feed_mode = "inv"
        elif 940 in g:
            st.feed_mode = "pm"
        elif 950 in g:
            st.feed_mode = "pr"
        if "F" in w:
            if w["F"] < 0:
                raise self.err(f"the feed must be >= 0; received F{w['F']:g}", line, "F")
            st.feed = w["F"] * (scale if st.feed_mode in ("pm", "pr") else 1.0)
        if "S" in w:
            if w["S"] < 0:
                raise self.err(f"the spindle speed must be >= 0; received S{w['S']:g}", line, "S")
            st.spindle_rpm = w["S"]
        if "T" in w:
            if w["T"] != int(w["T"]) or w["T"] < 0:
                raise self.err(f"a tool number is a non-negative integer; received T{w['T']:g}", line, "T")
            st.selected_tool = int(w["T"])
        ms = b.m
        for mc in ms:
            if mc == 6:
                if st.selected_tool is None:
                    raise self.err("M6 without a tool selected (T word)", line, "M6")
                self._load(st.selected_tool, line)
            elif mc == 61:
                if "Q" not in w or w["Q"] != int(w["Q"]) or w["Q"] < 0:
                    raise self.err("M61 needs a tool number Q (a non-negative integer)", line, "Q")
                self._load(int(w["Q"]), line)
            elif mc in (3, 4):
                st.spindle_dir = 1 if mc == 3 else -1
            elif mc == 5:
                st.spindle_dir = 0
            elif mc in _COOLANT:
                st.coolant = "off" if mc == 9 else (_COOLANT[mc] if st.coolant in ("off", _COOLANT[mc])
                                                    else "flood")
            elif mc == 128:
                self._tcp(True, line)
            elif mc == 129:
                self._tcp(False, line)
            elif mc not in _KNOWN_M:
                self.ignored_m.setdefault(mc, []).append(line)
        if g & _TCP_ON:
            self._tcp(True, line)
        if 490 in g:
            self._tcp(False, line)
        for c in (170, 180, 190):
            if c in g:
                st.plane = c
        if 900 in g or 910 in g:
            st.absolute = 900 in g
        if 901 in g or 911 in g:
            st.arc_absolute = 901 in g
        name = next((_WORK[c] for c in g if c in _WORK), None)
        if 541 in g:
            if "P" not in w or w["P"] != int(w["P"]) or w["P"] < 1:
                raise self.err("G54.1 needs the offset number P (an integer >= 1)", line, "P")
            name = f"G54.1 P{int(w['P'])}"
        if name is not None and name != st.work_offset:
            st.work_offset = name
            if self.form != "gcode-joint":
                self._forget(line)
        axis_words = [L for L in ("X", "Y", "Z", *self.rot_letters, "I", "J", "K") if L in w]
        if 280 in g or 300 in g:
            self._forget(line)             # home through an intermediate point: both unknown here
            return False
        if 281 in g or 301 in g:
            return False
        motion = next((c for c in b.g if c in _MOTION), None)
        if motion is not None:
            st.motion = None if motion == 800 else motion
        moving = [L for L in axis_words if L in ("X", "Y", "Z", *self.rot_letters)] or \
            (self.form == "gcode-tcp-vector" and any(L in w for L in "IJK") and st.motion in (0, 10))
        if 40 in g and "P" in w and not moving:     # G4 dwell
            pass
        elif moving or (st.motion in (20, 30) and axis_words and motion in (20, 30)):
            if st.motion is None:
                raise self.err("axis words without a motion mode (G0, G1, G2, G3)", line,
                               (axis_words or ["X"])[0])
            self._move(b, scale, machine_coords=530 in g)
        elif 530 in g:
            raise self.err("G53 needs a G0 or G1 move on the same block", line, "G53")
        return 2 in ms or 30 in ms

    def _load(self, number: int, line: int) -> None:
        self.tools.append(ToolInfo(number=number, name=f"T{number}", line=line))
        self.st.tool_index = len(self.tools) - 1

    def _tcp(self, on: bool, line: int) -> None:
        if self.auto_tcp and on != self.st.tcp:
            self.st.tcp = on
            self._forget(line)

    def _forget(self, line: int) -> None:
        """The program's coordinates no longer tie to the last point (offset or mode change)."""
        self.xyz[:] = np.nan
        if self.form == "gcode-tcp-vector":
            self.vec[:] = np.nan
        self.st.break_next = True

    # --- motion -------------------------------------------------------------------------
    def _target(self, w, scale):
        xyz, rot = self.xyz.copy(), self.rot.copy()
        for k, L in enumerate("XYZ"):
            if L in w:
                v = w[L] * scale
                xyz[k] = v if self.st.absolute else xyz[k] + v
        for k, L in enumerate(self.rot_letters):
            if L in w:
                rot[k] = w[L] if self.st.absolute else rot[k] + w[L]
        return xyz, rot

    def _pose(self, xyz, rot, vec):
        """(tip, axis, rotary_rad, joints) of a program position, or None if anything is unknown.

        The kinematics run once for all points in :meth:`run` (``_batch_kinematics``);
        here the tip (joint form) and the axis (rotary TCP form) are NaN placeholders.
        """
        fin = math.isfinite
        if not (fin(xyz[0]) and fin(xyz[1]) and fin(xyz[2])):
            return None
        if self.form in ("gcode-joint", "gcode-tcp"):
            if not (fin(rot[0]) and fin(rot[1])):
                return None
            r = np.radians(rot)
            if self.form == "gcode-joint":
                return _NAN3, _NAN3, r, np.r_[xyz, r]
            return xyz, _NAN3, r, None
        if not (fin(vec[0]) and fin(vec[1]) and fin(vec[2])):
            return None
        return xyz, vec, None, None

    def _batch_kinematics(self) -> dict:
        """Tips and axes of all points through the machine, in one call (``PointSink.build``'s
        ``tips``/``axes``; empty where the rows hold them)."""
        sink = self.sink
        if not len(sink):
            return {}
        if self.form == "gcode-joint":
            tips, axes = self.machine.forward(np.asarray(sink.column("joints"), dtype=float))
            return {"tips": np.asarray(tips), "axes": np.asarray(axes)}
        if self.form == "gcode-tcp":
            return {"axes": np.asarray(self.machine.axis_from_rotary(np.asarray(sink.column("rotary"), float)))}
        return {}

    def _move(self, b: _Block, scale: float, machine_coords: bool) -> None:
        st, line, w = self.st, b.line, b.words
        mode = st.motion
        if machine_coords and mode not in (0, 10):
            raise self.err("G53 needs G0 or G1", line, "G53")
        if machine_coords and self.form != "gcode-joint":
            # machine coordinates are not work coordinates: the move is a break
            for k, L in enumerate("XYZ"):
                if L in w:
                    self.xyz[k] = np.nan
            for k, L in enumerate(self.rot_letters):
                if L in w:
                    self.rot[k] = w[L]
            st.break_next = True
            return
        if machine_coords and not st.absolute:
            raise self.err("G53 is absolute; it cannot be used with G91", line, "G53")
        start = self._pose(self.xyz, self.rot, self.vec)
        if mode in (20, 30):
            self._arc(b, scale, start)
            return
        xyz, rot = self._target(w, scale)
        if machine_coords:
            xyz = np.array([w[L] * scale if L in w else self.xyz[k] for k, L in enumerate("XYZ")])
            rot = np.array([w[L] if L in w else self.rot[k] for k, L in enumerate(self.rot_letters)])
        vec = self.vec
        if self.form == "gcode-tcp-vector" and any(L in w for L in "IJK"):
            vec = np.array([w.get("I", 0.0), w.get("J", 0.0), w.get("K", 0.0)])
            n = float(np.linalg.norm(vec))
            if not (n > 0 and math.isfinite(n)):
                raise self.err(f"the tool vector I J K must be non-zero; received {vec.tolist()}", line, "I")
            vec = vec / n
        rapid = mode == 0
        t = float("nan")
        if not rapid:
            t = self._block_time(w, line, start, xyz, rot, vec)
        self._emit(xyz, rot, vec, rapid=rapid, line=line, block_time=t)

    def _block_time(self, w, line, start, xyz, rot, vec, length=None) -> float:
        """Programmed duration (s) of a feed move, by the controller's feed rule."""
        st = self.st
        if st.feed_mode == "inv":
            if "F" not in w:
                raise self.err("inverse time (G93) needs an F word on every feed move", line, "F")
            if not st.feed > 0:
                raise self.err("inverse time feed F must be > 0", line, "F")
            return 60.0 / st.feed
        if st.feed is None or not st.feed > 0:
            raise self.err("a feed move needs a feed rate > 0 (F)", line, "F")
        per_min = st.feed
        if st.feed_mode == "pr":
            if not st.spindle_rpm > 0:
                raise self.err("feed per revolution (G95) needs a spindle speed S > 0", line, "F")
            per_min = st.feed * st.spindle_rpm
        if length is None:
            # the controller's rule: the XYZ length of the programmed coordinates (tips under
            # TCP, joints in joint form), else the rotary length in degrees
            d = xyz - self.xyz
            length = float(np.linalg.norm(d)) if np.all(np.isfinite(d)) else float("nan")
            if not length > 0:
                dr = rot - self.rot
                length = float(np.linalg.norm(dr[np.isfinite(dr)])) if np.any(np.isfinite(dr)) else 0.0
                if self.form == "gcode-tcp-vector" and np.all(np.isfinite(self.vec)):
                    length = math.degrees(math.acos(float(np.clip(self.vec @ vec, -1, 1))))
        return length / per_min * 60.0 if np.isfinite(length) else float("nan")

    def _emit(self, xyz, rot, vec, *, rapid, line, block_time, fixed_break=None) -> None:
        st = self.st
        pose = self._pose(xyz, rot, vec)
        self.xyz, self.rot, self.vec = xyz, rot, vec
        if pose is None:
            self.skipped.append(line)
            st.break_next = True
            return
        if self.auto_tcp and not st.tcp:
            self.outside_tcp.append(line)
            st.break_next = True
            return
        tip, axis, r, q = pose
        brk = st.break_next
        self.sink.add(np.array(tip, float), np.array(axis, float), block_time=float("nan") if brk else block_time,
                      rapid=rapid, brk=brk, line=line, state=st, rotary=r, joints=q)
        st.break_next = False

    def _arc(self, b: _Block, scale: float, start) -> None:
        st, line, w = self.st, b.line, b.words
        if not np.all(np.isfinite(self.xyz)):
            raise self.err("an arc (G2/G3) needs a known start point", line, _gname(st.motion))
        plane = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}[st.plane]
        off_letters = {170: ("I", "J"), 180: ("K", "I"), 190: ("J", "K")}[st.plane]
        xyz, rot = self._target(w, scale)
        p0, p1 = self.xyz, xyz
        a, c, n = plane
        normal = np.zeros(3)
        normal[n] = 1.0
        if "R" in w:
            if any(L in w for L in "IJK"):
                raise self.err("an arc takes either R or I J K, not both", line, "R")
            r = abs(w["R"]) * scale
            d = np.array([p1[a] - p0[a], p1[c] - p0[c]])
            chord = float(np.linalg.norm(d))
            if not chord > 0:
                raise self.err("an R-format arc needs distinct start and end points", line, "R")
            if chord > 2 * r + 1e-9:
                raise self.err(f"arc radius R {r:g} is too small for the chord {chord:g}", line, "R")
            h = math.sqrt(max(0.0, r * r - chord * chord / 4))
            mid = (np.array([p0[a], p0[c]]) + np.array([p1[a], p1[c]])) / 2
            perp = np.array([-d[1], d[0]]) / chord
            ccw = st.motion == 30
            # the centre lies left of the chord for a short CCW arc
            sgn = 1.0 if (ccw == (w["R"] > 0)) else -1.0
            cen2 = mid + sgn * h * perp
        else:
            if not any(L in w for L in off_letters):
                raise self.err(f"an arc in this plane needs {off_letters[0]} or {off_letters[1]} (or R)",
                               line, off_letters[0])
            o = np.array([w.get(off_letters[0], 0.0), w.get(off_letters[1], 0.0)]) * scale
            cen2 = o if st.arc_absolute else np.array([p0[a], p0[c]]) + o
        center = np.zeros(3)
        center[a], center[c], center[n] = cen2[0], cen2[1], p0[n]
        if not np.all(np.isfinite(p1)):
            raise self.err("an arc (G2/G3) needs a known end point", line, _gname(st.motion))
        check_arc(p0, p1, center, normal, error=self.err, line=line, field=off_letters[0])
        turns = 1
        if "P" in w:
            if w["P"] != int(w["P"]) or w["P"] < 1:
                raise self.err(f"arc turns P must be an integer >= 1; received P{w['P']:g}", line, "P")
            turns = int(w["P"])
        pts, frac = arc_polyline(p0, p1, center, normal, ccw=st.motion == 30, turns=turns,
                                 chord_tol=self.arc_tol)
        seg = np.linalg.norm(np.diff(np.vstack([p0, pts]), axis=0), axis=1)
        total = self._block_time(w, line, start, xyz, rot, self.vec, length=float(seg.sum()))
        rot0 = self.rot.copy()
        share = seg / seg.sum() if seg.sum() > 0 else np.diff(np.r_[0.0, frac])
        for k, (p, f) in enumerate(zip(pts, frac)):
            r = rot0 + (rot - rot0) * f if np.all(np.isfinite(rot0)) else rot
            self._emit(p, r, self.vec, rapid=False, line=line, block_time=total * share[k])


def _ranges(lines: list[int], limit: int = 8) -> str:
    """``"3, 7-9, 12"`` for a sorted list of line numbers (at most ``limit`` ranges)."""
    out, k = [], 0
    while k < len(lines) and len(out) < limit:
        j = k
        while j + 1 < len(lines) and lines[j + 1] <= lines[j] + 1:
            j += 1
        out.append(str(lines[k]) if j == k else f"{lines[k]}-{lines[j]}")
        k = j + 1
    return ", ".join(out) + (", ..." if k < len(lines) else "")


def parse_gcode(text: str, *, machine=None, form: str = "auto", source: str = "<text>",
                arc_tol: float = ARC_CHORD_TOL) -> ExternalToolpath:
    """Read a G-code program from a string; see :func:`read_gcode`."""
    if not isinstance(text, str):
        raise InputError(f"text must be a str; received {type(text).__name__}")
    if "\x00" in text:
        raise GCodeFileError("the text holds NUL characters: a binary file, not G-code", source=source)
    blocks = tokenize(text, source)
    return _Reader(blocks, source=source, machine=machine, form=form, arc_tol=float(arc_tol)).run()


def read_gcode(path, *, machine=None, form: str = "auto", arc_tol: float = ARC_CHORD_TOL) -> ExternalToolpath:
    """Read a five-axis G-code program (see the module docstring for the forms).

    Parameters
    ----------
    path : str or Path
    machine : orient_opt.kinematics.Machine, optional
        The machine the program was written for; needed for rotary words (TCP form:
        their tool axis; joint form: the forward kinematics, with the tool length
        the joints were computed for).
    form : {"auto", "tcp", "joint"}
    arc_tol : float
        Chord tolerance (mm) of the polylines that replace G2/G3 arcs.

    Returns
    -------
    ExternalToolpath

    Raises
    ------
    GCodeFileError
        Naming the line and the word at fault.
    InputError
        For a bad ``form`` or a missing ``machine``.
    """
    text, name = read_text(path, GCodeFileError)
    return parse_gcode(text, machine=machine, form=form, source=name, arc_tol=arc_tol)

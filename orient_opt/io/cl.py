"""APT CL data (CLSF) in and out: the tool-location records CAM systems write for a post.

:func:`read_cl` reads the text CL files that NX (CLSF), CATIA (APT), Fusion
("APT/CL" posts), Mastercam and PowerMill write for five-axis posting, and
returns an :class:`~orient_opt.io.external.ExternalToolpath`.  :func:`write_cl`
writes a plan's program (a :class:`~orient_opt.post.ProgramData`) as CL data,
:func:`toolpath_to_cl` an ExternalToolpath, so that ``plan -> CL -> replan`` closes.

Syntax read
-----------
One record a line, ``MAJOR/param,param,...`` or a bare major word (``RAPID``);
spaces anywhere; case-insensitive; ``$$`` starts a comment; a line ending in a
single ``$`` continues on the next one (the record's line number is its first
line); numbers may carry an exponent (``1.5E-3``, Fortran ``D``).

Records interpreted
-------------------
``GOTO/x,y,z[,i,j,k]`` (a 3-number GOTO keeps the current axis: the last GOTO's
or ``TLAXIS``'s), ``GODLTA/d`` or ``/dx,dy,dz``, ``FROM/x,y,z[,i,j,k]``,
``CIRCLE/xc,yc,zc,i,j,k,r,...`` (the next GOTO ends a counter-clockwise arc about
``(i,j,k)``, replaced by a polyline within ``arc_tol``), ``RAPID`` (the next
motion only), ``FEDRAT/[MMPM|IPM|MMPR|IPR|INVERS,]f`` in either order (no
keyword: per minute in the current units), ``UNITS/MM|INCHES``, ``MULTAX[/ON|OFF]``,
``TLAXIS/i,j,k``, ``LOADTL/n[,...]`` and ``LOAD/TOOL,n`` (tool changes),
``CUTTER/d[,r,...]`` and ``TLDATA/MILL,d,r,l,...`` (cutter geometry),
``SPINDL/[RPM,]n[,CLW|CCLW]``, ``SPINDL/OFF``, ``COOLNT/ON|OFF|FLOOD|MIST|AIR|THRU``,
``GOHOME`` (a break), ``END`` and ``FINI`` (the end; records after FINI are
reported), ``PARTNO``, ``PPRINT``, ``TPRINT``, ``TOOL PATH/op,TOOL,name``
(operation names) and ``$$`` comments.

Errors and warnings
-------------------
A record that would change the tool path in a way not modelled here (``CYCLE``,
``CUTCOM/LEFT|RIGHT``, ``TRANS``, ``ORIGIN``, ``ROTABL``, ``RETRCT``...), an
unknown major word, a missing or extra ``GOTO`` field, a number that does not
parse or is not finite, an unknown unit, a zero or non-unit tool axis raise
:class:`~orient_opt.errors.CLFileError` naming the line and the field.  Records
that leave the motion alone (``PAINT``, ``INTOL``, ``MACHIN``, ``OPSTOP``,
``SELECT``...) are counted in ``warnings`` with their first line; with
``unknown="warn"`` unknown major words are reported there too instead of failing.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import CLFileError, InputError
from .external import (ARC_CHORD_TOL, AXIS_UNIT_TOL, INCH, ExternalToolpath, PointSink, ToolInfo,
                       arc_polyline, check_arc, finite_number, read_text)

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?")

#: Records that leave the motion alone: counted in ``warnings``, not interpreted.
HARMLESS = frozenset({
    "PAINT", "INTOL", "OUTTOL", "TOLER", "LINTOL", "DISPLY", "MACHIN", "MCHTOL", "MSYS", "MCS",
    "CLRSRF", "CLEARP", "OPSTOP", "STOP", "DELAY", "SELECT", "SELCTL", "PREFUN", "AUXFUN",
    "OPSKIP", "PLABEL", "SET", "SEQNO", "INSERT", "CATIA0", "TOOLNO", "OPERATION", "MODE",
    "CSI_TOOL_PATH", "PPFUN", "LEADER", "PUNCH", "REWIND", "TMARK", "PITCH", "SAFPOS",
    "FINISH", "ROUGH", "FACE", "TLON", "TLOFPS", "TLONPS", "TLLFT", "TLRGT", "CUTTYP", "HEAD",
    "PPLOT", "BREAK", "OPTYPE",
})
#: Records that would change the path in ways this reader does not model: errors.
UNSUPPORTED = {
    "CYCLE": "canned cycles are not expanded; split the drilling operations off the file",
    "TRANS": "coordinate transformations are not applied; export the CL data in the work frame",
    "ORIGIN": "origin shifts are not applied; export the CL data in the work frame",
    "ROTABL": "table rotations are not applied; export the CL data in the part frame (MULTAX)",
    "ROTHED": "head rotations are not applied; export tool vectors (MULTAX) instead",
    "RETRCT": "retracts to a clearance plane are not modelled; export explicit GOTO moves",
    "COPY": "copied motion is not expanded", "INDEX": "copied motion is not expanded",
    "THREAD": "threading is not a five-axis milling motion",
    "TURRET": "turret (lathe) records are not supported",
}
_TEXT_RECORDS = ("PPRINT", "TPRINT", "PARTNO", "INSERT", "PLABEL")
_COOLANT = {"ON": "on", "OFF": "off", "FLOOD": "flood", "MIST": "mist", "AIR": "air",
            "THRU": "through", "THROUGH": "through", "TAPKUL": "on", "HIGH": "flood", "LOW": "flood"}
_UNITS = {"MM": "mm", "MILLIM": "mm", "MILLIMETERS": "mm", "MILLIMETRES": "mm", "METRIC": "mm",
          "INCHES": "inch", "INCH": "inch", "IN": "inch"}


@dataclass
class _State:
    units: str = "mm"
    pos: np.ndarray | None = None
    axis: np.ndarray = None
    axis_given: bool = False
    multax: bool = False
    rapid_next: bool = False
    break_next: bool = True
    feed: float | None = None          # value in the current feed mode, mm/min or mm/rev or 1/min
    feed_mode: str = "pm"              # "pm" per minute, "pr" per revolution, "inv" inverse time
    feed_line: int | None = None
    tool_index: int = -1
    tool_loaded_line: int | None = None
    moved_since_load: bool = False
    spindle_rpm: float = float("nan")
    spindle_dir: int = 0
    coolant: str = "off"
    circle: tuple | None = None        # (center, normal, line) of a pending CIRCLE

    def __post_init__(self):
        self.axis = np.array([0.0, 0.0, 1.0])


class _Reader:
    def __init__(self, source: str, unknown: str, arc_tol: float):
        if unknown not in ("error", "warn"):
            raise InputError(f"unknown must be 'error' or 'warn'; received {unknown!r}")
        self.source, self.unknown, self.arc_tol = source, unknown, arc_tol
        self.st = _State()
        self.sink = PointSink()
        self.tools: list[ToolInfo] = []
        self.pending_tool: dict | None = None
        self.pending_name = ""
        self.comments: list[tuple[int, str]] = []
        self.ignored: dict[str, list[int]] = {}
        self.warnings: list[str] = []
        self.units_seen: set[str] = set()
        self.feedless_line: int | None = None
        self.ended_line: int | None = None
        self.after_end: list[int] = []

    # --- helpers ------------------------------------------------------------------------
    def err(self, msg: str, line: int, field: str) -> CLFileError:
        return CLFileError(msg, source=self.source, line=line, field=field)

    def num(self, text: str, line: int, field: str) -> float:
        return finite_number(text, error=CLFileError, source=self.source, line=line, field=field,
                             pattern=_NUMBER)

    def numbers(self, params: list[str], line: int, major: str) -> list[float]:
        return [self.num(p, line, f"{major} field {k + 1}") for k, p in enumerate(params)]

    @property
    def scale(self) -> float:
        return INCH if self.st.units == "inch" else 1.0

    def unit_axis(self, v, line: int, field: str) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        n = float(np.linalg.norm(v))
        if not n > 0:
            raise self.err(f"the tool axis must be a non-zero vector; received {v.tolist()}", line, field)
        if abs(n - 1.0) > AXIS_UNIT_TOL:
            raise self.err(f"the tool axis must be a unit vector (within {AXIS_UNIT_TOL}); received "
                           f"{v.tolist()} of length {n:.6g}", line, field)
        return v / n

    # --- records ------------------------------------------------------------------------
    def record(self, major: str, params: list[str], text: str, line: int) -> None:
        st = self.st
        if self.ended_line is not None:
            if major not in ("", "FINI", "END"):
                self.after_end.append(line)
            return
        if major in ("GOTO", "GODLTA", "FROM"):
            self.motion(major, params, line)
        elif major == "RAPID":
            st.rapid_next = True
        elif major == "FEDRAT":
            self.fedrat(params, line)
        elif major == "CIRCLE":
            v = self.numbers(params, line, "CIRCLE")
            if len(v) < 7:
                raise self.err(f"CIRCLE needs at least 7 numbers (xc, yc, zc, i, j, k, r); received "
                               f"{len(v)}", line, "CIRCLE")
            nrm = np.asarray(v[3:6])
            if not np.linalg.norm(nrm) > 0:
                raise self.err("the circle axis (i, j, k) must be non-zero", line, "CIRCLE")
            st.circle = (np.asarray(v[:3]) * self.scale, nrm / np.linalg.norm(nrm), line)
        elif major in ("LOADTL", "LOAD"):
            self.loadtl(major, params, line)
        elif major in ("CUTTER", "TLDATA"):
            self.cutter(major, params, line)
        elif major == "TOOL PATH":
            name = params[0].strip() if params else ""
            if len(params) >= 3 and params[1].strip().upper() == "TOOL":
                self.pending_name = params[2].strip()
            if name:
                self.comments.append((line, f"operation: {name}"))
        elif major == "SPINDL":
            self.spindl(params, line)
        elif major == "COOLNT":
            key = params[0].strip().upper() if params else "ON"
            if key not in _COOLANT:
                raise self.err(f"unknown coolant {key!r}; expected one of {sorted(_COOLANT)}", line, "COOLNT")
            st.coolant = _COOLANT[key]
        elif major == "MULTAX":
            key = params[0].strip().upper() if params else "ON"
            if key not in ("ON", "OFF"):
                raise self.err(f"expected ON or OFF; received {key!r}", line, "MULTAX")
            st.multax = key == "ON"
        elif major == "UNITS":
            key = params[0].strip().upper() if params else ""
            if key not in _UNITS:
                raise self.err(f"unknown units {key!r}; expected MM or INCHES", line, "UNITS")
            st.units = _UNITS[key]
            self.units_seen.add(st.units)
        elif major == "TLAXIS":
            v = self.numbers(params, line, "TLAXIS")
            if len(v) != 3:
                raise self.err(f"TLAXIS needs 3 numbers (i, j, k); received {len(v)}", line, "TLAXIS")
            st.axis = self.unit_axis(v, line, "TLAXIS i,j,k")
            st.axis_given = True
        elif major in _TEXT_RECORDS:
            self.comments.append((line, f"{major} {text}".strip()))
            if major == "INSERT":
                self.ignore(major, line)
        elif major == "GOHOME":
            st.break_next = True
            st.pos = None
        elif major == "END-OF-PATH":
            self.comments.append((line, "END-OF-PATH"))
        elif major in ("END", "FINI"):
            if major == "FINI":
                self.ended_line = line
            st.spindle_dir = 0 if major == "END" else st.spindle_dir
        elif major == "CUTCOM":
            key = params[0].strip().upper() if params else ""
            if key != "OFF":
                raise self.err("cutter compensation (CUTCOM/LEFT, RIGHT, ON) would move the tips off "
                               "the CL points; export the tool centre path with CUTCOM/OFF", line, "CUTCOM")
        elif major in UNSUPPORTED:
            if major == "CYCLE" and params and params[0].strip().upper() == "OFF":
                return
            raise self.err(f"{major} is not supported: {UNSUPPORTED[major]}", line, major)
        elif major in HARMLESS:
            self.ignore(major, line)
        else:
            if self.unknown == "warn":
                self.ignore(major, line, unknown=True)
            else:
                raise self.err(f"unknown CL record {major[:40]!r}; a record this reader does not know "
                               f"could move the tool, so it is not skipped (read_cl(..., unknown='warn') "
                               f"lists such records in the warnings instead)", line, major[:40] or "record")

    def ignore(self, major: str, line: int, unknown: bool = False) -> None:
        key = f"{major} (unknown record)" if unknown else major
        self.ignored.setdefault(key, []).append(line)

    def fedrat(self, params: list[str], line: int) -> None:
        st = self.st
        mode, value = None, None
        for k, p in enumerate(params):
            t = p.strip().upper()
            if t in ("MMPM", "IPM", "MMPR", "IPR", "INVERS", "PERMIN", "PERREV"):
                mode = t
            elif _NUMBER.fullmatch(t):
                if value is not None:
                    raise self.err(f"FEDRAT takes one feed value; received {params}", line, "FEDRAT")
                value = self.num(t, line, f"FEDRAT field {k + 1}")
            elif t:
                raise self.err(f"unknown FEDRAT word {t[:20]!r}; expected MMPM, IPM, MMPR, IPR, INVERS "
                               "or a number", line, "FEDRAT")
        if value is None:
            raise self.err(f"FEDRAT needs a feed value; received {params}", line, "FEDRAT")
        if not value > 0:
            raise self.err(f"the feed must be > 0; received {value:g}", line, "FEDRAT")
        if mode in ("MMPM", None, "PERMIN") and (mode == "MMPM" or self.st.units == "mm"):
            st.feed_mode, st.feed = "pm", value
        elif mode in ("IPM", None, "PERMIN"):
            st.feed_mode, st.feed = "pm", value * INCH
        elif mode == "MMPR" or (mode == "PERREV" and st.units == "mm"):
            st.feed_mode, st.feed = "pr", value
        elif mode in ("IPR", "PERREV"):
            st.feed_mode, st.feed = "pr", value * INCH
        else:                                   # INVERS: the move takes 1/value minutes
            st.feed_mode, st.feed = "inv", value
        st.feed_line = line
        st.rapid_next = False

    def spindl(self, params: list[str], line: int) -> None:
        st = self.st
        words = [p.strip().upper() for p in params]
        if not words or words[0] in ("ON",):
            st.spindle_dir = st.spindle_dir or 1
            return
        if words[0] in ("OFF", "LOCK", "ORIENT"):
            st.spindle_dir = 0
            return
        rpm, direction = None, 1
        k = 0
        while k < len(words):
            w = words[k]
            if w in ("RPM",):
                pass
            elif w in ("SFM", "SMM"):
                self.warnings.append(f"line {line}: SPINDL/{w} (surface speed): the spindle speed in rpm "
                                     "is unknown")
                rpm = float("nan")
            elif w in ("CLW", "CW"):
                direction = 1
            elif w in ("CCLW", "CCW"):
                direction = -1
            elif w in ("RANGE", "MAXRPM", "HIGH", "LOW", "MEDIUM"):
                k += 1 if w in ("RANGE", "MAXRPM") else 0
            elif _NUMBER.fullmatch(w):
                if rpm is None:
                    rpm = self.num(w, line, f"SPINDL field {k + 1}")
                    if rpm < 0:
                        raise self.err(f"the spindle speed must be >= 0 rpm; received {rpm:g}", line, "SPINDL")
            elif w:
                raise self.err(f"unknown SPINDL word {w[:20]!r}; expected RPM, a speed, CLW, CCLW or OFF",
                               line, "SPINDL")
            k += 1
        if rpm is None:
            raise self.err(f"SPINDL needs a speed; received {params}", line, "SPINDL")
        st.spindle_rpm, st.spindle_dir = rpm, (direction if (rpm != 0) else 0)

    def loadtl(self, major: str, params: list[str], line: int) -> None:
        words = [p.strip() for p in params]
        if major == "LOAD":
            if not words or words[0].upper() != "TOOL":
                raise self.err(f"expected LOAD/TOOL,n; received LOAD/{','.join(words)[:40]}", line, "LOAD")
            words = words[1:]
        if not words:
            raise self.err("the tool number is missing", line, major)
        number = self.num(words[0], line, f"{major} tool number")
        if number != int(number) or number < 0:
            raise self.err(f"the tool number must be an integer >= 0; received {number:g}", line, major)
        geo = self.pending_tool or {}
        self.tools.append(ToolInfo(number=int(number), name=geo.get("name", self.pending_name),
                                   diameter=geo.get("diameter"), corner_radius=geo.get("corner_radius"),
                                   length=geo.get("length"), line=line))
        self.pending_tool, self.pending_name = None, ""
        self.st.tool_index = len(self.tools) - 1
        self.st.moved_since_load = False

    def cutter(self, major: str, params: list[str], line: int) -> None:
        words = [p.strip() for p in params]
        kind = ""
        if major == "TLDATA":
            if not words:
                raise self.err("TLDATA needs a tool type and its dimensions", line, "TLDATA")
            kind, words = words[0].upper(), words[1:]
            # NX: TLDATA/DRILL,MILL,... -- a second keyword before the numbers
            while words and not _NUMBER.fullmatch(words[0]):
                words = words[1:]
        v = self.numbers(words, line, major)
        if not v:
            raise self.err("the cutter diameter is missing", line, major)
        s = self.scale
        if not v[0] > 0:
            raise self.err(f"the cutter diameter must be > 0; received {v[0]:g}", line, major)
        geo = {"diameter": v[0] * s, "corner_radius": v[1] * s if len(v) > 1 else 0.0,
               "name": self.pending_name or (f"{kind} " if kind else "") + f"D{v[0]:g}"}
        if major == "TLDATA" and len(v) > 2:
            geo["length"] = v[2] * s
        if geo["corner_radius"] < 0 or geo["corner_radius"] > geo["diameter"] / 2 + 1e-9:
            raise self.err(f"the corner radius must be in [0, diameter/2]; received "
                           f"{geo['corner_radius']:g} for diameter {geo['diameter']:g}", line, major)
        st = self.st
        if st.tool_index >= 0 and not st.moved_since_load:
            t = self.tools[st.tool_index]
            self.tools[st.tool_index] = ToolInfo(number=t.number, name=geo["name"], diameter=geo["diameter"],
                                                 corner_radius=geo["corner_radius"],
                                                 length=geo.get("length", t.length), line=t.line)
        else:
            self.pending_tool = geo
            self.pending_tool["line"] = line

    def motion(self, major: str, params: list[str], line: int) -> None:
        st = self.st
        v = self.numbers(params, line, major)
        s = self.scale
        axis = st.axis
        if major == "GODLTA":
            if len(v) not in (1, 3):
                raise self.err(f"GODLTA needs 1 (along the tool axis) or 3 numbers; received {len(v)}",
                               line, major)
            if st.pos is None:
                raise self.err("GODLTA moves relative to a position, but none is known yet", line, major)
            if len(v) == 1:
                tip = st.pos + v[0] * s * st.axis
            else:
                tip = st.pos + np.asarray(v) * s
        else:
            if len(v) not in (3, 6):
                raise self.err(f"{major} needs 3 (x, y, z) or 6 (x, y, z, i, j, k) numbers; received "
                               f"{len(v)}", line, major)
            tip = np.asarray(v[:3]) * s
            if len(v) == 6:
                axis = self.unit_axis(v[3:], line, f"{major} i,j,k")
        if not np.all(np.isfinite(tip)):
            raise self.err(f"the position {np.asarray(v[:3]).tolist()} is out of range", line, major)
        if major == "FROM":
            self.add(tip, axis, rapid=True, brk=True, line=line, block_time=float("nan"))
            st.pos, st.axis, st.rapid_next, st.break_next, st.circle = tip, axis, False, False, None
            return
        rapid, brk = st.rapid_next, st.break_next or st.pos is None
        if st.circle is not None and not rapid and not brk:
            center, nrm, _ = st.circle
            check_arc(st.pos, tip, center, nrm, error=self.err, line=line, field="CIRCLE")
            pts, frac = arc_polyline(st.pos, tip, center, nrm, ccw=True, chord_tol=self.arc_tol)
            axes = _slerp_axes(st.axis, axis, frac)
            total = _arc_time(st, pts, frac, np.linalg.norm(np.diff(np.vstack([st.pos, pts]), axis=0),
                                                            axis=1))
            for p, a, t in zip(pts, axes, total):
                self.add(p, a, rapid=False, brk=False, line=line, block_time=t)
        else:
            bt = float("nan") if (rapid or brk) else self.block_time(st.pos, tip, line)
            self.add(tip, axis, rapid=rapid, brk=brk, line=line, block_time=bt)
        st.pos, st.axis = tip, axis
        st.rapid_next = st.break_next = False
        st.circle = None

    def block_time(self, start, end, line: int) -> float:
        st = self.st
        if st.feed is None:
            self.feedless_line = self.feedless_line or line
            return float("nan")
        length = float(np.linalg.norm(end - start))
        if st.feed_mode == "inv":
            return 60.0 / st.feed
        if st.feed_mode == "pr":
            if not (st.spindle_rpm > 0):
                raise self.err(f"a feed per revolution (FEDRAT on line {st.feed_line}) needs the spindle "
                               "speed, but no SPINDL speed is active", line, "FEDRAT")
            return length / (st.feed * st.spindle_rpm) * 60.0
        return length / st.feed * 60.0

    def add(self, tip, axis, *, rapid, brk, line, block_time) -> None:
        st = self.st
        if self.pending_tool is not None:
            t = self.pending_tool
            number = self.tools[st.tool_index].number if st.tool_index >= 0 else None
            if st.tool_index >= 0:
                cur = self.tools[st.tool_index]
                same = (cur.diameter == t["diameter"] and cur.corner_radius == t["corner_radius"])
            else:
                same = False
            if not same:
                if st.tool_index >= 0:
                    self.warnings.append(f"line {t['line']}: CUTTER/TLDATA changes the cutter without LOADTL; "
                                         f"the new geometry applies from line {line}")
                self.tools.append(ToolInfo(number=number, name=t["name"], diameter=t["diameter"],
                                           corner_radius=t["corner_radius"], length=t.get("length"),
                                           line=t["line"]))
                st.tool_index = len(self.tools) - 1
            self.pending_tool = None
        st.moved_since_load = True
        self.sink.add(np.asarray(tip, float), np.asarray(axis, float), block_time=block_time,
                      rapid=rapid, brk=brk, line=line, state=st)

    # --- the whole text -----------------------------------------------------------------
    def run(self, text: str) -> ExternalToolpath:
        for line, major, params, body in _records(text, self):
            self.record(major, params, body, line)
        if len(self.sink) == 0:
            raise CLFileError("no motion records (GOTO, FROM, GODLTA) in the file", source=self.source,
                              field="GOTO")
        if self.st.circle is not None:
            raise self.err("CIRCLE is not followed by the GOTO that ends the arc", self.st.circle[2], "CIRCLE")
        warnings = list(self.warnings)
        for name, lines in sorted(self.ignored.items()):
            warnings.append(f"{name}: {len(lines)} record(s) not interpreted (first on line {lines[0]})")
        if self.feedless_line is not None:
            warnings.append(f"line {self.feedless_line}: feed moves before any FEDRAT have no programmed feed")
        if self.after_end:
            warnings.append(f"{len(self.after_end)} record(s) after FINI (line {self.ended_line}) not read "
                            f"(first on line {self.after_end[0]})")
        units = "mixed" if len(self.units_seen) > 1 else (next(iter(self.units_seen)) if self.units_seen
                                                           else "mm")
        return self.sink.build(tools=tuple(self.tools), units=units, form="cl", source=self.source,
                               comments=tuple(self.comments), warnings=tuple(warnings))


def _slerp_axes(a0, a1, frac) -> np.ndarray:
    """Unit axes on the great circle from ``a0`` to ``a1`` at the fractions ``frac``."""
    c = float(np.clip(a0 @ a1, -1.0, 1.0))
    ang = math.acos(c)
    if ang < 1e-12:
        return np.repeat(a1[None], len(frac), axis=0)
    s = math.sin(ang)
    out = (np.sin((1 - frac) * ang)[:, None] * a0 + np.sin(frac * ang)[:, None] * a1) / s
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _arc_time(st: _State, pts, frac, seg) -> np.ndarray:
    """Block times of the polyline segments of one circular move (the move's feed)."""
    if st.feed is None:
        return np.full(len(pts), np.nan)
    if st.feed_mode == "inv":
        return 60.0 / st.feed * np.diff(np.r_[0.0, frac])
    per_min = st.feed * (st.spindle_rpm if st.feed_mode == "pr" else 1.0)
    return seg / per_min * 60.0 if per_min > 0 else np.full(len(pts), np.nan)


def _records(text: str, reader: _Reader):
    """Logical records ``(line, MAJOR, params, text)`` of a CL text.

    ``$$`` comments go to ``reader.comments``; a line ending in ``$`` continues.
    """
    pending, start = "", None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        head = line.lstrip().upper()
        is_text = head.startswith(_TEXT_RECORDS)
        if not is_text and "$$" in line:
            k = line.index("$$")
            c = line[k + 2:].strip()
            if c:
                reader.comments.append((lineno, c))
            line = line[:k].rstrip()
        if not is_text and line.endswith("$"):
            if start is None:
                start = lineno
            pending += line[:-1] + " "
            continue
        if start is not None:
            line, lineno_rec = pending + line, start
            pending, start = "", None
        else:
            lineno_rec = lineno
        body = line.strip()
        if not body or body == "%":
            continue
        yield (lineno_rec, *_split(body))
    if start is not None:
        raise reader.err("the record continues ($) past the end of the file", start, "$")


def _split(body: str) -> tuple[str, list[str], str]:
    """``(MAJOR, params, text)`` of one record body."""
    upper = body.upper()
    for t in _TEXT_RECORDS:
        if upper.startswith(t) and (len(body) == len(t) or not body[len(t)].isalnum()):
            rest = body[len(t):].lstrip()
            rest = rest.removeprefix("/")
            return t, [], rest.strip().strip("'\"")
    if "/" in body:
        major, _, rest = body.partition("/")
        params = rest.split(",")
        if params and params[-1].strip() == "":
            params = params[:-1] if len(params) > 1 else []
    else:
        major, params = body, []
    major = " ".join(major.upper().split())
    return major, params, ""


def parse_cl(text: str, *, source: str = "<text>", unknown: str = "error",
             arc_tol: float = ARC_CHORD_TOL) -> ExternalToolpath:
    """Read CL data from a string; see :func:`read_cl`."""
    if not isinstance(text, str):
        raise InputError(f"text must be a str; received {type(text).__name__}")
    if "\x00" in text:
        raise CLFileError("the text holds NUL characters: a binary file, not CL data", source=source)
    return _Reader(source, unknown, float(arc_tol)).run(text)


def read_cl(path, *, unknown: str = "error", arc_tol: float = ARC_CHORD_TOL) -> ExternalToolpath:
    """Read an APT CL (CLSF) file.

    Parameters
    ----------
    path : str or Path
    unknown : {"error", "warn"}
        What an unknown major word does: fail (the default: it could be a motion) or
        go to the warnings with its line.
    arc_tol : float
        Chord tolerance (mm) of the polyline that replaces a ``CIRCLE`` move.

    Returns
    -------
    ExternalToolpath
        ``form == "cl"``; tips and axes as written (inches converted to mm).

    Raises
    ------
    CLFileError
        Naming the line and the record or field at fault.
    MissingFileError
        If the file does not exist.
    """
    text, name = read_text(path, CLFileError)
    return parse_cl(text, source=name, unknown=unknown, arc_tol=arc_tol)


# --- writing ----------------------------------------------------------------------------
def _f(v: float, decimals: int) -> str:
    return f"{round(float(v), decimals) + 0.0:.{decimals}f}"


def _cl_lines(tips, axes, rapid, feeds, *, partno: str, tool: ToolInfo | None, spindle_rpm,
              comments=(), decimals: int = 6, vec_decimals: int = 9, tool_at=None) -> list[str]:
    """CL records of the points; ``tool_at`` (row -> ToolInfo) loads another tool before a row."""
    out = [f"PARTNO {partno}", "UNITS/MM", "MULTAX/ON"]
    out += [f"PPRINT {c}" for c in comments]

    def load(t):
        if t.diameter is not None:
            out.append(f"CUTTER/{_f(t.diameter, decimals)},{_f(t.corner_radius or 0.0, decimals)}")
        out.append(f"LOADTL/{int(t.number or 0)}")

    if tool is not None:
        load(tool)
    if spindle_rpm is not None:
        out.append(f"SPINDL/RPM,{_f(spindle_rpm, 1)},CLW")
    last_feed = None
    tool_at = tool_at or {}
    for i, (p, a, r, f) in enumerate(zip(tips, axes, rapid, feeds)):
        if i in tool_at:
            load(tool_at[i])
            last_feed = None
        if r:
            out.append("RAPID")
        elif f is not None and np.isfinite(f) and (last_feed is None or abs(f - last_feed) > 1e-9 * f):
            out.append(f"FEDRAT/MMPM,{_f(f, 6)}")
            last_feed = f
        out.append("GOTO/" + ",".join([_f(x, decimals) for x in p] + [_f(x, vec_decimals) for x in a]))
    out += ["END", "FINI"]
    return out


def write_cl(program, *, cutter: tuple[float, float] | None = None, feeds: str = "programmed",
             decimals: int = 6) -> str:
    """A plan's program as APT CL data (the motion every G-code post writes).

    The moves of :func:`orient_opt.post.build_motion` that have a tip in workpiece
    coordinates become ``GOTO/x,y,z,i,j,k`` records: approach, retract and link
    points after ``RAPID``, the plunges and cut poses at the feed.  The safe start
    and end (moves in machine coordinates) have no CL form and are left out; a
    comment says so.

    Parameters
    ----------
    program : orient_opt.post.ProgramData
    cutter : (diameter, corner_radius) or None
        Written as ``CUTTER/d,r`` (ProgramData holds only the tool's description).
    feeds : {"programmed", "scheduled"}
        ``FEDRAT`` of every cut: the programmed tip feed (the cap the plan was made
        with), or each block's scheduled tip feed (tip length over its time).
    decimals : int
        Decimals of the coordinates (vectors get three more).

    Returns
    -------
    str
        The CL text, ending with a newline.
    """
    from ..post import build_motion
    from ..post import program as pg

    if feeds not in ("programmed", "scheduled"):
        raise InputError(f"feeds must be 'programmed' or 'scheduled'; received {feeds!r}")
    motion = build_motion(program)
    keep = np.all(np.isfinite(motion.tips), axis=1)
    tips, axes, kind, time_s = motion.tips[keep], motion.axes[keep], motion.kind[keep], motion.time_s[keep]
    rapid = ~np.isin(kind, pg.FEED_KINDS)
    seg = np.r_[0.0, np.linalg.norm(np.diff(tips, axis=0), axis=1)]
    if feeds == "scheduled":
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where((time_s > 0) & (seg > 1e-9), seg / time_s * 60.0, program.feed_mm_min)
    else:
        f = np.full(len(tips), program.feed_mm_min)
    d, r = cutter if cutter is not None else (None, None)
    tool = ToolInfo(number=program.tool_number, name=program.tool, diameter=d, corner_radius=r)
    lines = _cl_lines(tips, axes, rapid, f, partno=program.job_name, tool=tool,
                      spindle_rpm=program.spindle_rpm, decimals=decimals, vec_decimals=decimals + 3,
                      comments=(f"orient_opt plan of job {program.job_name} on {program.machine.name}",
                                f"tool T{program.tool_number} {program.tool}"[:200],
                                "safe start and end in machine coordinates are not written"))
    return "\n".join(lines) + "\n"


def toolpath_to_cl(toolpath: ExternalToolpath, *, partno: str = "orient_opt", decimals: int = 6) -> str:
    """An :class:`ExternalToolpath` as CL data (tips, axes, rapids, feeds, first tool).

    A break becomes a ``GOHOME`` before the point (the motion there is unknown).
    """
    tp = toolpath
    tool = tp.tools[tp.tool_index[0]] if tp.tools and tp.tool_index[0] >= 0 else None
    rpm = float(tp.spindle_rpm[0]) if np.isfinite(tp.spindle_rpm[0]) else None
    lines = _cl_lines(tp.tips, tp.tool_axes, tp.rapid | tp.breaks, tp.feeds, partno=partno, tool=tool,
                      spindle_rpm=rpm, decimals=decimals, vec_decimals=decimals + 3)
    out, k = [], 0
    for ln in lines:
        if ln.startswith("GOTO/"):
            if k > 0 and tp.breaks[k]:
                # GOHOME belongs before the RAPID that precedes this GOTO
                j = len(out) - 1 if out and out[-1] == "RAPID" else len(out)
                out.insert(j, "GOHOME")
            k += 1
        out.append(ln)
    return "\n".join(out) + "\n"

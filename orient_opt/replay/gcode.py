"""A motion reader for the programs orient_opt writes, one per dialect family.

It reads only what moves the machine and hands it on as :class:`Block` s, in program
order; it knows the dialects' motion words, not their setup codes (those it skips).
Written here rather than shared with the posts (or a general G-code reader) so that
the replay reads what the program says, not what the post meant to write.

Spaces of a block's target:

``"joint"``
    Joint values: ``X Y Z`` mm and the two rotary letters in degrees (LinuxCNC
    identity kinematics; rotary-only moves before TCP is on).
``"machine-z"``
    Only the Z joint, in machine coordinates (``G53``, ``SUPA``, ``M91``).
``"work"``
    Tool-centre-point control: the tip ``X Y Z`` in workpiece coordinates, with the
    rotary joints in degrees (``orientation="angles"``) or the unit tool vector
    (``orientation="vector"``).

Words not given keep their last value (modal axes); a target with a word never given
is incomplete (``NaN``), and the replay starts where every axis is known.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import ReplayError

#: dialect -> family of its motion syntax
FAMILIES = {"linuxcnc-joint": "iso-joint", "linuxcnc-tcp": "iso-tcp-lcnc", "fanuc-g43.4": "iso-tcp",
            "fanuc-g43.5": "iso-tcp-vector", "siemens-traori": "siemens", "heidenhain-tcpm": "heidenhain"}


@dataclass(frozen=True)
class Block:
    """One move.

    Attributes
    ----------
    line : int
        1-based line number in the program.
    rapid : bool
        ``G0`` / ``FMAX`` (else a feed move).
    space : str
        ``"joint"``, ``"machine-z"`` or ``"work"`` (see the module docstring).
    values : (5,) float
        ``"joint"``: X Y Z mm and the rotaries in degrees; ``"machine-z"``: only index
        2 is meaningful; ``"work"``: tip X Y Z then the rotaries in degrees (NaN for a
        vector dialect).
    vector : (3,) float or None
        Unit tool vector of a vector dialect's work move.
    """

    line: int
    rapid: bool
    space: str
    values: np.ndarray
    vector: np.ndarray | None = None


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_ISO_WORD = re.compile(rf"([A-Z])\s*({_NUM})")


def _strip_iso(line: str) -> str:
    return _strip(re.sub(r"\([^)]*\)", " ", line))


def _strip(line: str) -> str:
    """The line without its ``;`` comment, upper case."""
    return line.split(";", 1)[0].upper().strip()


def _strip_heidenhain(line: str) -> str:
    return re.sub(r"^\d+\s+", "", _strip(line))      # without its block number


def _lines(text, clean):
    """``(lineno, line)`` of each line of ``text`` that ``clean`` leaves non-empty."""
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = clean(raw)
        if line:
            yield lineno, line


def _number(text, lineno, word):
    try:
        return float(text)
    except ValueError:
        raise ReplayError(f"line {lineno}: word {word}: not a number: {text!r}") from None


def _machine_z(lineno, rapid, axes, z, code):
    """The block of a machine-coordinate move (``G53`` / ``SUPA`` / ``M91``): Z only."""
    if set(axes) != {z}:
        raise ReplayError(f"line {lineno}: {code} moves other than {z} are not modelled")
    return Block(lineno, rapid, "machine-z", np.array([np.nan, np.nan, axes[z], np.nan, np.nan]))


class _Modal:
    """What a reader carries from block to block: the motion mode (G0 / G1), whether
    tool-centre-point control is on, and the last value of every axis word and tool
    vector component (modal words; NaN until given)."""

    def __init__(self):
        self.motion = None
        self.tcp = False
        self.last = np.full(5, np.nan)
        self.vec = np.full(3, np.nan)

    def rapid(self, lineno) -> bool:
        """Whether the block at ``lineno`` is a rapid; axis words need a G0 / G1 first."""
        if self.motion is None:
            raise ReplayError(f"line {lineno}: axis words before any G0/G1")
        return self.motion == 0


def _keep(values, names, axes) -> None:
    """``values[i] = axes[names[i]]`` for the words ``axes`` gives."""
    for i, a in enumerate(names):
        if a in axes:
            values[i] = axes[a]


def _rotary_joint(lineno, rapid, axes, letters, tcp_code):
    """The block of a move before tool-centre-point control is on: rotary joints only."""
    if set(axes) & set(letters[:3]):
        raise ReplayError(f"line {lineno}: linear axis words without {tcp_code}")
    rot = np.full(5, np.nan)
    _keep(rot[3:], letters[3:], axes)
    return Block(lineno, rapid, "joint", rot)


def read_motion(text: str, dialect: str, axis_names) -> list[Block]:
    """The moves of a program of ``dialect``.

    Parameters
    ----------
    text : str
        The program.
    dialect : str
        One of :data:`FAMILIES` (``orient-opt dialects``).
    axis_names : sequence of 5 str
        The machine's letters (``X Y Z A C`` or ``X Y Z B C``).

    Raises
    ------
    ReplayError
        Unknown dialect, or a motion block with an unreadable word.
    """
    if dialect not in FAMILIES:
        raise ReplayError(f"dialect must be one of {sorted(FAMILIES)}; received {dialect!r}")
    letters = [a.upper() for a in axis_names]
    fam = FAMILIES[dialect]
    if fam.startswith("iso"):
        return _read_iso(text, letters, fam)
    if fam == "siemens":
        return _read_siemens(text, letters)
    return _read_heidenhain(text, letters)


def _read_iso(text, letters, fam):
    blocks, m = [], _Modal()
    for lineno, line in _lines(text, _strip_iso):
        if line.startswith("%") or re.match(r"^O\d", line):
            continue
        words = _ISO_WORD.findall(line)
        g = [_number(v, lineno, "G") for k, v in words if k == "G"]
        machine = 53.0 in g
        for code in g:
            if code in (0.0, 1.0):
                m.motion = code
            elif code in (43.0, 43.4, 43.5) and fam != "iso-joint":
                if not m.tcp:
                    m.last[:3] = np.nan      # joint values until here, tip values from here on
                m.tcp = True
            elif code == 49.0:
                m.tcp = False
            elif code in (2.0, 3.0):
                raise ReplayError(f"line {lineno}: circular moves (G{code:g}) are not modelled")
        axes = {k: _number(v, lineno, k) for k, v in words if k in letters or k in "IJK"}
        if not axes:
            continue
        rapid = m.rapid(lineno)
        if machine:
            blocks.append(_machine_z(lineno, rapid, axes, letters[2], "G53"))
            continue
        space = "work" if m.tcp else "joint"
        # LinuxCNC's TCP program moves in identity kinematics before its switch to TCP
        joint_ok = fam in ("iso-joint", "iso-tcp-lcnc")
        if space == "joint" and not joint_ok and set(axes) & set(letters[:3]):
            raise ReplayError(f"line {lineno}: linear axis words without tool centre point control")
        _keep(m.last, letters, axes)
        if fam == "iso-tcp-vector" and space == "work":
            _keep(m.vec, "IJK", axes)
            v = m.vec / np.linalg.norm(m.vec)
            blocks.append(Block(lineno, rapid, "work", np.r_[m.last[:3], np.nan, np.nan], v))
        else:
            blocks.append(Block(lineno, rapid, space, m.last.copy()))
        if space == "joint" and not joint_ok:
            m.last[:3] = np.nan      # positions under TCP are tip, not joint, values
    return blocks


_SIEMENS_WORD = re.compile(rf"\b(A3|B3|C3|[XYZAB]|C)\s*=?\s*({_NUM})")


def _read_siemens(text, letters):
    blocks, m = [], _Modal()
    for lineno, line in _lines(text, _strip):
        if line.startswith("MSG"):
            continue
        toks = line.split()
        if "TRAORI" in toks:
            m.tcp = True
        if "TRAFOOF" in toks:
            m.tcp = False
        for t in toks:
            if t in ("G0", "G00"):
                m.motion = 0
            elif t in ("G1", "G01"):
                m.motion = 1
        words = {k: _number(v, lineno, k) for k, v in _SIEMENS_WORD.findall(line)}
        axes = {k: v for k, v in words.items() if k in letters or k in ("A3", "B3", "C3")}
        if not axes:
            continue
        rapid = m.rapid(lineno)
        if "SUPA" in toks:
            blocks.append(_machine_z(lineno, rapid, axes, "Z", "SUPA"))
            continue
        if m.tcp:
            _keep(m.last, "XYZ", axes)
            _keep(m.vec, ("A3", "B3", "C3"), axes)
            blocks.append(Block(lineno, rapid, "work", np.r_[m.last[:3], np.nan, np.nan],
                                m.vec / np.linalg.norm(m.vec)))
        else:
            blocks.append(_rotary_joint(lineno, rapid, axes, letters, "TRAORI"))
    return blocks


_HH_WORD = re.compile(rf"\b([XYZABC])\s*({_NUM})")


def _read_heidenhain(text, letters):
    blocks, m = [], _Modal()
    for lineno, line in _lines(text, _strip_heidenhain):
        if line.startswith(("FUNCTION TCPM", "FUNCTION RESET TCPM")):
            m.tcp = line.startswith("FUNCTION TCPM")
            continue
        if not line.startswith("L "):
            continue
        body = line[2:]
        toks = body.split()
        rapid = "FMAX" in toks
        axes = {k: _number(v, lineno, k) for k, v in _HH_WORD.findall(body)}
        if not axes:
            continue
        if "M91" in toks:
            blocks.append(_machine_z(lineno, rapid, axes, letters[2], "M91"))
            continue
        if not m.tcp:
            blocks.append(_rotary_joint(lineno, rapid, axes, letters, "FUNCTION TCPM"))
            continue
        _keep(m.last, letters, axes)
        blocks.append(Block(lineno, rapid, "work", m.last.copy()))
    return blocks

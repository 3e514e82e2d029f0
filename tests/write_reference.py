"""The writers as they were at s17-start, value by value: the reference the fast ones match.

Each class is a dialect with the hooks that now format every move at once put back to
their per-move form (the word functions of one row, ``fmt`` / ``fmt_sig`` of one value).
"""

from __future__ import annotations

from orient_opt.post import get_dialect
from orient_opt.post._base import fmt, fmt_sig
from orient_opt.post.fanuc_g43_4 import FanucG434
from orient_opt.post.fanuc_g43_5 import FanucG435
from orient_opt.post.heidenhain_tcpm import HeidenhainTCPM, heidenhain_words
from orient_opt.post.linuxcnc_joint import LinuxCNCJoint, joint_words
from orient_opt.post.linuxcnc_tcp import LinuxCNCTCP, tcp_words
from orient_opt.post.siemens_traori import SiemensTraori, vector_words


def _cut(self, st, mv):
    p = st.program
    f = fmt(p.feed_mm_min if p.block_feeds is None else p.block_feeds[mv.pose - 1], 3)
    line = f"G1 {self.motion_words(st, mv)}"
    if st.modal.get("feed") != f:
        st.modal["feed"] = f
        line += f" F{f}"
    return [line]


class RefJoint(LinuxCNCJoint):
    def _feed(self, st, mv):
        out = []
        if not st.modal.get("g93"):
            out.append("G93")
            st.modal["g93"] = True
        return out + [f"G1 {joint_words(st.letters, mv.joints)} F{fmt_sig(60.0 / mv.time_s)}"]

    def motion_words(self, st, mv):
        return joint_words(st.letters, mv.joints)


class RefTCP(LinuxCNCTCP):
    def motion_words(self, st, mv):
        return tcp_words(st.letters, mv.tip, mv.joints)

    def cut(self, st, mv):
        return self._stopped(st, mv, _cut(self, st, mv))


class RefFanuc434(FanucG434):
    def motion_words(self, st, mv):
        return self.words(st.letters, mv.tip, mv.axis, mv.joints)

    cut = _cut


class RefFanuc435(FanucG435):
    motion_words = RefFanuc434.motion_words
    cut = _cut


class RefSiemens(SiemensTraori):
    def motion_words(self, st, mv):
        return vector_words(mv.tip, mv.axis)

    cut = _cut


class RefHeidenhain(HeidenhainTCPM):
    def rapid(self, st, mv):
        return [f"L {heidenhain_words(st.letters, mv.tip, mv.joints)} R0 FMAX"]

    def plunge(self, st, mv):
        return [f"L {heidenhain_words(st.letters, mv.tip, mv.joints)} R0 F{fmt(st.program.plunge_mm_min, 3)}"]

    def cut(self, st, mv):
        return [f"L {heidenhain_words(st.letters, mv.tip, mv.joints)} R0 F{fmt(st.program.feed_mm_min, 3)}"]


REFERENCE = {c.name: c() for c in (RefJoint, RefTCP, RefFanuc434, RefFanuc435, RefSiemens, RefHeidenhain)}
assert set(REFERENCE) == set(get_dialect(n).name for n in REFERENCE)


def reference_program(program, dialect: str, verify: bool = True) -> str:
    """The program text of ``dialect`` written move by move, value by value."""
    return REFERENCE[dialect].render(program, verify=verify)

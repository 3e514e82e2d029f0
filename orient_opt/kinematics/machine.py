"""Five-axis machine kinematics: one batched interface over several machine families.

Conventions (ARCHITECTURE.md):

* ``joints`` are ``(N, 5)``: X, Y, Z in mm, then rotary1 (the *tilt*, A or B) and
  rotary2 (the *rotary*, C) in **radians**.  ``machine.axis_names`` gives the letters.
* ``tip (N, 3)`` is the tool tip in workpiece coordinates (the C-table frame for the
  families with a rotary table), ``axis (N, 3)`` the unit vector tip -> spindle.
* Each rotary joint value ``q`` relates to the geometric rotation angle by
  ``angle = sense * q`` (``rotary_sense`` of +1 or -1 per axis), so both senses of
  rotation of a real machine are one parameter.

Every family has a tool axis of the form (geometric angles ``t`` = tilt, ``p`` = rotary)::

    K(t, p) = Rz(sigma * p) @ (d_x sin t, d_y sin t, cos t)

with a fixed horizontal unit direction ``d`` and ``sigma = +-1`` per family, so the
inverse orientation problem has the closed form (DESIGN.md §5, paper §4)::

    branch 0:  t =  arccos(Kz),  p = sigma * (atan2(Ky, Kx) - atan2(d_y, d_x))
    branch 1:  t' = -t,          p' = p + pi

Families (``kind`` / class):

``table-table`` (:class:`TableTableAC` = LinuxCNC ``xyzac-trt-kins``, :class:`TableTableBC`
= ``xyzbc-trt-kins``)
    Spindle fixed along machine +Z; the tilt table (A about X or B about Y) carries the
    rotary table C.  ``P = Rt(t) (Rz(p) Q - D) + D + (0, 0, tool_length)`` with
    ``D = offsets`` the tilt pivot relative to the C-table origin (LinuxCNC
    ``x/y/z-offset``).  The linear joints place the spindle gauge point; the tool hangs
    ``tool_length`` below it and never turns, so the tool length is a constant Z shift.
    (LinuxCNC's ``xyzac-trt-kins`` adds its tool offset to the Z offset *and* receives
    the world Z shifted by the same offset under ``G43``: the same joints.)  For A/C and
    the tool length ``l`` this expands to DESIGN.md §5::

        Px = cC Qx - sC Qy
        Py = sC cA Qx + cC cA Qy - sA Qz - cA Dy + sA Dz + Dy
        Pz = sC sA Qx + cC sA Qy + cA Qz - sA Dy - cA Dz + Dz + l

``head-head`` (:class:`HeadHeadAC`, :class:`HeadHeadBC`)
    Table fixed; the C head rotates about machine Z and carries the tilting head (A about
    X or B about Y).  The linear joints position the pivot (the intersection of the two
    rotary axes): ``Q = P + Rz(p) Rt(t) v``, ``v = (ox, oy, -(oz + tool_length))`` with
    ``offsets = (ox, oy, oz)``, ``oz`` the pivot length (pivot to spindle gauge line).

``head-table`` (:class:`HeadTableBC`, :class:`HeadTableAC`)
    Tilt in the head (B about Y, or A about X), C in the table:
    ``Rz(p) Q = P + Rt(t) v`` with ``v`` as for head-head.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from .._validate import as_float_array
from ..errors import MachineError, ShapeError
from .branch import select_branch as _select_branch
from .inputs import (AXIS_NORM_TOL, TWO_PI, check_axis, check_joints, check_rotary,  # noqa: F401 - re-exported
                     check_tip, wrap_angle)


# ---- elementary rotations applied to (N, 3) vectors -------------------------------------
def _rot_x(v, c, s):
    return np.stack([v[:, 0], c * v[:, 1] - s * v[:, 2], s * v[:, 1] + c * v[:, 2]], axis=1)


def _rot_y(v, c, s):
    return np.stack([c * v[:, 0] + s * v[:, 2], v[:, 1], -s * v[:, 0] + c * v[:, 2]], axis=1)


def _rot_z(v, c, s):
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def _vec5(name, value, *, positive=False, allow_none=False):
    if value is None and allow_none:
        return None
    a = as_float_array(name, value)
    if a.shape != (5,):
        raise MachineError(f"{name} must hold 5 values (X, Y, Z, rotary1, rotary2); "
                           f"received shape {a.shape}")
    if positive and np.any(a <= 0):
        i = int(np.flatnonzero(a <= 0)[0])
        raise MachineError(f"{name} must be > 0 for every axis; received {a[i]} for axis {i}")
    return a


@dataclass(frozen=True, eq=False)
class Machine:
    """A five-axis machine: limits, senses, offsets and the batched kinematics.

    Use a family subclass (or :func:`orient_opt.kinematics.load_machine`).  All arrays
    are in mm and radians; ``*_deg`` properties give degrees for people.

    Parameters
    ----------
    name : str
    axis_names : tuple of 5 str
        e.g. ``("X", "Y", "Z", "A", "C")``.
    position_min, position_max : (5,) float
        Joint limits, mm and rad.  ``min <= max`` required.
    velocity, acceleration : (5,) float
        Per-axis limits (mm/s, rad/s; mm/s², rad/s²), > 0.
    jerk : (5,) float or None
    rotary_sense : (2,) of +-1
        Sense of rotation of (rotary1, rotary2): geometric angle = sense * joint value.
    offsets : (3,) float
        Family-specific pivot offsets in mm (see the module docstring).
    tool_length : float
        mm; enters the kinematics of every family (see the module docstring).
    continuous : (2,) bool or None
        Rotary axes treated as endless (unwrapped freely, e.g. C +-36000 deg).  Default:
        an axis whose range spans at least 10 turns.
    description : str
    servo_period_s : float
        Controller servo (interpolation) period, s (LinuxCNC sim: 1 ms).
    controller : dict of str to str
        What the machine's controller needs from a program, for the posts: the
        program words that select its joint-space (``"joint_mode"``) and its
        tool-centre-point (``"tcp_mode"``) kinematics, e.g. the switchkins M-codes
        ``M429`` / ``M428`` of the LinuxCNC xyzac-trt configuration.  Empty: none known.
    """

    name: str
    axis_names: tuple
    position_min: np.ndarray
    position_max: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray | None = None
    rotary_sense: np.ndarray = field(default_factory=lambda: np.ones(2))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tool_length: float = 0.0
    continuous: np.ndarray | None = None
    description: str = ""
    servo_period_s: float = 0.001
    controller: dict = field(default_factory=dict)

    kind: ClassVar[str] = ""
    family: ClassVar[str] = ""
    tilt_letter: ClassVar[str] = "A"
    _tilt_axis: ClassVar[str] = "x"      # rotation axis of rotary1: "x" (A) or "y" (B)
    _sigma: ClassVar[float] = -1.0       # K = Rz(sigma p) (d sin t, cos t)
    _d: ClassVar[tuple] = (0.0, 1.0)

    linear_axes_index: ClassVar[tuple] = (0, 1, 2)
    rotary_axes_index: ClassVar[tuple] = (3, 4)

    def __init_subclass__(cls, *, family: str = "", tilt: str = "A", sigma: float = -1.0,
                          d: tuple = (0.0, 1.0), **kwargs):
        """A family class gives its geometry in its class line: ``family``, the letter of
        rotary1 ``tilt`` (``"A"`` turns about x, ``"B"`` about y) and the axis map's
        ``K = Rz(sigma p) (d sin t, cos t)``."""
        super().__init_subclass__(**kwargs)
        if family:
            cls.family, cls.tilt_letter, cls._tilt_axis = family, tilt, {"A": "x", "B": "y"}[tilt]
            cls._sigma, cls._d = float(sigma), tuple(float(x) for x in d)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if type(self) is Machine:
            raise MachineError("Machine is abstract; use a family class such as TableTableAC "
                               "or load_machine(name)")
        names = tuple(str(a) for a in self.axis_names)
        want = ("X", "Y", "Z", self.tilt_letter, "C")
        if len(names) != 5:
            raise MachineError(f"axis_names must name 5 axes {want}; received {self.axis_names!r}")
        set_("axis_names", names)
        lo = _vec5("position_min", self.position_min)
        hi = _vec5("position_max", self.position_max)
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            raise MachineError(
                f"position_min must be <= position_max; received min {lo[i]:g} > max {hi[i]:g} "
                f"for axis {names[i]} (units mm / rad)")
        set_("position_min", lo)
        set_("position_max", hi)
        set_("velocity", _vec5("velocity", self.velocity, positive=True))
        set_("acceleration", _vec5("acceleration", self.acceleration, positive=True))
        set_("jerk", _vec5("jerk", self.jerk, positive=True, allow_none=True))
        sense = as_float_array("rotary_sense", self.rotary_sense)
        if sense.shape != (2,) or not np.all(np.isin(sense, (-1.0, 1.0))):
            raise MachineError(f"rotary_sense must be two values of +1 or -1; received {sense.tolist()}")
        set_("rotary_sense", sense)
        off = as_float_array("offsets", self.offsets)
        if off.shape != (3,):
            raise MachineError(f"offsets must hold 3 values (x, y, z offset, mm); received shape "
                               f"{off.shape}: {off.tolist()}")
        set_("offsets", off)
        tl = as_float_array("tool_length", self.tool_length)
        if tl.shape != ():
            raise MachineError(f"tool_length must be a number (mm); received {self.tool_length!r}")
        set_("tool_length", float(tl))
        span = hi[3:] - lo[3:]
        if self.continuous is None:
            cont = span >= 10 * TWO_PI
        else:
            cont = np.asarray(self.continuous, dtype=bool)
            if cont.shape != (2,):
                raise MachineError(f"continuous must be two booleans; received {self.continuous!r}")
        if np.any(cont & (span < TWO_PI)):
            i = int(np.flatnonzero(cont & (span < TWO_PI))[0])
            raise MachineError(f"continuous rotary axis {names[3 + i]} needs a range of at least "
                               f"360 deg; received {np.degrees(span[i]):g} deg")
        set_("continuous", cont)
        set_("description", str(self.description))
        sp = as_float_array("servo_period_s", self.servo_period_s)
        if sp.shape != () or not sp > 0:
            raise MachineError(f"servo_period_s must be a number > 0 (seconds); received "
                               f"{self.servo_period_s!r}")
        set_("servo_period_s", float(sp))
        if not isinstance(self.controller, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in self.controller.items()):
            raise MachineError(f"controller must be a table of program words (str -> str); "
                               f"received {self.controller!r}")
        set_("controller", dict(self.controller))

    # ---- convenience -------------------------------------------------------------------
    @property
    def rotary_min(self) -> np.ndarray:
        return self.position_min[3:].copy()

    @property
    def rotary_max(self) -> np.ndarray:
        return self.position_max[3:].copy()

    @property
    def position_min_deg(self) -> np.ndarray:
        """Limits for people: mm for X, Y, Z and degrees for the rotary axes."""
        return np.concatenate([self.position_min[:3], np.degrees(self.position_min[3:])])

    @property
    def position_max_deg(self) -> np.ndarray:
        return np.concatenate([self.position_max[:3], np.degrees(self.position_max[3:])])

    def with_(self, **changes) -> "Machine":
        """A copy with some fields replaced (internal units)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Human-unit description (mm, degrees) for reports / ``plan.json``."""
        d = {"name": self.name, "kind": self.kind, "family": self.family,
             "axis_names": list(self.axis_names),
             "position_min": self.position_min_deg.tolist(),
             "position_max": self.position_max_deg.tolist(),
             "velocity": np.concatenate([self.velocity[:3], np.degrees(self.velocity[3:])]).tolist(),
             "acceleration": np.concatenate([self.acceleration[:3],
                                             np.degrees(self.acceleration[3:])]).tolist(),
             "jerk": None if self.jerk is None else
             np.concatenate([self.jerk[:3], np.degrees(self.jerk[3:])]).tolist(),
             "units": "mm, mm/s, mm/s^2 for X Y Z; deg, deg/s, deg/s^2 for the rotary axes",
             "rotary_sense": self.rotary_sense.astype(int).tolist(),
             "continuous": self.continuous.tolist(),
             "offsets_mm": self.offsets.tolist(), "tool_length_mm": self.tool_length,
             "servo_period_s": self.servo_period_s,
             "description": self.description}
        return d

    def within_limits(self, joints, tol: float = 1e-9) -> np.ndarray:
        """``(N,) bool``: every joint of the pose inside ``[position_min, position_max]``."""
        q = check_joints(joints)
        return np.all((q >= self.position_min - tol) & (q <= self.position_max + tol), axis=1)

    # ---- geometric angles <-> joint values ----------------------------------------------
    def _geo(self, rotary):
        return rotary[:, 0] * self.rotary_sense[0], rotary[:, 1] * self.rotary_sense[1]

    @staticmethod
    def _trig(t, p):
        """``(cos t, sin t, cos p, sin p)``, computed once per call and shared."""
        return np.cos(t), np.sin(t), np.cos(p), np.sin(p)

    def _geo_axis(self, t, p):
        return self._axis_tr(self._trig(t, p))

    def _axis_tr(self, tr):
        ct, st, cp, sp = tr
        w = np.stack([self._d[0] * st, self._d[1] * st, ct], axis=1)
        return _rot_z(w, cp, self._sigma * sp)

    def _rot_tilt(self, v, c, s):
        return (_rot_x if self._tilt_axis == "x" else _rot_y)(v, c, s)

    # ---- public kinematics -------------------------------------------------------------
    def axis_from_rotary(self, rotary) -> np.ndarray:
        """Tool axis in workpiece coordinates for rotary joint values.

        Parameters
        ----------
        rotary : (N, 2) float
            (rotary1, rotary2) in radians.

        Returns
        -------
        axis : (N, 3) float
            Unit vectors tip -> spindle.
        """
        r = check_rotary(rotary)
        return self._geo_axis(*self._geo(r))

    def axis_jacobian(self, rotary) -> np.ndarray:
        """Analytic ``d axis / d (rotary1, rotary2)``.

        With ``K = Rz(sigma p) w(t)``: ``dK/dt = Rz(sigma p) (d cos t, -sin t)`` and
        ``dK/dp = sigma * e_z x K``; each column times the axis's sense.

        Parameters
        ----------
        rotary : (N, 2) float

        Returns
        -------
        jac : (N, 3, 2) float
        """
        return self.axis_derivatives(rotary, order=1)[1]

    def axis_hessian(self, rotary) -> np.ndarray:
        """Analytic second derivatives ``d2 axis / d rotary_i d rotary_j``.

        With ``K = Rz(sigma p) w(t)`` and ``w'' = -w``: ``d2K/dt2 = -K``,
        ``d2K/dt dp = sigma e_z x dK/dt`` and ``d2K/dp2 = -(K_x, K_y, 0)``; entry
        ``(i, j)`` times the senses of axes i and j.

        Parameters
        ----------
        rotary : (N, 2) float

        Returns
        -------
        hess : (N, 3, 2, 2) float
            Symmetric in the last two indices.
        """
        return self.axis_derivatives(rotary, order=2)[2]

    def axis_derivatives(self, rotary, order: int = 2):
        """The axis and its first ``order`` derivatives (0, 1 or 2) in one pass over the
        trigonometry (what :meth:`axis_from_rotary`, :meth:`axis_jacobian` and
        :meth:`axis_hessian` return; the optimizer's SQP needs all three per iterate).

        Parameters
        ----------
        rotary : (N, 2) float
        order : int

        Returns
        -------
        tuple
            ``axis (N, 3)``, then ``jac (N, 3, 2)`` for ``order >= 1``, then
            ``hess (N, 3, 2, 2)`` for ``order == 2``.
        """
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2; received {order!r}")
        r = check_rotary(rotary)
        t, p = self._geo(r)
        tr = self._trig(t, p)
        k = self._axis_tr(tr)
        ct, st, cp, sp = tr
        c, s = cp, self._sigma * sp                       # cos, sin of sigma p
        if order == 0:
            return (k,)
        n = len(k)
        zero = np.zeros(n)
        s1, s2 = self.rotary_sense
        dk_dt = _rot_z(np.stack([self._d[0] * ct, self._d[1] * ct, -st], axis=1), c, s)
        jac = np.empty((n, 3, 2))
        jac[:, :, 0] = dk_dt * s1
        jac[:, 0, 1] = -self._sigma * s2 * k[:, 1]
        jac[:, 1, 1] = self._sigma * s2 * k[:, 0]
        jac[:, 2, 1] = 0.0
        if order == 1:
            return k, jac
        hess = np.empty((n, 3, 2, 2))
        hess[:, :, 0, 0] = -k
        hess[:, :, 0, 1] = hess[:, :, 1, 0] = (s1 * s2 * self._sigma) * np.stack(
            [-dk_dt[:, 1], dk_dt[:, 0], zero], axis=1)
        hess[:, :, 1, 1] = -np.stack([k[:, 0], k[:, 1], zero], axis=1)
        return k, jac, hess

    def rotary_from_axis(self, axis) -> np.ndarray:
        """Both orientation solutions ``(N, 2, 2)`` (branch, (rotary1, rotary2)) for unit axes.

        Branch 0 has the geometric tilt in ``[0, pi]``, branch 1 its mirror
        ``(-t, p + pi)``.  Rotary values are wrapped to ``(-pi, pi]``.  At the pole
        (axis parallel to the C axis) the rotary angle is undetermined and returned as
        ``atan2(0, 0)``-based (0 before the offset of the family direction).
        """
        k = check_axis(axis)
        # atan2(|K_xy|, K_z) == arccos(K_z), but keeps full precision near the pole
        t = np.arctan2(np.hypot(k[:, 0], k[:, 1]), k[:, 2])
        p = self._sigma * (np.arctan2(k[:, 1], k[:, 0]) - np.arctan2(self._d[1], self._d[0]))
        s1, s2 = self.rotary_sense
        out = np.empty((len(k), 2, 2))
        out[:, 0, 0] = s1 * t
        out[:, 0, 1] = wrap_angle(s2 * p)
        out[:, 1, 0] = -s1 * t
        out[:, 1, 1] = wrap_angle(s2 * (p + np.pi))
        return out

    def best_tilt(self, axis, rotary2) -> np.ndarray:
        """Rotary1 (joint value) that brings the axis closest to ``axis`` with rotary2 fixed.

        ``max_t K(t, p) . k = sin t (Rz(sigma p) d) . k_xy + cos t k_z`` gives
        ``t = atan2((Rz(sigma p) d) . k_xy, k_z)``.  Used inside the singular cone.

        Parameters
        ----------
        axis : (N, 3) float
        rotary2 : (N,) float
        """
        k = check_axis(axis)
        p = np.asarray(rotary2, dtype=float) * self.rotary_sense[1]
        sp = self._sigma * p
        c, s = np.cos(sp), np.sin(sp)
        dx = c * self._d[0] - s * self._d[1]
        dy = s * self._d[0] + c * self._d[1]
        t = np.arctan2(dx * k[:, 0] + dy * k[:, 1], k[:, 2])
        return t * self.rotary_sense[0]

    def joints_from_rotary(self, tip, rotary) -> np.ndarray:
        """Linear axes that put the tool tip at ``tip`` for the given rotary values.

        Parameters
        ----------
        tip : (N, 3) float
            Tool tip in workpiece coordinates, mm.
        rotary : (N, 2) float
            radians.

        Returns
        -------
        joints : (N, 5) float
        """
        q = check_tip(tip)
        r = check_rotary(rotary)
        if len(r) != len(q):
            raise ShapeError(f"rotary must have one row per tip ({len(q)}); received {len(r)}")
        t, p = self._geo(r)
        out = np.empty((len(q), 5))
        out[:, :3] = self._linear_from_tip(q, self._trig(t, p))
        out[:, 3:] = r
        return out

    def inverse(self, tip, axis) -> np.ndarray:
        """Both inverse-kinematics solutions.

        Parameters
        ----------
        tip : (N, 3) float
            Tool tip, workpiece coordinates, mm.
        axis : (N, 3) float
            Unit tool axis (normalised if within 1e-6 of unit length, else ToolAxisError).

        Returns
        -------
        joints : (N, 2, 5) float
            ``joints[:, b]`` is branch ``b`` (see :meth:`rotary_from_axis`); rotary values
            wrapped to ``(-pi, pi]`` (choose the 2 pi shift with :func:`select_branch`).
        """
        q = check_tip(tip)
        k = check_axis(axis, n=len(q))
        rot = self.rotary_from_axis(k)
        n = len(q)
        out = np.empty((n, 2, 5))
        for b in range(2):
            t, p = self._geo(rot[:, b])
            out[:, b, :3] = self._linear_from_tip(q, self._trig(t, p))
            out[:, b, 3:] = rot[:, b]
        return out

    def forward(self, joints):
        """Forward kinematics.

        Parameters
        ----------
        joints : (N, 5) float

        Returns
        -------
        tip : (N, 3) float
            Tool tip in workpiece coordinates, mm.
        axis : (N, 3) float
            Unit tool axis in workpiece coordinates.
        """
        j = check_joints(joints)
        t, p = self._geo(j[:, 3:])
        tr = self._trig(t, p)
        return self._tip_from_linear(j[:, :3], tr), self._axis_tr(tr)

    def forward_tip(self, joints) -> np.ndarray:
        """The tool tips of :meth:`forward` alone (the same operations), unchecked.

        For the many sample points of an inner loop (the controller model's corner
        rounding): no validation and no tool axes.

        Parameters
        ----------
        joints : (N, 5) float
            Finite joint values (mm, rad).

        Returns
        -------
        tip : (N, 3) float
        """
        j = np.asarray(joints, float)
        t, p = self._geo(j[:, 3:])
        return self._tip_from_linear(j[:, :3], self._trig(t, p))

    def select_branch(self, tip, axis, singular_cone_deg: float = 2.0, previous=None,
                      breaks=None, **kw):
        """See :func:`orient_opt.kinematics.select_branch`."""
        return _select_branch(self, tip, axis, singular_cone_deg=singular_cone_deg,
                             previous=previous, breaks=breaks, **kw)

    # ---- family hooks (geometric angles t, p) -------------------------------------------
    # tr = (cos t, sin t, cos p, sin p) of the geometric angles
    def _linear_from_tip(self, q, tr):  # pragma: no cover - abstract
        raise NotImplementedError

    def _tip_from_linear(self, P, tr):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(name={self.name!r}, axes={''.join(self.axis_names)}, "
                f"sense={self.rotary_sense.astype(int).tolist()}, offsets={self.offsets.tolist()}, "
                f"tool_length={self.tool_length})")


# ---- families -------------------------------------------------------------------------
class _TableTable(Machine):
    kind: ClassVar[str] = "table-table"

    def _gauge(self):
        # spindle gauge point relative to the tool tip: the tool never turns
        return np.array([0.0, 0.0, self.tool_length])

    def _linear_from_tip(self, q, tr):
        ct, st, cp, sp = tr
        D = self.offsets
        v = _rot_z(q, cp, sp) - D
        return self._rot_tilt(v, ct, st) + (D + self._gauge())

    def _tip_from_linear(self, P, tr):
        ct, st, cp, sp = tr
        D = self.offsets
        v = self._rot_tilt(P - (D + self._gauge()), ct, -st) + D
        return _rot_z(v, cp, -sp)


@dataclass(frozen=True, eq=False, repr=False)
class TableTableAC(_TableTable, family="table-table-ac", tilt="A", sigma=-1.0, d=(0.0, 1.0)):
    """A/C table-table (trunnion), LinuxCNC ``xyzac-trt-kins``; DESIGN.md §5 exactly.

    ``K = (sin C sin A, cos C sin A, cos A)``, ``A = arccos Kz``, ``C = atan2(Kx, Ky)``
    (senses +1); ``P = Rx(A) (Rz(C) Q - D) + D + (0, 0, tool_length)``, ``D = offsets``.
    """


@dataclass(frozen=True, eq=False, repr=False)
class TableTableBC(_TableTable, family="table-table-bc", tilt="B", sigma=-1.0, d=(-1.0, 0.0)):
    """B/C table-table, LinuxCNC ``xyzbc-trt-kins`` conventions.

    ``K = (-cos C sin B, sin C sin B, cos B)``;
    ``P = Ry(B) (Rz(C) Q - D) + D + (0, 0, tool_length)``.
    """


class _TiltingHead(Machine):
    """A family whose head carries the tilt axis (rotary1)."""

    def _tilted_tip(self, n, ct, st):
        """The tip from the head pivot, ``(ox, oy, -(pivot + tool_length))``, tilted: (n, 3)."""
        ox, oy, oz = self.offsets
        v = np.broadcast_to(np.array([ox, oy, -(oz + self.tool_length)]), (n, 3))
        return self._rot_tilt(v, ct, st)


class _HeadHead(_TiltingHead):
    kind: ClassVar[str] = "head-head"

    def _head_vec(self, n, tr):
        ct, st, cp, sp = tr
        return _rot_z(self._tilted_tip(n, ct, st), cp, sp)

    def _linear_from_tip(self, q, tr):
        return q - self._head_vec(len(q), tr)

    def _tip_from_linear(self, P, tr):
        return P + self._head_vec(len(P), tr)


@dataclass(frozen=True, eq=False, repr=False)
class HeadHeadAC(_HeadHead, family="head-head-ac", tilt="A", sigma=1.0, d=(0.0, -1.0)):
    """A/C head-head (fork head): ``K = Rz(C) Rx(A) e_z = (sC sA, -cC sA, cA)``.

    ``tip = P + Rz(C) Rx(A) (ox, oy, -(pivot + tool_length))``, ``offsets = (ox, oy, pivot)``.
    """


@dataclass(frozen=True, eq=False, repr=False)
class HeadHeadBC(_HeadHead, family="head-head-bc", tilt="B", sigma=1.0, d=(1.0, 0.0)):
    """B/C head-head: ``K = Rz(C) Ry(B) e_z = (cC sB, sC sB, cB)``."""


class _HeadTable(_TiltingHead):
    kind: ClassVar[str] = "head-table"

    def _linear_from_tip(self, q, tr):
        ct, st, cp, sp = tr
        return _rot_z(q, cp, sp) - self._tilted_tip(len(q), ct, st)

    def _tip_from_linear(self, P, tr):
        ct, st, cp, sp = tr
        return _rot_z(P + self._tilted_tip(len(P), ct, st), cp, -sp)


@dataclass(frozen=True, eq=False, repr=False)
class HeadTableBC(_HeadTable, family="head-table-bc", tilt="B", sigma=-1.0, d=(1.0, 0.0)):
    """B head + C table: ``K = Rz(-C) Ry(B) e_z = (cC sB, -sC sB, cB)``;
    ``Rz(C) Q = P + Ry(B) v``."""


@dataclass(frozen=True, eq=False, repr=False)
class HeadTableAC(_HeadTable, family="head-table-ac", tilt="A", sigma=-1.0, d=(0.0, -1.0)):
    """A head + C table: ``K = Rz(-C) Rx(A) e_z = (-sC sA, -cC sA, cA)``."""


FAMILIES: dict[str, type] = {c.family: c for c in (TableTableAC, TableTableBC, HeadHeadAC,
                                                   HeadHeadBC, HeadTableBC, HeadTableAC)}

"""Tool assembly: cutter, shank, holder (segment stack or mesh), spindle nose.

Tool frame: tip at the origin, +Z along the axis toward the spindle, z in mm from
the tip.  Layout along z::

    0 .............. flute_length      cutter  (flutes)
    flute_length ... holder_bottom     shank   (visible part of the shank)
    holder_bottom .. gauge_length      holder  (segments stacked bottom -> top)
    gauge_length ... + nose length     spindle (spindle nose, optional)

with ``holder_bottom = gauge_length - sum(segment lengths)``.  The shank continues
inside the holder up to ``overall_length``; that hidden part is not a component.
Validation requires ``flute_length <= holder_bottom`` (the holder does not cover the
flutes), ``holder_bottom <= overall_length`` (the tool is clamped in the holder) and
``gauge_length >= overall_length`` (the tool fits inside holder + gauge length).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import MissingFileError, ToolError
from .cutters import CUTTER_TYPES, BallEnd, BullNose, FlatEnd, _pos

__all__ = ["HolderSegment", "Component", "ToolAssembly", "from_dict", "cutter_from_dict"]


@dataclass(frozen=True)
class HolderSegment:
    """One solid of revolution in a holder stack: a cylinder, or a cone frustum.

    Parameters
    ----------
    length : float
        Axial length (mm), > 0.
    bottom_diameter : float
        Diameter at the tip side (mm), > 0.
    top_diameter : float
        Diameter at the spindle side (mm), > 0; equal to ``bottom_diameter`` for a
        cylinder.
    """

    length: float
    bottom_diameter: float
    top_diameter: float

    def __post_init__(self):
        for f in ("length", "bottom_diameter", "top_diameter"):
            object.__setattr__(self, f, _pos("HolderSegment", f, getattr(self, f)))

    @property
    def kind(self) -> str:
        """``"cylinder"`` when both diameters are equal, else ``"cone"``."""
        return "cylinder" if self.bottom_diameter == self.top_diameter else "cone"

    def to_dict(self) -> dict:
        return {"length": self.length, "bottom_diameter": self.bottom_diameter,
                "top_diameter": self.top_diameter}


@dataclass(frozen=True)
class Component:
    """A solid of the tool assembly in the tool frame (z from the tip, mm).

    Attributes
    ----------
    name : str
        ``"cutter"``, ``"shank"``, ``"holder"`` or ``"spindle"``.  A holder made of
        several segments yields several components all named ``"holder"``, ordered
        bottom (tip side) to top; ``index`` tells them apart.
    kind : str
        ``"cylinder"`` (radius ``r0 == r1``), ``"cone"`` (frustum, ``r0`` at ``z0``,
        ``r1`` at ``z1``), ``"sphere-cylinder"`` (ball end: a sphere of radius ``r0``
        centred at ``z0 + r0`` joined to a cylinder up to ``z1``) or ``"mesh"``
        (``mesh`` is the path of a mesh file in the tool frame; ``z0``/``z1``/``r1``
        are its bounds).
    z0, z1 : float
        Axial extent, ``z0 < z1``.
    r0, r1 : float
        Radii at ``z0`` and ``z1``.
    mesh : str or None
        Mesh path for ``kind == "mesh"``.
    corner_radius : float
        For the cutter: its corner radius (``r0`` for a ball end, 0 for a flat end,
        ``r`` for a bull-nose, whose torus lies inside the reported cylinder).
    index : int
        Position among the components of the same name (holder segments).
    """

    name: str
    kind: str
    z0: float
    z1: float
    r0: float
    r1: float
    mesh: str | None = None
    corner_radius: float = 0.0
    index: int = 0


_HOLDER_KEYS = {"length", "bottom_diameter", "top_diameter", "diameter"}


def _segment_from_dict(d: Any, where: str) -> HolderSegment:
    if isinstance(d, HolderSegment):
        return d
    if not isinstance(d, dict):
        raise ToolError(f"{where} must be a table {{length, bottom_diameter, top_diameter}}; "
                        f"received {d!r}")
    unknown = set(d) - _HOLDER_KEYS
    if unknown:
        raise ToolError(f"{where}: unknown key(s) {sorted(unknown)}; expected {sorted(_HOLDER_KEYS)}")
    if "length" not in d:
        raise ToolError(f"{where}.length is required (mm)")
    if "diameter" in d:
        if "bottom_diameter" in d or "top_diameter" in d:
            raise ToolError(f"{where}: give either diameter or bottom_diameter/top_diameter, not both")
        bottom = top = d["diameter"]
    else:
        if "bottom_diameter" not in d:
            raise ToolError(f"{where}.bottom_diameter (or diameter) is required (mm)")
        bottom = d["bottom_diameter"]
        top = d.get("top_diameter", bottom)
    try:
        return HolderSegment(d["length"], bottom, top)
    except ToolError as exc:
        raise ToolError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class ToolAssembly:
    """Cutter + shank + holder + spindle nose, with the gauge length.

    Parameters
    ----------
    cutter : BallEnd | FlatEnd | BullNose
    shank_diameter : float
        Shank diameter (mm), > 0.
    holder : tuple of HolderSegment
        Holder solids stacked from the tip side upward, ending at ``gauge_length``.
    holder_mesh : str or None
        Path of a holder mesh given in the tool frame (instead of ``holder``).
    spindle_nose : HolderSegment or None
        The spindle nose, starting at ``gauge_length``.
    gauge_length : float
        Tip to the spindle gauge line (mm); required.
    name : str
        Free label.
    """

    cutter: BallEnd | FlatEnd | BullNose
    shank_diameter: float
    holder: tuple = ()
    holder_mesh: str | None = None
    spindle_nose: HolderSegment | None = None
    gauge_length: float | None = None
    name: str = field(default="", compare=True)

    def __post_init__(self):
        if not isinstance(self.cutter, CUTTER_TYPES):
            raise ToolError(f"ToolAssembly.cutter must be a BallEnd, FlatEnd or BullNose; "
                            f"received {type(self.cutter).__name__}")
        object.__setattr__(self, "shank_diameter",
                           _pos("ToolAssembly", "shank_diameter", self.shank_diameter))
        if self.gauge_length is None:
            raise ToolError("ToolAssembly.gauge_length is required (mm, tip to spindle gauge line)")
        g = _pos("ToolAssembly", "gauge_length", self.gauge_length)
        object.__setattr__(self, "gauge_length", g)
        holder = self.holder
        if isinstance(holder, (HolderSegment, dict)):
            holder = (holder,)
        try:
            holder = tuple(_segment_from_dict(s, f"ToolAssembly.holder[{i}]")
                           for i, s in enumerate(holder))
        except TypeError:
            raise ToolError(f"ToolAssembly.holder must be a sequence of HolderSegment; "
                            f"received {self.holder!r}") from None
        object.__setattr__(self, "holder", holder)
        if self.spindle_nose is not None:
            object.__setattr__(self, "spindle_nose",
                               _segment_from_dict(self.spindle_nose, "ToolAssembly.spindle_nose"))
        if self.holder_mesh is not None:
            if holder:
                raise ToolError("ToolAssembly: give either holder segments or holder_mesh, not both")
            path = os.fspath(self.holder_mesh)
            if not os.path.isfile(path):
                raise MissingFileError(f"ToolAssembly.holder_mesh: file not found: {path}")
            object.__setattr__(self, "holder_mesh", path)
        c = self.cutter
        if g < c.overall_length:
            raise ToolError(
                f"ToolAssembly.gauge_length must be >= cutter.overall_length "
                f"({c.overall_length} mm) so the tool fits below the gauge line; received {g}"
            )
        hb = self.holder_bottom
        if holder:
            if hb < c.flute_length:
                raise ToolError(
                    f"ToolAssembly.holder covers the flutes: holder bottom at z = {hb:g} mm "
                    f"(gauge_length {g:g} - holder length {self.holder_length:g}) is below "
                    f"flute_length {c.flute_length:g}; shorten the holder or raise gauge_length"
                )
            if hb > c.overall_length:
                raise ToolError(
                    f"ToolAssembly.holder does not clamp the tool: holder bottom at z = {hb:g} mm "
                    f"is above cutter.overall_length {c.overall_length:g}; lengthen the holder "
                    f"or reduce gauge_length"
                )
            if holder[0].bottom_diameter < self.shank_diameter:
                raise ToolError(
                    f"ToolAssembly.holder[0].bottom_diameter must be >= shank_diameter "
                    f"({self.shank_diameter} mm); received {holder[0].bottom_diameter}"
                )

    # ------------------------------------------------------------------ geometry
    @property
    def holder_length(self) -> float:
        """Total axial length of the holder segments (mm)."""
        return float(sum(s.length for s in self.holder))

    @property
    def holder_bottom(self) -> float:
        """z of the holder's lowest face (mm): ``gauge_length - holder_length``."""
        return self.gauge_length - self.holder_length

    @property
    def stick_out(self) -> float:
        """Visible tool length below the holder (mm)."""
        if self.holder:
            return self.holder_bottom
        return self.cutter.overall_length

    def components(self) -> list[Component]:
        """The assembly's solids in the tool frame, bottom to top.

        Returns
        -------
        list of Component
            ``cutter``, ``shank`` (when any shank is visible), one ``holder`` per
            segment (or one ``mesh`` component), ``spindle`` (when given).
        """
        c = self.cutter
        R = c.radius
        out = []
        kind = "sphere-cylinder" if isinstance(c, BallEnd) else "cylinder"
        out.append(Component("cutter", kind, 0.0, c.flute_length, R, R, corner_radius=c.corner_radius))
        top = self.holder_bottom if self.holder else c.overall_length
        rs = self.shank_diameter / 2.0
        if top > c.flute_length:
            out.append(Component("shank", "cylinder", c.flute_length, top, rs, rs))
        z = self.holder_bottom
        for i, s in enumerate(self.holder):
            out.append(Component("holder", s.kind, z, z + s.length, s.bottom_diameter / 2.0,
                                 s.top_diameter / 2.0, index=i))
            z += s.length
        if self.holder_mesh is not None:
            import trimesh  # heavy: only when a mesh holder is used

            m = trimesh.load(self.holder_mesh, force="mesh")
            lo, hi = m.bounds
            rmax = float(np.max(np.hypot(m.vertices[:, 0], m.vertices[:, 1])))
            out.append(Component("holder", "mesh", float(lo[2]), float(hi[2]), rmax, rmax,
                                 mesh=self.holder_mesh))
        if self.spindle_nose is not None:
            s = self.spindle_nose
            g = self.gauge_length
            out.append(Component("spindle", s.kind, g, g + s.length, s.bottom_diameter / 2.0,
                                 s.top_diameter / 2.0))
        return out

    def to_dict(self) -> dict:
        """Job-file table that :func:`from_dict` turns back into an equal assembly."""
        d = self.cutter.to_dict()
        d["shank_diameter"] = self.shank_diameter
        d["gauge_length"] = self.gauge_length
        if self.holder:
            d["holder"] = [s.to_dict() for s in self.holder]
        if self.holder_mesh is not None:
            d["holder_mesh"] = self.holder_mesh
        if self.spindle_nose is not None:
            d["spindle_nose"] = self.spindle_nose.to_dict()
        if self.name:
            d["name"] = self.name
        return d


_TYPE_ALIASES = {
    "ball": "ball", "ballend": "ball", "ball_end": "ball", "ball-end": "ball",
    "flat": "flat", "flatend": "flat", "flat_end": "flat", "flat-end": "flat", "endmill": "flat",
    "bullnose": "bullnose", "bull": "bullnose", "bull-nose": "bullnose", "bull_nose": "bullnose",
    "torus": "bullnose", "toroidal": "bullnose",
}
_CUTTER_KEYS = {"type", "diameter", "radius", "corner_radius", "flute_length", "overall_length"}
_ASSEMBLY_KEYS = {"shank_diameter", "gauge_length", "holder", "holder_mesh", "spindle_nose", "name"}


def cutter_from_dict(d: dict) -> BallEnd | FlatEnd | BullNose:
    """Build a cutter from a table with ``type``, ``diameter`` or ``radius``,
    ``corner_radius`` (bull-nose), ``flute_length`` and ``overall_length``.

    Unknown keys raise :class:`~orient_opt.errors.ToolError`.
    """
    unknown = set(d) - _CUTTER_KEYS
    if unknown:
        raise ToolError(f"tool: unknown cutter key(s) {sorted(unknown)}; expected {sorted(_CUTTER_KEYS)}")
    return _cutter(d)


def _cutter(d: dict):
    if "type" not in d:
        raise ToolError(f"tool.type is required; expected one of {sorted(set(_TYPE_ALIASES.values()))}")
    t = str(d["type"]).strip().lower()
    if t not in _TYPE_ALIASES:
        raise ToolError(f"tool.type must be one of 'ball', 'flat', 'bullnose' (or an alias "
                        f"{sorted(_TYPE_ALIASES)}); received {d['type']!r}")
    t = _TYPE_ALIASES[t]
    if "diameter" in d and "radius" in d:
        raise ToolError("tool: give either diameter or radius, not both")
    if "diameter" in d:
        radius = _pos("tool", "diameter", d["diameter"]) / 2.0
    elif "radius" in d:
        radius = d["radius"]
    else:
        raise ToolError("tool.diameter (or tool.radius) is required (mm)")
    for k in ("flute_length", "overall_length"):
        if k not in d:
            raise ToolError(f"tool.{k} is required (mm)")
    if t != "bullnose" and "corner_radius" in d:
        cr = _pos("tool", "corner_radius", d["corner_radius"], allow_zero=True)
        expected = float(radius) if t == "ball" else 0.0
        if abs(cr - expected) > 1e-12:
            raise ToolError(f"tool.corner_radius = {cr} contradicts type {t!r} "
                            f"(expected {expected}); use type = 'bullnose'")
    if t == "ball":
        return BallEnd(radius, d["flute_length"], d["overall_length"])
    if t == "flat":
        return FlatEnd(radius, d["flute_length"], d["overall_length"])
    if "corner_radius" not in d:
        raise ToolError("tool.corner_radius is required for a bull-nose cutter (mm)")
    return BullNose(radius, d["corner_radius"], d["flute_length"], d["overall_length"])


def from_dict(d: dict, base_dir: str | os.PathLike | None = None) -> ToolAssembly:
    """Build a :class:`ToolAssembly` from a job-file ``[tool]`` table.

    Keys: ``type`` (``"ball"``, ``"flat"``, ``"bullnose"``), ``diameter`` or
    ``radius``, ``corner_radius`` (bull-nose), ``flute_length``, ``overall_length``,
    ``shank_diameter`` (default: the cutter diameter), ``gauge_length`` (required),
    ``holder = [{length, bottom_diameter, top_diameter}, ...]`` (or ``diameter`` for a
    cylinder), ``holder_mesh`` (a path, relative to ``base_dir`` if given),
    ``spindle_nose = {length, bottom_diameter, top_diameter}``, ``name``.

    Raises
    ------
    ToolError
        For unknown keys, missing required keys or impossible geometry.
    MissingFileError
        When ``holder_mesh`` does not exist.
    """
    if not isinstance(d, dict):
        raise ToolError(f"tool must be a table (dict); received {type(d).__name__}")
    unknown = set(d) - _CUTTER_KEYS - _ASSEMBLY_KEYS
    if unknown:
        raise ToolError(f"tool: unknown key(s) {sorted(unknown)}; expected some of "
                        f"{sorted(_CUTTER_KEYS | _ASSEMBLY_KEYS)}")
    cutter = _cutter(d)
    if "gauge_length" not in d:
        raise ToolError("tool.gauge_length is required (mm, tip to spindle gauge line)")
    holder = d.get("holder", ())
    if isinstance(holder, dict):
        holder = [holder]
    if not isinstance(holder, (list, tuple)):
        raise ToolError(f"tool.holder must be a list of tables; received {holder!r}")
    segs = tuple(_segment_from_dict(s, f"tool.holder[{i}]") for i, s in enumerate(holder))
    nose = d.get("spindle_nose")
    if nose is not None:
        nose = _segment_from_dict(nose, "tool.spindle_nose")
    mesh = d.get("holder_mesh")
    if mesh is not None and base_dir is not None and not os.path.isabs(os.fspath(mesh)):
        mesh = os.path.join(os.fspath(base_dir), os.fspath(mesh))
    return ToolAssembly(
        cutter=cutter,
        shank_diameter=d.get("shank_diameter", cutter.diameter),
        holder=segs,
        holder_mesh=mesh,
        spindle_nose=nose,
        gauge_length=d["gauge_length"],
        name=str(d.get("name", "")),
    )

"""Cutters: ball end, flat end and bull-nose (torus) end mills.

All lengths are mm, angles radians.  Every cutter is described in the *tool frame*:
the tip (lowest point on the axis) at the origin, the axis +Z toward the spindle.

A bull-nose cutter of radius ``R`` and corner radius ``r`` is a torus whose tube
(radius ``r``) is centred on the circle of radius ``a = R - r`` at height ``z = r``;
``r == R`` is a ball end, ``r == 0`` a flat end.  The three classes share that
geometry through :attr:`corner_radius`, so toolpath code can treat them uniformly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from .._validate import positive
from ..errors import ToolError

__all__ = ["BallEnd", "FlatEnd", "BullNose", "Cutter", "CUTTER_TYPES"]


def _pos(cls_name: str, field: str, value, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float > 0 (>= 0 with ``allow_zero``) or raise ToolError."""
    return positive(f"{cls_name}.{field}", value, allow_zero=allow_zero, unit="mm", error=ToolError)


class _CutterBase:
    """Shared behaviour of the three cutter shapes (not instantiated directly)."""

    type: ClassVar[str] = ""
    radius: float
    flute_length: float
    overall_length: float

    @property
    def diameter(self) -> float:
        """Cutter diameter ``2 R`` (mm)."""
        return 2.0 * self.radius

    @property
    def torus_radius(self) -> float:
        """Distance ``a = R - r`` from the axis to the centre circle of the corner tube (mm)."""
        return self.radius - self.corner_radius

    def effective_radius(self, tilt_rad: float = 0.0) -> float:
        """Radius of the cutting profile seen across the feed at the contact point.

        For a torus with corner radius ``r`` and ``a = R - r`` inclined by the lead
        angle ``tilt_rad`` (angle between tool axis and surface normal, in the feed
        plane) the osculating radius of the cutting silhouette in the plane
        perpendicular to the feed is ``R_eff = a / sin(tilt) + r`` (the classical
        "effective cutting radius" of a tilted toroidal / flat cutter).  Ball end:
        ``R``; flat end: ``R / sin(tilt)``; a cutter that is not tilted and has a flat
        bottom (``a > 0``) returns ``inf`` (the flat bottom leaves no scallop inside
        its footprint).

        Parameters
        ----------
        tilt_rad : float
            Inclination of the tool axis from the surface normal, radians in [0, pi/2].

        Returns
        -------
        float
            Effective radius in mm (may be ``inf``).
        """
        try:
            t = float(tilt_rad)
        except (TypeError, ValueError):
            raise ToolError(f"tilt_rad must be a number in radians; received {tilt_rad!r}") from None
        if not math.isfinite(t) or t < 0.0 or t > math.pi / 2 + 1e-12:
            raise ToolError(f"tilt_rad must be in [0, pi/2] radians; received {tilt_rad!r}")
        a = self.torus_radius
        if a <= 0.0:
            return self.radius
        s = math.sin(t)
        if s <= 1e-12:
            return math.inf
        return a / s + self.corner_radius

    def footprint_half_width(self) -> float:
        """Half width of the cutter's cross-feed footprint, ``R`` (mm): a hard cap on step-over/2."""
        return self.radius

    def _check_lengths(self, min_flute: float) -> None:
        name = type(self).__name__
        if self.flute_length < min_flute:
            raise ToolError(
                f"{name}.flute_length must be >= {min_flute} mm (the cutting end must fit in "
                f"the fluted length); received {self.flute_length}"
            )
        if self.overall_length < self.flute_length:
            raise ToolError(
                f"{name}.overall_length must be >= flute_length ({self.flute_length} mm); "
                f"received {self.overall_length}"
            )

    def to_dict(self) -> dict:
        """The job-file table of this cutter (keys accepted by :func:`orient_opt.tools.from_dict`)."""
        d = {"type": self.type, "radius": self.radius}
        if self.type == "bullnose":
            d["corner_radius"] = self.corner_radius
        d["flute_length"] = self.flute_length
        d["overall_length"] = self.overall_length
        return d


@dataclass(frozen=True)
class BallEnd(_CutterBase):
    """Ball end mill.

    Parameters
    ----------
    radius : float
        Ball radius ``R`` (mm), > 0.
    flute_length : float
        Length of the cutting part from the tip (mm), >= ``radius``.
    overall_length : float
        Tip to the end of the shank (mm), >= ``flute_length``.
    """

    radius: float
    flute_length: float
    overall_length: float
    type: ClassVar[str] = "ball"

    def __post_init__(self):
        for f in ("radius", "flute_length", "overall_length"):
            object.__setattr__(self, f, _pos("BallEnd", f, getattr(self, f)))
        self._check_lengths(self.radius)

    @property
    def corner_radius(self) -> float:
        """Corner radius of a ball end: its radius."""
        return self.radius


@dataclass(frozen=True)
class FlatEnd(_CutterBase):
    """Flat end mill (corner radius 0).

    Parameters
    ----------
    radius : float
        Cutter radius ``R`` (mm), > 0.
    flute_length, overall_length : float
        As for :class:`BallEnd` (mm).
    """

    radius: float
    flute_length: float
    overall_length: float
    type: ClassVar[str] = "flat"

    def __post_init__(self):
        for f in ("radius", "flute_length", "overall_length"):
            object.__setattr__(self, f, _pos("FlatEnd", f, getattr(self, f)))
        self._check_lengths(0.0)

    @property
    def corner_radius(self) -> float:
        """Corner radius of a flat end: 0."""
        return 0.0


@dataclass(frozen=True)
class BullNose(_CutterBase):
    """Bull-nose (torus, corner-radius) end mill.

    Parameters
    ----------
    radius : float
        Cutter radius ``R`` (mm), > 0.
    corner_radius : float
        Corner radius ``r`` (mm), ``0 <= r <= R``.
    flute_length, overall_length : float
        As for :class:`BallEnd` (mm); ``flute_length >= corner_radius``.
    """

    radius: float
    corner_radius: float
    flute_length: float
    overall_length: float
    type: ClassVar[str] = "bullnose"

    def __post_init__(self):
        object.__setattr__(self, "radius", _pos("BullNose", "radius", self.radius))
        object.__setattr__(self, "corner_radius",
                           _pos("BullNose", "corner_radius", self.corner_radius, allow_zero=True))
        for f in ("flute_length", "overall_length"):
            object.__setattr__(self, f, _pos("BullNose", f, getattr(self, f)))
        if self.corner_radius > self.radius:
            raise ToolError(
                f"BullNose.corner_radius must be <= radius ({self.radius} mm); "
                f"received {self.corner_radius}"
            )
        self._check_lengths(self.corner_radius)


Cutter = BallEnd | FlatEnd | BullNose
CUTTER_TYPES = (BallEnd, FlatEnd, BullNose)

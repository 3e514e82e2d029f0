"""Job files: a TOML description of one planning job, validated by a pydantic schema.

A job file has one table per pipeline stage; every key is documented in the README
("Job-file reference").  Unknown keys are errors (a typo must not be silently
ignored), relative paths resolve against the job file's folder, and every error is
a :class:`~orient_opt.errors.JobError` whose message names the file, the dotted
field, what was received and what is expected, e.g.::

    demo.toml: toolpath.chord_tol: must be > 0 (received -0.01)

Example (the bundled demo, ``problems/demo_saddle_ac.toml``)::

    [job]
    name = "demo_saddle_ac"

    [surface]
    generator = "saddle"
    params = { size = 60.0, height = 6.0 }

    [tool]
    type = "ball"
    diameter = 6.0
    ...
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ._limits import DEFAULT_MAX_CC_POINTS, MIN_TOLERANCE_MM, PROGRAM_RESOLUTION_MM
from .errors import JobError, MissingDependencyError, MissingFileError, OrientOptError
from .links import LinkOptions
from .optimize.registry import DEFAULT_BACKEND
from .optimize.weights import DEFAULT_MAX_DEVIATION_DEG, SmoothingWeights
from .feed.budget import DEFAULT_CONTOUR_TOL, DEFAULT_SHARES

__all__ = ["Job", "JobSpec", "load_job", "parse_job", "DEMO_JOB"]

DEMO_JOB = Path(__file__).parent / "data" / "demo_saddle_ac.toml"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _at_least_resolution(v: float) -> float:
    if v < MIN_TOLERANCE_MM:
        raise ValueError(f"must be >= {MIN_TOLERANCE_MM:g} mm, twice the programs' "
                         f"{PROGRAM_RESOLUTION_MM:g} mm resolution (a finer tolerance cannot be "
                         "machined; it only multiplies the work)")
    return v


class JobMeta(_Model):
    name: str = Field(min_length=1)
    description: str = ""


class SurfaceSpec(_Model):
    """Exactly one of ``generator``, ``json`` or ``step``."""

    generator: Literal["saddle", "cylinder_patch", "sphere_patch", "bump", "twisted_blade"] | None = None
    params: dict[str, Any] = Field(default_factory=dict)
    json_file: str | None = Field(default=None, alias="json")
    step: str | None = None
    face: int | str | list[int | str] | None = None     # index, name, or a list (one operation per face)
    trim: bool = True
    normals: Literal["auto", "as-is", "flip"] = "auto"

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k, v in (("generator", self.generator), ("json", self.json_file),
                                ("step", self.step)) if v is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of generator, json or step; received "
                + (", ".join(given) if given else "none"))
        if self.step is not None and self.face is None:
            raise ValueError("a step surface needs face = <index of the B-spline face>")
        faces = self.face if isinstance(self.face, list) else [self.face]
        if isinstance(self.face, list) and not faces:
            raise ValueError("face: the list of faces is empty")
        for f in faces:
            if isinstance(f, int) and f < 0 or isinstance(f, str) and not f.strip():
                raise ValueError(f"face must be an index >= 0 or a face name; received {f!r}")
        return self


class MachineSpec(_Model):
    preset: str = "xyzac-trt"
    overrides: dict[str, Any] = Field(default_factory=dict)


class SetupSpec(_Model):
    """Workpiece placement on the rotary table: ``Q_table = Rz(rz) Ry(ry) Rx(rx) Q_part + origin``."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ToolpathSpec(_Model):
    direction: Literal["u", "v"] = "u"
    pattern: Literal["zigzag", "oneway"] = "zigzag"
    strategy: Literal["adaptive", "knots", "uniform"] = "adaptive"
    chord_tol: float = Field(0.01, gt=0)
    scallop_height: float = Field(0.01, gt=0)
    max_step: float = Field(5.0, gt=0)
    margin: float = Field(0.0, ge=0)
    bounds: tuple[tuple[float, float], tuple[float, float]] | None = None
    max_cc_points: int = Field(DEFAULT_MAX_CC_POINTS, ge=1)
    # zig-zag turnarounds: "cut" (a feed move smoothed with the passes) or "link" (a planned link)
    turnaround: Literal["cut", "link"] = "cut"

    _tolerances = field_validator("chord_tol", "scallop_height")(_at_least_resolution)


class OrientationSpec(_Model):
    lead_deg: float = Field(0.0, gt=-89, lt=89)
    tilt_deg: float = Field(0.0, gt=-89, lt=89)
    max_deviation_deg: float = Field(DEFAULT_MAX_DEVIATION_DEG, gt=0, lt=90)
    singular_cone_deg: float = Field(2.0, ge=0, lt=45)
    # "pass": the tilt keeps the first pass's side on the passes a zig-zag runs backwards;
    # "axis": lead and tilt both (those passes get the axes of a pass run forwards: a lag)
    tilt_side: Literal["feed", "pass", "axis"] = "feed"


_WEIGHTS = SmoothingWeights()


class WeightsSpec(_Model):
    """Objective weights; the defaults are the optimizer's (:class:`~orient_opt.optimize.SmoothingWeights`)."""

    deviation: float = Field(_WEIGHTS.deviation, ge=0)
    velocity: float = Field(_WEIGHTS.velocity, ge=0)
    acceleration: float = Field(_WEIGHTS.acceleration, ge=0)
    jerk: float = Field(_WEIGHTS.jerk, ge=0)
    length_scale: float = Field(_WEIGHTS.length_scale, gt=0)

    def to_weights(self) -> SmoothingWeights:
        """The optimizer's weights with these values."""
        return SmoothingWeights(**self.model_dump())


class SmoothingSpec(_Model):
    enabled: bool = True
    backend: str = DEFAULT_BACKEND
    deviation_model: Literal["chord", "linear"] = "chord"
    weights: WeightsSpec = WeightsSpec()
    iterations: int = Field(4, ge=1, le=50)
    moving_average_window: int = Field(9, ge=1)


class CollisionSpec(_Model):
    enabled: bool = True
    part_mesh: str | None = None
    fixtures: list[str] = Field(default_factory=list)
    clearance: float = Field(0.5, ge=0)
    gouge_tol: float = Field(0.02, ge=0)
    mesh_tol: float = Field(0.05, gt=0)
    motion_samples: int = Field(4, ge=0, le=64)
    fuse: bool = True                # unite a STEP part's solids (io.read_step_mesh); false: as stored


class FeedSpec(_Model):
    feed_mm_min: float = Field(1000.0, gt=0)
    nonlinear_tol: float = Field(0.005, gt=0)

    _tolerances = field_validator("nonlinear_tol")(_at_least_resolution)
    densify: bool = True
    # program conventions (orient_opt.post.ProgramData): spindle, coolant, plunge
    spindle_rpm: float = Field(10000.0, gt=0)
    spindle_direction: Literal["cw", "ccw"] = "cw"
    spin_up_s: float = Field(2.0, ge=0)
    coolant: Literal["flood", "mist", "off"] = "flood"
    plunge_mm_min: float | None = Field(None, gt=0)    # None: half of feed_mm_min


class ToleranceSpec(_Model):
    """The job's contour tolerance and its split (:mod:`orient_opt.feed.budget`):
    ``toolpath.chord_tol`` and ``feed.nonlinear_tol`` default to their shares, the
    blend share is the controller's tolerance in the program (LinuxCNC ``G64 P``)."""

    contour_mm: float = Field(DEFAULT_CONTOUR_TOL, gt=0)
    shares: tuple[float, float, float] = DEFAULT_SHARES     # chord, nonlinear, blend

    @field_validator("shares")
    @classmethod
    def _shares_fit(cls, v):
        if min(v) <= 0 or sum(v) > 1 + 1e-9:
            raise ValueError(f"shares (chord, nonlinear, blend) must be > 0 and sum to at most 1")
        return v


class OutputSpec(_Model):
    dialect: str = "linuxcnc-joint"
    tool_number: int = Field(1, ge=0)


_LINKS = LinkOptions()


class LinksSpec(_Model):
    """Links between passes and operations (:class:`~orient_opt.links.LinkOptions`; its defaults)."""

    enabled: bool = True
    clearance: float = Field(_LINKS.clearance, gt=0)
    lift_factor: float = Field(_LINKS.lift_factor, gt=1)
    direct: bool = _LINKS.direct
    sample_mm: float = Field(_LINKS.sample_mm, gt=0)
    sample_deg: float = Field(_LINKS.sample_deg, gt=0)
    safe_z: float | None = _LINKS.safe_z
    #: ``safe-plane``: the program starts from anywhere (lift, rotate, traverse); ``home``:
    #: the machine stands at ``home`` (joints X Y Z mm, then the rotaries in deg) at cycle
    #: start and one checked rapid takes it to the first approach point.
    start: Literal["safe-plane", "home"] = "safe-plane"
    home: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def to_options(self) -> LinkOptions:
        return LinkOptions(**self.model_dump(exclude={"enabled", "start", "home"}))


class SourceSpec(_Model):
    """An existing toolpath (exactly one of ``cl`` or ``gcode``), :mod:`orient_opt.io`."""

    cl: str | None = None
    gcode: str | None = None
    form: Literal["auto", "tcp", "joint"] = "auto"
    machine: str | None = None               # preset the program was written for (default: the job's)
    tool_length: float | None = Field(None, ge=0)   # of the joint form's kinematics (default: the tool's gauge)
    lines: tuple[int, int] | None = None     # the contiguous part of the file to use (first, last line)

    @model_validator(mode="after")
    def _one_file(self):
        given = [k for k in ("cl", "gcode") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of cl or gcode; received " + (", ".join(given) or "none"))
        if self.lines is not None and not 1 <= self.lines[0] <= self.lines[1]:
            raise ValueError(f"lines must be (first, last) with 1 <= first <= last; received {self.lines}")
        return self


class OperationSpec(_Model):
    """One ``[[operation]]`` table: its toolpath source and the settings it changes.

    ``surface`` / ``source`` / ``tool`` default to the job's; ``toolpath``,
    ``orientation``, ``smoothing`` and ``feed`` are merged key by key over the job's
    tables (validated by :func:`orient_opt.operations.operations_of`).
    """

    name: str = ""
    surface: dict[str, Any] | None = None
    source: dict[str, Any] | None = None
    tool: dict[str, Any] | None = None
    tool_number: int | None = Field(None, ge=0)
    toolpath: dict[str, Any] = Field(default_factory=dict)
    orientation: dict[str, Any] = Field(default_factory=dict)
    smoothing: dict[str, Any] = Field(default_factory=dict)
    feed: dict[str, Any] = Field(default_factory=dict)


class JobSpec(_Model):
    """The whole job file, as validated by pydantic."""

    job: JobMeta
    surface: SurfaceSpec | None = None
    source: SourceSpec | None = None
    tool: dict[str, Any] = Field(default_factory=dict)
    operation: list[OperationSpec] = Field(default_factory=list)
    links: LinksSpec = LinksSpec()
    machine: MachineSpec = MachineSpec()
    setup: SetupSpec = SetupSpec()
    toolpath: ToolpathSpec = ToolpathSpec()
    orientation: OrientationSpec = OrientationSpec()
    smoothing: SmoothingSpec = SmoothingSpec()
    collision: CollisionSpec = CollisionSpec()
    feed: FeedSpec = FeedSpec()
    output: OutputSpec = OutputSpec()
    tolerance: ToleranceSpec = ToleranceSpec()

    @model_validator(mode="before")
    @classmethod
    def _budget_defaults(cls, data):
        """``chord_tol`` and ``nonlinear_tol`` not given: their shares of the contour tolerance."""
        if not isinstance(data, dict) or not isinstance(data.get("tolerance", {}), dict):
            return data
        tol = data.get("tolerance", {})
        try:
            contour = float(tol.get("contour_mm", DEFAULT_CONTOUR_TOL))
            chord, nonlin, _ = (float(x) for x in tol.get("shares", DEFAULT_SHARES))
        except (TypeError, ValueError):
            return data                       # the field validators report it
        out = dict(data)
        for table, key, share in (("toolpath", "chord_tol", chord), ("feed", "nonlinear_tol", nonlin)):
            t = out.get(table, {})
            if isinstance(t, dict) and key not in t:
                out[table] = {**t, key: round(share * contour, 12)}
        return out

    def contour_mm(self) -> float:
        """The contour tolerance: ``tolerance.contour_mm`` when given, else the default
        or, when explicit ``chord_tol`` / ``nonlinear_tol`` exceed it, their sum plus the
        blend share (a job written before the budget keeps its tolerances)."""
        t = self.tolerance
        if "contour_mm" in t.model_fields_set:
            return t.contour_mm
        blend = round(t.shares[2] * t.contour_mm, 12)
        return max(t.contour_mm, round(self.toolpath.chord_tol + self.feed.nonlinear_tol + blend, 12))

    @model_validator(mode="after")
    def _budget_fits(self):
        t = self.tolerance
        blend = round(t.shares[2] * t.contour_mm, 12)
        total = self.toolpath.chord_tol + self.feed.nonlinear_tol + blend
        if "contour_mm" in t.model_fields_set and total > t.contour_mm * (1 + 1e-9):
            raise ValueError(
                f"toolpath.chord_tol {self.toolpath.chord_tol:g} + feed.nonlinear_tol "
                f"{self.feed.nonlinear_tol:g} + blend share {blend:g} (tolerance.shares[2] x "
                f"tolerance.contour_mm) = {total:g} mm exceeds tolerance.contour_mm {t.contour_mm:g}; "
                f"raise tolerance.contour_mm or lower the others")
        return self


@dataclass(frozen=True)
class Job:
    """A validated job: the schema plus its resolved paths and built components.

    Attributes
    ----------
    spec : JobSpec
        The validated job file.
    path : Path or None
        The job file (None for a job built in Python).
    base_dir : Path
        Folder against which relative paths were resolved.
    """

    spec: JobSpec
    path: Path | None = None
    base_dir: Path = field(default_factory=Path.cwd)

    @property
    def name(self) -> str:
        return self.spec.job.name

    def resolve(self, p: str) -> Path:
        """Resolve a path from the job file against :attr:`base_dir`."""
        q = Path(p).expanduser()
        return q if q.is_absolute() else (self.base_dir / q)

    # --- builders (import the stages lazily) ---------------------------------------
    def build_surface(self):
        """Build the part surface.

        Returns
        -------
        surface : NurbsSurface
        trim : list of (k, 2) float or None
            The STEP face's trim loops (when ``surface.trim``).
        flip : bool or None
            Whether ``Su x Sv`` must be flipped to point away from the material:
            known for a STEP face (its orientation in the solid), ``None`` ("decide
            from the setup") for generators and JSON surfaces with ``normals = "auto"``.
        """
        s = self.spec.surface
        if s is None:
            raise JobError(f"{self._where()}surface: this job's toolpaths come from [source] or [[operation]] "
                           "tables: plan it with orient_opt.plan, one operation at a time (Job.operations())")
        fixed = {"as-is": False, "flip": True}.get(s.normals)
        if s.generator is not None:
            from .nurbs import generators
            fn = getattr(generators, s.generator)
            try:
                return fn(**s.params), None, fixed
            except TypeError as exc:
                raise JobError(f"{self._where()}surface.params: {exc}") from None
        if s.json_file is not None:
            from .nurbs import NurbsSurface
            p = self._existing("surface.json", s.json_file)
            return NurbsSurface.from_json(p), None, fixed
        from .io import read_step
        p = self._existing("surface.step", s.step)
        faces = {f.index: f for f in read_step(p)}
        if isinstance(s.face, list):
            raise JobError(f"{self._where()}surface.face: a list of faces is planned as one operation per "
                           "face (orient_opt.plan); build_surface takes one face")
        if isinstance(s.face, str):
            named = [f for f in faces.values() if f.name == s.face]
            if not named:
                raise JobError(f"{self._where()}surface.face: {p.name} has no B-spline face named "
                               f"{s.face!r}; its faces are {[f.name for f in faces.values()][:20]}")
            return self._face(named[0], s, fixed)
        if s.face not in faces:
            raise JobError(f"{self._where()}surface.face: {p.name} has no B-spline face {s.face}; "
                           f"its B-spline faces are {sorted(faces)}")
        return self._face(faces[s.face], s, fixed)

    @staticmethod
    def _face(f, s, fixed):
        flip = f.reversed if fixed is None else (f.reversed != fixed)
        return f.surface, (f.trim_loops if s.trim else None), flip

    def build_tool(self):
        from .tools import from_dict
        try:
            return from_dict(dict(self.spec.tool), base_dir=self.base_dir)
        except OrientOptError as exc:
            raise JobError(f"{self._where()}tool: {exc}") from None

    def build_machine(self, tool=None):
        """The machine preset with the job's overrides.

        The kinematic tool length defaults to the tool's gauge length (tip to the
        spindle gauge line), so joint-space programs position the real tip.
        """
        from .kinematics import load_machine
        m = self.spec.machine
        overrides = dict(m.overrides)
        if tool is not None and not ({"tool_length", "tool_length_mm"} & set(overrides)):
            overrides["tool_length"] = float(tool.gauge_length)
        try:
            return load_machine(m.preset, **overrides)
        except OrientOptError as exc:
            raise JobError(f"{self._where()}machine: {exc}") from None

    @property
    def budget(self):
        """The job's :class:`~orient_opt.feed.budget.ToleranceBudget` (chord, nonlinear, blend)."""
        from .feed.budget import ToleranceBudget
        t = self.spec.tolerance
        return ToleranceBudget(contour=self.spec.contour_mm(), chord=self.spec.toolpath.chord_tol,
                               nonlinear=self.spec.feed.nonlinear_tol, blend=round(t.shares[2] * t.contour_mm, 12))

    def program_options(self, tool=None) -> dict:
        """The job's program conventions as :class:`orient_opt.post.ProgramData` keywords:
        spindle, coolant, plunge feed and the budget's controller shares (the blend
        tolerance, and the nonlinear share a TCP post may spend on merging blocks;
        ``tool``'s cutter radius is the centre those merged blocks keep on the path)."""
        f = self.spec.feed
        b = self.budget
        radius = float(getattr(getattr(tool, "cutter", None), "radius", 0.0))
        return {"spindle_rpm": f.spindle_rpm, "spindle_direction": f.spindle_direction,
                "spin_up_s": f.spin_up_s, "coolant": f.coolant,
                "plunge_mm_min": f.plunge_mm_min if f.plunge_mm_min is not None else 0.5 * f.feed_mm_min,
                "blend_tol": b.blend, "path_tol": b.nonlinear, "cutter_radius": radius}

    def setup_transform(self):
        """Return ``(R (3,3), t (3,))`` placing workpiece coordinates on the table."""
        import numpy as np
        rx, ry, rz = np.radians(self.spec.setup.rotation_deg)
        cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
        Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        return Rz @ Ry @ Rx, np.asarray(self.spec.setup.origin, dtype=float)

    def operations(self) -> list:
        """The job's operations in machining order (:func:`orient_opt.operations.operations_of`)."""
        from .operations import operations_of
        return operations_of(self)

    def with_values(self, **tables) -> "Job":
        """A copy with values replaced (``with_values(toolpath={"max_cc_points": 1000})``),
        validated like the job file.

        Raises
        ------
        JobError
            Naming the field, as for a job file.
        """
        data = self.spec.model_dump(by_alias=True, exclude_unset=True)
        for table, values in tables.items():
            data[table] = {**data.get(table, {}), **values}
        return parse_job(data, path=self.path, base_dir=self.base_dir)

    def preflight(self, dialect: str | None = None) -> None:
        """Every check that needs no planning work, so that a job fails before any stage runs.

        Each operation's tool and machine are built, its smoothing backend looked up,
        the G-code dialect (``dialect`` or ``output.dialect``) looked up and checked
        against each machine's family, the
        optional packages its files need found (STEP: the ``step`` extra), and the
        on-disk cache's environment settings read (:mod:`orient_opt.disk_cache`).

        Raises
        ------
        JobError, MissingDependencyError, InputError
            Naming the field and, for a missing package, the extra to install (an
            ``InputError`` names a bad cache setting).
        """
        from . import disk_cache
        from .errors import PostError, UnknownBackendError
        from .optimize.registry import get_backend
        from .post import get_dialect
        w = self._where()
        disk_cache.enabled()                  # the cache's environment settings, named when bad
        disk_cache.max_bytes()
        try:
            post = get_dialect(dialect or self.spec.output.dialect)
        except PostError as exc:
            raise JobError(f"--dialect: {exc}" if dialect else f"{w}output.dialect: {exc}") from None
        steps = [f for f in (self.spec.collision.part_mesh, *self.spec.collision.fixtures)
                 if f is not None and Path(f).suffix.lower() in (".step", ".stp")]
        for op in self.operations():
            spec = op.job.spec
            pre = f"operation[{op.index}]." if self.spec.operation else ""
            tool = op.job.build_tool()
            machine = op.job.build_machine(tool)
            try:
                post.check_machine(machine)
            except PostError as exc:
                where = "--dialect" if dialect else f"{w}output.dialect"
                raise type(exc)(f"{where}: {exc}") from None
            try:
                get_backend(spec.smoothing.backend)
            except UnknownBackendError as exc:
                raise JobError(f"{w}{pre}smoothing.backend: {exc}") from None
            if spec.surface is not None and spec.surface.step is not None:
                steps.append(spec.surface.step)
        if steps and not _module_available("OCP"):
            raise MissingDependencyError(
                f"{w}{steps[0]}: reading STEP files needs OpenCascade (cadquery-ocp), which is not "
                "installed; install the 'step' extra: pip install 'orient_opt[step]' (or \".[step]\" "
                "in a checkout)")

    def _where(self) -> str:
        return f"{self.path.name}: " if self.path is not None else ""

    def _existing(self, fieldname: str, p: str) -> Path:
        q = self.resolve(p)
        if not q.is_file():
            raise MissingFileError(f"{self._where()}{fieldname}: file not found: {q}")
        return q


def _module_available(name: str) -> bool:
    """Whether a package can be imported (found on the path), without importing it."""
    import importlib.util
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _format_validation_error(where: str, exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown key (check the spelling; see the README's job-file reference)"
    elif err["type"] == "missing":
        msg = "required key is missing"
    inp = err.get("input")
    received = "" if err["type"] == "missing" else f" (received {inp!r:.60})"
    if not err["loc"] and err["type"] == "value_error":      # a whole-job check names its fields
        loc, msg, received = "job", msg.removeprefix("Value error, "), ""
    more = f" [+{len(exc.errors()) - 1} more]" if len(exc.errors()) > 1 else ""
    return f"{where}{loc}: {msg}{received}{more}"


def parse_job(data: dict, *, path: Path | None = None, base_dir: Path | None = None) -> Job:
    """Validate a job given as a dict (the parsed TOML) and return a :class:`Job`.

    Raises
    ------
    JobError
        Naming the dotted field, what was received and what is expected.
    """
    where = f"{path.name}: " if path is not None else ""
    try:
        spec = JobSpec.model_validate(data)
    except ValidationError as exc:
        raise JobError(_format_validation_error(where, exc)) from None
    job = Job(spec=spec, path=path,
              base_dir=base_dir or (path.parent if path is not None else Path.cwd()))
    # files named in the job must exist now, not halfway through planning
    s = spec.surface
    if s is not None and s.json_file is not None:
        job._existing("surface.json", s.json_file)
    if s is not None and s.step is not None:
        job._existing("surface.step", s.step)
    from .operations import operations_of
    operations_of(job)            # each [[operation]] validated, its files found
    if spec.collision.part_mesh is not None:
        job._existing("collision.part_mesh", spec.collision.part_mesh)
    for i, fx in enumerate(spec.collision.fixtures):
        job._existing(f"collision.fixtures[{i}]", fx)
    return job


def load_job(path: str | Path | None = None) -> Job:
    """Read and validate a TOML job file (``None``: the bundled demo job).

    Parameters
    ----------
    path : str or Path, optional
        The job file. Relative paths inside it resolve against its folder.

    Returns
    -------
    Job
    """
    p = Path(path) if path is not None else DEMO_JOB
    if not p.is_file():
        raise MissingFileError(f"job file not found: {p}")
    return parse_job(read_toml(p), path=p.resolve())


def read_toml(path: str | Path, where: str = "") -> dict:
    """The table of a TOML file; a :class:`JobError` (``where`` + the file's name) for bad
    syntax or a file that is not UTF-8 text."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise JobError(f"{where}{p.name}: TOML syntax error: {exc}") from None
    except UnicodeDecodeError:
        raise JobError(f"{where}{p.name}: not a text (UTF-8) TOML file") from None

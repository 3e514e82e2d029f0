"""The report page: sections fed from lists, rendered from a :class:`ReportData`.

``JOB_SECTIONS`` render once; ``OPERATION_SECTIONS`` once per operation of the job
(under a heading of their own when the job has several).  Each section function takes
a :class:`Ctx` and returns a :class:`Section` or ``None`` (nothing to show).  The page
inlines plotly.js once; each figure is a JSON island handed to ``Plotly.newPlot``.
The head carries ``<meta name="orient-opt-report" content="{schema, content}">``:
``content`` lists what the page shows, so a regeneration can refuse to replace a
report by one that shows less.

Every number in a table carries ``data-key`` = its dotted path into the embedded
``report-meta`` JSON, so a reader (or a test) can check the page against the data.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field

import numpy as np

from . import figures
from .data import SCHEMA, ReportData

__all__ = ["render", "Section", "Ctx", "JOB_SECTIONS", "OPERATION_SECTIONS", "content_of",
           "metric_label"]


@dataclass
class Ctx:
    """What a section function sees: the whole data, the operation it renders (or
    None for job sections), and the figure registry it adds to."""

    data: ReportData
    k: int | None = None
    figures: list = field(default_factory=list)
    islands: list = field(default_factory=list)
    content: set = field(default_factory=set)

    @property
    def meta(self) -> dict:
        return self.data.meta

    @property
    def op(self) -> dict:
        return self.data.operations[self.k]

    @property
    def A(self) -> dict:
        return self.data.op_arrays(self.k)

    def key(self, *path) -> str:
        base = [] if self.k is None else ["operations", str(self.k)]
        return ".".join(base + [str(p) for p in path])

    def figure(self, name: str, fig: dict | None, css_class: str = "figure") -> str:
        """A placeholder div for ``fig`` (registered for the page's script)."""
        if fig is None:
            return ""
        fid = f"fig-{name}" + ("" if self.k in (None, 0) else f"-{self.k}")
        self.figures.append((fid, fig))
        self.content.add(f"figure:{name}")
        return f"<div class='{css_class}' id='{fid}' data-spec='{fid}-spec'></div>"

    def island(self, name: str, obj) -> None:
        self.islands.append((name, obj))


@dataclass(frozen=True)
class Section:
    id: str
    title: str
    body: str


# ----------------------------------------------------------------------------- formatting
def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not np.isfinite(v):
            return "—"
        a = abs(v)
        if v == 0:
            return "0"
        if a >= 10 ** digits:
            return f"{v:.0f}"
        if a >= 1e-3:
            return f"{v:.{digits}g}"
        return f"{v:.{digits - 1}e}"
    return html.escape(str(v))


def _num(v, key: str | None, cls: str = "") -> str:
    """A numeric table cell with its data-key."""
    numeric = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
    attr = f" data-key='{html.escape(key)}'" if key and numeric and v is not None else ""
    klass = " ".join(c for c in ("num" if numeric or v is None else "", cls) if c)
    return f"<td class='{klass}'{attr}>{_fmt(v)}</td>"


def _esc(s) -> str:
    return html.escape(str(s))


_UNIT_POW = {"velocity": ("", "/mm", "/s"), "acceleration": ("²", "/mm²", "/s²"),
             "jerk": ("³", "/mm³", "/s³")}


#: ``plan.json`` metric key -> ``(label, unit, better)`` (see :func:`metric_label`).
METRIC_LABELS = {
    "cc_points": ("CC points", "", None),
    "chord_error_max_mm": ("chord error, max", "mm", "lower"),
    "scallop_max_mm": ("scallop height, max", "mm", "lower"),
    "nonlinear_error_max_mm": ("nonlinear (tip) error, max", "mm", "lower"),
    "orientation_error_max_deg": ("orientation error, max", "deg", "lower"),
    "cycle_time_s": ("cycle time on the controller", "s", "lower"),
    "cycle_time_path_exact_s": ("cycle time, path-exact schedule", "s", "lower"),
    "corner_error_max_mm": ("controller corner rounding, max (predicted)", "mm", "lower"),
    "feed_floor_s": ("feed floor (engaged length / feed)", "s", None),
    "collisions": ("poses in collision", "poses", "lower"),
    "collision_moves": ("moves in collision", "moves", "lower"),
    "min_clearance_mm": ("min clearance (shank, holder, spindle)", "mm", "higher"),
    "limit_violations": ("joint-limit violations", "poses", "lower"),
    # links between passes and operations (orient_opt.planner.job_plan)
    "cycle_time_retract_s": ("cycle time with the post's retracts instead of links", "s", "lower"),
    "link_time_s": ("time in links", "s", "lower"),
    "links": ("links between passes", "links", None),
    "links_direct": ("direct links", "links", None),
    "links_lift": ("lifted links", "links", None),
    "links_safe_plane": ("links via the safe plane", "links", None),
    "links_source": ("links kept from the source (unchecked)", "links", None),
    "colliding_links": ("links in collision", "links", "lower"),
    "operations": ("operations in the job", "operations", None),
}


def metric_label(key: str, letters) -> tuple[str, str, str | None]:
    """``(label, unit, better)`` of a ``plan.json`` metric key; ``better`` is
    ``"lower"``, ``"higher"`` or None (not a quality)."""
    if key in METRIC_LABELS:
        return METRIC_LABELS[key]
    parts = key.split("_")
    if len(parts) >= 3 and parts[1] in _UNIT_POW and parts[0] in ("a", "c"):
        L = letters[0] if parts[0] == "a" else letters[1]
        stat = {"max": "max", "rms": "RMS"}.get(parts[2], parts[2])
        per_time = key.endswith(("_deg_s", "_deg_s2", "_deg_s3"))
        unit = "deg" + _UNIT_POW[parts[1]][2 if per_time else 1]
        where = "per time" if per_time else "per tip arc length"
        return f"{L.upper()} {parts[1]}, {stat} ({where})", unit, "lower"
    unit = next((u for suf, u in (("_mm", "mm"), ("_deg", "deg"), ("_s", "s")) if key.endswith(suf)), "")
    return key.replace("_", " "), unit, None


def _best(values: list, better: str | None):
    vals = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if better is None or not vals:
        return None
    return min(vals) if better == "lower" else max(vals)


def _ratio(v, ref) -> str:
    if not isinstance(v, (int, float)) or not isinstance(ref, (int, float)) or ref == 0:
        return "—"
    r = v / ref
    return f"{r:.3g}× ({(r - 1) * 100:+.1f} %)"


# ----------------------------------------------------------------------------- sections
def _status(ctx: Ctx) -> Section:
    m = ctx.meta
    ok = m.get("status") == "ok"
    ops = ctx.data.operations
    reasons = m.get("reasons") or []
    body = [f"<div class='verdict {'ok' if ok else 'bad'}' id='verdict'>"
            f"{'✔ Planned clean' if ok else '✘ Not clean: ' + _esc(m.get('status'))}</div>"]
    if reasons:
        body.append("<ul class='reasons'>" + "".join(f"<li>{_esc(r)}</li>" for r in reasons) + "</ul>")
    elif ok:
        body.append("<p class='note'>No pose or move in collision, every pose reachable and within "
                    "the joint limits; the G-code program was written.</p>")
    if m.get("warnings"):
        body.append("<ul class='warnings'>" + "".join(f"<li>⚠ {_esc(w)}</li>" for w in m["warnings"])
                    + "</ul>")
    rows = [("job", _esc(m.get("job"))), ("machine", _esc(m.get("machine"))),
            ("axes", _esc("".join(m.get("axis_names") or [])))]
    start = m.get("start")
    if start:
        home = " ".join(f"{a}{_fmt(v)}" for a, v in zip(m.get("axis_names") or "XYZAC", start.get("home") or []))
        where = f"from {_esc(start.get('from'))} ({home}, machine joints)" if start.get("used") else "the safe start"
        rows.append(("program start", f"{where}: {_esc(start.get('note'))}"))
    table = "".join(f"<tr><th>{a}</th><td>{b}</td></tr>" for a, b in rows)
    for k, op in enumerate(ops):
        met = op.get("metrics") or {}
        lim = op.get("limits") or {}
        key = Ctx(ctx.data, k).key
        facts = [("CC points / poses of the program",
                  f"{_fmt(op.get('cc_points'))} / {_fmt(op.get('poses'))}"),
                 ("passes", _fmt(op.get("passes")))]
        table += "".join(f"<tr><th>{a}</th><td class='num'>{b}</td></tr>" for a, b in facts)
        for label, mk in (("poses in collision", "collisions"), ("moves in collision", "collision_moves"),
                          ("joint-limit violations", "limit_violations")):
            v = met.get(mk)
            cls = "ok" if v == 0 else ("bad" if v else "")
            table += f"<tr><th>{label}</th>{_num(v, key('metrics', mk), cls)}</tr>"
        mc, cl = met.get("min_clearance_mm"), lim.get("clearance_mm")
        cls = "" if mc is None or cl is None else ("ok" if mc >= cl else "bad")
        table += (f"<tr><th>min clearance (limit {_fmt(cl)} mm)</th>"
                  f"{_num(mc, key('metrics', 'min_clearance_mm'), cls)}</tr>")
        ct = met.get("cycle_time_s")
        base = ((op.get("baselines") or {}).get("normals") or {}).get("cycle_time_s")
        table += (f"<tr><th>cycle time (s)</th>{_num(ct, key('metrics', 'cycle_time_s'))}"
                  f"<td class='note'>normals baseline {_fmt(base)} s, {_ratio(ct, base)}</td></tr>")
        if len(ops) > 1:
            table += (f"<tr><th>operation {k + 1}</th><td>{_esc(op.get('name'))}: "
                      f"{_esc(op.get('status'))}</td></tr>")
    body.append(f"<table class='facts'>{table}</table>")
    if m.get("source") == "plan.json":
        body.append("<p class='warn'>Built from <code>plan.json</code> alone (no "
                    "<code>report_data.npz</code> next to it): no per-pose clearance, worst poses "
                    "or 3-D views. Plan the job again to get them.</p>")
    ctx.content.add("status")
    return Section("status", "1. Did it plan clean?", "".join(body))


def _clearance(ctx: Ctx) -> Section:
    op, A = ctx.op, ctx.A
    lim = (op.get("limits") or {}).get("clearance_mm")
    body = []
    fig = figures.clearance(op, A)
    if fig is None:
        body.append("<p class='note'>No clearance data: collision checking was off for this job, "
                    "or the data comes from <code>plan.json</code> alone.</p>")
        return Section("clearance", "2. Where is clearance tightest?", "".join(body))
    n = len(A["clr_index"])
    body.append(f"<p class='note'>Signed distance from the shank, holder and spindle to the part "
                f"(collision checker, FCL) at {n} of the {len(A['s'])} poses (one CC point in "
                f"{max(1, round((op.get('cc_points') or n) / max(n, 1)))}), over the tip "
                f"arc length of the planned path. Dashed red: the job's clearance limit "
                f"({_fmt(lim)} mm); numbered diamonds: the worst poses below.</p>")
    body.append(ctx.figure("clearance", fig))
    ctx.content.add("clearance")
    worst = op.get("worst_poses") or []
    letters = [a.lower() for a in ctx.meta["axis_names"][3:5]]
    if worst:
        head = ("<tr><th>#</th><th>pose</th><th>pass</th><th>s (mm)</th><th>component</th>"
                "<th>clearance (mm)</th><th>over the limit (mm)</th>"
                + "".join(f"<th>{L.upper()} (deg)</th>" for L in letters)
                + "<th>tip X, Y, Z (mm)</th><th></th></tr>")
        rows = [head]
        for j, w in enumerate(worst):
            key = lambda f: ctx.key("worst_poses", j, f)  # noqa: E731, B023
            mg = w.get("margin_mm")
            cls = "bad" if w.get("colliding") or (mg is not None and mg < 0) else ""
            rows.append(
                f"<tr class='{cls}'><td>{w['rank']}</td>{_num(w['index'], key('index'))}"
                f"{_num(w['pass'], key('pass'))}{_num(w['s_mm'], key('s_mm'))}"
                f"<td>{_esc(w.get('component'))}{' (collides)' if w.get('colliding') else ''}</td>"
                f"{_num(w.get('clearance_mm'), key('clearance_mm'), cls)}{_num(mg, key('margin_mm'), cls)}"
                + "".join(_num(w.get(f"{L}_deg"), key(f"{L}_deg")) for L in letters)
                + f"<td>{', '.join(f'{x:.3f}' for x in w['tip'])}</td>"
                f"<td><a href='#view3d' class='goto' data-pose='{w['index']}'>show in 3-D</a></td></tr>")
        body.append("<h3>Worst poses</h3><table class='worst'>" + "".join(rows) + "</table>")
        ctx.content.add("worst-poses")
        cells = []
        for j, w in enumerate(worst):
            fig = figures.closeup(op, A, j)
            if fig is None:
                continue
            gap = w.get("gap")
            cap = f"#{w['rank']}: pose {w['index']}, pass {w['pass']}, s {_fmt(w['s_mm'])} mm — "
            if w.get("colliding"):
                cap += f"{_esc(w.get('component'))} collides with the part"
                if w.get("contacts"):
                    cap += " (red: contacts)"
            else:
                cap += f"{_esc(w.get('component'))} {_fmt(w.get('clearance_mm'))} mm from the part"
                if gap:
                    cap += " (red: nearest points)"
            cells.append(f"<figure class='closeup'>{ctx.figure(f'closeup-{j}', fig, 'figure small')}"
                         f"<figcaption>{cap}</figcaption></figure>")
        if cells:
            body.append("<div class='grid'>" + "".join(cells) + "</div>")
            ctx.content.add("closeups")
    return Section("clearance", "2. Where is clearance tightest?", "".join(body))


def _avoidance(ctx: Ctx) -> Section:
    op, A = ctx.op, ctx.A
    col = op.get("collision") or {}
    comps = col.get("components") or []
    met = op.get("metrics") or {}
    if not comps:
        return Section("avoidance", "3. What did avoidance change?",
                       "<p class='note'>Collision checking was off for this job.</p>")
    clr_min = {}
    for c in comps:
        v = A.get(f"clr.{c}")
        if v is not None and np.isfinite(v).any():
            clr_min[c] = float(np.nanmin(v))
    has_moves = "moves_before" in col or "moves_after" in col
    head = ("<tr><th>component</th><th>poses colliding, nominal axes</th><th>after avoidance</th>"
            + ("<th>moves before</th><th>moves after</th>" if has_moves else "")
            + "<th>min clearance after (mm)</th></tr>")
    rows = [head]
    for c in comps:
        b, a = (col.get("before") or {}).get(c), (col.get("after") or {}).get(c)
        r = (f"<tr><td>{_esc(c)}</td>{_num(b, ctx.key('collision', 'before', c), 'bad' if b else '')}"
             f"{_num(a, ctx.key('collision', 'after', c), 'bad' if a else 'ok')}")
        if has_moves:
            r += (_num((col.get("moves_before") or {}).get(c), ctx.key("collision", "moves_before", c))
                  + _num((col.get("moves_after") or {}).get(c), ctx.key("collision", "moves_after", c)))
        note = ""
        if c == "cutter" and clr_min.get(c) is not None:
            note = (f" <span class='note'>(cutting contact; overlap allowed up to the gouge allowance "
                    f"{_fmt((op.get('limits') or {}).get('gouge_tol_mm'))} mm)</span>")
        r += f"<td class='num'>{_fmt(clr_min.get(c))}{note}</td></tr>"
        rows.append(r)
    body = ["<table>" + "".join(rows) + "</table>"]
    sm = op.get("smoothing") or {}
    facts = []
    if sm:
        facts.append(f"avoidance: {_esc(sm.get('avoidance', '—'))}; {_fmt(sm.get('halfspaces'))} "
                     f"orientation constraints; {_fmt(sm.get('solves'))} smoothing solve(s); "
                     f"{_fmt(sm.get('refinement_rounds'))} re-plan(s) for densified poses or moves")
    if "dev_deg" in A:
        facts.append(f"largest tool-axis change from the nominal: {_fmt(float(np.nanmax(A['dev_deg'])))} deg")
    facts.append(f"colliding moves after: {_fmt(met.get('collision_moves'))}")
    body.append("<p class='note'>" + "; ".join(facts) + ".</p>")
    body.append(ctx.figure("avoidance", figures.avoidance(ctx.meta, op, A)))
    ctx.content.add("avoidance")
    return Section("avoidance", "3. What did avoidance change?", "".join(body))


_COMPARE = ["cycle_time_s", "a_jerk_max", "c_jerk_max", "a_acceleration_max", "c_acceleration_max",
            "a_velocity_max", "c_velocity_max", "nonlinear_error_max_mm", "collisions",
            "collision_moves", "limit_violations", "min_clearance_mm"]


def _methods(op):
    base = {k: v for k, v in (op.get("baselines") or {}).items() if isinstance(v, dict) and "error" not in v}
    return {"optimized": op.get("metrics") or {}, **base}


def _metric_rows(ctx: Ctx, keys, ratio: bool):
    op = ctx.op
    letters = ctx.meta["axis_names"][3:5]
    methods = _methods(op)
    names = list(methods)
    head = ("<tr><th>metric</th><th>unit</th>" + "".join(f"<th>{_esc(n)}</th>" for n in names)
            + ("<th>optimized ÷ normals</th><th>optimized ÷ best baseline</th>" if ratio else "") + "</tr>")
    rows = [head]
    for k in keys:
        vals = [methods[n].get(k) for n in names]
        if all(v is None for v in vals):
            continue
        label, unit, better = metric_label(k, letters)
        best = _best(vals, better)
        cells = ""
        for n, v in zip(names, vals):
            path = ("metrics", k) if n == "optimized" else ("baselines", n, k)
            star = best is not None and v == best and len([x for x in vals if x is not None]) > 1
            cells += _num(v, ctx.key(*path), "best" if star else "")
        if ratio:
            v0 = methods["optimized"].get(k)
            ref = (methods.get("normals") or {}).get(k)
            bl = [methods[n].get(k) for n in names[1:]]
            bb = _best(bl, better)
            counts = unit in ("poses", "moves")
            if counts:
                cells += (f"<td class='num'>{_fmt(None if v0 is None or ref is None else v0 - ref)}</td>"
                          f"<td class='num'>{_fmt(None if v0 is None or bb is None else v0 - bb)}</td>")
            else:
                cells += f"<td class='num'>{_ratio(v0, ref)}</td><td class='num'>{_ratio(v0, bb)}</td>"
        rows.append(f"<tr><td>{_esc(label)}</td><td>{_esc(unit)}</td>{cells}</tr>")
    return "<table class='metrics'>" + "".join(rows) + "</table>"


def _headline(ctx: Ctx) -> str:
    """One line: the optimized plan against the seed paper's normals."""
    met = ctx.op.get("metrics") or {}
    ref = (ctx.op.get("baselines") or {}).get("normals") or {}
    letters = ctx.meta["axis_names"][3:5]
    bits = []
    for k, name in (("a_jerk_max", f"max {letters[0]} jerk"), ("c_jerk_max", f"max {letters[1]} jerk"),
                    ("cycle_time_s", "cycle time")):
        v, r = met.get(k), ref.get(k)
        if isinstance(v, (int, float)) and isinstance(r, (int, float)) and r:
            bits.append(f"{name} <b>{(v / r - 1) * 100:+.1f} %</b>")
    c0, c1 = ref.get("collisions"), met.get("collisions")
    if isinstance(c0, int) and isinstance(c1, int):
        bits.append(f"poses in collision {c0} → {c1}")
    return ("<p class='headline'>Against the normals baseline: " + ", ".join(bits) + ".</p>") if bits else ""


def _comparison(ctx: Ctx) -> Section:
    body = [_headline(ctx),
            "<p class='note'>★ marks the best value of each row. Rotary rates are per mm of tip "
            "path; counts differ by (optimized − baseline). Baselines: <b>normals</b> (surface "
            "normals, no smoothing, the seed paper's method), <b>moving-average</b> (a window "
            "filter of it), <b>uniform</b> (uniform parameter step, same CC-point count); the "
            "baselines are not collision-avoided.</p>",
            _metric_rows(ctx, _COMPARE, ratio=True)]
    ctx.content.add("comparison")
    return Section("comparison", "4. How much smoother and faster than the baselines?", "".join(body))


def _view3d(ctx: Ctx) -> Section | None:
    op, A = ctx.op, ctx.A
    if "tip" not in A:
        return None
    worst = op.get("worst_poses") or []
    pose = worst[0]["index"] if worst else 0
    fig, extra = figures.view3d(ctx.meta, op, A, ctx.data.arrays, pose)
    fid = "fig-view3d" + ("" if ctx.k in (None, 0) else f"-{ctx.k}")
    ctx.island(f"{fid}-extra", extra)
    part = ctx.meta.get("part")
    if part:
        note = (f"Part: {part['faces_shown']:,} of {part['faces']:,} triangles"
                + (" (quadric decimation)" if part["decimated"] else " (full mesh)")).replace(",", " ")
        ctx.content.add("part")
    else:
        note = "No part mesh (collision checking off)"
    opts = "".join(f"<option value='{i}'>{_esc(q['title'])}</option>"
                   for i, q in enumerate(extra["quantities"]))
    wb = "".join(f"<button type='button' class='worst-btn' data-pose='{w['index']}'>"
                 f"worst {w['rank']}</button>" for w in worst)
    N = len(A["s"])
    controls = (f"<div class='controls' data-fig='{fid}'>"
                f"<label>colour by <select class='quantity'>{opts}</select></label> "
                f"<label>tool at pose <input type='range' class='pose-range' min='0' max='{N - 1}' "
                f"value='{pose}'> <input type='number' class='pose-num' min='0' max='{N - 1}' value='{pose}'>"
                f"</label> {wb} <button type='button' class='home-btn'>whole part</button> "
                f"<span class='pose-info'></span></div>")
    body = [f"<p class='note'>{note}; toolpath of {N} poses (rapids hidden, see legend). Drag to "
            "rotate, scroll to zoom, click the path to move the tool there.</p>", controls,
            ctx.figure("view3d", fig, "figure tall")]
    ctx.content.add("view3d")
    return Section("view3d", "5. 3-D view", "".join(body))


def _along_path(ctx: Ctx) -> Section | None:
    op, A = ctx.op, ctx.A
    parts = []
    fig = figures.rotary(ctx.meta, op, A)
    if fig is not None:
        parts.append("<h3>Rotary axes</h3><p class='note'>At the CC points over the planned tip arc "
                     "length; derivatives are finite differences over it (none across a retract). "
                     "Long series are drawn as min/max envelopes per pixel column, so every peak "
                     "shows; the optimized plan is drawn on top.</p>")
        parts.append(ctx.figure("rotary", fig))
        ctx.content.add("rotary")
    fig = figures.feed(ctx.meta, op, A)
    if fig is not None:
        parts.append("<h3>Feed and rotary rates</h3><p class='note'>Tip feed of each block of the "
                     "feed schedule; the baselines' series are as <code>plan.json</code> keeps "
                     "them. Below: the optimized plan's rotary rates, dashed red the machine's "
                     "velocity limits.</p>")
        parts.append(ctx.figure("feed", fig))
        ctx.content.add("feed")
    if not parts:
        return None
    return Section("along-path", "6. Along the path", "".join(parts))


def _metrics(ctx: Ctx) -> Section:
    methods = _methods(ctx.op)
    keys = []
    for m in methods.values():
        keys += [k for k in m if k not in keys]
    order = ["cc_points", "chord_error_max_mm", "scallop_max_mm", "nonlinear_error_max_mm",
             "orientation_error_max_deg", "cycle_time_s", "feed_floor_s", "collisions",
             "collision_moves", "min_clearance_mm", "limit_violations"]
    keys = [k for k in order if k in keys] + sorted(k for k in keys if k not in order)
    ctx.content.add("metrics")
    return Section("metrics", "7. All metrics", "<p class='note'>★ best of the row. "
                   "DESIGN.md §8 definitions.</p>" + _metric_rows(ctx, keys, ratio=False))


def _details(ctx: Ctx) -> Section:
    m = ctx.meta
    tim = m.get("timings_s") or {}
    body = []
    if tim:
        body.append("<h3>Stage timings (s)</h3><table><tr>" + "".join(f"<th>{_esc(k)}</th>" for k in tim)
                    + "</tr><tr>" + "".join(_num(v, f"timings_s.{k}") for k, v in tim.items())
                    + "</tr></table>")
    for op in ctx.data.operations:
        sm = op.get("smoothing") or {}
        if sm:
            flat = {a: b for a, b in sm.items() if not isinstance(b, (dict, list))}
            body.append("<h3>Smoothing</h3><table>" + "".join(
                f"<tr><th>{_esc(a)}</th><td>{_fmt(b) if not isinstance(b, str) else _esc(b)}</td></tr>"
                for a, b in flat.items()) + "</table>")
        tool = op.get("tool") or {}
        if tool.get("components"):
            body.append("<h3>Tool assembly</h3><table><tr><th>component</th><th>kind</th>"
                        "<th>z from the tip (mm)</th><th>radius (mm)</th></tr>" + "".join(
                            f"<tr><td>{_esc(c['name'])}</td><td>{_esc(c['kind'])}</td>"
                            f"<td class='num'>{_fmt(c['z0'])} – {_fmt(c['z1'])}</td>"
                            f"<td class='num'>{_fmt(c['r0'])} – {_fmt(c['r1'])}</td></tr>"
                            for c in tool["components"]) + "</table>")
    return Section("details", "8. Details", "".join(body))


JOB_SECTIONS = [_status]
OPERATION_SECTIONS = [_clearance, _avoidance, _comparison, _view3d, _along_path, _metrics]
TAIL_SECTIONS = [_details]


# ----------------------------------------------------------------------------- page
_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:0;color:#1d1d1f;background:#fafafa}
main{max-width:1280px;margin:0 auto;padding:16px 28px 60px;background:white}
nav{background:#fff;border-bottom:1px solid #ddd;padding:6px 28px;font-size:13px;z-index:10}
nav a{margin-right:14px;color:#1f4fbf;text-decoration:none}
h1{font-size:22px;margin:10px 0 2px}h2{font-size:18px;border-bottom:2px solid #1f4fbf;padding-bottom:3px;margin-top:34px}
h3{font-size:15px;margin:18px 0 6px}
table{border-collapse:collapse;margin:8px 0;font-size:13px}td,th{border:1px solid #d5d5d5;padding:3px 8px;vertical-align:top}
th{background:#f3f4f6;text-align:left;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.ok{color:#1a7f37;font-weight:600}.bad{color:#c0392b;font-weight:600}td.best{font-weight:700;background:#e9f6ec}
td.best::after{content:' ★';color:#1a7f37}.note{color:#555;font-size:12.5px}.warn{background:#fff4d6;padding:6px 10px;border-left:4px solid #e0a800}
.verdict{font-size:20px;font-weight:700;padding:8px 14px;border-radius:6px;display:inline-block;margin:6px 0}
.verdict.ok{background:#e3f4e7;color:#1a7f37}.verdict.bad{background:#fbe4e1;color:#b02a1a}
tr.bad td{background:#fdeeee}.grid{display:flex;flex-wrap:wrap;gap:10px}
figure.closeup{margin:0;width:400px;border:1px solid #ddd}figure.closeup figcaption{font-size:12px;padding:4px 6px;color:#333}
.figure{width:100%;min-height:200px}.figure.small{width:398px;height:380px;min-height:380px}.figure.tall{min-height:680px}
.controls{font-size:13px;margin:6px 0}.controls button{margin-left:4px}.pose-info{margin-left:10px;color:#333;font-variant-numeric:tabular-nums}
code{background:#f1f1f1;padding:0 3px}.headline{font-size:15px}
"""

_JS = r"""
(function(){
  var st=document.getElementById('js-status');
  function dec(o){
    if(!o||typeof o!=='object'||!o.bdata) return o;
    var b=atob(o.bdata), u=new Uint8Array(b.length);
    for(var i=0;i<b.length;i++) u[i]=b.charCodeAt(i);
    var T={f4:Float32Array,f8:Float64Array,i4:Int32Array,i2:Int16Array,i1:Int8Array,u1:Uint8Array,u2:Uint16Array,u4:Uint32Array}[o.dtype];
    return new T(u.buffer);
  }
  function island(id){var e=document.getElementById(id); return e?JSON.parse(e.textContent):null;}
  function frame(a){ // same construction as geometry.axis_frame
    var n=Math.hypot(a[0],a[1],a[2]); a=[a[0]/n,a[1]/n,a[2]/n];
    var r=Math.abs(a[0])<0.9?[1,0,0]:[0,1,0];
    var u=[a[1]*r[2]-a[2]*r[1],a[2]*r[0]-a[0]*r[2],a[0]*r[1]-a[1]*r[0]], m=Math.hypot(u[0],u[1],u[2]);
    u=[u[0]/m,u[1]/m,u[2]/m]; var w=[a[1]*u[2]-a[2]*u[1],a[2]*u[0]-a[0]*u[2],a[0]*u[1]-a[1]*u[0]];
    return [u,w,a];
  }
  function setup3d(div, X){
    var ctl=document.querySelector(".controls[data-fig='"+div.id+"']");
    var tip=dec(X.tip), ax=dec(X.axis), pof=dec(X.point_of), tf=X.tool_frame.map(dec);
    var info=X.pose_info, S=dec(info.s), PS=dec(info.pass), R1=dec(info.r1), R2=dec(info.r2);
    var Q=X.quantities.map(function(q){return {title:q.title, v:dec(q.values), cs:q.colorscale, lo:q.cmin, hi:q.cmax};});
    var N=S.length, pt2pose=new Int32Array(X.n_points).fill(-1);
    for(var i=0;i<N;i++) pt2pose[pof[i]]=i;
    var qsel=ctl.querySelector('.quantity'), rng=ctl.querySelector('.pose-range'), num=ctl.querySelector('.pose-num'), out=ctl.querySelector('.pose-info');
    var names=document.documentElement.dataset.axes.split('');
    function colour(k){
      var q=Q[k], c=new Float32Array(X.n_points).fill(NaN);
      for(var i=0;i<N;i++) c[pof[i]]=q.v[i];
      Plotly.restyle(div,{'line.color':[c],'line.colorscale':[q.cs],'line.cmin':[q.lo],'line.cmax':[q.hi],
        'line.colorbar.title.text':[q.title]},[X.path_trace]);
    }
    function pose(i){
      i=Math.max(0,Math.min(N-1,i|0)); rng.value=i; num.value=i;
      var t=[tip[3*i],tip[3*i+1],tip[3*i+2]], F=frame([ax[3*i],ax[3*i+1],ax[3*i+2]]);
      var xs=[],ys=[],zs=[];
      tf.forEach(function(v){
        var n=v.length/3, x=new Float32Array(n), y=new Float32Array(n), z=new Float32Array(n);
        for(var j=0;j<n;j++){var a=v[3*j],b=v[3*j+1],c=v[3*j+2];
          x[j]=t[0]+F[0][0]*a+F[1][0]*b+F[2][0]*c; y[j]=t[1]+F[0][1]*a+F[1][1]*b+F[2][1]*c; z[j]=t[2]+F[0][2]*a+F[1][2]*b+F[2][2]*c;}
        xs.push(x); ys.push(y); zs.push(z);
      });
      xs.push([t[0]]); ys.push([t[1]]); zs.push([t[2]]);
      Plotly.restyle(div,{x:xs,y:ys,z:zs},X.tool_traces.concat([X.selected_trace]));
      var txt='pose '+i+', pass '+PS[i]+', s '+S[i].toFixed(1)+' mm, '+names[3]+' '+R1[i].toFixed(2)+'°, '+names[4]+' '+R2[i].toFixed(2)+'°';
      Q.forEach(function(q){ if(q.title!=='pass' && isFinite(q.v[i])) txt+=', '+q.title.split(' (')[0].split(' |')[0]+' '+q.v[i].toPrecision(4); });
      out.textContent=txt; div.dataset.pose=i;
    }
    var home=JSON.parse(JSON.stringify(div._fullLayout.scene.camera));
    function look(i){ // camera onto the tool at pose i: scene units are (p - mid) / span * aspectratio
      var sc=div._fullLayout.scene, ar=sc.aspectratio, K=['x','y','z'], c={}, e={}, cam=sc.camera, d=[], n=0;
      var m=[tip[3*i]+ax[3*i]*X.look_at, tip[3*i+1]+ax[3*i+1]*X.look_at, tip[3*i+2]+ax[3*i+2]*X.look_at];
      K.forEach(function(k,j){var r=sc[k+'axis'].range; c[k]=(m[j]-(r[0]+r[1])/2)/(r[1]-r[0])*ar[k];
        d.push(cam.eye[k]-cam.center[k]);});
      // from the side of the tool (the current view direction without its part along the
      // axis), a little from the spindle end
      var a=[ax[3*i],ax[3*i+1],ax[3*i+2]], da=d[0]*a[0]+d[1]*a[1]+d[2]*a[2];
      d=d.map(function(v,j){return v-da*a[j];}); n=Math.hypot(d[0],d[1],d[2]);
      if(n<1e-6){d=[a[1],-a[0],0]; n=Math.hypot(d[0],d[1])||1;}
      d=d.map(function(v,j){return v/n+0.35*a[j];}); n=Math.hypot(d[0],d[1],d[2]);
      var r0=sc.xaxis.range, dist=Math.min(Math.max(X.look_dist/(r0[1]-r0[0])*ar.x,0.15),2.5);
      K.forEach(function(k,j){e[k]=c[k]+d[j]/n*dist;});
      Plotly.relayout(div,{'scene.camera':{center:c,eye:e,up:{x:0,y:0,z:1}}});
    }
    qsel.addEventListener('change',function(){colour(+qsel.value);});
    rng.addEventListener('input',function(){pose(+rng.value);});
    num.addEventListener('change',function(){pose(+num.value);});
    ctl.querySelectorAll('.worst-btn').forEach(function(b){b.addEventListener('click',function(){pose(+b.dataset.pose); look(+b.dataset.pose);});});
    ctl.querySelector('.home-btn').addEventListener('click',function(){Plotly.relayout(div,{'scene.camera':home});});
    document.querySelectorAll('a.goto').forEach(function(a){a.addEventListener('click',function(){pose(+a.dataset.pose); look(+a.dataset.pose);});});
    div.on('plotly_click',function(ev){var p=ev.points&&ev.points[0]; if(p&&p.curveNumber===X.path_trace&&pt2pose[p.pointNumber]>=0) pose(pt2pose[p.pointNumber]);});
    pose(X.pose);
  }
  try{
    var jobs=[];
    document.querySelectorAll('div.figure[data-spec]').forEach(function(div){
      var spec=island(div.dataset.spec);
      jobs.push(Plotly.newPlot(div,spec.data,spec.layout,{displaylogo:false,responsive:true}).then(function(){
        var X=island(div.id+'-extra'); if(X) setup3d(div,X);
      }));
    });
    Promise.all(jobs).then(function(){st.textContent='ok'; document.body.dataset.ready='1';},
      function(e){st.textContent='error: '+e; console.error(e);});
  }catch(err){st.textContent='error: '+err; throw err;}
})();
"""


def content_of(html_text: str) -> set | None:
    """What a report page shows (its ``orient-opt-report`` meta tag), or None for a page
    without one (an older report)."""
    import re

    m = re.search(r"<meta name='orient-opt-report' content='([^']*)'>", html_text[:20000])
    if not m:
        return None
    try:
        return set(json.loads(html.unescape(m.group(1))).get("content") or [])
    except (ValueError, AttributeError):
        return None


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def render(data: ReportData) -> tuple[str, set]:
    """The report page of ``data``; returns ``(html, content)``.

    Deterministic: the same data gives the same bytes (no timestamps, no random ids).
    """
    ctx = Ctx(data)
    sections: list[tuple[str | None, Section]] = []
    for fn in JOB_SECTIONS:
        sec = fn(ctx)
        if sec is not None:
            sections.append((None, sec))
    ops = data.operations
    for k in range(len(ops)):
        ctx.k = k
        for fn in OPERATION_SECTIONS:
            sec = fn(ctx)
            if sec is not None:
                sections.append((ops[k].get("name") if len(ops) > 1 else None, sec))
    ctx.k = None
    for fn in TAIL_SECTIONS:
        sec = fn(ctx)
        if sec is not None:
            sections.append((None, sec))

    m = data.meta
    title = f"orient_opt report — {m.get('job')}"
    tag = html.escape(json.dumps({"schema": SCHEMA, "content": sorted(ctx.content)}), quote=True)
    nav = "".join(f"<a href='#{s.id}{'' if not g else '-' + _esc(g)}'>{_esc(s.title.split('. ', 1)[-1])}</a>"
                  for g, s in sections if g is None or s.id == "clearance")
    out = [f"<!DOCTYPE html><html lang='en' data-axes='{_esc(''.join(m.get('axis_names') or []))}'>"
           f"<head><meta charset='utf-8'><meta name='orient-opt-report' content='{tag}'>"
           f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
           f"<title>{_esc(title)}</title><style>{_CSS}</style>"
           f"<script>{_plotly_js()}</script></head><body>",
           f"<nav>{nav}<span class='note'>JavaScript: <span id='js-status'>not run</span></span></nav><main>",
           f"<h1>{_esc(title)}</h1><p class='note'>Self-contained (plotly.js inlined; no network). "
           f"Machine {_esc(m.get('machine'))}.</p>"]
    group = None
    for g, s in sections:
        if g != group and g is not None:
            out.append(f"<h2 class='operation'>Operation: {_esc(g)}</h2>")
        group = g
        sid = s.id if g is None else f"{s.id}-{g}"
        out.append(f"<section id='{_esc(sid)}'><h2>{_esc(s.title)}</h2>{s.body}</section>")
    for fid, fig in ctx.figures:
        out.append(f"<script type='application/json' id='{fid}-spec'>{figures.to_json(fig)}</script>")
    for name, obj in ctx.islands:
        out.append(f"<script type='application/json' id='{name}'>{figures.to_json(obj)}</script>")
    out.append(f"<script type='application/json' id='report-meta'>{figures.to_json(m)}</script>")
    out.append(f"<script>{_JS}</script></main></body></html>")
    return "".join(out), set(ctx.content)

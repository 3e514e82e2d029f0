"""Self-contained HTML collision / plan report and its JSON twin (issue 6).

:func:`write_report` writes ``<path>`` (HTML) and ``<path without .html>.json``.  The
HTML needs no network: CSS and JavaScript are inline, figures are base64 PNGs drawn
with matplotlib's Agg backend, and the optional interactive 3-D view is a small
inline canvas renderer (drag to rotate, wheel to zoom) fed by an embedded,
decimated copy of the part.  The JSON twin is also embedded in the HTML
(``<script type="application/json" id="report-data">``), and every number shown in
a table carries ``data-key="<dotted path into the JSON>"`` so a test (or a reader)
can check that the page and the JSON agree.

Viewing headless (e.g. in CI)::

    chromium --headless --no-sandbox --disable-gpu --dump-dom report.html

prints the DOM after the inline script ran; the element ``#js-status`` reads ``ok``
only if the script finished.  Add ``--enable-logging=stderr --v=0`` to see console
errors (``Uncaught ...``) on stderr; the tests do both.

Input ``plan_data`` follows the ``plan.json`` layout of the planner (keys ``job``,
``machine``, ``axis_names``, ``status``, ``reasons``, ``timings_s``, ``metrics``,
``baselines``, ``collision``, ``series``; see ARCHITECTURE.md / DESIGN.md §8).  Any
section but ``job`` may be missing; the page then says so.  ``series.clearance_mm``
is either one value per pose or, with ``series.clearance_index`` (pose indices),
a decimated series.
"""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._files import atomic_write
from .._validate import jsonable
from ..errors import ReportError

__all__ = ["write_report", "ReportPaths", "report_data", "finite_differences"]

SCHEMA = "orient_opt.report/1"
_METRIC_ORDER = [
    "cc_points", "chord_error_max_mm", "scallop_max_mm", "nonlinear_error_max_mm",
    "orientation_error_max_deg", "a_velocity_max", "a_acceleration_max", "a_jerk_max",
    "c_velocity_max", "c_acceleration_max", "c_jerk_max", "cycle_time_s", "collisions",
    "collision_moves", "min_clearance_mm", "limit_violations",
]
_COLORS = {"optimized": "#1f77b4", "normals": "#d62728", "moving-average": "#2ca02c",
           "uniform": "#9467bd"}
_COMP_COLORS = {"cutter": "#e6a700", "shank": "#888888", "holder": "#3060c0",
                "spindle": "#505050"}


@dataclass(frozen=True)
class ReportPaths:
    """Paths written by :func:`write_report`."""

    html: Path
    json: Path


# ------------------------------------------------------------------ data
def finite_differences(s, y, order: int = 3):
    """k-th finite differences of ``y`` over non-uniform arc length ``s``, k = 1..order.

    ``D1_i = (y_{i+1} - y_i) / (s_{i+1} - s_i)`` at the midpoints, then recursively on
    the midpoints (DESIGN.md §6/§8 definition).  Steps with ``ds <= 1e-9`` (retracts,
    repeated points) give NaN.

    Returns
    -------
    list of (s_k (n-k,), d_k (n-k,)) for k = 1..order
    """
    s = np.asarray(s, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    out = []
    for _ in range(order):
        if len(s) < 2:
            out.append((np.zeros(0), np.zeros(0)))
            continue
        ds = np.diff(s)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(ds > 1e-9, np.diff(y) / np.where(ds > 1e-9, ds, 1.0), np.nan)
        s = 0.5 * (s[:-1] + s[1:])
        y = d
        out.append((s, d))
    return out


def _rotary_keys(axis_names):
    r = [str(a).lower() for a in axis_names[3:5]]
    return r


def _nanmax_abs(a):
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.max(np.abs(a))) if a.size else None


def report_data(plan_data: dict, worst_poses=None) -> dict:
    """The JSON twin: ``plan_data`` (cleaned) plus derived numbers shown in the page.

    ``derived.max_abs_derivatives[method][letter]`` = ``[max |A|, max |dA/ds|,
    max |d2A/ds2|, max |d3A/ds3|]`` (deg, deg/mm, ...), from :func:`finite_differences`;
    ``derived.min_clearance_mm`` = minimum of ``series.clearance_mm``.
    """
    if not isinstance(plan_data, dict):
        raise ReportError(f"plan_data must be a dict (plan.json layout); received "
                          f"{type(plan_data).__name__}")
    if not isinstance(plan_data.get("job"), str):
        raise ReportError(f"plan_data['job'] must be a string; received {plan_data.get('job')!r}")
    axis_names = plan_data.get("axis_names", ["X", "Y", "Z", "A", "C"])
    if (not isinstance(axis_names, (list, tuple)) or len(axis_names) != 5
            or not all(isinstance(a, str) and len(a) == 1 for a in axis_names)):
        raise ReportError(f"plan_data['axis_names'] must be 5 one-letter strings; received "
                          f"{axis_names!r}")
    for key, typ in (("metrics", dict), ("baselines", dict), ("collision", dict),
                     ("series", dict), ("timings_s", dict), ("reasons", list)):
        if key in plan_data and not isinstance(plan_data[key], typ):
            raise ReportError(f"plan_data[{key!r}] must be a {typ.__name__}; received "
                              f"{type(plan_data[key]).__name__}")
    data = jsonable(plan_data)
    data["schema"] = SCHEMA
    data.setdefault("axis_names", list(axis_names))
    letters = _rotary_keys(axis_names)
    derived = {"max_abs_derivatives": {}, "min_clearance_mm": None}
    series = data.get("series") or {}
    s = series.get("s_mm")
    for method, vals in (series.get("methods") or {}).items():
        if s is None or not isinstance(vals, dict):
            continue
        per = {}
        for L in letters:
            y = vals.get(f"{L}_deg")
            if y is None or len(y) != len(s):
                continue
            y = np.asarray([np.nan if v is None else v for v in y], dtype=np.float64)
            sa = np.asarray(s, dtype=np.float64)
            per[L] = [_nanmax_abs(y)] + [_nanmax_abs(d) for _, d in finite_differences(sa, y, 3)]
        derived["max_abs_derivatives"][method] = per
    clr = series.get("clearance_mm")
    if clr:
        c = np.asarray([np.nan if v is None else v for v in clr], dtype=np.float64)
        derived["min_clearance_mm"] = float(np.nanmin(c)) if np.isfinite(c).any() else None
    data["derived"] = jsonable(derived)
    if worst_poses is not None:
        data["worst_poses"] = jsonable(_normalise_worst(worst_poses))
    return data


def _normalise_worst(worst_poses):
    out = []
    for i, wp in enumerate(worst_poses):
        if isinstance(wp, dict):
            tip, axis = wp.get("tip"), wp.get("axis")
            d = {k: v for k, v in wp.items() if k not in ("tip", "axis")}
        else:
            try:
                tip, axis = wp
            except (TypeError, ValueError):
                raise ReportError(f"worst_poses[{i}] must be a dict with 'tip' and 'axis' or a "
                                  f"(tip, axis) pair; received {wp!r:.80}") from None
            d = {}
        tip = np.asarray(tip, dtype=np.float64).reshape(-1)
        axis = np.asarray(axis, dtype=np.float64).reshape(-1)
        if tip.shape != (3,) or axis.shape != (3,) or not np.all(np.isfinite(np.r_[tip, axis])):
            raise ReportError(f"worst_poses[{i}]: tip and axis must be finite 3-vectors; "
                              f"received tip {tip.tolist()}, axis {axis.tolist()}")
        n = np.linalg.norm(axis)
        if n < 1e-12:
            raise ReportError(f"worst_poses[{i}]: axis must be non-zero")
        d["tip"] = tip.tolist()
        d["axis"] = (axis / n).tolist()
        out.append(d)
    return out


# ------------------------------------------------------------------ formatting
def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return html.escape(str(v))


def _td(v, key: str | None) -> str:
    attr = f' data-key="{html.escape(key)}"' if key is not None and isinstance(
        v, (int, float)) and not isinstance(v, bool) else ""
    cls = ' class="num"' if isinstance(v, (int, float)) and not isinstance(v, bool) else ""
    return f"<td{cls}{attr}>{_fmt(v)}</td>"


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


# ------------------------------------------------------------------ figures
def _fig_rotary(data):
    import matplotlib.pyplot as plt

    series = data.get("series") or {}
    s = series.get("s_mm")
    methods = series.get("methods") or {}
    letters = _rotary_keys(data["axis_names"])
    if not s or not methods:
        return None
    sa = np.asarray(s, dtype=np.float64)
    fig, axs = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    labels = ["{L} (deg)", "d{L}/ds (deg/mm)", "d²{L}/ds² (deg/mm²)", "d³{L}/ds³ (deg/mm³)"]
    for j, L in enumerate(letters):
        for method, vals in methods.items():
            y = vals.get(f"{L}_deg") if isinstance(vals, dict) else None
            if y is None or len(y) != len(sa):
                continue
            y = np.asarray([np.nan if v is None else v for v in y], dtype=np.float64)
            col = _COLORS.get(method)
            axs[0, j].plot(sa, y, lw=1.0, label=method, color=col)
            for k, (sk, dk) in enumerate(finite_differences(sa, y, 3), start=1):
                axs[k, j].plot(sk, dk, lw=0.8, label=method, color=col)
        for k in range(4):
            axs[k, j].set_ylabel(labels[k].format(L=L.upper()))
            axs[k, j].grid(alpha=0.3)
        axs[3, j].set_xlabel("tip arc length s (mm)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Rotary axes along the path (finite differences over arc length)")
    return _png(fig)


def _fig_clearance(data):
    import matplotlib.pyplot as plt

    series = data.get("series") or {}
    s, c = series.get("s_mm"), series.get("clearance_mm")
    idx = series.get("clearance_index")
    if not s or not c:
        return None
    sa = np.asarray(s, dtype=np.float64)
    if idx is not None and len(idx) == len(c):
        # decimated clearance series: sampled at poses clearance_index
        ii = np.asarray(idx, dtype=np.int64)
        if ii.size and (ii.min() < 0 or ii.max() >= len(sa)):
            return None
        sa = sa[ii]
    elif len(s) != len(c):
        return None
    ca = np.asarray([np.nan if v is None else v for v in c], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(11, 3))
    ax.plot(sa, ca, lw=1.0, color="#1f77b4", label="min clearance (shank/holder/spindle)")
    ax.axhline(0.0, color="#d62728", lw=0.8)
    bad = ca < 0
    if bad.any():
        ax.plot(sa[bad], ca[bad], "x", color="#d62728", ms=4, label="penetration")
    ax.set_xlabel("tip arc length s (mm)")
    ax.set_ylabel("clearance (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def _fig_counts(data):
    import matplotlib.pyplot as plt

    col = data.get("collision") or {}
    comps = col.get("components") or []
    if not comps:
        return None
    b = [col.get("before", {}).get(c, 0) or 0 for c in comps]
    a = [col.get("after", {}).get(c, 0) or 0 for c in comps]
    x = np.arange(len(comps))
    fig, ax = plt.subplots(figsize=(6, 2.8))
    ax.bar(x - 0.2, b, 0.4, label="before", color="#d62728")
    ax.bar(x + 0.2, a, 0.4, label="after", color="#2ca02c")
    ax.set_xticks(x, comps)
    ax.set_ylabel("poses in collision")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return _png(fig)


def _tool_profiles(tool):
    """(name, z (m,), r (m,)) revolution profiles of the tool components."""
    if tool is None:
        return []
    comps = tool.components() if hasattr(tool, "components") else list(tool)
    out = []
    for c in comps:
        z0, z1, r0, r1 = float(c.z0), float(c.z1), float(c.r0), float(c.r1)
        if c.kind == "sphere-cylinder":
            t = np.linspace(-np.pi / 2, 0, 7)
            z = np.r_[z0 + r0 + r0 * np.sin(t), z1]
            r = np.r_[r0 * np.cos(t), r1]
        else:
            z, r = np.array([z0, z0, z1, z1]), np.array([0.0, r0, r1, 0.0])
        out.append((c.name, z, r))
    return out


def _frame(axis):
    axis = np.asarray(axis, dtype=np.float64)
    ref = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(axis, ref)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def _sample_faces(mesh, max_faces, centre=None, radius=None, seed=0):
    """Up to ``max_faces`` triangles ``(m, 3, 3)``; with ``centre``: only those lying
    wholly inside the box ``centre +- radius`` (a clean crop for the picture)."""
    f = np.asarray(mesh.faces)
    v = np.asarray(mesh.vertices)
    idx = np.arange(len(f))
    if centre is not None:
        tri = v[f]
        near = np.all(np.abs(tri - centre).max(axis=2) <= radius, axis=1)
        if near.any():
            idx = idx[near]
    if len(idx) > max_faces:
        idx = np.sort(np.random.default_rng(seed).choice(idx, max_faces, replace=False))
    return v[f[idx]]


def _fig_3d(part_mesh, tool, worst):
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if part_mesh is None:
        return []
    views = worst[:4] if worst else [None]
    profiles = _tool_profiles(tool)
    tool_len = max((float(z.max()) for _, z, _ in profiles), default=50.0)
    images = []
    light = np.array([0.3, -0.4, 0.85])
    light /= np.linalg.norm(light)
    for j, wp in enumerate(views):
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(111, projection="3d")
        if wp is None:
            tris = _sample_faces(part_mesh, 12000)
            lo, hi = part_mesh.bounds
            title = "part"
        else:
            tip, axis = np.asarray(wp["tip"]), np.asarray(wp["axis"])
            mid = tip + axis * tool_len * 0.5
            rad = tool_len * 0.9
            tris = _sample_faces(part_mesh, 20000, centre=mid, radius=rad)
            lo, hi = mid - rad, mid + rad
            title = wp.get("label") or (f"pose {wp['index']}" if wp.get("index") is not None
                                        else f"worst pose {j + 1}")
        nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        nn = np.linalg.norm(nrm, axis=1, keepdims=True)
        shade = 0.35 + 0.6 * np.abs((nrm / np.where(nn > 0, nn, 1)) @ light)
        cols = np.c_[shade * 0.75, shade * 0.78, shade * 0.82, np.ones(len(shade))]
        ax.add_collection3d(Poly3DCollection(tris, facecolors=cols, edgecolors="none"))
        if wp is not None:
            u, w = _frame(axis)
            th = np.linspace(0, 2 * np.pi, 25)
            for name, z, r in profiles:
                Z, T = np.meshgrid(z, th, indexing="ij")
                Rr = np.repeat(r[:, None], len(th), axis=1)
                P = (tip[None, None, :] + Z[..., None] * axis
                     + Rr[..., None] * (np.cos(T)[..., None] * u + np.sin(T)[..., None] * w))
                ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color=_COMP_COLORS.get(name, "#777"),
                                alpha=0.85, linewidth=0, shade=True)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        try:
            ax.set_box_aspect(np.maximum(np.asarray(hi) - np.asarray(lo), 1e-6))
        except (AttributeError, ValueError):
            pass
        ax.set_xlabel("X")
        ax.set_ylabel("Y")
        ax.set_zlabel("Z")
        ax.set_title(title, fontsize=9)
        images.append((title, _png(fig)))
    return images


def _viewer_data(part_mesh, tool, worst, max_faces=3000):
    """Decimated triangles and tool outlines for the inline canvas viewer."""
    if part_mesh is None:
        return None
    tris = _sample_faces(part_mesh, max_faces, seed=1)
    lines = []
    for wp in worst or []:
        tip, axis = np.asarray(wp["tip"]), np.asarray(wp["axis"])
        u, w = _frame(axis)
        th = np.linspace(0, 2 * np.pi, 17)
        for name, z, r in _tool_profiles(tool):
            for zz, rr in zip(z, r):
                if rr <= 0:
                    continue
                ring = tip + zz * axis + rr * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * w)
                lines.append({"c": _COMP_COLORS.get(name, "#777"),
                              "p": np.round(ring, 3).ravel().tolist()})
            seg = np.array([tip + z.min() * axis, tip + z.max() * axis])
            lines.append({"c": _COMP_COLORS.get(name, "#777"), "p": np.round(seg, 3).ravel().tolist()})
    return {"t": np.round(tris.reshape(-1), 3).tolist(), "l": lines}


# ------------------------------------------------------------------ HTML
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px;color:#222;max-width:1200px}
h1{font-size:22px;margin-bottom:4px}h2{font-size:17px;border-bottom:1px solid #ccc;padding-bottom:3px;margin-top:28px}
table{border-collapse:collapse;margin:8px 0;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px}
th{background:#f2f2f2;text-align:left}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#1a7f37;font-weight:600}.bad{color:#c0392b;font-weight:600}.note{color:#666;font-size:12px}
img{max-width:100%;border:1px solid #eee}.grid{display:flex;flex-wrap:wrap;gap:10px}
canvas{border:1px solid #ccc;background:#fafafa;cursor:grab}
"""

_JS = r"""
(function(){
  var st=document.getElementById('js-status');
  try{
    var data=JSON.parse(document.getElementById('report-data').textContent);
    var vd=document.getElementById('viewer-data');
    if(vd){
      var V=JSON.parse(vd.textContent), cv=document.getElementById('viewer'), g=cv.getContext('2d');
      var T=V.t, n=T.length/9, lo=[1e30,1e30,1e30], hi=[-1e30,-1e30,-1e30];
      for(var i=0;i<T.length;i+=3){for(var k=0;k<3;k++){lo[k]=Math.min(lo[k],T[i+k]);hi[k]=Math.max(hi[k],T[i+k]);}}
      var c=[(lo[0]+hi[0])/2,(lo[1]+hi[1])/2,(lo[2]+hi[2])/2];
      var sz=Math.max(hi[0]-lo[0],hi[1]-lo[1],hi[2]-lo[2])||1, yaw=0.6, pitch=-1.0, zoom=1.0;
      function P(x,y,z){x-=c[0];y-=c[1];z-=c[2];
        var cy=Math.cos(yaw),sy=Math.sin(yaw),cp=Math.cos(pitch),sp=Math.sin(pitch);
        var x1=cy*x-sy*y,y1=sy*x+cy*y; var y2=cp*y1-sp*z,z2=sp*y1+cp*z;
        var s=zoom*0.8*Math.min(cv.width,cv.height)/sz; return [cv.width/2+s*x1,cv.height/2-s*z2,y2];}
      function draw(){
        g.clearRect(0,0,cv.width,cv.height); var F=[];
        for(var f=0;f<n;f++){var o=9*f,a=P(T[o],T[o+1],T[o+2]),b=P(T[o+3],T[o+4],T[o+5]),d=P(T[o+6],T[o+7],T[o+8]);
          var nx=(b[0]-a[0])*(d[1]-a[1])-(b[1]-a[1])*(d[0]-a[0]);
          F.push([a,b,d,(a[2]+b[2]+d[2])/3,Math.abs(nx)]);}
        F.sort(function(p,q){return q[3]-p[3];});
        var amax=1e-9; F.forEach(function(t){amax=Math.max(amax,t[4]);});
        F.forEach(function(t){var l=Math.round(120+110*Math.sqrt(t[4]/amax));
          g.fillStyle='rgb('+l+','+l+','+(l+10)+')'; g.beginPath(); g.moveTo(t[0][0],t[0][1]);
          g.lineTo(t[1][0],t[1][1]); g.lineTo(t[2][0],t[2][1]); g.closePath(); g.fill();});
        V.l.forEach(function(L){g.strokeStyle=L.c; g.lineWidth=1.5; g.beginPath();
          for(var i=0;i<L.p.length;i+=3){var q=P(L.p[i],L.p[i+1],L.p[i+2]); if(i) g.lineTo(q[0],q[1]); else g.moveTo(q[0],q[1]);}
          g.stroke();});
      }
      var drag=null; cv.addEventListener('mousedown',function(e){drag=[e.clientX,e.clientY];});
      window.addEventListener('mouseup',function(){drag=null;});
      window.addEventListener('mousemove',function(e){if(!drag)return; yaw+=(e.clientX-drag[0])*0.01;
        pitch+=(e.clientY-drag[1])*0.01; drag=[e.clientX,e.clientY]; draw();});
      cv.addEventListener('wheel',function(e){e.preventDefault(); zoom*=e.deltaY<0?1.1:1/1.1; draw();});
      draw();
    }
    st.textContent='ok';
  }catch(err){st.textContent='error: '+err; throw err;}
})();
"""


def _metrics_table(data) -> str:
    metrics = data.get("metrics")
    baselines = data.get("baselines") or {}
    if not isinstance(metrics, dict):
        return '<p class="note">No metrics in the plan data.</p>'
    letters = _rotary_keys(data["axis_names"])
    keys = [k for k in _METRIC_ORDER if k in metrics or any(k in (b or {}) for b in baselines.values())]
    keys += [k for k in metrics if k not in keys]

    def label(k):
        if k[:2] in ("a_", "c_") and k.endswith("_max"):
            L = letters[0] if k[0] == "a" else letters[1]
            return L.upper() + " " + k[2:].replace("_", " ")
        return k.replace("_", " ")

    rows = ["<tr><th>metric</th><th>optimized</th>" +
            "".join(f"<th>{html.escape(b)}</th>" for b in baselines) + "</tr>"]
    for k in keys:
        cells = _td(metrics.get(k), f"metrics.{k}")
        for b, vals in baselines.items():
            cells += _td((vals or {}).get(k), f"baselines.{b}.{k}")
        rows.append(f"<tr><td>{html.escape(label(k))} <span class='note'>({html.escape(k)})</span></td>{cells}</tr>")
    return "<table>" + "".join(rows) + "</table>"


def _collision_tables(data, max_rows: int = 500) -> str:
    col = data.get("collision")
    if not isinstance(col, dict):
        return '<p class="note">No collision data in the plan data.</p>'
    comps = col.get("components") or sorted(set(col.get("before", {})) | set(col.get("after", {})))
    head = "<tr><th>component</th><th>poses in collision before</th><th>after</th>"
    extra = "moves_before" in col or "moves_after" in col
    if extra:
        head += "<th>moves before</th><th>moves after</th>"
    rows = [head + "</tr>"]
    for c in comps:
        r = (f"<tr><td>{html.escape(c)}</td>{_td(col.get('before', {}).get(c), f'collision.before.{c}')}"
             f"{_td(col.get('after', {}).get(c), f'collision.after.{c}')}")
        if extra:
            r += (_td((col.get("moves_before") or {}).get(c), f"collision.moves_before.{c}")
                  + _td((col.get("moves_after") or {}).get(c), f"collision.moves_after.{c}"))
        rows.append(r + "</tr>")
    out = "<table>" + "".join(rows) + "</table>"
    poses = col.get("poses") or []
    if not poses:
        return out + '<p class="note">No colliding poses.</p>'
    out += (f"<h3>Colliding poses ({len(poses)} pose/component pairs"
            f"{', first %d shown' % max_rows if len(poses) > max_rows else ''})</h3>")
    rows = ["<tr><th>index</th><th>pass</th><th>component</th><th>clearance (mm, &lt;0: penetration)</th>"
            "<th>resolved</th></tr>"]
    for i, p in enumerate(poses[:max_rows]):
        res = p.get("resolved")
        cls = "ok" if res else "bad"
        rows.append(f"<tr>{_td(p.get('index'), f'collision.poses.{i}.index')}"
                    f"{_td(p.get('pass'), f'collision.poses.{i}.pass')}"
                    f"<td>{html.escape(str(p.get('component')))}</td>"
                    f"{_td(p.get('clearance_mm'), f'collision.poses.{i}.clearance_mm')}"
                    f"<td class='{cls}'>{_fmt(res)}</td></tr>")
    return out + "<table>" + "".join(rows) + "</table>"


def _derivative_table(data) -> str:
    der = (data.get("derived") or {}).get("max_abs_derivatives") or {}
    if not der:
        return ""
    letters = _rotary_keys(data["axis_names"])
    head = "<tr><th>method</th>" + "".join(
        f"<th>max |{L.upper()}|</th><th>max |d{L.upper()}/ds|</th><th>max |d²{L.upper()}/ds²|</th>"
        f"<th>max |d³{L.upper()}/ds³|</th>" for L in letters) + "</tr>"
    rows = [head]
    for m, per in der.items():
        cells = ""
        for L in letters:
            vals = per.get(L) or [None] * 4
            cells += "".join(_td(v, f"derived.max_abs_derivatives.{m}.{L}.{k}") for k, v in enumerate(vals))
        rows.append(f"<tr><td>{html.escape(m)}</td>{cells}</tr>")
    return ("<p class='note'>Finite differences over tip arc length (deg, deg/mm, deg/mm², deg/mm³).</p>"
            "<table>" + "".join(rows) + "</table>")


def _script_json(obj) -> str:
    # keep "</script>" out of the data island
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def write_report(plan_data: dict, path, part_mesh=None, tool=None, worst_poses=None, *,
                 title: str | None = None, interactive: bool = True) -> ReportPaths:
    """Write the HTML report ``path`` and its JSON twin (``path`` with ``.json``).

    Parameters
    ----------
    plan_data : dict
        ``plan.json`` layout (module docstring).
    path : str or Path
        HTML output path (``.html`` added if missing).
    part_mesh : trimesh.Trimesh, optional
        Part for the 3-D pictures.
    tool : ToolAssembly, optional
        Tool drawn at the worst poses.
    worst_poses : sequence, optional
        Dicts ``{"tip": (3,), "axis": (3,), "index": int, "label": str}`` or
        ``(tip, axis)`` pairs (workpiece frame); the first four get a picture.
    title : str, optional
        Page title (default ``"orient_opt report — <job>"``).
    interactive : bool
        Embed the offline canvas viewer (needs ``part_mesh``).

    Returns
    -------
    ReportPaths
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    data = report_data(plan_data, worst_poses)
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        path = path.with_suffix(path.suffix + ".html") if path.suffix else path.with_suffix(".html")
    jpath = path.with_suffix(".json")
    worst = data.get("worst_poses") or []

    status = data.get("status", "unknown")
    st_cls = "ok" if status == "ok" else "bad"
    ttl = title or f"orient_opt report — {data['job']}"
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
             f"<title>{html.escape(ttl)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(ttl)}</h1>",
             "<p class='note'>Self-contained report (no network). JavaScript status: "
             "<span id='js-status'>not run</span></p>",
             "<h2>Job summary</h2><table>",
             f"<tr><th>job</th><td>{html.escape(data['job'])}</td></tr>",
             f"<tr><th>machine</th><td>{html.escape(str(data.get('machine', '—')))}</td></tr>",
             f"<tr><th>axes</th><td>{html.escape(''.join(data['axis_names']))}</td></tr>",
             f"<tr><th>status</th><td class='{st_cls}'>{html.escape(str(status))}</td></tr>"]
    reasons = data.get("reasons") or []
    if reasons:
        parts.append("<tr><th>reasons</th><td><ul>" + "".join(
            f"<li>{html.escape(str(r))}</li>" for r in reasons) + "</ul></td></tr>")
    m = data.get("metrics") or {}
    for k in ("cc_points", "cycle_time_s", "collisions", "collision_moves", "min_clearance_mm"):
        if k in m:
            parts.append(f"<tr><th>{html.escape(k)}</th>{_td(m[k], f'metrics.{k}')}</tr>")
    parts.append("</table>")
    tim = data.get("timings_s") or {}
    if tim:
        parts.append("<h3>Timings (s)</h3><table><tr>" + "".join(
            f"<th>{html.escape(k)}</th>" for k in tim) + "</tr><tr>" + "".join(
            _td(v, f"timings_s.{k}") for k, v in tim.items()) + "</tr></table>")

    parts.append("<h2>Metrics: optimised plan vs baselines</h2>")
    parts.append(_metrics_table(data))

    parts.append("<h2>Collisions</h2>")
    parts.append(_collision_tables(data))
    img = _fig_counts(data)
    if img:
        parts.append(f"<p><img alt='collision counts' src='{img}'></p>")

    parts.append("<h2>Rotary axes along the path</h2>")
    img = _fig_rotary(data)
    parts.append(f"<p><img alt='rotary axes' src='{img}'></p>" if img
                 else "<p class='note'>No series in the plan data.</p>")
    parts.append(_derivative_table(data))

    parts.append("<h2>Clearance along the path</h2>")
    dmin = (data.get("derived") or {}).get("min_clearance_mm")
    if dmin is not None:
        parts.append(f"<table><tr><th>min clearance (mm)</th>"
                     f"{_td(dmin, 'derived.min_clearance_mm')}</tr></table>")
    img = _fig_clearance(data)
    parts.append(f"<p><img alt='clearance' src='{img}'></p>" if img
                 else "<p class='note'>No clearance series in the plan data.</p>")

    parts.append("<h2>Part and tool at the worst poses</h2>")
    if worst:
        rows = ["<tr><th>#</th><th>index</th><th>label</th><th>tip (mm)</th><th>axis</th></tr>"]
        for i, wp in enumerate(worst):
            rows.append(f"<tr><td>{i}</td>{_td(wp.get('index'), f'worst_poses.{i}.index')}"
                        f"<td>{html.escape(str(wp.get('label', '')))}</td>"
                        f"<td>{', '.join(f'{x:.3f}' for x in wp['tip'])}</td>"
                        f"<td>{', '.join(f'{x:.4f}' for x in wp['axis'])}</td></tr>")
        parts.append("<table>" + "".join(rows) + "</table>")
    imgs = _fig_3d(part_mesh, tool, worst)
    if imgs:
        parts.append("<div class='grid'>" + "".join(
            f"<figure><img alt='{html.escape(t)}' src='{src}'><figcaption class='note'>"
            f"{html.escape(t)}</figcaption></figure>" for t, src in imgs) + "</div>")
    else:
        parts.append("<p class='note'>No part mesh given.</p>")
    vd = _viewer_data(part_mesh, tool, worst) if interactive else None
    if vd is not None:
        parts.append("<h3>Interactive view (offline; drag to rotate, wheel to zoom)</h3>"
                     "<canvas id='viewer' width='720' height='520'></canvas>")
        parts.append(f"<script type='application/json' id='viewer-data'>{_script_json(vd)}</script>")
    parts.append(f"<script type='application/json' id='report-data'>{_script_json(data)}</script>")
    parts.append(f"<script>{_JS}</script></body></html>")

    path.parent.mkdir(parents=True, exist_ok=True)
    # temporary file + rename: a failure never leaves a half-written report
    atomic_write(jpath, json.dumps(data, indent=2, allow_nan=False))
    atomic_write(path, "".join(parts))
    return ReportPaths(html=path, json=jpath)

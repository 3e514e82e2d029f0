"""Plan every job of the problem suite with the optimizer and the baselines.

Usage::

    python benchmarks/run_suite.py            # full sizes
    python benchmarks/run_suite.py --quick    # reduced sizes (what the tests run)
    python benchmarks/run_suite.py --readme   # also rewrite the README's results table

Writes ``benchmarks/results/<date>.json`` (records + machine info), a markdown
table ``benchmarks/results/<date>.md``, and per-case plots of A, C and feed along
the path for each method under ``benchmarks/results/plots/``.  The large case is
also planned at a tenth of its size to report the measured scaling ratio.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from orient_opt._validate import jsonable as _jsonable  # noqa: E402
from orient_opt.suite import load_case_job, load_suite, machine_info, markdown_table, run_case  # noqa: E402

README_BEGIN = "<!-- suite-table:begin -->"
README_END = "<!-- suite-table:end -->"


def _plot(rec, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = rec["plan"]
    series = p.series.get("methods", {})
    s = np.asarray(p.series.get("s_mm", []))
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=False)
    for name, d in series.items():
        keys = list(d)
        n = min(len(s), len(d[keys[0]]))
        axs[0].plot(s[:n], d[keys[0]][:n], label=name, lw=0.8)
        axs[1].plot(s[:n], d[keys[1]][:n], label=name, lw=0.8)
    letters = p.machine.axis_names[3:5]
    axs[0].set_ylabel(f"{letters[0]} [deg]")
    axs[1].set_ylabel(f"{letters[1]} [deg]")
    for name, fd in p.series.get("feed", {}).items():
        axs[2].plot(fd["s_mm"], fd["feed_mm_min"], lw=0.6, label=name)
    if p.series.get("feed"):
        axs[2].legend(fontsize=7)
    axs[2].set_ylabel("tip feed [mm/min]")
    axs[2].set_xlabel("tip path length [mm]")
    axs[0].legend(fontsize=7)
    axs[0].set_title(rec["case"])
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _scaling(case, quick: bool) -> dict | None:
    """Plan the large case at full size and at ~1/10 of it; report the time ratio."""
    if not case.get("scaling"):
        return None
    small = case["scaling"]["small"]
    r_small = run_case(case, quick=quick, overrides=small)
    r_big = run_case(case, quick=quick)
    n_s = r_small["methods"]["optimized"]["cc_points"]
    n_b = r_big["methods"]["optimized"]["cc_points"]
    return {"cc_points_small": n_s, "cc_points_large": n_b, "wall_small_s": r_small["wall_s"],
            "wall_large_s": r_big["wall_s"], "points_ratio": n_b / n_s,
            "time_ratio": r_big["wall_s"] / r_small["wall_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*", help="case names to run")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--readme", action="store_true", help="rewrite the README's suite table")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records, scaling = [], {}
    for case in load_suite():
        name = Path(case["job"]).stem
        if args.only and name not in args.only:
            continue
        if case.get("full_only") and args.quick:
            continue
        print(f"[suite] {name} ...", flush=True)
        if case.get("scaling") and not args.quick:
            scaling[name] = _scaling(case, args.quick)
        rec = run_case(case, quick=args.quick)
        records.append(rec)
        print(f"[suite] {name}: {rec['status']} in {rec['wall_s']:.2f} s", flush=True)
        if not args.no_plots:
            _plot(rec, out / "plots" / f"{name}.png")

    table = markdown_table(records)
    print(table)
    stamp = dt.date.today().isoformat() + ("-quick" if args.quick else "")
    payload = {"date": dt.datetime.now().isoformat(timespec="seconds"), "quick": args.quick,
               "command": "python benchmarks/run_suite.py" + (" --quick" if args.quick else ""),
               "machine": machine_info(),
               "cases": [{k: v for k, v in r.items() if k != "plan"} for r in records],
               "scaling": scaling}
    (out / f"{stamp}.json").write_text(json.dumps(_jsonable(payload), indent=1))
    (out / f"{stamp}.md").write_text(table + "\n")
    for name, sc in scaling.items():
        if sc:
            print(f"[scaling] {name}: {sc['cc_points_small']} -> {sc['cc_points_large']} CC points "
                  f"(x{sc['points_ratio']:.1f}), time x{sc['time_ratio']:.2f}")
    if args.readme:
        readme = HERE.parent / "README.md"
        text = readme.read_text()
        if README_BEGIN in text and README_END in text:
            head, rest = text.split(README_BEGIN, 1)
            _, tail = rest.split(README_END, 1)
            info = payload["machine"]
            note = (f"\n_Measured {payload['date']} on {info['cpu']} ({info['cores']} cores), "
                    f"Python {info['python']}, by `{payload['command']}`._\n\n")
            sc_lines = "".join(
                f"\nScaling ({n}): {s['cc_points_small']} → {s['cc_points_large']} CC points "
                f"(×{s['points_ratio']:.1f}) took ×{s['time_ratio']:.2f} the time "
                f"({s['wall_small_s']:.1f} s → {s['wall_large_s']:.1f} s).\n"
                for n, s in scaling.items() if s)
            stages = ["surface", "toolpath", "axes", "kinematics", "collision", "smoothing", "densify",
                      "feed", "verify", "metrics", "total"]
            tim = ["", "Stage timings of the optimized plans (seconds; `total` is the whole `plan()`, "
                   "baselines included):", "", "| job | " + " | ".join(stages) + " |",
                   "|" + "---|" * (len(stages) + 1)]
            for r in records:
                t = r["timings_s"]
                tim.append(f"| {r['case']} | " + " | ".join(f"{t.get(k, 0):.2f}" for k in stages) + " |")
            readme.write_text(head + README_BEGIN + note + table + "\n" + sc_lines + "\n".join(tim) + "\n"
                              + README_END + tail)
    return 0


if __name__ == "__main__":
    sys.exit(main())

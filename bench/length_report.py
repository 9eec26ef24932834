#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Tables, growth fits and a plot from slidemap-bench-length's JSON lines, as run by run_all.sh:

  length_report.py OUT/length      reads length.jsonl (length scaling) and stages.jsonl (the stage
                                   pair, 1 and 2 threads); writes length.md and bench_length.png
"""
import json
import math
import os
import sys

STAGES = ["axis", "axis_prepare", "axis_detect", "axis_assess", "slide_images", "partition", "partition_build", "images", "compare", "transform",
          "verify", "refine", "other"]
NAMES = {"axis": "axis (both scans)", "axis_prepare": "- axis: prepare (scale, voxels)", "axis_detect": "- axis: detect",
         "axis_assess": "- axis: assess", "slide_images": "slide images (both scans)", "partition": "- partition (box search)", "partition_build": "- - of which the search tree build",
         "images": "- histograms, blur", "compare": "compare (both orientations)", "transform": "transform (SVD)", "verify": "slide verification (full-resolution fit per hypothesis)",
         "refine": "refine (overlap, ICP, verification)", "other": "other", "total": "**total**", "cpu": "CPU time (all threads)"}
MAIN = ["axis", "slide_images", "partition", "compare", "transform", "verify", "refine"]  # the length table's columns


def fix(r):
    # Older lines lack slide_images: partition + histograms.
    ms = r["ms"]
    if "slide_images" not in ms and "partition" in ms:
        ms["slide_images"] = ms["partition"] + ms.get("images", 0)
    return r


def load(path):
    # Result lines, each with the load average logged just before it (run_length.sh's "load" lines).
    rows, load_now = [], None
    if os.path.exists(path):
        for line in open(path):
            line = line.strip()
            if not line.startswith("{"):
                continue
            j = json.loads(line)
            if "load" in j:
                load_now = j
            elif "ms" in j:
                j["load"] = load_now["load"].split()[0] if load_now else "?"
                j["utc"] = load_now["utc"] if load_now else "?"
                rows.append(fix(j))
    return rows


def load_range(rows):
    loads = [float(r["load"]) for r in rows if r["load"] != "?"]
    utc = [r["utc"] for r in rows if r["utc"] != "?"]
    if not loads:
        return ""
    return f"load average (1 min) {min(loads):.1f}-{max(loads):.1f}, {min(utc)[:16].replace('T', ' ')} to {max(utc)[11:16]} UTC"


def seen(r):
    # Tunnel seen: the base scan's 1st-99th percentile along the true centreline.
    return r["info"]["scans"][0]["seen_m"]


def slope(xs, ys):
    lx, ly = [math.log(x) for x in xs], [math.log(max(y, 1e-3)) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    den = sum((x - mx) ** 2 for x in lx)
    return sum((x - mx) * (y - my) for x, y in zip(lx, ly)) / den if den > 0 else float("nan")


def length_section(rows, out, d):
    if not rows:
        return
    groups = {}
    for r in rows:
        groups.setdefault((r["method"], r["threads"]), []).append(r)
    out.append(f"Runs: {load_range(rows)}; medians of {rows[0]['repeats']} runs; stage columns in ms.\n")
    out.append("| method | threads | nominal length (m) | tunnel seen (m) | points per scan | images | total (ms) | CPU (ms) | axis | slide images | of which partition | compare | transform | verify | refine | point error (m) | status | peak RSS (MB) | load |")
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|")
    fits = []
    for (m, th), v in sorted(groups.items()):
        v.sort(key=seen)
        for r in v:
            ms = r["ms"]
            pts = f"{r['points_base']:,} / {r['points_new']:,}"
            out.append(f"| {m} | {th} | {r['info'].get('length_m', r['info'].get('max_range_m', 0)):g} | {seen(r):.1f} | {pts} | {r['images']} | {ms['total']:.0f} | {ms.get('cpu', float('nan')):.0f} | "
                       + " | ".join(f"{ms.get(s, 0):.0f}" for s in MAIN)
                       + f" | {r['error_m']:.3f} | {r['status']} | {r['peak_rss_mb']:.0f} | {r['load']} |")
        if len(v) >= 2:
            xs = [seen(r) for r in v]
            parts = [f"total L^{slope(xs, [r['ms']['total'] for r in v]):.2f}"]
            if all("cpu" in r["ms"] for r in v):
                parts.append(f"CPU time L^{slope(xs, [r['ms']['cpu'] for r in v]):.2f}")
            for s in MAIN:
                ys = [r["ms"].get(s, 0) for r in v]
                if min(ys) > 1:
                    parts.append(f"{s} L^{slope(xs, ys):.2f}")
            pts = [0.5 * (r["points_base"] + r["points_new"]) for r in v]
            parts.append(f"points L^{slope(xs, pts):.2f}")
            parts.append(f"total against points N^{slope(pts, [r['ms']['total'] for r in v]):.2f}")
            if len(v) >= 3:
                cpu = (f"CPU time L^{slope(xs[1:], [r['ms']['cpu'] for r in v[1:]]):.2f}, " if all("cpu" in r["ms"] for r in v) else "")
                parts.append(f"without the shortest size: total L^{slope(xs[1:], [r['ms']['total'] for r in v[1:]]):.2f}, {cpu}"
                             f"points L^{slope(xs[1:], pts[1:]):.2f}")
            fits.append(f"- {m}, {th} thread{'s' if th > 1 else ''}: " + ", ".join(parts))
    out.append("\nLog-log fits against the tunnel seen, L (least squares over the sizes above):\n")
    out += fits
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for (m, th), v in sorted(groups.items()):
            xs = [seen(r) for r in v]
            axes[0].plot(xs, [r["ms"]["total"] for r in v], "o-", label=f"{m}, {th} thread(s)")
        axes[0].set_title("end to end")
        for (m, th), v in sorted(groups.items()):
            if m != "fusion" or th != max(t for mm, t in groups if mm == "fusion"):
                continue
            xs = [seen(r) for r in v]
            for s in MAIN:
                ys = [r["ms"].get(s, 0) for r in v]
                if max(ys) > 10:  # leaves out the sub-millisecond transform
                    axes[1].plot(xs, ys, "o-", label=s)
            axes[1].set_title(f"fusion per stage, {th} thread(s)")
        xs_all = sorted({seen(r) for r in rows})
        for ax in axes:
            ax.set_xscale("log")
            ax.set_yscale("log")
            # Guides through the first point of the top curve: time proportional to L and to L^2.
            lines = ax.get_lines()
            if lines and xs_all:
                y0 = max(l.get_ydata()[0] for l in lines)
                x0 = xs_all[0]
                ax.plot(xs_all, [y0 * (x / x0) for x in xs_all], "k:", lw=1, label="~ L")
                ax.plot(xs_all, [y0 * (x / x0) ** 2 for x in xs_all], "k--", lw=1, label="~ L^2")
            ax.set_xticks(xs_all)
            ax.set_xticklabels([f"{x:.0f}" for x in xs_all])
            ax.minorticks_off()
            ax.set_xlabel("tunnel seen by the base scan (m)")
            ax.set_ylabel("time (ms)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(d, "bench_length.png"), dpi=110)
    except ImportError:
        pass


def wide_section(rows, out):
    """Single scans of the 4 x 4 m tunnel: x = the extended axis the slide images cover."""
    if not rows:
        return []
    groups = {}
    for r in rows:
        groups.setdefault((r["method"], r["threads"]), []).append(r)
    out.append(f"\nSingle scans of a 4 m x 4 m tunnel: {load_range(rows)}; medians of {rows[0]['repeats']} runs, "
               "1 and 2 threads alternating in one process; stage columns in ms.\n")
    out.append("| method | threads | max range (m) | axis covered by the images (m) | tunnel seen (m) | points per scan | images | total (ms) | CPU (ms) | axis | slide images | compare | verify | refine | point error (m) | status |")
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    fits = []
    for (m, th), v in sorted(groups.items()):
        v.sort(key=lambda r: r["info"]["max_range_m"])
        for r in v:
            ms = r["ms"]
            out.append(f"| {m} | {th} | {r['info']['max_range_m']:g} | {r.get('base_axis_used_length_m', 0):.1f} | {seen(r):.1f} | "
                       f"{r['points_base']:,} / {r['points_new']:,} | {r['images']} | {ms['total']:.0f} | {ms.get('cpu', 0):.0f} | "
                       + " | ".join(f"{ms.get(k, 0):.0f}" for k in ("axis", "slide_images", "compare", "verify", "refine"))
                       + f" | {r['error_m']:.3f} | {r['status']} |")
        xs = [r.get("base_axis_used_length_m", 0) for r in v]
        if len(v) >= 2 and min(xs) > 0:
            parts = [f"total A^{slope(xs, [r['ms']['total'] for r in v]):.2f}", f"CPU time A^{slope(xs, [r['ms']['cpu'] for r in v]):.2f}"]
            for k in ("axis", "slide_images", "compare", "verify", "refine"):
                ys = [r["ms"].get(k, 0) for r in v]
                if min(ys) > 1:
                    parts.append(f"{k} A^{slope(xs, ys):.2f}")
            fits.append(f"- {m}, {th} thread{'s' if th > 1 else ''}: " + ", ".join(parts))
    out.append("\nLog-log fits against the axis length the images cover, A:\n")
    out += fits
    return groups


def stage_section(rows, out):
    if not rows:
        return
    cols = sorted({(r["method"], r["threads"]) for r in rows})
    by = {(r["method"], r["threads"]): r for r in rows}
    r0 = rows[0]
    out.append(f"\nStage pair: `{r0['pair']}`, {r0['points_base']:,} / {r0['points_new']:,} points, "
               f"{r0['images']} images (both scans), medians of {r0['repeats']} runs; {load_range(rows)}.\n")
    head = " | ".join(f"{m}, {t} thread{'s' if t > 1 else ''} (ms)" for m, t in cols)
    out.append(f"| stage | {head} |")
    out.append("|---|" + "---:|" * len(cols))
    for s in STAGES + ["total", "cpu"]:
        vals = [by[c]["ms"].get(s) for c in cols]
        if all(v is None or v < 0.05 for v in vals):
            continue
        out.append(f"| {NAMES.get(s, s)} | " + " | ".join("" if v is None else f"{v:.1f}" for v in vals) + " |")
    out.append("| point error (m) | " + " | ".join(f"{by[c]['error_m']:.3f}" for c in cols) + " |")
    out.append("| status | " + " | ".join(by[c]["status"] for c in cols) + " |")
    out.append("| peak RSS (MB) | " + " | ".join(f"{by[c]['peak_rss_mb']:.0f}" for c in cols) + " |")
    sp = []
    for m in sorted({m for m, _ in cols}):
        if (m, 1) in by and (m, 2) in by:
            a, b = by[(m, 1)]["ms"], by[(m, 2)]["ms"]
            sp.append(f"{m}: " + ", ".join(f"{s} {a[s] / b[s]:.2f}x" for s in ["axis", "slide_images", "compare", "verify", "refine", "total"]
                                           if s in a and s in b and b[s] > 1))
    if sp:
        out.append("\nSpeed-up of 2 threads over 1 (time with 1 / time with 2): " + "; ".join(sp) + ".")


def main(d):
    out = []
    p = os.path.join(d, "provenance.json")
    if os.path.exists(p):
        pv = json.load(open(p))
        out.append(f"Measured at commit `{pv['commit']}`" + (f" (uncommitted: {pv['uncommitted'].strip()})" if pv["uncommitted"].strip() else "") + ".\n")
    length_section(load(os.path.join(d, "length.jsonl")), out, d)
    wide_section(load(os.path.join(d, "wide.jsonl")), out)
    stage_section(load(os.path.join(d, "stages.jsonl")), out)
    with open(os.path.join(d, "length.md"), "w") as f:
        f.write("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main(sys.argv[1])

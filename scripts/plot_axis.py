#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Natural-axis figures and scores against ground truth, for `slidemap simulate` sequences.

    scripts/plot_axis.py plot DIR SCAN OUT.png [--methods M,...] [--title T]
    scripts/plot_axis.py score DIR [DIR ...] [--methods M,...] [--scans 0,3,5] [--csv OUT.csv]

Both run `slidemap axis DIR/scans/scan_NNN.pcd --method M --json` for each detector (the command is
found as $SLIDEMAP, then build*/slidemap beside this script, then `slidemap` on PATH) and read the scan
(PCD), the true poses (poses_kitti.txt, T_world_sensor) and the true centerlines (centerline.csv, the
middle of the hull as built; branch 0 is the main passage), which they move into the scan's frame.

`plot` draws the thesis's Figures III.3-III.5 for every detector, one row each: the scan projected on
the horizontal plane (x-y, sensor frame) and on the vertical plane through the scan's horizontal major
axis (along-axis coordinate vs z), the detector's axis (red; thin where its confidence is < 0.5) and the
true main centerline (black dashed) on both, branch points (blue), and a third panel with the distance
of the axis to the true centerline along the axis (cm), which the projections cannot show at this scale.

`score` prints, per scan and detector, the mean and max distance to the true main centerline with the
same rule as `axis_distance` in axis/natural_axis.cpp (the axis resampled every <= 10 cm, points whose
closest true point is past the centerline's ends skipped), the time, branch count and axis length; then
per world and detector the mean over scans of the mean, the max over scans of the max. A scan without an
axis is listed and left out of the means (its count is printed).

JSON results are cached under --cache (default /tmp/slidemap-axis-cache), keyed by the scan's path, size
and mtime, the detector and the slidemap binary's mtime; --no-cache recomputes.
Needs numpy and matplotlib (Debian: /usr/bin/python3 with python3-matplotlib).
"""
import argparse
import csv
import glob
import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_topdown import read_kitti, read_pcd_xyz  # noqa: E402  (one PCD/KITTI reader for the scripts)

METHODS = ["projection", "pca", "spline", "slices", "hough", "walls", "cylinder", "features"]


# ---------------------------------------------------------------------------------------------------
# Inputs

def read_centerlines(path):
    lines = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            lines.setdefault(int(row["branch_id"]), []).append((float(row["x"]), float(row["y"]), float(row["z"])))
    return {k: np.array(v) for k, v in lines.items()}


class Sequence:
    def __init__(self, d):
        self.dir = d
        self.scans = sorted(glob.glob(os.path.join(d, "scans", "scan_*.pcd")))
        self.poses = read_kitti(os.path.join(d, "poses_kitti.txt"))
        if len(self.scans) != len(self.poses):
            sys.exit(f"{d}: {len(self.scans)} scans but {len(self.poses)} poses")
        self.lines = read_centerlines(os.path.join(d, "centerline.csv"))
        if 0 not in self.lines:
            sys.exit(f"{d}: centerline.csv has no main passage (branch 0)")
        meta = os.path.join(d, "meta.json")
        self.world = os.path.basename(os.path.normpath(d))
        if os.path.exists(meta):
            with open(meta) as f:
                self.world = json.load(f).get("world", self.world)
                if isinstance(self.world, dict):
                    self.world = self.world.get("name", os.path.basename(os.path.normpath(d)))

    def truth(self, i, branch=0):
        """A true centerline in scan i's sensor frame."""
        T = np.linalg.inv(self.poses[i])
        return self.lines[branch] @ T[:3, :3].T + T[:3, 3]


# ---------------------------------------------------------------------------------------------------
# The detector, through the command line

def find_slidemap():
    if os.environ.get("SLIDEMAP"):
        return os.environ["SLIDEMAP"]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = sorted(glob.glob(os.path.join(root, "build*", "slidemap")), key=os.path.getmtime, reverse=True)
    if found:
        return found[0]
    exe = shutil.which("slidemap")
    if not exe:
        sys.exit("slidemap not found: set $SLIDEMAP or build it")
    return exe


def run_axis(exe, scan, method, cache, extra=()):
    key = None
    if cache:
        st, sx = os.stat(scan), os.stat(exe)
        key = hashlib.sha1(repr((os.path.abspath(scan), st.st_size, st.st_mtime_ns, method, exe, sx.st_mtime_ns,
                                 tuple(extra))).encode()).hexdigest()
        path = os.path.join(cache, key + ".json")
        if os.path.exists(path):
            with open(path) as f:
                return json.load(f)
    out = subprocess.run([exe, "axis", scan, "--method", method, "--json", *extra], capture_output=True, text=True)
    if not out.stdout.strip():
        sys.exit(f"slidemap axis {scan} --method {method} printed nothing: {out.stderr.strip()}")
    result = json.loads(out.stdout)
    if cache:
        os.makedirs(cache, exist_ok=True)
        tmp = os.path.join(cache, key + ".tmp")
        with open(tmp, "w") as f:
            json.dump(result, f)
        os.replace(tmp, os.path.join(cache, key + ".json"))
    return result


# ---------------------------------------------------------------------------------------------------
# Distances (as axis_distance in axis/natural_axis.cpp)

def resample(points, spacing):
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(3)], axis=1), t


def project(points, line):
    """Distance of each point to the polyline `line` and whether its closest point is past an end."""
    a, d = line[:-1], np.diff(line, axis=0)
    len2 = np.maximum((d * d).sum(axis=1), 1e-18)
    rel = points[:, None, :] - a[None, :, :]
    u_raw = (rel * d[None]).sum(axis=2) / len2[None]
    u = np.clip(u_raw, 0.0, 1.0)
    d2 = ((rel - u[..., None] * d[None]) ** 2).sum(axis=2)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    beyond = ((j == 0) & (u_raw[rows, j] < 0)) | ((j == len(line) - 2) & (u_raw[rows, j] > 1))
    return np.sqrt(d2[rows, j]), beyond


def distances(axis_points, truth):
    """Fine samples of the axis, their arc length, their distance to the truth, and a comparable mask."""
    length = np.linalg.norm(np.diff(axis_points, axis=0), axis=1).sum()
    fine, s = resample(axis_points, min(0.1, max(length / 1000.0, 1e-3)))
    dist, beyond = project(fine, truth)
    return fine, s, dist, ~beyond


def score_result(result, truth):
    pts = np.array(result.get("points") or [])
    if result.get("status") != "ok" or len(pts) < 2:
        return None
    _, _, dist, ok = distances(pts, truth)
    if not ok.any():
        return None
    return {"mean_m": float(dist[ok].mean()), "max_m": float(dist[ok].max()), "ms": result["timings_ms"]["total"],
            "branches": len(result.get("branches", [])), "length_m": result.get("length_m", 0.0)}


# ---------------------------------------------------------------------------------------------------
# Commands

def cmd_score(a):
    exe = find_slidemap()
    methods = a.methods.split(",")
    rows = []
    for d in a.dirs:
        seq = Sequence(d)
        idx = range(len(seq.scans)) if not a.scans else [int(x) for x in a.scans.split(",")]
        for i in idx:
            truth = seq.truth(i)
            for m in methods:
                r = run_axis(exe, seq.scans[i], m, a.cache)
                sc = score_result(r, truth)
                row = {"world": seq.world, "dir": d, "scan": i, "method": m, "status": r.get("status")}
                if sc:
                    row.update(sc)
                rows.append(row)
                if sc:
                    print(f"{seq.world} {m} scan {i:3d} mean {100 * sc['mean_m']:6.1f} cm max {100 * sc['max_m']:6.1f} cm "
                          f"{sc['ms']:7.0f} ms branches {sc['branches']} length {sc['length_m']:5.1f} m", flush=True)
                else:
                    print(f"{seq.world} {m} scan {i:3d} {r.get('status')}: {r.get('message', '')}", flush=True)
    print()
    print("| world | method | scans with an axis | mean (cm) | max (cm) | ms/scan | length (m) | branches |")
    print("|---|---|---|---|---|---|---|---|")
    for d in a.dirs:
        for m in methods:
            sel = [r for r in rows if r["dir"] == d and r["method"] == m]
            ok = [r for r in sel if "mean_m" in r]
            if not ok:
                print(f"| {sel[0]['world']} | {m} | 0/{len(sel)} | | | | | |")
                continue
            print(f"| {sel[0]['world']} | {m} | {len(ok)}/{len(sel)} | {100 * np.mean([r['mean_m'] for r in ok]):.1f} | "
                  f"{100 * max(r['max_m'] for r in ok):.1f} | {np.mean([r['ms'] for r in ok]):.0f} | "
                  f"{np.mean([r['length_m'] for r in ok]):.1f} | {sum(r['branches'] for r in ok)} |")
    if a.csv:
        keys = ["world", "dir", "scan", "method", "status", "mean_m", "max_m", "ms", "branches", "length_m"]
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for r in rows:
                w.writerow({k: r.get(k, "") for k in keys})
        print(f"wrote {a.csv}")


def cmd_plot(a):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    exe = find_slidemap()
    methods = a.methods.split(",")
    seq = Sequence(a.dir)
    i = a.scan
    pts = read_pcd_xyz(seq.scans[i])
    truth = seq.truth(i)
    # The horizontal major axis of the main passage's points (those within 3 m of its true centerline,
    # so a side passage does not tilt it): the side view is the vertical plane through it (thesis
    # III.2.3 projects on the planes of the covariance axes; here gravity stays vertical so heights read
    # true).
    near_main, _ = project(pts[:: max(1, len(pts) // 20000)], truth)
    main_pts = pts[:: max(1, len(pts) // 20000)][near_main < 3.0]
    if len(main_pts) < 100:
        main_pts = pts
    xy = main_pts[:, :2] - main_pts[:, :2].mean(axis=0)
    w, v = np.linalg.eigh(xy.T @ xy)
    e1 = v[:, np.argmax(w)]
    if e1[0] < 0:
        e1 = -e1
    rng = np.random.default_rng(0)
    show = pts[rng.choice(len(pts), min(len(pts), a.max_points), replace=False)]
    # Panel extents from the bulk of the points (a few stray far returns would squash the tunnel).
    along = pts[:, :2] @ e1
    q = (a.extent_quantile, 1.0 - a.extent_quantile)
    lo, hi = np.quantile(along, q) + [-0.5, 0.5]
    xlim = np.quantile(pts[:, 0], q) + [-0.5, 0.5]
    ylim = np.quantile(pts[:, 1], q) + [-0.5, 0.5]
    zlim = np.quantile(pts[:, 2], q) + [-0.3, 0.3]
    # The truth drawn over the scan's extent only (it runs the whole world).
    tu = truth[:, :2] @ e1
    truth_shown = truth[(tu > lo) & (tu < hi)]
    side_truth = {}
    for b in seq.lines:
        if b == 0:
            continue
        tb = seq.truth(i, b)
        tbu = tb[:, :2] @ e1
        keep = (tbu > lo) & (tbu < hi) & (np.abs(tb[:, :2] @ np.array([-e1[1], e1[0]])) < 15)
        if keep.sum() > 1:
            side_truth[b] = tb[keep]

    n = len(methods)
    fig, axes = plt.subplots(n, 3, figsize=(15, 1.75 * n + 0.6), dpi=a.dpi,
                             gridspec_kw={"width_ratios": [3.2, 3.2, 2.0]}, squeeze=False)
    scores = []
    for row, m in enumerate(methods):
        r = run_axis(exe, seq.scans[i], m, a.cache)
        ax_top, ax_side, ax_err = axes[row]
        for ax, (X, Y) in ((ax_top, (show[:, 0], show[:, 1])), (ax_side, (show[:, :2] @ e1, show[:, 2]))):
            ax.scatter(X, Y, s=0.25, c="#8fa8c8", linewidths=0, rasterized=True)
        for tb in side_truth.values():
            ax_top.plot(tb[:, 0], tb[:, 1], ":", color="0.3", lw=0.8)
        ax_top.plot(truth_shown[:, 0], truth_shown[:, 1], "--", color="k", lw=0.9)
        ax_side.plot(truth_shown[:, :2] @ e1, truth_shown[:, 2], "--", color="k", lw=0.9)
        p = np.array(r.get("points") or [])
        label = f"{m}: {r.get('status')}"
        if r.get("status") == "ok" and len(p) >= 2:
            conf = np.array(r.get("confidence") or [1.0] * len(p))
            lw = np.where(0.5 * (conf[:-1] + conf[1:]) >= 0.5, 1.8, 0.8)
            for ax, P in ((ax_top, p[:, :2]), (ax_side, np.stack([p[:, :2] @ e1, p[:, 2]], axis=1))):
                seg = np.stack([P[:-1], P[1:]], axis=1)
                ax.add_collection(LineCollection(seg, colors="r", linewidths=lw, zorder=3))
            for b in r.get("branches", []):
                q = np.array(b["position"])
                ax_top.plot(q[0], q[1], "o", ms=5, mfc="none", mec="b", mew=1.2, zorder=4)
                ax_side.plot(q[:2] @ e1, q[2], "o", ms=5, mfc="none", mec="b", mew=1.2, zorder=4)
            fine, s, dist, ok = distances(p, truth)
            u = fine[:, :2] @ e1
            if ok.any():
                ax_err.plot(u[ok], 100 * dist[ok], "-", color="r", lw=1.0)
                mean, mx = 100 * dist[ok].mean(), 100 * dist[ok].max()
                label = f"{m}: mean {mean:.1f} cm, max {mx:.1f} cm, {r['timings_ms']['total']:.0f} ms"
                scores.append((m, mean, mx))
            ax_err.set_ylim(0, max(5.0, min(60.0, 1.15 * 100 * dist[ok].max() if ok.any() else 5.0)))
        else:
            ax_err.text(0.5, 0.5, "\n".join(textwrap.wrap(r.get("message", ""), 60)[:4]), transform=ax_err.transAxes,
                        ha="center", va="center", fontsize=6.5)
            ax_err.set_ylim(0, 5)
        ax_err.axhline(5.0, color="0.5", lw=0.6, ls=":")
        ax_top.set_xlim(*xlim)
        ax_top.set_ylim(*ylim)
        ax_side.set_xlim(lo, hi)
        ax_side.set_ylim(*zlim)
        ax_top.set_aspect("equal", adjustable="datalim")
        ax_side.set_aspect("equal", adjustable="datalim")
        ax_err.set_xlim(lo, hi)
        ax_top.set_title(label, fontsize=8, loc="left")
        for ax in (ax_top, ax_side, ax_err):
            ax.tick_params(labelsize=7)
            ax.grid(True, lw=0.3)
        ax_top.set_ylabel("y (m)", fontsize=7)
        ax_side.set_ylabel("z (m)", fontsize=7)
        ax_err.set_ylabel("to truth (cm)", fontsize=7)
    axes[-1][0].set_xlabel("x (m), sensor frame: top view (x-y projection)", fontsize=8)
    axes[-1][1].set_xlabel("along the scan's horizontal major axis (m): side view (vertical projection)", fontsize=8)
    axes[-1][2].set_xlabel("along the major axis (m)", fontsize=8)
    fig.suptitle(a.title or f"{seq.world} scan {i} ({os.path.basename(seq.scans[i])}): every detector's axis (red) "
                 f"and the true centerline (dashed)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    fig.savefig(a.out, dpi=a.dpi)
    try:  # a 256-colour palette: the figures are flat colours, and the docs want them small
        from PIL import Image
        Image.open(a.out).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(a.out, optimize=True)
    except ImportError:
        pass
    print(f"wrote {a.out} ({os.path.getsize(a.out) // 1024} kB)")
    for m, mean, mx in scores:
        print(f"  {m}: mean {mean:.1f} cm, max {mx:.1f} cm")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("plot", help="the projections and each detector's axis for one scan")
    p.add_argument("dir")
    p.add_argument("scan", type=int)
    p.add_argument("out")
    p.add_argument("--title", default=None)
    p.add_argument("--max-points", type=int, default=25000, help="points drawn per panel (random subset)")
    p.add_argument("--dpi", type=int, default=80)
    p.add_argument("--extent-quantile", type=float, default=0.003,
                   help="panels span the points between this quantile and 1 minus it, per coordinate")
    s = sub.add_parser("score", help="mean/max distance of each detector's axis to the true centerline")
    s.add_argument("dirs", nargs="+")
    s.add_argument("--scans", default=None, help="comma-separated scan indices (default: all)")
    s.add_argument("--csv", default=None)
    for q in (p, s):
        q.add_argument("--methods", default=",".join(METHODS))
        q.add_argument("--cache", default="/tmp/slidemap-axis-cache")
        q.add_argument("--no-cache", dest="cache", action="store_const", const=None)
    a = ap.parse_args()
    {"plot": cmd_plot, "score": cmd_score}[a.cmd](a)


if __name__ == "__main__":
    main()
